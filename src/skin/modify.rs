//! Skin modification (paper §3.7): spring constants for all or selected
//! edges and virtual-anchor edges, anchor lengths per segment or point, and
//! new rest positions for selected points. All of it is part of [`Skin`],
//! so a bake persists it.

use super::Skin;
use crate::anatomy::{Anatomy, AnatomyState, SegmentId};
use bevy::math::{Vec3, Vec3A};

impl Skin {
    /// Sets `k` of every skin–skin edge.
    pub fn set_edge_stiffness_all(&mut self, k: f32) {
        self.edge_stiffness.iter_mut().for_each(|e| *e = k);
    }

    /// Sets `k` of the edges between two points of `points`.
    pub fn set_edge_stiffness_among(&mut self, points: &[u32], k: f32) {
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
        self.anchor_stiffness.iter_mut().for_each(|a| *a = k);
    }

    /// Sets `k` of the virtual-anchor edges of `points`.
    pub fn set_anchor_stiffness(&mut self, points: &[u32], k: f32) {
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
            self.move_rest_point(&rest, p, anchor + dir * length.max(0.0));
        }
        self.refresh_rest_lengths(points);
    }

    /// Moves the rest positions (virtual anchors) of `points` by `offset`
    /// (e.g. the cat's raised ear tips, §4.2).
    pub fn offset_rest_points(&mut self, anatomy: &Anatomy, points: &[u32], offset: Vec3) {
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
