//! The density volume (paper §3.5): ellipsoids voxelized into a grid, each
//! sample remembering which ellipsoid claimed it, then Gaussian-filtered
//! (eq. 4).

#[cfg(test)]
mod tests;

use super::grid::Grid;
use crate::anatomy::Tissue;
use crate::ellipsoid::PlacedEllipsoid;
use crate::skin::Workers;
use crate::skin::parallel::fill_chunks;
use bevy::math::{Mat3, UVec3, Vec3};

/// The largest number of samples a volume may have: 2²⁶ (about 406³), i.e.
/// 256 MiB of densities plus 256 MiB of claims. Larger requests are an
/// error, never an allocation.
pub const MAX_SAMPLES: u64 = 1 << 26;

/// No ellipsoid claimed this sample.
pub const UNCLAIMED: u32 = u32::MAX;

/// Density of a sample inside an ellipsoid of each tissue, decreasing for
/// bone, muscle, tendon and stuffing (§3.5); air is 0.
pub fn density(tissue: Tissue) -> f32 {
    match tissue {
        Tissue::Bone => 4.0,
        Tissue::Muscle => 3.0,
        Tissue::Tendon => 2.0,
        Tissue::Stuffing => 1.0,
    }
}

/// The largest density any tissue has.
pub const MAX_DENSITY: f32 = 4.0;

/// A density volume and, per sample, the ellipsoid that claimed it.
#[derive(Clone, Debug, PartialEq)]
pub struct Volume {
    /// Densities.
    pub grid: Grid,
    /// Per sample, the index of the densest ellipsoid containing it (the
    /// first of equals), or [`UNCLAIMED`].
    pub claims: Vec<u32>,
}

/// Why a volume cannot be made.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum VolumeError {
    /// Resolution 0 or 1.
    #[error("resolution must be at least 2, got {0}")]
    Resolution(u32),
    /// The grid would exceed [`MAX_SAMPLES`].
    #[error(
        "a {0}×{1}×{2} volume exceeds the limit of {MAX_SAMPLES} samples; lower the resolution"
    )]
    TooLarge(u64, u64, u64),
    /// Nothing to voxelize.
    #[error("the anatomy has no valid ellipsoid to grow a skin from")]
    Empty,
}

/// The most cells along a grid's longest side (and the most margin).
pub const MAX_RESOLUTION: u32 = 4096;

/// The grid layout for `ellipsoids`: cubic cells, `resolution` cells along
/// the longest side of their bounding box, and `margin` extra cells on
/// every side (room for the filter to spread and the surface to close).
///
/// # Errors
///
/// [`VolumeError`]: a resolution under 2, or a resolution or margin past
/// [`MAX_RESOLUTION`] (checked before any arithmetic on it).
pub fn layout(
    ellipsoids: &[PlacedEllipsoid],
    resolution: u32,
    margin: u32,
) -> Result<(UVec3, Vec3, f32), VolumeError> {
    if resolution < 2 {
        return Err(VolumeError::Resolution(resolution));
    }
    if resolution > MAX_RESOLUTION || margin > MAX_RESOLUTION {
        // Before any arithmetic on it: cells near `u32::MAX` overflow.
        let r = u64::from(resolution.max(margin));
        return Err(VolumeError::TooLarge(r, r, r));
    }
    let (lo, hi) = ellipsoids
        .iter()
        .filter(|e| e.axes.is_finite() && e.to_world.translation.is_finite())
        .fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), e| {
                let (a, b) = e.world_bounds();
                (lo.min(a), hi.max(b))
            },
        );
    if !(lo.is_finite() && hi.is_finite()) {
        return Err(VolumeError::Empty);
    }
    let size = (hi - lo).max(Vec3::splat(1e-6));
    let spacing = size.max_element() / resolution as f32;
    let cells = (size / spacing).ceil().as_uvec3();
    let dims = cells + UVec3::splat(1 + 2 * margin);
    let d = dims.as_u64vec3();
    if d.x * d.y * d.z > MAX_SAMPLES {
        return Err(VolumeError::TooLarge(d.x, d.y, d.z));
    }
    let origin = lo - Vec3::splat(margin as f32 * spacing);
    Ok((dims, origin, spacing))
}

/// Voxelizes `ellipsoids` (with their tissue types) into a grid of the
/// given layout (§3.5). For each ellipsoid only the samples inside its
/// world-space bounding box are tested, by mapping them into the ellipsoid
/// frame (divided by the axes) and solving the ellipsoid equation; the map
/// is affine, so it is stepped along each row rather than recomputed.
pub fn voxelize(
    ellipsoids: &[PlacedEllipsoid],
    tissues: &[Tissue],
    (dims, origin, spacing): (UVec3, Vec3, f32),
) -> Volume {
    let mut grid = Grid::zeros(dims, origin, spacing);
    let mut claims = vec![UNCLAIMED; grid.len()];
    for (id, (e, &tissue)) in ellipsoids.iter().zip(tissues).enumerate() {
        if !(e.axes.is_finite() && e.axes.min_element() > 0.0 && e.to_world.translation.is_finite())
        {
            continue;
        }
        let rho = density(tissue);
        let (lo, hi) = e.world_bounds();
        let first = ((lo - origin) / spacing).ceil().max(Vec3::ZERO).as_uvec3();
        let last = ((hi - origin) / spacing)
            .floor()
            .min((dims - 1).as_vec3())
            .max(Vec3::splat(-1.0));
        if last.min_element() < 0.0 {
            continue;
        }
        let last = last.as_uvec3();
        // param(p) = M p + t, with M = diag(1/axes) Rᵀ.
        let m = Mat3::from_diagonal(1.0 / e.axes) * Mat3::from_quat(e.to_local.rotation);
        let t = Vec3::from(e.to_local.translation) / e.axes;
        let step_x = m.x_axis * spacing;
        for z in first.z..=last.z {
            for y in first.y..=last.y {
                let p0 = grid.position(first.x, y, z);
                let mut q = m * p0 + t;
                let row = grid.index(0, y, z);
                for x in first.x..=last.x {
                    if q.length_squared() <= 1.0 {
                        let i = row + x as usize;
                        if rho > grid.values[i] {
                            grid.values[i] = rho;
                            claims[i] = id as u32;
                        } else if claims[i] == UNCLAIMED {
                            claims[i] = id as u32;
                        }
                    }
                    q += step_x;
                }
            }
        }
    }
    Volume { grid, claims }
}

/// Applies the paper's 27-point Gaussian (eq. 4, `w_i = decay^i /
/// (decay + 2)³`) `iterations` times, each result being the maximum of the
/// filtered value and the unfiltered (voxelized) value, so the filtering
/// spreads outward from the animal (§3.5). Samples outside the grid are air.
///
/// The stencil is the product of `[1, decay, 1] / (decay + 2)` along each
/// axis, so it runs as three 3-tap passes (9 multiply-adds per sample
/// instead of 27) with the same result to rounding.
#[cfg(test)]
pub fn filter(grid: &mut Grid, iterations: u32, decay: f32) {
    filter_on(grid, iterations, decay, &crate::skin::Serial);
}

/// From this many samples [`filter_on`] shares its passes (the default
/// resolution's grids, a few hundred thousand samples, filter in about
/// what starting the threads for each of their 15 passes would cost).
pub const SHARED_FILTER_SAMPLES: usize = 1 << 20;

/// [`filter`] with each pass shared among `workers`' threads, slabs of
/// the grid at a time: the same grid to the bit.
pub fn filter_on(grid: &mut Grid, iterations: u32, decay: f32, workers: &dyn Workers) {
    if iterations == 0 {
        return;
    }
    let original = grid.values.clone();
    let mut tmp = vec![0.0f32; grid.len()];
    let d = grid.dims;
    let weights = (1.0 / (decay + 2.0), decay / (decay + 2.0));
    let lens = [d.x as usize, d.y as usize, d.z as usize];
    let slab = lens[0] * lens[1];
    // Slabs enough for a few thousand samples a part.
    let chunk = slab * (4096 / slab.max(1)).max(1);
    // A small grid's passes are done before threads would have started.
    let serial = crate::skin::Serial;
    let workers = if grid.len() >= SHARED_FILTER_SAMPLES {
        workers
    } else {
        &serial
    };
    for _ in 0..iterations {
        for axis in 0..3 {
            let src = &grid.values;
            fill_chunks(workers, &mut tmp, chunk, |start, out| {
                pass(src, out, start / slab, lens, axis, weights);
                if axis == 2 {
                    for (v, o) in out.iter_mut().zip(&original[start..]) {
                        *v = v.max(*o);
                    }
                }
            });
            std::mem::swap(&mut grid.values, &mut tmp);
        }
    }
}

/// One 3-tap pass along `axis` (weights `(side, middle)`) of the slabs of
/// constant Z from `z0` that `dst` holds, reading `src`, the whole grid.
fn pass(
    src: &[f32],
    dst: &mut [f32],
    z0: usize,
    [nx, ny, nz]: [usize; 3],
    axis: usize,
    (w_side, w_mid): (f32, f32),
) {
    let slab = nx * ny;
    for (dz, out_slab) in dst.chunks_exact_mut(slab).enumerate() {
        let z = z0 + dz;
        for (y, out) in out_slab.chunks_exact_mut(nx).enumerate() {
            let base = z * slab + y * nx;
            let mid = &src[base..base + nx];
            if axis == 0 {
                // Along the row itself.
                for i in 0..nx {
                    let l = if i > 0 { mid[i - 1] } else { 0.0 };
                    let r = if i + 1 < nx { mid[i + 1] } else { 0.0 };
                    out[i] = w_mid * mid[i] + w_side * (l + r);
                }
                continue;
            }
            // The rows before and after along `axis`.
            let (s, k, n) = if axis == 1 {
                (nx, y, ny)
            } else {
                (slab, z, nz)
            };
            for (v, m) in out.iter_mut().zip(mid) {
                *v = w_mid * m;
            }
            if k > 0 {
                for (v, l) in out.iter_mut().zip(&src[base - s..base - s + nx]) {
                    *v += w_side * l;
                }
            }
            if k + 1 < n {
                for (v, h) in out.iter_mut().zip(&src[base + s..base + s + nx]) {
                    *v += w_side * h;
                }
            }
        }
    }
}

/// The literal 27-point stencil of eq. 4, one iteration, for testing the
/// separable [`filter`] against.
#[cfg(test)]
pub fn filter_reference(grid: &Grid, decay: f32) -> Vec<f32> {
    let d = grid.dims.as_ivec3();
    let norm = (decay + 2.0).powi(3);
    let mut out = vec![0.0; grid.len()];
    for z in 0..d.z {
        for y in 0..d.y {
            for x in 0..d.x {
                let mut sum = 0.0f64;
                for dz in -1..=1i32 {
                    for dy in -1..=1i32 {
                        for dx in -1..=1i32 {
                            let (px, py, pz) = (x + dx, y + dy, z + dz);
                            if px < 0 || py < 0 || pz < 0 || px >= d.x || py >= d.y || pz >= d.z {
                                continue;
                            }
                            // i = number of zero offsets: centre w3, faces w2,
                            // edges w1, corners w0.
                            let i = [dx, dy, dz].iter().filter(|&&o| o == 0).count();
                            let w = decay.powi(i as i32) / norm;
                            sum += (w * grid.get(px as u32, py as u32, pz as u32)) as f64;
                        }
                    }
                }
                let i = grid.index(x as u32, y as u32, z as u32);
                out[i] = (sum as f32).max(grid.values[i]);
            }
        }
    }
    out
}
