//! Loop subdivision of a bound surface (Loop 1987), so a low-poly model's
//! skin has points enough to show a bulge as a curve, not a facet. Applied
//! to the welded points (one smooth surface, seams and all) while the drawn
//! vertices keep their own texture coordinates and colours, interpolated
//! linearly along each drawn edge: a UV seam stays a seam, and never opens.
//!
//! Stencils: an edge shared by two triangles becomes `3/8 (a + b) + 1/8
//! (c + d)`, any other edge `1/2 (a + b)`; an old point of valence `n`
//! becomes `(1 − nβ) v + β Σ neighbours` with Warren's `β = 3/(8n)` (3/16
//! for `n = 3`), a point on a border `3/4 v + 1/8 (b₀ + b₁)`, a point where
//! borders meet stays. Skin weights follow the same stencils (then the four
//! largest, renormalised); a new point is rigid when all it is made from is.

use crate::skin::blend::SegmentWeights;
use bevy::math::Vec3;
use std::collections::HashMap;

/// A bound surface: welded points and the drawn vertices over them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Surface {
    /// Welded points.
    pub points: Vec<Vec3>,
    /// Per point: its skin weights.
    pub weights: Vec<SegmentWeights>,
    /// Per point: carried rigidly.
    pub rigid: Vec<bool>,
    /// Per drawn vertex: its point.
    pub vertex_point: Vec<u32>,
    /// Per drawn vertex: texture coordinates (empty: none).
    pub uvs: Vec<[f32; 2]>,
    /// Per drawn vertex: colour (empty: none).
    pub colors: Vec<[f32; 4]>,
    /// Triangles over the drawn vertices.
    pub triangles: Vec<[u32; 3]>,
}

/// A point edge's neighbourhood: the triangles' third points, and the new
/// point made on it.
struct Edge {
    opposite: Vec<u32>,
    point: u32,
}

impl Surface {
    /// One level of subdivision: every triangle in four.
    pub fn subdivide(&self) -> Surface {
        let p = self.points.len();
        let point_of = |v: u32| self.vertex_point[v as usize];
        // Drawn triangles whose corners are three distinct points.
        let triangles: Vec<[u32; 3]> = self
            .triangles
            .iter()
            .filter(|t| {
                let [a, b, c] = t.map(point_of);
                a != b && b != c && a != c
            })
            .copied()
            .collect();
        let key = |a: u32, b: u32| (a.min(b), a.max(b));
        let mut edges: HashMap<(u32, u32), Edge> = HashMap::new();
        let mut order: Vec<(u32, u32)> = Vec::new();
        for t in &triangles {
            let q = t.map(point_of);
            for k in 0..3 {
                let (a, b, c) = (q[k], q[(k + 1) % 3], q[(k + 2) % 3]);
                let e = edges.entry(key(a, b)).or_insert_with(|| {
                    order.push(key(a, b));
                    Edge {
                        opposite: Vec::new(),
                        point: (p + order.len() - 1) as u32,
                    }
                });
                e.opposite.push(c);
            }
        }
        // Per old point: its neighbours, and those along a border.
        let mut neighbours: Vec<Vec<u32>> = vec![Vec::new(); p];
        let mut border: Vec<Vec<u32>> = vec![Vec::new(); p];
        for &(a, b) in &order {
            let smooth = edges[&(a, b)].opposite.len() == 2;
            neighbours[a as usize].push(b);
            neighbours[b as usize].push(a);
            if !smooth {
                border[a as usize].push(b);
                border[b as usize].push(a);
            }
        }
        let mut out = Surface {
            points: Vec::with_capacity(p + order.len()),
            weights: Vec::with_capacity(p + order.len()),
            rigid: Vec::with_capacity(p + order.len()),
            ..Default::default()
        };
        for v in 0..p {
            let terms: Vec<(f32, u32)> = match (border[v].len(), neighbours[v].len()) {
                (0, 0) => vec![(1.0, v as u32)],
                (0, n) => {
                    let beta = if n == 3 {
                        3.0 / 16.0
                    } else {
                        3.0 / (8.0 * n as f32)
                    };
                    std::iter::once((1.0 - n as f32 * beta, v as u32))
                        .chain(neighbours[v].iter().map(|&u| (beta, u)))
                        .collect()
                }
                (2, _) => vec![
                    (0.75, v as u32),
                    (0.125, border[v][0]),
                    (0.125, border[v][1]),
                ],
                _ => vec![(1.0, v as u32)],
            };
            self.push_point(
                &mut out,
                &terms,
                self.rigid.get(v).copied().unwrap_or(false),
            );
        }
        for &(a, b) in &order {
            let e = &edges[&(a, b)];
            let terms: Vec<(f32, u32)> = if e.opposite.len() == 2 {
                vec![
                    (0.375, a),
                    (0.375, b),
                    (0.125, e.opposite[0]),
                    (0.125, e.opposite[1]),
                ]
            } else {
                vec![(0.5, a), (0.5, b)]
            };
            let rigid = |i: u32| self.rigid.get(i as usize).copied().unwrap_or(false);
            self.push_point(&mut out, &terms, rigid(a) && rigid(b));
        }
        // Drawn vertices: the old ones, then one per drawn edge.
        out.vertex_point = self.vertex_point.clone();
        out.uvs = self.uvs.clone();
        out.colors = self.colors.clone();
        let mut drawn: HashMap<(u32, u32), u32> = HashMap::new();
        let has_uvs = self.uvs.len() == self.vertex_point.len();
        let has_colors = self.colors.len() == self.vertex_point.len();
        let mut midpoint = |out: &mut Surface, a: u32, b: u32| -> u32 {
            *drawn.entry(key(a, b)).or_insert_with(|| {
                let i = out.vertex_point.len() as u32;
                out.vertex_point
                    .push(edges[&key(point_of(a), point_of(b))].point);
                if has_uvs {
                    let (u, w) = (self.uvs[a as usize], self.uvs[b as usize]);
                    out.uvs.push([(u[0] + w[0]) / 2.0, (u[1] + w[1]) / 2.0]);
                }
                if has_colors {
                    let (c, d) = (self.colors[a as usize], self.colors[b as usize]);
                    out.colors
                        .push(std::array::from_fn(|k| (c[k] + d[k]) / 2.0));
                }
                i
            })
        };
        for &[a, b, c] in &triangles {
            let (ab, bc, ca) = (
                midpoint(&mut out, a, b),
                midpoint(&mut out, b, c),
                midpoint(&mut out, c, a),
            );
            out.triangles
                .extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
        }
        out
    }

    /// A new point, the weighted sum of old ones (positions and weights).
    fn push_point(&self, out: &mut Surface, terms: &[(f32, u32)], rigid: bool) {
        let position = terms
            .iter()
            .map(|&(w, i)| w * self.points[i as usize])
            .sum();
        let mut blend: Vec<(u32, f32)> = Vec::with_capacity(8);
        for &(w, i) in terms {
            for &(s, x) in &self.weights[i as usize] {
                if x > 0.0 {
                    match blend.iter_mut().find(|(t, _)| *t == s) {
                        Some(e) => e.1 += w * x,
                        None => blend.push((s, w * x)),
                    }
                }
            }
        }
        blend.sort_by(|a, b| b.1.total_cmp(&a.1));
        blend.truncate(4);
        let total: f32 = blend.iter().map(|(_, x)| x).sum();
        let mut weights = [(0u32, 0.0f32); 4];
        for (slot, (s, x)) in weights.iter_mut().zip(blend) {
            *slot = (s, if total > 0.0 { x / total } else { 0.0 });
        }
        out.points.push(position);
        out.weights.push(weights);
        out.rigid.push(rigid);
    }
}
