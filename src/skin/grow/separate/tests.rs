use super::*;
use crate::anatomy::Tissue;
use crate::skin::grow::grid::Grid;
use crate::skin::{SkinParams, grow};
use crate::test_util::Rng;
use bevy::math::Vec3;

/// The human stands with its hands against its thighs and its feet
/// together: the paper's filter grows both into handles (genus 2); cut,
/// the skin is one sphere-like surface with nearly the same volume, the
/// cuts between the two legs and between a hand (or forearm) and a thigh.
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
    assert!(
        pairs
            .iter()
            .any(|p| p[0].starts_with("l_") && p[1].starts_with("r_")
                || p[0].starts_with("r_") && p[1].starts_with("l_")),
        "{pairs:?}"
    );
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

/// With a `separation` of 1 a parent and its child are far too (their
/// junctions are contacts, grown last): the human still comes out one
/// sphere with every limb, its volume and vertices within 5 % of the
/// default's.
#[test]
fn a_separation_of_one_takes_no_limb_off() {
    let (a, params) = crate::test_util::animal("human");
    let (two, _) = grow(&a, &params).unwrap();
    let (one, stats) = grow(
        &a,
        &SkinParams {
            separation: 1,
            ..params
        },
    )
    .unwrap();
    assert_eq!(stats.topology.euler(one.len(), one.triangles.len()), 2);
    assert!(stats.topology.is_closed_manifold());
    let (v1, v2) = (
        one.enclosed_volume(&one.rest_positions),
        two.enclosed_volume(&two.rest_positions),
    );
    assert!(v1 > 0.95 * v2, "volume {v2} → {v1}");
    assert!(
        one.len() as f32 > 0.95 * two.len() as f32,
        "{} {}",
        one.len(),
        two.len()
    );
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

/// A grid of `dims` with the samples of `inside` at 1 and the rest at 0.
fn binary(dims: UVec3, inside: &[bool]) -> Grid {
    let mut grid = Grid::zeros(dims, Vec3::ZERO, 1.0);
    for (v, &i) in grid.values.iter_mut().zip(inside) {
        *v = if i { 1.0 } else { 0.0 };
    }
    grid
}

/// The digital topology [`simple`] assumes is the surface's own: inside
/// samples join only through a shared cube edge (6-connected), air through
/// an edge or a face diagonal, never a cube's body diagonal (18-connected).
#[test]
fn the_surface_joins_inside_by_edges_and_air_by_face_diagonals() {
    let dims = UVec3::splat(6);
    let n = 216;
    let pieces = |inside: &[bool]| Shape::of(&extract(&binary(dims, inside), 0.5)).pieces;
    let at = |x: u32, y: u32, z: u32| (x + 6 * (y + 6 * z)) as usize;
    let mut two = vec![false; n];
    two[at(2, 2, 2)] = true;
    two[at(3, 2, 2)] = true;
    assert_eq!(pieces(&two), 1, "sharing a cube edge");
    two[at(3, 2, 2)] = false;
    two[at(3, 3, 2)] = true;
    assert_eq!(pieces(&two), 2, "diagonal on a face");
    // Two air samples in a block of inside: the outer surface and one
    // cavity if the air joins, two cavities if not.
    let mut block: Vec<bool> = (0..n)
        .map(|i| {
            let (x, y, z) = (i % 6, (i / 6) % 6, i / 36);
            (1..5).contains(&x) && (1..5).contains(&y) && (1..5).contains(&z)
        })
        .collect();
    block[at(2, 2, 2)] = false;
    block[at(3, 3, 2)] = false;
    assert_eq!(pieces(&block), 2, "air diagonal on a face");
    block[at(3, 3, 2)] = true;
    block[at(3, 3, 3)] = false;
    assert_eq!(pieces(&block), 3, "air diagonal across a cube");
}

/// The pieces of `inside` (6-connected), the surface's pieces and its Euler
/// characteristic: unchanged by a sample exactly when the topology is.
fn topology_of(dims: UVec3, inside: &[bool]) -> (usize, usize, i64) {
    let mesh = extract(&binary(dims, inside), 0.5);
    let shape = Shape::of(&mesh);
    let (nx, ny) = (dims.x as usize, dims.y as usize);
    let mut seen = vec![false; inside.len()];
    let mut count = 0;
    for s in 0..inside.len() {
        if !inside[s] || seen[s] {
            continue;
        }
        count += 1;
        let mut stack = vec![s];
        seen[s] = true;
        while let Some(i) = stack.pop() {
            let (x, y, z) = (i % nx, (i / nx) % ny, i / (nx * ny));
            let mut next = Vec::new();
            if x > 0 {
                next.push(i - 1);
            }
            if x + 1 < nx {
                next.push(i + 1);
            }
            if y > 0 {
                next.push(i - nx);
            }
            if y + 1 < ny {
                next.push(i + nx);
            }
            if z > 0 {
                next.push(i - nx * ny);
            }
            if z + 1 < dims.z as usize {
                next.push(i + nx * ny);
            }
            for j in next {
                if inside[j] && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
    }
    (count, shape.pieces, shape.euler)
}

/// The 3×3×3 neighbourhood of sample `i` as [`simple`]'s bits (beyond the
/// grid: air).
fn neighbourhood(dims: UVec3, inside: &[bool], i: usize) -> u32 {
    let d = dims.as_ivec3();
    let p = bevy::math::IVec3::new(
        i as i32 % d.x,
        (i as i32 / d.x) % d.y,
        i as i32 / (d.x * d.y),
    );
    let mut bits = 0;
    for bit in 0..27 {
        let q = p + bevy::math::IVec3::new(bit % 3 - 1, (bit / 3) % 3 - 1, bit / 9 - 1);
        if q.cmpge(bevy::math::IVec3::ZERO).all()
            && q.cmplt(d).all()
            && inside[(q.x + d.x * (q.y + d.y * q.z)) as usize]
        {
            bits |= 1 << bit;
        }
    }
    bits
}

/// A simple sample, turned inside, leaves the pieces of the inside, the
/// surface's pieces and its Euler characteristic as they were; a sample
/// that changes any of them is not simple. (The rare sample that closes one
/// handle and opens another at once changes none of the three and is not
/// simple either: both its numbers are 2.) Checked on the surface itself,
/// over random samples of random grids, both answers occurring often.
#[test]
fn a_sample_is_simple_exactly_when_the_surface_keeps_its_topology() {
    let mut rng = Rng(5);
    let dims = UVec3::new(7, 6, 6);
    let n = (dims.x * dims.y * dims.z) as usize;
    let (mut simple_seen, mut other_seen) = (0, 0);
    for round in 0..800 {
        let density = rng.range(0.3, 0.7);
        let mut inside: Vec<bool> = (0..n).map(|_| rng.range(0.0, 1.0) < density).collect();
        for _ in 0..10 {
            let i = (rng.range(0.0, n as f64) as usize).min(n - 1);
            if inside[i] {
                continue;
            }
            let numbers = simple::numbers(neighbourhood(dims, &inside, i));
            let is = simple::is_simple(neighbourhood(dims, &inside, i));
            let before = topology_of(dims, &inside);
            inside[i] = true;
            let after = topology_of(dims, &inside);
            if is || before != after {
                assert_eq!(
                    is,
                    before == after,
                    "round {round}, sample {i}: {numbers:?}"
                );
            } else {
                assert_eq!(numbers, (2, 2), "round {round}, sample {i}");
            }
            if is {
                simple_seen += 1;
            } else {
                other_seen += 1;
            }
        }
    }
    assert!(
        simple_seen > 1000 && other_seen > 1000,
        "{simple_seen} {other_seen}"
    );
}

/// Grown again as balls, random insides full of handles and cavities come
/// out one sphere per piece, inside what they were, and a ball is kept
/// whole.
#[test]
fn balls_make_every_piece_a_sphere() {
    let mut rng = Rng(17);
    let dims = UVec3::new(12, 10, 11);
    let n = (dims.x * dims.y * dims.z) as usize;
    for round in 0..40 {
        let inside: Vec<bool> = (0..n).map(|_| rng.range(0.0, 1.0) < 0.6).collect();
        let rank: Vec<u32> = (0..n).map(|_| rng.range(0.0, 1.0e6) as u32).collect();
        let mut filled = inside.clone();
        fill_cavities(&mut filled, dims);
        let pieces = topology_of(dims, &filled).0;
        let grown = balls(&filled, &rank, dims);
        assert!(grown.iter().zip(&filled).all(|(g, f)| !g || *f));
        let (grown_pieces, surfaces, euler) = topology_of(dims, &grown);
        assert_eq!(grown_pieces, pieces, "round {round}");
        assert_eq!(
            (surfaces as i64, euler),
            (pieces as i64, 2 * pieces as i64),
            "round {round}"
        );
    }
    // A ball (a sphere of samples) is already one: nothing is left out.
    let ball: Vec<bool> = (0..n)
        .map(|i| {
            let p = Vec3::new((i % 12) as f32, ((i / 12) % 10) as f32, (i / 120) as f32);
            p.distance(Vec3::new(5.5, 4.5, 5.0)) < 4.0
        })
        .collect();
    let rank: Vec<u32> = (0..n).map(|_| rng.range(0.0, 1.0e6) as u32).collect();
    assert_eq!(balls(&ball, &rank, dims), ball);
}

/// The growth as first written: seeds from the pieces' labels, each pop's
/// neighbourhood read from the grown samples, every verdict from
/// [`simple::numbers`], and a sorted set for the queue.
fn plain_balls(inside: &[bool], rank: &[u32], dims: UVec3) -> Vec<bool> {
    let n = inside.len();
    let growth = Growth::new(inside, |i| rank[i]);
    let (piece_of, count) = pieces(inside, dims);
    let mut seeds = vec![usize::MAX; count];
    for &i in &growth.order {
        let p = piece_of[i as usize];
        if p != u32::MAX && seeds[p as usize] == usize::MAX {
            seeds[p as usize] = i as usize;
        }
    }
    let around = |i: usize| {
        let d = dims.as_ivec3();
        let p = bevy::math::IVec3::new(
            i as i32 % d.x,
            (i as i32 / d.x) % d.y,
            i as i32 / (d.x * d.y),
        );
        (0..27).filter_map(move |bit| {
            let q = p + bevy::math::IVec3::new(bit % 3 - 1, (bit / 3) % 3 - 1, bit / 9 - 1);
            (q.cmpge(bevy::math::IVec3::ZERO).all() && q.cmplt(d).all())
                .then(|| (q.x + d.x * (q.y + d.y * q.z)) as usize)
        })
    };
    let (mut grown, mut queued) = (vec![false; n], vec![false; n]);
    let mut queue = std::collections::BTreeSet::new();
    let grow = |i: usize,
                grown: &mut [bool],
                queued: &mut [bool],
                queue: &mut std::collections::BTreeSet<u32>| {
        grown[i] = true;
        for j in around(i) {
            if inside[j] && !grown[j] && !queued[j] {
                queued[j] = true;
                queue.insert(growth.place[j]);
            }
        }
    };
    for &s in &seeds {
        grow(s, &mut grown, &mut queued, &mut queue);
    }
    while let Some(p) = queue.pop_first() {
        let i = growth.order[p as usize] as usize;
        queued[i] = false;
        let (t6, t18) = simple::numbers(neighbourhood(dims, &grown, i));
        if t6 == 1 && t18 <= 1 {
            grow(i, &mut grown, &mut queued, &mut queue);
        }
    }
    grown
}

/// The growth as it runs (seeds by a flood in growth order, each
/// sample's grown neighbours kept as they grow, verdicts remembered) is
/// the plain one's to the sample, on random grids and ranks, and on a
/// subset of the samples ordered (as [`untangle_on`]'s later rounds grow);
/// the remembered verdicts are [`simple::numbers`]' on random
/// neighbourhoods, many more than the table has slots.
#[test]
fn the_growth_is_the_plain_one() {
    let mut rng = Rng(41);
    let mut cut = 0;
    for (dims, fill) in [
        (UVec3::new(9, 7, 8), 0.45),
        (UVec3::new(13, 6, 9), 0.6),
        (UVec3::new(1, 9, 9), 0.5),
        (UVec3::new(10, 11, 12), 0.7),
    ] {
        let n = (dims.x * dims.y * dims.z) as usize;
        for _ in 0..6 {
            let inside: Vec<bool> = (0..n).map(|_| rng.range(0.0, 1.0) < fill).collect();
            let rank: Vec<u32> = (0..n).map(|_| rng.range(0.0, 40.0) as u32).collect();
            let want = plain_balls(&inside, &rank, dims);
            assert_eq!(balls(&inside, &rank, dims), want, "{dims}");
            cut += usize::from(want.iter().zip(&inside).any(|(w, i)| *i && !*w));
            let fewer: Vec<bool> = inside
                .iter()
                .map(|&i| i && rng.range(0.0, 1.0) < 0.9)
                .collect();
            let growth = Growth::new(&inside, |i| rank[i]);
            let keep: Vec<u32> = (0..n).map(|i| if fewer[i] { rank[i] } else { 0 }).collect();
            // The same order restricted to the subset: the plain growth of
            // the subset with the subset's ranks.
            assert_eq!(
                balls_in(&fewer, &growth, dims),
                plain_balls(&fewer, &keep, dims)
            );
        }
    }
    // Most grids have something left out (the growth is not trivial).
    assert!(cut >= 18, "{cut} of 24 grids cut");
    let mut verdicts = simple::Remembered::new();
    let masks: Vec<u32> = (0..100_000)
        .map(|_| rng.range(0.0, (1u32 << 27) as f64) as u32)
        .collect();
    for _ in 0..2 {
        for &m in masks.iter().chain(&masks[..5000]) {
            let (t6, t18) = simple::numbers(m);
            assert_eq!(verdicts.grows(m), t6 == 1 && t18 <= 1, "{m:027b}");
        }
    }
}

/// The flood by runs fills exactly the air a sample-by-sample flood
/// (18-connected, from every border sample of air) cannot reach, on
/// random grids from mostly air to mostly inside; and the grown balls
/// match a plain binary heap's order (highest rank, then lowest index).
#[test]
fn cavities_and_growth_order_match_plain_references() {
    let mut rng = Rng(29);
    for (dims, fill) in [
        (UVec3::new(9, 7, 8), 0.3),
        (UVec3::new(13, 6, 9), 0.5),
        (UVec3::new(1, 9, 9), 0.4),
        (UVec3::new(10, 11, 12), 0.65),
    ] {
        let (nx, ny, nz) = (dims.x as i32, dims.y as i32, dims.z as i32);
        let n = (nx * ny * nz) as usize;
        for _ in 0..10 {
            let inside: Vec<bool> = (0..n).map(|_| rng.range(0.0, 1.0) < fill).collect();
            // Reference: sample by sample from the border.
            let at = |x: i32, y: i32, z: i32| (x + nx * (y + ny * z)) as usize;
            let mut open = vec![false; n];
            let mut stack = Vec::new();
            for z in 0..nz {
                for y in 0..ny {
                    for x in 0..nx {
                        let border =
                            x == 0 || y == 0 || z == 0 || x == nx - 1 || y == ny - 1 || z == nz - 1;
                        if border && !inside[at(x, y, z)] {
                            open[at(x, y, z)] = true;
                            stack.push((x, y, z));
                        }
                    }
                }
            }
            while let Some((x, y, z)) = stack.pop() {
                for dz in -1..=1 {
                    for dy in -1..=1 {
                        for dx in -1..=1i32 {
                            let zeros = [dx, dy, dz].iter().filter(|&&o| o == 0).count();
                            let (a, b, c) = (x + dx, y + dy, z + dz);
                            if zeros == 0 || zeros == 3 || a < 0 || b < 0 || c < 0 {
                                continue;
                            }
                            if a >= nx || b >= ny || c >= nz {
                                continue;
                            }
                            let j = at(a, b, c);
                            if !inside[j] && !open[j] {
                                open[j] = true;
                                stack.push((a, b, c));
                            }
                        }
                    }
                }
            }
            let want: Vec<bool> = inside.iter().zip(&open).map(|(i, o)| *i || !o).collect();
            let mut filled = inside.clone();
            let count = fill_cavities(&mut filled, dims);
            assert_eq!(filled, want, "{dims} at {fill}");
            assert_eq!(
                count,
                want.iter()
                    .zip(&inside)
                    .filter(|(w, i)| **w && !**i)
                    .count()
            );
            // The growth order: as a binary heap pops it.
            let rank: Vec<u32> = (0..n).map(|_| rng.range(0.0, 50.0) as u32).collect();
            let growth = Growth::new(&filled, |i| rank[i]);
            let mut heap: std::collections::BinaryHeap<(u32, std::cmp::Reverse<u32>)> = (0..n)
                .filter(|&i| filled[i])
                .map(|i| (rank[i], std::cmp::Reverse(i as u32)))
                .collect();
            let mut popped = Vec::new();
            while let Some((_, std::cmp::Reverse(i))) = heap.pop() {
                popped.push(i);
            }
            assert_eq!(growth.order, popped);
            let mut queue = Queue::new(n);
            for p in [5u32, 0, 4095, 64, 4096, 3] {
                if (p as usize) < n {
                    queue.insert(p);
                }
            }
            let mut out = Vec::new();
            while let Some(p) = queue.pop() {
                out.push(p);
            }
            let mut sorted: Vec<u32> = [5u32, 0, 4095, 64, 4096, 3]
                .into_iter()
                .filter(|&p| (p as usize) < n)
                .collect();
            sorted.sort();
            assert_eq!(out, sorted);
        }
    }
}

/// A handle is cut where its ranks are lowest: a ring of samples whose
/// ranks fall towards one side loses samples only on that side.
#[test]
fn a_handle_is_cut_where_its_ranks_are_lowest() {
    let dims = UVec3::new(12, 12, 5);
    let n = (dims.x * dims.y * dims.z) as usize;
    let centre = Vec3::new(5.5, 5.5, 2.0);
    let ring: Vec<bool> = (0..n)
        .map(|i| {
            let p = Vec3::new((i % 12) as f32, ((i / 12) % 12) as f32, (i / 144) as f32);
            let r = (p - centre).truncate().length();
            (2.5..4.6).contains(&r) && (1.0..=3.0).contains(&p.z)
        })
        .collect();
    // Lowest at +x, highest at −x.
    let rank: Vec<u32> = (0..n)
        .map(|i| {
            let x = (i % 12) as f32;
            (1000.0 - 50.0 * x) as u32
        })
        .collect();
    let (pieces, _, euler) = topology_of(dims, &ring);
    assert_eq!((pieces, euler), (1, 0), "the fixture is a torus");
    let grown = balls(&ring, &rank, dims);
    let cut: Vec<usize> = (0..n).filter(|&i| ring[i] && !grown[i]).collect();
    assert!(!cut.is_empty());
    assert!(
        cut.iter().all(|&i| (i % 12) >= 8),
        "cut at x {:?}",
        cut.iter().map(|i| i % 12).collect::<Vec<_>>()
    );
    assert_eq!(topology_of(dims, &grown).2, 2);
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

/// The junctions on the path between two segments: an upper arm's
/// tissue meets the belly's round the shoulder and round the chest's
/// joint with the lumbar, not at the elbow.
#[test]
fn a_contact_is_at_a_junction_only_near_a_joint_between_the_two() {
    let (a, _) = crate::test_util::animal("human");
    let regions = Regions::new(&a, 2);
    let tree = &a.tree;
    let id = |n: &str| tree.find(n).unwrap();
    let (arm, lumbar, chest) = (id("l_upper_arm"), id("lumbar"), id("chest"));
    let pair = [arm.0.min(lumbar.0), arm.0.max(lumbar.0)];
    let at = |s: crate::anatomy::SegmentId| Vec3::from(tree.get(s).rest_world.translation);
    assert!(regions.at_junction(pair, at(arm)), "the shoulder");
    assert!(regions.at_junction(pair, at(chest)), "the chest's joint");
    assert!(!regions.at_junction(pair, at(id("l_forearm"))), "the elbow");
    assert!(!regions.at_junction(pair, at(id("head"))));
    // Parent and child: their own joint only, as `off_joint` says.
    let pair = [chest.0.min(arm.0), chest.0.max(arm.0)];
    for p in [at(arm), at(id("l_forearm")), at(lumbar)] {
        assert_eq!(regions.at_junction(pair, p), !regions.off_joint(pair, p));
    }
}

/// The human's arms hang against its belly and hips: with `free_limbs`
/// (its skin file's setting) no skin edge joins a forearm to the lumbar
/// or the pelvis, or an upper arm to the lumbar; without it, dozens do
/// (the arm grown into the trunk from the shoulder down, no loop to cut).
/// Still one sphere, nothing inside an ellipsoid.
#[test]
fn free_limbs_hang_the_humans_arms_free_of_its_trunk() {
    let (a, params) = crate::test_util::animal("human");
    assert!(params.free_limbs, "the human's skin file sets it");
    let name = |s: crate::anatomy::SegmentId| a.tree.get(s).name.as_str();
    let contacts = |free: bool| {
        let (skin, mut stats) = grow(
            &a,
            &SkinParams {
                free_limbs: free,
                ..params.clone()
            },
        )
        .unwrap();
        assert!(stats.topology.is_closed_manifold(), "{:?}", stats.topology);
        assert_eq!(stats.topology.euler(skin.len(), skin.triangles.len()), 2);
        crate::skin::diagnose(&a, &skin, &mut stats);
        assert_eq!(stats.inside_points, 0);
        let tags = a.ellipsoid_tags();
        let seg = |v: u32| name(tags[skin.ellipsoid[v as usize] as usize].segment);
        let mut n = [0usize; 2];
        for e in &stats.topology.edges {
            let (x, y) = (seg(e[0]), seg(e[1]));
            let joins = |arm: &str, trunk: &[&str]| {
                (x.ends_with(arm) && trunk.contains(&y)) || (y.ends_with(arm) && trunk.contains(&x))
            };
            n[0] += joins("forearm", &["lumbar", "pelvis"]) as usize;
            n[1] += joins("upper_arm", &["lumbar"]) as usize;
        }
        (n, skin.enclosed_volume(&skin.rest_positions))
    };
    let (grown_in, v0) = contacts(false);
    let (free, v1) = contacts(true);
    assert!(grown_in[0] > 40 && grown_in[1] > 20, "{grown_in:?}");
    assert_eq!(free[0], 0, "{free:?}");
    assert!(free[1] <= 2, "{free:?}");
    // What goes is the filter's air between arm and trunk.
    assert!(v1 < v0 && v1 > 0.9 * v0, "volume {v0} → {v1}");
}
