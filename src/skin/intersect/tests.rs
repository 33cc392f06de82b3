use super::*;

fn v(x: f32, y: f32, z: f32) -> Vec3 {
    Vec3::new(x, y, z)
}

#[test]
fn crossing_triangles_count_once_and_neighbours_never() {
    // Two triangles through each other, four that only touch or miss.
    let positions = vec![
        v(0.0, 0.0, 0.0),
        v(1.0, 0.0, 0.0),
        v(0.0, 1.0, 0.0),
        // Through the first, standing across it.
        v(0.2, 0.2, -0.5),
        v(0.2, 0.2, 0.5),
        v(0.9, 0.9, 0.0),
        // Above it, apart.
        v(0.0, 0.0, 1.0),
        v(1.0, 0.0, 1.0),
        v(0.0, 1.0, 1.0),
    ];
    let tris = vec![[0, 1, 2], [3, 4, 5], [6, 7, 8]];
    assert_eq!(self_intersections(&positions, &tris), 1);
    // Sharing an edge or a vertex is not an intersection.
    let fan = vec![[0, 1, 2], [0, 2, 3], [0, 4, 1]];
    assert_eq!(self_intersections(&positions, &fan), 0);
    assert!(triangles_intersect(
        [positions[0], positions[1], positions[2]],
        [positions[3], positions[4], positions[5]]
    ));
    assert!(!triangles_intersect(
        [positions[0], positions[1], positions[2]],
        [positions[6], positions[7], positions[8]]
    ));
}

/// A closed sphere-like skin has none; folded through itself it has some.
#[test]
fn a_grown_skin_is_clean_and_a_fold_through_it_is_found() {
    let a = crate::test_util::two_armed();
    let params = crate::skin::SkinParams {
        resolution: 30,
        ..Default::default()
    };
    let (skin, _) = crate::skin::grow(&a, &params).unwrap();
    assert_eq!(self_intersections(&skin.rest_positions, &skin.triangles), 0);
    // Push one point far through the body: its triangles cross others.
    let mut bent = skin.rest_positions.clone();
    let (lo, hi) = crate::skin::point_bounds(&bent);
    let centre = 0.5 * (lo + hi);
    let far = (0..bent.len())
        .max_by(|&i, &j| {
            (bent[i] - centre)
                .length()
                .total_cmp(&(bent[j] - centre).length())
        })
        .unwrap();
    bent[far] = centre - (bent[far] - centre);
    let one = intersecting_pairs(&bent, &skin.triangles);
    assert!(!one.is_empty());
    // Shared among threads (the grid's cells in several runs): the same
    // pairs in the same order.
    assert_eq!(
        intersecting_pairs_on(
            &bent,
            &skin.triangles,
            &bevy::tasks::TaskPoolBuilder::new().num_threads(3).build()
        ),
        one
    );
    // NaN points are left out, never counted or panicked on.
    bent[0] = Vec3::NAN;
    let _ = self_intersections(&bent, &skin.triangles);
}

/// Every pair of a crumpled soup of triangles, tested each against each:
/// the grid finds the same pairs, also when a stray point far away makes
/// its cells wider.
#[test]
fn the_grid_finds_what_testing_every_pair_finds() {
    let mut seed = 0x2545_f491_4f6c_dd1d_u64;
    let mut random = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 40) as f32 / (1u64 << 24) as f32
    };
    let mut positions: Vec<Vec3> = (0..300).map(|_| v(random(), random(), random())).collect();
    // Small triangles, each from a point and two close to it.
    let triangles: Vec<[u32; 3]> = (0..300u32)
        .step_by(3)
        .map(|i| {
            let a = positions[i as usize];
            for k in 1..3 {
                positions[(i + k) as usize] = a + 0.15 * (positions[(i + k) as usize] - a);
            }
            [i, i + 1, i + 2]
        })
        .chain((0..60u32).map(|i| [i, (i * 7 + 3) % 300, (i * 13 + 5) % 300]))
        .collect();
    let every = |positions: &[Vec3]| {
        let mut pairs = Vec::new();
        for (i, a) in triangles.iter().enumerate() {
            for (j, b) in triangles.iter().enumerate().skip(i + 1) {
                if a.iter().any(|v| b.contains(v)) {
                    continue;
                }
                let corners = |t: &[u32; 3]| t.map(|v| positions[v as usize]);
                if triangles_intersect(corners(a), corners(b)) {
                    pairs.push([i as u32, j as u32]);
                }
            }
        }
        pairs
    };
    let sorted = |mut pairs: Vec<[u32; 2]>| {
        pairs.sort_unstable();
        pairs
    };
    let want = every(&positions);
    assert!(
        want.len() > 20,
        "a soup that crosses itself: {}",
        want.len()
    );
    assert_eq!(sorted(intersecting_pairs(&positions, &triangles)), want);
    // A stray point a thousand boxes away (its triangle long and thin).
    positions.push(v(1000.0, -800.0, 500.0));
    let mut with_stray = triangles.clone();
    with_stray.push([0, 150, 300]);
    let far = sorted(intersecting_pairs(&positions, &with_stray));
    let near: Vec<[u32; 2]> = far.iter().copied().filter(|p| p[1] < 160).collect();
    assert_eq!(near, want);
}
