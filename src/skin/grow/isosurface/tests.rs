use super::*;
use crate::skin::grow::topology::Topology;
use crate::test_util::Rng;

#[track_caller]
fn assert_closed(mesh: &TriMesh) -> Topology {
    let t = Topology::of(&mesh.triangles);
    assert!(
        t.is_closed_manifold(),
        "boundary {} nonmanifold {} misoriented {} degenerate {}",
        t.boundary_edges,
        t.nonmanifold_edges,
        t.misoriented_edges,
        t.degenerate_triangles
    );
    for tri in &mesh.triangles {
        let [a, b, c] = tri.map(|i| mesh.positions[i as usize]);
        assert!(area2(a, b, c) > 0.0, "degenerate triangle {tri:?}");
    }
    assert!(mesh.positions.iter().all(|p| p.is_finite()));
    t
}

fn sdf_grid(n: u32, f: impl Fn(Vec3) -> f32) -> Grid {
    let s = 2.4 / (n - 1) as f32;
    Grid::from_fn(UVec3::splat(n), Vec3::splat(-1.2), s, f)
}

#[test]
fn the_derived_table_covers_every_case_consistently() {
    let table = loop_table();
    assert!(table[0].is_empty() && table[255].is_empty());
    for (mask, loops) in table.iter().enumerate() {
        // Every crossed edge is in exactly one loop.
        let crossed = EDGES
            .iter()
            .filter(|&&(c, axis)| ((mask >> c) & 1) != ((mask >> (c | (1 << axis))) & 1))
            .count();
        let used: usize = loops.iter().map(Vec::len).sum();
        assert_eq!(crossed, used, "case {mask}");
        assert!(loops.iter().all(|l| l.len() >= 3));
    }
    // The 14 classic single-cell configurations give 1 to 4 loops.
    assert_eq!(table[1].len(), 1);
    assert_eq!(table[0b1000_0001].len(), 2, "opposite corners stay apart");
}

#[test]
fn sphere_is_closed_with_outward_normals() {
    let mesh = extract(&sdf_grid(32, |p| 1.0 - p.length()), 0.0);
    let t = assert_closed(&mesh);
    assert_eq!(t.euler(mesh.positions.len(), mesh.triangles.len()), 2);
    for tri in &mesh.triangles {
        let [a, b, c] = tri.map(|i| mesh.positions[i as usize]);
        let n = (b - a).cross(c - a);
        assert!(n.dot((a + b + c) / 3.0) > 0.0, "inward triangle");
    }
    for p in &mesh.positions {
        assert!((p.length() - 1.0).abs() < 0.02, "{p}");
    }
}

#[test]
fn torus_has_euler_characteristic_zero() {
    let mesh = extract(
        &sdf_grid(40, |p| {
            let q = Vec3::new(p.x, 0.0, p.z).length() - 0.7;
            0.25 - (q * q + p.y * p.y).sqrt()
        }),
        0.0,
    );
    let t = assert_closed(&mesh);
    assert_eq!(t.euler(mesh.positions.len(), mesh.triangles.len()), 0);
}

#[test]
fn touching_ellipsoids_stay_manifold() {
    // Two ellipsoids touching at one point on the X axis.
    let f = |p: Vec3| {
        let a = ((p - Vec3::new(-0.5, 0.0, 0.0)) / Vec3::new(0.5, 0.3, 0.3)).length_squared();
        let b = ((p - Vec3::new(0.5, 0.0, 0.0)) / Vec3::new(0.5, 0.4, 0.2)).length_squared();
        1.0 - a.min(b)
    };
    for n in [17, 24, 33] {
        let mesh = extract(&sdf_grid(n, f), 0.0);
        let t = assert_closed(&mesh);
        let chi = t.euler(mesh.positions.len(), mesh.triangles.len());
        assert!(chi == 2 || chi == 4, "one or two spheres, got {chi}");
    }
}

#[test]
fn random_noise_field_is_watertight() {
    let mut rng = Rng(11);
    for n in [8, 16] {
        let mut g = Grid::zeros(UVec3::splat(n), Vec3::ZERO, 1.0);
        for v in &mut g.values {
            *v = rng.range(0.0, 1.0) as f32;
        }
        let mesh = extract(&g, 0.5);
        let t = assert_closed(&mesh);
        // Closed orientable surfaces have an even Euler characteristic.
        assert_eq!(t.euler(mesh.positions.len(), mesh.triangles.len()) % 2, 0);
        assert!(mesh.triangles.len() > 100);
    }
}

#[test]
fn field_touching_the_border_is_closed() {
    let g = Grid::from_fn(UVec3::splat(6), Vec3::ZERO, 1.0, |_| 1.0);
    let mesh = extract(&g, 0.5);
    let t = assert_closed(&mesh);
    assert_eq!(t.euler(mesh.positions.len(), mesh.triangles.len()), 2);
}

#[test]
fn values_exactly_at_the_threshold() {
    // Integer-valued field with many samples equal to the threshold.
    let mut rng = Rng(12);
    let mut g = Grid::zeros(UVec3::splat(12), Vec3::ZERO, 1.0);
    for v in &mut g.values {
        *v = (rng.next_u64() % 3) as f32;
    }
    assert_closed(&extract(&g, 1.0));
}

/// Every pair of face-sharing cells: all 4,096 inside/outside patterns of
/// the 12 corners of two cubes side by side. The surface is closed and
/// consistently oriented in every one, so neighbouring cells agree on the
/// segments of their shared face (and the border closes them).
#[test]
fn every_pair_of_adjacent_cells_shares_its_face_segments() {
    let mut surfaces = 0;
    for mask in 0u32..(1 << 12) {
        let mut g = Grid::zeros(UVec3::new(3, 2, 2), Vec3::ZERO, 1.0);
        for (i, v) in g.values.iter_mut().enumerate() {
            *v = ((mask >> i) & 1) as f32;
        }
        let mesh = extract(&g, 0.5);
        if mask != 0 {
            assert!(!mesh.triangles.is_empty(), "case {mask:012b}: no surface");
            let t = Topology::of(&mesh.triangles);
            assert!(t.is_closed_manifold(), "case {mask:012b}: {t:?}");
            surfaces += 1;
        } else {
            assert!(mesh.triangles.is_empty());
        }
    }
    assert_eq!(surfaces, 4095);
}

/// Random fields over many seeds and sizes are closed and orientable.
#[test]
fn noise_fields_over_many_seeds_are_watertight() {
    for seed in 0..32u64 {
        let mut rng = Rng(100 + seed);
        let n = [5, 8, 11][seed as usize % 3];
        let mut g = Grid::zeros(UVec3::splat(n), Vec3::ZERO, 1.0);
        for v in &mut g.values {
            *v = rng.range(0.0, 1.0) as f32;
        }
        let mesh = extract(&g, rng.range(0.2, 0.8) as f32);
        let t = assert_closed(&mesh);
        assert_eq!(
            t.euler(mesh.positions.len(), mesh.triangles.len()) % 2,
            0,
            "seed {seed}"
        );
    }
}

/// The topology check finds what it is for: an open mesh, a non-manifold
/// edge, a flipped triangle, a degenerate one.
#[test]
fn topology_finds_open_nonmanifold_flipped_and_degenerate_meshes() {
    // A closed, consistently oriented tetrahedron.
    let tet = vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]];
    assert!(Topology::of(&tet).is_closed_manifold());
    let open = &tet[..3];
    let t = Topology::of(open);
    assert!(!t.is_closed_manifold() && t.boundary_edges == 3, "{t:?}");
    let mut fin = tet.clone();
    fin.push([0, 1, 4]); // a third triangle on edge 0–1
    let t = Topology::of(&fin);
    assert!(t.nonmanifold_edges >= 1, "{t:?}");
    let mut flipped = tet.clone();
    flipped[2] = [1, 3, 2];
    let t = Topology::of(&flipped);
    assert!(t.misoriented_edges > 0 && !t.is_closed_manifold(), "{t:?}");
    let mut degenerate = tet;
    degenerate.push([0, 0, 1]);
    let t = Topology::of(&degenerate);
    assert!(
        t.degenerate_triangles == 1 && !t.is_closed_manifold(),
        "{t:?}"
    );
}
