//! The editing session without a window: an [`Editor`] resource holding
//! the [`Document`] of one live animal, and [`FaunaEditPlugin`], which opens
//! the document once the animal is built, keeps the live animal in step with
//! it and regrows the skin on a background task. Needs no bevy_egui (the
//! window, [`crate::editor`], is behind the `editor` feature); tests use it
//! headless.

use super::{Document, Edit};
use crate::asset::AnimalAsset;
use crate::components::{Animal, AnimalPose, AnimalRig};
use crate::parts::SkinFile;
use crate::skin::Skin;
use crate::skin::modify::SkinBrush;
use bevy::ecs::prelude::*;
use bevy::platform::time::Instant;
use bevy::prelude::{App, Assets, Plugin, Update};
use bevy::tasks::{AsyncComputeTaskPool, Task};
use std::sync::Arc;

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
                mass: None,
                damping: None,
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

    /// How long the skin has been regrowing, in seconds (`None` when it is
    /// not).
    pub fn regrowing_for(&self) -> Option<f32> {
        self.regrow.as_ref().map(|(_, t)| t.elapsed().as_secs_f32())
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
            editor.grown_with = d.skin().map(|s| s.params.clone());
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
    let model = doc.parts.spec.value.model.clone();
    let fit_target = doc.parts.fit_target.clone();
    let spec_path = doc.parts.spec.path.clone();
    let params = file.as_ref().map(|f| f.value.params.clone());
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
    let params = file.value.params.clone();
    let task = AsyncComputeTaskPool::get().spawn(async move {
        match model {
            // The model's own mesh is the skin: bound again, not grown.
            Some(m) => rebind(&spec_path, &m, &anatomy, &params),
            None => crate::skin::grow_onto(&anatomy, &params, fit_target.as_ref())
                .map(|(s, _)| s)
                .map_err(|e| e.to_string()),
        }
    });
    editor.regrow = Some((task, Instant::now()));
}

/// The model a part-file spec names, bound to the edited anatomy.
#[cfg(feature = "gltf")]
fn rebind(
    spec_path: &str,
    m: &crate::parts::ModelSkin,
    anatomy: &crate::anatomy::Anatomy,
    params: &crate::skin::SkinParams,
) -> Result<Skin, String> {
    let path = crate::parts::load::resolve(spec_path, &m.path);
    let mut model = crate::gltf::Model::read(std::path::Path::new(&path))
        .map_err(|e| format!("{path}: {e}"))?;
    model.scale(m.scale);
    crate::gltf::bind::bind_with(&model, anatomy, params, m.subdivision)
        .map(|b| b.skin)
        .map_err(|e| format!("{path}: {e}"))
}

/// Without glTF support a model cannot be bound again.
#[cfg(not(feature = "gltf"))]
fn rebind(
    spec_path: &str,
    _: &crate::parts::ModelSkin,
    _: &crate::anatomy::Anatomy,
    _: &crate::skin::SkinParams,
) -> Result<Skin, String> {
    Err(format!(
        "{spec_path}: the skin is a model's mesh: build with the `gltf` feature to bind it again"
    ))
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
