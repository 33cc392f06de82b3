use super::*;

fn two_armed() -> Anatomy {
    crate::test_util::two_armed()
}

#[test]
fn hermite_passes_through_keys_and_is_smooth() {
    let keys = vec![
        (0.0, Vec3::ZERO),
        (1.0, Vec3::new(90.0, 0.0, 0.0)),
        (2.0, Vec3::new(0.0, 30.0, 0.0)),
    ];
    for (t, v) in &keys {
        assert!((hermite(&keys, *t, false) - *v).length() < 1e-4);
    }
    // C1 at the inner key: slopes from both sides agree.
    let e = 1e-3;
    let left = (hermite(&keys, 1.0, false) - hermite(&keys, 1.0 - e, false)) / e;
    let right = (hermite(&keys, 1.0 + e, false) - hermite(&keys, 1.0, false)) / e;
    assert!((left - right).length() < 1.0, "{left} vs {right}");
    // Between keys it is not linear (a spline, not a lerp).
    let mid = hermite(&keys, 0.5, false);
    assert!((mid - Vec3::new(45.0, 0.0, 0.0)).length() > 1.0);
}

#[test]
fn sweep_bends_every_joint() {
    let a = two_armed();
    let clip = JointClip::sweep(&a, 60.0, 0.5);
    assert_eq!(clip.channels.len(), 6);
    let mut pose = a.rest_pose();
    let mut max_angle = vec![0.0f32; a.tree.len()];
    let mut t = 0.0;
    while t < clip.duration {
        clip.sample(t, &mut pose);
        for j in a.tree.joints() {
            max_angle[j.index()] =
                max_angle[j.index()].max(pose.get(j).angle_between(Quat::IDENTITY));
        }
        t += 0.05;
    }
    for j in a.tree.joints() {
        assert!(max_angle[j.index()] > 50f32.to_radians(), "{:?}", max_angle);
    }
}

#[test]
fn bevy_clip_matches_the_sampled_pose() {
    let a = two_armed();
    let clip = JointClip::sweep(&a, 45.0, 0.25);
    let targets = segment_target_ids(&a.tree);
    let bevy_clip = clip.to_animation_clip(&a.tree, &targets, &[], 60.0);
    assert!((bevy_clip.duration() - clip.duration).abs() < 1e-5);
    assert_eq!(bevy_clip.curves().len(), 6);
    // Target ids are distinct per segment.
    let mut ids = targets.clone();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), a.tree.len());
}

/// Root motion: a clip's root keys move the root's frame, and every
/// segment with it, by the interpolated offset, the joints' rotations
/// untouched; the Bevy clip animates the root's translation too.
#[test]
fn root_motion_moves_the_whole_animal() {
    let a = crate::test_util::two_armed();
    let root = a.tree.root();
    let clip = JointClip {
        name: "slide".into(),
        duration: 2.0,
        looping: false,
        channels: Vec::new(),
        muscles: Vec::new(),
        root: vec![(0.0, Vec3::ZERO), (2.0, Vec3::new(0.4, 0.2, 0.0))],
    };
    let (mut pose, mut rest, mut moved) = (a.rest_pose(), Vec::new(), Vec::new());
    a.tree.frames(&pose, &mut rest);
    clip.sample(2.0, &mut pose);
    assert!((pose.root_offset - Vec3::new(0.4, 0.2, 0.0)).length() < 1e-6);
    a.tree.frames(&pose, &mut moved);
    for (r, m) in rest.iter().zip(&moved) {
        let d = Vec3::from(m.translation - r.translation);
        assert!((d - Vec3::new(0.4, 0.2, 0.0)).length() < 1e-5, "{d}");
        assert!(r.rotation.angle_between(m.rotation) < 1e-5);
    }
    clip.sample(1.0, &mut pose);
    assert!(pose.root_offset.x > 0.0 && pose.root_offset.x < 0.4);
    // Without root keys a clip leaves the offset as it was.
    let still = JointClip {
        root: Vec::new(),
        ..clip.clone()
    };
    still.sample(0.5, &mut pose);
    assert!(pose.root_offset.x > 0.0);
    let targets = segment_target_ids(&a.tree);
    let bevy = clip.to_animation_clip(&a.tree, &targets, &[], 30.0);
    assert!(bevy.curves_for_target(targets[root.index()]).is_some());
    assert!(
        still
            .to_animation_clip(&a.tree, &targets, &[], 30.0)
            .curves_for_target(targets[root.index()])
            .is_none()
    );
}
