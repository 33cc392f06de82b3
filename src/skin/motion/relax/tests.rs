use super::*;
use crate::anatomy::{AnatomyState, Pose};
use crate::test_util::Rng;
use bevy::math::Quat;

fn setup() -> (Anatomy, Skin) {
    crate::test_util::two_armed_skin()
}

fn diagonal(skin: &Skin) -> f32 {
    crate::test_util::diagonal(&skin.rest_positions)
}

fn bent(a: &Anatomy) -> Pose {
    let mut pose = a.rest_pose();
    pose.set(
        a.tree.find("l_lower_arm").unwrap(),
        Quat::from_rotation_x(1.57),
    );
    pose.set(
        a.tree.find("r_upper_arm").unwrap(),
        Quat::from_rotation_y(-1.2),
    );
    pose
}

#[test]
fn rest_pose_is_a_fixed_point() {
    let (a, skin) = setup();
    let mut s = SkinState::new(&skin, &a);
    let state = AnatomyState::new(&a, &a.rest_pose());
    let r = s.step(&skin, &state.ellipsoids, &RelaxSettings::default());
    assert!(r < 1e-5, "residual {r}");
    for (p, q) in s.positions.iter().zip(&skin.rest_positions) {
        assert!((*p - *q).length() < 1e-4);
    }
}

#[test]
fn bending_an_elbow_moves_the_skin_without_nan_and_converges() {
    let (a, skin) = setup();
    let mut s = SkinState::new(&skin, &a);
    let state = AnatomyState::new(&a, &bent(&a));
    let settings = RelaxSettings {
        iterations: 30,
        ..Default::default()
    };
    s.step(&skin, &state.ellipsoids, &settings);
    assert_eq!(s.nan_count(), 0);
    let moved = s
        .positions
        .iter()
        .zip(&skin.rest_positions)
        .filter(|(p, q)| (**p - **q).length() > 0.05)
        .count();
    assert!(
        moved > 100,
        "the skin follows the arm ({moved} points moved)"
    );
    assert!(s.max_distance_to_virtual_anchor() < 0.1 * diagonal(&skin));
    // The residual falls monotonically, without oscillation.
    for w in s.residuals.windows(2) {
        assert!(w[1] <= w[0] * 1.001 + 1e-7, "{:?}", s.residuals);
    }
    assert!(s.residuals.last().unwrap() < &(s.residuals[0] * 0.5));
}

#[test]
fn extreme_random_poses_converge_monotonically() {
    let (a, skin) = setup();
    let mut rng = Rng(9);
    let settings = RelaxSettings {
        iterations: 12,
        ..Default::default()
    };
    for _ in 0..6 {
        let pose = crate::test_util::random_pose(&a, &mut rng, 1.57);
        let mut s = SkinState::new(&skin, &a);
        let state = AnatomyState::new(&a, &pose);
        s.step(&skin, &state.ellipsoids, &settings);
        assert_eq!(s.nan_count(), 0);
        for w in s.residuals.windows(2) {
            assert!(w[1] <= w[0] * 1.001 + 1e-7, "{:?}", s.residuals);
        }
    }
}

#[test]
fn literal_sum_overshoots_which_is_why_it_is_not_the_default() {
    let (a, skin) = setup();
    let state = AnatomyState::new(&a, &bent(&a));
    let mut literal = SkinState::new(&skin, &a);
    let settings = RelaxSettings {
        iterations: 20,
        sum: SpringSum::Literal,
        ..Default::default()
    };
    literal.step(&skin, &state.ellipsoids, &settings);
    let mut normal = SkinState::new(&skin, &a);
    normal.step(
        &skin,
        &state.ellipsoids,
        &RelaxSettings {
            iterations: 20,
            ..Default::default()
        },
    );
    let rises = literal
        .residuals
        .windows(2)
        .filter(|w| w[1] > w[0] * 1.001)
        .count();
    // The literal sum overshoots: its residual rises (here every iteration:
    // each point is pushed past its rest by several springs at once), while
    // the normalised one falls every iteration.
    assert!(
        rises > 0 && normal.residuals.windows(2).all(|w| w[1] <= w[0]),
        "literal {:?} normalized {:?}",
        literal.residuals,
        normal.residuals
    );
}

#[test]
fn compressed_edges_push_nothing_unless_wrinkles() {
    let (a, skin) = setup();
    let state = AnatomyState::new(&a, &a.rest_pose());
    let mut s = SkinState::new(&skin, &a);
    s.reproject(&skin, &state.ellipsoids);
    // Pull one point's neighbours onto it: its edges are all compressed, and
    // its virtual anchor is where it is, so nothing should move it.
    let v = 100;
    let nbrs: Vec<u32> = skin.adjacency.of(v).to_vec();
    for &n in &nbrs {
        s.positions[n as usize] = s.positions[v].lerp(s.positions[n as usize], 0.5);
    }
    let before = s.positions[v];
    let mut t = s.clone();
    s.relax(
        &skin,
        &state.ellipsoids,
        &RelaxSettings {
            iterations: 1,
            ..Default::default()
        },
    );
    assert!((s.positions[v] - before).length() < 1e-6);
    t.relax(
        &skin,
        &state.ellipsoids,
        &RelaxSettings {
            iterations: 1,
            wrinkles: true,
            ..Default::default()
        },
    );
    assert!((t.positions[v] - before).length() > 1e-5);
}

/// Collision: the bent pose leaves skin points inside the ellipsoids of
/// their own and neighbouring segments without it (so the check below can
/// fail), and none with it.
#[test]
fn collision_pushes_points_out_of_nearby_ellipsoids() {
    let (a, skin) = setup();
    let state = AnatomyState::new(&a, &bent(&a));
    let tags = a.ellipsoid_tags();
    let inside = |s: &SkinState| {
        (0..skin.len())
            .filter(|&i| {
                let seg = tags[skin.ellipsoid[i] as usize].segment;
                s.nearby[seg.index()].iter().any(|&e| {
                    state.ellipsoids[e as usize].equation_world(Vec3A::from(s.positions[i]))
                        < 1.0 - 1e-3
                })
            })
            .count()
    };
    let run = |collide| {
        let mut s = SkinState::new(&skin, &a);
        let settings = RelaxSettings {
            iterations: 3,
            collide,
            ..Default::default()
        };
        s.step(&skin, &state.ellipsoids, &settings);
        s
    };
    let without = inside(&run(false));
    assert!(
        without > 0,
        "no point inside without collision: nothing to test"
    );
    assert_eq!(inside(&run(true)), 0, "{without} inside without collision");
}

#[test]
fn anchor_length_and_rest_point_edits() {
    let (a, mut skin) = setup();
    let hand = a.tree.find("l_hand").unwrap();
    let points = skin.points_of_segment(&a, hand);
    assert!(!points.is_empty());
    skin.set_anchor_length(&a, &points, 0.002);
    for &p in &points {
        assert!((skin.anchor_length[p as usize] - 0.002).abs() < 1e-4);
    }
    let tip = skin.nearest_point(Vec3::new(1.3, 1.0, 0.0)).unwrap();
    let before = skin.rest_positions[tip as usize];
    skin.offset_rest_points(&a, &[tip], Vec3::Y * 0.05);
    assert!((skin.rest_positions[tip as usize] - before - Vec3::Y * 0.05).length() < 1e-5);
    // The rest pose reproduces the edited rest positions.
    let mut s = SkinState::new(&skin, &a);
    let state = AnatomyState::new(&a, &a.rest_pose());
    s.reproject(&skin, &state.ellipsoids);
    assert!(
        (Vec3::from(s.virtual_anchors_world()[tip as usize]) - skin.rest_positions[tip as usize])
            .length()
            < 1e-4
    );
    // Rest lengths follow the moved point.
    for h in skin.adjacency.range(tip as usize) {
        let n = skin.adjacency.neighbors[h] as usize;
        let l = (skin.rest_positions[n] - skin.rest_positions[tip as usize]).length();
        assert!((skin.rest_length[h] - l).abs() < 1e-6);
    }
    skin.set_anchor_stiffness(&points, 0.1);
    let before = skin.edge_stiffness.clone();
    skin.set_edge_stiffness_among(&points, 0.3);
    assert!(
        points
            .iter()
            .all(|&p| skin.anchor_stiffness[p as usize] == 0.1)
    );
    // Exactly the half-edges with both ends among the points changed.
    for v in 0..skin.len() {
        for h in skin.adjacency.range(v) {
            let n = skin.adjacency.neighbors[h];
            let both = points.contains(&(v as u32)) && points.contains(&n);
            let want = if both { 0.3 } else { before[h] };
            assert_eq!(skin.edge_stiffness[h], want, "half-edge {h}");
        }
    }
}

#[test]
fn enclosed_volume_is_positive_and_near_the_rest_value() {
    let (a, skin) = setup();
    let v0 = skin.enclosed_volume(&skin.rest_positions);
    assert!(v0 > 0.0);
    let mut s = SkinState::new(&skin, &a);
    let state = AnatomyState::new(&a, &bent(&a));
    s.step(&skin, &state.ellipsoids, &RelaxSettings::default());
    let v = skin.enclosed_volume(&s.positions);
    assert!((v / v0 - 1.0).abs() < 0.2, "{v} vs {v0}");
}

#[test]
fn stored_local_positions_map_back_to_the_world_positions() {
    let (a, skin) = setup();
    let state = AnatomyState::new(&a, &bent(&a));
    let mut s = SkinState::new(&skin, &a);
    s.step(&skin, &state.ellipsoids, &RelaxSettings::default());
    let local = s.local(&skin);
    for i in (0..skin.len()).step_by(7) {
        let e = &state.ellipsoids[skin.ellipsoid[i] as usize];
        let back = Vec3::from(e.param_to_world(Vec3A::from(local[i])));
        assert!((back - s.positions[i]).length() < 1e-4, "point {i}");
        let va = Vec3::from(e.param_to_world(Vec3A::from(skin.virtual_anchor[i])));
        assert!((va - Vec3::from(s.virtual_anchors_world()[i])).length() < 1e-4);
    }
}

/// Eq. 16–17 written point by point, as the paper states them: the
/// reference the edge-wise sweep must match. With `order`, Gauss–Seidel
/// over-relaxed by `ω`: the points step in that order, eight at a time,
/// each eight reading the positions the ones before them left.
fn reference_iteration(
    skin: &Skin,
    positions: &[Vec3],
    virtual_world: &[Vec3],
    order: Option<(&[u32], f32)>,
) -> Vec<Vec3> {
    let Some((order, omega)) = order else {
        return (0..skin.len())
            .map(|i| point_step(skin, positions, virtual_world, i))
            .collect();
    };
    let mut now = positions.to_vec();
    for eight in order.chunks(8) {
        let stepped: Vec<Vec3> = eight
            .iter()
            .map(|&i| point_step(skin, &now, virtual_world, i as usize))
            .collect();
        for (&i, p) in eight.iter().zip(stepped) {
            let i = i as usize;
            now[i] = now[i] + omega * (p - now[i]);
        }
    }
    now
}

/// Point `i` stepped by eq. 16–17 from `positions`.
fn point_step(skin: &Skin, positions: &[Vec3], virtual_world: &[Vec3], i: usize) -> Vec3 {
    {
        {
            let p = positions[i];
            let (mut sum, mut ksum) = (Vec3::ZERO, 0.0);
            for h in skin.adjacency.range(i) {
                let j = skin.adjacency.neighbors[h] as usize;
                let (k, lr) = (skin.edge_stiffness[h], skin.rest_length[h]);
                let d = positions[j] - p;
                let lp = d.length();
                ksum += k;
                if lp >= lr {
                    sum += k * (lp - lr) / lp * d;
                }
            }
            let ka = skin.anchor_stiffness[i];
            sum += ka * (virtual_world[i] - p);
            p + sum / (ksum + ka)
        }
    }
}

/// The Gauss–Seidel order takes a colour's points by valence: a block's
/// eight points have as many springs, so few of its slots are padding
/// (19 % of the cat's were, by index within a colour; the colouring
/// itself: `gauss_seidel_reaches_the_fixed_point_sooner`).
#[test]
fn the_sweep_order_pads_few_slots() {
    let (_, skin) = setup();
    let table = SpringTable::new(&skin);
    let c = &table.colored;
    let ends = skin.adjacency.neighbors.len();
    let slots = 8 * c.blocks.slots();
    assert!(slots >= ends);
    assert!(
        (slots - ends) as f64 <= 0.03 * slots as f64,
        "{} of {slots} slots are padding",
        slots - ends
    );
}

#[test]
fn the_edge_wise_sweep_matches_the_point_wise_equations() {
    let (a, mut skin) = setup();
    // Uneven spring constants, so each half-edge's own k matters.
    let hand = skin.points_of_segment(&a, a.tree.find("l_hand").unwrap());
    skin.set_edge_stiffness_among(&hand, 0.3);
    skin.set_anchor_stiffness(&hand, 0.05);
    let state = AnatomyState::new(&a, &bent(&a));
    let table = SpringTable::new(&skin);
    for (order, reference) in [
        (SweepOrder::Jacobi, None),
        (
            SweepOrder::GaussSeidel,
            Some((
                &table.colored.order[..],
                RelaxSettings::default().over_relaxation,
            )),
        ),
    ] {
        let mut s = SkinState::new(&skin, &a);
        s.reproject(&skin, &state.ellipsoids);
        let virtual_world: Vec<Vec3> = s
            .virtual_anchors_world()
            .iter()
            .map(|&v| v.into())
            .collect();
        let want = reference_iteration(&skin, &s.positions, &virtual_world, reference);
        let start = s.positions.clone();
        s.relax(
            &skin,
            &state.ellipsoids,
            &RelaxSettings {
                iterations: 1,
                order,
                ..Default::default()
            },
        );
        let mut moved = 0;
        for ((got, want), was) in s.positions.iter().zip(&want).zip(&start) {
            assert!((*got - *want).length() < 1e-5, "{order:?}: {got} vs {want}");
            moved += usize::from(got.distance(*was) > 1e-5);
        }
        assert!(moved > skin.len() / 10, "{order:?}: {moved} points moved");
        if reference.is_some() {
            // Not the Jacobi sweep: later points read earlier ones' steps.
            let jacobi = reference_iteration(&skin, &start, &virtual_world, None);
            let apart = want
                .iter()
                .zip(&jacobi)
                .filter(|(g, j)| g.distance(**j) > 1e-5);
            assert!(apart.count() > skin.len() / 10);
        }
    }
}

/// Sleeping (a deviation for speed): with one elbow bending, skin far from
/// it sleeps, and the skin stays where relaxing every point puts it; held
/// still, the whole skin settles and sleeps.
#[test]
fn sleeping_skips_still_skin_and_changes_nothing_visible() {
    let (a, skin) = setup();
    let elbow = a.tree.find("l_lower_arm").unwrap();
    let wrist = a.tree.find("l_hand").unwrap();
    let full = RelaxSettings {
        sleep: 0.0,
        ..Default::default()
    };
    let sleepy = RelaxSettings::default();
    assert!(sleepy.sleep > 0.0, "on by default");
    let mut all = SkinState::new(&skin, &a);
    let mut some = SkinState::new(&skin, &a);
    let diag = diagonal(&skin);
    let (mut worst, mut awake_max, mut partly) = (0.0f32, 0, 0);
    let mut pose = a.rest_pose();
    for frame in 0..420 {
        // Bend the elbow for two seconds, hold; then the wrist a second,
        // and hold.
        let t = (frame.min(120) as f32) / 120.0;
        pose.set(elbow, Quat::from_rotation_x(1.5 * t));
        let w = (frame.clamp(240, 300) - 240) as f32 / 60.0;
        pose.set(wrist, Quat::from_rotation_x(0.6 * w));
        let state = AnatomyState::new(&a, &pose);
        all.step(&skin, &state.ellipsoids, &full);
        some.step(&skin, &state.ellipsoids, &sleepy);
        assert_eq!(all.awake_count(), skin.len());
        if (2..120).contains(&frame) {
            awake_max = awake_max.max(some.awake_count());
        }
        let awake = some.awake_count();
        if awake > 0 && awake < skin.len() {
            // Sleeping only where most of the skin sleeps.
            assert!(awake * 4 <= skin.len(), "frame {frame}: {awake} awake");
            partly += (240..300).contains(&frame) as usize;
        }
        let d = all
            .positions
            .iter()
            .zip(&some.positions)
            .map(|(p, q)| (*p - *q).length())
            .fold(0.0, f32::max);
        worst = worst.max(d);
    }
    assert_eq!(some.nan_count(), 0);
    eprintln!(
        "sleeping: at most {awake_max} of {} awake while bending, {} at the end, worst {worst} (diag {diag})",
        skin.len(),
        some.awake_count()
    );
    // While the elbow bends, over a quarter of this coarse skin would relax
    // (the arm and the trunk and shoulder it meets): all of it does, which
    // costs less than masking the rest. The wrist bending wakes only the
    // skin near it.
    assert_eq!(awake_max, skin.len(), "the bend wakes all");
    assert!(
        partly >= 30,
        "{partly} of 60 frames partly asleep as the wrist bends"
    );
    assert!(worst < 1e-4 * diag, "sleeping moved the skin by {worst}");
    // Held still, all of it sleeps.
    assert_eq!(
        some.awake_count(),
        0,
        "points still awake after holding still"
    );
    // Collision turns sleeping off: every point relaxes every frame.
    let colliding = RelaxSettings {
        collide: true,
        ..Default::default()
    };
    let mut c = SkinState::new(&skin, &a);
    for _ in 0..30 {
        let state = AnatomyState::new(&a, &pose);
        c.step(&skin, &state.ellipsoids, &colliding);
        assert_eq!(c.awake_count(), skin.len());
    }
}

#[test]
fn inv_sqrt_matches_the_exact_form() {
    let mut rng = Rng(7);
    let mut worst = 0.0f32;
    for _ in 0..20_000 {
        // Squared lengths from 1e-12 to 1e6 m².
        let x = 10f32.powf(rng.range(-12.0, 6.0) as f32);
        let exact = 1.0 / x.sqrt();
        worst = worst.max(((inv_sqrt(x) - exact) / exact).abs());
    }
    assert!(worst < 1e-6, "relative error {worst}");
}

#[test]
fn the_simd_sweep_matches_the_portable_one_point_by_point() {
    let (a, skin) = setup();
    let table = SpringTable::new(&skin);
    let state = AnatomyState::new(&a, &bent(&a));
    let mut s = SkinState::new(&skin, &a);
    s.reproject(&skin, &state.ellipsoids);
    let mut positions: Vec<Vec3A> = s.positions.iter().map(|&p| p.into()).collect();
    // Two coincident points: the push along the rest direction.
    let b = table.springs[0].other as usize;
    positions[b] = positions[0];
    let virtual_world = s.virtual_anchors_world().to_vec();
    let scale = diagonal(&skin);
    // The skin's own count, and counts that end in a partial block; in
    // index order and in the Gauss–Seidel order.
    for (n, colored) in [false, true]
        .into_iter()
        .flat_map(|c| [(skin.len(), c), (skin.len() - 3, c)])
    {
        let order: Vec<u32> = table
            .colored
            .order
            .iter()
            .copied()
            .filter(|&i| (i as usize) < n)
            .collect();
        // (Springs to points past `n` are left out.)
        // Slots in fan order where every spring is kept (the Gauss–Seidel
        // blocks of the whole skin): the sweep leaves normals too.
        let fans = simd::Fans::new(
            &skin.adjacency.offsets,
            &skin.adjacency.neighbors,
            &skin.triangles,
        );
        assert!(fans.is_some(), "a grown skin is one fan at every point");
        let blocks = simd::Blocks::new(
            &skin.adjacency.offsets[..=n],
            &skin.adjacency.neighbors,
            &skin.edge_stiffness,
            &skin.rest_length,
            &skin.rest_positions[..n],
            colored.then_some(&order[..]),
            fans.as_ref().filter(|_| colored && n == skin.len()),
        );
        assert_eq!(blocks.has_fans(), colored && n == skin.len());
        // Per place.
        let by_place = |v: &[f32]| -> Vec<f32> {
            if colored {
                order.iter().map(|&i| v[i as usize]).collect()
            } else {
                v[..n].to_vec()
            }
        };
        let (ksum, anchor_k) = (by_place(&table.inv_ksum), by_place(&skin.anchor_stiffness));
        // Sleeping skin: every third point, and a whole block, too far
        // from anything that moved to relax (FAR, the largest reach, too).
        let mut reach: Vec<u32> = (0..n as u32)
            .map(|i| if i % 3 == 0 { 2 + i % 5 } else { i % 2 })
            .collect();
        reach[8..16].fill(9);
        reach[1] = u32::MAX;
        for (floor, awake, in_place) in [
            (0.0, None, false),
            (f32::NEG_INFINITY, None, false),
            (0.0, Some((&reach[..], 2)), false),
            (0.0, None, true),
            (0.0, Some((&reach[..], 2)), true),
        ] {
            // Both paths from the same start, each into its own buffers.
            let run = |simd: bool| {
                let mut here = positions[..n].to_vec();
                let mut next = vec![Vec3A::splat(7.0); n];
                let mut older = positions[..n].to_vec();
                let mut settled = vec![false; n];
                let mut normals = vec![Vec3::Y; n];
                let leave_normals = blocks.has_fans() && awake.is_none();
                let mut s = simd::Sweep8 {
                    positions: &mut here,
                    virtual_world: &virtual_world,
                    ksum: &ksum,
                    anchor_k: &anchor_k,
                    next: (!in_place).then_some(&mut next[..]),
                    gain: if in_place { 1.5 } else { 1.0 },
                    // (Mixing is of the Jacobi sweep, in index order.)
                    mix: (!colored).then_some((&mut older[..], 1.5)),
                    settle: Some((&mut settled, 1e-12)),
                    floor,
                    awake,
                    normals: leave_normals.then_some(&mut normals[..]),
                };
                let sq = if simd {
                    blocks.sweep(&mut s)
                } else {
                    Some(blocks.sweep_portable(&mut s))
                };
                let out = if in_place { here } else { next };
                sq.map(|sq| (sq, out, older, settled, normals))
            };
            let (want_sq, want, want_older, want_settled, want_normals) = run(false).unwrap();
            let Some((sq, got, older, settled, normals)) = run(true) else {
                // No AVX2 here: nothing to compare.
                return;
            };
            assert!(
                (sq - want_sq).abs() <= 1e-4 * want_sq.max(1e-12),
                "{sq} vs {want_sq}"
            );
            for i in 0..n {
                assert!(
                    (got[i] - want[i]).length() <= 1e-6 * scale,
                    "point {i}: {} vs {} (floor {floor}, in place {in_place})",
                    got[i],
                    want[i]
                );
                assert!(
                    (older[i] - want_older[i]).length() <= 1e-6 * scale,
                    "mix at {i}"
                );
                let relaxes = awake.is_none_or(|(r, k)| r[i] <= k);
                if !relaxes {
                    assert_eq!(got[i], positions[i], "sleeping point {i} moved");
                    assert!(!settled[i], "sleeping point {i} was marked settled");
                    assert!(!want_settled[i], "sleeping point {i} was marked settled");
                } else if !in_place && !colored {
                    // (In place, later blocks read earlier ones' steps.)
                    let moved = (want[i] - positions[i]).length_squared();
                    if (moved - 1e-12).abs() > 1e-13 {
                        assert_eq!(settled[i], moved <= 1e-12, "settled at {i}");
                    }
                    let mixed = 1.5 * (want[i] - positions[i]) + positions[i];
                    assert!((older[i] - mixed).length() <= 1e-6 * scale, "mix at {i}");
                }
            }
            if blocks.has_fans() && awake.is_none() {
                // Both paths' normals, each from its own iterate; unit and
                // changed from the Y they started as.
                for i in 0..n {
                    assert!(
                        normals[i].distance(want_normals[i]) <= 1e-4,
                        "normal {i}: {} vs {}",
                        normals[i],
                        want_normals[i]
                    );
                    assert!((normals[i].length() - 1.0).abs() < 1e-5);
                }
                assert!(normals.iter().filter(|m| **m != Vec3::Y).count() > n / 2);
            }
            assert_ne!(want[0], positions[0], "the coincident point moves");
            if awake.is_some() {
                assert!(want.iter().zip(&positions).any(|(w, p)| w != p));
            }
        }
    }
}

/// The AVX2 sweep against the portable loop over a clip. Where the CPU has
/// AVX2 and FMA the fast path must have run (counted), else the test says
/// that it compared the portable loop with itself.
#[test]
fn simd_and_portable_relaxation_agree_over_a_clip() {
    let (a, skin) = setup();
    let clip = crate::animation::JointClip::sweep(&a, 60.0, 0.25);
    let scale = diagonal(&skin);
    let simd = super::simd::available();
    if !simd {
        eprintln!(
            "this CPU has no AVX2 and FMA: the SIMD sweep cannot run here, the portable loop is compared with itself"
        );
    }
    // Every point relaxing, and sleeping skin (the masked sweep); both
    // orders.
    for (sleep, order) in [0.0, 1e-6]
        .into_iter()
        .flat_map(|s| [(s, SweepOrder::GaussSeidel), (s, SweepOrder::Jacobi)])
    {
        let (mut fast, mut portable) = (SkinState::new(&skin, &a), SkinState::new(&skin, &a));
        let on = RelaxSettings {
            sleep,
            order,
            ..Default::default()
        };
        let off = RelaxSettings {
            simd: false,
            ..on.clone()
        };
        let mut pose = a.rest_pose();
        let mut state = AnatomyState::default();
        let (mut worst, mut worst_normal) = (0.0f32, 0.0f32);
        let mut partly_asleep = 0;
        let wrist = a.tree.find("l_hand").unwrap();
        let fast_before = super::simd::AVX2_SWEEPS.with(|c| c.get());
        for f in 0..180 {
            if f < 120 {
                clip.sample(f as f32 / 60.0, &mut pose);
            } else {
                // Then only the left wrist moves: the rest falls asleep.
                pose = a.rest_pose();
                pose.set(wrist, Quat::from_rotation_x(0.01 * (f - 120) as f32));
            }
            state.update(&a, &pose);
            fast.step(&skin, &state.ellipsoids, &on);
            portable.step(&skin, &state.ellipsoids, &off);
            // (Rounding may settle a point a frame apart: positions are
            // what must agree.)
            if (1..skin.len()).contains(&fast.awake_count()) {
                partly_asleep += 1;
            }
            for (p, q) in fast.positions.iter().zip(&portable.positions) {
                worst = worst.max(p.distance(*q));
            }
            for (m, n) in fast.normals.iter().zip(&portable.normals) {
                worst_normal = worst_normal.max(m.distance(*n));
            }
        }
        assert!(
            worst <= 1e-5 * scale,
            "paths differ by {worst} m (sleep {sleep}, {order:?})"
        );
        // (Normals of positions that differ by the above; with all awake
        // both are the last sweep's, each from its own iterate.)
        assert!(
            worst_normal <= 1e-3,
            "normals differ by {worst_normal} (sleep {sleep}, {order:?})"
        );
        if sleep > 0.0 {
            assert!(partly_asleep > 10, "{partly_asleep} frames partly asleep");
        }
        let fast_runs = super::simd::AVX2_SWEEPS.with(|c| c.get()) - fast_before;
        if simd {
            assert!(
                fast_runs >= 100,
                "the AVX2 sweep ran {fast_runs} times in 180 frames (sleep {sleep}, {order:?})"
            );
        } else {
            assert_eq!(fast_runs, 0);
        }
    }
}

/// Where a point's triangles have no area its normal stays, in both the
/// SIMD and the portable normals; elsewhere they agree and are unit.
#[test]
fn normals_keep_their_direction_where_triangles_have_no_area() {
    let (a, skin) = setup();
    let state = AnatomyState::new(&a, &bent(&a));
    for simd in [true, false] {
        let settings = RelaxSettings {
            simd,
            ..Default::default()
        };
        let mut s = SkinState::new(&skin, &a);
        s.step(&skin, &state.ellipsoids, &settings);
        // (The pass over the triangles, not the ones the sweep left.)
        s.compute_normals(&skin);
        let before = s.normals.clone();
        assert!(before.iter().all(|n| (n.length() - 1.0).abs() < 1e-4));
        // The other path on the same positions: the same normals.
        let mut other = s.clone();
        other.portable = simd;
        other.compute_normals(&skin);
        let apart =
            (other.normals.iter().zip(&before)).fold(0.0f32, |m, (p, q)| m.max(p.distance(*q)));
        assert!(
            apart < 1e-5,
            "simd {simd}: the paths' normals differ by {apart}"
        );
        // Every point but the first 13 (and the last: a partial block of
        // eight) on one spot: their triangles have no area.
        let spot = s.positions[0];
        let n = s.positions.len();
        for p in &mut s.positions[13..n - 1] {
            *p = spot;
        }
        s.compute_normals(&skin);
        let kept = (13..n - 1).filter(|&i| s.normals[i] == before[i]).count();
        // (A collapsed point with a triangle to the 13 kept points, or to
        // the last, has area.)
        assert!(
            kept > (n - 14) * 9 / 10,
            "simd {simd}: {kept} of {} kept",
            n - 14
        );
        assert!(s.normals.iter().all(|v| v.is_finite()));
    }
}

/// One frame from rest into `state`'s pose, sleeping off.
fn one_step_from_rest(
    a: &Anatomy,
    skin: &Skin,
    state: &AnatomyState,
    iterations: u32,
    order: SweepOrder,
    chebyshev: bool,
) -> SkinState {
    let mut s = SkinState::new(skin, a);
    let settings = RelaxSettings {
        iterations,
        order,
        chebyshev,
        sleep: 0.0,
        ..Default::default()
    };
    s.step(skin, &state.ellipsoids, &settings);
    s
}

/// The summed distance of `s`'s points from `to`'s.
fn summed_distance(s: &SkinState, to: &SkinState) -> f32 {
    s.positions
        .iter()
        .zip(&to.positions)
        .map(|(p, q)| p.distance(*q))
        .sum()
}

#[test]
fn chebyshev_reaches_the_fixed_point_sooner() {
    let (a, skin) = setup();
    let state = AnatomyState::new(&a, &bent(&a));
    let run = |iterations, chebyshev| {
        one_step_from_rest(&a, &skin, &state, iterations, SweepOrder::Jacobi, chebyshev)
    };
    let converged = run(400, false);
    let off = |s: &SkinState| summed_distance(s, &converged);
    let (cheb, plain) = (run(8, true), run(8, false));
    // Same fixed point: many accelerated iterations end where plain ones do.
    let long = run(400, true);
    assert!(off(&long) <= 1e-4 * diagonal(&skin) * skin.len() as f32);
    assert!(
        off(&cheb) < 0.8 * off(&plain),
        "Chebyshev {} vs plain {}",
        off(&cheb),
        off(&plain)
    );
    assert!(
        cheb.residuals
            .windows(2)
            .all(|w| w[1] <= w[0] * 1.001 + 1e-7),
        "{:?}",
        cheb.residuals
    );
}

#[test]
fn an_edit_rebuilds_what_relaxation_derived_from_the_skin() {
    let (_, mut skin) = setup();
    let before = skin.spring_table().clone();
    // The same skin gives the same table, built once.
    assert!(std::ptr::eq(skin.spring_table(), skin.spring_table()));
    skin.set_edge_stiffness_all(5.0);
    let after = skin.spring_table();
    assert_ne!(&before, after, "an edit through a method drops the table");
    assert_eq!(after, &SpringTable::new(&skin));
}

/// An activated muscle (the joint still) pushes the skin anchored on it
/// outward: away from the muscle's axis, on average and for most points.
#[test]
fn the_skin_over_an_activated_muscle_moves_outward() {
    let (a, skin) = setup();
    let m = a
        .muscles
        .iter()
        .position(|m| m.name == "l_lower_arm_flexor")
        .unwrap();
    let tags = a.ellipsoid_tags();
    let mine: Vec<usize> = (0..skin.len())
        .filter(|&v| {
            let t = tags[skin.ellipsoid[v] as usize];
            t.tissue == crate::anatomy::Tissue::Muscle && t.component == m as u32
        })
        .collect();
    assert!(mine.len() > 5, "{} points on the belly", mine.len());
    let run = |activation: f32| {
        let mut state = AnatomyState::new(&a, &a.rest_pose());
        state.activations = vec![0.0; a.muscles.len()];
        state.activations[m] = activation;
        state.update(&a, &a.rest_pose());
        let mut s = SkinState::new(&skin, &a);
        for _ in 0..10 {
            s.step(&skin, &state.ellipsoids, &RelaxSettings::default());
        }
        (s.positions.clone(), state)
    };
    let (relaxed, _) = run(0.0);
    let (flexed, state) = run(1.0);
    // The belly's axis in the animal frame.
    let body = &state.ellipsoids[tags
        .iter()
        .position(|t| t.tissue == crate::anatomy::Tissue::Muscle && t.component == m as u32)
        .unwrap()];
    let centre = Vec3::from(body.to_world.translation);
    let axis = body.to_world.rotation * Vec3::Z;
    let radial = |p: Vec3| {
        let d = p - centre;
        (d - axis * d.dot(axis)).length()
    };
    let outward: Vec<f32> = mine
        .iter()
        .map(|&v| radial(flexed[v]) - radial(relaxed[v]))
        .collect();
    let mean = outward.iter().sum::<f32>() / outward.len() as f32;
    let out = outward.iter().filter(|&&d| d > 0.0).count();
    assert!(mean > 1e-3, "mean outward {mean} m");
    assert!(
        out * 4 > outward.len() * 3,
        "{out} of {} moved out",
        outward.len()
    );
}

/// The Gauss–Seidel order: a colouring (no edge inside a colour, so eight
/// points of a colour never read each other), every point once, the same
/// fixed point as Jacobi, reached in fewer sweeps than Chebyshev needs, and
/// a residual that falls in every sweep.
#[test]
fn gauss_seidel_reaches_the_fixed_point_sooner() {
    let (a, skin) = setup();
    let table = SpringTable::new(&skin);
    let order = &table.colored.order;
    let mut place = vec![u32::MAX; skin.len()];
    for (r, &i) in order.iter().enumerate() {
        assert_eq!(place[i as usize], u32::MAX, "point {i} twice");
        place[i as usize] = r as u32;
    }
    assert!(place.iter().all(|&r| r != u32::MAX));
    // Places of one colour are contiguous: colour = number of colour
    // changes before the place.
    let mut color = vec![0u32; skin.len()];
    let mut c = 0;
    for r in 0..order.len() {
        let i = order[r] as usize;
        if r > 0 {
            let prev = order[r - 1] as usize;
            // A new colour starts where (valence, index) falls (they
            // ascend within a colour).
            let key = |i: usize| (skin.adjacency.of(i).len(), i);
            if key(i) < key(prev) {
                c += 1;
            }
        }
        color[i] = c;
    }
    assert!(
        table.colors() >= 3 && c < table.colors(),
        "{} colours",
        table.colors()
    );
    for i in 0..skin.len() {
        for &j in skin.adjacency.of(i) {
            assert_ne!(color[i], color[j as usize], "edge {i}-{j} inside a colour");
        }
    }
    let state = AnatomyState::new(&a, &bent(&a));
    let run = |iterations, order, chebyshev| {
        one_step_from_rest(&a, &skin, &state, iterations, order, chebyshev)
    };
    let converged = run(400, SweepOrder::Jacobi, false);
    let off = |s: &SkinState| summed_distance(s, &converged);
    let long = run(400, SweepOrder::GaussSeidel, false);
    assert!(off(&long) <= 1e-4 * diagonal(&skin) * skin.len() as f32);
    let gs = run(3, SweepOrder::GaussSeidel, false);
    let cheb = run(4, SweepOrder::Jacobi, true);
    let plain = run(5, SweepOrder::Jacobi, false);
    assert!(
        off(&gs) < off(&cheb) && off(&gs) < off(&plain),
        "3 Gauss–Seidel {} vs 4 Chebyshev {} vs 5 Jacobi {}",
        off(&gs),
        off(&cheb),
        off(&plain)
    );
    assert!(
        gs.residuals.windows(2).all(|w| w[1] <= w[0]),
        "{:?}",
        gs.residuals
    );
}

/// The normals the last Gauss–Seidel sweep leaves ([`SkinState::refresh_normals`])
/// against a pass over the triangles after it, over a clip: the neighbours
/// that step after a point in that sweep move its normal by a fraction of a
/// degree on average. Where something moves the points after the sweep
/// (contact) or some skin sleeps, the pass runs instead.
#[test]
fn the_last_sweep_leaves_normals_close_to_a_pass_over_the_triangles() {
    let (a, skin) = setup();
    let clip = crate::animation::JointClip::sweep(&a, 60.0, 0.25);
    let settings = RelaxSettings {
        sleep: 0.0,
        ..Default::default()
    };
    let mut s = SkinState::new(&skin, &a);
    let mut pose = a.rest_pose();
    let mut state = AnatomyState::default();
    let (mut worst, mut sum, mut count, mut over) = (0.0f32, 0.0f64, 0usize, 0usize);
    for f in 0..150 {
        clip.sample(f as f32 / 60.0, &mut pose);
        state.update(&a, &pose);
        s.step(&skin, &state.ellipsoids, &settings);
        assert!(
            s.normals_fresh,
            "frame {f}: the last sweep left the normals"
        );
        let left = s.normals.clone();
        s.compute_normals(&skin);
        for (m, e) in left.iter().zip(&s.normals) {
            assert!((m.length() - 1.0).abs() < 1e-5);
            let angle = m.dot(*e).clamp(-1.0, 1.0).acos().to_degrees();
            worst = worst.max(angle);
            sum += angle as f64;
            count += 1;
            over += (angle > 2.0) as usize;
        }
    }
    let mean = sum / count as f64;
    eprintln!("left normals: mean {mean}°, worst {worst}°, {over} of {count} over 2°");
    assert!(mean < 0.1, "mean {mean}°");
    // (The worst are at the crease of a joint swinging 60° in a quarter
    // second, where the last sweep still moves the skin most.)
    assert!(over * 1000 <= count, "{over} of {count} over 2°");
    assert!(worst > 0.0, "the sweep's normals are its own, not a pass's");
    // Contact moves points after the sweep; sleeping skin skips blocks:
    // the normals are then the pass's own.
    for other in [
        RelaxSettings {
            contact: true,
            sleep: 0.0,
            ..Default::default()
        },
        RelaxSettings::default(),
    ] {
        let mut s = SkinState::new(&skin, &a);
        let mut partly = 0;
        for f in 0..40 {
            if f < 20 {
                clip.sample(f as f32 / 60.0, &mut pose);
            }
            state.update(&a, &pose);
            s.step(&skin, &state.ellipsoids, &other);
            let left = s.normals.clone();
            s.compute_normals(&skin);
            if other.contact || s.awake_count() < skin.len() {
                partly += 1;
                assert_eq!(left, s.normals, "frame {f} (contact {})", other.contact);
            }
        }
        assert!(partly > 5, "{partly} frames checked");
    }
}

/// Fans on a small open mesh (a 3 × 3 grid: one closed fan in the middle,
/// open ones on the border): the normals a sweep leaves are the
/// area-weighted sums over each point's triangles about its new position,
/// in both paths; a point whose triangles do not make one fan has none.
#[test]
fn fans_give_each_point_its_triangles_normal_about_where_it_steps() {
    // 0 1 2 / 3 4 5 / 6 7 8, counter-clockwise seen from +z.
    let mut triangles = Vec::new();
    for (r, c) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
        let i = 3 * r + c;
        triangles.push([i, i + 1, i + 4]);
        triangles.push([i, i + 4, i + 3]);
    }
    let mut rng = Rng(3);
    let positions: Vec<Vec3A> = (0..9)
        .map(|i| {
            let (x, y) = ((i % 3) as f32, (i / 3) as f32);
            Vec3A::new(x, y, 0.3 * rng.range(-1.0, 1.0) as f32)
        })
        .collect();
    let mut neighbors: Vec<Vec<u32>> = vec![Vec::new(); 9];
    for t in &triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            for (p, q) in [(a, b), (b, a)] {
                if !neighbors[p as usize].contains(&q) {
                    neighbors[p as usize].push(q);
                }
            }
        }
    }
    let mut offsets = vec![0u32];
    let mut flat = Vec::new();
    for mut nb in neighbors {
        nb.sort_unstable();
        flat.extend(nb);
        offsets.push(flat.len() as u32);
    }
    let h = flat.len();
    let k = vec![1.0f32; h];
    let rest: Vec<f32> = (0..9)
        .flat_map(|i| {
            let (f, p) = (&flat, &positions);
            (offsets[i]..offsets[i + 1])
                .map(move |e| 0.8 * (p[f[e as usize] as usize] - p[i]).length())
        })
        .collect();
    let fans = simd::Fans::new(&offsets, &flat, &triangles).expect("a grid is one fan a point");
    let rest_positions: Vec<Vec3> = positions.iter().map(|&p| p.into()).collect();
    let blocks = simd::Blocks::new(
        &offsets,
        &flat,
        &k,
        &rest,
        &rest_positions,
        None,
        Some(&fans),
    );
    assert!(blocks.has_fans());
    // Every point pulled up towards its virtual anchor too.
    let virtual_world: Vec<Vec3A> = positions.iter().map(|p| *p + Vec3A::Z).collect();
    let anchor_k = vec![2.0f32; 9];
    let ksum: Vec<f32> = (0..9)
        .map(|i| 1.0 / (2.0 + (offsets[i + 1] - offsets[i]) as f32))
        .collect();
    for simd_path in [false, true] {
        let mut here = positions.clone();
        let mut next = positions.clone();
        let mut normals = vec![Vec3::Y; 9];
        let mut s = simd::Sweep8 {
            positions: &mut here,
            virtual_world: &virtual_world,
            ksum: &ksum,
            anchor_k: &anchor_k,
            // Jacobi: every point reads the others where they were.
            next: Some(&mut next),
            gain: 1.0,
            mix: None,
            settle: None,
            floor: 0.0,
            awake: None,
            normals: Some(&mut normals),
        };
        let ran = if simd_path {
            blocks.sweep(&mut s).is_some()
        } else {
            blocks.sweep_portable(&mut s);
            true
        };
        if !ran {
            continue; // no AVX2 here
        }
        for i in 0..9 {
            assert!(next[i].distance(positions[i]) > 1e-3, "point {i} steps");
            let at = |j: u32| {
                if j as usize == i {
                    next[i]
                } else {
                    positions[j as usize]
                }
            };
            let want = triangles
                .iter()
                .filter(|t| t.contains(&(i as u32)))
                .fold(Vec3A::ZERO, |n, t| {
                    let [a, b, c] = t.map(at);
                    n + (b - a).cross(c - a)
                })
                .normalize();
            assert!(
                normals[i].distance(want.into()) < 1e-5,
                "simd {simd_path}, point {i}: {} vs {want}",
                normals[i]
            );
        }
    }
    // Two triangles meeting only at point 0: not one fan.
    let bowtie = [[0, 1, 2], [0, 3, 4]];
    let offsets = [0, 4, 6, 8, 10, 12];
    let flat = [1, 2, 3, 4, 0, 2, 0, 1, 0, 4, 0, 3];
    assert!(simd::Fans::new(&offsets, &flat, &bowtie).is_none());
    assert!(
        simd::Fans::new(&offsets, &flat, &bowtie[..1]).is_none(),
        "springs on no triangle"
    );
}

use crate::test_util::Calls;

#[test]
fn no_block_of_a_phase_reads_or_writes_what_another_of_it_writes() {
    let (_, skin) = setup();
    let table = SpringTable::new(&skin);
    let b = &table.colored.blocks;
    let phases = b.phase_count();
    // A handful a colour, not one a block.
    assert!(
        phases > 1 && phases < 4 * table.colors() as usize,
        "{phases} phases, {} colours",
        table.colors()
    );
    let n = skin.len();
    for (first, end) in b.phase_ranges() {
        let mut writer = vec![usize::MAX; n];
        for block in first..end {
            for i in b.points_of(block) {
                writer[i] = block;
            }
        }
        for block in first..end {
            for j in b.reads_of(block) {
                let w = writer[j];
                assert!(
                    w == usize::MAX || w == block,
                    "block {block} reads point {j}, written by block {w} of its phase"
                );
            }
        }
    }
}

#[test]
fn shared_sweeps_step_every_point_as_one_thread_does() {
    let (a, skin) = setup();
    // Reprojection shares runs of points: several of them.
    assert!(skin.len() > 2 * super::PLACE_CHUNK, "{} points", skin.len());
    let poses = [bent(&a), a.rest_pose(), bent(&a), bent(&a)];
    for (simd, sleep) in [(true, 1e-6), (false, 1e-6), (true, 0.0)] {
        let settings = RelaxSettings {
            simd,
            sleep,
            ..Default::default()
        };
        let mut one = SkinState::new(&skin, &a);
        let mut many = one.clone();
        let mut unrun = one.clone();
        for (frame, pose) in poses.iter().enumerate() {
            let state = AnatomyState::new(&a, pose);
            let e = &state.ellipsoids;
            let frame_of = |s: &mut SkinState, w: Option<&dyn Workers>| {
                s.reproject_with(&skin, e, w);
                let r = s.relax_with(&skin, e, &settings, w);
                s.store_local(&skin, e);
                s.refresh_normals(&skin);
                r
            };
            let r1 = frame_of(&mut one, None);
            let r3 = frame_of(
                &mut many,
                Some(&bevy::tasks::TaskPoolBuilder::new().num_threads(3).build()),
            );
            // A `Workers` that never runs the job: the caller does it all.
            let r0 = frame_of(&mut unrun, Some(&Calls(false)));
            let label = format!("simd {simd}, sleep {sleep}, frame {frame}");
            for s in [&many, &unrun] {
                assert_eq!(
                    s.scratch.virtual_world, one.scratch.virtual_world,
                    "{label}"
                );
                assert_eq!(s.positions, one.positions, "{label}");
                assert_eq!(s.normals, one.normals, "{label}");
                assert_eq!(s.sleep.settled, one.sleep.settled, "{label}");
                assert_eq!(s.residuals.len(), one.residuals.len(), "{label}");
            }
            for r in [r3, r0] {
                assert!(
                    (r - r1).abs() <= 1e-4 * r1.abs() + 1e-12,
                    "{label}: {r} vs {r1}"
                );
            }
        }
        // The first frame moved the skin: the comparison was not of
        // points that stood still.
        assert!(one.residuals[0] > 0.0);
    }
    // Calls(true) runs it on this thread alone: the same again.
    let state = AnatomyState::new(&a, &bent(&a));
    let settings = RelaxSettings::default();
    let mut one = SkinState::new(&skin, &a);
    let mut serial = one.clone();
    one.reproject(&skin, &state.ellipsoids);
    serial.reproject(&skin, &state.ellipsoids);
    one.relax(&skin, &state.ellipsoids, &settings);
    serial.relax_on(&skin, &state.ellipsoids, &settings, &Calls(true));
    assert_eq!(serial.positions, one.positions);
}
