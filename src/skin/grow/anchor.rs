//! Anchoring (paper §3.6): each skin point to its nearest ellipsoid, with
//! its anchor and virtual anchor stored in that ellipsoid's frame divided by
//! its axes, so they follow the ellipsoid as a muscle changes shape.

use super::volume::{UNCLAIMED, Volume};
use crate::ellipsoid::{PlacedEllipsoid, closest_point, closest_point_reference, surface_normal};
use bevy::math::{DVec3, IVec3, Vec3, Vec3A};

/// One skin point's attachment to the anatomy.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Anchoring {
    /// Index of the anchor ellipsoid.
    pub ellipsoid: u32,
    /// The anchor: the nearest point on the ellipsoid, parameterised (its
    /// position in the ellipsoid frame divided by the axes).
    pub anchor: Vec3,
    /// The skin point's rest position (its virtual anchor), parameterised.
    pub point: Vec3,
    /// Rest distance from the skin point to its anchor.
    pub length: f32,
    /// Whether the point was pushed out (it was inside the ellipsoid or
    /// closer than the minimum distance).
    pub pushed: bool,
}

/// Candidate ellipsoids for a point: those that claimed the samples
/// nearest it. Scans the 3×3×3 samples around it, then shells one sample
/// wider until something is found. Only a start: the nearest of them
/// bounds the search [`EllipsoidIndex::near`] then makes exact.
pub fn candidates(volume: &Volume, p: Vec3, out: &mut Vec<u32>) {
    out.clear();
    let g = &volume.grid;
    let dims = g.dims.as_ivec3();
    // A point off the grid (or not finite) starts from its nearest sample:
    // its cell as read would overflow the shells' bounds.
    let c = ((p - g.origin) / g.spacing)
        .round()
        .as_ivec3()
        .clamp(IVec3::ZERO, (dims - 1).max(IVec3::ZERO));
    let max_r = dims.max_element();
    let mut r = 1;
    let mut inner = -1; // the radius already scanned
    while r <= max_r {
        let lo = (c - IVec3::splat(r)).max(IVec3::ZERO);
        let hi = (c + IVec3::splat(r)).min(dims - 1);
        for z in lo.z..=hi.z {
            let dz = (z - c.z).abs() > inner;
            for y in lo.y..=hi.y {
                let dy = dz || (y - c.y).abs() > inner;
                let row = g.index(0, y as u32, z as u32);
                let mut x = lo.x;
                while x <= hi.x {
                    if !dy && (x - c.x).abs() <= inner {
                        // Inside the part already scanned: jump across it.
                        x = c.x + inner + 1;
                        continue;
                    }
                    let id = volume.claims[row + x as usize];
                    if id != UNCLAIMED && !out.contains(&id) {
                        out.push(id);
                    }
                    x += 1;
                }
            }
        }
        if !out.is_empty() {
            break;
        }
        inner = r;
        r += 1;
    }
}

/// Ellipsoids by region: the bounding box of every ellipsoid entered into a
/// coarse grid of blocks, so the ellipsoids containing a point are found by
/// testing only those whose boxes overlap its block. Catches ellipsoids
/// smaller than a sample spacing, which claim no sample.
#[derive(Clone, Debug)]
pub struct EllipsoidIndex {
    origin: Vec3,
    block: f32,
    dims: IVec3,
    lists: Vec<Vec<u32>>,
    /// Per ellipsoid, the first block of its box (the lowest in z, y, x):
    /// where a search whose blocks overlap its box meets it first.
    first: Vec<IVec3>,
}

impl EllipsoidIndex {
    /// Indexes `ellipsoids` with blocks of side `block`.
    pub fn new(ellipsoids: &[PlacedEllipsoid], block: f32) -> Self {
        let (lo, hi) = ellipsoids.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), e| {
                let (a, b) = e.world_bounds();
                (lo.min(a), hi.max(b))
            },
        );
        let block = block.max(1e-6);
        let dims = if lo.is_finite() && hi.is_finite() {
            (((hi - lo) / block).floor().as_ivec3() + 1).min(IVec3::splat(256))
        } else {
            IVec3::ONE
        };
        let block = if lo.is_finite() {
            block.max(((hi - lo) / 255.0).max_element())
        } else {
            block
        };
        let mut index = Self {
            origin: if lo.is_finite() { lo } else { Vec3::ZERO },
            block,
            dims,
            lists: vec![Vec::new(); (dims.x * dims.y * dims.z) as usize],
            first: vec![IVec3::MAX; ellipsoids.len()],
        };
        for (i, e) in ellipsoids.iter().enumerate() {
            let (a, b) = e.world_bounds();
            if !(a.is_finite() && b.is_finite()) {
                continue;
            }
            let (a, b) = (index.cell(a), index.cell(b));
            index.first[i] = a;
            for z in a.z..=b.z {
                for y in a.y..=b.y {
                    for x in a.x..=b.x {
                        let k = (x + index.dims.x * (y + index.dims.y * z)) as usize;
                        index.lists[k].push(i as u32);
                    }
                }
            }
        }
        index
    }

    fn cell(&self, p: Vec3) -> IVec3 {
        ((p - self.origin) / self.block)
            .floor()
            .as_ivec3()
            .clamp(IVec3::ZERO, self.dims - 1)
    }

    /// Adds to `out` every ellipsoid that may lie within `radius` of `p`
    /// (its box overlaps the cube around `p`, and its lower bound is below
    /// `radius`) and is not in it yet; returns whether any was added.
    pub fn near(
        &self,
        ellipsoids: &[PlacedEllipsoid],
        p: Vec3,
        radius: f32,
        out: &mut Vec<u32>,
    ) -> bool {
        if !(radius.is_finite() && p.is_finite()) {
            return false;
        }
        let (a, b) = (self.cell(p - radius), self.cell(p + radius));
        let before = out.len();
        for z in a.z..=b.z {
            for y in a.y..=b.y {
                for x in a.x..=b.x {
                    let k = (x + self.dims.x * (y + self.dims.y * z)) as usize;
                    for &i in &self.lists[k] {
                        // Each ellipsoid once, in the first of the search's
                        // blocks its box covers (where the scan meets it
                        // first): the same order as looking at it in
                        // every block, without its bound made again.
                        let first = self.first[i as usize].max(a);
                        if first == IVec3::new(x, y, z)
                            && !out.contains(&i)
                            && lower_bound(&ellipsoids[i as usize], p) < radius
                        {
                            out.push(i);
                        }
                    }
                }
            }
        }
        out.len() > before
    }

    /// Adds to `out` every ellipsoid that contains `p` and is not in it yet.
    pub fn containing(&self, ellipsoids: &[PlacedEllipsoid], p: Vec3, out: &mut Vec<u32>) {
        let c = self.cell(p);
        let k = (c.x + self.dims.x * (c.y + self.dims.y * c.z)) as usize;
        for &i in &self.lists[k] {
            if !out.contains(&i) && ellipsoids[i as usize].equation_world(Vec3A::from(p)) < 1.0 {
                out.push(i);
            }
        }
    }
}

/// Signed distance from a world point to an ellipsoid's surface (negative
/// inside), with the nearest surface point in the ellipsoid frame.
pub fn nearest_on(e: &PlacedEllipsoid, world: Vec3) -> (f32, DVec3) {
    let local = DVec3::from(Vec3::from(e.to_local.transform_point(world)));
    let axes = e.axes.as_dvec3();
    let near = closest_point(axes, local);
    let d = (near - local).length();
    let inside = (local / axes).length_squared() < 1.0;
    ((if inside { -d } else { d }) as f32, near)
}

/// A lower bound of the signed distance from `world` to the ellipsoid.
///
/// With `q = |p / axes|` in the ellipsoid frame, dividing by the axes
/// shrinks distances by at most `1/a_min` and at least `1/a_max`, and the
/// unit sphere is `|q − 1|` away, so the distance outside is at least
/// `a_min (q − 1)` and the depth inside at most `a_max (1 − q)`.
pub(crate) fn lower_bound(e: &PlacedEllipsoid, world: Vec3) -> f32 {
    let q = e.world_to_param(Vec3A::from(world)).length();
    let sphere = (world - Vec3::from(e.to_world.translation)).length() - e.axes.max_element();
    let scaled = if q >= 1.0 {
        e.axes.min_element() * (q - 1.0)
    } else {
        -e.axes.max_element() * (1.0 - q)
    };
    // Slack for rounding: the bound only orders and prunes.
    sphere.max(scaled) - 1e-6
}

/// Anchors one skin point (§3.6) to the nearest of `candidates`; a point
/// inside its ellipsoid or closer than `min_distance` is first moved out
/// along the ellipsoid normal at its anchor to `min_distance`.
///
/// Returns the anchoring and the (possibly moved) world position; `None`
/// when there is no candidate.
pub fn anchor_point(
    ellipsoids: &[PlacedEllipsoid],
    candidates: &[u32],
    world: Vec3,
    min_distance: f32,
) -> Option<(Anchoring, Vec3)> {
    // Visit candidates by a lower bound of their signed distance and stop
    // once it passes the best exact distance, so most never need the
    // Newton iteration.
    let mut order: [(f32, u32); 64] = [(0.0, 0); 64];
    let mut bounds: Vec<(f32, u32)> = Vec::new();
    let list: &mut [(f32, u32)] = if candidates.len() <= order.len() {
        for (slot, &id) in order.iter_mut().zip(candidates) {
            *slot = (lower_bound(&ellipsoids[id as usize], world), id);
        }
        &mut order[..candidates.len()]
    } else {
        bounds.extend(
            candidates
                .iter()
                .map(|&id| (lower_bound(&ellipsoids[id as usize], world), id)),
        );
        &mut bounds
    };
    list.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut best: Option<(u32, (f32, DVec3))> = None;
    for &(bound, id) in list.iter() {
        if best.is_some_and(|(_, (d, _))| bound >= d) {
            break;
        }
        let r = nearest_on(&ellipsoids[id as usize], world);
        if best.is_none_or(|(_, (d, _))| r.0 < d) {
            best = Some((id, r));
        }
    }
    let (id, (dist, near)) = best?;
    let e = &ellipsoids[id as usize];
    let axes = e.axes.as_dvec3();
    let mut p = world;
    let pushed = dist < min_distance;
    if pushed {
        let n = surface_normal(axes, near);
        let local = near + n * min_distance as f64;
        p = Vec3::from(e.to_world.transform_point(Vec3A::from(local.as_vec3())));
    }
    let near_world = Vec3::from(e.to_world.transform_point(Vec3A::from(near.as_vec3())));
    Some((
        Anchoring {
            ellipsoid: id,
            anchor: (near / axes).as_vec3(),
            point: Vec3::from(e.world_to_param(Vec3A::from(p))),
            length: (p - near_world).length(),
            pushed,
        },
        p,
    ))
}

/// How far the Newton anchor of a point is from the true nearest surface
/// point (bisection to full precision), relative to the ellipsoid's
/// smallest axis.
pub fn closest_point_error(e: &PlacedEllipsoid, world: Vec3) -> f32 {
    let local = DVec3::from(Vec3::from(e.to_local.transform_point(world)));
    let axes = e.axes.as_dvec3();
    let newton = closest_point(axes, local);
    let reference = closest_point_reference(axes, local);
    // Compare distances: a point on a symmetry plane may have two nearest
    // points, equally good.
    let err = ((newton - local).length() - (reference - local).length()).abs();
    (err / axes.min_element()) as f32
}
