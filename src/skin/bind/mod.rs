//! A model's own mesh as the skin (§3.6 and §3.8 applied to any mesh with
//! edges; only §3.5's growth is specific to grown skins).
//!
//! The mesh is welded first: vertices a file splits at UV or normal seams,
//! or across primitives, become one skin point, so relaxation can never open
//! a seam; [`BoundSkin::vertex_point`] draws the model's split vertices from
//! the points. Each point is anchored (Newton closest point, eq. 5–15) to the
//! nearest ellipsoid of the segment that carries most of its skin weight
//! (its bones and stuffing, and the muscles that start or end on it): the
//! nearest overall would snap belly points to a thigh, and the nearest among
//! every weighted segment ties a point weighted 60/40 to the lesser segment,
//! which strays furthest from the blend the artist painted (husky walk:
//! 5.5 % of the diagonal at worst, against 3.9 %). Springs are the mesh's
//! edges with their rest lengths; compressed edges push back
//! ([`Skin::compressed_edges_push`]).
//!
//! Points the artist shared between segments (no segment holds most of
//! their weight) also follow a share of the model's own blend of those
//! segments' motions on top of their reprojection ([`Skin::follow`],
//! [`follow_share`]): a deviation from the paper's one-anchor
//! reprojection, made because one rigid anchor there tears the surface.
//!
//! Deviations from the grown skin's anchoring: points inside an ellipsoid
//! are not pushed out (that would move the artist's surface); their virtual
//! anchor is where they are, inside, and reprojection carries them as it
//! carries any point.
//!
//! Rigid parts ([`BindMesh::rigid`]: eyes, a collar, anything with no skin
//! weight) are anchored to a bone or stuffing ellipsoid of their segment
//! (those never change shape) and have no springs: relaxation then leaves
//! each of their points exactly on its virtual anchor, so the part moves
//! as one body with its segment.

pub mod subdivide;
#[cfg(test)]
mod tests;

use super::Skin;
use super::blend::SegmentWeights;
use super::grow::anchor::anchor_point;
use crate::anatomy::{Anatomy, AnatomyState, Tissue};
use bevy::math::{IVec3, Vec3};
use std::collections::HashMap;

/// A mesh to bind: the model's vertices in the animal frame at rest, its
/// triangles, and per vertex up to four (segment index, weight) pairs.
#[derive(Clone, Debug, Default)]
pub struct BindMesh {
    /// Vertex positions (animal frame, rest pose, metres).
    pub positions: Vec<Vec3>,
    /// Counter-clockwise triangles over `positions`.
    pub triangles: Vec<[u32; 3]>,
    /// Per vertex: its segments and skin weights.
    pub weights: Vec<SegmentWeights>,
    /// Per vertex: carried rigidly by its strongest segment instead of
    /// relaxed (parts with no skin weight: eyes, a collar). Empty: none.
    pub rigid: Vec<bool>,
    /// Per vertex: texture coordinates, carried to the drawn vertices
    /// (empty: none).
    pub uvs: Vec<[f32; 2]>,
    /// Per vertex: colour (empty: none).
    pub colors: Vec<[f32; 4]>,
    /// Levels of Loop subdivision of the welded surface (each turns every
    /// triangle into four; at most [`MAX_SUBDIVISION`]).
    pub subdivision: u32,
}

/// The most subdivision levels [`bind`] applies (each multiplies the
/// points by about four).
pub const MAX_SUBDIVISION: u32 = 3;

/// A bound skin: the [`Skin`] over the welded points, and how the model's
/// own vertices map onto it.
#[derive(Clone, Debug, Default)]
pub struct BoundSkin {
    /// The skin (its points are the welded vertices).
    pub skin: Skin,
    /// Per drawn vertex (the model's own, then those subdivision made): its
    /// skin point.
    pub vertex_point: Vec<u32>,
    /// Triangles over the drawn vertices.
    pub drawn_triangles: Vec<[u32; 3]>,
    /// Per drawn vertex: texture coordinates (empty when the mesh has none).
    pub uvs: Vec<[f32; 2]>,
    /// Per drawn vertex: colour (empty when the mesh has none).
    pub colors: Vec<[f32; 4]>,
    /// Per skin point: the weights of its first vertex (for LBS on the
    /// same points).
    pub point_weights: Vec<SegmentWeights>,
}

/// Why a mesh cannot be bound.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum BindError {
    /// The mesh has no triangle.
    #[error("the mesh has no triangles")]
    NoTriangles,
    /// A triangle names a vertex that does not exist.
    #[error("triangle {0} names vertex {1}, but the mesh has {2}")]
    BadIndex(usize, u32, usize),
    /// A vertex is not finite.
    #[error("vertex {0} is not finite")]
    NotFinite(usize),
    /// The vertex and weight counts differ.
    #[error("{0} vertices but {1} weights")]
    WeightCount(usize, usize),
    /// The anatomy has no ellipsoid to anchor to.
    #[error("the anatomy has no ellipsoids")]
    NoEllipsoids,
}

/// Weld tolerance, relative to the mesh's bounding-box diagonal: vertices
/// closer than this are one point (seams are exact copies in practice).
pub const WELD_TOLERANCE: f32 = 1e-6;

/// Welds coincident vertices: the distinct points and, per vertex, its
/// point. Points keep the order of their first vertex.
pub fn weld(positions: &[Vec3], tolerance: f32) -> (Vec<Vec3>, Vec<u32>) {
    let cell = tolerance.max(f32::MIN_POSITIVE) * 4.0;
    let key = |p: Vec3| (p / cell).floor().as_ivec3();
    let mut grid: HashMap<IVec3, Vec<u32>> = HashMap::new();
    let mut points: Vec<Vec3> = Vec::new();
    let mut map = Vec::with_capacity(positions.len());
    for &p in positions {
        let k = key(p);
        let mut found = None;
        'search: for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(list) = grid.get(&(k + IVec3::new(dx, dy, dz)))
                        && let Some(&i) = list
                            .iter()
                            .find(|&&i| points[i as usize].distance(p) <= tolerance)
                    {
                        found = Some(i);
                        break 'search;
                    }
                }
            }
        }
        let i = found.unwrap_or_else(|| {
            let i = points.len() as u32;
            points.push(p);
            grid.entry(k).or_default().push(i);
            i
        });
        map.push(i);
    }
    (points, map)
}

/// Binds `mesh` to `anatomy` in its rest pose, with every edge at
/// `edge_stiffness` and every anchor at `anchor_stiffness`.
///
/// # Errors
///
/// [`BindError`]: a mesh with no triangles, a triangle naming a vertex
/// that does not exist, a non-finite position, vertex and weight counts
/// that differ, or an anatomy with no ellipsoid.
pub fn bind(
    anatomy: &Anatomy,
    mesh: &BindMesh,
    edge_stiffness: f32,
    anchor_stiffness: f32,
) -> Result<BoundSkin, BindError> {
    let n = mesh.positions.len();
    if mesh.triangles.is_empty() {
        return Err(BindError::NoTriangles);
    }
    if mesh.weights.len() != n {
        return Err(BindError::WeightCount(n, mesh.weights.len()));
    }
    if let Some(v) = mesh.positions.iter().position(|p| !p.is_finite()) {
        return Err(BindError::NotFinite(v));
    }
    for (t, tri) in mesh.triangles.iter().enumerate() {
        if let Some(&v) = tri.iter().find(|&&v| v as usize >= n) {
            return Err(BindError::BadIndex(t, v, n));
        }
    }
    let state = AnatomyState::new(anatomy, &anatomy.rest_pose());
    if state.ellipsoids.is_empty() {
        return Err(BindError::NoEllipsoids);
    }
    let (lo, hi) = super::point_bounds(&mesh.positions);
    let (points, vertex_point) = weld(&mesh.positions, WELD_TOLERANCE * (hi - lo).length());
    let mut point_weights = vec![[(0u32, 0.0f32); 4]; points.len()];
    let mut seen = vec![false; points.len()];
    // A point is rigid when every vertex welded into it is.
    let mut rigid = vec![!mesh.rigid.is_empty(); points.len()];
    for (v, &p) in vertex_point.iter().enumerate() {
        if !std::mem::replace(&mut seen[p as usize], true) {
            point_weights[p as usize] = mesh.weights[v];
        }
        if !mesh.rigid.get(v).copied().unwrap_or(false) {
            rigid[p as usize] = false;
        }
    }
    let mut surface = subdivide::Surface {
        points,
        weights: point_weights,
        rigid,
        vertex_point,
        uvs: mesh.uvs.clone(),
        colors: mesh.colors.clone(),
        triangles: mesh.triangles.clone(),
    };
    for _ in 0..mesh.subdivision.min(MAX_SUBDIVISION) {
        surface = surface.subdivide();
    }
    let subdivide::Surface {
        points,
        weights: point_weights,
        rigid,
        vertex_point,
        uvs,
        colors,
        triangles: drawn_triangles,
    } = surface;
    // Triangles over the points; one that a weld collapsed is dropped.
    let triangles: Vec<[u32; 3]> = drawn_triangles
        .iter()
        .map(|t| t.map(|v| vertex_point[v as usize]))
        .filter(|[a, b, c]| a != b && b != c && a != c)
        .collect();
    // Which ellipsoids belong to each segment: its bones and stuffing, and
    // the muscles that start or end on it.
    let tags = anatomy.ellipsoid_tags();
    let mut of_segment: Vec<Vec<u32>> = vec![Vec::new(); anatomy.tree.len()];
    // Its bones and stuffing only: what a rigid part may ride on.
    let mut rigid_of_segment: Vec<Vec<u32>> = vec![Vec::new(); anatomy.tree.len()];
    for (i, t) in tags.iter().enumerate() {
        of_segment[t.segment.index()].push(i as u32);
        if matches!(t.tissue, Tissue::Bone | Tissue::Stuffing) {
            rigid_of_segment[t.segment.index()].push(i as u32);
        }
        if matches!(t.tissue, Tissue::Muscle | Tissue::Tendon) {
            let ins = anatomy.muscles[t.component as usize].insertion_segment;
            if ins != t.segment {
                of_segment[ins.index()].push(i as u32);
            }
        }
    }
    let all: Vec<u32> = (0..tags.len() as u32).collect();
    let all_rigid: Vec<u32> = rigid_of_segment.iter().flatten().copied().collect();
    let mut skin = Skin {
        rest_positions: points.clone(),
        triangles,
        anchor_stiffness: vec![anchor_stiffness; points.len()],
        compressed_edges_push: true,
        ..Default::default()
    };
    let mut candidates = Vec::new();
    skin.follow_first.push(0);
    for ((p, w), &rigid) in points.iter().zip(&point_weights).zip(&rigid) {
        candidates.clear();
        let strongest = w.iter().map(|(_, x)| *x).fold(0.0f32, f32::max);
        let segments = if rigid {
            &rigid_of_segment
        } else {
            &of_segment
        };
        for s in anchor_segments(anatomy, w, strongest) {
            if let Some(list) = segments.get(s as usize) {
                candidates.extend_from_slice(list);
            }
        }
        candidates.sort_unstable();
        candidates.dedup();
        let list = match (candidates.is_empty(), rigid && !all_rigid.is_empty()) {
            (false, _) => &candidates,
            (true, true) => &all_rigid,
            (true, false) => &all,
        };
        // No minimum distance: the artist's surface is not moved.
        let (a, _) = anchor_point(&state.ellipsoids, list, *p, f32::NEG_INFINITY)
            .ok_or(BindError::NoEllipsoids)?;
        skin.ellipsoid.push(a.ellipsoid);
        skin.anchor.push(a.anchor);
        skin.virtual_anchor.push(a.point);
        skin.anchor_length.push(a.length);
        if !rigid {
            follow_terms(anatomy, &tags, w, a.ellipsoid, &mut skin.follow);
        }
        skin.follow_first.push(skin.follow.len() as u32);
    }
    skin.rebuild_edges(edge_stiffness);
    // No springs on a rigid part: each of its points rests on its anchor.
    for v in 0..skin.len() {
        for h in skin.adjacency.range(v) {
            let other = skin.adjacency.neighbors[h] as usize;
            if rigid[v] || rigid[other] {
                skin.edge_stiffness[h] = 0.0;
            }
        }
    }
    skin.changed();
    Ok(BoundSkin {
        skin,
        vertex_point,
        drawn_triangles,
        uvs,
        colors,
        point_weights,
    })
}

/// At or below this largest share of its skin weight a point follows the
/// model's blend of its segments fully ([`Skin::follow`]); from
/// [`FOLLOW_ABOVE`] (one segment owns most of it) it rides its anchor as
/// the paper has it; smoothly in between, so neighbours never jump from
/// one rule to the other. Measured on the husky's jump (subdivided once):
/// riding rigidly, the rump and hip (weighted across thigh, tail and
/// pelvis) tear open and stray 7.3 % of the diagonal from LBS; following
/// between 0.5 and 0.85, 3.4 %, no tear, 0.852 of the rest volume at worst
/// against LBS's 0.846. Following up to 1 loses the bound tube's elbow
/// (its volume falls to LBS's); between 0.35 and 0.6 the hip still tears.
pub const FOLLOW_BELOW: f32 = 0.5;

/// From this largest share of its weight a point rides its anchor only.
pub const FOLLOW_ABOVE: f32 = 0.85;

/// How much of the difference between the model's blend and its anchor's
/// motion a point follows, by the largest share of its skin weight.
pub fn follow_share(strongest: f32) -> f32 {
    let t = ((strongest - FOLLOW_BELOW) / (FOLLOW_ABOVE - FOLLOW_BELOW)).clamp(0.0, 1.0);
    1.0 - t * t * (3.0 - 2.0 * t)
}

/// The follow terms of a point weighted `w` and anchored on `anchor`:
/// `α w_k` on each weighted segment, `−α` on the anchor's own motion (a
/// muscle's: half its origin's, half its insertion's).
fn follow_terms(
    anatomy: &Anatomy,
    tags: &[crate::anatomy::EllipsoidTag],
    w: &SegmentWeights,
    anchor: u32,
    out: &mut Vec<(u32, f32)>,
) {
    let strongest = w.iter().map(|(_, x)| *x).fold(0.0f32, f32::max);
    let alpha = follow_share(strongest);
    let total: f32 = w.iter().filter(|(_, x)| *x > 0.0).map(|(_, x)| x).sum();
    if alpha <= 0.0 || total <= 0.0 {
        return;
    }
    let n = anatomy.tree.len() as u32;
    let start = out.len();
    let mut add = |k: u32, beta: f32| {
        if k >= n {
            return;
        }
        match out[start..].iter_mut().find(|(s, _)| *s == k) {
            Some(t) => t.1 += beta,
            None => out.push((k, beta)),
        }
    };
    for &(k, x) in w {
        if x > 0.0 {
            add(k, alpha * x / total);
        }
    }
    let t = tags[anchor as usize];
    match t.tissue {
        Tissue::Muscle | Tissue::Tendon => {
            let ins = anatomy.muscles[t.component as usize].insertion_segment;
            add(t.segment.0, -alpha / 2.0);
            add(ins.0, -alpha / 2.0);
        }
        _ => add(t.segment.0, -alpha),
    }
    // Terms that cancel (every weight on the anchor's segment) go.
    let mut i = start;
    while i < out.len() {
        if out[i].1.abs() < 1e-6 {
            out.remove(i);
        } else {
            i += 1;
        }
    }
}

/// The segments a point weighted `w` is anchored among: the one with most
/// of its weight; when none has half, those carrying the most weight with
/// their tree neighbours (own, parent's and children's weights summed), the
/// own weight breaking ties. A point weighted
/// 0.37 to a thigh and 0.30 each to two spine segments belongs to the
/// spine, which carries most of it, not to the thigh (husky, the deepest
/// bends: 6.5 % of the diagonal from LBS at worst with the strongest single
/// segment).
fn anchor_segments(anatomy: &Anatomy, w: &SegmentWeights, strongest: f32) -> Vec<u32> {
    let tree = &anatomy.tree;
    let weight_of = |s: u32| -> f32 {
        w.iter()
            .filter(|(t, x)| *t == s && *x > 0.0)
            .map(|(_, x)| x)
            .sum()
    };
    let neighbourhood = |s: u32| -> f32 {
        let seg = tree.get(crate::anatomy::SegmentId(s));
        weight_of(s)
            + seg.parent.map_or(0.0, |p| weight_of(p.0))
            + seg.children.iter().map(|c| weight_of(c.0)).sum::<f32>()
    };
    let weighted: Vec<u32> = w
        .iter()
        .filter(|(s, x)| *x > 0.0 && (*s as usize) < tree.len())
        .map(|(s, _)| *s)
        .collect();
    // A segment with most of the weight is the point's own.
    let majority = strongest >= 0.5;
    let score = |s: u32| {
        if majority {
            (weight_of(s), 0.0)
        } else {
            (neighbourhood(s), weight_of(s))
        }
    };
    let best = weighted
        .iter()
        .map(|&s| score(s))
        .fold((0.0f32, 0.0f32), |a, b| if b > a { b } else { a });
    let mut out: Vec<u32> = weighted
        .into_iter()
        .filter(|&s| {
            let (n, own) = score(s);
            n >= best.0 * (1.0 - 1e-6) && own >= best.1 * (1.0 - 1e-6)
        })
        .collect();
    out.dedup();
    out
}

impl BoundSkin {
    /// The model's vertices from the skin's points (`out` resized): seams
    /// stay closed because split vertices share one point.
    pub fn vertices(&self, points: &[Vec3], out: &mut Vec<Vec3>) {
        out.clear();
        out.extend(
            self.vertex_point
                .iter()
                .map(|&p| points.get(p as usize).copied().unwrap_or(Vec3::ZERO)),
        );
    }
}
