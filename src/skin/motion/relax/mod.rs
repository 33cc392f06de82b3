//! Skin adjustment during motion (paper §3.8): reproject every skin point
//! from its ellipsoid's new frame, relax it against its neighbours and its
//! virtual anchor (eq. 16–17), store it back in the ellipsoid frame.

mod reproject;
mod settings;
mod simd;
mod sleep;
mod springs;
#[cfg(test)]
mod tests;

use crate::anatomy::{Anatomy, SegmentId};
use crate::ellipsoid::{PlacedEllipsoid, closest_point};
use crate::skin::Skin;
use crate::skin::Workers;
use crate::skin::parallel::fill_parts;
use bevy::math::{Affine3A, DVec3, Vec3, Vec3A};
use bevy::reflect::Reflect;

pub use reproject::PLACE_CHUNK;
use reproject::{FollowGroup, FollowGroups, Placing, put_offset};
pub use settings::{CHEBYSHEV_MARGIN, RelaxSettings, SHARED_SWEEP_POINTS, SpringSum, SweepOrder};
pub use springs::SpringTable;
#[cfg(feature = "render")]
pub(crate) use springs::greedy_colors;
use springs::{Colored, Pass, Sweep, inv_sqrt};

/// The moving state of one skin: where every point is now, in the animal
/// frame and in its anchor ellipsoid's frame (parameterised by the axes).
/// Buffers are reused from frame to frame: stepping allocates nothing.
///
/// # Example
/// A frame of the paper's two-armed structure with its elbow bent, without
/// an app (the plugin does this for every animal, `FaunaSystems::Skin`):
/// ```no_run
/// # use bevy_fauna::prelude::*;
/// use bevy_fauna::anatomy::AnatomyState;
/// use bevy_fauna::skin::{SkinParams, SkinState, grow};
/// let parts = AnimalParts::load("assets/animals/two_armed/two_armed.animal.ron")?;
/// let anatomy = Anatomy::try_from(&parts)?;
/// let (skin, _) = grow(&anatomy, &SkinParams::default())?;
/// let mut state = SkinState::new(&skin, &anatomy);
/// let mut pose = anatomy.rest_pose();
/// let elbow = anatomy.tree.find("l_lower_arm").expect("a segment of the file");
/// pose.set(elbow, bevy::math::Quat::from_rotation_x(1.2));
/// let placed = AnatomyState::new(&anatomy, &pose);
/// state.step(&skin, &placed.ellipsoids, &RelaxSettings::default());
/// assert!(state.nan_count() == 0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Clone, Debug, Default, PartialEq, Reflect)]
pub struct SkinState {
    /// Present positions, animal frame.
    pub positions: Vec<Vec3>,
    /// Before the first [`Self::store_local`]: each point's position in
    /// its anchor ellipsoid's frame divided by its axes (§3.8), the virtual
    /// anchors. After it the state is carried as `carried` (see
    /// [`Self::local`]).
    #[reflect(ignore)]
    initial: Vec<Vec3>,
    /// Per point, its position at the last [`Self::store_local`] less that
    /// frame's follow offset, in the animal frame; with `stored`, the
    /// anchor frames it was in: §3.8's local positions are
    /// `stored[slot] · carried` ([`Self::local`]). Kept so, reprojection
    /// maps a point with one matrix per ellipsoid made from both frames
    /// (`to_world · stored`), and storing is a subtraction.
    #[reflect(ignore)]
    carried: Vec<Vec3A>,
    /// Per anchor ellipsoid at the last store (`stored_anchors`), animal
    /// frame → parameterised.
    #[reflect(ignore)]
    stored: Vec<Affine3A>,
    #[reflect(ignore)]
    stored_anchors: Vec<u32>,
    /// Present vertex normals.
    pub normals: Vec<Vec3>,
    /// Root-mean-square displacement of each relaxation iteration of the
    /// last frame.
    pub residuals: Vec<f32>,
    /// Per segment, the ellipsoids of it and its neighbours (collision).
    nearby: Vec<Vec<u32>>,
    /// Per ellipsoid, the segment it moves with.
    ellipsoid_segment: Vec<SegmentId>,
    /// Which points sleep this frame.
    #[reflect(ignore)]
    sleep: sleep::Sleep,
    /// Points relaxed in the last frame.
    awake: usize,
    /// Per segment, an ellipsoid rigid with it (a bone or stuffing) and its
    /// rest animal → ellipsoid map: the segment's motion from rest, read
    /// from the placed ellipsoids ([`Skin::follow`]).
    #[reflect(ignore)]
    follow_ref: Vec<Option<(u32, bevy::math::Isometry3d)>>,
    /// The crease planes held by [`RelaxSettings::contact`].
    #[reflect(ignore)]
    creases: super::contact::Creases,
    /// Points put back by crease contact in the last frame.
    held: usize,
    /// The bones each point of a model's own mesh keeps its distance from
    /// ([`RelaxSettings::tissue_floor`]).
    #[reflect(ignore)]
    floor: super::floor::TissueFloor,
    /// Points put back on their tissue floor in the last frame.
    floored: usize,
    /// The rest offsets of Delta Mush ([`RelaxSettings::mush`]), made on
    /// first use.
    #[reflect(ignore)]
    mush: Option<super::mush::DeltaMush>,
    /// The portable loops of reprojection and normals even where the CPU
    /// has the SIMD ones: the last relaxation's [`RelaxSettings::simd`]
    /// was off.
    portable: bool,
    /// The last relaxation's final sweep left every normal, and nothing
    /// has moved since (see [`Self::refresh_normals`]).
    normals_fresh: bool,
    /// Per-frame buffers, reused from frame to frame.
    #[reflect(ignore)]
    scratch: Scratch,
}

/// [`SkinState`]'s per-frame buffers: derived from the pose and the
/// positions every frame, kept only so a frame allocates nothing.
#[derive(Clone, Debug, Default, PartialEq)]
struct Scratch {
    /// Per anchor ellipsoid, `to_world · stored` (this frame).
    carry: Vec<Affine3A>,
    /// Virtual anchors in the animal frame for the present pose.
    virtual_world: Vec<Vec3A>,
    /// Positions while relaxing (16-byte lanes), and the next iterate.
    work: Vec<Vec3A>,
    next: Vec<Vec3A>,
    /// Per point, 1 (the literal sum's factor).
    ones: Vec<f32>,
    /// The iterate before the present one, and the plain Jacobi step that
    /// the present one was extrapolated from (Chebyshev).
    older: Vec<Vec3A>,
    plain: Vec<Vec3A>,
    /// Per point, the summed spring displacements of one iteration.
    acc: Vec<Vec3A>,
    /// Per anchor ellipsoid ([`SpringTable::anchor_ellipsoids`]),
    /// parameterised → animal frame (this frame).
    to_world: Vec<Affine3A>,
    /// Per segment, its motion from rest (this frame).
    segment_motion: Vec<Affine3A>,
    /// Per point, the [`Skin::follow`] offset of this frame (empty without).
    offset: Vec<Vec3A>,
    /// Per segment, its rigid motion from rest (this frame), where known.
    motion: Vec<Option<bevy::math::Isometry3d>>,
    /// Delta Mush's buffers ([`RelaxSettings::mush`]).
    mush_scratch: super::mush::MushScratch,
    /// Per triangle, its area-weighted normal (the SIMD normals' scratch).
    faces: Vec<Vec3A>,
}

impl SkinState {
    /// The rest state of `skin` on `anatomy` (the anatomy it was grown or
    /// bound on). Each frame then: [`Self::reproject`] (or
    /// [`Self::reproject_on`]), [`Self::relax`], [`Self::store_local`],
    /// [`Self::mush`] and [`Self::refresh_normals`], or [`Self::step`] for
    /// all of them.
    pub fn new(skin: &Skin, anatomy: &Anatomy) -> Self {
        let n = skin.len();
        let tags = anatomy.ellipsoid_tags();
        let tree = &anatomy.tree;
        let nearby = (0..tree.len())
            .map(|s| {
                let s = SegmentId(s as u32);
                let seg = tree.get(s);
                tags.iter()
                    .enumerate()
                    .filter(|(_, t)| {
                        t.segment == s
                            || Some(t.segment) == seg.parent
                            || seg.children.contains(&t.segment)
                    })
                    .map(|(i, _)| i as u32)
                    .collect()
            })
            .collect();
        let rest = crate::anatomy::AnatomyState::new(anatomy, &anatomy.rest_pose());
        let follow_ref = (0..tree.len())
            .map(|s| {
                tags.iter()
                    .position(|t| {
                        t.segment.index() == s
                            && matches!(
                                t.tissue,
                                crate::anatomy::Tissue::Bone | crate::anatomy::Tissue::Stuffing
                            )
                    })
                    .and_then(|e| rest.ellipsoids.get(e).map(|r| (e as u32, r.to_local)))
            })
            .collect();
        let mut state = Self {
            scratch: Scratch {
                virtual_world: vec![Vec3A::ZERO; n],
                ..Default::default()
            },
            creases: super::contact::Creases::new(skin, anatomy),
            held: 0,
            floor: super::floor::TissueFloor::new(skin, anatomy),
            floored: 0,
            mush: None,
            follow_ref,
            positions: skin.rest_positions.clone(),
            initial: skin.virtual_anchor.clone(),
            normals: vec![Vec3::Y; n],
            residuals: Vec::new(),
            sleep: sleep::Sleep::new(skin, anatomy),
            nearby,
            ellipsoid_segment: tags.iter().map(|t| t.segment).collect(),
            carried: Vec::new(),
            stored: Vec::new(),
            stored_anchors: Vec::new(),
            portable: false,
            normals_fresh: false,
            awake: n,
        };
        state.compute_normals(skin);
        state
    }

    /// Step 4 (§3.8): each point's last local position mapped to the animal
    /// frame with its ellipsoid's new matrix; virtual anchors likewise.
    pub fn reproject(&mut self, skin: &Skin, ellipsoids: &[PlacedEllipsoid]) {
        self.reproject_with(skin, ellipsoids, None);
    }

    /// [`Self::reproject`] with the points shared among `workers` in runs
    /// of [`PLACE_CHUNK`]: for one large animal alone, as
    /// [`Self::relax_on`]. The same positions bit for bit.
    pub fn reproject_on(
        &mut self,
        skin: &Skin,
        ellipsoids: &[PlacedEllipsoid],
        workers: &dyn Workers,
    ) {
        self.reproject_with(skin, ellipsoids, Some(workers));
    }

    /// [`Self::reproject`], the points placed by `workers` if any.
    fn reproject_with(
        &mut self,
        skin: &Skin,
        ellipsoids: &[PlacedEllipsoid],
        workers: Option<&dyn Workers>,
    ) {
        self.normals_fresh = false;
        let table = SpringTable::of(skin);
        let table = &*table;
        // One affine map per anchor ellipsoid (axes folded in): 9
        // multiply-adds a point instead of a scale and a quaternion
        // rotation, and no map for ellipsoids no point uses.
        self.scratch.to_world.clear();
        self.scratch.to_world.extend(table.anchors.iter().map(|&e| {
            let e = &ellipsoids[e as usize];
            Affine3A::from_scale_rotation_translation(
                e.axes,
                e.to_world.rotation,
                e.to_world.translation.into(),
            )
        }));
        let n = skin.len();
        self.scratch.virtual_world.resize(n, Vec3A::ZERO);
        // The model's own share of its segments' motion ([`Skin::follow`]),
        // first: `Σ β S_k r`, added to the point and its virtual anchor
        // below and kept to be taken off again in `store_local`.
        let follows = !table.follow.is_empty() && skin.follow_first.len() == n + 1;
        self.scratch.segment_motion.clear();
        if !follows {
            self.scratch.offset.clear();
        } else if self.scratch.offset.len() != n {
            self.scratch.offset.clear();
            self.scratch.offset.resize(n, Vec3A::ZERO);
        } else {
            // The points without terms (the others are all written below).
            for &i in &table.follow.bare {
                self.scratch.offset[i as usize] = Vec3A::ZERO;
            }
        }
        if follows {
            self.observe_segments(ellipsoids);
            self.scratch
                .segment_motion
                .extend(self.scratch.motion.iter().map(|m| match m {
                    Some(m) => {
                        Affine3A::from_rotation_translation(m.rotation, m.translation.into())
                    }
                    None => Affine3A::IDENTITY,
                }));
            table.follow.apply(
                &self.scratch.segment_motion,
                &mut self.scratch.offset,
                !self.portable,
            );
        }
        // Points carried from the last store: one matrix per ellipsoid
        // from the frame they were stored in to this one.
        let carried = self.carried.len() == n && self.stored.len() == self.stored_anchors.len();
        if carried {
            self.scratch.carry.clear();
            let (old, stored) = (&self.stored_anchors, &self.stored);
            if *old == table.anchors {
                // (As always but after an edit: no search.)
                self.scratch.carry.extend(
                    self.scratch
                        .to_world
                        .iter()
                        .zip(stored)
                        .map(|(w, s)| *w * *s),
                );
            } else {
                self.scratch
                    .carry
                    .extend(
                        table
                            .anchors
                            .iter()
                            .zip(&self.scratch.to_world)
                            .map(|(e, w)| {
                                // An anchor new since the store (an edit): the point
                                // stays where it was stored.
                                match old.binary_search(e) {
                                    Ok(k) => *w * stored[k],
                                    Err(_) => Affine3A::IDENTITY,
                                }
                            }),
                    );
            }
        }
        let placing = Placing {
            to_world: &self.scratch.to_world,
            slot: &table.slot,
            carry: &self.scratch.carry,
            carried: &self.carried,
            initial: &self.initial,
            virtual_anchor: &skin.virtual_anchor[..n],
            offset: &self.scratch.offset,
        };
        let (virtual_world, positions) = (
            &mut self.scratch.virtual_world[..n],
            &mut self.positions[..n],
        );
        // Fused multiply-adds where the CPU has them (the portable loop
        // otherwise, or with `RelaxSettings::simd` off last frame).
        let (fma, form) = (!self.portable, (carried, follows));
        match workers {
            // Each point alone: runs of points shared out, the same bits.
            Some(w) if n > PLACE_CHUNK => {
                let parts = (positions.chunks_mut(PLACE_CHUNK))
                    .zip(virtual_world.chunks_mut(PLACE_CHUNK))
                    .enumerate()
                    .map(|(k, (p, v))| (k * PLACE_CHUNK, p, v))
                    .collect();
                fill_parts(w, parts, |(start, p, v)| {
                    placing.from(start).place_as(form, fma, p, v);
                });
            }
            _ => placing.place_as(form, fma, positions, virtual_world),
        }
        self.sleep.observe(ellipsoids);
    }

    /// Each segment's motion from rest, read from a rigid ellipsoid of it
    /// (`None` for a segment with neither bone nor stuffing).
    /// Segment `k`'s motion from rest this frame, as the follow terms read
    /// it (the identity for a segment without a bone or stuffing to observe
    /// it by): for the GPU passes, which get it as a matrix per frame.
    #[cfg(feature = "render")]
    pub(crate) fn segment_motion(&self, ellipsoids: &[PlacedEllipsoid], k: usize) -> Affine3A {
        match self.follow_ref.get(k).and_then(Option::as_ref) {
            Some((e, rest_local)) => match ellipsoids.get(*e as usize) {
                Some(e) => {
                    let m = e.to_world * *rest_local;
                    Affine3A::from_rotation_translation(m.rotation, m.translation.into())
                }
                None => Affine3A::IDENTITY,
            },
            None => Affine3A::IDENTITY,
        }
    }

    fn observe_segments(&mut self, ellipsoids: &[PlacedEllipsoid]) {
        self.scratch.motion.clear();
        self.scratch.motion.extend(self.follow_ref.iter().map(|r| {
            let (e, rest_local) = r.as_ref()?;
            Some(ellipsoids.get(*e as usize)?.to_world * *rest_local)
        }));
    }

    /// Crease contact ([`RelaxSettings::contact`]) on the present
    /// positions.
    fn hold_creases(&mut self, ellipsoids: &[PlacedEllipsoid]) {
        self.observe_segments(ellipsoids);
        self.held = self
            .creases
            .apply(&self.scratch.motion, &mut self.positions);
    }

    /// How many points crease contact put back in the last frame
    /// ([`RelaxSettings::contact`]).
    pub fn held_count(&self) -> usize {
        self.held
    }

    /// What follows the sweeps: crease contact and the tissue floor, as
    /// `settings` ask.
    fn hold(&mut self, skin: &Skin, ellipsoids: &[PlacedEllipsoid], settings: &RelaxSettings) {
        self.hold_floor(skin, ellipsoids, settings);
        if settings.contact {
            self.hold_creases(ellipsoids);
            self.normals_fresh = false;
        }
    }

    /// The tissue floor ([`RelaxSettings::tissue_floor`]) on the present
    /// positions.
    fn hold_floor(
        &mut self,
        skin: &Skin,
        ellipsoids: &[PlacedEllipsoid],
        settings: &RelaxSettings,
    ) {
        self.floored = 0;
        if settings.tissue_floor && !self.floor.is_empty() {
            self.observe_segments(ellipsoids);
            self.floored = self
                .floor
                .apply(skin, &self.scratch.motion, &mut self.positions);
            if self.floored > 0 {
                self.normals_fresh = false;
            }
        }
    }

    /// How many points the tissue floor put back in the last frame
    /// ([`RelaxSettings::tissue_floor`]).
    pub fn floored_count(&self) -> usize {
        self.floored
    }

    /// How many points relaxed in the last frame (the rest slept; see
    /// [`RelaxSettings::sleep`]).
    pub fn awake_count(&self) -> usize {
        self.awake
    }

    /// Step 5 (§3.8): `settings.iterations` Jacobi sweeps of eq. 16–17 (each
    /// point reads its neighbours' previous positions). Returns the last
    /// iteration's RMS displacement.
    ///
    /// Per edge, `Dp = k (l_p − l_r)/l_p · P` (eq. 16), with `P` the vector
    /// to the other end. The edge to the virtual anchor has `l_r = 0`, and
    /// no displacement when `l_p = 0`. A compressed skin–skin edge pushes
    /// nothing unless [`RelaxSettings::wrinkles`]. Two coincident skin
    /// points push apart by 1 % of their rest length along their rest-pose
    /// direction (the paper's "small amount in a set direction").
    pub fn relax(
        &mut self,
        skin: &Skin,
        ellipsoids: &[PlacedEllipsoid],
        settings: &RelaxSettings,
    ) -> f32 {
        self.relax_with(skin, ellipsoids, settings, None)
    }

    /// [`Self::relax`] with each Gauss–Seidel sweep shared among
    /// `workers`: blocks of eight points that read nothing another writes
    /// step at once, a run of them at a time. The same positions and
    /// normals bit for bit, on as many cores as `workers` has: for one large
    /// animal alone (a herd shares out whole skins instead, and below
    /// about [`SHARED_SWEEP_POINTS`] waiting for the other threads at every
    /// run costs more than it saves). The residuals may differ in their
    /// last bits (summed in another order). The Jacobi forms (literal sum,
    /// collision) run on this thread.
    pub fn relax_on(
        &mut self,
        skin: &Skin,
        ellipsoids: &[PlacedEllipsoid],
        settings: &RelaxSettings,
        workers: &dyn Workers,
    ) -> f32 {
        self.relax_with(skin, ellipsoids, settings, Some(workers))
    }

    /// [`Self::relax`], with `workers` sharing the sweeps in place.
    fn relax_with(
        &mut self,
        skin: &Skin,
        ellipsoids: &[PlacedEllipsoid],
        settings: &RelaxSettings,
        workers: Option<&dyn Workers>,
    ) -> f32 {
        self.residuals.clear();
        self.held = 0;
        self.portable = !settings.simd;
        self.normals_fresh = false;
        let n = skin.len();
        let iterations = settings.iterations;
        let sleeping = settings.sleep > 0.0 && !settings.collide && iterations > 0;
        let all_awake = if sleeping {
            self.sleep.wake(skin, iterations)
        } else {
            self.sleep.wake_all();
            true
        };
        // Relaxed: within `iterations` springs of a seed; one ring more
        // evaluates its springs (for those inside) without moving.
        self.awake = if all_awake {
            n
        } else {
            self.sleep
                .reach
                .iter()
                .filter(|&&r| r <= iterations)
                .count()
        };
        if self.awake == 0 {
            // All asleep: the reprojected positions stand.
            self.residuals.resize(iterations as usize, 0.0);
            self.hold(skin, ellipsoids, settings);
            return 0.0;
        }
        let table = SpringTable::of(skin);
        let table = &*table;
        if settings.sum == SpringSum::Literal {
            self.scratch.ones.clear();
            self.scratch.ones.resize(n, 1.0);
        }
        // Compressed springs push nothing: their factor is clamped at 0.
        let floor = if settings.wrinkles || skin.compressed_edges_push {
            f32::NEG_INFINITY
        } else {
            0.0
        };
        let settle = settings.sleep * settings.sleep;
        if settings.order == SweepOrder::GaussSeidel
            && settings.sum == SpringSum::Normalized
            && !settings.collide
            && table.colored.order.len() == n
        {
            let last = self.relax_in_place(
                settings,
                table,
                floor,
                sleeping.then_some(settle),
                all_awake,
                workers,
            );
            self.hold(skin, ellipsoids, settings);
            return last;
        }
        self.scratch.work.clear();
        self.scratch
            .work
            .extend(self.positions.iter().map(|&p| Vec3A::from(p)));
        self.scratch.next.resize(n, Vec3A::ZERO);
        // (The normals leave their sums in it.)
        self.scratch.acc.clear();
        self.scratch.acc.resize(n, Vec3A::ZERO);
        let mut last = 0.0;
        let rho = table.rho * CHEBYSHEV_MARGIN;
        let chebyshev = settings.chebyshev
            && settings.sum == SpringSum::Normalized
            && !settings.collide
            && rho > 0.0
            && rho < 0.999;
        let mut omega = 1.0f32;
        // Place in the Chebyshev sequence (0: a plain step next).
        let mut order = 0;
        if chebyshev {
            // Only read after a step has written them (the first, with
            // ω = 1, copies its iterate): sized, not copied.
            self.scratch.older.resize(n, Vec3A::ZERO);
            self.scratch.plain.resize(n, Vec3A::ZERO);
        }
        let pass = Pass {
            table,
            floor,
            sleeping,
            all_awake,
            iterations,
        };
        // ω_{k+1} from ω_k and the place in the sequence.
        let weight = |order: u32, omega: f32| match order {
            0 => 1.0,
            1 => 2.0 / (2.0 - rho * rho),
            _ => 4.0 / (4.0 - rho * rho * omega),
        };
        for iteration in 0..iterations {
            let settle = (iteration + 1 == iterations).then_some(settle);
            let mix = chebyshev.then(|| weight(order, omega));
            let (mut sq, mut mixed) = self.sweep(skin, settings, &pass, settle, mix);
            let r = (sq / n.max(1) as f32).sqrt();
            // Any rise above rounding noise: falls within every frame.
            if chebyshev && order > 1 && r > last + table.noise {
                // The last extrapolation overshot (the springs are not
                // linear): step from its plain Jacobi iterate instead and
                // restart the sequence, so the residual never rises.
                // (`older` may hold this sweep's mix: a restart overwrites
                // it with the plain iterate.)
                std::mem::swap(&mut self.scratch.work, &mut self.scratch.plain);
                order = 0;
                (sq, mixed) = self.sweep(skin, settings, &pass, settle, Some(1.0));
            }
            if chebyshev {
                // q_{k+1} = ω (Jacobi(q_k) − q_{k−1}) + q_{k−1}, written
                // over q_{k−1}.
                omega = weight(order, omega);
                order += 1;
                if mixed {
                    // The sweep wrote it.
                } else if omega == 1.0 {
                    self.scratch.older.copy_from_slice(&self.scratch.next);
                } else {
                    for (old, q) in self.scratch.older.iter_mut().zip(&self.scratch.next) {
                        *old = omega * (*q - *old) + *old;
                    }
                }
                // work: q_{k+1}; older: q_k; plain: Jacobi(q_k).
                std::mem::swap(&mut self.scratch.older, &mut self.scratch.work);
                std::mem::swap(&mut self.scratch.plain, &mut self.scratch.next);
            } else {
                std::mem::swap(&mut self.scratch.work, &mut self.scratch.next);
            }
            if settings.collide {
                self.collide(skin, ellipsoids);
            }
            last = (sq / n.max(1) as f32).sqrt();
            self.residuals.push(last);
        }
        for (p, w) in self.positions.iter_mut().zip(&self.scratch.work) {
            *p = Vec3::from(*w);
        }
        self.hold(skin, ellipsoids, settings);
        last
    }

    /// Step 5 in the Gauss–Seidel order ([`SweepOrder::GaussSeidel`]):
    /// `settings.iterations` sweeps in place (eq. 16–17). `settle`:
    /// sleeping's threshold (squared), for the last sweep to mark settled
    /// points. Returns the last sweep's RMS step.
    fn relax_in_place(
        &mut self,
        settings: &RelaxSettings,
        table: &SpringTable,
        floor: f32,
        settle: Option<f32>,
        all_awake: bool,
        workers: Option<&dyn Workers>,
    ) -> f32 {
        let c = &table.colored;
        let n = c.order.len();
        self.scratch.work.clear();
        self.scratch
            .work
            .extend(self.positions.iter().map(|&p| Vec3A::from(p)));
        let mut last = 0.0;
        // The last sweep leaves the normals where every point steps (no
        // sleeping skin) and nothing moves the points after it.
        let fused =
            all_awake && !settings.contact && c.blocks.has_fans() && self.normals.len() == n;
        // Every sweep in one go where workers share them (settling and the
        // normals are the last one's), else one after another.
        let shared = workers.filter(|_| settings.iterations > 0).and_then(|w| {
            let mut sweep = self.sweep8(c, settings, floor, settle, all_awake, fused);
            c.blocks
                .sweeps_on(&mut sweep, settings.iterations, settings.simd, w)
        });
        if let Some(sums) = shared {
            for sq in sums {
                last = (sq / n.max(1) as f32).sqrt();
                self.residuals.push(last);
            }
            self.normals_fresh = fused;
        } else {
            for iteration in 0..settings.iterations {
                let final_sweep = iteration + 1 == settings.iterations;
                let leave_normals = fused && final_sweep;
                let settle = settle.filter(|_| final_sweep);
                let mut sweep = self.sweep8(c, settings, floor, settle, all_awake, leave_normals);
                let fast = if settings.simd {
                    c.blocks.sweep(&mut sweep)
                } else {
                    None
                };
                let sq = fast.unwrap_or_else(|| c.blocks.sweep_portable(&mut sweep));
                last = (sq / n.max(1) as f32).sqrt();
                self.residuals.push(last);
                self.normals_fresh = leave_normals;
            }
        }
        for (p, w) in self.positions.iter_mut().zip(&self.scratch.work) {
            *p = Vec3::from(*w);
        }
        last
    }

    /// A Gauss–Seidel sweep in place over `work`, in the order of `c`:
    /// settling points below `settle` (squared), leaving the normals with
    /// `normals`.
    fn sweep8<'a>(
        &'a mut self,
        c: &'a Colored,
        settings: &RelaxSettings,
        floor: f32,
        settle: Option<f32>,
        all_awake: bool,
        normals: bool,
    ) -> simd::Sweep8<'a> {
        simd::Sweep8 {
            positions: &mut self.scratch.work,
            virtual_world: &self.scratch.virtual_world,
            ksum: &c.inv_ksum,
            anchor_k: &c.anchor_k,
            next: None,
            gain: settings.over_relaxation,
            mix: None,
            settle: settle.map(|t| (&mut self.sleep.settled[..], t)),
            floor,
            awake: (!all_awake).then_some((&self.sleep.reach[..], settings.iterations)),
            normals: normals.then_some(&mut self.normals[..]),
        }
    }

    /// One Jacobi sweep from `work` into `next`: the summed squared steps,
    /// and whether `older` was overwritten with the Chebyshev iterate
    /// `mix · (next − older) + older` (the SIMD sweep does it in the same
    /// pass; otherwise the caller does).
    fn sweep(
        &mut self,
        skin: &Skin,
        settings: &RelaxSettings,
        pass: &Pass,
        settle: Option<f32>,
        mix: Option<f32>,
    ) -> (f32, bool) {
        let table = pass.table;
        let ksum = match settings.sum {
            SpringSum::Normalized => &table.inv_ksum[..],
            SpringSum::Literal => &self.scratch.ones[..],
        };
        // Eight points at a time where the CPU can (with sleeping skin
        // masked, and blocks of it skipped).
        if settings.simd {
            let mut eight = simd::Sweep8 {
                positions: &mut self.scratch.work,
                virtual_world: &self.scratch.virtual_world,
                ksum,
                anchor_k: &skin.anchor_stiffness,
                next: Some(&mut self.scratch.next),
                gain: 1.0,
                mix: mix.map(|w| (&mut self.scratch.older[..], w)),
                settle: match settle {
                    Some(s) if pass.sleeping => Some((&mut self.sleep.settled[..], s)),
                    _ => None,
                },
                floor: pass.floor,
                awake: (!pass.all_awake).then_some((&self.sleep.reach[..], pass.iterations)),
                normals: None,
            };
            if let Some(sq) = table.blocks.sweep(&mut eight) {
                return (sq, mix.is_some());
            }
        }
        let mut sweep = Sweep {
            positions: &self.scratch.work,
            next: &mut self.scratch.next,
            acc: &mut self.scratch.acc,
            ksum,
            virtual_world: &self.scratch.virtual_world,
            springs: table,
            anchor_k: &skin.anchor_stiffness,
            rest_positions: &skin.rest_positions,
            reach: &self.sleep.reach,
            settled: &mut self.sleep.settled,
            floor: pass.floor,
            iterations: pass.iterations,
            settle,
        };
        // Copies of the loop without the tests they do not need.
        let sq = match (pass.sleeping, pass.all_awake) {
            (true, false) => sweep.run::<true, true>(),
            (true, true) => sweep.run::<false, true>(),
            (false, _) => sweep.run::<false, false>(),
        };
        (sq, false)
    }

    /// Pushes points out of the ellipsoids of their anchor's segment and its
    /// neighbours, onto the nearest surface point.
    fn collide(&mut self, skin: &Skin, ellipsoids: &[PlacedEllipsoid]) {
        for i in 0..skin.len() {
            let seg = self.ellipsoid_segment[skin.ellipsoid[i] as usize];
            for &e in &self.nearby[seg.index()] {
                let e = &ellipsoids[e as usize];
                let q = e.world_to_param(self.scratch.work[i]);
                if q.length_squared() < 1.0 {
                    let axes = e.axes.as_dvec3();
                    let local = DVec3::from(Vec3::from(q)) * axes;
                    let near = closest_point(axes, local).as_vec3();
                    self.scratch.work[i] = e.to_world.transform_point(Vec3A::from(near));
                }
            }
        }
    }

    /// Step 6 (§3.8): each point's new position stored back in its ellipsoid
    /// frame, parameterised. Kept in an equivalent form (a deviation in form
    /// only): the position less its follow offset in the animal frame, and
    /// each anchor ellipsoid's animal → parameterised map of this frame;
    /// [`Self::local`] gives the paper's form, and the next reprojection
    /// maps the point with both frames folded into one matrix. Storing is
    /// then a subtraction a point instead of a transform (a frame of the
    /// husky's own mesh: 13 µs → about 4).
    pub fn store_local(&mut self, skin: &Skin, ellipsoids: &[PlacedEllipsoid]) {
        let table = SpringTable::of(skin);
        let table = &*table;
        self.stored.clear();
        self.stored.extend(table.anchors.iter().map(|&e| {
            let e = &ellipsoids[e as usize];
            // diag(1/axes) · (the isometry's inverse).
            let inv = e.to_local;
            let r = bevy::math::Mat3A::from_quat(inv.rotation);
            let s = Vec3A::ONE / Vec3A::from(e.axes);
            let m = bevy::math::Mat3A::from_cols(r.x_axis * s, r.y_axis * s, r.z_axis * s);
            Affine3A::from_mat3_translation(m.into(), (inv.translation * s).into())
        }));
        self.stored_anchors.clone_from(&table.anchors);
        let n = skin.len();
        self.carried.resize(n, Vec3A::ZERO);
        let (carried, positions) = (&mut self.carried[..n], &self.positions[..n]);
        // Without this frame's follow offset: re-added next frame.
        match self.scratch.offset.get(..n) {
            Some(offset) => {
                for ((c, p), o) in carried.iter_mut().zip(positions).zip(offset) {
                    *c = Vec3A::from(*p) - *o;
                }
            }
            None => {
                for (c, p) in carried.iter_mut().zip(positions) {
                    *c = Vec3A::from(*p);
                }
            }
        }
    }

    /// §3.8's stored state: each point's position at the last
    /// [`Self::store_local`] in its anchor ellipsoid's frame, divided by
    /// its axes (before any store, the virtual anchors). Computed from what
    /// the state carries, which is the same in the animal frame.
    pub fn local(&self, skin: &Skin) -> Vec<Vec3> {
        let n = skin.len();
        if self.carried.len() != n || self.stored.len() != self.stored_anchors.len() {
            return self.initial.clone();
        }
        (0..n)
            .map(|i| {
                let e = skin.ellipsoid.get(i).copied().unwrap_or(0);
                match self.stored_anchors.binary_search(&e) {
                    Ok(k) => self.stored[k].transform_point3a(self.carried[i]).into(),
                    Err(_) => self.initial.get(i).copied().unwrap_or_default(),
                }
            })
            .collect()
    }

    /// Step 7 where the relaxation has not done it: [`Self::compute_normals`]
    /// unless the last [`Self::relax`] left every normal and nothing has
    /// moved the points since (it cannot know of writes to `positions`
    /// after it: call [`Self::compute_normals`] after those).
    ///
    /// A deviation in order only: the SIMD Gauss–Seidel sweep sums each
    /// point's normal from its fan as it steps, with the neighbours as the
    /// sweep has left them, so the neighbours that step after it in that
    /// last sweep (later colours) move by that sweep's small step
    /// afterwards. It saves a pass that gathers every triangle again (a
    /// sixth of a frame); the normals differ from [`Self::compute_normals`]
    /// by a fraction of a degree (tested over a clip).
    pub fn refresh_normals(&mut self, skin: &Skin) {
        if !self.normals_fresh {
            self.compute_normals(skin);
        }
    }

    /// Step 7: area-weighted vertex normals. A vertex whose triangles have
    /// no area keeps its previous normal.
    pub fn compute_normals(&mut self, skin: &Skin) {
        let n = skin.len();
        let table = skin.spring_table();
        let valid = table.fits(skin) && table.triangles_valid && self.normals.len() == n;
        if valid
            && !self.portable
            && table.corners.normals(
                &self.positions[..n.min(self.positions.len())],
                &skin.triangles,
                &mut self.scratch.faces,
                &mut self.normals,
            )
        {
            return;
        }
        // Aligned 16-byte lanes: one load a corner instead of three.
        self.scratch.work.clear();
        self.scratch
            .work
            .extend(self.positions.iter().map(|&p| Vec3A::from(p)));
        self.scratch.acc.clear();
        self.scratch.acc.resize(n, Vec3A::ZERO);
        let (acc, positions) = (&mut self.scratch.acc[..], &self.scratch.work[..]);
        if valid {
            for t in &skin.triangles {
                let [a, b, c] = t.map(|i| i as usize);
                #[expect(
                    unsafe_code,
                    reason = "unchecked indices in the portable normals' loop, checked once per skin"
                )]
                // SAFETY: every index is below `n` (checked once per skin,
                // `triangles_valid`), and both slices hold `n` points.
                unsafe {
                    let pa = *positions.get_unchecked(a);
                    let e =
                        (*positions.get_unchecked(b) - pa).cross(*positions.get_unchecked(c) - pa);
                    *acc.get_unchecked_mut(a) += e;
                    *acc.get_unchecked_mut(b) += e;
                    *acc.get_unchecked_mut(c) += e;
                }
            }
        } else {
            for t in &skin.triangles {
                let [a, b, c] = t.map(|i| i as usize);
                if a.max(b).max(c) >= n {
                    continue;
                }
                let pa = positions[a];
                let e = (positions[b] - pa).cross(positions[c] - pa);
                acc[a] += e;
                acc[b] += e;
                acc[c] += e;
            }
        }
        for (n, acc) in self.normals.iter_mut().zip(acc.iter()) {
            let l2 = acc.length_squared();
            // Normal range only: the estimate of a subnormal is infinite.
            if l2 >= f32::MIN_POSITIVE && l2.is_finite() {
                *n = (*acc * inv_sqrt(l2)).into();
            }
        }
    }

    /// Steps 4–7 for ellipsoids already placed in the present pose.
    pub fn step(
        &mut self,
        skin: &Skin,
        ellipsoids: &[PlacedEllipsoid],
        settings: &RelaxSettings,
    ) -> f32 {
        self.reproject(skin, ellipsoids);
        let r = self.relax(skin, ellipsoids, settings);
        self.store_local(skin, ellipsoids);
        self.mush(skin, settings);
        self.refresh_normals(skin);
        r
    }

    /// Delta Mush on the displayed positions ([`RelaxSettings::mush`]),
    /// after [`Self::store_local`] (the next frame relaxes from the skin as
    /// relaxed). Nothing when `settings.mush` is 0.
    pub fn mush(&mut self, skin: &Skin, settings: &RelaxSettings) {
        // A model's own mesh only: a grown skin is a smooth isosurface.
        if settings.mush == 0 || !skin.is_bound() {
            return;
        }
        if !self
            .mush
            .as_ref()
            .is_some_and(|m| m.fits(skin, settings.mush))
        {
            self.mush = Some(super::mush::DeltaMush::new(skin, settings.mush));
        }
        // Smoothing pulls a bent joint's inner side in again, the floor
        // pushes it out in patches: alternated, the displayed skin is both
        // smooth and held.
        let floor =
            settings.tissue_floor && !self.floor.is_empty() && !self.scratch.motion.is_empty();
        let rounds = if floor { super::mush::FLOOR_ROUNDS } else { 1 };
        for _ in 0..rounds {
            if let Some(m) = &self.mush {
                m.apply(skin, &mut self.positions, &mut self.scratch.mush_scratch);
                self.normals_fresh = false;
            }
            if floor {
                self.floored +=
                    self.floor
                        .apply_near(skin, &self.scratch.motion, &mut self.positions);
            }
        }
    }

    /// Largest distance of any point from its virtual anchor.
    pub fn max_distance_to_virtual_anchor(&self) -> f32 {
        self.positions
            .iter()
            .zip(&self.scratch.virtual_world)
            .map(|(p, v)| (Vec3A::from(*p) - *v).length())
            .fold(0.0, f32::max)
    }

    /// Virtual anchors in the animal frame, as of the last reprojection.
    pub fn virtual_anchors_world(&self) -> &[Vec3A] {
        &self.scratch.virtual_world
    }

    /// Number of non-finite coordinates in positions and normals (0 always;
    /// reported by tests and the CLI).
    pub fn nan_count(&self) -> usize {
        self.positions
            .iter()
            .chain(&self.normals)
            .filter(|v| !v.is_finite())
            .count()
    }
}
