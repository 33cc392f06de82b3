use super::*;
use crate::skin::grow::grid::Grid;
use crate::skin::grow::isosurface::extract;
use crate::skin::grow::topology::{Topology, dihedral_angles};
use bevy::math::UVec3;

/// The sum over every edge of the exact angle between its triangles'
/// normals (what the flips lower).
fn summed_angles(mesh: &TriMesh) -> f64 {
    let normals: Vec<Vec3> = mesh
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| mesh.positions[v as usize]);
            (b - a).cross(c - a).normalize()
        })
        .collect();
    let half = HalfEdges::new(mesh.positions.len(), &mesh.triangles);
    (0..half.twin.len())
        .filter(|&h| (h as u32) < half.twin[h])
        .map(|h| {
            let (n, m) = (normals[h / 3], normals[half.twin[h] as usize / 3]);
            (n.dot(m).clamp(-1.0, 1.0) as f64).acos()
        })
        .sum()
}

fn volume(mesh: &TriMesh) -> f32 {
    mesh.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| mesh.positions[v as usize]);
            a.dot(b.cross(c)) / 6.0
        })
        .sum()
}

fn valences(mesh: &TriMesh) -> Vec<u32> {
    let mut v = vec![0; mesh.positions.len()];
    for e in Topology::of(&mesh.triangles).edges {
        v[e[0] as usize] += 1;
        v[e[1] as usize] += 1;
    }
    v
}

fn worst_quality(mesh: &TriMesh) -> f32 {
    mesh.triangles
        .iter()
        .map(|t| quality(t.map(|v| mesh.positions[v as usize])))
        .fold(f32::INFINITY, f32::min)
}

/// A capsule (a limb) lying askew in the grid, extracted by the marching
/// cubes, whose diagonals run every way across its curvature.
fn capsule() -> TriMesh {
    let n = 40;
    let s = 2.4 / (n - 1) as f32;
    let grid = Grid::from_fn(UVec3::splat(n), Vec3::splat(-1.2), s, |p| {
        let axis = Vec3::new(0.8, 0.5, 0.3).normalize();
        let along = p.dot(axis).clamp(-0.7, 0.7);
        0.3 - (p - along * axis).length()
    });
    extract(&grid, 0.0)
}

#[test]
fn flips_lower_the_angles_and_keep_the_surface_closed_and_its_points() {
    let before = capsule();
    let mut mesh = before.clone();
    let flips = mesh.flip_edges();
    assert!(flips > 50, "{flips} flips");
    assert_eq!(mesh.positions, before.positions, "no point moves");
    assert_eq!(mesh.triangles.len(), before.triangles.len());
    let t = Topology::of(&mesh.triangles);
    assert!(t.is_closed_manifold(), "{t:?}");
    assert_eq!(t.euler(mesh.positions.len(), mesh.triangles.len()), 2);
    // Every triangle still faces out of the capsule (its axis is X).
    for tri in &mesh.triangles {
        let [a, b, c] = tri.map(|v| mesh.positions[v as usize]);
        let centre = (a + b + c) / 3.0;
        let axis = Vec3::new(0.8, 0.5, 0.3).normalize();
        let on_axis = centre.dot(axis).clamp(-0.7, 0.7) * axis;
        assert!(
            (b - a).cross(c - a).dot(centre - on_axis) > 0.0,
            "{tri:?} faces in"
        );
    }
    assert!(summed_angles(&mesh) < summed_angles(&before) - 0.05 * flips as f64 * 1e-3);
    let (mean_before, _) = dihedral_angles(&before.positions, &before.triangles);
    let (mean_after, _) = dihedral_angles(&mesh.positions, &mesh.triangles);
    assert!(
        mean_after < 0.9 * mean_before,
        "{mean_before}° → {mean_after}°"
    );
    let v = (volume(&mesh) / volume(&before) - 1.0).abs();
    assert!(v < 0.005, "volume changed by {v}");
    // No flip made a triangle thinner than the floor (or than the worst
    // one already there) nor gave a vertex too many or too few neighbours.
    assert!(worst_quality(&mesh) >= MIN_QUALITY.min(worst_quality(&before)));
    let (old, new) = (valences(&before), valences(&mesh));
    for (o, n) in old.iter().zip(&new) {
        assert!(
            *n <= MAX_VALENCE.max(*o) && *n >= MIN_VALENCE.min(*o),
            "{o} → {n}"
        );
    }
}

/// An open height field `z = f(x, y)` on an `n × n` grid, each cell cut by
/// the diagonal from `(i + 1, j)` to `(i, j + 1)` or, with `along`, from
/// `(i, j)` to `(i + 1, j + 1)`.
fn height_field(n: u32, along: bool, f: impl Fn(f32, f32) -> f32) -> TriMesh {
    let at = |i: u32, j: u32| i + n * j;
    let positions = (0..n * n)
        .map(|k| {
            let (x, y) = ((k % n) as f32, (k / n) as f32);
            Vec3::new(x, y, f(x, y))
        })
        .collect();
    let mut triangles = Vec::new();
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1));
            if along {
                triangles.extend([[a, b, c], [a, c, d]]);
            } else {
                triangles.extend([[a, b, d], [b, c, d]]);
            }
        }
    }
    TriMesh {
        positions,
        triangles,
    }
}

#[test]
fn a_ridge_is_cut_along_its_crest() {
    // A ridge along the diagonal (1, 1): cut across it, every interior
    // cell's diagonal bends the surface; cut along it, none does.
    let n = 10;
    let ridge = |x: f32, y: f32| -0.1 * (x - y) * (x - y);
    let mut mesh = height_field(n, false, ridge);
    let flips = mesh.flip_edges();
    let along: std::collections::HashSet<[u32; 2]> =
        Topology::of(&mesh.triangles).edges.into_iter().collect();
    // Cells whose four corners are off the border (the fans of border
    // vertices are left alone).
    let mut interior = 0;
    let mut turned = 0;
    for j in 1..n - 2 {
        for i in 1..n - 2 {
            interior += 1;
            turned += along.contains(&[i + n * j, i + 1 + n * (j + 1)]) as usize;
        }
    }
    assert!(turned * 10 >= interior * 9, "{turned} of {interior} cells");
    assert!(flips >= turned);
    let t = Topology::of(&mesh.triangles);
    assert_eq!(t.misoriented_edges + t.nonmanifold_edges, 0, "{t:?}");
    assert_eq!(t.boundary_edges, 4 * (n as usize - 1), "the border is kept");
    // Cut along the crest already: nothing to gain.
    let mut mesh = height_field(n, true, ridge);
    assert_eq!(mesh.flip_edges(), 0);
    // A plane: every angle is 0 already.
    let mut plane = height_field(n, false, |x, y| 0.3 * x + 0.1 * y);
    assert_eq!(plane.flip_edges(), 0);
}

#[test]
fn smoothing_and_flipping_in_rounds_beats_smoothing_alone() {
    let raw = capsule();
    let mut smoothed = raw.clone();
    smoothed.smooth(10);
    let mut flipped = raw.clone();
    let flips = flipped.smooth_and_flip(10, &[]);
    assert!(flips > 0);
    assert!(Topology::of(&flipped.triangles).is_closed_manifold());
    let (a, p95a) = dihedral_angles(&smoothed.positions, &smoothed.triangles);
    let (b, p95b) = dihedral_angles(&flipped.positions, &flipped.triangles);
    assert!(
        b < 0.9 * a && p95b < p95a,
        "{a}° ({p95a}°) → {b}° ({p95b}°)"
    );
    let v = (volume(&flipped) / volume(&smoothed) - 1.0).abs();
    assert!(v < 0.01, "volume off smoothing alone by {v}");
    // Kept points keep their triangles.
    let kept: Vec<bool> = raw.positions.iter().map(|p| p.x.abs() < 0.2).collect();
    let mut held = raw.clone();
    assert!(held.smooth_and_flip(10, &kept) > 0);
    let around = |mesh: &TriMesh, v: u32| {
        let mut t: Vec<[u32; 3]> = mesh
            .triangles
            .iter()
            .filter(|t| t.contains(&v))
            .map(|t| {
                let k = t.iter().position(|&x| x == v).unwrap();
                [t[k], t[(k + 1) % 3], t[(k + 2) % 3]]
            })
            .collect();
        t.sort_unstable();
        t
    };
    let mut checked = 0;
    for v in (0..raw.positions.len() as u32).filter(|&v| kept[v as usize]) {
        assert_eq!(around(&held, v), around(&raw, v), "point {v}");
        checked += 1;
    }
    assert!(checked > 50);
    // No smoothing: the surface as extracted, not a flip.
    let mut paper = raw.clone();
    assert_eq!(paper.smooth_and_flip(0, &[]), 0);
    assert_eq!(paper, raw);
}

#[test]
fn the_angle_approximation_is_within_its_bound() {
    for k in 0..=2000 {
        let t = std::f32::consts::PI * k as f32 / 2000.0;
        let (n, m) = (Vec3::X, Vec3::new(t.cos(), t.sin(), 0.0));
        let exact = (n.dot(m).clamp(-1.0, 1.0) as f64).acos();
        assert!(
            (angle(n, m) as f64 - exact).abs() < 1.5e-4,
            "{t}: {}",
            angle(n, m)
        );
    }
}

/// A surface large enough to share its smoothing passes and the flips'
/// measuring among threads comes out bit for bit as one thread makes it.
#[test]
fn shared_smoothing_and_flips_match_one_thread_bit_for_bit() {
    use crate::skin::grow::isosurface::SHARED_SMOOTH_POINTS;
    // A lumpy ball of about 50,000 points.
    let n = 150;
    let s = 2.4 / (n - 1) as f32;
    let grid = Grid::from_fn(UVec3::splat(n), Vec3::splat(-1.2), s, |p| {
        0.95 - p.length() + 0.05 * (7.0 * p.x).sin() * (5.0 * p.y).cos()
    });
    let raw = extract(&grid, 0.0);
    assert!(
        raw.positions.len() >= SHARED_SMOOTH_POINTS,
        "{}",
        raw.positions.len()
    );
    let kept: Vec<bool> = raw.positions.iter().map(|p| p.z > 0.8).collect();
    let mut one = raw.clone();
    let one_flips = one.smooth_and_flip_on(10, &kept, &crate::skin::Serial);
    let mut three = raw.clone();
    let three_flips = three.smooth_and_flip_on(
        10,
        &kept,
        &bevy::tasks::TaskPoolBuilder::new().num_threads(3).build(),
    );
    assert!(one_flips > 0);
    assert_eq!(three_flips, one_flips);
    assert_eq!(three.triangles, one.triangles);
    let bits = |m: &TriMesh| -> Vec<[u32; 3]> {
        m.positions
            .iter()
            .map(|p| p.to_array().map(f32::to_bits))
            .collect()
    };
    assert!(bits(&three) == bits(&one), "the points differ");
    assert_ne!(one, raw, "smoothed and flipped");
}

/// The twins as the sorted edge list pairs them (two half-edges on an
/// edge, wound oppositely): what the rings must give without sorting.
fn sorted_twins(vertices: usize, triangles: &[[u32; 3]]) -> Vec<u32> {
    let mut twin = vec![NONE; 3 * triangles.len()];
    for [h, g] in crate::skin::grow::topology::edge_pairs(triangles) {
        if corner(triangles, h) != corner(triangles, g) {
            twin[h as usize] = g;
            twin[g as usize] = h;
        }
    }
    assert!(triangles.iter().flatten().all(|&v| (v as usize) < vertices));
    twin
}

#[test]
fn the_rings_twins_are_the_sorted_edges_on_any_mesh() {
    let closed = capsule();
    let n = closed.positions.len();
    let mut meshes = vec![closed.triangles.clone()];
    // A hole: two triangles gone.
    meshes.push(closed.triangles[2..].to_vec());
    // Three triangles on one edge (a fin), a triangle wound the wrong way
    // round and one repeating a vertex.
    let [a, b, _] = closed.triangles[0];
    let mut odd = closed.triangles.clone();
    odd.push([b, a, (a + 7) % n as u32]);
    odd[5] = [odd[5][1], odd[5][0], odd[5][2]];
    odd.push([a, a, b]);
    meshes.push(odd);
    for tris in &meshes {
        let rings = Rings::of(n, tris);
        let twins = rings.twins();
        assert_eq!(twins, sorted_twins(n, tris));
        // Edges counted over the rings: the sorted list's.
        assert_eq!(rings.edge_count(), Topology::of(tris).edges.len());
        let closed = Topology::of(tris).is_closed_manifold();
        assert_eq!(!twins.contains(&NONE), closed);
        // Each point's ring: the ends of its outgoing half-edges.
        for v in 0..n as u32 {
            for (&h, &w) in rings.out(v).iter().zip(rings.around(v)) {
                assert_eq!(corner(tris, h), v);
                assert_eq!(corner(tris, next(h)), w);
            }
        }
    }
    assert!(Topology::of(&meshes[0]).is_closed_manifold());
}
