//! The interactive anatomy editor (feature `editor`): a bevy_egui window
//! over a live animal. Every change goes through [`crate::edit::Document`]
//! (undoable, saved atomically), and the live animal is rebuilt from the
//! edited anatomy; when an edit changes which ellipsoids exist, the skin
//! regrows on a background task while the UI keeps running. The skin brush
//! (§3.7) paints spring constants, anchor lengths and rest offsets onto the
//! skin points under a click; strokes are kept in the skin file, and the
//! skin shown is the grown one with them applied, so a stroke shows at once.
//!
//! Add [`FaunaEditorPlugin`] after `FaunaPlugin` and `FaunaDebugPlugin`, and
//! insert an [`Editor`] naming the animal's spec; the `editor` example does.

use crate::anatomy::{SegmentId, Tissue};
use crate::asset::AnimalAsset;
use crate::components::{Animal, AnimalPose, AnimalRig, SkinMotion, SkinVertices};
use crate::debug::DisplayLayers;
use crate::edit::{Document, Edit};
use crate::parts::{
    Attachment, MuscleEntry, MuscleShape, SegmentSkin, SkinBrush, SkinFile, StuffingEntry, V3,
};
use crate::skin::Skin;
use bevy::animation::AnimationPlayer;
use bevy::ecs::prelude::*;
use bevy::gizmos::AppGizmoBuilder;
use bevy::gizmos::config::{GizmoConfig, GizmoConfigGroup, GizmoLineConfig};
use bevy::input::ButtonInput;
use bevy::input::keyboard::KeyCode;
use bevy::input::mouse::MouseButton;
use bevy::math::{EulerRot, Isometry3d, Quat, Vec2, Vec3};
use bevy::prelude::{
    App, Assets, Camera, Color, Gizmos, GlobalTransform, Plugin, PostUpdate, Update,
};
use bevy::reflect::Reflect;
use bevy::tasks::{AsyncComputeTaskPool, Task};
use bevy::window::{PrimaryWindow, Window};
use bevy_egui::{EguiContexts, EguiPlugin, EguiPrimaryContextPass, egui};
use std::sync::Arc;
use std::time::Instant;

/// The editor plugin: [`FaunaEditPlugin`] and its window, picking and
/// highlighting.
pub struct FaunaEditorPlugin;

impl Plugin for FaunaEditorPlugin {
    fn build(&self, app: &mut App) {
        if !app.is_plugin_added::<EguiPlugin>() {
            app.add_plugins(EguiPlugin::default());
        }
        if !app.is_plugin_added::<FaunaEditPlugin>() {
            app.add_plugins(FaunaEditPlugin);
        }
        // The selection outline is drawn over everything, thick.
        app.insert_gizmo_config(
            SelectionGizmos,
            GizmoConfig {
                depth_bias: -1.0,
                line: GizmoLineConfig {
                    width: 3.0,
                    ..Default::default()
                },
                ..Default::default()
            },
        );
        // Everything waits for an `Editor` resource.
        let on = resource_exists::<Editor>;
        app.add_systems(Update, (pick, shortcuts).run_if(on))
            .add_systems(EguiPrimaryContextPass, panel.run_if(on))
            .add_systems(
                PostUpdate,
                highlight
                    .run_if(on)
                    .after(bevy::transform::TransformSystems::Propagate),
            );
    }
}

/// The editor without a window: opens the [`Editor`]'s document once its
/// animal is built, keeps the live animal in step with the document, and
/// regrows the skin in the background. Runs headless (tests use it alone).
pub struct FaunaEditPlugin;

impl Plugin for FaunaEditPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(
            Update,
            (open_document, sync, poll_regrow)
                .chain()
                .run_if(resource_exists::<Editor>),
        );
    }
}

/// The gizmo group of the selection outline.
#[derive(Default, Reflect, GizmoConfigGroup)]
pub struct SelectionGizmos;

/// What is selected.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum Selection {
    /// Nothing.
    #[default]
    None,
    /// A segment (its joint's pose; its parts).
    Segment(String),
    /// A bone, muscle or stuffing by name.
    Part(String),
}

/// The skin brush (§3.7): a sphere placed on the skin with a click; a
/// stroke gives the points it covers the settings chosen.
#[derive(Clone, Debug, PartialEq)]
pub struct SkinBrushTool {
    /// Clicks in the 3D view place the brush instead of selecting parts.
    pub on: bool,
    /// The next stroke: its centre (rest pose) is where the skin was last
    /// clicked; its settings are those to apply.
    pub stroke: SkinBrush,
    /// Whether the brush has been placed on the skin.
    pub placed: bool,
}

impl Default for SkinBrushTool {
    fn default() -> Self {
        Self {
            on: false,
            stroke: SkinBrush {
                center: (0.0, 0.0, 0.0),
                radius: 0.02,
                anchor_stiffness: None,
                edge_stiffness: None,
                anchor_length: None,
                offset: None,
            },
            placed: false,
        }
    }
}

/// The editor's state: the document, the animal it shows and the selection.
#[derive(Resource)]
pub struct Editor {
    /// The spec's path on disk (where saves go).
    pub spec_path: String,
    /// The animal entity being edited.
    pub animal: Option<Entity>,
    /// The document, once the animal has loaded.
    pub document: Option<Document>,
    /// The selection.
    pub selection: Selection,
    /// The last message (saved, refused edit, ...).
    pub status: String,
    /// The skin brush.
    pub brush: SkinBrushTool,
    regrow: Option<(Task<Result<Skin, String>>, Instant)>,
    /// The skin as grown, before the skin file's per-segment settings,
    /// moves and brushes: a stroke re-applies them to a copy of it.
    grown: Option<Arc<Skin>>,
    /// The skin file the skin shown was made with.
    applied: Option<SkinFile>,
    /// The skin parameters of the skin shown (or being grown).
    grown_with: Option<crate::skin::SkinParams>,
    /// Bumped on every change the live animal must follow.
    revision: u64,
    shown: u64,
}

impl Editor {
    /// An editor for the animal spawned as `animal`, whose spec is at
    /// `spec_path` on disk.
    pub fn new(spec_path: impl Into<String>, animal: Entity) -> Self {
        Self {
            spec_path: spec_path.into(),
            animal: Some(animal),
            document: None,
            selection: Selection::None,
            status: String::new(),
            brush: SkinBrushTool::default(),
            regrow: None,
            grown: None,
            applied: None,
            grown_with: None,
            revision: 0,
            shown: 0,
        }
    }

    /// Whether the skin is being regrown.
    pub fn is_regrowing(&self) -> bool {
        self.regrow.is_some()
    }

    /// Applies an edit, reporting a refusal in the status line.
    pub fn apply(&mut self, edit: Edit) {
        let Some(doc) = &mut self.document else {
            return;
        };
        match doc.apply(edit) {
            Ok(()) => {
                self.revision += 1;
                self.status.clear();
            }
            Err(e) => self.status = format!("refused: {e}"),
        }
    }

    /// Undoes the last edit.
    pub fn undo(&mut self) {
        if self.document.as_mut().is_some_and(|d| d.undo()) {
            self.revision += 1;
        }
    }

    /// Redoes the last undone edit.
    pub fn redo(&mut self) {
        if self.document.as_mut().is_some_and(|d| d.redo()) {
            self.revision += 1;
        }
    }

    /// Applies the brush's stroke where it was placed (an edit of the skin
    /// file, so undoable and saved with it).
    pub fn paint(&mut self) {
        let Some(mut skin) = self.document.as_ref().and_then(|d| d.skin().cloned()) else {
            self.status = "the animal has no skin file".into();
            return;
        };
        if !self.brush.placed {
            self.status = "click the skin to place the brush".into();
            return;
        }
        skin.brushes.push(self.brush.stroke.clone());
        self.apply(Edit::SetSkin(skin));
    }

    /// Saves the document (see [`Document::save`]).
    pub fn save(&mut self) {
        let Some(doc) = &mut self.document else {
            return;
        };
        self.status = match doc.save() {
            Ok(files) => format!("saved {} files", files.len()),
            // A failed write leaves the old files whole (written atomically).
            Err(e) => format!("not saved: {e}"),
        };
    }
}

fn open_document(mut editor: ResMut<Editor>, rigs: Query<(), With<AnimalRig>>) {
    if editor.document.is_some() || editor.animal.is_none_or(|a| rigs.get(a).is_err()) {
        return;
    }
    match Document::open(&editor.spec_path) {
        Ok(d) => {
            editor.status = format!("editing {}", d.anatomy.name);
            editor.grown_with = d.skin().map(|s| s.params());
            editor.applied = d.skin().cloned();
            editor.document = Some(d);
            editor.shown = editor.revision;
        }
        Err(e) => {
            editor.status = format!("cannot edit: {e}");
            editor.animal = None;
        }
    }
}

/// Rebuilds the live animal from the document when it changed. Same
/// ellipsoids and skin parameters → the grown skin is kept (with the skin
/// file's settings re-applied if they changed), else it regrows in the
/// background.
fn sync(
    mut editor: ResMut<Editor>,
    mut assets: ResMut<Assets<AnimalAsset>>,
    animals: Query<&Animal>,
    mut commands: Commands,
) {
    if editor.shown == editor.revision {
        return;
    }
    editor.shown = editor.revision;
    let (Some(doc), Some(entity)) = (&editor.document, editor.animal) else {
        return;
    };
    let Ok(animal) = animals.get(entity) else {
        return;
    };
    let anatomy = doc.anatomy.clone();
    let file = doc.skin_part();
    let params = file.as_ref().map(|f| f.value.params());
    let params_changed = params != editor.grown_with;
    let settings_changed = file.as_ref().map(|f| &f.value) != editor.applied.as_ref();
    commands.entity(entity).insert(AnimalPose(doc.pose.clone()));
    let Some(mut asset) = assets.get_mut(animal.0.id()) else {
        return;
    };
    let same = asset.anatomy.ellipsoid_tags() == anatomy.ellipsoid_tags();
    if same && !params_changed && !settings_changed {
        asset.anatomy = Arc::new(anatomy);
        return;
    }
    asset.anatomy = Arc::new(anatomy.clone());
    if !same {
        // The old skin's anchors name ellipsoids that moved or went.
        asset.skin = None;
        editor.grown = None;
    }
    let Some(file) = file else {
        return;
    };
    if same && !params_changed && editor.regrow.is_some() {
        // The skin being grown gets the latest settings when it is ready.
        return;
    }
    if same
        && !params_changed
        && let Some(grown) = &editor.grown
    {
        let mut skin = (**grown).clone();
        match file.value.apply(&anatomy, &mut skin, &file) {
            Ok(()) => {
                asset.skin = Some(Arc::new(skin));
                editor.applied = Some(file.value);
            }
            Err(e) => editor.status = format!("skin settings not applied: {e}"),
        }
        return;
    }
    editor.grown_with = params.clone();
    let params = file.value.params();
    let task = AsyncComputeTaskPool::get().spawn(async move {
        crate::skin::grow(&anatomy, &params)
            .map(|(s, _)| s)
            .map_err(|e| e.to_string())
    });
    editor.regrow = Some((task, Instant::now()));
}

fn poll_regrow(
    mut editor: ResMut<Editor>,
    mut assets: ResMut<Assets<AnimalAsset>>,
    animals: Query<&Animal>,
) {
    let Some((task, _)) = &mut editor.regrow else {
        return;
    };
    let Some(result) = bevy::tasks::futures::check_ready(task) else {
        return;
    };
    editor.regrow = None;
    let grown = match result {
        Ok(skin) => Arc::new(skin),
        Err(e) => {
            editor.status = format!("skin not regrown: {e}");
            return;
        }
    };
    editor.grown = Some(grown.clone());
    let Some(doc) = &editor.document else {
        return;
    };
    // The settings as they are now (they may have changed while growing).
    let Some(file) = doc.skin_part() else {
        return;
    };
    let mut skin = (*grown).clone();
    if let Err(e) = file.value.apply(&doc.anatomy, &mut skin, &file) {
        editor.status = format!("skin settings not applied: {e}");
        return;
    }
    if let Some(animal) = editor.animal.and_then(|e| animals.get(e).ok())
        && let Some(mut asset) = assets.get_mut(animal.0.id())
    {
        asset.skin = Some(Arc::new(skin));
    }
    editor.applied = Some(file.value);
    editor.status = "skin regrown".into();
}

/// Ray–ellipsoid intersection: the ray parameter of the nearest hit.
fn hit(e: &crate::ellipsoid::PlacedEllipsoid, origin: Vec3, dir: Vec3) -> Option<f32> {
    let o = Vec3::from(e.to_local.transform_point(origin)) / e.axes;
    let d = (e.to_local.rotation * dir) / e.axes;
    let (a, b, c) = (d.length_squared(), 2.0 * o.dot(d), o.length_squared() - 1.0);
    let disc = b * b - 4.0 * a * c;
    if a <= 0.0 || disc < 0.0 {
        return None;
    }
    let t = (-b - disc.sqrt()) / (2.0 * a);
    (t > 0.0).then_some(t)
}

/// Clicking an ellipsoid in the 3D view selects its part; with the brush
/// on, clicking the skin places the brush there.
#[allow(clippy::too_many_arguments)]
fn pick(
    mut editor: ResMut<Editor>,
    mut contexts: EguiContexts,
    buttons: Res<ButtonInput<MouseButton>>,
    window: Query<&Window, With<PrimaryWindow>>,
    cameras: Query<(&Camera, &GlobalTransform)>,
    rigs: Query<(&AnimalRig, &GlobalTransform)>,
    skins: Query<(&SkinVertices, &SkinMotion)>,
) {
    if !buttons.just_pressed(MouseButton::Left) {
        return;
    }
    if contexts
        .ctx_mut()
        .is_ok_and(|c| c.egui_wants_pointer_input() || c.is_pointer_over_egui())
    {
        return;
    }
    let (Ok(window), Some(entity)) = (window.single(), editor.animal) else {
        return;
    };
    let Some(cursor) = window.cursor_position() else {
        return;
    };
    let Ok((rig, animal_at)) = rigs.get(entity) else {
        return;
    };
    let Some(ray) = cameras
        .iter()
        .find_map(|(c, t)| c.viewport_to_world(t, cursor).ok())
    else {
        return;
    };
    let to_animal = animal_at.affine().inverse();
    let origin = to_animal.transform_point3(ray.origin);
    let dir = to_animal
        .transform_vector3(*ray.direction)
        .normalize_or_zero();
    if editor.brush.on {
        let hit = rig
            .skin
            .and_then(|s| skins.get(s).ok())
            .and_then(|(v, m)| v.skin.ray_hit(&m.state.positions, origin, dir));
        if let Some((_, at)) = hit {
            editor.brush.stroke.center = at.into();
            editor.brush.placed = true;
        }
        return;
    }
    let tags = rig.anatomy.ellipsoid_tags();
    let best = rig
        .state
        .ellipsoids
        .iter()
        .enumerate()
        .filter_map(|(i, e)| hit(e, origin, dir).map(|t| (i, t)))
        .min_by(|a, b| a.1.total_cmp(&b.1));
    editor.selection = match best {
        Some((i, _)) => {
            let tag = tags[i];
            let a = &rig.anatomy;
            Selection::Part(match tag.tissue {
                Tissue::Bone => a.bones[tag.component as usize].name.clone(),
                Tissue::Muscle | Tissue::Tendon => a.muscles[tag.component as usize].name.clone(),
                Tissue::Stuffing => a.stuffings[tag.component as usize].name.clone(),
            })
        }
        None => Selection::None,
    };
}

fn shortcuts(mut editor: ResMut<Editor>, keys: Res<ButtonInput<KeyCode>>) {
    let ctrl = keys.any_pressed([KeyCode::ControlLeft, KeyCode::ControlRight]);
    if !ctrl {
        return;
    }
    let shift = keys.any_pressed([KeyCode::ShiftLeft, KeyCode::ShiftRight]);
    if keys.just_pressed(KeyCode::KeyZ) {
        if shift { editor.redo() } else { editor.undo() }
    } else if keys.just_pressed(KeyCode::KeyY) {
        editor.redo();
    } else if keys.just_pressed(KeyCode::KeyS) {
        editor.save();
    }
}

/// The selected part's ellipsoids, outlined; with the brush placed, the
/// skin points it covers, marked where they are now.
fn highlight(
    editor: Res<Editor>,
    rigs: Query<(&AnimalRig, &GlobalTransform)>,
    skins: Query<(&SkinVertices, &SkinMotion)>,
    mut gizmos: Gizmos<SelectionGizmos>,
) {
    let Some((rig, at)) = editor.animal.and_then(|e| rigs.get(e).ok()) else {
        return;
    };
    if editor.brush.on
        && editor.brush.placed
        && let Some((v, m)) = rig.skin.and_then(|s| skins.get(s).ok())
    {
        let b = &editor.brush.stroke;
        let cyan = Color::srgb(0.1, 0.9, 1.0);
        let size = (b.radius * 0.15).clamp(0.001, 0.01);
        for p in v.skin.brush_points(Vec3::from(b.center), b.radius) {
            if let Some(&x) = m.state.positions.get(p as usize) {
                gizmos.cross(
                    Isometry3d::from_translation(at.transform_point(x)),
                    size,
                    cyan,
                );
            }
        }
    }
    let Selection::Part(name) = &editor.selection else {
        return;
    };
    let tags = rig.anatomy.ellipsoid_tags();
    let a = &rig.anatomy;
    for (tag, e) in tags.iter().zip(&rig.state.ellipsoids) {
        let owner = match tag.tissue {
            Tissue::Bone => &a.bones[tag.component as usize].name,
            Tissue::Muscle | Tissue::Tendon => &a.muscles[tag.component as usize].name,
            Tissue::Stuffing => &a.stuffings[tag.component as usize].name,
        };
        if owner != name {
            continue;
        }
        let (_, r, t) = at.to_scale_rotation_translation();
        let world = Isometry3d::new(t, r) * e.to_world;
        let color = Color::srgb(1.0, 0.85, 0.1);
        let ax = e.axes;
        gizmos.ellipse(world, Vec2::new(ax.x, ax.y), color);
        gizmos.ellipse(
            world * Isometry3d::from_rotation(Quat::from_rotation_x(std::f32::consts::FRAC_PI_2)),
            Vec2::new(ax.x, ax.z),
            color,
        );
        gizmos.ellipse(
            world * Isometry3d::from_rotation(Quat::from_rotation_y(std::f32::consts::FRAC_PI_2)),
            Vec2::new(ax.z, ax.y),
            color,
        );
    }
}

fn v3_edit(ui: &mut egui::Ui, label: &str, v: &mut V3, speed: f64) -> bool {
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
fn optional_edit(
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

/// The per-segment skin settings of `segment` (§3.7), as an edit when
/// changed.
fn segment_skin_edit(ui: &mut egui::Ui, skin: &SkinFile, segment: &str) -> Option<Edit> {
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
fn brush_ui(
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

#[allow(clippy::too_many_arguments)]
fn panel(
    mut contexts: EguiContexts,
    mut editor: ResMut<Editor>,
    mut layers: ResMut<DisplayLayers>,
    mut settings: ResMut<crate::FaunaSettings>,
    assets: Res<Assets<AnimalAsset>>,
    animals: Query<&Animal>,
    mut players: Query<&mut AnimationPlayer>,
) -> bevy::prelude::Result {
    let ctx = contexts.ctx_mut()?;
    let mut edits: Vec<Edit> = Vec::new();
    let (mut undo, mut redo, mut save) = (false, false, false);
    let mut select: Option<Selection> = None;
    let mut play: Option<Option<String>> = None;
    let regrowing = editor
        .regrow
        .as_ref()
        .map(|(_, t)| t.elapsed().as_secs_f32());
    let mut brush = editor.brush.clone();
    let mut paint = false;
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
            ui.horizontal(|ui| {
                save = ui.button("Save").on_hover_text("Ctrl+S").clicked();
                undo = ui
                    .add_enabled(doc.can_undo(), egui::Button::new("Undo"))
                    .clicked();
                redo = ui
                    .add_enabled(doc.can_redo(), egui::Button::new("Redo"))
                    .clicked();
                if doc.is_dirty() {
                    ui.label("(unsaved)");
                }
            });
            if let Some(secs) = regrowing {
                ui.horizontal(|ui| {
                    ui.spinner();
                    ui.label(format!("growing the skin... {secs:.1} s"));
                });
            }
            if !ed.status.is_empty() {
                ui.label(&ed.status);
            }
            ui.separator();
            ui.horizontal_wrapped(|ui| {
                ui.checkbox(&mut layers.skin, "skin");
                ui.checkbox(&mut layers.wireframe, "wireframe");
                ui.checkbox(&mut layers.bones, "bones");
                ui.checkbox(&mut layers.muscles, "muscles");
                ui.checkbox(&mut layers.stuffing, "stuffing");
                ui.checkbox(&mut layers.anchors, "anchors");
            });
            ui.add(
                egui::Slider::new(&mut settings.relax.iterations, 0..=20)
                    .text("relaxation iterations"),
            );
            ui.horizontal_wrapped(|ui| {
                ui.label("play:");
                if ui.button("rest").clicked() {
                    play = Some(None);
                }
                for c in &doc.parts.clips {
                    if ui.button(&c.value.name).clicked() {
                        play = Some(Some(c.value.name.clone()));
                    }
                }
            });
            ui.separator();
            let (bones, muscles, stuffing) = doc.files();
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
                    let at = match &ed.selection {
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
                        &ed.selection,
                        &open,
                        &mut select,
                    );
                });
            ui.separator();
            match &ed.selection {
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
                            edits.push(Edit::Pose {
                                joint: name.clone(),
                                degrees: (d[0], d[1], d[2]),
                            });
                        }
                        if let Some(skin) = doc.skin() {
                            edits.extend(segment_skin_edit(ui, skin, name));
                        }
                        ui.horizontal_wrapped(|ui| {
                            if ui.button("default bone").clicked() {
                                edits.push(Edit::DefaultBone(name.clone()));
                            }
                            if doc.anatomy.tree.get(id).parent.is_some()
                                && ui.button("default muscles").clicked()
                            {
                                edits.push(Edit::DefaultMuscles(name.clone()));
                            }
                            if ui.button("add stuffing").clicked() {
                                let n = stuffing.stuffings.len() + 1;
                                edits.push(Edit::AddStuffing(StuffingEntry {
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
                                edits.push(Edit::AddMuscle(MuscleEntry {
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
                            edits.push(Edit::SetStuffing(e));
                        }
                    } else if let Some(m) = muscles.muscles.iter().find(|m| &m.name == name) {
                        ui.strong(format!(
                            "muscle {name}: {} to {}",
                            m.origin.segment, m.insertion.segment
                        ));
                        let (mut o, mut i) = (m.origin.point, m.insertion.point);
                        if v3_edit(ui, "origin", &mut o, 0.002) {
                            edits.push(Edit::MoveOrigin {
                                muscle: name.clone(),
                                point: o,
                            });
                        }
                        if v3_edit(ui, "insertion", &mut i, 0.002) {
                            edits.push(Edit::MoveInsertion {
                                muscle: name.clone(),
                                point: i,
                            });
                        }
                        let mut shape = m.shape.clone();
                        let mut c = ui
                            .add(egui::Slider::new(&mut shape.width, 0.05..=1.5).text("width"))
                            .changed();
                        c |= ui
                            .add(egui::Slider::new(&mut shape.ratio, 0.2..=5.0).text("ratio"))
                            .changed();
                        c |= v3_edit(ui, "proportions", &mut shape.proportions, 0.01);
                        if c {
                            edits.push(Edit::SetMuscleShape {
                                muscle: name.clone(),
                                shape,
                            });
                        }
                        if ui.button("reset (§3.3)").clicked() {
                            edits.push(Edit::ResetMuscle(name.clone()));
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
                            edits.push(Edit::SetBone(e));
                        }
                    }
                    if ui.button("remove").clicked() {
                        edits.push(Edit::Remove(name.clone()));
                        select = Some(Selection::None);
                    }
                }
            }
            ui.separator();
            if let Some(skin) = doc.skin() {
                let header = egui::CollapsingHeader::new("skin").default_open(brush.on);
                header.show(ui, |ui| {
                    let mut s = skin.clone();
                    let mut c = ui
                        .add(egui::Slider::new(&mut s.resolution, 16..=160).text("resolution"))
                        .changed();
                    c |= ui
                        .add(
                            egui::Slider::new(&mut s.filter_iterations, 0..=16)
                                .text("filter iterations"),
                        )
                        .changed();
                    c |= ui
                        .add(egui::Slider::new(&mut s.decay, 0.5..=8.0).text("decay"))
                        .changed();
                    c |= ui
                        .add(egui::Slider::new(&mut s.threshold, 0.05..=3.9).text("threshold"))
                        .changed();
                    if c {
                        edits.push(Edit::SetSkin(s));
                    }
                    ui.separator();
                    edits.extend(brush_ui(ui, &mut brush, skin, covered, &mut paint));
                });
            }
        });
    editor.brush = brush;
    if paint {
        editor.paint();
    }
    if let Some(s) = select {
        editor.selection = s;
    }
    for e in edits {
        editor.apply(e);
    }
    if undo {
        editor.undo();
    }
    if redo {
        editor.redo();
    }
    if save {
        editor.save();
    }
    if let Some(clip) = play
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
