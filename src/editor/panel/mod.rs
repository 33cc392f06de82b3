//! The editor's window: one egui panel in sections (file, display, the
//! segment tree, the selection, the skin). Sections only read the document
//! and collect [`Actions`]; the edits are applied after the window is drawn.

mod skin;
mod widgets;

use crate::anatomy::MuscleShape;
use crate::anatomy::SegmentId;
use crate::animation::MuscleActivation;
use crate::asset::AnimalAsset;
use crate::components::{Animal, AuthoredMuscle, PartOf};
use crate::debug::DisplayLayers;
use crate::edit::{Document, Edit, Editor, Selection, SkinBrushTool};
use crate::parts::{Attachment, MuscleEntry, StuffingEntry};
use bevy::animation::AnimationPlayer;
use bevy::ecs::prelude::*;
use bevy::math::{EulerRot, Vec3};
use bevy::prelude::Assets;
use bevy_egui::{EguiContexts, egui};
use skin::{brush_ui, segment_skin_edit};
use widgets::v3_edit;

/// What the sections asked for this frame.
#[derive(Default)]
struct Actions {
    edits: Vec<Edit>,
    undo: bool,
    redo: bool,
    save: bool,
    select: Option<Selection>,
    /// A clip to play (`Some(None)`: back to rest).
    play: Option<Option<String>>,
    /// The selected muscle's new activation (live state, not saved).
    activate: Option<f32>,
    paint: bool,
}

/// Draws the window and applies what it asked for.
pub(super) fn panel(
    mut contexts: EguiContexts,
    mut editor: ResMut<Editor>,
    mut layers: ResMut<DisplayLayers>,
    mut settings: ResMut<crate::FaunaSettings>,
    assets: Res<Assets<AnimalAsset>>,
    animals: Query<&Animal>,
    (mut players, mut muscles): (
        Query<&mut AnimationPlayer>,
        Query<(&PartOf, &AuthoredMuscle, &mut MuscleActivation)>,
    ),
) -> bevy::prelude::Result {
    // The selected muscle's live activation (clips and this slider set it).
    let selected = match &editor.selection {
        Selection::Part(name) => Some(name.clone()),
        _ => None,
    };
    let shown = editor.animal;
    let is_selected = |part: &PartOf, m: &AuthoredMuscle| {
        Some(part.animal) == shown && selected.as_deref() == Some(m.0.name.as_str())
    };
    let activation = muscles
        .iter()
        .find(|(p, m, _)| is_selected(p, m))
        .map(|(_, _, a)| a.0);
    let ctx = contexts.ctx_mut()?;
    let mut act = Actions::default();
    let mut brush = editor.brush.clone();
    // How many points the brush covers, on the skin shown.
    let covered = brush
        .on
        .then_some(editor.animal)
        .flatten()
        .and_then(|e| animals.get(e).ok())
        .and_then(|a| assets.get(&a.0))
        .and_then(|a| a.skin.as_ref())
        .map(|s| {
            s.brush_points(Vec3::from(brush.stroke.center), brush.stroke.radius)
                .len()
        });
    egui::Window::new("bevy_fauna editor")
        .default_pos([8.0, 8.0])
        .default_width(340.0)
        .show(ctx, |ui| {
            let ed = &*editor;
            let Some(doc) = &ed.document else {
                ui.label(if ed.status.is_empty() {
                    "loading..."
                } else {
                    &ed.status
                });
                return;
            };
            file_section(ui, ed, doc, &mut act);
            ui.separator();
            display_section(ui, &mut layers, &mut settings, doc, &mut act);
            ui.separator();
            tree_section(ui, doc, &ed.selection, &mut act);
            ui.separator();
            selection_section(ui, doc, &ed.selection, activation, &mut act);
            ui.separator();
            skin_section(ui, doc, &mut brush, covered, &mut act);
        });
    editor.brush = brush;
    if let Some(v) = act.activate {
        for (part, m, mut a) in &mut muscles {
            if is_selected(part, m) {
                a.0 = v;
            }
        }
    }
    act.apply(&mut editor);
    if let Some(clip) = act.play
        && let Some(entity) = editor.animal
        && let Ok(mut player) = players.get_mut(entity)
    {
        player.stop_all();
        if let Some(name) = clip
            && let Some(c) = animals
                .get(entity)
                .ok()
                .and_then(|a| assets.get(&a.0))
                .and_then(|a| a.clip(&name))
        {
            player.play(c.node).repeat();
        }
    }
    Ok(())
}

impl Actions {
    /// Applies the edits and commands to the editor, in a fixed order.
    fn apply(&mut self, editor: &mut Editor) {
        if self.paint {
            editor.paint();
        }
        if let Some(s) = self.select.take() {
            editor.selection = s;
        }
        for e in self.edits.drain(..) {
            editor.apply(e);
        }
        if self.undo {
            editor.undo();
        }
        if self.redo {
            editor.redo();
        }
        if self.save {
            editor.save();
        }
    }
}

/// Save, undo, redo; the regrow spinner and the status line.
fn file_section(ui: &mut egui::Ui, ed: &Editor, doc: &Document, act: &mut Actions) {
    ui.horizontal(|ui| {
        act.save = ui.button("Save").on_hover_text("Ctrl+S").clicked();
        act.undo = ui
            .add_enabled(doc.can_undo(), egui::Button::new("Undo"))
            .clicked();
        act.redo = ui
            .add_enabled(doc.can_redo(), egui::Button::new("Redo"))
            .clicked();
        if doc.is_dirty() {
            ui.label("(unsaved)");
        }
    });
    if let Some(secs) = ed.regrowing_for() {
        ui.horizontal(|ui| {
            ui.spinner();
            ui.label(format!("growing the skin... {secs:.1} s"));
        });
    }
    if !ed.status.is_empty() {
        ui.label(&ed.status);
    }
}

/// Display layers, relaxation iterations, clips to play.
fn display_section(
    ui: &mut egui::Ui,
    layers: &mut DisplayLayers,
    settings: &mut crate::FaunaSettings,
    doc: &Document,
    act: &mut Actions,
) {
    ui.horizontal_wrapped(|ui| {
        ui.checkbox(&mut layers.skin, "skin");
        ui.checkbox(&mut layers.wireframe, "wireframe");
        ui.checkbox(&mut layers.bones, "bones");
        ui.checkbox(&mut layers.muscles, "muscles");
        ui.checkbox(&mut layers.stuffing, "stuffing");
        ui.checkbox(&mut layers.anchors, "anchors");
    });
    ui.add(egui::Slider::new(&mut settings.relax.iterations, 0..=20).text("relaxation iterations"));
    ui.horizontal_wrapped(|ui| {
        ui.label("play:");
        if ui.button("rest").clicked() {
            act.play = Some(None);
        }
        for c in &doc.parts.clips {
            if ui.button(&c.value.name).clicked() {
                act.play = Some(Some(c.value.name.clone()));
            }
        }
    });
}

/// The segment tree with each segment's parts, opened down to the
/// selection.
fn tree_section(ui: &mut egui::Ui, doc: &Document, selection: &Selection, act: &mut Actions) {
    egui::ScrollArea::vertical()
        .max_height(260.0)
        .show(ui, |ui| {
            fn tree(
                ui: &mut egui::Ui,
                doc: &Document,
                id: SegmentId,
                sel: &Selection,
                open: &[SegmentId],
                select: &mut Option<Selection>,
            ) {
                let s = doc.anatomy.tree.get(id);
                let (b, m, t) = doc.files();
                egui::CollapsingHeader::new(&s.name)
                    .id_salt(&s.name)
                    .default_open(s.parent.is_none() || open.contains(&id))
                    .show(ui, |ui| {
                        if ui
                            .selectable_label(
                                *sel == Selection::Segment(s.name.clone()),
                                "joint and pose",
                            )
                            .clicked()
                        {
                            *select = Some(Selection::Segment(s.name.clone()));
                        }
                        let names = b
                            .bones
                            .iter()
                            .filter(|x| x.segment == s.name)
                            .map(|x| ("bone", &x.name))
                            .chain(
                                m.muscles
                                    .iter()
                                    .filter(|x| x.insertion.segment == s.name)
                                    .map(|x| ("muscle", &x.name)),
                            )
                            .chain(
                                t.stuffings
                                    .iter()
                                    .filter(|x| x.segment == s.name)
                                    .map(|x| ("stuffing", &x.name)),
                            );
                        for (kind, name) in names {
                            if ui
                                .selectable_label(
                                    *sel == Selection::Part(name.clone()),
                                    format!("{kind} {name}"),
                                )
                                .clicked()
                            {
                                *select = Some(Selection::Part(name.clone()));
                            }
                        }
                        for &c in &s.children {
                            tree(ui, doc, c, sel, open, select);
                        }
                    });
            }
            // Open the way down to the selection.
            let (b, m, t) = doc.files();
            let at = match selection {
                Selection::None => None,
                Selection::Segment(n) => Some(n.as_str()),
                Selection::Part(n) => b
                    .bones
                    .iter()
                    .find(|x| &x.name == n)
                    .map(|x| x.segment.as_str())
                    .or_else(|| {
                        m.muscles
                            .iter()
                            .find(|x| &x.name == n)
                            .map(|x| x.insertion.segment.as_str())
                    })
                    .or_else(|| {
                        t.stuffings
                            .iter()
                            .find(|x| &x.name == n)
                            .map(|x| x.segment.as_str())
                    }),
            };
            let mut open = Vec::new();
            let mut cur = at.and_then(|n| doc.anatomy.tree.find(n));
            while let Some(id) = cur {
                open.push(id);
                cur = doc.anatomy.tree.get(id).parent;
            }
            tree(
                ui,
                doc,
                doc.anatomy.tree.root(),
                selection,
                &open,
                &mut act.select,
            );
        });
}

/// The selected segment (pose, skin settings, defaults, new parts) or part
/// (its shape and attachments).
fn selection_section(
    ui: &mut egui::Ui,
    doc: &Document,
    selection: &Selection,
    activation: Option<f32>,
    act: &mut Actions,
) {
    let (bones, muscles, stuffing) = doc.files();
    match selection {
        Selection::None => {
            ui.label("Select a segment or part in the tree, or click one.");
        }
        Selection::Segment(name) => {
            ui.strong(format!("segment {name}"));
            if let Some(id) = doc.anatomy.tree.find(name) {
                let (x, y, z) = doc.pose.get(id).to_euler(EulerRot::XYZ);
                let mut d = [x.to_degrees(), y.to_degrees(), z.to_degrees()];
                let mut changed = false;
                for (k, axis) in d.iter_mut().zip(["X (flex)", "Y", "Z"]) {
                    changed |= ui
                        .add(egui::Slider::new(k, -180.0..=180.0).text(axis))
                        .changed();
                }
                if changed {
                    act.edits.push(Edit::Pose {
                        joint: name.clone(),
                        degrees: (d[0], d[1], d[2]),
                    });
                }
                if let Some(skin) = doc.skin() {
                    act.edits.extend(segment_skin_edit(ui, skin, name));
                }
                ui.horizontal_wrapped(|ui| {
                    if ui.button("default bone").clicked() {
                        act.edits.push(Edit::DefaultBone(name.clone()));
                    }
                    if doc.anatomy.tree.get(id).parent.is_some()
                        && ui.button("default muscles").clicked()
                    {
                        act.edits.push(Edit::DefaultMuscles(name.clone()));
                    }
                    if ui.button("add stuffing").clicked() {
                        let n = stuffing.stuffings.len() + 1;
                        act.edits.push(Edit::AddStuffing(StuffingEntry {
                            name: format!("{name}_flesh_{n}"),
                            segment: name.clone(),
                            center: (0.0, 0.0, 0.05),
                            axes: (0.05, 0.05, 0.05),
                            rotate: (0.0, 0.0, 0.0),
                        }));
                    }
                    if let Some(p) = doc.anatomy.tree.get(id).parent
                        && ui.button("add muscle").clicked()
                    {
                        let n = muscles.muscles.len() + 1;
                        act.edits.push(Edit::AddMuscle(MuscleEntry {
                            name: format!("{name}_muscle_{n}"),
                            origin: Attachment {
                                segment: doc.anatomy.tree.get(p).name.clone(),
                                point: (0.0, 0.02, 0.02),
                            },
                            insertion: Attachment {
                                segment: name.clone(),
                                point: (0.0, 0.02, 0.05),
                            },
                            shape: MuscleShape::default(),
                        }));
                    }
                });
            }
        }
        Selection::Part(name) => {
            if let Some(t) = stuffing.stuffings.iter().find(|t| &t.name == name) {
                ui.strong(format!("stuffing {name} on {}", t.segment));
                let mut e = t.clone();
                let mut c = v3_edit(ui, "centre", &mut e.center, 0.002);
                c |= v3_edit(ui, "axes", &mut e.axes, 0.002);
                c |= v3_edit(ui, "rotate °", &mut e.rotate, 0.5);
                if c {
                    act.edits.push(Edit::SetStuffing(e));
                }
            } else if let Some(m) = muscles.muscles.iter().find(|m| &m.name == name) {
                ui.strong(format!(
                    "muscle {name}: {} to {}",
                    m.origin.segment, m.insertion.segment
                ));
                let (mut o, mut i) = (m.origin.point, m.insertion.point);
                if v3_edit(ui, "origin", &mut o, 0.002) {
                    act.edits.push(Edit::MoveOrigin {
                        muscle: name.clone(),
                        point: o,
                    });
                }
                if v3_edit(ui, "insertion", &mut i, 0.002) {
                    act.edits.push(Edit::MoveInsertion {
                        muscle: name.clone(),
                        point: i,
                    });
                }
                let mut shape = m.shape;
                let mut c = ui
                    .add(egui::Slider::new(&mut shape.width, 0.05..=1.5).text("width"))
                    .changed();
                c |= ui
                    .add(egui::Slider::new(&mut shape.ratio, 0.2..=5.0).text("ratio"))
                    .changed();
                let [a, b, c3] = shape.proportions;
                let mut p = (a, b, c3);
                c |= v3_edit(ui, "proportions", &mut p, 0.01);
                shape.proportions = [p.0, p.1, p.2];
                if c {
                    act.edits.push(Edit::SetMuscleShape {
                        muscle: name.clone(),
                        shape,
                    });
                }
                if ui.button("reset (§3.3)").clicked() {
                    act.edits.push(Edit::ResetMuscle(name.clone()));
                }
                if let Some(mut a) = activation
                    && ui
                        .add(egui::Slider::new(&mut a, 0.0..=1.0).text("activation"))
                        .on_hover_text("tenses the belly with the joint still (not saved)")
                        .changed()
                {
                    act.activate = Some(a);
                }
            } else if let Some(b) = bones.bones.iter().find(|b| &b.name == name) {
                ui.strong(format!("bone {name} on {}", b.segment));
                let mut e = b.clone();
                let mut c = v3_edit(ui, "at", &mut e.at, 0.002);
                c |= v3_edit(ui, "rotate °", &mut e.rotate, 0.5);
                for (k, el) in e.ellipsoids.iter_mut().enumerate() {
                    ui.label(format!("ellipsoid {}", k + 1));
                    c |= v3_edit(ui, "  centre", &mut el.center, 0.002);
                    c |= v3_edit(ui, "  axes", &mut el.axes, 0.002);
                }
                if c {
                    act.edits.push(Edit::SetBone(e));
                }
            }
            if ui.button("remove").clicked() {
                act.edits.push(Edit::Remove(name.clone()));
                act.select = Some(Selection::None);
            }
        }
    }
}

/// Skin growth parameters and the brush.
fn skin_section(
    ui: &mut egui::Ui,
    doc: &Document,
    brush: &mut SkinBrushTool,
    covered: Option<usize>,
    act: &mut Actions,
) {
    if let Some(skin) = doc.skin() {
        let header = egui::CollapsingHeader::new("skin").default_open(brush.on);
        header.show(ui, |ui| {
            let mut s = skin.clone();
            let mut c = ui
                .add(egui::Slider::new(&mut s.params.resolution, 16..=160).text("resolution"))
                .changed();
            c |= ui
                .add(
                    egui::Slider::new(&mut s.params.filter_iterations, 0..=16)
                        .text("filter iterations"),
                )
                .changed();
            c |= ui
                .add(egui::Slider::new(&mut s.params.decay, 0.5..=8.0).text("decay"))
                .changed();
            c |= ui
                .add(egui::Slider::new(&mut s.params.threshold, 0.05..=3.9).text("threshold"))
                .changed();
            c |= ui
                .add(egui::Slider::new(&mut s.params.smoothing, 0..=40).text("smoothing"))
                .changed();
            c |= ui
                .add(
                    egui::Slider::new(&mut s.params.separation, 0..=6)
                        .text("separation (joints; 0 off)"),
                )
                .changed();
            c |= ui
                .checkbox(
                    &mut s.params.free_limbs,
                    "free limbs (cut far tissue touching)",
                )
                .changed();
            c |= ui
                .checkbox(
                    &mut s.params.adaptive,
                    "adaptive density (fine where it curves)",
                )
                .changed();
            if c {
                act.edits.push(Edit::SetSkin(s));
            }
            ui.separator();
            act.edits
                .extend(brush_ui(ui, brush, skin, covered, &mut act.paint));
        });
    }
}
