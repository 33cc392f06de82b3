//! Small egui widgets the panel's sections share.

use crate::parts::V3;
use bevy_egui::egui;

/// Three drag values for a vector; whether any changed.
pub(super) fn v3_edit(ui: &mut egui::Ui, label: &str, v: &mut V3, speed: f64) -> bool {
    let mut changed = false;
    ui.horizontal(|ui| {
        ui.label(label);
        for c in [&mut v.0, &mut v.1, &mut v.2] {
            changed |= ui.add(egui::DragValue::new(c).speed(speed)).changed();
        }
    });
    changed
}

/// A setting that may be left out: a checkbox, and its value when ticked.
pub(super) fn optional_edit(
    ui: &mut egui::Ui,
    label: &str,
    value: &mut Option<f32>,
    default: f32,
    range: std::ops::RangeInclusive<f32>,
) -> bool {
    ui.horizontal(|ui| {
        let mut on = value.is_some();
        let mut changed = ui.checkbox(&mut on, label).changed();
        let mut v = value.unwrap_or(default);
        if on {
            changed |= ui
                .add(egui::DragValue::new(&mut v).speed(0.005).range(range))
                .changed();
        }
        *value = on.then_some(v);
        changed
    })
    .inner
}
