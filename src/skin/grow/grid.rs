//! A rectilinear grid of scalar samples (the density volume of §3.5).

use bevy::math::{UVec3, Vec3};

/// Samples on a regular grid with cubic cells: sample `(x, y, z)` sits at
/// `origin + spacing · (x, y, z)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    /// Number of samples along X, Y and Z.
    pub dims: UVec3,
    /// Position of sample (0, 0, 0).
    pub origin: Vec3,
    /// Distance between neighbouring samples.
    pub spacing: f32,
    /// Sample values, X fastest, then Y, then Z.
    pub values: Vec<f32>,
}

impl Grid {
    /// A grid of `dims` samples, all zero.
    pub fn zeros(dims: UVec3, origin: Vec3, spacing: f32) -> Self {
        Self {
            dims,
            origin,
            spacing,
            values: vec![0.0; (dims.x * dims.y * dims.z) as usize],
        }
    }

    /// A grid filled by `f(position)`.
    #[cfg(test)]
    pub fn from_fn(dims: UVec3, origin: Vec3, spacing: f32, f: impl Fn(Vec3) -> f32) -> Self {
        let mut g = Self::zeros(dims, origin, spacing);
        for z in 0..dims.z {
            for y in 0..dims.y {
                for x in 0..dims.x {
                    let i = g.index(x, y, z);
                    g.values[i] = f(g.position(x, y, z));
                }
            }
        }
        g
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// Flat index of sample `(x, y, z)`.
    #[inline]
    pub fn index(&self, x: u32, y: u32, z: u32) -> usize {
        (x + self.dims.x * (y + self.dims.y * z)) as usize
    }

    /// Position of the sample at flat index `i`.
    pub fn position_at(&self, i: usize) -> Vec3 {
        let (nx, ny) = (self.dims.x as usize, self.dims.y as usize);
        self.position(
            (i % nx) as u32,
            ((i / nx) % ny) as u32,
            (i / (nx * ny)) as u32,
        )
    }

    /// Position of sample `(x, y, z)`.
    #[inline]
    pub fn position(&self, x: u32, y: u32, z: u32) -> Vec3 {
        self.origin + self.spacing * Vec3::new(x as f32, y as f32, z as f32)
    }

    /// The value at `(x, y, z)`.
    #[inline]
    pub fn get(&self, x: u32, y: u32, z: u32) -> f32 {
        self.values[self.index(x, y, z)]
    }
}
