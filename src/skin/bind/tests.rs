use super::*;
use crate::anatomy::{Pose, SegmentId};
use crate::skin::blend::BlendSkinning;
use crate::skin::grow::topology::Topology;
use crate::skin::{RelaxSettings, SkinState};
use crate::test_util::two_armed;
use bevy::math::Quat;

/// A cube as files give it: 24 vertices (each face its own four, split
/// for normals), 12 triangles, wound outward.
fn split_cube() -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    for axis in 0..3 {
        for sign in [-1.0f32, 1.0] {
            let n = Vec3::from_array(std::array::from_fn(|k| if k == axis { sign } else { 0.0 }));
            let u = Vec3::from_array(std::array::from_fn(|k| {
                if k == (axis + 1) % 3 { 1.0 } else { 0.0 }
            }));
            let v = n.cross(u);
            let base = positions.len() as u32;
            for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                positions.push((n + u * a + v * b) * 0.5);
            }
            triangles.push([base, base + 1, base + 2]);
            triangles.push([base, base + 2, base + 3]);
        }
    }
    (positions, triangles)
}

#[test]
fn welding_closes_split_seams() {
    let (positions, triangles) = split_cube();
    assert!(
        !Topology::of(&triangles).is_closed_manifold(),
        "split: open"
    );
    let (points, map) = weld(&positions, 1e-6);
    assert_eq!(points.len(), 8);
    assert_eq!(map.len(), 24);
    let welded: Vec<[u32; 3]> = triangles
        .iter()
        .map(|t| t.map(|v| map[v as usize]))
        .collect();
    let t = Topology::of(&welded);
    assert!(t.is_closed_manifold(), "{t:?}");
    assert_eq!(t.euler(points.len(), welded.len()), 2);
    // Each split vertex maps to a point at its own position.
    for (v, &p) in map.iter().enumerate() {
        assert_eq!(points[p as usize], positions[v]);
    }
    // Points farther apart than the tolerance stay apart.
    let (points, _) = weld(&[Vec3::ZERO, Vec3::X * 1e-3], 1e-6);
    assert_eq!(points.len(), 2);
}

/// A closed tube around the two-armed structure's left arm (shoulder to
/// wrist, capped), with LBS weights blending the upper and lower arm over
/// 20 % of the upper arm's length either side of the elbow.
fn arm_tube(a: &Anatomy) -> (BindMesh, SegmentId, SegmentId) {
    let upper = a.tree.find("l_upper_arm").unwrap();
    let lower = a.tree.find("l_lower_arm").unwrap();
    let shoulder = Vec3::from(a.tree.get(upper).rest_world.translation);
    let elbow = Vec3::from(a.tree.get(lower).rest_world.translation);
    let l = a.tree.get(lower);
    let wrist = Vec3::from(l.rest_world.transform_point(Vec3::Z * l.length));
    let state = AnatomyState::new(a, &a.rest_pose());
    let tags = a.ellipsoid_tags();
    // Radius: clear of every arm ellipsoid.
    let axis = (wrist - shoulder).normalize();
    let radius = tags
        .iter()
        .zip(&state.ellipsoids)
        .filter(|(t, _)| t.segment == upper || t.segment == lower)
        .map(|(_, e)| {
            let c = Vec3::from(e.to_world.translation) - shoulder;
            (c - axis * c.dot(axis)).length() + e.axes.max_element()
        })
        .fold(0.0f32, f32::max)
        * 1.05;
    let side = axis.any_orthonormal_vector();
    let up = axis.cross(side);
    let (rings, around) = (48usize, 24usize);
    let (l1, total) = ((elbow - shoulder).length(), (wrist - shoulder).length());
    let blend = 0.2 * l1;
    let mut mesh = BindMesh::default();
    let weight = |s: f32| {
        let t = ((s - (l1 - blend)) / (2.0 * blend)).clamp(0.0, 1.0);
        let w = t * t * (3.0 - 2.0 * t);
        [(upper.0, 1.0 - w), (lower.0, w), (0, 0.0), (0, 0.0)]
    };
    for r in 0..=rings {
        let s = total * r as f32 / rings as f32;
        for k in 0..around {
            let phi = std::f32::consts::TAU * k as f32 / around as f32;
            mesh.positions
                .push(shoulder + axis * s + (side * phi.cos() + up * phi.sin()) * radius);
            mesh.weights.push(weight(s));
        }
    }
    let ring = |r: usize, k: usize| (r * around + k % around) as u32;
    for r in 0..rings {
        for k in 0..around {
            let (a0, a1, b0, b1) = (
                ring(r, k),
                ring(r, k + 1),
                ring(r + 1, k),
                ring(r + 1, k + 1),
            );
            mesh.triangles.push([a0, a1, b1]);
            mesh.triangles.push([a0, b1, b0]);
        }
    }
    for (r, s) in [(0, 0.0), (rings, total)] {
        let c = mesh.positions.len() as u32;
        mesh.positions.push(shoulder + axis * s);
        mesh.weights.push(weight(s));
        for k in 0..around {
            let (a0, a1) = (ring(r, k), ring(r, k + 1));
            mesh.triangles
                .push(if r == 0 { [c, a1, a0] } else { [c, a0, a1] });
        }
    }
    (mesh, upper, lower)
}

#[test]
fn anchoring_follows_the_skin_weights() {
    let a = two_armed();
    let (mesh, upper, lower) = arm_tube(&a);
    let bound = bind(&a, &mesh, 1.0, 1.0).unwrap();
    let tags = a.ellipsoid_tags();
    let segments_of = |e: u32| {
        let t = tags[e as usize];
        let mut s = vec![t.segment];
        if matches!(t.tissue, Tissue::Muscle | Tissue::Tendon) {
            s.push(a.muscles[t.component as usize].insertion_segment);
        }
        s
    };
    for (p, w) in bound.point_weights.iter().enumerate() {
        let owners = segments_of(bound.skin.ellipsoid[p]);
        let strongest = w.iter().map(|(_, x)| *x).fold(0.0f32, f32::max);
        let dominant: Vec<SegmentId> = w
            .iter()
            .filter(|(_, x)| *x > 0.0 && *x >= strongest * (1.0 - 1e-6))
            .map(|(s, _)| SegmentId(*s))
            .collect();
        assert!(
            owners.iter().any(|o| dominant.contains(o)),
            "point {p} anchored to {owners:?}, weighted most to {dominant:?}"
        );
    }
    // The same mesh weighted to the body alone anchors to the body's
    // ellipsoids, although the arm's are nearer.
    let body = a.tree.root();
    let mut on_body = mesh.clone();
    on_body.weights = vec![[(body.0, 1.0), (0, 0.0), (0, 0.0), (0, 0.0)]; mesh.positions.len()];
    let b = bind(&a, &on_body, 1.0, 1.0).unwrap();
    assert!(
        b.skin
            .ellipsoid
            .iter()
            .all(|&e| segments_of(e).contains(&body))
    );
    assert!(
        bound
            .skin
            .ellipsoid
            .iter()
            .any(|&e| !segments_of(e).contains(&body))
    );
    let _ = (upper, lower);
}

#[test]
fn bad_meshes_are_errors() {
    let a = two_armed();
    let (mesh, _, _) = arm_tube(&a);
    let mut m = mesh.clone();
    m.triangles.clear();
    assert_eq!(bind(&a, &m, 1.0, 1.0).unwrap_err(), BindError::NoTriangles);
    let mut m = mesh.clone();
    m.triangles[3][1] = 1_000_000;
    assert!(matches!(
        bind(&a, &m, 1.0, 1.0),
        Err(BindError::BadIndex(3, 1_000_000, _))
    ));
    let mut m = mesh.clone();
    m.positions[5].x = f32::NAN;
    assert_eq!(bind(&a, &m, 1.0, 1.0).unwrap_err(), BindError::NotFinite(5));
    let mut m = mesh;
    m.weights.pop();
    assert!(matches!(
        bind(&a, &m, 1.0, 1.0),
        Err(BindError::WeightCount(_, _))
    ));
}

/// The elbow bent to 120° in 60 frames: linear-blend skinning of the tube
/// loses volume at the joint; the same tube bound as a skin loses less, and
/// follows the arm (its points stay near LBS's on average).
#[test]
fn a_bent_elbow_keeps_more_volume_than_linear_blend_skinning() {
    let a = two_armed();
    let (mesh, _, lower) = arm_tube(&a);
    let bound = bind(&a, &mesh, 1.0, 1.0).unwrap();
    let skin = &bound.skin;
    assert!(Topology::of(&skin.triangles).is_closed_manifold());
    let rest_volume = skin.enclosed_volume(&skin.rest_positions);
    assert!(rest_volume > 0.0);
    let mut lbs = BlendSkinning::new(&a, &skin.rest_positions, &bound.point_weights);
    let mut sim = SkinState::new(skin, &a);
    let mut state = AnatomyState::default();
    let mut pose: Pose = a.rest_pose();
    let mut lbs_points = Vec::new();
    let (mut lbs_min, mut fauna_min) = (f32::INFINITY, f32::INFINITY);
    let (lo, hi) = crate::skin::point_bounds(&skin.rest_positions);
    let diagonal = (hi - lo).length();
    let mut deviation = 0.0f32;
    let settings = RelaxSettings::default();
    for f in 0..=60 {
        let angle = (120.0f32 * f as f32 / 60.0).to_radians();
        pose.set(lower, Quat::from_rotation_x(angle));
        state.update(&a, &pose);
        sim.step(skin, &state.ellipsoids, &settings);
        lbs.pose(&state.frames, &mut lbs_points);
        assert_eq!(sim.nan_count(), 0);
        lbs_min = lbs_min.min(skin.enclosed_volume(&lbs_points) / rest_volume);
        fauna_min = fauna_min.min(skin.enclosed_volume(&sim.positions) / rest_volume);
        let mean = sim
            .positions
            .iter()
            .zip(&lbs_points)
            .map(|(p, q)| p.distance(*q))
            .sum::<f32>()
            / skin.len() as f32;
        deviation = deviation.max(mean / diagonal);
    }
    eprintln!("volume min: LBS {lbs_min:.4}, fauna {fauna_min:.4}; mean deviation {deviation:.4}");
    assert!(lbs_min < 0.99, "LBS collapses at the bent elbow: {lbs_min}");
    assert!(fauna_min > lbs_min, "fauna {fauna_min} vs LBS {lbs_min}");
    assert!(deviation < 0.05, "follows the arm: {deviation}");
}

/// A part with no skin weight (an "eye": a small tetrahedron off the
/// lower arm, marked rigid) rides on a bone of its segment with no springs:
/// bent and relaxed, its points keep their distances exactly and sit on
/// their virtual anchors; the tube around it still relaxes.
#[test]
fn rigid_parts_move_as_one_body_with_their_segment() {
    let a = two_armed();
    let (mut mesh, _, lower) = arm_tube(&a);
    let n = mesh.positions.len();
    mesh.rigid = vec![false; n];
    let l = a.tree.get(lower);
    let c = Vec3::from(l.rest_world.transform_point(Vec3::Z * l.length * 0.5)) + Vec3::Y * 0.4;
    for v in [Vec3::X, Vec3::Y, Vec3::Z, -Vec3::ONE] {
        mesh.positions.push(c + v * 0.02);
        mesh.weights
            .push([(lower.0, 1.0), (0, 0.0), (0, 0.0), (0, 0.0)]);
        mesh.rigid.push(true);
    }
    let e = n as u32;
    mesh.triangles.extend([
        [e, e + 2, e + 1],
        [e, e + 1, e + 3],
        [e + 1, e + 2, e + 3],
        [e + 2, e, e + 3],
    ]);
    let bound = bind(&a, &mesh, 1.0, 1.0).unwrap();
    let skin = &bound.skin;
    let eye: Vec<usize> = (n..n + 4).map(|v| bound.vertex_point[v] as usize).collect();
    let tags = a.ellipsoid_tags();
    for &p in &eye {
        let t = &tags[skin.ellipsoid[p] as usize];
        assert_eq!(t.segment, lower, "on its own segment");
        assert!(
            matches!(t.tissue, Tissue::Bone | Tissue::Stuffing),
            "{:?}",
            t.tissue
        );
        assert!(
            skin.adjacency
                .range(p)
                .all(|h| skin.edge_stiffness[h] == 0.0)
        );
    }
    let mut pose = a.rest_pose();
    pose.set(lower, Quat::from_rotation_x(1.3));
    let state = AnatomyState::new(&a, &pose);
    let mut sim = SkinState::new(skin, &a);
    for _ in 0..3 {
        sim.step(skin, &state.ellipsoids, &RelaxSettings::default());
    }
    let virtual_anchors = sim.virtual_anchors_world();
    for (i, &p) in eye.iter().enumerate() {
        assert!(sim.positions[p].distance(virtual_anchors[p].into()) < 1e-6);
        for &q in &eye[i + 1..] {
            let rest = skin.rest_positions[p].distance(skin.rest_positions[q]);
            let now = sim.positions[p].distance(sim.positions[q]);
            assert!((rest - now).abs() < 1e-5, "{rest} vs {now}");
        }
    }
    assert!(
        sim.positions[eye[0]].distance(skin.rest_positions[eye[0]]) > 0.05,
        "the eye moved with the forearm"
    );
    // The tube's points relaxed: some are off their virtual anchors.
    assert!((0..n).any(|v| {
        let p = bound.vertex_point[v] as usize;
        sim.positions[p].distance(virtual_anchors[p].into()) > 1e-4
    }));
}

/// One level of Loop subdivision of the split cube: a point per old point
/// and per edge, four triangles for one, still closed and genus 0; drawn
/// vertices keep their face's own UVs (a midpoint per drawn edge), and
/// split vertices of one point stay one point; weights still sum to one;
/// the smooth surface lies inside the cube (Loop's stencils are convex).
#[test]
fn loop_subdivision_keeps_seams_closed_and_carries_uvs() {
    use super::subdivide::Surface;
    let (positions, triangles) = split_cube();
    let (points, vertex_point) = weld(&positions, 1e-6);
    let uvs: Vec<[f32; 2]> = (0..24)
        .map(|v| [(v % 4) as f32 / 3.0, (v / 4) as f32 / 5.0])
        .collect();
    let surface = Surface {
        weights: (0..points.len())
            .map(|p| {
                [
                    (0, 0.25 * (p % 4) as f32),
                    (1, 1.0 - 0.25 * (p % 4) as f32),
                    (0, 0.0),
                    (0, 0.0),
                ]
            })
            .collect(),
        rigid: vec![false; points.len()],
        points,
        vertex_point,
        uvs: uvs.clone(),
        colors: Vec::new(),
        triangles: triangles.clone(),
    };
    let fine = surface.subdivide();
    assert_eq!(fine.points.len(), 8 + 18);
    assert_eq!(fine.triangles.len(), 48);
    // 24 own vertices and a midpoint per drawn edge (5 per face).
    assert_eq!(fine.vertex_point.len(), 24 + 30);
    assert_eq!(fine.uvs.len(), fine.vertex_point.len());
    assert_eq!(
        &fine.uvs[..24],
        &uvs[..],
        "old drawn vertices keep their UVs"
    );
    let welded: Vec<[u32; 3]> = fine
        .triangles
        .iter()
        .map(|t| t.map(|v| fine.vertex_point[v as usize]))
        .collect();
    let t = Topology::of(&welded);
    assert!(t.is_closed_manifold(), "{t:?}");
    assert_eq!(t.euler(fine.points.len(), welded.len()), 2);
    for w in &fine.weights {
        let sum: f32 = w.iter().map(|(_, x)| x).sum();
        assert!((sum - 1.0).abs() < 1e-5, "{w:?}");
    }
    for p in &fine.points {
        assert!(p.abs().max_element() <= 0.5 + 1e-6, "{p}");
    }
    // Corners are pulled in, edge points too: smoother than the cube.
    assert!(fine.points[0].length() < Vec3::splat(0.5).length() - 0.05);
    // Bound with two levels: the seams still close while it moves.
    let a = two_armed();
    let root = a.tree.root().0;
    let c = Vec3::from(a.tree.get(a.tree.root()).rest_world.translation);
    let mesh = BindMesh {
        positions: positions.iter().map(|p| c + *p * 0.8).collect(),
        triangles,
        weights: vec![[(root, 1.0), (0, 0.0), (0, 0.0), (0, 0.0)]; 24],
        uvs,
        subdivision: 2,
        ..Default::default()
    };
    let bound = bind(&a, &mesh, 1.0, 1.0).unwrap();
    assert_eq!(bound.skin.len(), 8 + 18 + 48 * 3 / 2);
    assert_eq!(bound.uvs.len(), bound.vertex_point.len());
    assert!(Topology::of(&bound.skin.triangles).is_closed_manifold());
}

/// Follow terms: a point owned by one segment has none; a shared one's
/// sum to zero (an offset, not a motion of its own), and the share falls
/// smoothly from 1 (shared) to 0 (owned).
#[test]
fn follow_terms_are_offsets_for_shared_points_only() {
    use super::{FOLLOW_ABOVE, FOLLOW_BELOW, follow_share};
    assert_eq!(follow_share(1.0), 0.0);
    assert_eq!(follow_share(FOLLOW_ABOVE), 0.0);
    assert_eq!(follow_share(FOLLOW_BELOW), 1.0);
    assert_eq!(follow_share(0.3), 1.0);
    let mut last = 1.0;
    for i in 0..=20 {
        let s = FOLLOW_BELOW + (FOLLOW_ABOVE - FOLLOW_BELOW) * i as f32 / 20.0;
        let f = follow_share(s);
        assert!(f <= last && (0.0..=1.0).contains(&f));
        last = f;
    }
    let a = two_armed();
    let (mesh, _, _) = arm_tube(&a);
    let b = bind(&a, &mesh, 1.0, 1.0).unwrap();
    let skin = &b.skin;
    assert_eq!(skin.follow_first.len(), skin.len() + 1);
    let mut shared = 0;
    for (p, w) in b.point_weights.iter().enumerate() {
        let terms = &skin.follow[skin.follow_first[p] as usize..skin.follow_first[p + 1] as usize];
        let strongest = w.iter().map(|x| x.1).fold(0.0f32, f32::max);
        let sum: f32 = terms.iter().map(|t| t.1).sum();
        assert!(sum.abs() < 1e-5, "point {p}: {terms:?}");
        if strongest >= FOLLOW_ABOVE {
            assert!(
                terms.is_empty(),
                "point {p} owned by one segment: {terms:?}"
            );
        } else if !terms.is_empty() {
            shared += 1;
        }
    }
    assert!(shared > 0, "the tube's elbow points share two segments");
}

/// The tissue floor on the bound tube, its elbow bent 115°: every held
/// point ends at least its floor from each of its bones
/// (measured from the anatomy's segment frames, not the ellipsoids the
/// floor reads), and the inner side of the bend holds better than without
/// the floor and than both blends (the joint measure of `fauna compare`).
/// A grown skin holds nothing.
#[test]
fn the_tissue_floor_keeps_the_bent_elbow_off_its_bones() {
    use crate::animation::JointClip;
    use crate::skin::compare::{CompareRun, compare};
    use crate::skin::motion::floor::TissueFloor;
    let a = two_armed();
    let (mesh, _, lower) = arm_tube(&a);
    let bound = bind(&a, &mesh, 1.0, 1.0).unwrap();
    let skin = &bound.skin;
    let floor = TissueFloor::new(skin, &a);
    assert!(
        floor.len() > skin.len() / 2,
        "{} of {}",
        floor.len(),
        skin.len()
    );
    let mut sim = SkinState::new(skin, &a);
    let mut state = AnatomyState::default();
    let mut pose: Pose = a.rest_pose();
    let settings = RelaxSettings {
        tissue_floor: true,
        ..Default::default()
    };
    let mut floored = 0;
    for f in 0..=60 {
        pose.set(
            lower,
            Quat::from_rotation_x((2.0f32 * f as f32 / 60.0).min(2.1)),
        );
        state.update(&a, &pose);
        sim.step(skin, &state.ellipsoids, &settings);
        floored = floored.max(sim.floored_count());
    }
    assert!(floored > 0, "the bend pushes some points out");
    let bone = |s: u32| {
        let seg = a.tree.get(crate::anatomy::SegmentId(s));
        let f = state.frames[s as usize];
        (
            Vec3::from(f.translation),
            Vec3::from(f.transform_point(Vec3::Z * seg.length)),
        )
    };
    let to_bone = |p: Vec3, (x, y): (Vec3, Vec3)| {
        let t = ((p - x).dot(y - x) / (y - x).length_squared()).clamp(0.0, 1.0);
        p.distance(x + (y - x) * t)
    };
    let mut checked = 0;
    for i in 0..skin.len() as u32 {
        let Some(bones) = floor.of(i) else {
            continue;
        };
        let p = sim.positions[i as usize];
        for &(s, rest) in bones {
            let d = to_bone(p, bone(s));
            // To 1 % (a crease between two floors converges by pushes).
            assert!(
                d >= rest * 0.99,
                "point {i}: {d} from bone {s}, floor {rest}; its floors {bones:?}, at {p}, bone {:?}",
                bone(s)
            );
            checked += 1;
        }
    }
    assert!(checked > 0);
    let weights = BlendSkinning::new(&a, &skin.rest_positions, &bound.point_weights);
    let clip = JointClip::bend(lower, 120.0);
    let run = |tissue_floor| {
        let settings = RelaxSettings {
            tissue_floor,
            ..Default::default()
        };
        compare(
            &a,
            skin,
            &weights,
            &CompareRun {
                clip: &clip,
                frames: 90,
                fps: 60.0,
                settings: &settings,
                joint: Some(lower),
                authored: None,
            },
        )
        .joints[0]
            .clone()
    };
    let (on, off) = (run(true), run(false));
    eprintln!("floor on {on:?}\nfloor off {off:?}");
    let (k, k_off) = (on.collapse_p5, off.collapse_p5);
    assert!(k.fauna > k_off.fauna + 0.05, "{k:?} vs {k_off:?}");
    assert!(k.fauna > k.dqs && k.fauna > k.lbs, "{k:?}");
    // A grown skin's tissue fills it: no floor.
    let params = crate::skin::SkinParams {
        resolution: 30,
        ..Default::default()
    };
    let (grown, _) = crate::skin::grow(&a, &params).unwrap();
    assert!(TissueFloor::new(&grown, &a).is_empty());
}
