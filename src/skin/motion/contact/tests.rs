use super::*;
use crate::anatomy::{Anatomy, AnatomyState, Pose};
use crate::skin::intersect::{intersecting_pairs, self_intersections};
use crate::skin::{RelaxSettings, SkinState};
use bevy::math::Quat;

fn setup() -> (Anatomy, Skin) {
    crate::test_util::two_armed_skin()
}

/// Both elbows bent by `degrees` (flexion about +X: the forearms fold down
/// under the level upper arms).
fn elbows(a: &Anatomy, degrees: f32) -> Pose {
    let mut pose = a.rest_pose();
    let r = degrees.to_radians();
    pose.set(
        a.tree.find("l_lower_arm").unwrap(),
        Quat::from_rotation_x(r),
    );
    pose.set(
        a.tree.find("r_lower_arm").unwrap(),
        Quat::from_rotation_x(r),
    );
    pose
}

/// Crossing triangle pairs of the elbows' crease: both triangles wholly on
/// upper- and lower-arm tissue (the hand, longer than the upper arm,
/// reaches into the body at this bend: no crease's doing).
fn crease_crossings(a: &Anatomy, skin: &Skin, positions: &[Vec3]) -> usize {
    let ends = a.ellipsoid_ends();
    let arm: Vec<_> = ["l_upper_arm", "l_lower_arm", "r_upper_arm", "r_lower_arm"]
        .iter()
        .map(|n| a.tree.find(n).unwrap())
        .collect();
    let on_arm = |t: u32| {
        skin.triangles[t as usize].iter().all(|&v| {
            ends[skin.ellipsoid[v as usize] as usize]
                .iter()
                .all(|s| arm.contains(s))
        })
    };
    intersecting_pairs(positions, &skin.triangles)
        .iter()
        .filter(|[i, j]| on_arm(*i) && on_arm(*j))
        .count()
}

/// Bends both elbows from straight to `degrees` over 30 frames and holds
/// for 10; the largest number of crossing triangle pairs of the crease in
/// any frame, and the last state.
fn bend(a: &Anatomy, skin: &Skin, degrees: f32, contact: bool) -> (usize, SkinState) {
    let settings = RelaxSettings {
        contact,
        ..Default::default()
    };
    let mut sim = SkinState::new(skin, a);
    let mut state = AnatomyState::default();
    let mut worst = 0;
    for f in 0..=40 {
        let t = (f as f32 / 30.0).min(1.0);
        state.update(a, &elbows(a, degrees * t));
        sim.step(skin, &state.ellipsoids, &settings);
        assert_eq!(sim.nan_count(), 0);
        worst = worst.max(crease_crossings(a, skin, &sim.positions));
    }
    (worst, sim)
}

/// Bent to 150° the paper's skin runs through itself in the elbow's
/// crease; with crease contact at most a fifth as many triangle pairs
/// cross in any frame (78 → 12, at the sides of the joint, where the two
/// sheets meet edge-on).
#[test]
fn crease_contact_keeps_most_of_a_150_degree_elbow_from_crossing() {
    // The shipped skin: the coarse one of the other tests crosses in a
    // few edge-on pairs only.
    let (a, params) = crate::test_util::animal("two_armed");
    let (skin, _) = crate::skin::grow(&a, &params).unwrap();
    assert_eq!(self_intersections(&skin.rest_positions, &skin.triangles), 0);
    let (without, _) = bend(&a, &skin, 150.0, false);
    assert!(without >= 10, "the test needs a crossing crease: {without}");
    let (with, sim) = bend(&a, &skin, 150.0, true);
    assert!(
        5 * with <= without,
        "{with} crossing pairs, {without} without contact"
    );
    assert!(sim.held_count() > 0);
}

/// Nothing is held at rest or at a slight bend (no crease yet): the skin
/// is the paper's, to the bit.
#[test]
fn a_straight_or_gently_bent_joint_has_no_crease() {
    let (a, skin) = setup();
    for degrees in [0.0, 5.0] {
        let (_, plain) = bend(&a, &skin, degrees, false);
        let (_, held) = bend(&a, &skin, degrees, true);
        assert_eq!(held.held_count(), 0, "{degrees}°");
        assert_eq!(plain.positions, held.positions, "{degrees}°");
    }
}

/// One frame straight into the bend: only points on the inner side of the
/// bend move, each along its crease's normal onto its rest side, and the
/// outer (stretched) skin is left as relaxation put it.
#[test]
fn only_inner_skin_that_crossed_moves_and_it_ends_on_its_side() {
    let (a, skin) = setup();
    let state = AnatomyState::new(&a, &elbows(&a, 150.0));
    let run = |contact| {
        let mut sim = SkinState::new(&skin, &a);
        let settings = RelaxSettings {
            contact,
            ..Default::default()
        };
        sim.reproject(&skin, &state.ellipsoids);
        sim.relax(&skin, &state.ellipsoids, &settings);
        sim
    };
    let (plain, held) = (run(false), run(true));
    let creases = Creases::new(&skin, &a);
    assert!(!creases.is_empty());
    let motion = motion_of(&a, &state);
    let mut moved = 0;
    for c in &creases.creases {
        let Some(Plane {
            joint,
            normal,
            inner,
        }) = c.plane(&motion)
        else {
            continue;
        };
        for (&i, &floor) in c.points.iter().zip(&c.floor) {
            let (p, q) = (plain.positions[i as usize], held.positions[i as usize]);
            if p == q {
                continue;
            }
            moved += 1;
            let d = Vec3A::from(p) - joint;
            assert!(
                d.dot(inner) > INNER * d.length(),
                "point {i} on the outer side moved"
            );
            let step = Vec3A::from(q - p);
            assert!(
                step.cross(normal).length() <= 1e-4 * step.length() + 1e-7,
                "point {i} moved off the normal"
            );
            let h = (Vec3A::from(q) - joint).dot(normal);
            assert!(h * floor > 0.0, "point {i} ends at {h} with floor {floor}");
        }
    }
    assert!(moved > 0);
    assert_eq!(moved, held.held_count());
}

/// Each segment's rigid motion from rest in the pose of `state`.
fn motion_of(a: &Anatomy, state: &AnatomyState) -> Vec<Option<Isometry3d>> {
    (0..a.tree.len())
        .map(|s| Some(state.frames[s] * a.tree.segments()[s].rest_world.inverse()))
        .collect()
}

/// A straight elbow has no crease plane; a bent one has a plane through
/// the joint whose normal bisects the bend (perpendicular to its inner
/// direction) and points at the upper arm.
#[test]
fn the_plane_exists_only_at_a_bent_joint_and_bisects_it() {
    let (a, skin) = setup();
    let creases = Creases::new(&skin, &a);
    let elbow = a.tree.find("l_lower_arm").unwrap();
    let crease = creases
        .creases
        .iter()
        .find(|c| c.rest.distal == elbow.0)
        .expect("the left elbow has a crease");
    let rest = AnatomyState::new(&a, &a.rest_pose());
    assert_eq!(crease.plane(&motion_of(&a, &rest)), None);
    let bent = motion_of(&a, &AnatomyState::new(&a, &elbows(&a, 150.0)));
    let plane = crease.plane(&bent).expect("a plane at 150°");
    assert!(plane.normal.dot(plane.inner).abs() < 1e-5);
    let up = a.tree.get(elbow).parent.unwrap();
    let upper = a.tree.get(up);
    let middle = bent[up.index()].unwrap().transform_point(
        upper
            .rest_world
            .transform_point(Vec3::Z * (upper.start + 0.5 * upper.length)),
    );
    assert!((middle - plane.joint).dot(plane.normal) > 0.0);
}

/// Why the whole skin of the two-armed structure still crosses itself
/// at a 150° elbow however the crease is held: from about 135° the hand's
/// own bone and stuffing lie inside the shoulder muscles (origin on the
/// body), and at 150° the hand's bone touches the body's. Skin around
/// the hand at its anchor distance must then cross skin around those
/// muscles; only the elbow's own crease can be kept clear. (At 120° no
/// tissue of segments that are not neighbours overlaps.)
#[test]
fn at_150_degrees_the_hand_lies_inside_the_shoulder_muscles() {
    let (a, _) = crate::test_util::animal("two_armed");
    let ends = a.ellipsoid_ends();
    let tags = a.ellipsoid_tags();
    let hand = a.tree.find("l_hand").unwrap();
    let body = a.tree.find("body").unwrap();
    let neighbours = |s: crate::anatomy::SegmentId, t: crate::anatomy::SegmentId| {
        s == t || a.tree.get(s).parent == Some(t) || a.tree.get(t).parent == Some(s)
    };
    // Samples of ellipsoid `i` (a grid over its parameter ball) inside an
    // ellipsoid of a segment that is no neighbour of any of `i`'s.
    let overlaps = |degrees: f32, of: &dyn Fn(usize) -> bool, into: &dyn Fn(usize) -> bool| {
        let state = AnatomyState::new(&a, &elbows(&a, degrees));
        let steps = [-0.75f32, -0.25, 0.25, 0.75];
        let mut count = 0;
        for (i, ei) in state.ellipsoids.iter().enumerate().filter(|(i, _)| of(*i)) {
            for x in steps {
                for y in steps {
                    for z in steps {
                        let d = Vec3::new(x, y, z);
                        if d.length() > 1.0 {
                            continue;
                        }
                        let p = ei.to_world.transform_point(Vec3A::from(d * ei.axes));
                        count += state
                            .ellipsoids
                            .iter()
                            .enumerate()
                            .filter(|(j, ej)| {
                                into(*j)
                                    && ends[i]
                                        .iter()
                                        .all(|&s| ends[*j].iter().all(|&t| !neighbours(s, t)))
                                    && ej.equation_world(p) < 1.0
                            })
                            .count();
                    }
                }
            }
        }
        count
    };
    let any = |_: usize| true;
    assert_eq!(overlaps(120.0, &any, &any), 0);
    let hand_tissue = |i: usize| tags[i].segment == hand;
    let shoulder_muscle =
        |i: usize| tags[i].segment == body && tags[i].tissue == crate::anatomy::Tissue::Muscle;
    assert!(overlaps(135.0, &hand_tissue, &shoulder_muscle) > 0);
    assert!(overlaps(150.0, &hand_tissue, &shoulder_muscle) > 0);
    let body_bone =
        |i: usize| tags[i].segment == body && tags[i].tissue == crate::anatomy::Tissue::Bone;
    let hand_bone =
        |i: usize| tags[i].segment == hand && tags[i].tissue == crate::anatomy::Tissue::Bone;
    let state = AnatomyState::new(&a, &elbows(&a, 150.0));
    // The bones touch: a point of the hand's bone nearest the body's.
    let touching = state.ellipsoids.iter().enumerate().any(|(i, ei)| {
        hand_bone(i)
            && state.ellipsoids.iter().enumerate().any(|(j, ej)| {
                body_bone(j) && {
                    let mut rng = crate::test_util::Rng(3);
                    (0..400).any(|_| {
                        let d = Vec3::new(
                            rng.range(-1.0, 1.0) as f32,
                            rng.range(-1.0, 1.0) as f32,
                            rng.range(-1.0, 1.0) as f32,
                        );
                        d.length() <= 1.0
                            && ej.equation_world(
                                ei.to_world.transform_point(Vec3A::from(d * ei.axes)),
                            ) < 1.0
                    })
                }
            })
    });
    assert!(touching, "the hand's bone reaches the body's at 150°");
}

/// The growth's band: points beside an elbow's or a wrist's crease plane,
/// none beside the shoulders (their proximal segment branches), none on
/// the trunk out of every limb joint's reach, none with no band, and a
/// wider band holds what a narrower one does.
#[test]
fn near_creases_marks_the_points_beside_limb_joints_only() {
    let (a, skin) = setup();
    let creases = rest_creases(&a);
    let elbow = a.tree.find("l_lower_arm").unwrap();
    assert!(creases.iter().any(|c| c.distal == elbow.0));
    let upper = a.tree.find("l_upper_arm").unwrap();
    assert!(creases.iter().all(|c| c.distal != upper.0), "a shoulder");
    let near = near_creases(&a, &skin.rest_positions, 0.02);
    let wider = near_creases(&a, &skin.rest_positions, 0.04);
    assert!(near.iter().filter(|&&n| n).count() > 10);
    assert!(near.iter().zip(&wider).all(|(&n, &w)| !n || w));
    assert!(wider.iter().filter(|&&n| n).count() > near.iter().filter(|&&n| n).count());
    assert!(
        near_creases(&a, &skin.rest_positions, 0.0)
            .iter()
            .all(|&n| !n)
    );
    let reach = creases
        .iter()
        .map(|c| c.reach[0].max(c.reach[1]))
        .fold(0.0, f32::max);
    let mut far = 0;
    for (&p, &n) in skin.rest_positions.iter().zip(&wider) {
        let nearest = creases
            .iter()
            .map(|c| (Vec3A::from(p) - c.joint).length())
            .fold(f32::INFINITY, f32::min);
        if nearest > reach {
            far += 1;
            assert!(!n, "{p} is out of every limb joint's reach");
        }
    }
    assert!(far > 100, "the trunk's points: {far}");
}
