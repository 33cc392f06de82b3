//! Ellipsoids (paper §3.1): the one primitive every bone, muscle, tendon and
//! stuffing is made of, and the nearest-point search that anchors skin to
//! them (§3.6, eq. 5–15).

#[cfg(test)]
mod tests;

mod eigen;

pub use eigen::symmetric_eigen;

use bevy::math::{DVec3, Isometry3d, Quat, Vec3, Vec3A};
use bevy::reflect::Reflect;

/// The smallest semi-axis an ellipsoid may have, in metres.
///
/// Guards every division by an axis length: anatomy validation rejects
/// smaller authored axes, and derived (reshaped) axes are clamped to it.
pub const MIN_AXIS: f32 = 1e-5;

/// An ellipsoid `x²/a² + y²/b² + z²/c² = 1`, centred at the origin of its own
/// frame, placed in its owner's frame by [`Ellipsoid::frame`].
///
/// The owner is the segment frame for stuffing, the bone frame for a bone
/// ellipsoid and the muscle frame for a muscle or tendon ellipsoid (§3.1).
#[derive(Clone, Copy, Debug, PartialEq, Reflect)]
pub struct Ellipsoid {
    /// Semi-axis lengths `(a, b, c)` along the ellipsoid's local X, Y and Z.
    pub axes: Vec3,
    /// Rotation and translation of the ellipsoid frame in its owner's frame.
    pub frame: Isometry3d,
}

impl Default for Ellipsoid {
    fn default() -> Self {
        Self::sphere(1.0)
    }
}

impl Ellipsoid {
    /// An ellipsoid with the given semi-axes at the origin of its owner frame.
    pub fn new(axes: Vec3) -> Self {
        Self {
            axes,
            frame: Isometry3d::IDENTITY,
        }
    }

    /// A sphere of radius `r`.
    pub fn sphere(r: f32) -> Self {
        Self::new(Vec3::splat(r))
    }

    /// The same ellipsoid moved to `frame` in its owner's frame.
    pub fn with_frame(mut self, frame: Isometry3d) -> Self {
        self.frame = frame;
        self
    }

    /// The same ellipsoid centred at `center` (rotation kept).
    pub fn at(mut self, center: Vec3) -> Self {
        self.frame.translation = center.into();
        self
    }

    /// Volume `4πabc/3` (§3.1).
    pub fn volume(&self) -> f32 {
        4.0 / 3.0 * std::f32::consts::PI * self.axes.x * self.axes.y * self.axes.z
    }

    /// Ratio `a/b` of the X and Y axis lengths (§3.1), kept constant when a
    /// muscle reshapes (eq. 3).
    pub fn ratio(&self) -> f32 {
        self.axes.x / self.axes.y
    }

    /// The ellipsoid equation `f(p) = x²/a² + y²/b² + z²/c²` for a point in
    /// the ellipsoid's own frame: below 1 inside, 1 on the surface.
    pub fn equation(&self, local: Vec3) -> f32 {
        (local / self.axes).length_squared()
    }

    /// Whether a point given in the ellipsoid's own frame is inside or on it.
    pub fn contains_local(&self, local: Vec3) -> bool {
        self.equation(local) <= 1.0
    }

    /// Whether the axes are finite and at least [`MIN_AXIS`], and the frame
    /// finite: the precondition of every computation on the ellipsoid.
    pub fn is_valid(&self) -> bool {
        self.axes.is_finite()
            && self.axes.min_element() >= MIN_AXIS
            && self.frame.translation.is_finite()
            && self.frame.rotation.is_finite()
    }

    /// Matrix from the unit sphere to the owner frame (scale by the axes, then
    /// place): what a renderer applies to a unit sphere mesh.
    pub fn unit_sphere_to_owner(&self) -> bevy::math::Affine3A {
        bevy::math::Affine3A::from_scale_rotation_translation(
            self.axes,
            self.frame.rotation,
            self.frame.translation.into(),
        )
    }
}

/// An ellipsoid placed in the animal's frame for one pose: its full chain of
/// frames (segment, bone or muscle, ellipsoid) folded into one isometry.
///
/// This is the "current matrices transforming points in ellipsoid space to
/// world space and vice versa" of §3.1: `to_world` and its inverse.
#[derive(Clone, Copy, Debug, PartialEq, Reflect)]
pub struct PlacedEllipsoid {
    /// Semi-axes in this pose (muscles reshape, eq. 1–3).
    pub axes: Vec3,
    /// Ellipsoid frame → animal frame.
    pub to_world: Isometry3d,
    /// Animal frame → ellipsoid frame.
    pub to_local: Isometry3d,
}

impl PlacedEllipsoid {
    /// Places `axes` with `to_world`, computing the inverse once.
    pub fn new(axes: Vec3, to_world: Isometry3d) -> Self {
        Self {
            axes,
            to_world,
            to_local: to_world.inverse(),
        }
    }

    /// A point in the ellipsoid frame divided by the axes (§3.6) → world.
    pub fn param_to_world(&self, param: Vec3A) -> Vec3A {
        self.to_world
            .transform_point(param * Vec3A::from(self.axes))
    }

    /// A world point → the ellipsoid frame divided by the axes (§3.6).
    pub fn world_to_param(&self, world: Vec3A) -> Vec3A {
        self.to_local.transform_point(world) / Vec3A::from(self.axes)
    }

    /// The ellipsoid equation for a world point.
    pub fn equation_world(&self, world: Vec3A) -> f32 {
        self.world_to_param(world).length_squared()
    }

    /// Axis-aligned bounds `(min, max)` of the ellipsoid in the animal frame.
    ///
    /// Exact: the half-extent along world axis `i` is the length of row `i`
    /// of `R · diag(a, b, c)`.
    pub fn world_bounds(&self) -> (Vec3, Vec3) {
        let m = bevy::math::Mat3::from_quat(self.to_world.rotation);
        let (ca, cb, cc) = (
            m.x_axis * self.axes.x,
            m.y_axis * self.axes.y,
            m.z_axis * self.axes.z,
        );
        let half = Vec3::new(
            Vec3::new(ca.x, cb.x, cc.x).length(),
            Vec3::new(ca.y, cb.y, cc.y).length(),
            Vec3::new(ca.z, cb.z, cc.z).length(),
        );
        let c = Vec3::from(self.to_world.translation);
        (c - half, c + half)
    }
}

/// Result of the paper's Newton–Raphson nearest-point iteration (eq. 5–15).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewtonResult {
    /// The near point `(x, y, z)` of eq. 8–10, in the ellipsoid frame.
    pub point: DVec3,
    /// The final parameter `t`.
    pub t: f64,
    /// Iterations performed (at most ten).
    pub iterations: u32,
    /// Whether `|dt|` fell below the tolerance of eq. 6.
    pub converged: bool,
}

/// The paper's nearest-point iteration, literally (eq. 5–15).
///
/// `p0` is the point and `axes` the semi-axes, both in the ellipsoid frame.
/// The near point is `x = x0·a²/(a² + 2t)` (and likewise for y, z), with `t`
/// the root of `f(t) = 1` found by Newton's method from `t = 0`.
///
/// This is exact for points outside the ellipsoid (`f` is convex and
/// decreasing there, so Newton converges monotonically from the left). For
/// points inside, the first step can overshoot past the pole at
/// `t = −min(a², b², c²)/2`, and at the centre or on a symmetry plane
/// `f'(t)` vanishes: see [`closest_point`], which checks the result and
/// falls back to a bracketed solve.
pub fn newton_closest_point(axes: DVec3, p0: DVec3) -> NewtonResult {
    let a2 = axes * axes;
    let q = a2 * p0 * p0; // a²x0², b²y0², c²z0²
    let f = |t: f64| {
        let d = a2 + DVec3::splat(2.0 * t);
        (q / (d * d)).element_sum() // eq. 11
    };
    let fp = |t: f64| {
        let d = a2 + DVec3::splat(2.0 * t);
        (-4.0 * q / (d * d * d)).element_sum() // eq. 12
    };
    let mut t = 0.0; // eq. 5
    let tol = (1e-7 * (f(0.0) - 1.0)).abs(); // eq. 6
    let mut dt = 2.0 * tol; // eq. 7
    let mut iterations = 0;
    while dt.abs() >= tol && iterations < 10 {
        dt = -(f(t) - 1.0) / fp(t); // eq. 13
        t += dt; // eq. 14
        iterations += 1;
        if !t.is_finite() {
            break;
        }
    }
    let point = p0 * a2 / (a2 + DVec3::splat(2.0 * t)); // eq. 8–10
    NewtonResult {
        point,
        t,
        iterations,
        converged: dt.abs() < tol && t.is_finite(),
    }
}

/// Nearest point on the ellipsoid surface to `p0`, both in the ellipsoid
/// frame; `p0` may be inside, outside, at the centre or on an axis.
///
/// Runs the paper's iteration ([`newton_closest_point`]) and keeps its result
/// when it is valid: finite, on the surface, and with `t` on the branch
/// `t > −min(a², b², c²)/2` where the root of `f(t) = 1` is unique and is the
/// true nearest point. Otherwise (the inside-point cases the literal
/// iteration cannot handle) it uses [`closest_point_bracketed`].
pub fn closest_point(axes: DVec3, p0: DVec3) -> DVec3 {
    let r = newton_closest_point(axes, p0);
    let a2min = (axes * axes).min_element();
    let on_surface = ((r.point / axes).length_squared() - 1.0).abs() < 1e-6;
    if r.t.is_finite() && r.point.is_finite() && 2.0 * r.t > -a2min && on_surface {
        r.point
    } else {
        closest_point_bracketed(axes, p0)
    }
}

/// Nearest point on the ellipsoid surface by a bracketed bisection on the
/// same Lagrange parameter, to full `f64` precision; handles every
/// degenerate case (centre, axes, symmetry planes, spheres).
///
/// Slow (about 60 halvings of three divisions each): the reference the
/// accuracy of [`closest_point`] and [`closest_point_bracketed`] is
/// measured against.
pub fn closest_point_reference(axes: DVec3, p0: DVec3) -> DVec3 {
    Lagrange::new(axes, p0).solve(|l, mut lo, mut hi| {
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            if l.g(mid) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    })
}

/// Nearest point on the ellipsoid surface by Newton's method on the
/// Lagrange parameter from the left end of its bracket (where the
/// function is positive, decreasing and convex, so the steps rise
/// monotonically to the root and never overshoot), halving the bracket
/// instead where rounding would step outside it; the fallback of
/// [`closest_point`] for the points inside, where the paper's iteration
/// from `t = 0` starts on the wrong side of the root. The degenerate cases
/// as [`closest_point_reference`], and the same point to rounding
/// (tested). Over random points inside random ellipsoids it evaluates the
/// function a median 7 times (the bisection 57; one point in a hundred
/// still needs about 60).
pub fn closest_point_bracketed(axes: DVec3, p0: DVec3) -> DVec3 {
    Lagrange::new(axes, p0).solve(|l, mut lo, mut hi| {
        // Each axis alone reaches the surface at s = a_i q_i − a_i², so g
        // is positive at the largest of those (or at the pole).
        for i in 0..3 {
            if l.q[i] > 0.0 {
                let s = axes[i] * l.q[i] - l.a2[i];
                if s > lo && s < hi {
                    lo = s;
                }
            }
        }
        let (mut g_lo, mut slope_lo) = l.g_and_slope(lo);
        if g_lo <= 0.0 {
            return lo;
        }
        for _ in 0..100 {
            let newton = lo - g_lo / slope_lo;
            let s = if newton > lo && newton < hi {
                newton
            } else {
                0.5 * (lo + hi)
            };
            if s <= lo || s >= hi {
                // A Newton step of less than an ulp, or a bracket of two
                // neighbouring numbers: lo is the root to rounding.
                return lo;
            }
            let (g, slope) = l.g_and_slope(s);
            if g > 0.0 {
                (lo, g_lo, slope_lo) = (s, g, slope);
            } else if s == newton {
                // Newton from the left passes the root only by rounding.
                return s;
            } else {
                hi = s;
            }
        }
        lo
    })
}

/// The nearest-point problem in the positive octant, written with
/// `s = 2t`: the near point is `x_i = q_i a_i² / (a_i² + s)` (eq. 8–10),
/// and the nearest one has `s > −a_min²` (the second-order condition).
struct Lagrange {
    sign: DVec3,
    q: DVec3,
    axes: DVec3,
    a2: DVec3,
}

impl Lagrange {
    fn new(axes: DVec3, p0: DVec3) -> Self {
        let sign = DVec3::new(
            if p0.x < 0.0 { -1.0 } else { 1.0 },
            if p0.y < 0.0 { -1.0 } else { 1.0 },
            if p0.z < 0.0 { -1.0 } else { 1.0 },
        );
        Self {
            sign,
            q: p0.abs(),
            axes,
            a2: axes * axes,
        }
    }

    /// `f(s/2) − 1` (eq. 11): positive left of the root, negative right.
    fn g(&self, s: f64) -> f64 {
        self.g_and_slope(s).0
    }

    /// [`Lagrange::g`] and its derivative in `s` (eq. 12, halved).
    fn g_and_slope(&self, s: f64) -> (f64, f64) {
        let d = self.a2 + DVec3::splat(s);
        let (mut sum, mut slope) = (0.0, 0.0);
        for i in 0..3 {
            if self.q[i] > 0.0 {
                let v = self.axes[i] * self.q[i] / d[i];
                sum += v * v;
                slope -= 2.0 * v * v / d[i];
            }
        }
        (sum - 1.0, slope)
    }

    /// The nearest point, with `root(self, lo, hi)` finding `s` in the
    /// bracket `(lo, hi)` where `g` falls from positive to not.
    fn solve(&self, root: impl Fn(&Self, f64, f64) -> f64) -> DVec3 {
        let (q, axes, a2) = (self.q, self.axes, self.a2);
        let a2min = a2.min_element();
        let imin = if a2.x == a2min {
            0
        } else if a2.y == a2min {
            1
        } else {
            2
        };
        // Degenerate case: no component along the smallest axis, so g
        // stays finite at the pole; if it is already ≤ 0 there, the
        // nearest point has s = −a_min² and leaves the plane of the other
        // axes.
        let smallest_zero = (0..3).all(|i| a2[i] != a2min || q[i] == 0.0);
        if smallest_zero {
            let mut x = DVec3::ZERO;
            let mut sum = 0.0;
            for i in 0..3 {
                if a2[i] != a2min {
                    x[i] = q[i] * a2[i] / (a2[i] - a2min);
                    sum += (x[i] / axes[i]).powi(2);
                }
            }
            if sum <= 1.0 {
                x[imin] = axes[imin] * (1.0 - sum).max(0.0).sqrt();
                return x * self.sign;
            }
        }
        let lo = -a2min;
        let mut hi = (axes.max_element() * q.length()).max(0.0);
        if self.g(hi) > 0.0 {
            hi = hi * 2.0 + a2.max_element();
        }
        let s = root(self, lo, hi);
        let x = q * a2 / (a2 + DVec3::splat(s));
        // Snap onto the surface: removes the last rounding of the solve.
        let k = (x / axes).length();
        let x = if k > 0.0 { x / k } else { x };
        x * self.sign
    }
}

/// Outward unit normal of the ellipsoid surface at a surface point (ellipsoid
/// frame): the normalised gradient `(x/a², y/b², z/c²)`.
pub fn surface_normal(axes: DVec3, surface_point: DVec3) -> DVec3 {
    let g = surface_point / (axes * axes);
    let n = g.normalize_or_zero();
    if n == DVec3::ZERO { DVec3::Z } else { n }
}

/// Builds a rotation whose Z axis is `axis`, by cross products with a
/// non-parallel helper vector (§3.3, after Foley et al.). `axis` need not be
/// normalised but must be non-zero.
pub fn frame_from_z_axis(axis: Vec3, helper: Vec3) -> Quat {
    let z = axis.normalize();
    let h = if z.cross(helper).length_squared() > 1e-6 {
        helper
    } else if z.cross(Vec3::X).length_squared() > 1e-6 {
        Vec3::X
    } else {
        Vec3::Y
    };
    let x = h.cross(z).normalize();
    let y = z.cross(x);
    Quat::from_mat3(&bevy::math::Mat3::from_cols(x, y, z)).normalize()
}

/// The shortest rotation taking unit vector `from` to unit vector `to`.
///
/// Unlike glam's `Quat::from_rotation_arc`, which returns the identity for
/// angles below about 7·10⁻⁴ rad, this is exact for small angles: a muscle's
/// frame must follow its axis exactly for its ellipsoids to span origin to
/// insertion.
pub fn rotation_arc(from: Vec3, to: Vec3) -> Quat {
    let dot = from.dot(to);
    if dot < -1.0 + 1e-6 {
        return Quat::from_axis_angle(from.any_orthonormal_vector(), std::f32::consts::PI);
    }
    let c = from.cross(to);
    Quat::from_xyzw(c.x, c.y, c.z, 1.0 + dot).normalize()
}

/// Degrees (intrinsic X, then Y, then Z) to a rotation: how part files and
/// clips write orientations.
pub fn rotation_from_degrees(d: Vec3) -> Quat {
    Quat::from_euler(
        bevy::math::EulerRot::XYZ,
        d.x.to_radians(),
        d.y.to_radians(),
        d.z.to_radians(),
    )
}
