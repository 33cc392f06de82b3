//! The skin (paper §3.4–3.8), read as a pipeline:
//!
//! 1. [`grow()`]: the rest skin from the anatomy (§3.5–3.6): voxelize,
//!    filter, extract the isosurface, build the edges, anchor every point.
//! 2. [`modify`]: the user's settings over it (§3.7): per-segment spring
//!    constants, moved points, brush strokes.
//! 3. [`motion`]: every frame, reproject from the ellipsoid frames and
//!    relax with the edge and anchor springs (§3.8); or play a baked clip.
//! 4. [`mesh`]: the Bevy mesh the state is written into.
//!
//! Beside the pipeline: [`bind`] (a model's own mesh as the skin instead of
//! a grown one: welded, anchored by its skin weights), [`bake`] (the skin
//! saved so it loads without growing), [`coat`] (solid-texture colour) and
//! [`blend`] (linear-blend and dual-quaternion skinning, the baselines
//! measured against). Plain data and functions; no Bevy `App` needed.

pub mod bake;
pub mod bind;
pub mod blend;
pub mod coat;
pub mod compare;
#[cfg(feature = "render")]
pub mod gpu;
pub(crate) mod grow;
pub mod intersect;
pub mod mesh;
pub mod modify;
pub mod motion;
pub(crate) mod parallel;

#[cfg(test)]
mod tests;

pub use grow::{
    MAX_DENSITY, MAX_SAMPLES, SEPARATION_LEVEL, SPECK_FRACTION, SkinStats, TriMesh, diagnose, grow,
    grow_on, grow_onto, topology,
};
#[cfg(feature = "render")]
pub(crate) use motion::relax::greedy_colors;
pub use motion::relax::{
    CHEBYSHEV_MARGIN, PLACE_CHUNK, RelaxSettings, SHARED_SWEEP_POINTS, SkinState, SpringSum,
    SpringTable, SweepOrder,
};
pub use parallel::{MAX_BUILD_THREADS, Serial, Workers, build_pool};

use bevy::math::Vec3;
use bevy::reflect::Reflect;
use grow::topology::{Adjacency, Topology};
use serde::{Deserialize, Serialize};

/// Skin generation parameters (the skin part file's settings).
#[derive(Clone, Debug, PartialEq, Reflect, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SkinParams {
    /// Cells along the longest side of the animal's bounding box (cells are
    /// cubes); the paper's two-armed structure used 60, the cat 83.
    pub resolution: u32,
    /// Filter passes (eq. 4); "five is often good".
    pub filter_iterations: u32,
    /// Filter decay (eq. 4); default 2.
    pub decay: f32,
    /// Density of the isosurface, between 0 (air) and the largest tissue
    /// density ([`grow::volume::MAX_DENSITY`]).
    pub threshold: f32,
    /// Skin points closer than this to their anchor ellipsoid (or inside
    /// it) are pushed out to this distance (§3.6), in metres.
    pub min_anchor_distance: f32,
    /// Default spring constant `k` of skin–skin edges (§3.8; paper: 1).
    pub edge_stiffness: f32,
    /// Default `k` of the edge to each point's virtual anchor (paper: 1).
    pub anchor_stiffness: f32,
    /// Pairs of Taubin λ|μ smoothing passes over the extracted surface
    /// before anchoring ([`grow::isosurface::TriMesh::smooth`]; 0: the
    /// paper's isosurface as it is).
    pub smoothing: u32,
    /// Segments at least this many joints apart in the tree are kept apart
    /// where their tissue makes a handle (`grow::separate`: an arm grown
    /// into the torso, a folded foot against its thigh), and every piece of
    /// the skin is made a sphere; 0: the paper's way, whatever the filter
    /// bridges merges. The default 2 lets any two segments but a parent and
    /// its child be cut (those only where they fold onto each other).
    pub separation: u32,
    /// Tissue of segments at least `separation` (and two) joints apart is
    /// cut wherever it touches away from every joint between them, loop
    /// or none (`grow::separate::Regions::free_limbs`): a human's arms
    /// hang free of its belly and hips. Off by default: a quadruped's
    /// upper limbs lie inside its trunk's skin, and a toad's legs fold
    /// into its flanks.
    pub free_limbs: bool,
    /// Gather the smoothed surface's points where it bends and thin them
    /// where it is flat, at about the same count (`grow::adapt`); off:
    /// the marching cubes' even cells (the paper's). Needs `smoothing`
    /// (none: the surface as extracted), and is not used by a skin fitted
    /// onto its model (the fit sets its points).
    pub adaptive: bool,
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
            smoothing: DEFAULT_SMOOTHING,
            separation: DEFAULT_SEPARATION,
            free_limbs: false,
            adaptive: true,
        }
    }
}

/// Default [`SkinParams::smoothing`].
pub const DEFAULT_SMOOTHING: u32 = 10;

/// Default [`SkinParams::separation`].
pub const DEFAULT_SEPARATION: u32 = 2;

/// Why a skin cannot be grown.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SkinError {
    /// The volume cannot be made.
    #[error(transparent)]
    Volume(#[from] grow::volume::VolumeError),
    /// A parameter is out of range.
    #[error("{0}")]
    Parameter(String),
    /// The threshold leaves no surface.
    #[error("no skin surface at threshold {0}: every sample is on one side of it")]
    NoSurface(f32),
}

impl SkinParams {
    /// Checks every parameter, naming the bad one.
    ///
    /// # Errors
    ///
    /// [`SkinError::Parameter`], naming the first parameter out of range.
    pub fn validate(&self) -> Result<(), SkinError> {
        let bad = |m: String| Err(SkinError::Parameter(m));
        if self.resolution < 2 {
            return bad(format!(
                "resolution must be at least 2, got {}",
                self.resolution
            ));
        }
        if self.resolution > grow::volume::MAX_RESOLUTION {
            return bad(format!(
                "resolution must be at most {}, got {}",
                grow::volume::MAX_RESOLUTION,
                self.resolution
            ));
        }
        if self.filter_iterations > 64 {
            return bad(format!(
                "filter_iterations must be at most 64, got {}",
                self.filter_iterations
            ));
        }
        if self.smoothing > 100 {
            return bad(format!(
                "smoothing must be at most 100, got {}",
                self.smoothing
            ));
        }
        if !(self.decay.is_finite() && self.decay >= 0.0) {
            return bad(format!(
                "decay must be zero or positive, got {}",
                self.decay
            ));
        }
        if !(self.threshold > 0.0 && self.threshold < grow::volume::MAX_DENSITY) {
            return bad(format!(
                "threshold must be inside the density range (0, {}), got {}",
                grow::volume::MAX_DENSITY,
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
    /// Compressed edges push back, as with [`RelaxSettings::wrinkles`], for
    /// this skin whatever the settings: set for a model's own mesh
    /// ([`bind`]), whose few long edges otherwise let relaxation shrink it
    /// (measured on the husky's walk: 0.932 of its volume at worst, against
    /// 0.943 with pushing and 0.942 under LBS). Grown skins keep the paper's
    /// pull-only edges. Not kept in bake files (they hold grown skins).
    pub compressed_edges_push: bool,
    /// Per point: its mass for jiggle ([`motion::jiggle`]; §3.7's per
    /// segment and brush settings set it). Empty: every point
    /// [`motion::jiggle::DEFAULT_MASS`]. Not kept in bake files: the skin
    /// file sets it again on load.
    pub mass: Vec<f32>,
    /// Per point: its damping ratio for jiggle, like [`Self::mass`] (empty:
    /// [`motion::jiggle::DEFAULT_DAMPING`]).
    pub damping: Vec<f32>,
    /// Per point (CSR over [`Self::follow`]; empty for grown skins): where
    /// its terms start. A model's own mesh ([`bind`]) carries the model's
    /// skin weights, see [`Self::follow`].
    #[reflect(ignore)]
    pub follow_first: Vec<u32>,
    /// Terms `(segment, β)` with `Σβ = 0`: each frame a point is reprojected
    /// (§3.8) and then moved by `Σ β S_k r`, `S_k` segment `k`'s motion
    /// from rest and `r` the point's rest position. This is a share of the
    /// difference between the model's own blend of its segments (LBS) and
    /// the motion of the point's anchor: a deviation from the paper for
    /// bound meshes, whose points the artist shared between segments (a
    /// rump weighted to thigh, tail and pelvis). Riding one segment rigidly
    /// there, neighbours that ride others tear the surface apart when the
    /// leg swings (the husky's jump); following the shares they do not.
    #[reflect(ignore)]
    pub follow: Vec<(u32, f32)>,
    /// What relaxation derives from the fields above, built on first use
    /// and shared by every animal wearing this skin.
    #[reflect(ignore)]
    derived: Derived,
}

/// A skin's [`SpringTable`], built once: equal whatever it holds (it is
/// derived), dropped by [`Skin::changed`].
#[derive(Clone, Default)]
struct Derived(std::sync::OnceLock<SpringTable>);

impl PartialEq for Derived {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl std::fmt::Debug for Derived {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.get().is_some() {
            "Derived(built)"
        } else {
            "Derived(not built)"
        })
    }
}

impl Skin {
    /// How far the points rest from their tissue: the median and 95th
    /// percentile of each point's rest distance to its anchor on its
    /// ellipsoid ([`Self::anchor_length`]), over the rest skin's
    /// bounding-box diagonal. `(0, 0)` for an empty skin.
    pub fn tissue_distance(&self) -> (f32, f32) {
        let (lo, hi) = point_bounds(&self.rest_positions);
        let diagonal = (hi - lo).length();
        let mut d: Vec<f32> = self
            .anchor_length
            .iter()
            .copied()
            .filter(|x| x.is_finite())
            .collect();
        if d.is_empty() || diagonal.is_nan() || diagonal <= 0.0 {
            return (0.0, 0.0);
        }
        d.sort_by(f32::total_cmp);
        let at = |q: f32| d[((d.len() - 1) as f32 * q).round() as usize] / diagonal;
        (at(0.5), at(0.95))
    }

    /// Whether this is a model's own mesh bound to an anatomy
    /// ([`bind`]: it carries the model's skin weights, [`Self::follow`]),
    /// not a grown skin.
    pub fn is_bound(&self) -> bool {
        self.follow_first.len() == self.len() + 1
    }

    /// Number of skin points.
    pub fn len(&self) -> usize {
        self.rest_positions.len()
    }

    /// Whether the skin has no point.
    pub fn is_empty(&self) -> bool {
        self.rest_positions.is_empty()
    }

    /// The mean rest length of the skin's edges (0 without edges): the
    /// skin's own scale, for tolerances.
    pub fn mean_edge_length(&self) -> f32 {
        let finite = self.rest_length.iter().filter(|l| l.is_finite());
        let (sum, count) = finite.fold((0.0f64, 0usize), |(s, c), &l| (s + l as f64, c + 1));
        if count == 0 {
            0.0
        } else {
            (sum / count as f64) as f32
        }
    }

    /// What relaxation reads from this skin, built on first use.
    pub fn spring_table(&self) -> &SpringTable {
        self.derived.0.get_or_init(|| SpringTable::new(self))
    }

    /// Call after changing the skin's arrays directly (every method here
    /// that edits the skin does): relaxation reads constants derived from
    /// them, built once per skin.
    pub fn changed(&mut self) {
        self.derived = Derived::default();
    }

    /// Recomputes the edges and rest lengths from the triangles and rest
    /// positions, with every edge at stiffness `k`.
    pub fn rebuild_edges(&mut self, k: f32) -> Topology {
        self.changed();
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

/// Area-weighted vertex normals of `triangles` over `positions` (unit;
/// zero where no triangle has area). Every index must be in range.
pub(crate) fn vertex_normals(positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    let mut normals = vec![Vec3::ZERO; positions.len()];
    for &t in triangles {
        let [a, b, c] = t.map(|v| positions[v as usize]);
        let n = (b - a).cross(c - a);
        for v in t {
            normals[v as usize] += n;
        }
    }
    for n in &mut normals {
        *n = n.normalize_or_zero();
    }
    normals
}

/// The axis-aligned box around `points`: `(min, max)`, or
/// `(Vec3::MAX, Vec3::MIN)` (not finite) when there are none.
pub fn point_bounds(points: &[Vec3]) -> (Vec3, Vec3) {
    points.iter().fold((Vec3::MAX, Vec3::MIN), |(lo, hi), p| {
        (lo.min(*p), hi.max(*p))
    })
}
