//! Growing a skin from an anatomy (paper §3.5–3.6), in pipeline order:
//! `volume` (voxelize, then the filter of eq. 4), `isosurface` (marching
//! cubes; `separate` cuts the handles the filter made; smoothing and
//! `flip`s; `adapt`ive density; for an imported animal, a `fit` onto
//! its model's surface), [`topology`] (edges, closedness), `anchor`
//! (Newton closest points, eq. 5–15), joined by [`grow`];
//! `skin::parallel` shares the filter, the separation's contacts
//! and the anchoring among threads.

pub(crate) mod adapt;
pub(crate) mod anchor;
pub(crate) mod fit;
pub(crate) mod flip;
pub(crate) mod grid;
pub(crate) mod isosurface;
pub(crate) mod separate;
pub mod topology;
pub(crate) mod volume;

pub use isosurface::TriMesh;
pub use volume::{MAX_DENSITY, MAX_SAMPLES};

use super::{Skin, SkinError, SkinParams};
use crate::anatomy::{Anatomy, AnatomyState, Tissue};
use adapt::NEW;
use anchor::{Anchoring, EllipsoidIndex, anchor_point, candidates, closest_point_error};
use bevy::math::{UVec3, Vec3};
use bevy::platform::time::Instant;
use isosurface::extract;
use topology::Topology;
use volume::{layout, voxelize};

/// Isosurface pieces with fewer vertices than this fraction of the
/// largest piece are dropped (see [`isosurface::TriMesh::drop_specks`]).
pub const SPECK_FRACTION: f32 = 0.02;

/// Where `separate::untangle_on` holds the density of the samples that cut
/// a handle, as a fraction of the threshold: low enough that the two
/// surfaces stay a cell apart, high enough that they stay where the filter
/// put them elsewhere.
pub const SEPARATION_LEVEL: f32 = 0.5;

/// Figures of one skin build.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SkinStats {
    /// Samples along X, Y and Z.
    pub resolution: UVec3,
    /// Milliseconds per stage and in total.
    pub voxelize_ms: f64,
    /// Filter time.
    pub filter_ms: f64,
    /// Time spent cutting handles (`separate::untangle_on`).
    pub separate_ms: f64,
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
    /// Points pushed out (§3.6), each once.
    pub pushed_points: usize,
    /// Points left inside any ellipsoid after pushing out (set by
    /// [`diagnose`]).
    pub inside_points: usize,
    /// The mesh's topology.
    pub topology: Topology,
    /// Vertices of isosurface specks dropped ([`SPECK_FRACTION`]).
    pub dropped_specks: usize,
    /// Samples held below the threshold to cut handles
    /// (`separate::untangle_on`).
    pub separated_samples: usize,
    /// The segment pairs `separate::untangle_on` cut apart (indices into the
    /// tree, lower first, the farthest apart first); a handle cut within
    /// one segment's tissue adds none.
    pub separated_pairs: Vec<[u32; 2]>,
    /// Edges flipped to smooth the surface (`flip`).
    pub flipped_edges: usize,
    /// Of [`SkinStats::inside_points`], those inside a bone (a skin fitted
    /// onto its model may lie inside soft tissue, never inside a bone).
    pub inside_bone_points: usize,
    /// Points moved onto the model's surface ([`grow_onto`]; 0 without a
    /// model).
    pub fitted_points: usize,
    /// Time spent fitting the skin onto the model, ms.
    pub fit_ms: f64,
    /// What the adaptive density did (`adapt`; nothing with
    /// [`SkinParams::adaptive`] off).
    pub adapted: adapt::Adapted,
    /// Time spent adapting the density, ms.
    pub adapt_ms: f64,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Grows the skin of `anatomy` in its rest pose (§3.5: "skin should always be
/// extracted from the resting position of the animal"). Deterministic.
///
/// # Errors
/// [`SkinError`]: a parameter out of range (named), a volume too large to
/// make, or a threshold that leaves no surface around the anatomy.
///
/// # Example
/// ```no_run
/// # use bevy_fauna::prelude::*;
/// # use bevy_fauna::skin::{SkinParams, SkinState, grow};
/// let parts = AnimalParts::load("assets/animals/cat/cat.animal.ron")?;
/// let anatomy = Anatomy::try_from(&parts)?;
/// let (skin, stats) = grow(&anatomy, &SkinParams::default())?;
/// let mut state = SkinState::new(&skin, &anatomy);
/// let placed = AnatomyState::new(&anatomy, &anatomy.rest_pose());
/// state.step(&skin, &placed.ellipsoids, &RelaxSettings::default());
/// println!("{} points on a {} grid", skin.len(), stats.resolution);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn grow(anatomy: &Anatomy, params: &SkinParams) -> Result<(Skin, SkinStats), SkinError> {
    grow_onto(anatomy, params, None)
}

/// [`grow`], with the smoothed surface then fitted onto `model` (the
/// surface of the model the anatomy was imported from, in the animal
/// frame at rest; see `fit`) before it is anchored. Deterministic.
///
/// # Errors
///
/// As [`grow`].
pub fn grow_onto(
    anatomy: &Anatomy,
    params: &SkinParams,
    model: Option<&TriMesh>,
) -> Result<(Skin, SkinStats), SkinError> {
    grow_on(anatomy, params, model, crate::skin::parallel::build_pool())
}

/// [`grow_onto`] with the filter and the anchoring shared among
/// `workers`' threads ([`Workers`](crate::skin::Workers); [`grow`] and
/// [`grow_onto`] use [`build_pool`](crate::skin::build_pool));
/// the skin is bit for bit the one-thread build's ([`Serial`](crate::skin::Serial)).
///
/// # Errors
///
/// As [`grow`].
pub fn grow_on(
    anatomy: &Anatomy,
    params: &SkinParams,
    model: Option<&TriMesh>,
    workers: &dyn crate::skin::Workers,
) -> Result<(Skin, SkinStats), SkinError> {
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
    volume::filter_on(
        &mut volume.grid,
        params.filter_iterations,
        params.decay,
        workers,
    );
    stats.filter_ms = ms(t);

    let t = Instant::now();
    let mut mesh = extract(&volume.grid, params.threshold);
    if mesh.triangles.is_empty() {
        return Err(SkinError::NoSurface(params.threshold));
    }
    stats.extract_ms = ms(t);

    let t = Instant::now();
    if params.separation > 0 {
        let regions =
            separate::Regions::new(anatomy, params.separation).free_limbs(params.free_limbs);
        let level = SEPARATION_LEVEL * params.threshold;
        let cut = separate::untangle_on(
            &mut volume,
            &regions,
            params.threshold,
            level,
            &mut mesh,
            workers,
        );
        stats.separated_samples = cut.held;
        stats.separated_pairs = cut.pairs;
    }
    stats.separate_ms = ms(t);

    let t = Instant::now();
    stats.dropped_specks = mesh.drop_specks(SPECK_FRACTION);
    let kept = if params.smoothing > 0 {
        crate::skin::motion::contact::near_creases(
            anatomy,
            &mesh.positions,
            flip::CREASE_BAND * volume.grid.spacing,
        )
    } else {
        Vec::new()
    };
    stats.flipped_edges = mesh.smooth_and_flip_on(params.smoothing, &kept, workers);
    stats.extract_ms += ms(t);
    let fitted = model.is_some();
    let all: Vec<u32> = (0..state.ellipsoids.len() as u32).collect();
    let index = EllipsoidIndex::new(&state.ellipsoids, 4.0 * volume.grid.spacing);
    // A skin fitted onto the model keeps the model's surface, as a bound
    // one does: nothing is pushed out (the bones were cleared above).
    let min_distance = if fitted {
        f32::NEG_INFINITY
    } else {
        params.min_anchor_distance
    };
    let anchor = |p: Vec3, cand: &mut Vec<u32>| {
        // A point pushed out of one ellipsoid may land in a neighbour: anchor
        // again from there (with every ellipsoid containing it as a
        // candidate), a few times at most.
        let mut at = p;
        let mut anchoring = None;
        for _ in 0..8 {
            candidates(&volume, at, cand);
            index.containing(&state.ellipsoids, at, cand);
            let list = if cand.is_empty() { &all } else { &*cand };
            let (mut a, mut moved) = anchor_point(&state.ellipsoids, list, at, min_distance)
                .expect("an anatomy with a surface has ellipsoids");
            // The samples' claims miss an ellipsoid hidden under denser
            // tissue: any ellipsoid nearer than the anchor found has its box
            // within that distance, so one more pass with those is exact.
            if !cand.is_empty() && index.near(&state.ellipsoids, at, a.length, cand) {
                (a, moved) = anchor_point(&state.ellipsoids, cand, at, min_distance)
                    .expect("an anatomy with a surface has ellipsoids");
            }
            let again = a.pushed;
            at = moved;
            anchoring = Some(a);
            if !again {
                break;
            }
        }
        (at, anchoring.expect("anchored at least once"))
    };
    // Adaptive density on the smoothed surface only (no smoothing: the
    // paper's surface as extracted); a skin fitted onto its model takes
    // the model's surface (below), so its density is the fit's.
    let mut first = None;
    if params.adaptive && params.smoothing > 0 && !fitted {
        let t = Instant::now();
        // Not where anchoring pushes the skin out of tissue (§3.6), nor
        // beside it: along their normals over a split's finer triangles,
        // such pushes fold the surface through itself. So the points are
        // pushed first; below, only those pushed or moved since are
        // anchored again.
        let anchored = crate::skin::parallel::map_chunks(
            workers,
            mesh.positions.len(),
            ANCHOR_CHUNK,
            |range| {
                let mut cand = Vec::new();
                mesh.positions[range]
                    .iter()
                    .map(|&p| anchor(p, &mut cand))
                    .collect()
            },
        );
        let was = mesh.positions.clone();
        let mut held: Vec<bool> = (0..was.len()).map(|v| kept.get(v) == Some(&true)).collect();
        for (v, &(at, _)) in anchored.iter().enumerate() {
            if at != was[v] {
                held[v] = true;
                mesh.positions[v] = at;
            }
        }
        let mut ring = held.clone();
        for t in &mesh.triangles {
            if t.iter().any(|&v| held[v as usize]) {
                t.iter().for_each(|&v| ring[v as usize] = true);
            }
        }
        let (adapted, origin) = mesh.adapt_tracked(&ring, workers);
        stats.adapted = adapted;
        stats.flipped_edges += stats.adapted.flips;
        stats.adapt_ms = ms(t);
        first = Some(Anchored {
            was,
            anchored,
            origin,
        });
    }

    if let Some(model) = model {
        let t = Instant::now();
        let spacing = volume.grid.spacing;
        let target = fit::subdivided(model, fit::SUBDIVISION);
        // Cells a third of the grid's: a query looks at fewer triangles.
        let surface = fit::Surface::new(&target.positions, &target.triangles, spacing / 3.0);
        stats.fitted_points = mesh.fit(&surface, fit::REACH * spacing).fitted;
        let bones: Vec<_> = (state.ellipsoids.iter().zip(&tissues))
            .filter(|(_, t)| **t == Tissue::Bone)
            .map(|(e, _)| *e)
            .collect();
        mesh.clear_bones(&bones, fit::BONE_CLEARANCE * params.min_anchor_distance);
        stats.flipped_edges += mesh.flip_except(&kept);
        stats.fit_ms = ms(t);
    }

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
    // Each point's anchoring alone: shared out in chunks. A point the
    // adaptive density left where anchoring found it (neither pushed nor
    // moved since) keeps that anchoring: the same bits, as anchoring is a
    // function of the point's place alone.
    let anchored = crate::skin::parallel::map_chunks(workers, n, ANCHOR_CHUNK, |range| {
        let mut cand = Vec::new();
        range
            .map(|v| {
                let p = mesh.positions[v];
                (first.as_ref().and_then(|f| f.still(v, p))).unwrap_or_else(|| anchor(p, &mut cand))
            })
            .collect()
    });
    for (v, (&p, (at, a))) in mesh.positions.iter().zip(anchored).enumerate() {
        // Once a point, whichever anchoring pushed it.
        let before = first.as_ref().is_some_and(|f| f.pushed(v));
        stats.pushed_points += (at != p || before) as usize;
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

/// Each point's anchoring before the adaptive density (by its index
/// then), with where it was and each point's index then.
struct Anchored {
    was: Vec<Vec3>,
    anchored: Vec<(Vec3, Anchoring)>,
    origin: Vec<u32>,
}

impl Anchored {
    /// Whether point `v` was pushed before the adaptive density.
    fn pushed(&self, v: usize) -> bool {
        let o = self.origin.get(v).map_or(NEW, |&o| o);
        o != NEW && self.anchored[o as usize].0 != self.was[o as usize]
    }

    /// Point `v`'s anchoring if it was there then and anchoring left it
    /// there (not pushed).
    fn still(&self, v: usize, p: Vec3) -> Option<(Vec3, Anchoring)> {
        let o = *self.origin.get(v)? as usize;
        let &(at, a) = self.anchored.get(o)?;
        (at == self.was[o] && p == at).then_some((at, a))
    }
}

/// Points a thread anchors at a time ([`grow_on`]).
const ANCHOR_CHUNK: usize = 256;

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
    let tags = anatomy.ellipsoid_tags();
    stats.inside_bone_points = skin
        .rest_positions
        .iter()
        .filter(|&&p| {
            (state.ellipsoids.iter().zip(&tags))
                .any(|(e, t)| t.tissue == Tissue::Bone && e.equation_world(p.into()) < 1.0 - 1e-4)
        })
        .count();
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
