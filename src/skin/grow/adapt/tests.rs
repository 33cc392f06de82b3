use super::*;
use crate::skin::grow::grid::Grid;
use crate::skin::grow::isosurface::extract;
use crate::skin::grow::topology::{Adjacency, Topology, dihedral_angles};
use bevy::math::UVec3;

/// A ball of radius 0.5 with a tail of radius 0.08 along +X (positive
/// inside), extracted and smoothed and flipped as a skin's growth does.
fn ball_and_tail() -> TriMesh {
    let n = 64;
    let s = 2.2 / (n - 1) as f32;
    let grid = Grid::from_fn(
        UVec3::new(n, n / 2, n / 2),
        Vec3::new(-0.7, -0.55, -0.55),
        s,
        |p| {
            let ball = 0.5 - (p - Vec3::new(-0.1, 0.0, 0.0)).length();
            let x = p.x.clamp(0.2, 1.3);
            let tail = 0.08 - (p - Vec3::new(x, 0.0, 0.0)).length();
            ball.max(tail)
        },
    );
    let mut mesh = extract(&grid, 0.0);
    mesh.smooth_and_flip(10, &[]);
    mesh
}

fn mean_edge(mesh: &TriMesh, near: impl Fn(Vec3) -> bool) -> f32 {
    let t = Topology::of(&mesh.triangles);
    let l: Vec<f32> = (t.edges.iter())
        .filter(|[a, b]| near(mesh.positions[*a as usize]) && near(mesh.positions[*b as usize]))
        .map(|[a, b]| mesh.positions[*a as usize].distance(mesh.positions[*b as usize]))
        .collect();
    l.iter().sum::<f32>() / l.len() as f32
}

fn volume(mesh: &TriMesh) -> f32 {
    (mesh.triangles.iter())
        .map(|t| {
            let [a, b, c] = t.map(|v| mesh.positions[v as usize]);
            a.dot(b.cross(c)) / 6.0
        })
        .sum()
}

#[test]
fn the_tail_gets_the_points_the_ball_gives_up_and_bends_less() {
    let before = ball_and_tail();
    let mut mesh = before.clone();
    let topology = Topology::of(&before.triangles);
    let euler = topology.euler(before.positions.len(), before.triangles.len());
    let tail = |p: Vec3| p.x > 0.6;
    let ball = |p: Vec3| p.x < -0.2;
    let ratio_before = mean_edge(&before, ball) / mean_edge(&before, tail);
    let done = mesh.adapt(&[]);
    assert!(done.splits > 0 && done.collapses > 0, "{done:?}");
    assert!(done.splits as f32 <= MAX_SPLITS * before.positions.len() as f32);
    assert!(done.collapses as f32 <= COLLAPSE_SHARE * done.splits as f32);
    assert_eq!(
        mesh.positions.len(),
        before.positions.len() + done.splits - done.collapses
    );
    let t = Topology::of(&mesh.triangles);
    assert!(t.is_closed_manifold(), "{t:?}");
    assert_eq!(t.euler(mesh.positions.len(), mesh.triangles.len()), euler);
    // Finer on the tail against the ball than the cells were.
    let ratio = mean_edge(&mesh, ball) / mean_edge(&mesh, tail);
    assert!(
        ratio > 1.3 * ratio_before,
        "ball / tail edge {ratio_before} → {ratio}"
    );
    // The facets that showed most show less; the enclosed volume stays.
    let (m0, p0) = dihedral_angles(&before.positions, &before.triangles);
    let (m1, p1) = dihedral_angles(&mesh.positions, &mesh.triangles);
    assert!(
        p1 < 0.97 * p0 && m1 < 1.05 * m0,
        "{m0}° ({p0}°) → {m1}° ({p1}°)"
    );
    let v = volume(&mesh) / volume(&before) - 1.0;
    assert!(v.abs() < 0.01, "volume off by {v}");
    // Every point finite, no triangle without area, valences the
    // relaxation's.
    assert!(mesh.positions.iter().all(|p| p.is_finite()));
    assert!((mesh.triangles.iter()).all(|&t| face_normal(&mesh.positions, t).is_some()));
    let ring = Adjacency::new(mesh.positions.len(), &t.edges);
    for v in 0..mesh.positions.len() {
        let k = ring.of(v).len() as u32;
        assert!((3..=MAX_VALENCE).contains(&k), "valence {k}");
    }
}

#[test]
fn a_split_lands_on_the_arc_its_normals_describe() {
    // Two points 40° apart on the unit circle, normals pointing out.
    let (a, b) = (0.0f32, 40f32.to_radians());
    let p = Vec3::new(a.cos(), a.sin(), 0.0);
    let q = Vec3::new(b.cos(), b.sin(), 0.0);
    let m = curved_midpoint(p, q, p, q);
    let straight = 0.5 * (p + q);
    assert!(
        (m.length() - 1.0).abs() < 0.1 * (1.0 - straight.length()),
        "{} vs the chord's {}",
        m.length(),
        straight.length()
    );
    // Across a rim (normals opposite): no further than a quarter of the
    // edge from the chord.
    let (p, q) = (Vec3::ZERO, Vec3::X);
    let m = curved_midpoint(
        p,
        q,
        Vec3::new(-1.0, 1.0, 0.0).normalize(),
        Vec3::new(1.0, 1.0, 0.0).normalize(),
    );
    assert!(m.distance(0.5 * (p + q)) <= 0.25 + 1e-6, "{m}");
    assert!(m.y > 0.0, "bulges outwards");
    // Small angles measured as finely as large ones.
    assert!((bend(Vec3::X, Vec3::new(1.0, 1e-3, 0.0).normalize()) - 1e-3).abs() < 1e-5);
    assert!((bend(Vec3::X, Vec3::Y) - std::f32::consts::FRAC_PI_2).abs() < 1e-5);
    assert_eq!(bend(Vec3::ZERO, Vec3::Y), std::f32::consts::PI);
}

#[test]
fn kept_points_are_never_collapsed_and_an_open_mesh_is_left_alone() {
    let mut mesh = ball_and_tail();
    // Keep the ball's top, where the flattest edges are.
    let kept: Vec<bool> = mesh.positions.iter().map(|p| p.y > 0.2).collect();
    let held: Vec<Vec3> = (mesh.positions.iter().zip(&kept))
        .filter(|(_, k)| **k)
        .map(|(p, _)| *p)
        .collect();
    assert!(held.len() > 100);
    let done = mesh.adapt(&kept);
    assert!(done.collapses > 0);
    for p in held {
        assert!(mesh.positions.contains(&p), "kept point {p} went");
    }
    let mut open = ball_and_tail();
    open.triangles.pop();
    let before = open.clone();
    assert_eq!(open.adapt(&[]), Adapted::default());
    assert_eq!(open, before);
    // A triangle naming a point the mesh does not have: left alone, no
    // panic.
    let mut named = ball_and_tail();
    let n = named.positions.len() as u32;
    named.triangles[0][1] = n + 5;
    let before = named.clone();
    assert_eq!(named.adapt(&[]), Adapted::default());
    assert_eq!(named, before);
}

/// Sorting as far as taken gives one sort's order, whatever the first
/// chunk, taken whole or stopped early.
#[test]
fn sorted_as_taken_is_sorted() {
    let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
    let items: Vec<(f32, [u32; 2])> = (0..5000u32)
        .map(|i| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            // Few distinct keys: ties broken by the pair, as the passes do.
            (((seed >> 40) % 97) as f32 * 0.01, [i % 13, i])
        })
        .collect();
    let order = |a: &(f32, [u32; 2]), b: &(f32, [u32; 2])| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
    let mut all = items.clone();
    all.sort_unstable_by(order);
    for first in [0, 1, 100, 1000, 4999, 5000, 100_000] {
        let taken: Vec<_> = Sorted::new(items.clone(), first, order).collect();
        assert_eq!(taken, all, "first chunk {first}");
        let some: Vec<_> = Sorted::new(items.clone(), first, order).take(700).collect();
        assert_eq!(some, all[..700], "first chunk {first}, 700 taken");
    }
}
