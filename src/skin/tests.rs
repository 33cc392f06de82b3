use super::*;
use crate::anatomy::AnatomyState;

fn two_armed() -> crate::anatomy::Anatomy {
    crate::test_util::two_armed()
}

fn paper_params() -> SkinParams {
    SkinParams {
        resolution: 60,
        filter_iterations: 7,
        decay: 2.0,
        ..Default::default()
    }
}

#[test]
fn two_armed_skin_is_closed_and_anchored() {
    let a = two_armed();
    let (skin, mut stats) = grow(&a, &paper_params()).unwrap();
    diagnose(&a, &skin, &mut stats);
    assert!(stats.topology.is_closed_manifold(), "{:?}", stats.topology);
    let chi = stats.topology.euler(skin.len(), skin.triangles.len());
    assert_eq!(chi, 2, "one closed surface of genus 0");
    assert_eq!(stats.inside_points, 0);
    assert!(
        stats.max_closest_point_error < 1e-4,
        "{}",
        stats.max_closest_point_error
    );
    assert!(skin.len() > 1000, "{} vertices", skin.len());
    // Every anchor lies on its ellipsoid; every virtual anchor maps back to
    // the rest position.
    let state = AnatomyState::new(&a, &a.rest_pose());
    for v in 0..skin.len() {
        assert!((skin.anchor[v].length() - 1.0).abs() < 1e-4);
        let e = &state.ellipsoids[skin.ellipsoid[v] as usize];
        let back = bevy::math::Vec3::from(e.param_to_world(skin.virtual_anchor[v].into()));
        assert!((back - skin.rest_positions[v]).length() < 1e-4);
        assert!(skin.anchor_length[v] >= 0.0 && skin.anchor_length[v].is_finite());
    }
    // Edge lists: both directions, positive rest lengths.
    assert_eq!(
        skin.adjacency.neighbors.len(),
        2 * stats.topology.edges.len()
    );
    assert!(skin.rest_length.iter().all(|&l| l > 0.0 && l.is_finite()));
}

#[test]
fn anchors_are_the_nearest_ellipsoid() {
    let a = two_armed();
    let (skin, _) = grow(&a, &paper_params()).unwrap();
    let state = AnatomyState::new(&a, &a.rest_pose());
    for v in 0..skin.len() {
        let p = skin.rest_positions[v];
        let best = state
            .ellipsoids
            .iter()
            .map(|e| grow::anchor::nearest_on(e, p).0)
            .fold(f32::INFINITY, f32::min);
        let e = &state.ellipsoids[skin.ellipsoid[v] as usize];
        let chosen = grow::anchor::nearest_on(e, p).0;
        assert!(chosen <= best + 1e-5, "point {v}: {chosen} vs {best}");
        // The stored anchor against an independent reference (a zoomed
        // surface grid: no Newton, no bisection, an upper bound of the true
        // distance): at least as near, within 1e-4 of the smallest axis.
        let local = bevy::math::DVec3::from(Vec3::from(e.to_local.transform_point(p)));
        let axes = e.axes.as_dvec3();
        let anchor = Vec3::from(e.param_to_world(bevy::math::Vec3A::from(skin.anchor[v])));
        let d = (anchor - p).length() as f64;
        let reference = crate::test_util::brute_force_distance(axes, local, 64);
        assert!(
            d <= reference + 1e-4 * axes.min_element(),
            "point {v}: anchor {d} vs reference {reference}"
        );
    }
}

#[test]
fn generation_is_deterministic() {
    let a = two_armed();
    let p = SkinParams {
        resolution: 30,
        ..paper_params()
    };
    let (s1, _) = grow(&a, &p).unwrap();
    let (s2, _) = grow(&a, &p).unwrap();
    assert_eq!(s1, s2);
}

#[test]
fn min_anchor_distance_pushes_points_out() {
    let a = two_armed();
    let d = 0.03;
    let p = SkinParams {
        resolution: 30,
        min_anchor_distance: d,
        ..paper_params()
    };
    let (skin, stats) = grow(&a, &p).unwrap();
    assert!(stats.pushed_points > 0);
    assert!(
        skin.anchor_length.iter().all(|&l| l >= d - 1e-4),
        "pushed to the minimum"
    );
}

#[test]
fn bad_parameters_are_errors() {
    let a = two_armed();
    for (p, what) in [
        (
            SkinParams {
                resolution: 0,
                ..Default::default()
            },
            "resolution",
        ),
        (
            SkinParams {
                decay: -1.0,
                ..Default::default()
            },
            "decay",
        ),
        (
            SkinParams {
                threshold: 9.0,
                ..Default::default()
            },
            "threshold",
        ),
        (
            SkinParams {
                threshold: 0.0,
                ..Default::default()
            },
            "threshold",
        ),
        (
            SkinParams {
                resolution: 3000,
                ..Default::default()
            },
            "limit",
        ),
    ] {
        let err = grow(&a, &p).unwrap_err().to_string();
        assert!(err.contains(what), "{err}");
    }
}

#[test]
fn baked_skin_round_trips_and_detects_staleness() {
    let a = two_armed();
    let p = SkinParams {
        resolution: 24,
        ..paper_params()
    };
    let (mut skin, _) = grow(&a, &p).unwrap();
    // An edit that must persist.
    skin.anchor_stiffness[3] = 0.125;
    skin.edge_stiffness[5] = 0.5;
    let hash = bake::input_hash(&a, &p);
    let bytes = bake::encode(&skin, hash);
    let (back, h) = bake::decode(&bytes, a.ellipsoid_count()).unwrap();
    assert_eq!(h, hash);
    assert_eq!(back, skin);
    // Other parameters, or another anatomy, give another hash.
    assert_ne!(
        bake::input_hash(
            &a,
            &SkinParams {
                decay: 2.5,
                ..p.clone()
            }
        ),
        hash
    );
    let mut b = a.clone();
    b.stuffings[0].ellipsoid.axes.x *= 1.1;
    assert_ne!(bake::input_hash(&b, &p), hash);
    // Damage is an error, never a panic.
    assert!(bake::decode(&bytes[..bytes.len() - 3], a.ellipsoid_count()).is_err());
    assert!(bake::decode(b"FAUNASKN", a.ellipsoid_count()).is_err());
    assert!(matches!(
        bake::decode(&bytes, 3),
        Err(bake::BakeError::Ellipsoid { ellipsoids: 3, .. })
    ));
    let mut bad = bytes.clone();
    bad[0] = b'X';
    assert!(
        bake::decode(&bad, a.ellipsoid_count())
            .unwrap_err()
            .to_string()
            .contains("magic")
    );
    let mut nan = bytes.clone();
    nan[32..36].copy_from_slice(&f32::NAN.to_le_bytes());
    assert!(
        bake::decode(&nan, a.ellipsoid_count())
            .unwrap_err()
            .to_string()
            .contains("non-finite")
    );
}

#[test]
fn the_pruning_bound_never_exceeds_the_signed_distance() {
    use crate::ellipsoid::PlacedEllipsoid;
    use bevy::math::{Isometry3d, Quat, Vec3};
    let mut rng = crate::test_util::Rng(21);
    for _ in 0..2000 {
        let axes = Vec3::new(
            rng.range(0.01, 1.0) as f32,
            rng.range(0.01, 1.0) as f32,
            rng.range(0.01, 1.0) as f32,
        );
        let rot = Quat::from_euler(
            bevy::math::EulerRot::XYZ,
            rng.range(-3.0, 3.0) as f32,
            rng.range(-3.0, 3.0) as f32,
            rng.range(-3.0, 3.0) as f32,
        );
        let e = PlacedEllipsoid::new(axes, Isometry3d::new(Vec3::new(0.3, -0.2, 0.1), rot));
        let p = Vec3::new(
            rng.range(-2.0, 2.0) as f32,
            rng.range(-2.0, 2.0) as f32,
            rng.range(-2.0, 2.0) as f32,
        );
        let (d, _) = grow::anchor::nearest_on(&e, p);
        let b = grow::anchor::lower_bound(&e, p);
        assert!(b <= d + 1e-5, "bound {b} above distance {d}");
    }
}

#[test]
fn specks_beside_the_body_are_dropped_and_the_rest_renumbered() {
    use super::grow::isosurface::TriMesh;
    use bevy::math::Vec3;
    // A big piece (a fan of 200 triangles) and a speck of one triangle.
    let mut mesh = TriMesh::default();
    mesh.positions.push(Vec3::ZERO);
    for i in 0..=200 {
        let a = i as f32 * 0.03;
        mesh.positions.push(Vec3::new(a.cos(), a.sin(), 0.0));
    }
    for i in 1..=200u32 {
        mesh.triangles.push([0, i, i + 1]);
    }
    let base = mesh.positions.len() as u32;
    mesh.positions.extend([
        Vec3::splat(5.0),
        Vec3::new(5.1, 5.0, 5.0),
        Vec3::new(5.0, 5.1, 5.0),
    ]);
    mesh.triangles.push([base, base + 1, base + 2]);
    let before = mesh.clone();
    assert_eq!(mesh.drop_specks(0.02), 3);
    assert_eq!(mesh.positions.len(), before.positions.len() - 3);
    assert_eq!(mesh.triangles.len(), 200);
    assert!(
        mesh.triangles
            .iter()
            .flatten()
            .all(|&i| (i as usize) < mesh.positions.len())
    );
    assert_eq!(mesh.positions[..202], before.positions[..202]);
    // Nothing small enough: nothing changes.
    let mut whole = before.clone();
    assert_eq!(whole.drop_specks(0.001), 0);
    assert_eq!(whole, before);
}

/// The two-armed structure with a coarse (32-cell) skin.
fn small_skin() -> (crate::anatomy::Anatomy, Skin) {
    let a = two_armed();
    let params = SkinParams {
        resolution: 32,
        ..paper_params()
    };
    let (skin, _) = grow(&a, &params).unwrap();
    (a, skin)
}

/// A brush covers the points within its radius (the nearest one when none
/// is), sets only what it gives, and leaves every other point alone.
#[test]
fn a_brush_stroke_sets_its_points_and_no_others() {
    let (a, skin) = small_skin();
    let (lo, hi) = crate::skin::point_bounds(&skin.rest_positions);
    let radius = 0.08 * (hi - lo).length();
    let center = skin.rest_positions[skin.len() / 2];
    let covered = skin.brush_points(center, radius);
    assert!(
        covered.len() > 3 && covered.len() < skin.len() / 4,
        "{}",
        covered.len()
    );
    assert_eq!(skin.brush_points(center + Vec3::X * 10.0, 0.0).len(), 1);
    let mut painted = skin.clone();
    painted.paint(
        &a,
        &crate::skin::modify::SkinBrush {
            center: center.into(),
            radius,
            anchor_stiffness: Some(0.05),
            edge_stiffness: None,
            anchor_length: None,
            offset: Some((0.0, 0.01, 0.0)),
            mass: Some(3.0),
            damping: None,
        },
    );
    for v in 0..skin.len() {
        let inside = covered.contains(&(v as u32));
        assert_eq!(painted.mass_of(v), if inside { 3.0 } else { 1.0 });
        assert_eq!(
            painted.damping_of(v),
            crate::skin::motion::jiggle::DEFAULT_DAMPING
        );
        let k = painted.anchor_stiffness[v];
        assert_eq!(
            k,
            if inside {
                0.05
            } else {
                skin.anchor_stiffness[v]
            },
            "{v}"
        );
        let moved = painted.rest_positions[v] - skin.rest_positions[v];
        if inside {
            assert!(
                (moved - Vec3::new(0.0, 0.01, 0.0)).length() < 1e-5,
                "{moved}"
            );
        } else {
            assert_eq!(moved, Vec3::ZERO);
        }
    }
    assert_eq!(painted.edge_stiffness, skin.edge_stiffness);
}

/// A ray through the skin hits its near side and reports the rest-pose
/// point there, even when the skin has moved.
#[test]
fn a_ray_finds_the_skin_it_meets_first() {
    let (_, skin) = small_skin();
    let (lo, hi) = crate::skin::point_bounds(&skin.rest_positions);
    let mid = (lo + hi) / 2.0;
    let origin = Vec3::new(mid.x, mid.y, hi.z + 1.0);
    let (t, at) = skin
        .ray_hit(&skin.rest_positions, origin, Vec3::NEG_Z)
        .expect("a ray through the middle hits the body");
    // The front of the body: the largest z any point has near that line.
    let cell = (hi - lo).max_element() / 32.0;
    let front = skin
        .rest_positions
        .iter()
        .filter(|p| (p.x - mid.x).abs() < 1.5 * cell && (p.y - mid.y).abs() < 1.5 * cell)
        .map(|p| p.z)
        .fold(f32::MIN, f32::max);
    assert!((at.z - front).abs() < cell, "hit {at} front {front}");
    assert!((origin.z - t - at.z).abs() < 1e-4);
    // Moved 1 m along X, a ray moved with it still reports the rest point.
    let moved: Vec<Vec3> = skin.rest_positions.iter().map(|p| *p + Vec3::X).collect();
    let (_, again) = skin.ray_hit(&moved, origin + Vec3::X, Vec3::NEG_Z).unwrap();
    assert!((again - at).length() < 1e-4, "{again} vs {at}");
    assert!(
        skin.ray_hit(&skin.rest_positions, origin, Vec3::Z)
            .is_none()
    );
}

/// Taubin smoothing with edge flips (the default) takes the marching-cubes
/// facets off without shrinking the skin: flatter neighbouring triangles,
/// the same enclosed volume, still closed, genus 0 and outside every
/// ellipsoid.
#[test]
fn smoothing_flattens_the_facets_and_keeps_the_volume() {
    use crate::skin::grow::topology::dihedral_angles;
    let a = two_armed();
    let rough = SkinParams {
        smoothing: 0,
        ..paper_params()
    };
    let (plain, _) = grow(&a, &rough).unwrap();
    // Without the adaptive density (which moves points in and out).
    let even = SkinParams {
        adaptive: false,
        ..paper_params()
    };
    let (smooth, mut stats) = grow(&a, &even).unwrap();
    diagnose(&a, &smooth, &mut stats);
    assert!(stats.topology.is_closed_manifold(), "{:?}", stats.topology);
    assert_eq!(
        stats.topology.euler(smooth.len(), smooth.triangles.len()),
        2
    );
    assert_eq!(stats.inside_points, 0);
    assert_eq!(plain.len(), smooth.len(), "smoothing moves points only");
    assert!(stats.flipped_edges > 0);
    let (m0, p0) = dihedral_angles(&plain.rest_positions, &plain.triangles);
    let (m1, p1) = dihedral_angles(&smooth.rest_positions, &smooth.triangles);
    // (7.2° → 5.4° and 22° → 14° at the paper's 60 cells; smoothing alone
    // made 6.2° and 16°.)
    assert!(
        m1 <= 0.8 * m0 && p1 <= 0.8 * p0,
        "mean {m0}° → {m1}°, p95 {p0}° → {p1}°"
    );
    let (v0, v1) = (
        plain.enclosed_volume(&plain.rest_positions),
        smooth.enclosed_volume(&smooth.rest_positions),
    );
    assert!((v1 / v0 - 1.0).abs() < 0.02, "volume {v0} → {v1}");
}

#[test]
fn dihedral_angles_are_zero_on_a_plane_and_right_on_a_cube_edge() {
    use crate::skin::grow::topology::dihedral_angles;
    use bevy::math::Vec3;
    let square = [Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y];
    assert_eq!(
        dihedral_angles(&square, &[[0, 1, 2], [0, 2, 3]]),
        (0.0, 0.0)
    );
    // Two faces folded along the x axis at a right angle.
    let fold = [
        Vec3::ZERO,
        Vec3::X,
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(0.0, 0.0, 1.0),
    ];
    let (mean, p95) = dihedral_angles(&fold, &[[0, 1, 2], [1, 0, 3]]);
    assert!(
        (mean - 90.0).abs() < 1e-3 && (p95 - 90.0).abs() < 1e-3,
        "{mean} {p95}"
    );
}
