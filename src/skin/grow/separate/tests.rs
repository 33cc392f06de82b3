use super::*;
use crate::anatomy::Tissue;
use crate::skin::{SkinParams, grow};
use crate::test_util::Rng;
use bevy::math::Vec3;

/// The human stands with its hands against its thighs and its feet
/// together: the paper's filter grows both into handles (genus 2); cut,
/// the skin is one sphere-like surface with nearly the same volume.
#[test]
fn the_humans_hands_and_feet_no_longer_grow_into_it() {
    let (a, params) = crate::test_util::animal("human");
    let name = |s: u32| a.tree.segments()[s as usize].name.as_str();
    let paper = SkinParams {
        separation: 0,
        ..params.clone()
    };
    let (fused, fused_stats) = grow(&a, &paper).unwrap();
    assert_eq!(
        fused_stats
            .topology
            .euler(fused.len(), fused.triangles.len()),
        -2,
        "the fixture still has its two handles"
    );
    let (skin, stats) = grow(&a, &params).unwrap();
    assert!(stats.topology.is_closed_manifold(), "{:?}", stats.topology);
    assert_eq!(stats.topology.euler(skin.len(), skin.triangles.len()), 2);
    let pairs: Vec<[&str; 2]> = stats.separated_pairs.iter().map(|p| p.map(name)).collect();
    assert!(pairs.contains(&["l_foot", "r_foot"]), "{pairs:?}");
    assert!(
        pairs
            .iter()
            .any(|p| p.contains(&"l_hand") || p.contains(&"l_forearm")),
        "{pairs:?}"
    );
    assert!(stats.separated_samples > 0);
    // What goes is the webbing the filter grew between hand and thigh and
    // between the feet (about 5 %), never tissue: no point is left inside
    // an ellipsoid.
    let (v0, v1) = (
        fused.enclosed_volume(&fused.rest_positions),
        skin.enclosed_volume(&skin.rest_positions),
    );
    assert!(v1 < v0 && v1 > 0.92 * v0, "volume {v0} → {v1}");
    let mut stats = stats;
    crate::skin::diagnose(&a, &skin, &mut stats);
    assert_eq!(stats.inside_points, 0);
    assert!(skin.len() as f32 <= 1.1 * fused.len() as f32);
}

/// A skin that is already genus 0 is left exactly as the paper makes it.
#[test]
fn a_skin_without_handles_is_not_touched() {
    let a = crate::test_util::two_armed();
    let params = SkinParams {
        resolution: 60,
        filter_iterations: 7,
        ..Default::default()
    };
    let (cut, stats) = grow(&a, &params).unwrap();
    let (plain, _) = grow(
        &a,
        &SkinParams {
            separation: 0,
            ..params
        },
    )
    .unwrap();
    assert_eq!(stats.separated_samples, 0);
    assert_eq!(cut.rest_positions, plain.rest_positions);
    assert_eq!(cut.triangles, plain.triangles);
}

/// The Euler characteristic's change from holding some samples, found on
/// their box alone, is the whole surface's change: what lets `untangle`
/// try a bridge without extracting the whole skin.
#[test]
fn the_euler_change_on_a_box_is_the_whole_surfaces() {
    let mut rng = Rng(11);
    for round in 0..40 {
        let dims = UVec3::new(14, 12, 13);
        let mut grid = Grid::zeros(dims, Vec3::ZERO, 1.0);
        for v in &mut grid.values {
            *v = rng.range(0.0, 1.0) as f32;
        }
        let lo = UVec3::new(
            rng.range(0.0, 10.0) as u32,
            rng.range(0.0, 8.0) as u32,
            rng.range(0.0, 9.0) as u32,
        );
        let hi = (lo + UVec3::new(3, 3, 3)).min(dims - 1);
        let mut samples = Vec::new();
        for z in lo.z..=hi.z {
            for y in lo.y..=hi.y {
                for x in lo.x..=hi.x {
                    if rng.range(0.0, 1.0) < 0.5 {
                        samples.push(grid.index(x, y, z) as u32);
                    }
                }
            }
        }
        let bridge = Bridge {
            samples,
            joints: 2,
            segments: [0, 1],
            lo,
            hi,
        };
        let iso = 0.5;
        let mut cut = grid.clone();
        hold(&mut cut.values, &bridge, 0.25);
        let whole = euler(&extract(&cut, iso)) - euler(&extract(&grid, iso));
        let local = euler(&extract(&sub_grid(&cut, lo, hi), iso))
            - euler(&extract(&sub_grid(&grid, lo, hi), iso));
        assert_eq!(local, whole, "round {round}");
    }
}

/// Segments are apart by the joints between them; a muscle counts from
/// the nearer of its two segments; a fold is a contact of a segment and its
/// parent away from their joint.
#[test]
fn regions_count_joints_and_find_folds() {
    let a = crate::test_util::two_armed();
    let regions = Regions::new(&a, 2);
    let tags = a.ellipsoid_tags();
    let tree = &a.tree;
    for (i, t) in tags.iter().enumerate() {
        for (j, u) in tags.iter().enumerate() {
            let (pair, joints) = regions.pair(i as u32, j as u32);
            assert!(pair[0] <= pair[1]);
            if t.tissue == Tissue::Bone && u.tissue == Tissue::Bone {
                // Independently: up from both to their lowest common
                // ancestor.
                let up = |mut s: crate::anatomy::SegmentId| {
                    let mut path = vec![s];
                    while let Some(p) = tree.get(s).parent {
                        path.push(p);
                        s = p;
                    }
                    path
                };
                let (ps, pv) = (up(t.segment), up(u.segment));
                let (k, lca) = ps.iter().enumerate().find(|(_, s)| pv.contains(s)).unwrap();
                let expected = k + pv.iter().position(|s| s == lca).unwrap();
                assert_eq!(joints as usize, expected);
            }
        }
    }
    // A muscle spanning a joint is 0 joints from both of its segments.
    let m = &a.muscles[0];
    let muscle = tags
        .iter()
        .position(|t| t.tissue == Tissue::Muscle && t.component == 0)
        .unwrap() as u32;
    for s in [m.origin_segment, m.insertion_segment] {
        let bone = tags
            .iter()
            .position(|t| t.tissue == Tissue::Bone && t.segment == s)
            .unwrap() as u32;
        assert_eq!(regions.pair(muscle, bone).1, 0);
    }
    // Folds: beyond half the shorter segment from the joint, never at it.
    let child = m.insertion_segment;
    let parent = tree.get(child).parent.unwrap();
    let pair = [parent.0.min(child.0), parent.0.max(child.0)];
    let joint = Vec3::from(tree.get(child).rest_world.translation);
    let reach = FOLD_JUNCTION * tree.get(child).length.min(tree.get(parent).length);
    assert!(!regions.off_joint(pair, joint));
    assert!(!regions.off_joint(pair, joint + Vec3::X * 0.9 * reach));
    assert!(regions.off_joint(pair, joint + Vec3::X * 1.1 * reach));
}
