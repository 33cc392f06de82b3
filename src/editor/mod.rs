//! The interactive anatomy editor (feature `editor`): a bevy_egui window
//! over a live animal. Every change goes through [`crate::edit::Document`]
//! (undoable, saved atomically), and the live animal is rebuilt from the
//! edited anatomy by [`FaunaEditPlugin`] (headless, in [`crate::edit`]);
//! when an edit changes which ellipsoids exist, the skin regrows on a
//! background task while the UI keeps running. The skin brush (§3.7) paints
//! spring constants, anchor lengths and rest offsets onto the skin points
//! under a click; strokes are kept in the skin file, and the skin shown is
//! the grown one with them applied, so a stroke shows at once.
//!
//! Add [`FaunaEditorPlugin`] after `FaunaPlugins::default().with_debug_layers()`,
//! and insert an [`Editor`] naming the animal's spec; the `editor` example
//! does. [`picking`] handles clicks in the 3D view, `panel` the window.

mod panel;
pub mod picking;

use crate::edit::{Editor, FaunaEditPlugin};

use crate::components::{AnimalBackend, Backend};
use bevy::ecs::prelude::*;
use bevy::gizmos::AppGizmoBuilder;
use bevy::gizmos::config::{GizmoConfig, GizmoConfigGroup, GizmoLineConfig};
use bevy::input::ButtonInput;
use bevy::input::keyboard::KeyCode;
use bevy::prelude::{App, Plugin, PostUpdate, Update};
use bevy::reflect::Reflect;
use bevy_egui::{EguiPlugin, EguiPrimaryContextPass};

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
        app.add_systems(
            Update,
            (picking::pick, shortcuts, edit_on_the_cpu).run_if(on),
        )
        .add_systems(EguiPrimaryContextPass, panel::panel.run_if(on))
        .add_systems(
            PostUpdate,
            picking::highlight
                .run_if(on)
                .after(bevy::transform::TransformSystems::Propagate),
        );
    }
}

/// The animal being edited moves on the CPU ([`Backend::Cpu`]): the brush
/// and picking read its skin's points, which a skin moving on the GPU
/// does not keep on the CPU. (Its [`AnimalBackend`] is set; put another
/// back once editing is done.)
fn edit_on_the_cpu(
    editor: bevy::prelude::Res<Editor>,
    backends: bevy::prelude::Query<&AnimalBackend>,
    mut commands: bevy::prelude::Commands,
) {
    let Some(animal) = editor.animal else {
        return;
    };
    if backends.get(animal).map_or(true, |b| b.0 != Backend::Cpu)
        && let Ok(mut e) = commands.get_entity(animal)
    {
        e.try_insert(AnimalBackend(Backend::Cpu));
    }
}

/// The gizmo group of the selection outline.
#[derive(Default, Reflect, GizmoConfigGroup)]
pub struct SelectionGizmos;

/// Ctrl+Z undo, Ctrl+Shift+Z or Ctrl+Y redo, Ctrl+S save.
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
