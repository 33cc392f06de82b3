//! Skin modification (paper §3.7): spring constants for all or selected
//! edges and virtual-anchor edges, anchor lengths per segment or point, and
//! new rest positions for selected points. All of it is part of [`Skin`],
//! so a bake persists it.

use super::Skin;
use crate::anatomy::{Anatomy, AnatomyState, SegmentId};
use bevy::math::{Vec3, Vec3A};
use serde::{Deserialize, Serialize};

/// One brush stroke over the skin (§3.7): every skin point whose rest
/// position lies within `radius` of `center` (the nearest point when none
/// does) gets the settings given; settings left out are kept.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkinBrush {
    /// The brush centre, in the animal frame at rest (metres).
    pub center: (f32, f32, f32),
    /// The brush radius (metres; 0 paints the nearest point only).
    pub radius: f32,
    /// `k` of these points' virtual-anchor edges.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub anchor_stiffness: Option<f32>,
    /// `k` of the edges among these points.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edge_stiffness: Option<f32>,
    /// Their rest distance from their anchors (metres).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub anchor_length: Option<f32>,
    /// How far to move their rest positions (metres).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset: Option<(f32, f32, f32)>,
    /// Their mass for jiggle (relative; positive).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass: Option<f32>,
    /// Their damping ratio for jiggle.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping: Option<f32>,
}

impl Skin {
    /// Sets `k` of every skin–skin edge.
    pub fn set_edge_stiffness_all(&mut self, k: f32) {
        self.changed();
        self.edge_stiffness.iter_mut().for_each(|e| *e = k);
    }

    /// Sets `k` of the edges between two points of `points`.
    pub fn set_edge_stiffness_among(&mut self, points: &[u32], k: f32) {
        self.changed();
        let mut selected = vec![false; self.len()];
        for &p in points {
            if let Some(s) = selected.get_mut(p as usize) {
                *s = true;
            }
        }
        for v in 0..self.len() {
            if !selected[v] {
                continue;
            }
            for h in self.adjacency.range(v) {
                if selected[self.adjacency.neighbors[h] as usize] {
                    self.edge_stiffness[h] = k;
                }
            }
        }
    }

    /// Sets `k` of the virtual-anchor edge of every point.
    pub fn set_anchor_stiffness_all(&mut self, k: f32) {
        self.changed();
        self.anchor_stiffness.iter_mut().for_each(|a| *a = k);
    }

    /// Sets `k` of the virtual-anchor edges of `points`.
    pub fn set_anchor_stiffness(&mut self, points: &[u32], k: f32) {
        self.changed();
        for &p in points {
            if let Some(a) = self.anchor_stiffness.get_mut(p as usize) {
                *a = k;
            }
        }
    }

    /// The points anchored to ellipsoids that move with `segment`.
    pub fn points_of_segment(&self, anatomy: &Anatomy, segment: SegmentId) -> Vec<u32> {
        let tags = anatomy.ellipsoid_tags();
        (0..self.len() as u32)
            .filter(|&v| tags[self.ellipsoid[v as usize] as usize].segment == segment)
            .collect()
    }

    /// Sets the rest distance of `points` from their anchors: each virtual
    /// anchor (and rest position) moves along the line from its anchor, so
    /// skin sits closer to or farther from the tissue below (§3.7).
    pub fn set_anchor_length(&mut self, anatomy: &Anatomy, points: &[u32], length: f32) {
        self.changed();
        self.set_anchor_length_with(anatomy, points, |_| length);
    }

    /// Like [`Skin::set_anchor_length`], with each point's new length a
    /// function of its present one (a segment's lengths scaled).
    pub fn set_anchor_length_with(
        &mut self,
        anatomy: &Anatomy,
        points: &[u32],
        length: impl Fn(f32) -> f32,
    ) {
        self.changed();
        let rest = AnatomyState::new(anatomy, &anatomy.rest_pose());
        for &p in points {
            let p = p as usize;
            if p >= self.len() {
                continue;
            }
            let e = &rest.ellipsoids[self.ellipsoid[p] as usize];
            let anchor = Vec3::from(e.param_to_world(Vec3A::from(self.anchor[p])));
            let dir = (self.rest_positions[p] - anchor).normalize_or_zero();
            let dir = if dir == Vec3::ZERO {
                // On the surface: along the outward normal at the anchor.
                Vec3::from(
                    e.to_world.rotation
                        * (Vec3A::from(self.anchor[p]) / Vec3A::from(e.axes * e.axes)),
                )
                .normalize_or(Vec3::Y)
            } else {
                dir
            };
            let l = length(self.anchor_length[p]);
            if l.is_finite() {
                self.move_rest_point(&rest, p, anchor + dir * l.max(0.0));
            }
        }
        self.refresh_rest_lengths(points);
    }

    /// The points a brush at `center` (rest pose) of `radius` covers: those
    /// within the radius, or the nearest one when none is.
    pub fn brush_points(&self, center: Vec3, radius: f32) -> Vec<u32> {
        let r2 = radius * radius;
        let within: Vec<u32> = (0..self.len() as u32)
            .filter(|&v| (self.rest_positions[v as usize] - center).length_squared() <= r2)
            .collect();
        if within.is_empty() {
            self.nearest_point(center).into_iter().collect()
        } else {
            within
        }
    }

    /// Applies one brush stroke (§3.7): the settings it gives, to the points
    /// it covers. Rest positions move last, so an anchor length and an
    /// offset in one stroke compose.
    pub fn paint(&mut self, anatomy: &Anatomy, brush: &SkinBrush) {
        self.changed();
        let points = self.brush_points(Vec3::from(brush.center), brush.radius);
        if let Some(k) = brush.anchor_stiffness {
            self.set_anchor_stiffness(&points, k);
        }
        if let Some(k) = brush.edge_stiffness {
            self.set_edge_stiffness_among(&points, k);
        }
        if let Some(l) = brush.anchor_length {
            self.set_anchor_length(anatomy, &points, l);
        }
        if let Some(offset) = brush.offset {
            self.offset_rest_points(anatomy, &points, Vec3::from(offset));
        }
        self.set_jiggle(&points, brush.mass, brush.damping);
    }

    /// A point's mass for jiggle.
    pub fn mass_of(&self, v: usize) -> f32 {
        self.mass
            .get(v)
            .copied()
            .unwrap_or(super::motion::jiggle::DEFAULT_MASS)
    }

    /// A point's damping ratio for jiggle.
    pub fn damping_of(&self, v: usize) -> f32 {
        self.damping
            .get(v)
            .copied()
            .unwrap_or(super::motion::jiggle::DEFAULT_DAMPING)
    }

    /// Sets the jiggle mass and damping of `points` (either left as it is
    /// when `None`).
    pub fn set_jiggle(&mut self, points: &[u32], mass: Option<f32>, damping: Option<f32>) {
        use super::motion::jiggle::{DEFAULT_DAMPING, DEFAULT_MASS};
        let n = self.len();
        for (value, field, default) in [
            (mass, &mut self.mass, DEFAULT_MASS),
            (damping, &mut self.damping, DEFAULT_DAMPING),
        ] {
            let Some(value) = value else { continue };
            if field.len() != n {
                field.resize(n, default);
            }
            for &p in points {
                if let Some(f) = field.get_mut(p as usize) {
                    *f = value;
                }
            }
        }
    }

    /// Moves the rest positions (virtual anchors) of `points` by `offset`
    /// (e.g. the cat's raised ear tips, §4.2).
    pub fn offset_rest_points(&mut self, anatomy: &Anatomy, points: &[u32], offset: Vec3) {
        self.changed();
        let rest = AnatomyState::new(anatomy, &anatomy.rest_pose());
        for &p in points {
            if (p as usize) < self.len() {
                let to = self.rest_positions[p as usize] + offset;
                self.move_rest_point(&rest, p as usize, to);
            }
        }
        self.refresh_rest_lengths(points);
    }

    fn move_rest_point(&mut self, rest: &AnatomyState, p: usize, to: Vec3) {
        self.changed();
        if !to.is_finite() {
            return;
        }
        let e = &rest.ellipsoids[self.ellipsoid[p] as usize];
        self.rest_positions[p] = to;
        self.virtual_anchor[p] = Vec3::from(e.world_to_param(Vec3A::from(to)));
        let anchor = Vec3::from(e.param_to_world(Vec3A::from(self.anchor[p])));
        self.anchor_length[p] = (to - anchor).length();
    }

    /// Recomputes the rest lengths of the edges at `points` (both halves).
    fn refresh_rest_lengths(&mut self, points: &[u32]) {
        self.changed();
        for &p in points {
            let p = p as usize;
            if p >= self.len() {
                continue;
            }
            for h in self.adjacency.range(p) {
                let q = self.adjacency.neighbors[h] as usize;
                let l = (self.rest_positions[p] - self.rest_positions[q]).length();
                self.rest_length[h] = l;
                if let Some(back) = self
                    .adjacency
                    .range(q)
                    .find(|&b| self.adjacency.neighbors[b] as usize == p)
                {
                    self.rest_length[back] = l;
                }
            }
        }
    }

    /// Where a ray first meets the skin with its points at `positions` (the
    /// present pose, so a brush can be placed on a posed animal): the ray
    /// parameter and the point hit carried back to the rest pose
    /// (barycentric in the hit triangle), where brushes are kept.
    pub fn ray_hit(&self, positions: &[Vec3], origin: Vec3, dir: Vec3) -> Option<(f32, Vec3)> {
        let mut best: Option<(f32, Vec3)> = None;
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| positions.get(i as usize).copied());
            let (Some(a), Some(b), Some(c)) = (a, b, c) else {
                continue;
            };
            // Möller–Trumbore, both faces.
            let (e1, e2) = (b - a, c - a);
            let p = dir.cross(e2);
            let det = e1.dot(p);
            if det.abs() < 1e-12 {
                continue;
            }
            let s = (origin - a) / det;
            let u = s.dot(p);
            let q = s.cross(e1);
            let v = dir.dot(q);
            let along = e2.dot(q);
            if u < 0.0 || v < 0.0 || u + v > 1.0 || along <= 0.0 {
                continue;
            }
            if best.is_none_or(|(b, _)| along < b) {
                let [ra, rb, rc] = t.map(|i| self.rest_positions[i as usize]);
                best = Some((along, ra * (1.0 - u - v) + rb * u + rc * v));
            }
        }
        best
    }

    /// The skin point nearest to `position` (rest pose).
    pub fn nearest_point(&self, position: Vec3) -> Option<u32> {
        (0..self.len() as u32).min_by(|&a, &b| {
            let da = (self.rest_positions[a as usize] - position).length_squared();
            let db = (self.rest_positions[b as usize] - position).length_squared();
            da.total_cmp(&db)
        })
    }

    /// Volume enclosed by the surface with `positions` (divergence theorem;
    /// positive for outward-wound triangles).
    pub fn enclosed_volume(&self, positions: &[Vec3]) -> f32 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| positions[i as usize].as_dvec3());
                a.dot(b.cross(c))
            })
            .sum::<f64>() as f32
            / 6.0
    }
}
