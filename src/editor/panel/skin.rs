//! The panel's skin section (§3.5, §3.7): growth parameters, the brush and
//! its strokes, and per-segment skin settings.

use super::widgets::optional_edit;
use crate::edit::{Edit, SkinBrushTool};
use crate::parts::{SegmentSkin, SkinFile};
use bevy_egui::egui;

/// The per-segment skin settings of `segment` (§3.7), as an edit when
/// changed.
pub(super) fn segment_skin_edit(ui: &mut egui::Ui, skin: &SkinFile, segment: &str) -> Option<Edit> {
    let at = skin.segments.0.iter().position(|(n, _)| n == segment);
    let mut s: SegmentSkin = at.map(|i| skin.segments.0[i].1.clone()).unwrap_or_default();
    ui.label("skin of this segment's points:");
    let mut c = optional_edit(ui, "anchor k", &mut s.anchor_stiffness, 1.0, 0.0..=10.0);
    c |= optional_edit(ui, "edge k", &mut s.edge_stiffness, 1.0, 0.0..=10.0);
    c |= optional_edit(
        ui,
        "anchor length ×",
        &mut s.anchor_length_scale,
        1.0,
        0.0..=4.0,
    );
    if !c {
        return None;
    }
    let mut file = skin.clone();
    let empty = s == SegmentSkin::default();
    match (at, empty) {
        (Some(i), true) => {
            file.segments.0.remove(i);
        }
        (Some(i), false) => file.segments.0[i].1 = s,
        (None, false) => file.segments.0.push((segment.to_string(), s)),
        (None, true) => return None,
    }
    Some(Edit::SetSkin(file))
}

/// The brush: turn it on, size it, choose what a stroke sets, apply; and
/// the strokes so far, each removable.
pub(super) fn brush_ui(
    ui: &mut egui::Ui,
    brush: &mut SkinBrushTool,
    skin: &SkinFile,
    covered: Option<usize>,
    paint: &mut bool,
) -> Option<Edit> {
    ui.checkbox(&mut brush.on, "brush: click the skin to place it");
    if !brush.on {
        return None;
    }
    let b = &mut brush.stroke;
    ui.add(egui::Slider::new(&mut b.radius, 0.0..=0.2).text("radius (m)"));
    optional_edit(ui, "anchor k", &mut b.anchor_stiffness, 0.2, 0.0..=10.0);
    optional_edit(ui, "edge k", &mut b.edge_stiffness, 1.0, 0.0..=10.0);
    optional_edit(ui, "anchor length", &mut b.anchor_length, 0.005, 0.0..=0.5);
    ui.horizontal(|ui| {
        let mut on = b.offset.is_some();
        ui.checkbox(&mut on, "move rest by");
        let mut o = b.offset.unwrap_or((0.0, 0.01, 0.0));
        if on {
            for c in [&mut o.0, &mut o.1, &mut o.2] {
                ui.add(egui::DragValue::new(c).speed(0.001));
            }
        }
        b.offset = on.then_some(o);
    });
    let label = match covered {
        Some(n) if brush.placed => format!("apply to {n} points"),
        _ => "apply (place the brush first)".to_string(),
    };
    *paint = ui
        .add_enabled(brush.placed, egui::Button::new(label))
        .clicked();
    let mut remove = None;
    for (i, s) in skin.brushes.iter().enumerate() {
        ui.horizontal(|ui| {
            ui.label(format!(
                "stroke {} at ({:.3}, {:.3}, {:.3}) r {:.3}",
                i + 1,
                s.center.0,
                s.center.1,
                s.center.2,
                s.radius
            ));
            if ui.small_button("remove").clicked() {
                remove = Some(i);
            }
        });
    }
    remove.map(|i| {
        let mut file = skin.clone();
        file.brushes.remove(i);
        Edit::SetSkin(file)
    })
}
