use super::*;
use crate::test_util::{Rng, random_pose, two_armed};

#[test]
fn two_armed_counts_match_the_paper() {
    let a = two_armed();
    assert_eq!(a.tree.len(), 7);
    assert_eq!(a.tree.joints().count(), 6);
    assert_eq!(a.bones.len(), 7);
    assert_eq!(a.muscles.len(), 24);
    assert_eq!(a.stuffings.len(), 2);
    assert_eq!(a.ellipsoid_count(), 3 * 31 + 2);
    assert_eq!(a.ellipsoid_tags().len(), a.ellipsoid_count());
    assert_eq!(
        AnatomyState::new(&a, &a.rest_pose()).ellipsoids.len(),
        a.ellipsoid_count()
    );
}

#[test]
fn segment_frames_follow_the_geometry() {
    let a = two_armed();
    let upper = a.tree.get(a.tree.find("l_upper_arm").unwrap());
    assert!((upper.rest_world.rotation * Vec3::Z - Vec3::X).length() < 1e-6);
    assert!((Vec3::from(upper.rest_world.translation) - Vec3::new(0.2, 1.0, 0.0)).length() < 1e-6);
    assert!((upper.length - 0.45).abs() < 1e-5);
    let hand = a.tree.get(a.tree.find("r_hand").unwrap());
    assert!(
        (hand.length - 0.25).abs() < 1e-5,
        "leaf length from its tip"
    );
    // The rest pose reproduces the rest frames through rest × state.
    let mut frames = Vec::new();
    a.tree.frames(&a.rest_pose(), &mut frames);
    for (f, s) in frames.iter().zip(a.tree.segments()) {
        assert!((Vec3::from(f.translation) - Vec3::from(s.rest_world.translation)).length() < 1e-5);
        assert!(f.rotation.angle_between(s.rest_world.rotation) < 1e-3);
    }
    // Children come after parents.
    for (i, s) in a.tree.segments().iter().enumerate() {
        if let Some(p) = s.parent {
            assert!(p.index() < i);
        }
    }
}

#[test]
fn default_bone_sizes() {
    let a = two_armed();
    for b in &a.bones {
        let l = a.tree.get(b.segment).length;
        let [p, shaft, d] = &b.ellipsoids;
        assert!((shaft.axes.x - 0.075 * l).abs() < 1e-6, "shaft width 15 %");
        assert!((shaft.axes.y - 0.075 * l).abs() < 1e-6);
        assert!((shaft.axes.z - 0.5 * l).abs() < 1e-6);
        for end in [p, d] {
            assert!(
                (end.axes - Vec3::splat(0.15 * l)).length() < 1e-6,
                "ends 30 % diameter"
            );
        }
        // Spans exactly the bone length along Z, from the proximal end.
        assert!((p.frame.translation.z - p.axes.z).abs() < 1e-6);
        assert!((d.frame.translation.z + d.axes.z - l).abs() < 1e-6);
        assert!(b.is_default);
    }
}

#[test]
fn default_muscles_attach_at_ten_percent() {
    let a = two_armed();
    for m in &a.muscles {
        let o = a.tree.get(m.origin_segment);
        let i = a.tree.get(m.insertion_segment);
        assert_eq!(i.parent, Some(m.origin_segment));
        assert!((m.origin.z - (o.start + 0.1 * o.length)).abs() < 1e-6);
        assert!((m.insertion.z - (i.start + 0.1 * i.length)).abs() < 1e-6);
        // Displaced off the axis.
        assert!(m.origin.truncate().length() > 0.0 && m.insertion.truncate().length() > 0.0);
    }
    let names: Vec<&str> = a.muscles.iter().map(|m| m.name.as_str()).collect();
    for role in ["abductor", "adductor", "flexor", "extensor"] {
        assert!(names.contains(&format!("l_lower_arm_{role}").as_str()));
    }
}

#[test]
fn rest_muscle_proportions() {
    let a = two_armed();
    let frames: Vec<_> = a.tree.segments().iter().map(|s| s.rest_world).collect();
    for m in &a.muscles {
        let l = m.rest.length;
        let [p, b, d] = &m.rest.ellipsoids;
        assert!((2.0 * p.axes.z - 0.2 * l).abs() < 1e-5);
        assert!((2.0 * b.axes.z - 0.6 * l).abs() < 1e-5);
        assert!((2.0 * d.axes.z - 0.2 * l).abs() < 1e-5);
        for e in [p, b, d] {
            // Width (diameter) 40 % of length (2c): a = b = 0.4 c.
            assert!((e.axes.x - 0.4 * e.axes.z).abs() < 1e-6);
            assert!((e.axes.y - 0.4 * e.axes.z).abs() < 1e-6);
        }
        assert!(m.span_error(&m.rest, &frames) < 1e-5);
    }
}

#[test]
fn random_poses_keep_volume_ratio_and_span() {
    let a = two_armed();
    let mut rng = Rng(7);
    let mut state = AnatomyState::default();
    for _ in 0..200 {
        let pose = random_pose(&a, &mut rng, 2.0);
        state.update(&a, &pose);
        for (m, s) in a.muscles.iter().zip(&state.muscles) {
            for (e, r) in s.ellipsoids.iter().zip(&m.rest.ellipsoids) {
                assert!((e.volume() / r.volume() - 1.0).abs() < 1e-5, "volume");
                assert!((e.ratio() / r.ratio() - 1.0).abs() < 1e-5, "ratio");
                let stretch = s.length / m.rest.length;
                assert!((e.axes.z / r.axes.z - stretch).abs() < 1e-4, "eq. 1");
            }
            assert!(m.span_error(s, &state.frames) < 1e-4, "span");
        }
        for e in &state.ellipsoids {
            assert!(e.axes.is_finite() && e.to_world.translation.is_finite());
        }
    }
}

#[test]
fn bending_the_elbow_shortens_and_bulges_the_flexor() {
    let a = two_armed();
    let elbow = a.tree.find("l_lower_arm").unwrap();
    let mut pose = a.rest_pose();
    // Flexion: a positive rotation about the distal segment's X axis.
    pose.set(elbow, Quat::from_rotation_x(std::f32::consts::FRAC_PI_2));
    let s = AnatomyState::new(&a, &pose);
    let find = |name: &str| a.muscles.iter().position(|m| m.name == name).unwrap();
    let flexor = find("l_lower_arm_flexor");
    let extensor = find("l_lower_arm_extensor");
    assert!(
        s.muscles[flexor].length < s.muscles[extensor].length,
        "flexor on the inside"
    );
    for i in [flexor, extensor] {
        let (m, st) = (&a.muscles[i], &s.muscles[i]);
        if st.length < m.rest.length {
            let (body, rest) = (st.ellipsoids[1], m.rest.ellipsoids[1]);
            assert!(
                body.axes.x > rest.axes.x && body.axes.z < rest.axes.z,
                "{}",
                m.name
            );
            assert!((body.volume() / rest.volume() - 1.0).abs() < 1e-5);
        }
    }
    assert!(s.muscles[flexor].length < 0.9 * a.muscles[flexor].rest.length);
}

#[test]
fn a_stretched_muscle_thins() {
    let a = two_armed();
    let mut m = a.muscles[0].clone();
    let frames: Vec<_> = a.tree.segments().iter().map(|s| s.rest_world).collect();
    // Move the insertion away along the muscle axis without a reset: the
    // present state sees a longer muscle than the rest state.
    let axis_world = frames[m.origin_segment.index()].rotation * (m.rest.frame.rotation * Vec3::Z);
    let ins = frames[m.insertion_segment.index()];
    m.insertion += ins.rotation.inverse() * axis_world * (0.3 * m.rest.length);
    let s = m.present(&frames);
    assert!((s.length / m.rest.length - 1.3).abs() < 1e-4);
    for (e, r) in s.ellipsoids.iter().zip(&m.rest.ellipsoids) {
        assert!(e.axes.x < r.axes.x && e.axes.y < r.axes.y && e.axes.z > r.axes.z);
        assert!((e.volume() / r.volume() - 1.0).abs() < 1e-5);
    }
    assert!(m.span_error(&s, &frames) < 1e-5);
}

#[test]
fn reset_after_moving_an_insertion() {
    let mut a = two_armed();
    let m = &mut a.muscles[0];
    m.insertion += Vec3::new(0.01, 0.02, 0.1);
    let before = m.rest.length;
    m.reset(&a.tree);
    let m = &a.muscles[0];
    let frames: Vec<_> = a.tree.segments().iter().map(|s| s.rest_world).collect();
    assert!((m.rest.length - before).abs() > 1e-3);
    assert!(m.span_error(&m.rest, &frames) < 1e-5);
    assert!((2.0 * m.rest.ellipsoids[1].axes.z - 0.6 * m.rest.length).abs() < 1e-5);
}

#[test]
fn folded_muscle_stays_finite() {
    let a = two_armed();
    let mut m = a.muscles[0].clone();
    // Insertion moved onto the origin in the present pose.
    let frames: Vec<_> = a.tree.segments().iter().map(|s| s.rest_world).collect();
    let origin_world = frames[m.origin_segment.index()].transform_point(m.origin);
    m.insertion =
        Vec3::from(frames[m.insertion_segment.index()].inverse_transform_point(origin_world));
    let s = m.present(&frames);
    for e in &s.ellipsoids {
        assert!(e.axes.is_finite() && e.axes.min_element() > 0.0);
        assert!(e.axes.x <= a.muscles[0].rest.ellipsoids[1].axes.x / MIN_STRETCH.sqrt() * 1.01);
    }
    assert!(s.frame.rotation.is_finite());
}

#[test]
fn sweep_of_two_armed_is_exact() {
    let (drift, span) = sweep_muscles(&two_armed());
    assert!(drift < 1e-5, "volume drift {drift}");
    assert!(span < 1e-5, "span error {span}");
}

/// Activation: with the joint still, a fully activated muscle's belly is
/// shorter and wider at its rest volume and ratio, the tendons take up the
/// length, the chain still spans origin to insertion, and activation 0 is
/// the passive muscle exactly.
#[test]
fn an_activated_muscle_bulges_at_constant_volume_with_the_joint_still() {
    let a = two_armed();
    let frames: Vec<_> = a.tree.segments().iter().map(|s| s.rest_world).collect();
    let m = a
        .muscles
        .iter()
        .find(|m| m.name == "l_lower_arm_flexor")
        .unwrap();
    assert_eq!(m.present_active(&frames, 0.0), m.present(&frames));
    let relaxed = m.present(&frames);
    for activation in [0.5f32, 1.0] {
        let s = m.present_active(&frames, activation);
        let (body, rest) = (s.ellipsoids[1], relaxed.ellipsoids[1]);
        let shorter = 1.0 - crate::anatomy::MAX_CONTRACTION * activation;
        assert!((body.axes.z / rest.axes.z - shorter).abs() < 1e-5);
        assert!(body.axes.x > rest.axes.x && body.axes.y > rest.axes.y);
        assert!((body.ratio() - rest.ratio()).abs() < 1e-5);
        for (e, r) in s.ellipsoids.iter().zip(&m.rest.ellipsoids) {
            assert!((e.volume() / r.volume() - 1.0).abs() < 1e-5, "{activation}");
        }
        assert!(s.ellipsoids[0].axes.z > relaxed.ellipsoids[0].axes.z);
        assert!(
            (s.length - relaxed.length).abs() < 1e-6,
            "the joint is still"
        );
        assert!(m.span_error(&s, &frames) < 1e-5);
    }
    // Out of range and NaN are clamped, never a broken shape.
    assert_eq!(
        m.present_active(&frames, 7.0),
        m.present_active(&frames, 1.0)
    );
    assert_eq!(m.present_active(&frames, f32::NAN), relaxed);
    // Through the anatomy state: one muscle activated, the others not.
    let i = a.muscles.iter().position(|x| x.name == m.name).unwrap();
    let mut state = AnatomyState::new(&a, &a.rest_pose());
    state.activations = vec![0.0; a.muscles.len()];
    state.activations[i] = 1.0;
    state.update(&a, &a.rest_pose());
    assert_eq!(state.muscles[i], m.present_active(&state.frames, 1.0));
    let other = (i + 1) % a.muscles.len();
    assert_eq!(
        state.muscles[other],
        a.muscles[other].present(&state.frames)
    );
}

/// Reflexes: a muscle shortening at a steady speed tenses towards that
/// speed times the gain, the same at 30 and 144 frames a second; one that
/// lengthens or holds relaxes; a frame of no time changes nothing.
#[test]
fn a_shortening_muscle_tenses_by_reflex_and_relaxes_when_it_stops() {
    use crate::anatomy::{REFLEX_TIME, reflex_activation};
    let rest = 0.4;
    let run = |fps: f32, speed: f32, seconds: f32| {
        let (mut a, mut len) = (0.0f32, rest);
        let dt = 1.0 / fps;
        for _ in 0..(seconds * fps).round() as usize {
            let next = len - speed * rest * dt;
            a = reflex_activation(a, len, next, rest, dt);
            len = next;
        }
        a
    };
    // Half a rest length a second: towards 0.5, within 1 % after 5 τ.
    let (slow, fast) = (
        run(30.0, 0.5, 5.0 * REFLEX_TIME),
        run(144.0, 0.5, 5.0 * REFLEX_TIME),
    );
    assert!(
        (slow - 0.5).abs() < 0.01 && (fast - slow).abs() < 1e-3,
        "{slow} {fast}"
    );
    // Faster than the gain: towards full, never more.
    let full = run(60.0, 3.0, 1.0);
    assert!(full > 0.99 && full <= 1.0, "{full}");
    // Lengthening: none.
    assert_eq!(run(60.0, -1.0, 1.0), 0.0);
    // Held: fades with its time constant.
    let held = reflex_activation(1.0, rest, rest, rest, REFLEX_TIME);
    assert!((held - (-1.0f32).exp()).abs() < 1e-5);
    assert_eq!(reflex_activation(0.7, rest, 0.1, rest, 0.0), 0.7);
    let nan = reflex_activation(0.7, rest, f32::NAN, rest, 0.01);
    assert!((0.0..0.7).contains(&nan), "a NaN length is no speed: {nan}");
}
