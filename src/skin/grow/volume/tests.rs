use super::*;
use crate::test_util::Rng;
use bevy::math::Isometry3d;

#[test]
fn separable_filter_equals_the_27_point_stencil() {
    let mut rng = Rng(5);
    for decay in [2.0f32, 0.5, 3.7] {
        let mut g = Grid::zeros(UVec3::new(9, 7, 8), Vec3::ZERO, 1.0);
        for v in &mut g.values {
            *v = if rng.range(0.0, 1.0) < 0.3 {
                rng.range(0.0, 4.0) as f32
            } else {
                0.0
            };
        }
        let reference = filter_reference(&g, decay);
        filter(&mut g, 1, decay);
        for (a, b) in g.values.iter().zip(&reference) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
    }
}

#[test]
fn weights_follow_eq_4() {
    // A single sample spreads with w_i = decay^i / (decay + 2)^3.
    let mut g = Grid::zeros(UVec3::splat(3), Vec3::ZERO, 1.0);
    let c = g.index(1, 1, 1);
    g.values[c] = 1.0;
    let out = filter_reference(&g, 2.0);
    let w = |i: i32| 2f32.powi(i) / 64.0;
    assert!((out[c] - 1.0).abs() < 1e-6, "max with the original");
    assert!((out[g.index(0, 1, 1)] - w(2)).abs() < 1e-7);
    assert!((out[g.index(0, 0, 1)] - w(1)).abs() < 1e-7);
    assert!((out[g.index(0, 0, 0)] - w(0)).abs() < 1e-7);
    let sum: f32 = [w(3), 6.0 * w(2), 12.0 * w(1), 8.0 * w(0)].iter().sum();
    assert!((sum - 1.0).abs() < 1e-6, "the kernel sums to one");
}

#[test]
fn filtering_spreads_outward_and_never_lowers() {
    let mut g = Grid::zeros(UVec3::splat(11), Vec3::ZERO, 1.0);
    let c = g.index(5, 5, 5);
    g.values[c] = 4.0;
    let before = g.values.clone();
    filter(&mut g, 3, 2.0);
    assert!(g.values.iter().zip(&before).all(|(a, b)| a >= b));
    assert!(
        g.get(8, 5, 5) > 0.0 && g.get(9, 5, 5) == 0.0,
        "three passes reach three samples"
    );
}

#[test]
fn voxelize_marks_inside_samples_with_tissue_density() {
    let e = [
        PlacedEllipsoid::new(Vec3::new(1.0, 0.5, 0.5), Isometry3d::IDENTITY),
        PlacedEllipsoid::new(
            Vec3::splat(0.3),
            Isometry3d::from_translation(Vec3::X * 0.8),
        ),
    ];
    let tissues = [Tissue::Stuffing, Tissue::Bone];
    let l = layout(&e, 40, 2).unwrap();
    let v = voxelize(&e, &tissues, l);
    let g = &v.grid;
    let mut inside = 0;
    for z in 0..g.dims.z {
        for y in 0..g.dims.y {
            for x in 0..g.dims.x {
                let p = g.position(x, y, z);
                let i = g.index(x, y, z);
                let in0 = e[0].equation_world(p.into()) <= 1.0;
                let in1 = e[1].equation_world(p.into()) <= 1.0;
                // Exact except within rounding of the surface.
                let near = (e[0].equation_world(p.into()) - 1.0).abs() < 1e-4
                    || (e[1].equation_world(p.into()) - 1.0).abs() < 1e-4;
                if near {
                    continue;
                }
                let want = if in1 {
                    4.0
                } else if in0 {
                    1.0
                } else {
                    0.0
                };
                assert_eq!(g.values[i], want, "at {p}");
                let claim = if in1 {
                    1
                } else if in0 {
                    0
                } else {
                    UNCLAIMED
                };
                assert_eq!(v.claims[i], claim);
                inside += (want > 0.0) as usize;
            }
        }
    }
    assert!(inside > 1000);
}

#[test]
fn bad_resolutions_are_errors() {
    let e = [PlacedEllipsoid::new(Vec3::ONE, Isometry3d::IDENTITY)];
    assert_eq!(layout(&e, 0, 2), Err(VolumeError::Resolution(0)));
    assert!(matches!(
        layout(&e, 5000, 2),
        Err(VolumeError::TooLarge(..))
    ));
    assert!(matches!(
        layout(&e, 1000, 2),
        Err(VolumeError::TooLarge(..))
    ));
    assert_eq!(layout(&[], 10, 2), Err(VolumeError::Empty));
    // Near `u32::MAX` (resolution or margin): an error before any
    // arithmetic on it, which overflowed in debug builds.
    for (resolution, margin) in [(u32::MAX, 2), (u32::MAX - 1, 0), (40, u32::MAX)] {
        assert!(
            matches!(
                layout(&e, resolution, margin),
                Err(VolumeError::TooLarge(..))
            ),
            "{resolution}, {margin}"
        );
    }
}
