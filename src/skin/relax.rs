//! Skin adjustment during motion (paper §3.8): reproject every skin point
//! from its ellipsoid's new frame, relax it against its neighbours and its
//! virtual anchor (eq. 16–17), store it back in the ellipsoid frame.

use super::Skin;
use crate::anatomy::{Anatomy, SegmentId};
use crate::ellipsoid::{PlacedEllipsoid, closest_point};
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
}

impl Default for RelaxSettings {
    fn default() -> Self {
        Self {
            iterations: 5,
            sum: SpringSum::Normalized,
            wrinkles: false,
            collide: false,
        }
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
    scratch: Vec<Vec3>,
    /// Per segment, the ellipsoids of it and its neighbours (collision).
    nearby: Vec<Vec<u32>>,
    /// Per ellipsoid, the segment it moves with.
    ellipsoid_segment: Vec<SegmentId>,
    /// Per point, the total k of its springs (this frame).
    #[reflect(ignore)]
    ksum: Vec<f32>,
    /// Per point, the summed spring displacements of one iteration.
    #[reflect(ignore)]
    acc: Vec<Vec3>,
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
            scratch: vec![Vec3::ZERO; n],
            nearby,
            ellipsoid_segment: tags.iter().map(|t| t.segment).collect(),
            to_world: Vec::new(),
            to_param: Vec::new(),
            ksum: Vec::new(),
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
        let mut last = 0.0;
        // The total k at each point does not change within a frame.
        self.ksum.clear();
        self.ksum.extend((0..n).map(|i| {
            skin.edge_stiffness[skin.adjacency.range(i)]
                .iter()
                .sum::<f32>()
                + skin.anchor_stiffness[i]
        }));
        self.acc.resize(n, Vec3::ZERO);
        for _ in 0..settings.iterations {
            let mut sq = 0.0f64;
            let positions = &self.positions;
            let acc = &mut self.acc;
            acc.iter_mut().for_each(|a| *a = Vec3::ZERO);
            // Each spring once (from its lower end), its displacement added to
            // one end and subtracted from the other, each with the k of its
            // own half-edge.
            for i in 0..n {
                let p = positions[i];
                let r = skin.adjacency.range(i);
                let springs = skin.adjacency.neighbors[r.clone()]
                    .iter()
                    .zip(&skin.reverse[r.clone()])
                    .zip(&skin.edge_stiffness[r.clone()])
                    .zip(&skin.rest_length[r]);
                let mut sum = Vec3::ZERO;
                for (((&j, &back), &k), &lr) in springs {
                    let j = j as usize;
                    if j < i {
                        continue;
                    }
                    let d = positions[j] - p;
                    let lp2 = d.length_squared();
                    // Compressed: pushes nothing (decided without a sqrt).
                    if lp2 < lr * lr && !settings.wrinkles && lp2 > lr * lr * 1e-12 {
                        continue;
                    }
                    let kb = skin.edge_stiffness[back as usize];
                    let lp = lp2.sqrt();
                    if lp <= lr * 1e-6 {
                        if lr > 0.0 {
                            let away = (skin.rest_positions[i] - skin.rest_positions[j])
                                .normalize_or(Vec3::X)
                                * (0.01 * lr);
                            sum += k * away;
                            acc[j] -= kb * away;
                        }
                        continue;
                    }
                    let f = (lp - lr) / lp * d; // eq. 16, without k
                    sum += k * f;
                    acc[j] -= kb * f;
                }
                acc[i] += sum;
            }
            for i in 0..n {
                let p = positions[i];
                let ka = skin.anchor_stiffness[i];
                // Virtual anchor: l_r = 0, so Dp = k P (zero when l_p = 0).
                let sum = acc[i] + ka * (self.virtual_world[i] - p);
                let ksum = self.ksum[i];
                let step = match settings.sum {
                    SpringSum::Normalized if ksum > 0.0 => sum / ksum,
                    SpringSum::Normalized => Vec3::ZERO,
                    SpringSum::Literal => sum,
                };
                let step = if step.is_finite() { step } else { Vec3::ZERO };
                self.scratch[i] = p + step; // eq. 17
                sq += step.length_squared() as f64;
            }
            std::mem::swap(&mut self.positions, &mut self.scratch);
            if settings.collide {
                self.collide(skin, ellipsoids);
            }
            last = (sq / n.max(1) as f64).sqrt() as f32;
            self.residuals.push(last);
        }
        last
    }

    /// Pushes points out of the ellipsoids of their anchor's segment and its
    /// neighbours, onto the nearest surface point.
    fn collide(&mut self, skin: &Skin, ellipsoids: &[PlacedEllipsoid]) {
        for i in 0..skin.len() {
            let seg = self.ellipsoid_segment[skin.ellipsoid[i] as usize];
            for &e in &self.nearby[seg.index()] {
                let e = &ellipsoids[e as usize];
                let q = e.world_to_param(Vec3A::from(self.positions[i]));
                if q.length_squared() < 1.0 {
                    let axes = e.axes.as_dvec3();
                    let local = DVec3::from(Vec3::from(q)) * axes;
                    let near = closest_point(axes, local).as_vec3();
                    self.positions[i] = Vec3::from(e.to_world.transform_point(Vec3A::from(near)));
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
        self.scratch.iter_mut().for_each(|n| *n = Vec3::ZERO);
        for t in &skin.triangles {
            let [a, b, c] = t.map(|i| self.positions[i as usize]);
            let n = (b - a).cross(c - a);
            for &i in t {
                self.scratch[i as usize] += n;
            }
        }
        for (n, acc) in self.normals.iter_mut().zip(&self.scratch) {
            let m = acc.normalize_or_zero();
            if m != Vec3::ZERO && m.is_finite() {
                *n = m;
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

#[cfg(test)]
mod tests;
