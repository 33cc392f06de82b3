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
    assert!(self_intersections(&bent, &skin.triangles) > 0);
    // NaN points are left out, never counted or panicked on.
    bent[0] = Vec3::NAN;
    let _ = self_intersections(&bent, &skin.triangles);
}
