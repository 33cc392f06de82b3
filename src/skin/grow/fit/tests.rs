use super::*;
use crate::skin::grow::topology::Topology;
use bevy::math::Isometry3d;

/// A closed sphere-like mesh: an octahedron Loop-subdivided `levels`
/// times, its points put on the ellipsoid of semi-axes `axes`.
fn ball(levels: u32, axes: Vec3) -> TriMesh {
    let octahedron = TriMesh {
        positions: vec![Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z],
        triangles: vec![
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ],
    };
    let mut m = subdivided(&octahedron, levels);
    for p in &mut m.positions {
        *p = p.normalize() * axes;
    }
    m
}

/// Deterministic points in the cube [−2, 2]³.
fn points(n: usize) -> Vec<Vec3> {
    let mut s = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 40) as f32 / (1u64 << 24) as f32 * 4.0 - 2.0
    };
    (0..n).map(|_| Vec3::new(next(), next(), next())).collect()
}

fn brute(m: &TriMesh, p: Vec3) -> f32 {
    m.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| m.positions[v as usize]);
            p.distance(closest_on_triangle(p, a, b, c))
        })
        .fold(f32::INFINITY, f32::min)
}

#[test]
fn the_nearest_point_is_the_brute_force_one_and_none_beyond_reach() {
    let target = ball(3, Vec3::new(1.2, 1.0, 0.8));
    let surface = Surface::new(&target.positions, &target.triangles, 0.1);
    let mut query = surface.query();
    for p in points(300) {
        let exact = brute(&target, p);
        let (q, d) = query.find(p, f32::INFINITY).expect("a surface");
        assert!((d - exact).abs() < 1e-5, "{p}: {d} against {exact}");
        assert!((q.distance(p) - d).abs() < 1e-5);
        let near = query.find(p, 0.15);
        assert_eq!(near.is_some(), exact <= 0.15, "{p}: {exact}");
    }
    assert!(
        Surface::new(&[], &[], 0.1)
            .query()
            .find(Vec3::ZERO, 1.0)
            .is_none()
    );
}

#[test]
fn a_fit_lands_every_point_on_the_target_and_keeps_the_mesh_whole() {
    let mut skin = ball(2, Vec3::ONE);
    let target = ball(3, Vec3::new(1.25, 1.1, 0.9));
    let surface = Surface::new(&target.positions, &target.triangles, 0.1);
    let before = Topology::of(&skin.triangles);
    let fit = skin.fit(&surface, 0.5);
    assert_eq!(fit.fitted, skin.positions.len());
    for &p in &skin.positions {
        assert!(brute(&target, p) < 1e-4, "{p} is off the target");
    }
    // Same triangles, none turned over (the ball is star-shaped about
    // its centre, so every outward normal points away from it).
    assert_eq!(Topology::of(&skin.triangles), before);
    for t in &skin.triangles {
        let [a, b, c] = t.map(|v| skin.positions[v as usize]);
        assert!((b - a).cross(c - a).dot(a + b + c) > 0.0);
    }
    // Out of reach, nothing is found and nothing moves.
    let mut far = ball(2, Vec3::splat(0.2));
    let rest = far.positions.clone();
    assert_eq!(far.fit(&surface, 0.5).fitted, 0);
    assert_eq!(far.positions, rest);
}

#[test]
fn bones_are_cleared_and_the_skin_away_from_them_stays() {
    let mut skin = ball(3, Vec3::ONE);
    let rest = skin.positions.clone();
    // A long bone through the poles, poking out of the skin.
    let bone = PlacedEllipsoid::new(Vec3::new(0.2, 0.2, 1.3), Isometry3d::IDENTITY);
    let inside = |m: &TriMesh| {
        m.positions
            .iter()
            .filter(|&&p| bone.equation_world(p.into()) < 1.0)
            .count()
    };
    assert!(inside(&skin) > 0);
    skin.clear_bones(&[bone], 0.01);
    assert_eq!(inside(&skin), 0);
    for (p, r) in skin.positions.iter().zip(&rest) {
        assert!(p.is_finite());
        if r.z.abs() < 0.5 {
            assert!(p.distance(*r) < 0.05, "{r} moved to {p}");
        }
    }
    // Draped, not traced: the skin over the pole rises smoothly, so the
    // points next to the bone's tip moved outward too.
    let ring = rest
        .iter()
        .zip(&skin.positions)
        .filter(|(r, _)| r.z > 0.9 && Vec3::new(r.x, r.y, 0.0).length() > 0.25)
        .map(|(r, p)| p.length() - r.length())
        .fold(f32::INFINITY, f32::min);
    assert!(ring > 0.0, "the skin beside the bone's tip did not rise");
}
