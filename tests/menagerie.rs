//! Every animal under `assets/animals/` grows a closed skin of genus 0, as
//! smooth as the grown-skin issue asks, and moves
//! through each of its clips without NaN, staying near its virtual anchors,
//! with the relaxation converging.

use bevy::math::Vec3;
use bevy_fauna::anatomy::{Anatomy, AnatomyState, sweep_muscles};
use bevy_fauna::parts::load::AnimalParts;
use bevy_fauna::skin::topology::{Topology, dihedral_angles};
use bevy_fauna::{
    parts::convert::load_or_grow,
    skin::{RelaxSettings, SkinState, SweepOrder},
};

fn animals() -> Vec<(String, AnimalParts)> {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/animals");
    let mut out = Vec::new();
    for dir in std::fs::read_dir(root).unwrap() {
        let dir = dir.unwrap().path();
        let name = dir.file_name().unwrap().to_string_lossy().to_string();
        let spec = dir.join(format!("{name}.animal.ron"));
        if spec.exists() {
            #[cfg_attr(
                not(feature = "gltf"),
                expect(unused_mut, reason = "only `gltf` changes it")
            )]
            let mut parts = AnimalParts::load(&spec).unwrap_or_else(|e| panic!("{e}"));
            #[cfg(feature = "gltf")]
            bevy_fauna::gltf::read_fit_target(&mut parts).unwrap_or_else(|e| panic!("{e}"));
            out.push((name, parts));
        }
    }
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

#[test]
fn every_animal_moves_through_its_clips() {
    let all = animals();
    // The README's menagerie table: eight animals.
    let names: Vec<&str> = all.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "bird",
            "cat",
            "horse",
            "human",
            "husky",
            "lizard",
            "toad",
            "two_armed"
        ],
        "the shipped animals"
    );
    for (name, parts) in all {
        let anatomy = Anatomy::try_from(&parts).unwrap_or_else(|e| panic!("{e}"));
        let (drift, span) = sweep_muscles(&anatomy);
        assert!(
            drift < 1e-5 && span < 1e-5,
            "{name}: muscle sweep {drift} {span}"
        );
        let (skin, _) = load_or_grow(&anatomy, &parts)
            .unwrap_or_else(|e| panic!("{e}"))
            .unwrap_or_else(|| panic!("{name} has no skin"));
        let mut stats = bevy_fauna::skin::SkinStats::default();
        bevy_fauna::skin::diagnose(&anatomy, &skin, &mut stats);
        assert_eq!(
            stats.inside_bone_points, 0,
            "{name}: skin points inside a bone"
        );
        match &parts.fit_target {
            // Grown over the anatomy: outside all of it.
            None => assert_eq!(
                stats.inside_points, 0,
                "{name}: skin points inside the anatomy"
            ),
            // Fitted onto the model it was imported from: the grown-skin
            // issue's target for the distance from the model's vertices.
            #[cfg(feature = "gltf")]
            Some(model) => {
                let d = bevy_fauna::gltf::silhouette_error(
                    &model.positions,
                    &skin.rest_positions,
                    &skin.triangles,
                );
                assert!(d <= 0.006, "{name}: {d} of the diagonal from its model");
            }
            #[cfg(not(feature = "gltf"))]
            Some(_) => unreachable!("a fit target needs glTF"),
        }
        assert!(
            stats.max_closest_point_error < 1e-4,
            "{name}: {}",
            stats.max_closest_point_error
        );
        let topology = Topology::of(&skin.triangles);
        assert!(
            topology.is_closed_manifold(),
            "{name}: {:?}",
            (topology.boundary_edges, topology.nonmanifold_edges)
        );
        // One sphere: no limb grown into another or into the body.
        assert_eq!(
            topology.euler(skin.len(), skin.triangles.len()),
            2,
            "{name}: the skin has a handle"
        );
        // The grown-skin issue's targets: the mean angle between
        // neighbouring triangles and its 95th percentile at most 80 % of
        // the skin's as the marching cubes cut it: regrown here at the
        // same resolution with no smoothing, no adaptive density and no
        // fit onto a model (the paper's isosurface).
        let params = parts
            .skin
            .as_ref()
            .map(|s| s.value.params.clone())
            .unwrap_or_default();
        let (cut, _) = bevy_fauna::skin::grow(
            &anatomy,
            &bevy_fauna::skin::SkinParams {
                smoothing: 0,
                adaptive: false,
                ..params
            },
        )
        .unwrap_or_else(|e| panic!("{name}: {e}"));
        let before = dihedral_angles(&cut.rest_positions, &cut.triangles);
        let (mean, p95) = dihedral_angles(&skin.rest_positions, &skin.triangles);
        assert!(
            mean <= 0.8 * before.0 && p95 <= 0.8 * before.1,
            "{name}: {mean}° ({p95}°) against {before:?}"
        );
        let clips = parts.joint_clips(&anatomy).unwrap();
        assert!(!clips.is_empty(), "{name} has no clip");
        let (lo, hi) = skin.rest_positions.iter().fold(
            (Vec3::splat(f32::MAX), Vec3::splat(f32::MIN)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let diagonal = (hi - lo).length();
        let settings = RelaxSettings::default();
        // At most three clips each (the imported animals have a dozen).
        for clip in clips.iter().take(3) {
            let mut pose = anatomy.rest_pose();
            let mut state = AnatomyState::default();
            let mut sim = SkinState::new(&skin, &anatomy);
            let frames = 200;
            for f in 0..frames {
                clip.sample(f as f32 / 60.0, &mut pose);
                state.update(&anatomy, &pose);
                sim.step(&skin, &state.ellipsoids, &settings);
                assert_eq!(sim.nan_count(), 0, "{name}/{}: NaN at frame {f}", clip.name);
                let r = &sim.residuals;
                assert!(
                    r.windows(2).all(|w| w[1] <= w[0] * 1.001 + 1e-7),
                    "{name}/{}: residual rises at frame {f}: {r:?}",
                    clip.name
                );
            }
            let d = sim.max_distance_to_virtual_anchor() / diagonal;
            assert!(
                d < 0.1,
                "{name}/{}: {d} of the diagonal from a virtual anchor",
                clip.name
            );
        }
    }
}

/// The default relaxation (three over-relaxed Gauss–Seidel sweeps) ends at
/// least as close to the converged skin as five plain Jacobi iterations do
/// (mean distance over every point and frame; no point much further off),
/// on every animal in extreme poses (every joint swept through ±90°, frames
/// taken far apart so each frame starts far from its answer), and its
/// residual falls within every frame (no oscillation). So do four
/// Chebyshev-accelerated Jacobi iterations (the previous default).
#[test]
fn default_relaxation_is_at_least_as_converged_as_five_jacobi_iterations() {
    for (name, parts) in animals() {
        let anatomy = Anatomy::try_from(&parts).unwrap();
        let (skin, _) = load_or_grow(&anatomy, &parts).unwrap().unwrap();
        let clip = bevy_fauna::animation::JointClip::sweep(&anatomy, 60.0, 0.5);
        let (lo, hi) = bevy_fauna::skin::point_bounds(&skin.rest_positions);
        let diagonal = (hi - lo).length();
        let default = RelaxSettings::default();
        assert!(default.order == SweepOrder::GaussSeidel && default.iterations == 3);
        let jacobi = RelaxSettings {
            iterations: 5,
            order: SweepOrder::Jacobi,
            chebyshev: false,
            ..Default::default()
        };
        let chebyshev = RelaxSettings {
            iterations: 4,
            order: SweepOrder::Jacobi,
            chebyshev: true,
            ..Default::default()
        };
        let converged = RelaxSettings {
            iterations: 60,
            ..Default::default()
        };
        let runs = [&default, &chebyshev, &jacobi, &converged];
        let mut states: Vec<SkinState> = runs
            .iter()
            .map(|_| SkinState::new(&skin, &anatomy))
            .collect();
        let mut pose = anatomy.rest_pose();
        let mut state = AnatomyState::default();
        // (max, sum) of the distance from the converged skin.
        let mut off = [(0.0f32, 0.0f64); 3];
        let frames = 10;
        for f in 0..frames {
            clip.sample(clip.duration * (f as f32 + 0.5) / frames as f32, &mut pose);
            state.update(&anatomy, &pose);
            for (s, settings) in states.iter_mut().zip(runs) {
                s.step(&skin, &state.ellipsoids, settings);
            }
            for s in &states[..2] {
                let r = &s.residuals;
                assert!(
                    r.windows(2).all(|w| w[1] <= w[0] * 1.001 + 1e-7),
                    "{name} frame {f}: the residual rises {r:?}"
                );
            }
            for (o, s) in off.iter_mut().zip(&states) {
                for (p, q) in s.positions.iter().zip(&states[3].positions) {
                    let d = p.distance(*q) / diagonal;
                    o.0 = o.0.max(d);
                    o.1 += d as f64;
                }
            }
        }
        let [(def_max, def_sum), (cheb_max, cheb_sum), (jac_max, jac_sum)] = off;
        let figures = format!(
            "{name}: default max {def_max} sum {def_sum}, 4 Chebyshev max {cheb_max} sum \
             {cheb_sum}, 5 Jacobi max {jac_max} sum {jac_sum}"
        );
        println!("{figures}");
        assert!(def_sum <= jac_sum && def_max <= 1.25 * jac_max, "{figures}");
        assert!(
            cheb_sum <= jac_sum && cheb_max <= 1.25 * jac_max,
            "{figures}"
        );
    }
}

/// The adaptive density (on in every grown skin by default): against the
/// same skin with even cells, at most a tenth more points, the most bent
/// edges shorter against the flattest than they were, the 95th
/// percentile of the angles between neighbouring triangles lower, the
/// mean about the same, the volume the same, still closed and genus 0,
/// folded through itself nowhere even cells were not.
/// Skins fitted onto their model are not adapted (the fit sets them).
#[test]
fn adaptive_density_gathers_points_where_the_skin_bends() {
    use bevy::math::Vec3;
    // Mean length of the fifth of edges that bend most, over that of the
    // fifth that bend least (the angle between the ends' normals).
    fn bent_over_flat(skin: &bevy_fauna::skin::Skin) -> f32 {
        let p = &skin.rest_positions;
        let mut normals = vec![Vec3::ZERO; p.len()];
        for t in &skin.triangles {
            let [a, b, c] = t.map(|v| p[v as usize]);
            for &v in t {
                normals[v as usize] += (b - a).cross(c - a);
            }
        }
        let normals: Vec<Vec3> = normals.iter().map(|n| n.normalize_or_zero()).collect();
        let mut edges: Vec<(f32, f32)> = Topology::of(&skin.triangles)
            .edges
            .iter()
            .map(|&[a, b]| {
                let (a, b) = (a as usize, b as usize);
                ((normals[a] - normals[b]).length(), p[a].distance(p[b]))
            })
            .collect();
        edges.sort_by(|x, y| x.0.total_cmp(&y.0));
        let fifth = edges.len() / 5;
        let mean = |e: &[(f32, f32)]| e.iter().map(|x| x.1).sum::<f32>() / e.len() as f32;
        mean(&edges[edges.len() - fifth..]) / mean(&edges[..fifth])
    }
    let mut adapted = 0;
    for (name, parts) in animals() {
        if parts.fit_target.is_some() {
            continue;
        }
        let anatomy = Anatomy::try_from(&parts).unwrap();
        let (skin, _) = load_or_grow(&anatomy, &parts).unwrap().unwrap();
        let mut even_parts = parts.clone();
        let file = even_parts.skin.as_mut().expect("a skin file");
        assert!(file.value.params.adaptive, "{name}: adaptive by default");
        file.value.params.adaptive = false;
        let (even, _) = load_or_grow(&anatomy, &even_parts).unwrap().unwrap();
        let count = skin.len() as f32 / even.len() as f32;
        assert!((1.0..=1.1).contains(&count), "{name}: {count}× the points");
        let (r0, r1) = (bent_over_flat(&even), bent_over_flat(&skin));
        assert!(
            r1 < 0.85 * r0,
            "{name}: bent / flat edge length {r0} → {r1}"
        );
        let (m0, p0) = dihedral_angles(&even.rest_positions, &even.triangles);
        let (m1, p1) = dihedral_angles(&skin.rest_positions, &skin.triangles);
        assert!(
            p1 < p0 && m1 < 1.1 * m0,
            "{name}: {m0}° ({p0}°) → {m1}° ({p1}°)"
        );
        let v = skin.enclosed_volume(&skin.rest_positions)
            / even.enclosed_volume(&even.rest_positions)
            - 1.0;
        assert!(v.abs() < 0.01, "{name}: volume off by {v}");
        let t = Topology::of(&skin.triangles);
        assert!(t.is_closed_manifold(), "{name}");
        assert_eq!(t.euler(skin.len(), skin.triangles.len()), 2, "{name}");
        // No fold through itself that even cells did not have.
        use bevy_fauna::skin::intersect::self_intersections;
        let crossings =
            |s: &bevy_fauna::skin::Skin| self_intersections(&s.rest_positions, &s.triangles);
        assert!(
            crossings(&skin) <= crossings(&even),
            "{name}: folds at rest"
        );
        adapted += 1;
    }
    assert_eq!(adapted, 6, "the grown skins");
}
