//! Picking in the 3D view: a click selects the ellipsoid's part (or, with
//! the brush on, places the brush on the posed skin), and the selection is
//! outlined.

use super::SelectionGizmos;
use crate::anatomy::Tissue;
use crate::components::{AnimalRig, RigSkin, RigState, SkinMotion, SkinVertices};
use crate::edit::{Editor, Selection};
use bevy::ecs::prelude::*;
use bevy::input::ButtonInput;
use bevy::input::mouse::MouseButton;
use bevy::math::{Isometry3d, Quat, Vec2, Vec3};
use bevy::prelude::{Camera, Color, Gizmos, GlobalTransform};
use bevy::window::{PrimaryWindow, Window};
use bevy_egui::EguiContexts;

/// An animal as the picking systems see it.
type Rig<'a> = (
    &'a AnimalRig,
    &'a RigState,
    Option<&'a RigSkin>,
    &'a GlobalTransform,
);

/// The name of the part owning the ellipsoid `tag`.
fn owner(a: &crate::anatomy::Anatomy, tag: &crate::anatomy::EllipsoidTag) -> String {
    match tag.tissue {
        Tissue::Bone => a.bones[tag.component as usize].name.clone(),
        Tissue::Muscle | Tissue::Tendon => a.muscles[tag.component as usize].name.clone(),
        Tissue::Stuffing => a.stuffings[tag.component as usize].name.clone(),
    }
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
pub(super) fn pick(
    mut editor: ResMut<Editor>,
    mut contexts: EguiContexts,
    buttons: Res<ButtonInput<MouseButton>>,
    window: Query<&Window, With<PrimaryWindow>>,
    cameras: Query<(&Camera, &GlobalTransform)>,
    rigs: Query<Rig>,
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
    let Ok((rig, state, skin, animal_at)) = rigs.get(entity) else {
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
        let hit = skin
            .and_then(|s| skins.get(s.entity()).ok())
            .and_then(|(v, m)| v.skin.ray_hit(&m.state.positions, origin, dir));
        if let Some((_, at)) = hit {
            editor.brush.stroke.center = at.into();
            editor.brush.placed = true;
        }
        return;
    }
    let tags = rig.anatomy.ellipsoid_tags();
    let best = state
        .present
        .ellipsoids
        .iter()
        .enumerate()
        .filter_map(|(i, e)| hit(e, origin, dir).map(|t| (i, t)))
        .min_by(|a, b| a.1.total_cmp(&b.1));
    editor.selection = match best {
        Some((i, _)) => Selection::Part(owner(&rig.anatomy, &tags[i])),
        None => Selection::None,
    };
}

/// The selected part's ellipsoids, outlined; with the brush placed, the
/// skin points it covers, marked where they are now.
pub(super) fn highlight(
    editor: Res<Editor>,
    rigs: Query<Rig>,
    skins: Query<(&SkinVertices, &SkinMotion)>,
    mut gizmos: Gizmos<SelectionGizmos>,
) {
    let Some((rig, state, skin, at)) = editor.animal.and_then(|e| rigs.get(e).ok()) else {
        return;
    };
    if editor.brush.on
        && editor.brush.placed
        && let Some((v, m)) = skin.and_then(|s| skins.get(s.entity()).ok())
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
    for (tag, e) in tags.iter().zip(&state.present.ellipsoids) {
        if owner(&rig.anatomy, tag) != *name {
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
