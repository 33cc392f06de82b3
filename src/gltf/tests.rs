use super::import::symmetric_eigen;
use bevy::math::{Mat3, Quat, Vec3};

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
