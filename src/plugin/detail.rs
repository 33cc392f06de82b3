//! Level of detail for the skin (issue 14): an animal small on screen
//! relaxes with fewer iterations and moves its skin less often, one no
//! camera sees skips its skin's work entirely. Not in the paper; its §3.8
//! loop is unchanged, only how often it runs.
//!
//! Levels never pop: every level, 0 iterations included, carries each
//! point's relaxed position in its ellipsoid's frame from frame to frame
//! (step 6), so fewer iterations leave the skin where it was relaxed and
//! more converge from there. A skin that moves only every few frames
//! reprojects from the same state when its turn comes, so it lags its
//! anatomy by those frames and no more. An unseen animal keeps the state
//! it had when last seen, valid in its anchors' frames whatever the pose
//! since, and catches up in its first seen frame.

use super::FaunaSettings;
use super::components::*;
use bevy::camera::{Camera, Projection};
use bevy::ecs::prelude::*;
use bevy::math::Vec3;
use bevy::reflect::Reflect;
use bevy::time::Time;
use bevy::transform::components::GlobalTransform;

/// Relaxation by screen size: put it in [`FaunaSettings::lod`] (off by
/// default), or on one animal as an [`AnimalLod`].
#[derive(Clone, Debug, PartialEq, Reflect)]
pub struct LevelOfDetail {
    /// `(fraction of the view's height, iterations)`, largest fraction
    /// first: an animal at least that tall on screen relaxes with at most
    /// that many iterations (its settings' own number when fewer); one
    /// smaller than every entry is only reprojected (0 iterations, about
    /// what linear-blend skinning costs).
    pub levels: Vec<(f32, u32)>,
    /// `(fraction of the view's height, frames)`, largest fraction first:
    /// an animal smaller than that fraction moves its skin once every that
    /// many frames (the last entry it is smaller than), the herd's turns
    /// spread evenly over the frames; its anatomy still moves every frame,
    /// and the skin catches up with it on its turn. Empty: every frame.
    /// The fewer frames a skin is worked on, the less its mesh is sent to
    /// the GPU too.
    pub intervals: Vec<(f32, u32)>,
    /// An animal must grow this factor past a level's size to move up to
    /// it (and shrink as much below to move down): no flicker between two
    /// levels at the boundary.
    pub hysteresis: f32,
    /// Whether an animal no camera sees skips its skin's work (and shows
    /// its last relaxed skin when seen again, caught up at once).
    pub cull_unseen: bool,
}

impl Default for LevelOfDetail {
    fn default() -> Self {
        Self {
            levels: vec![(0.25, u32::MAX), (0.08, 2), (0.02, 1)],
            // Below 12 % of the view's height (86 pixels of 720) every
            // other frame, down to every fourth below 3 %: a frame's
            // motion there is about a pixel.
            intervals: vec![(0.12, 2), (0.06, 3), (0.03, 4)],
            hysteresis: 1.15,
            cull_unseen: true,
        }
    }
}

impl LevelOfDetail {
    /// The iterations for an animal `fraction` of the view's height tall,
    /// whose level was `previous` iterations (`None`: first frame), under
    /// settings of `full` iterations.
    pub fn iterations(&self, full: u32, fraction: f32, previous: Option<u32>) -> u32 {
        let plain = |f: f32| {
            self.levels
                .iter()
                .find(|(at, _)| f >= *at)
                .map_or(0, |(_, it)| *it)
                .min(full)
        };
        self.banded(plain, fraction, previous.map(|p| p.min(full)))
    }

    /// The frames between skin moves for an animal `fraction` of the
    /// view's height tall whose interval was `previous` (`None`: first
    /// frame); at least 1.
    pub fn interval(&self, fraction: f32, previous: Option<u32>) -> u32 {
        let plain = |f: f32| {
            self.intervals
                .iter()
                .rev()
                .find(|(at, _)| f < *at)
                .map_or(1, |(_, n)| (*n).max(1))
        };
        self.banded(plain, fraction, previous.map(|p| p.max(1)))
    }

    /// `plain(fraction)`, a step function of the size either way up, but
    /// moved off `previous` only once past the band around the boundary:
    /// the sizes `hysteresis` times smaller and larger must both give a
    /// value on the same side of `previous`, and the nearer of the two is
    /// taken (no flicker between two levels at the boundary).
    fn banded(&self, plain: impl Fn(f32) -> u32, fraction: f32, previous: Option<u32>) -> u32 {
        let here = plain(fraction);
        let Some(previous) = previous else {
            return here;
        };
        if here == previous {
            return here;
        }
        let h = self.hysteresis.max(1.0);
        let (a, b) = (plain(fraction / h), plain(fraction * h));
        let past = |v: u32| (v > previous) == (here > previous) && v != previous;
        if past(a) && past(b) {
            if a.abs_diff(previous) <= b.abs_diff(previous) {
                a
            } else {
                b
            }
        } else {
            previous
        }
    }
}

/// One animal's level of detail, overriding [`FaunaSettings::lod`]: `None`
/// relaxes it fully whatever its size.
#[derive(Component, Reflect, Clone, Debug, Default, PartialEq)]
#[reflect(Component)]
pub struct AnimalLod(pub Option<LevelOfDetail>);

/// On a skin entity under level of detail (derived, each frame): its
/// iterations, whether a camera sees it and whether its skin moves this
/// frame.
#[derive(Component, Reflect, Clone, Copy, Debug, PartialEq)]
#[reflect(Component)]
pub struct SkinDetail {
    /// Iterations this frame.
    pub iterations: u32,
    /// Whether any active camera's view holds the animal's bounds.
    pub seen: bool,
    /// Frames between its skin's moves ([`LevelOfDetail::intervals`]).
    pub interval: u32,
    /// Whether its skin is worked on this frame: seen, and its turn.
    pub moves: bool,
    /// Seconds since its skin last moved, this frame's included (what a
    /// jiggle steps by on its turn).
    pub elapsed: f32,
    /// Its place in the herd's turns (the order level of detail first
    /// reached it): a skin moves in the frames whose count, plus this, an
    /// interval divides.
    pub turn: u32,
}

impl SkinDetail {
    /// Whether its skin's work waits this frame (unseen, or not its turn).
    pub fn waits(this: Option<&Self>) -> bool {
        this.is_some_and(|d| !d.moves)
    }
}

/// How large a sphere looks from each active camera: the largest fraction
/// of a view's height it spans, and whether any view holds it. No camera:
/// `None`.
pub fn view_size<'a>(
    center: Vec3,
    radius: f32,
    cameras: impl Iterator<Item = (&'a GlobalTransform, &'a Projection)>,
) -> Option<(f32, bool)> {
    let mut out: Option<(f32, bool)> = None;
    for (at, projection) in cameras {
        let eye = at.translation();
        let forward = at.forward().as_vec3();
        let to = center - eye;
        let distance = to.length();
        let (fraction, seen) = match projection {
            Projection::Perspective(p) => {
                let half = (p.fov * 0.5).max(1e-3);
                let fraction = if distance > radius {
                    radius / (distance * half.tan())
                } else {
                    1.0
                };
                // The view cone around its diagonal, widened by the
                // sphere's angular radius.
                let diagonal = (half.tan() * (1.0 + p.aspect_ratio * p.aspect_ratio).sqrt()).atan();
                let angle = if distance > 1e-6 {
                    (to / distance).dot(forward).clamp(-1.0, 1.0).acos()
                } else {
                    0.0
                };
                let spread = if distance > radius {
                    (radius / distance).asin()
                } else {
                    std::f32::consts::PI
                };
                (fraction, angle <= diagonal + spread)
            }
            Projection::Orthographic(o) => {
                let h = (o.area.height() * o.scale).abs().max(1e-6);
                (2.0 * radius / h, to.dot(forward) + radius >= 0.0)
            }
            // Unknown projections: as if near and seen.
            Projection::Custom(_) => (1.0, true),
        };
        let (f, s) = out.unwrap_or((0.0, false));
        out = Some((f.max(fraction), s || seen));
    }
    out
}

/// Chooses each skin's [`SkinDetail`] from the cameras (before
/// reprojection); takes it off when level of detail does not apply.
#[expect(
    clippy::too_many_arguments,
    reason = "a Bevy system: each argument is one query or resource"
)]
pub(crate) fn choose_detail(
    mut skins: Query<(
        Entity,
        &SkinOf,
        Option<&mut SkinDetail>,
        Option<&bevy::camera::visibility::ViewVisibility>,
    )>,
    animals: Query<(
        &RigState,
        &GlobalTransform,
        Option<&AnimalLod>,
        Option<&AnimalRelax>,
    )>,
    cameras: Query<(&GlobalTransform, &Projection, Option<&Camera>)>,
    settings: Res<FaunaSettings>,
    time: Res<Time>,
    mut frame: Local<u32>,
    mut turns: Local<u32>,
    mut commands: Commands,
) {
    *frame = frame.wrapping_add(1);
    let active = || {
        cameras
            .iter()
            .filter(|(_, _, c)| c.is_none_or(|c| c.is_active))
            .map(|(t, p, _)| (t, p))
    };
    for (skin, of, mut detail, visibility) in &mut skins {
        let Ok((rig, at, lod, relax)) = animals.get(of.0) else {
            continue;
        };
        let lod = match lod {
            Some(l) => l.0.as_ref(),
            None => settings.lod.as_ref(),
        };
        // The bounds only with a level of detail: a sweep over every
        // ellipsoid of every skin, on one thread, each frame.
        let sized = lod
            .map(|lod| (lod, rig.present.bounds()))
            .filter(|(_, (lo, hi))| lo.is_finite() && hi.is_finite())
            .and_then(|(lod, (lo, hi))| {
                let scale = at.compute_transform().scale.abs().max_element();
                let center = at.transform_point((lo + hi) * 0.5);
                view_size(center, (hi - lo).length() * 0.5 * scale, active()).map(|v| (lod, v))
            });
        let Some((lod, (fraction, seen))) = sized else {
            if detail.is_some() {
                commands.entity(skin).remove::<SkinDetail>();
            }
            continue;
        };
        let full = relax.map_or(&settings.relax, |r| &r.0).iterations;
        let before = detail.as_deref().copied();
        // Seen by a camera now (the view-cone test), or by any view last
        // frame as Bevy's visibility found it: its shadow in a light's
        // view counts.
        let seen = seen || visibility.is_some_and(|v| v.get()) || !lod.cull_unseen;
        let interval = lod.interval(fraction, before.map(|d| d.interval));
        let turn = before.map_or_else(
            || {
                *turns = turns.wrapping_add(1);
                *turns
            },
            |d| d.turn,
        );
        let waited = before.map_or(0.0, |d| if d.moves { 0.0 } else { d.elapsed });
        // Its turn, or the first frame it is seen (again): caught up at
        // once. A changed interval's next turn comes within the new one.
        let due = before.is_none_or(|d| !d.seen) || frame.wrapping_add(turn) % interval == 0;
        let next = SkinDetail {
            iterations: lod.iterations(full, fraction, before.map(|d| d.iterations)),
            seen,
            interval,
            moves: seen && due,
            elapsed: waited + time.delta_secs(),
            turn,
        };
        match detail.as_deref_mut() {
            Some(d) if *d != next => *d = next,
            Some(_) => {}
            None => {
                commands.entity(skin).insert(next);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::camera::{OrthographicProjection, PerspectiveProjection};
    use bevy::transform::components::Transform;

    #[test]
    fn levels_follow_size_with_a_band_against_flicker() {
        let lod = LevelOfDetail::default();
        assert_eq!(lod.iterations(4, 0.5, None), 4);
        assert_eq!(lod.iterations(4, 0.1, None), 2);
        assert_eq!(lod.iterations(4, 0.03, None), 1);
        assert_eq!(lod.iterations(4, 0.001, None), 0);
        // Never more than the settings give.
        assert_eq!(lod.iterations(1, 0.5, None), 1);
        // Just past a boundary: the level holds until past the band.
        assert_eq!(lod.iterations(4, 0.081, Some(1)), 1);
        assert_eq!(lod.iterations(4, 0.08 * 1.2, Some(1)), 2);
        assert_eq!(lod.iterations(4, 0.079, Some(2)), 2);
        assert_eq!(lod.iterations(4, 0.08 / 1.2, Some(2)), 1);
        // A jump across several levels lands on the new size's level.
        assert_eq!(lod.iterations(4, 0.001, Some(4)), 0);
    }

    #[test]
    fn intervals_follow_size_with_a_band_against_flicker() {
        let lod = LevelOfDetail::default();
        assert_eq!(lod.interval(0.5, None), 1);
        assert_eq!(lod.interval(0.1, None), 2);
        assert_eq!(lod.interval(0.05, None), 3);
        assert_eq!(lod.interval(0.001, None), 4);
        // Just past a boundary: the interval holds until past the band.
        assert_eq!(lod.interval(0.119, Some(1)), 1);
        assert_eq!(lod.interval(0.12 / 1.2, Some(1)), 2);
        assert_eq!(lod.interval(0.121, Some(2)), 2);
        assert_eq!(lod.interval(0.12 * 1.2, Some(2)), 1);
        // Across several: the new size's, nearest the old one's side.
        assert_eq!(lod.interval(0.001, Some(1)), 4);
        assert_eq!(lod.interval(0.9, Some(4)), 1);
        // None asked for, or a nonsense 0: every frame.
        let every = LevelOfDetail {
            intervals: vec![(0.5, 0)],
            ..LevelOfDetail::default()
        };
        assert_eq!(every.interval(0.1, None), 1);
        let none = LevelOfDetail {
            intervals: Vec::new(),
            ..LevelOfDetail::default()
        };
        assert_eq!(none.interval(0.001, Some(4)), 1);
    }

    #[test]
    fn view_size_is_the_fraction_of_the_view_and_seen_in_front_only() {
        let perspective = Projection::Perspective(PerspectiveProjection {
            fov: std::f32::consts::FRAC_PI_2,
            aspect_ratio: 1.0,
            ..Default::default()
        });
        let eye = GlobalTransform::from(Transform::from_xyz(0.0, 0.0, 10.0));
        // Looking down −Z at a sphere of radius 1 ten away: tan 45° = 1.
        let (f, seen) = view_size(Vec3::ZERO, 1.0, [(&eye, &perspective)].into_iter()).unwrap();
        assert!((f - 0.1).abs() < 1e-5, "{f}");
        assert!(seen);
        // Behind the camera: not seen.
        let (_, seen) = view_size(
            Vec3::new(0.0, 0.0, 20.0),
            1.0,
            [(&eye, &perspective)].into_iter(),
        )
        .unwrap();
        assert!(!seen);
        // Just outside the view's corner, but its radius reaches in.
        let (_, seen) = view_size(
            Vec3::new(11.0, 11.0, 0.0),
            1.0,
            [(&eye, &perspective)].into_iter(),
        )
        .unwrap();
        assert!(seen);
        let ortho = Projection::Orthographic(OrthographicProjection::default_3d());
        let (f, _) = view_size(Vec3::ZERO, 1.0, [(&eye, &ortho)].into_iter()).unwrap();
        assert!(f.is_finite() && f > 0.0);
        assert!(view_size(Vec3::ZERO, 1.0, std::iter::empty()).is_none());
    }
}
