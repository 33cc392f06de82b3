use super::*;
use crate::anatomy::{Anatomy, AnatomyState};
use crate::skin::{RelaxSettings, SkinState};
use bevy::math::Quat;

/// The propagator against a fine Runge–Kutta integration of the same
/// equation, under-, critically and over-damped, and composed over two
/// steps it is one step of their sum.
#[test]
fn the_propagator_is_the_exact_solution() {
    for zeta in [0.0f32, 0.3, 1.0, 2.5] {
        let (w, t) = (20.0f64, 0.07f64);
        let (mut e, mut v) = (1.0f64, 0.5f64);
        let n = 20_000;
        let h = t / n as f64;
        let f = |e: f64, v: f64| (v, -w * w * e - 2.0 * zeta as f64 * w * v);
        for _ in 0..n {
            let k1 = f(e, v);
            let k2 = f(e + 0.5 * h * k1.0, v + 0.5 * h * k1.1);
            let k3 = f(e + 0.5 * h * k2.0, v + 0.5 * h * k2.1);
            let k4 = f(e + h * k3.0, v + h * k3.1);
            e += h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0);
            v += h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1);
        }
        let [a, b, c, d] = propagator(w as f32, zeta, t as f32);
        let (pe, pv) = (a + 0.5 * b, c + 0.5 * d);
        assert!((pe as f64 - e).abs() < 1e-4, "ζ {zeta}: e {pe} vs {e}");
        assert!((pv as f64 - v).abs() < 1e-3 * w, "ζ {zeta}: ė {pv} vs {v}");
        let [a1, b1, c1, d1] = propagator(w as f32, zeta, 0.03);
        let [a2, b2, c2, d2] = propagator(w as f32, zeta, 0.04);
        // [a b; c d] of 0.07 = (0.04) · (0.03).
        let composed = [
            a2 * a1 + b2 * c1,
            a2 * b1 + b2 * d1,
            c2 * a1 + d2 * c1,
            c2 * b1 + d2 * d1,
        ];
        for (x, y) in composed.iter().zip([a, b, c, d]) {
            assert!(
                (x - y).abs() < 1e-4 * (1.0 + y.abs()),
                "ζ {zeta}: {x} vs {y}"
            );
        }
    }
}

fn setup() -> (Anatomy, Skin) {
    crate::test_util::two_armed_skin()
}

fn diagonal(skin: &Skin) -> f32 {
    crate::test_util::diagonal(&skin.rest_positions)
}

/// Both arms swing hard for a second, then stop dead.
fn swing(a: &Anatomy, t: f32) -> crate::anatomy::Pose {
    let mut pose = a.rest_pose();
    let s = if t < 1.0 {
        (std::f32::consts::TAU * 1.5 * t).sin()
    } else {
        0.0
    };
    pose.set(
        a.tree.find("l_lower_arm").unwrap(),
        Quat::from_rotation_x(1.2 * s),
    );
    pose.set(
        a.tree.find("r_upper_arm").unwrap(),
        Quat::from_rotation_y(-0.8 * s),
    );
    pose
}

/// Runs the swing at `fps` for `seconds`, the skin's points heavy (mass 4)
/// so they jiggle; returns the displayed skin at every sixth of a second
/// and the jiggle's energy after every frame.
fn run(a: &Anatomy, skin: &Skin, fps: u32, seconds: f32) -> (Vec<Vec<Vec3>>, Vec<f32>) {
    let mut skin = skin.clone();
    let all: Vec<u32> = (0..skin.len() as u32).collect();
    skin.set_jiggle(&all, Some(4.0), None);
    let mut s = SkinState::new(&skin, a);
    let mut j = JiggleState::new(&skin);
    let settings = RelaxSettings {
        iterations: 12,
        sleep: 0.0,
        ..Default::default()
    };
    let (mut out, mut energy) = (Vec::new(), Vec::new());
    let frames = (seconds * fps as f32).round() as u32;
    for f in 0..=frames {
        let t = f as f32 / fps as f32;
        let state = AnatomyState::new(a, &swing(a, t));
        s.step(&skin, &state.ellipsoids, &settings);
        j.step(&skin, &mut s.positions, 1.0 / fps as f32);
        energy.push(j.energy());
        if (f * 6) % fps == 0 {
            out.push(s.positions.clone());
        }
    }
    (out, energy)
}

/// The same swing at 30, 60 and 144 frames a second: the displayed skin at
/// every sixth of a second agrees within 1 % of the bounding-box diagonal,
/// while the jiggle itself is several times larger than that disagreement.
#[test]
fn the_motion_is_the_same_at_30_60_and_144_frames_a_second() {
    let (a, skin) = setup();
    let diag = diagonal(&skin);
    let (slow, _) = run(&a, &skin, 30, 1.5);
    let (mid, _) = run(&a, &skin, 60, 1.5);
    let (fast, _) = run(&a, &skin, 144, 1.5);
    assert_eq!(slow.len(), mid.len());
    assert_eq!(slow.len(), fast.len());
    // How far the jiggle moves the skin from the quasi-static one.
    let (plain, _) = {
        let mut s = SkinState::new(&skin, &a);
        let settings = RelaxSettings {
            iterations: 12,
            sleep: 0.0,
            ..Default::default()
        };
        let mut out = Vec::new();
        for f in 0..=(1.5 * 144.0) as u32 {
            let state = AnatomyState::new(&a, &swing(&a, f as f32 / 144.0));
            s.step(&skin, &state.ellipsoids, &settings);
            if (f * 6) % 144 == 0 {
                out.push(s.positions.clone());
            }
        }
        (out, ())
    };
    let gap = |x: &[Vec<Vec3>], y: &[Vec<Vec3>]| {
        x.iter()
            .zip(y)
            .flat_map(|(p, q)| p.iter().zip(q).map(|(a, b)| (*a - *b).length()))
            .fold(0.0f32, f32::max)
    };
    let jiggle = gap(&fast, &plain);
    let (d30, d60) = (gap(&slow, &fast), gap(&mid, &fast));
    assert!(
        d30 < 0.01 * diag && d60 < 0.01 * diag,
        "30 fps {d30}, 60 fps {d60} from 144 fps; diagonal {diag}"
    );
    assert!(jiggle > 3.0 * d30, "jiggle {jiggle} against {d30}");
}

/// After the body stops, the oscillators' energy never grows and is all
/// but gone within a second, for every `k` at the default damping (also
/// the stiffest and the softest: no blow-up, no NaN).
#[test]
fn energy_decays_once_the_body_stops_for_every_k() {
    let (a, skin) = setup();
    for k in [0.0f32, 0.05, 1.0, 40.0, 1e4] {
        let mut skin = skin.clone();
        skin.set_anchor_stiffness_all(k);
        let (_, energy) = run(&a, &skin, 60, 2.5);
        assert!(energy.iter().all(|e| e.is_finite()), "k {k}");
        // Frames after the stop (t = 1 s) and a frame to take it in.
        let after = &energy[62..];
        let peak = energy.iter().copied().fold(0.0f32, f32::max);
        assert!(peak > 0.0, "k {k}: it jiggled");
        // (The relaxed skin itself still settles by a hair after the stop,
        // hence the allowance of a millionth of the peak.)
        for w in after.windows(2) {
            assert!(w[1] <= w[0] + 1e-6 * peak, "k {k}: {} → {}", w[0], w[1]);
        }
        let last = *energy.last().unwrap();
        assert!(last < 0.01 * peak, "k {k}: {last} of {peak} left");
    }
}

/// A first frame only records the relaxed skin; a jump is not a swing.
#[test]
fn the_first_frame_shows_the_relaxed_skin() {
    let (_, skin) = setup();
    let mut j = JiggleState::new(&skin);
    let mut p = skin.rest_positions.clone();
    j.step(&skin, &mut p, 1.0 / 60.0);
    assert!(p == skin.rest_positions);
    // A sudden jump of the whole skin by 1 m (a teleport) is not jiggled.
    let mut q: Vec<Vec3> = skin.rest_positions.iter().map(|p| *p + Vec3::X).collect();
    let expected = q.clone();
    j.step(&skin, &mut q, 1.0 / 60.0);
    assert!(q == expected, "a jump is not jiggled");
    // After a reset (an animal no camera saw), the next frame is a first.
    let mut r: Vec<Vec3> = q.iter().map(|p| *p + Vec3::Y * 0.1).collect();
    let expected = r.clone();
    j.reset();
    j.step(&skin, &mut r, 1.0 / 60.0);
    assert!(r == expected, "no kick after a reset");
    assert_eq!(j.max_offset(), 0.0);
}
