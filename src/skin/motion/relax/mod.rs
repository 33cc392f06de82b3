//! Skin adjustment during motion (paper §3.8): reproject every skin point
//! from its ellipsoid's new frame, relax it against its neighbours and its
//! virtual anchor (eq. 16–17), store it back in the ellipsoid frame.

mod sleep;
#[cfg(test)]
mod tests;

use crate::anatomy::{Anatomy, SegmentId};
use crate::ellipsoid::{PlacedEllipsoid, closest_point};
use crate::skin::Skin;
use bevy::math::{Affine3A, DVec3, Vec3, Vec3A};
use bevy::reflect::Reflect;

/// How the per-edge displacements of eq. 16 are combined into a step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Reflect)]
pub enum SpringSum {
    /// `P += Σ Dp_i / Σ k_i`: the literal sum divided by the total spring
    /// constant of the point's edges (virtual anchor included). Each step
    /// moves a point to a weighted mean of where each edge alone would put
    /// it, so it never overshoots. The default.
    #[default]
    Normalized,
    /// `P += Σ Dp_i` exactly as eq. 17 is written. With `k = 1` every
    /// stretched edge alone would fully correct the point, so several pulling
    /// together overshoot and oscillate; kept for comparison.
    Literal,
}

/// Relaxation settings.
#[derive(Clone, Debug, PartialEq, Reflect)]
pub struct RelaxSettings {
    /// Iterations per frame; "movement ... is not visible ... after about
    /// five iterations" (§3.8).
    pub iterations: u32,
    /// How displacements combine (see [`SpringSum`]).
    pub sum: SpringSum,
    /// Let compressed skin–skin edges push (for wrinkles on fine meshes);
    /// off by default, as the paper found "visually desirable".
    pub wrinkles: bool,
    /// Push skin points out of the ellipsoids of their own and neighbouring
    /// segments after each iteration.
    pub collide: bool,
    /// Sleeping (a deviation from §3.8, for speed; metres, 0 = off): a point
    /// whose last step was below this, on skin that moved rigidly with its
    /// neighbours since the last frame, and more than `iterations` springs
    /// from any point that did not, keeps its reprojected position instead
    /// of relaxing; relaxing it would move it by about as little. Idle
    /// parts of an animal then cost only their reprojection. Off while
    /// `collide` is on (a neighbouring segment may move into sleeping skin).
    pub sleep: f32,
}

impl Default for RelaxSettings {
    fn default() -> Self {
        Self {
            iterations: 5,
            sum: SpringSum::Normalized,
            wrinkles: false,
            collide: false,
            sleep: 1e-6,
        }
    }
}

/// The skin–skin springs of a skin, each once (lower end first), in the
/// order of its adjacency: their ends and the half-edges holding each end's
/// constant and the rest length, so the loop reads them nearly in order.
#[derive(Clone, Debug, Default, PartialEq)]
struct Springs {
    /// Per point, where its springs (to higher points) start; `n + 1`.
    first: Vec<u32>,
    ends: Vec<[u32; 2]>,
    /// `[h, back]`: the half-edge from the lower end, and its reverse.
    halves: Vec<[u32; 2]>,
    /// This frame's constants, packed for the loop.
    packed: Vec<Spring>,
    /// The skin's vertex and half-edge counts they were made for.
    made_for: (usize, usize),
}

/// One spring as the loop reads it, from its lower end.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Spring {
    other: u32,
    rest: f32,
    /// `k` of the lower end's half-edge, and of the other's.
    k: f32,
    k_other: f32,
}

impl Springs {
    fn new(skin: &Skin) -> Self {
        let mut s = Self {
            made_for: (skin.len(), skin.adjacency.neighbors.len()),
            ..Default::default()
        };
        for i in 0..skin.len() {
            s.first.push(s.ends.len() as u32);
            for h in skin.adjacency.range(i) {
                let j = skin.adjacency.neighbors[h];
                if (j as usize) > i {
                    s.ends.push([i as u32, j]);
                    s.halves.push([h as u32, skin.reverse[h]]);
                }
            }
        }
        s.first.push(s.ends.len() as u32);
        s
    }

    /// Reads this frame's constants and rest lengths from the skin.
    fn pack(&mut self, skin: &Skin) {
        let (k, rest) = (&skin.edge_stiffness, &skin.rest_length);
        self.packed.clear();
        self.packed.extend(
            self.ends
                .iter()
                .zip(&self.halves)
                .map(|(&[_, b], &[h, back])| Spring {
                    other: b,
                    rest: rest[h as usize],
                    k: k[h as usize],
                    k_other: k[back as usize],
                }),
        );
    }

    fn fits(&self, skin: &Skin) -> bool {
        self.made_for == (skin.len(), skin.adjacency.neighbors.len())
    }
}

/// One Jacobi iteration's inputs and outputs, as slices held locally: the
/// compiler cannot tell that writes through one vector leave the others'
/// pointers alone, and would reload them on every spring.
struct Sweep<'a> {
    positions: &'a [Vec3A],
    next: &'a mut [Vec3A],
    acc: &'a mut [Vec3A],
    ksum: &'a [f32],
    virtual_world: &'a [Vec3A],
    springs: &'a Springs,
    anchor_k: &'a [f32],
    rest_positions: &'a [Vec3],
    reach: &'a [u32],
    settled: &'a mut [bool],
    floor: f32,
    iterations: u32,
    /// On the last iteration, the squared step below which a point settles.
    settle: Option<f32>,
}

impl Sweep<'_> {
    /// One pass: a point's springs to higher points are summed here and
    /// their reactions left at those points; by the time the pass reaches a
    /// point, every spring to a lower point has left its share, so the point
    /// steps at once (eq. 17). Returns the summed squared steps.
    fn run<const REACH: bool, const SETTLE: bool>(&mut self) -> f32 {
        let (positions, acc, next) = (self.positions, &mut *self.acc, &mut *self.next);
        let (packed, first) = (&self.springs.packed[..], &self.springs.first[..]);
        let floor = self.floor;
        let mut sq = 0.0f32;
        for i in 0..positions.len() {
            let p = positions[i];
            let r = if REACH { self.reach[i] } else { 0 };
            if REACH && r > self.iterations + 1 {
                acc[i] = Vec3A::ZERO;
                next[i] = p;
                continue;
            }
            let mut sum = std::mem::take(&mut acc[i]);
            for s in &packed[first[i] as usize..first[i + 1] as usize] {
                let b = s.other as usize;
                let d = positions[b] - p;
                let lp2 = d.length_squared();
                let f = if lp2 > s.rest * s.rest * 1e-12 {
                    let lp = lp2.sqrt();
                    let c = (lp - s.rest) / lp; // eq. 16, without k
                    // `max` without its NaN case: lp > 0 here.
                    (if c > floor { c } else { floor }) * d
                } else if s.rest > 0.0 {
                    // Coincident: apart by 1 % of the rest length along the
                    // rest-pose direction ("a small amount in a set
                    // direction").
                    Vec3A::from(
                        (self.rest_positions[i] - self.rest_positions[b]).normalize_or(Vec3::X),
                    ) * (0.01 * s.rest)
                } else {
                    continue;
                };
                sum += s.k * f;
                acc[b] -= s.k_other * f;
            }
            if REACH && r > self.iterations {
                // Its springs counted for its neighbours; it stays.
                next[i] = p;
                continue;
            }
            // Virtual anchor: l_r = 0, so Dp = k P (zero when l_p = 0).
            sum += self.anchor_k[i] * (self.virtual_world[i] - p);
            let step = sum * self.ksum[i];
            let step = if step.is_finite() { step } else { Vec3A::ZERO };
            next[i] = p + step; // eq. 17
            let moved = step.length_squared();
            sq += moved;
            if SETTLE && let Some(settle) = self.settle {
                self.settled[i] = moved <= settle;
            }
        }
        sq
    }
}

/// The moving state of one skin: where every point is now, in the animal
/// frame and in its anchor ellipsoid's frame (parameterised by the axes).
/// Buffers are reused from frame to frame: stepping allocates nothing.
#[derive(Clone, Debug, Default, PartialEq, Reflect)]
pub struct SkinState {
    /// Present positions, animal frame.
    pub positions: Vec<Vec3>,
    /// Present positions in the anchor ellipsoid frame divided by its axes:
    /// the state carried from frame to frame (§3.8).
    pub local: Vec<Vec3>,
    /// Present vertex normals.
    pub normals: Vec<Vec3>,
    /// Root-mean-square displacement of each relaxation iteration of the
    /// last frame.
    pub residuals: Vec<f32>,
    /// Virtual anchors in the animal frame for the present pose.
    virtual_world: Vec<Vec3>,
    /// Each skin–skin spring once, from the skin's adjacency (fixed for a
    /// skin: edits change constants and lengths, never the edges).
    #[reflect(ignore)]
    springs: Springs,
    /// Positions while relaxing (16-byte lanes), and the next iterate.
    #[reflect(ignore)]
    work: Vec<Vec3A>,
    #[reflect(ignore)]
    next: Vec<Vec3A>,
    #[reflect(ignore)]
    virtual_work: Vec<Vec3A>,
    /// Per segment, the ellipsoids of it and its neighbours (collision).
    nearby: Vec<Vec<u32>>,
    /// Per ellipsoid, the segment it moves with.
    ellipsoid_segment: Vec<SegmentId>,
    /// Which points sleep this frame.
    #[reflect(ignore)]
    sleep: sleep::Sleep,
    /// Per point, the total k of its springs (this frame).
    #[reflect(ignore)]
    ksum: Vec<f32>,
    /// Points relaxed in the last frame.
    awake: usize,
    /// Per point, the summed spring displacements of one iteration.
    #[reflect(ignore)]
    acc: Vec<Vec3A>,
    /// Per ellipsoid, parameterised → animal frame (this frame).
    #[reflect(ignore)]
    to_world: Vec<Affine3A>,
    /// Per ellipsoid, animal frame → parameterised (this frame).
    #[reflect(ignore)]
    to_param: Vec<Affine3A>,
}

impl SkinState {
    /// The rest state of `skin`.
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
        let mut state = Self {
            positions: skin.rest_positions.clone(),
            local: skin.virtual_anchor.clone(),
            normals: vec![Vec3::Y; n],
            residuals: Vec::new(),
            virtual_world: vec![Vec3::ZERO; n],
            springs: Springs::new(skin),
            sleep: sleep::Sleep::new(skin, anatomy),
            work: Vec::new(),
            next: Vec::new(),
            virtual_work: Vec::new(),
            nearby,
            ellipsoid_segment: tags.iter().map(|t| t.segment).collect(),
            to_world: Vec::new(),
            to_param: Vec::new(),
            ksum: Vec::new(),
            awake: n,
            acc: Vec::new(),
        };
        state.compute_normals(skin);
        state
    }

    /// Step 4 (§3.8): each point's last local position mapped to the animal
    /// frame with its ellipsoid's new matrix; virtual anchors likewise.
    pub fn reproject(&mut self, skin: &Skin, ellipsoids: &[PlacedEllipsoid]) {
        // One affine map per ellipsoid (axes folded in): 9 multiply-adds a
        // point instead of a scale and a quaternion rotation.
        self.to_world.clear();
        self.to_world.extend(ellipsoids.iter().map(|e| {
            Affine3A::from_scale_rotation_translation(
                e.axes,
                e.to_world.rotation,
                e.to_world.translation.into(),
            )
        }));
        for i in 0..skin.len() {
            let m = &self.to_world[skin.ellipsoid[i] as usize];
            self.positions[i] = m.transform_point3(self.local[i]);
            self.virtual_world[i] = m.transform_point3(skin.virtual_anchor[i]);
        }
        self.sleep.observe(ellipsoids);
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
        self.residuals.clear();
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
            return 0.0;
        }
        if !self.springs.fits(skin) {
            self.springs = Springs::new(skin);
        }
        // Taken out for the loop (collision borrows the state mutably).
        let mut springs = std::mem::take(&mut self.springs);
        springs.pack(skin);
        // Per point, what its summed displacement is multiplied by: 1 / the
        // total k of its springs (fixed within a frame), or 1 (literal).
        self.ksum.clear();
        self.ksum.extend_from_slice(&skin.anchor_stiffness);
        // Slices held locally: the compiler cannot tell that writes through
        // one vector leave the others' pointers alone, and would reload
        // them on every spring.
        let ksum = &mut self.ksum[..];
        for (&[a, b], s) in springs.ends.iter().zip(&springs.packed) {
            ksum[a as usize] += s.k;
            ksum[b as usize] += s.k_other;
        }
        for k in ksum.iter_mut() {
            *k = match settings.sum {
                SpringSum::Normalized if *k > 0.0 => 1.0 / *k,
                SpringSum::Normalized => 0.0,
                SpringSum::Literal => 1.0,
            };
        }
        // Compressed springs push nothing: their factor is clamped at 0.
        let floor = if settings.wrinkles || skin.compressed_edges_push {
            f32::NEG_INFINITY
        } else {
            0.0
        };
        self.work.clear();
        self.work
            .extend(self.positions.iter().map(|&p| Vec3A::from(p)));
        self.virtual_work.clear();
        self.virtual_work
            .extend(self.virtual_world.iter().map(|&p| Vec3A::from(p)));
        self.next.resize(n, Vec3A::ZERO);
        self.acc.clear();
        self.acc.resize(n, Vec3A::ZERO);
        let settle = settings.sleep * settings.sleep;
        let mut last = 0.0;
        for iteration in 0..iterations {
            let last_iteration = iteration + 1 == iterations;
            let mut sweep = Sweep {
                positions: &self.work,
                next: &mut self.next,
                acc: &mut self.acc,
                ksum: &self.ksum,
                virtual_world: &self.virtual_work,
                springs: &springs,
                anchor_k: &skin.anchor_stiffness,
                rest_positions: &skin.rest_positions,
                reach: &self.sleep.reach,
                settled: &mut self.sleep.settled,
                floor,
                iterations,
                settle: last_iteration.then_some(settle),
            };
            // Copies of the loop without the tests they do not need.
            let sq = match (sleeping, all_awake) {
                (true, false) => sweep.run::<true, true>(),
                (true, true) => sweep.run::<false, true>(),
                (false, _) => sweep.run::<false, false>(),
            };
            std::mem::swap(&mut self.work, &mut self.next);
            if settings.collide {
                self.collide(skin, ellipsoids);
            }
            last = (sq / n.max(1) as f32).sqrt();
            self.residuals.push(last);
        }
        for (p, w) in self.positions.iter_mut().zip(&self.work) {
            *p = Vec3::from(*w);
        }
        self.springs = springs;
        last
    }

    /// Pushes points out of the ellipsoids of their anchor's segment and its
    /// neighbours, onto the nearest surface point.
    fn collide(&mut self, skin: &Skin, ellipsoids: &[PlacedEllipsoid]) {
        for i in 0..skin.len() {
            let seg = self.ellipsoid_segment[skin.ellipsoid[i] as usize];
            for &e in &self.nearby[seg.index()] {
                let e = &ellipsoids[e as usize];
                let q = e.world_to_param(self.work[i]);
                if q.length_squared() < 1.0 {
                    let axes = e.axes.as_dvec3();
                    let local = DVec3::from(Vec3::from(q)) * axes;
                    let near = closest_point(axes, local).as_vec3();
                    self.work[i] = e.to_world.transform_point(Vec3A::from(near));
                }
            }
        }
    }

    /// Step 6 (§3.8): each point's new position stored back in its ellipsoid
    /// frame, parameterised.
    pub fn store_local(&mut self, skin: &Skin, ellipsoids: &[PlacedEllipsoid]) {
        self.to_param.clear();
        self.to_param.extend(ellipsoids.iter().map(|e| {
            // diag(1/axes) · (the isometry's inverse).
            let inv = e.to_local;
            let r = bevy::math::Mat3A::from_quat(inv.rotation);
            let s = Vec3A::ONE / Vec3A::from(e.axes);
            let m = bevy::math::Mat3A::from_cols(r.x_axis * s, r.y_axis * s, r.z_axis * s);
            Affine3A::from_mat3_translation(m.into(), (inv.translation * s).into())
        }));
        for i in 0..skin.len() {
            let q = self.to_param[skin.ellipsoid[i] as usize].transform_point3(self.positions[i]);
            if q.is_finite() {
                self.local[i] = q;
            }
        }
    }

    /// Step 7: area-weighted vertex normals. A vertex whose triangles have
    /// no area keeps its previous normal.
    pub fn compute_normals(&mut self, skin: &Skin) {
        self.acc.clear();
        self.acc.resize(skin.len(), Vec3A::ZERO);
        let (acc, positions) = (&mut self.acc[..], &self.positions[..]);
        for t in &skin.triangles {
            let [a, b, c] = t.map(|i| i as usize);
            let pa = Vec3A::from(positions[a]);
            let n = (Vec3A::from(positions[b]) - pa).cross(Vec3A::from(positions[c]) - pa);
            acc[a] += n;
            acc[b] += n;
            acc[c] += n;
        }
        for (n, acc) in self.normals.iter_mut().zip(acc.iter()) {
            let m = acc.normalize_or_zero();
            if m != Vec3A::ZERO && m.is_finite() {
                *n = m.into();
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
        self.compute_normals(skin);
        r
    }

    /// Largest distance of any point from its virtual anchor.
    pub fn max_distance_to_virtual_anchor(&self) -> f32 {
        self.positions
            .iter()
            .zip(&self.virtual_world)
            .map(|(p, v)| (*p - *v).length())
            .fold(0.0, f32::max)
    }

    /// Virtual anchors in the animal frame, as of the last reprojection.
    pub fn virtual_anchors_world(&self) -> &[Vec3] {
        &self.virtual_world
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
