use super::*;
use crate::test_util::Rng;
use bevy::math::{DVec3, Mat3};

fn random_axes(rng: &mut Rng) -> DVec3 {
    DVec3::new(
        rng.range(0.05, 2.0),
        rng.range(0.05, 2.0),
        rng.range(0.05, 2.0),
    )
}

fn brute_force_distance(axes: DVec3, p: DVec3) -> f64 {
    crate::test_util::brute_force_distance(axes, p, 400)
}

#[test]
fn volume_and_ratio() {
    let e = Ellipsoid::new(Vec3::new(1.0, 2.0, 3.0));
    assert!((e.volume() - 8.0 * std::f32::consts::PI).abs() < 1e-5);
    assert!((e.ratio() - 0.5).abs() < 1e-7);
}

#[test]
fn inside_outside_on_and_near_the_surface() {
    let mut rng = Rng(1);
    for _ in 0..200 {
        let axes = random_axes(&mut rng).as_vec3();
        let e = Ellipsoid::new(axes);
        let dir = Vec3::new(
            rng.range(-1.0, 1.0) as f32,
            rng.range(-1.0, 1.0) as f32,
            rng.range(-1.0, 1.0) as f32,
        )
        .normalize();
        let on = dir * axes;
        assert!((e.equation(on) - 1.0).abs() < 1e-5);
        assert!(e.contains_local(on * (1.0 - 1e-4)));
        assert!(!e.contains_local(on * (1.0 + 1e-4)));
        assert!(e.contains_local(Vec3::ZERO));
    }
}

#[test]
fn world_bounds_are_tight_and_contain_the_surface() {
    let mut rng = Rng(2);
    for _ in 0..50 {
        let axes = random_axes(&mut rng).as_vec3();
        let rot = Quat::from_euler(
            bevy::math::EulerRot::XYZ,
            rng.range(-3.0, 3.0) as f32,
            rng.range(-3.0, 3.0) as f32,
            rng.range(-3.0, 3.0) as f32,
        );
        let e = PlacedEllipsoid::new(axes, Isometry3d::new(Vec3::new(1.0, -2.0, 0.5), rot));
        let (lo, hi) = e.world_bounds();
        let (mut slo, mut shi) = (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN));
        for i in 0..=60 {
            for j in 0..120 {
                let (t, f) = (
                    std::f32::consts::PI * i as f32 / 60.0,
                    std::f32::consts::TAU * j as f32 / 120.0,
                );
                let u = Vec3A::new(t.sin() * f.cos(), t.sin() * f.sin(), t.cos());
                let w = Vec3::from(e.param_to_world(u));
                slo = slo.min(w);
                shi = shi.max(w);
            }
        }
        let tol = 1e-4 + 0.01 * axes.max_element();
        assert!((slo - lo).min_element() >= -1e-4, "{slo} {lo}");
        assert!((hi - shi).min_element() >= -1e-4);
        assert!((slo - lo).max_element() < tol && (hi - shi).max_element() < tol);
    }
}

#[test]
fn param_round_trip() {
    let e = PlacedEllipsoid::new(
        Vec3::new(0.3, 0.5, 0.9),
        Isometry3d::new(Vec3::new(1.0, 2.0, 3.0), Quat::from_rotation_y(0.7)),
    );
    let w = Vec3A::new(0.4, 2.2, 2.5);
    assert!((e.param_to_world(e.world_to_param(w)) - w).length() < 1e-5);
}

#[test]
fn newton_matches_brute_force_outside_and_inside() {
    let mut rng = Rng(3);
    for k in 0..60 {
        let axes = random_axes(&mut rng);
        let scale = if k % 2 == 0 { 2.5 } else { 0.9 };
        let p = DVec3::new(
            rng.range(-scale, scale) * axes.x,
            rng.range(-scale, scale) * axes.y,
            rng.range(-scale, scale) * axes.z,
        );
        let x = closest_point(axes, p);
        assert!(
            ((x / axes).length_squared() - 1.0).abs() < 1e-9,
            "off surface"
        );
        let d = (x - p).length();
        let reference = brute_force_distance(axes, p);
        assert!(
            d <= reference + 1e-7 * axes.max_element(),
            "axes {axes} p {p}: newton {d} vs brute force {reference}"
        );
    }
}

#[test]
fn bracketed_newton_is_the_bisection_to_rounding() {
    // Inside and outside, on symmetry planes and axes, with tied axes:
    // the same distance as the bisection, and the same point where it is
    // the only nearest one.
    let mut rng = Rng(11);
    for k in 0..4000 {
        let mut axes = random_axes(&mut rng);
        match k % 5 {
            1 => axes.y = axes.x,
            2 => axes = DVec3::splat(axes.x),
            _ => {}
        }
        let scale = [0.3, 0.9, 0.999, 1.5, 4.0][k % 5];
        let mut p = DVec3::new(
            rng.range(-scale, scale) * axes.x,
            rng.range(-scale, scale) * axes.y,
            rng.range(-scale, scale) * axes.z,
        );
        if k % 7 == 3 {
            p[k % 3] = 0.0;
        }
        if k % 11 == 5 {
            p[(k + 1) % 3] = 0.0;
        }
        let fast = closest_point_bracketed(axes, p);
        let slow = closest_point_reference(axes, p);
        let unit = axes.max_element();
        assert!(((fast / axes).length_squared() - 1.0).abs() < 1e-12);
        assert!(
            ((fast - p).length() - (slow - p).length()).abs() < 1e-12 * unit,
            "axes {axes} p {p}: {fast} vs {slow}"
        );
        if p.abs().min_element() > 1e-3 * unit && axes.x != axes.y {
            assert!((fast - slow).length() < 1e-9 * unit, "{fast} vs {slow}");
        }
    }
}

#[test]
fn literal_newton_is_exact_outside() {
    // The case the paper relies on: every outside point converges from t = 0.
    let mut rng = Rng(4);
    for _ in 0..200 {
        let axes = random_axes(&mut rng);
        let dir = DVec3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        );
        let p = dir.normalize() * axes * rng.range(1.05, 3.0);
        let r = newton_closest_point(axes, p);
        let reference = closest_point_reference(axes, p);
        assert!(
            (r.point - reference).length() < 1e-5 * axes.max_element(),
            "{r:?} vs {reference}"
        );
    }
}

#[test]
fn literal_newton_fails_inside_which_is_why_closest_point_checks_it() {
    // At the centre f'(t) = 0: the literal iteration divides by zero.
    let axes = DVec3::new(1.0, 2.0, 3.0);
    let r = newton_closest_point(axes, DVec3::ZERO);
    assert!(!r.point.is_finite() || ((r.point / axes).length_squared() - 1.0).abs() > 0.5);
    // Deep inside a flat ellipsoid, the first step overshoots past the pole.
    let axes = DVec3::new(0.1, 1.0, 1.0);
    let p = DVec3::new(0.001, 0.2, 0.1);
    let r = newton_closest_point(axes, p);
    let bad = !r.point.is_finite()
        || 2.0 * r.t <= -0.01
        || ((r.point / axes).length_squared() - 1.0).abs() > 1e-6;
    assert!(bad, "literal iteration unexpectedly fine: {r:?}");
    // The checked version gives the true nearest point for both.
    let x = closest_point(axes, p);
    assert!((x - p).length() <= brute_force_distance(axes, p) + 1e-7);
}

#[test]
fn degenerate_points_give_a_surface_point() {
    let axes = DVec3::new(0.5, 1.0, 2.0);
    // Centre: the nearest point is the end of the shortest axis.
    let x = closest_point(axes, DVec3::ZERO);
    assert!((x.abs() - DVec3::new(0.5, 0.0, 0.0)).length() < 1e-9);
    // On each axis, inside and outside.
    for p in [
        DVec3::new(0.0, 0.0, 1.5),
        DVec3::new(0.0, 0.0, 3.0),
        DVec3::new(0.0, -0.7, 0.0),
        DVec3::new(0.3, 0.0, 0.0),
        DVec3::new(-4.0, 0.0, 0.0),
    ] {
        let x = closest_point(axes, p);
        assert!(
            ((x / axes).length_squared() - 1.0).abs() < 1e-9,
            "{p} -> {x}"
        );
        assert!(
            (x - p).length() <= brute_force_distance(axes, p) + 1e-7,
            "{p} -> {x}"
        );
    }
    // A sphere: every direction is an axis.
    let s = DVec3::splat(1.0);
    let x = closest_point(s, DVec3::ZERO);
    assert!((x.length() - 1.0).abs() < 1e-12);
    let x = closest_point(s, DVec3::new(0.0, 0.0, 0.25));
    assert!((x - DVec3::Z).length() < 1e-9);
}

#[test]
fn normals_point_out() {
    let axes = DVec3::new(0.5, 1.0, 2.0);
    for p in [DVec3::X * 0.5, DVec3::NEG_Y, DVec3::Z * 2.0] {
        assert!(surface_normal(axes, p).dot(p) > 0.0);
    }
}

#[test]
fn frame_from_axis_is_orthonormal() {
    for axis in [Vec3::X, Vec3::Z, Vec3::new(1.0, 2.0, -3.0), Vec3::NEG_X] {
        let q = frame_from_z_axis(axis, Vec3::X);
        assert!((q * Vec3::Z - axis.normalize()).length() < 1e-6);
        assert!((q.length() - 1.0).abs() < 1e-6);
    }
}

#[test]
fn symmetric_eigen_recovers_a_rotated_diagonal() {
    let r = Mat3::from_quat(Quat::from_euler(bevy::math::EulerRot::XYZ, 0.3, -1.1, 0.7));
    let d = Mat3::from_diagonal(Vec3::new(0.5, 4.0, 1.5));
    let m = r * d * r.transpose();
    let (vals, vecs) = symmetric_eigen(m);
    assert!(
        (vals - Vec3::new(4.0, 1.5, 0.5)).abs().max_element() < 1e-4,
        "{vals}"
    );
    assert!((vecs.determinant() - 1.0).abs() < 1e-4);
    for (k, val) in vals.to_array().into_iter().enumerate() {
        let v = vecs.col(k);
        assert!((m * v - v * val).length() < 1e-4, "column {k}");
    }
}
