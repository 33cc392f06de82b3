use super::*;
use crate::test_util::Rng;

fn random_point(rng: &mut Rng) -> Vec3 {
    Vec3::new(
        rng.range(-1.0, 1.0) as f32,
        rng.range(-1.0, 1.0) as f32,
        rng.range(-1.0, 1.0) as f32,
    )
}

/// Against a dense sampling of the triangle (barycentric grid): the
/// closed form is never farther, and never more than the grid's spacing
/// nearer.
#[test]
fn the_closest_point_on_a_triangle_matches_a_dense_sampling() {
    let mut rng = Rng(7);
    let n = 120;
    for _ in 0..200 {
        let [a, b, c, p] = [0; 4].map(|_| random_point(&mut rng));
        let q = closest_on_triangle(p, a, b, c);
        // On the triangle: its barycentric coordinates are within [0, 1].
        let (n0, area) = ((b - a).cross(c - a), (b - a).cross(c - a).length());
        if area > 1e-3 {
            let (u, v) = (
                (q - a).cross(c - a).dot(n0) / (area * area),
                (b - a).cross(q - a).dot(n0) / (area * area),
            );
            assert!(u >= -1e-4 && v >= -1e-4 && u + v <= 1.0 + 1e-4, "{u} {v}");
            assert!((q - a).dot(n0).abs() < 1e-4 * area, "off the plane");
        }
        let mut best = f32::INFINITY;
        for i in 0..=n {
            for j in 0..=(n - i) {
                let (u, v) = (i as f32 / n as f32, j as f32 / n as f32);
                best = best.min(p.distance(a + (b - a) * u + (c - a) * v));
            }
        }
        let d = p.distance(q);
        let spacing = (b - a).length().max((c - a).length()) / n as f32;
        assert!(d <= best + 1e-5, "{d} > sampled {best}");
        assert!(d >= best - spacing, "{d} far below sampled {best}");
    }
    // Degenerate triangles: a point, a segment.
    let p = Vec3::new(0.3, 1.0, 0.0);
    assert_eq!(
        closest_on_triangle(p, Vec3::ZERO, Vec3::ZERO, Vec3::ZERO),
        Vec3::ZERO
    );
    let q = closest_on_triangle(p, Vec3::ZERO, Vec3::X, Vec3::X * 0.5);
    assert!((q - Vec3::new(0.3, 0.0, 0.0)).length() < 1e-6, "{q}");
}

/// A unit cube of 12 triangles.
fn cube() -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let points: Vec<Vec3> = (0..8)
        .map(|i| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32))
        .collect();
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let triangles = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    (points, triangles)
}

/// Model points on the skin's faces are at distance 0 though no skin
/// point is near them; points off the surface are at their true distance.
#[test]
fn the_silhouette_error_measures_to_the_surface_not_its_points() {
    let (points, triangles) = cube();
    let on_faces = vec![
        Vec3::new(0.5, 0.5, 0.0),
        Vec3::new(0.5, 0.5, 1.0),
        Vec3::new(0.25, 0.0, 0.75),
        Vec3::new(1.0, 0.5, 0.5),
        // The box is spanned by the model's points.
        Vec3::ZERO,
        Vec3::ONE,
    ];
    let e = silhouette_error(&on_faces, &points, &triangles);
    assert!(e < 1e-6, "{e}");
    // Without triangles, the same points are measured to the corners.
    let to_points = silhouette_error(&on_faces, &points, &[]);
    assert!(to_points > 0.2, "{to_points}");
    // A point 0.3 above the top face's centre, with the box's corners.
    let above = vec![
        Vec3::new(0.5, 0.5, 1.3),
        Vec3::ZERO,
        Vec3::new(1.0, 1.0, 1.3),
    ];
    let diag = Vec3::new(1.0, 1.0, 1.3).length();
    let e = silhouette_error(&above, &points, &triangles);
    let expected = (0.3 + 0.0 + 0.3) / 3.0 / diag;
    assert!((e - expected).abs() < 1e-5, "{e} vs {expected}");
    // Far from everything the search still ends at the true distance.
    let far = vec![Vec3::new(0.5, 0.5, 40.0), Vec3::ZERO];
    let d = Vec3::new(0.5, 0.5, 40.0).length();
    let e = silhouette_error(&far, &points, &triangles);
    assert!((e - 39.0 / 2.0 / d).abs() < 1e-4, "{e}");
    assert_eq!(silhouette_error(&above, &[], &[]), f32::INFINITY);
}

/// The model a skin file's `fit:` names becomes the surface the skin is
/// fitted onto; one that is not a glTF model is an error at that line.
#[test]
fn a_fit_model_is_read_as_its_scaled_surface_and_a_bad_one_is_located() {
    use crate::parts::load::AnimalParts;
    let spec = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/animals/husky/husky.animal.ron"
    );
    let mut parts = AnimalParts::load(spec).unwrap();
    crate::gltf::read_fit_target(&mut parts).unwrap();
    let target = parts.fit_target.clone().expect("the husky's model");
    let model = Model::read(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/models/Husky.gltf"
    )))
    .unwrap();
    // Scaled by the skin file's 0.3.
    assert_eq!(target.triangles, model.triangles);
    assert!((target.positions[7] - model.positions[7] * 0.3).length() < 1e-6);
    assert!(parts.fit_model.is_none(), "the model's bytes are taken");
    // Not glTF: the parser's error, at the skin file's `fit:` line.
    parts.fit_model = Some(("dog.gltf".into(), b"not json".to_vec()));
    let err = crate::gltf::read_fit_target(&mut parts)
        .unwrap_err()
        .to_string();
    let line = parts
        .skin
        .as_ref()
        .unwrap()
        .text
        .lines()
        .position(|l| l.contains("fit:"))
        .unwrap()
        + 1;
    assert!(
        err.contains(&format!("husky.skin.ron:{line}:")) && err.contains("dog.gltf"),
        "{err}"
    );
}
