//! Growing a skin from an anatomy (paper §3.5–3.6): voxelize, filter,
//! extract, build the edge lists, anchor.

use super::anchor::{EllipsoidIndex, anchor_point, candidates, closest_point_error};
use super::isosurface::extract;
use super::topology::{Adjacency, Topology};
use super::volume::{MAX_DENSITY, VolumeError, filter, layout, voxelize};
use crate::anatomy::{Anatomy, AnatomyState, Tissue};
use bevy::math::{UVec3, Vec3};
use bevy::reflect::Reflect;
use std::time::Instant;

/// Skin generation parameters (the skin part file's settings).
#[derive(Clone, Debug, PartialEq, Reflect)]
pub struct SkinParams {
    /// Cells along the longest side of the animal's bounding box (cells are
    /// cubes); the paper's two-armed structure used 60, the cat 83.
    pub resolution: u32,
    /// Filter passes (eq. 4); "five is often good".
    pub filter_iterations: u32,
    /// Filter decay (eq. 4); default 2.
    pub decay: f32,
    /// Density of the isosurface, between 0 (air) and the largest tissue
    /// density ([`MAX_DENSITY`]).
    pub threshold: f32,
    /// Skin points closer than this to their anchor ellipsoid (or inside
    /// it) are pushed out to this distance (§3.6), in metres.
    pub min_anchor_distance: f32,
    /// Default spring constant `k` of skin–skin edges (§3.8; paper: 1).
    pub edge_stiffness: f32,
    /// Default `k` of the edge to each point's virtual anchor (paper: 1).
    pub anchor_stiffness: f32,
}

impl Default for SkinParams {
    fn default() -> Self {
        Self {
            resolution: 60,
            filter_iterations: 5,
            decay: 2.0,
            threshold: 0.5,
            min_anchor_distance: 0.0,
            edge_stiffness: 1.0,
            anchor_stiffness: 1.0,
        }
    }
}

/// Why a skin cannot be grown.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SkinError {
    /// The volume cannot be made.
    #[error(transparent)]
    Volume(#[from] VolumeError),
    /// A parameter is out of range.
    #[error("{0}")]
    Parameter(String),
    /// The threshold leaves no surface.
    #[error("no skin surface at threshold {0}: every sample is on one side of it")]
    NoSurface(f32),
}

impl SkinParams {
    /// Checks every parameter, naming the bad one.
    pub fn validate(&self) -> Result<(), SkinError> {
        let bad = |m: String| Err(SkinError::Parameter(m));
        if self.resolution < 2 {
            return bad(format!(
                "resolution must be at least 2, got {}",
                self.resolution
            ));
        }
        if self.filter_iterations > 64 {
            return bad(format!(
                "filter_iterations must be at most 64, got {}",
                self.filter_iterations
            ));
        }
        if !(self.decay.is_finite() && self.decay >= 0.0) {
            return bad(format!(
                "decay must be zero or positive, got {}",
                self.decay
            ));
        }
        if !(self.threshold > 0.0 && self.threshold < MAX_DENSITY) {
            return bad(format!(
                "threshold must be inside the density range (0, {MAX_DENSITY}), got {}",
                self.threshold
            ));
        }
        for (name, v) in [
            ("min_anchor_distance", self.min_anchor_distance),
            ("edge_stiffness", self.edge_stiffness),
            ("anchor_stiffness", self.anchor_stiffness),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(format!("{name} must be zero or positive, got {v}"));
            }
        }
        Ok(())
    }
}

/// A grown skin in its rest pose: the mesh, each point's anchoring, and the
/// edge springs, as contiguous per-point and per-edge arrays.
#[derive(Clone, Debug, Default, PartialEq, Reflect)]
pub struct Skin {
    /// Rest positions (the virtual anchors) in the animal frame.
    pub rest_positions: Vec<Vec3>,
    /// Counter-clockwise triangles.
    pub triangles: Vec<[u32; 3]>,
    /// Per point: its anchor ellipsoid (index in the anatomy's ellipsoid
    /// order, [`crate::anatomy::Anatomy::ellipsoid_tags`]).
    pub ellipsoid: Vec<u32>,
    /// Per point: the anchor on the ellipsoid, parameterised by its axes.
    pub anchor: Vec<Vec3>,
    /// Per point: the virtual anchor (rest position), parameterised.
    pub virtual_anchor: Vec<Vec3>,
    /// Per point: rest distance to its anchor (§3.6; §3.7 lets the user
    /// change it per segment or per point).
    pub anchor_length: Vec<f32>,
    /// Per point: `k` of the edge to its virtual anchor.
    pub anchor_stiffness: Vec<f32>,
    /// Neighbours of each point (CSR).
    pub adjacency: Adjacency,
    /// Per half-edge (laid out like [`Adjacency::neighbors`]): rest length.
    pub rest_length: Vec<f32>,
    /// Per half-edge: `k` of the skin–skin spring (the pull on the
    /// half-edge's own point).
    pub edge_stiffness: Vec<f32>,
    /// Per half-edge: the index of the same edge seen from its other end
    /// (derived from the adjacency).
    pub reverse: Vec<u32>,
}

impl Skin {
    /// Number of skin points.
    pub fn len(&self) -> usize {
        self.rest_positions.len()
    }

    /// Whether the skin has no point.
    pub fn is_empty(&self) -> bool {
        self.rest_positions.is_empty()
    }

    /// Recomputes the edges and rest lengths from the triangles and rest
    /// positions, with every edge at stiffness `k`.
    pub fn rebuild_edges(&mut self, k: f32) -> Topology {
        let topology = Topology::of(&self.triangles);
        self.adjacency = Adjacency::new(self.len(), &topology.edges);
        self.rest_length = Vec::with_capacity(self.adjacency.neighbors.len());
        for v in 0..self.len() {
            for &n in self.adjacency.of(v) {
                let l = (self.rest_positions[v] - self.rest_positions[n as usize]).length();
                self.rest_length.push(l);
            }
        }
        self.edge_stiffness = vec![k; self.adjacency.neighbors.len()];
        self.reverse = (0..self.len())
            .flat_map(|v| {
                let adjacency = &self.adjacency;
                adjacency.of(v).iter().map(move |&n| {
                    adjacency
                        .range(n as usize)
                        .find(|&b| adjacency.neighbors[b] as usize == v)
                        .unwrap_or(0) as u32
                })
            })
            .collect();
        topology
    }
}

/// Isosurface pieces with fewer vertices than this fraction of the
/// largest piece are dropped (see [`super::isosurface::TriMesh::drop_specks`]).
pub const SPECK_FRACTION: f32 = 0.02;

/// Figures of one skin build.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SkinStats {
    /// Samples along X, Y and Z.
    pub resolution: UVec3,
    /// Milliseconds per stage and in total.
    pub voxelize_ms: f64,
    /// Filter time.
    pub filter_ms: f64,
    /// Isosurface and edge-list time.
    pub extract_ms: f64,
    /// Anchoring time.
    pub anchor_ms: f64,
    /// The whole build.
    pub build_ms: f64,
    /// Largest distance of a Newton anchor from the true nearest surface
    /// point, relative to the anchor ellipsoid's smallest axis (set by
    /// [`diagnose`]).
    pub max_closest_point_error: f32,
    /// Points pushed out (§3.6).
    pub pushed_points: usize,
    /// Points left inside any ellipsoid after pushing out (set by
    /// [`diagnose`]).
    pub inside_points: usize,
    /// The mesh's topology.
    pub topology: Topology,
    /// Vertices of isosurface specks dropped ([`SPECK_FRACTION`]).
    pub dropped_specks: usize,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Grows the skin of `anatomy` in its rest pose (§3.5: "skin should always be
/// extracted from the resting position of the animal"). Deterministic.
pub fn grow(anatomy: &Anatomy, params: &SkinParams) -> Result<(Skin, SkinStats), SkinError> {
    params.validate()?;
    let start = Instant::now();
    let state = AnatomyState::new(anatomy, &anatomy.rest_pose());
    let tissues: Vec<Tissue> = anatomy.ellipsoid_tags().iter().map(|t| t.tissue).collect();
    let mut stats = SkinStats::default();

    let t = Instant::now();
    let layout = layout(
        &state.ellipsoids,
        params.resolution,
        params.filter_iterations + 2,
    )?;
    let mut volume = voxelize(&state.ellipsoids, &tissues, layout);
    stats.resolution = layout.0;
    stats.voxelize_ms = ms(t);

    let t = Instant::now();
    filter(&mut volume.grid, params.filter_iterations, params.decay);
    stats.filter_ms = ms(t);

    let t = Instant::now();
    let mut mesh = extract(&volume.grid, params.threshold);
    if mesh.triangles.is_empty() {
        return Err(SkinError::NoSurface(params.threshold));
    }
    stats.dropped_specks = mesh.drop_specks(SPECK_FRACTION);
    stats.extract_ms = ms(t);

    let t = Instant::now();
    let n = mesh.positions.len();
    let mut skin = Skin {
        rest_positions: Vec::with_capacity(n),
        triangles: mesh.triangles,
        ellipsoid: Vec::with_capacity(n),
        anchor: Vec::with_capacity(n),
        virtual_anchor: Vec::with_capacity(n),
        anchor_length: Vec::with_capacity(n),
        anchor_stiffness: vec![params.anchor_stiffness; n],
        ..Default::default()
    };
    let all: Vec<u32> = (0..state.ellipsoids.len() as u32).collect();
    let index = EllipsoidIndex::new(&state.ellipsoids, 4.0 * volume.grid.spacing);
    let mut cand = Vec::new();
    for &p in &mesh.positions {
        // A point pushed out of one ellipsoid may land in a neighbour: anchor
        // again from there (with every ellipsoid containing it as a
        // candidate), a few times at most.
        let mut at = p;
        let mut anchoring = None;
        for _ in 0..8 {
            candidates(&volume, at, &mut cand);
            index.containing(&state.ellipsoids, at, &mut cand);
            let list = if cand.is_empty() { &all } else { &cand };
            let (a, moved) = anchor_point(&state.ellipsoids, list, at, params.min_anchor_distance)
                .expect("an anatomy with a surface has ellipsoids");
            let again = a.pushed;
            at = moved;
            anchoring = Some(a);
            if !again {
                break;
            }
        }
        let a = anchoring.expect("anchored at least once");
        stats.pushed_points += (at != p) as usize;
        skin.rest_positions.push(at);
        skin.ellipsoid.push(a.ellipsoid);
        skin.anchor.push(a.anchor);
        skin.virtual_anchor.push(a.point);
        skin.anchor_length.push(a.length);
    }
    stats.anchor_ms = ms(t);

    let t = Instant::now();
    stats.topology = skin.rebuild_edges(params.edge_stiffness);
    stats.extract_ms += ms(t);
    stats.build_ms = ms(start);
    Ok((skin, stats))
}

/// Checks of a grown skin, kept out of [`grow`] (they cost as much as
/// anchoring): how far each Newton anchor is from the true nearest surface
/// point (bisection to full precision), relative to the ellipsoid's
/// smallest axis, at most; and how many points lie inside any ellipsoid.
pub fn diagnose(anatomy: &Anatomy, skin: &Skin, stats: &mut SkinStats) {
    let state = AnatomyState::new(anatomy, &anatomy.rest_pose());
    stats.max_closest_point_error = 0.0;
    for (v, &p) in skin.rest_positions.iter().enumerate() {
        let e = &state.ellipsoids[skin.ellipsoid[v] as usize];
        stats.max_closest_point_error =
            stats.max_closest_point_error.max(closest_point_error(e, p));
    }
    stats.inside_points = skin
        .rest_positions
        .iter()
        .filter(|&&p| {
            state
                .ellipsoids
                .iter()
                .any(|e| e.equation_world(p.into()) < 1.0 - 1e-4)
        })
        .count();
}
