//! The skin against the skinning a game already has, linear-blend (LBS)
//! and dual-quaternion (DQS), on the same points and the same clip, in one
//! run: volume kept, how each holds its most bent joints, how much the
//! surface creases, how far the skin strays from LBS, NaN, and the cost of
//! a frame of each (what `fauna compare` prints).
//!
//! The joint measure ([`JointFigure`]) and the surface measure
//! ([`Comparison::surface_change_deg`]) are defined on any triangle mesh
//! and any segment tree, so a model's own mesh, a grown skin and a mesh
//! measured by another implementation compare on the same terms.

use super::blend::{BlendMethod, BlendSkinning};
use super::{RelaxSettings, Skin, SkinState};
use crate::anatomy::{Anatomy, AnatomyState, SegmentId};
use crate::animation::JointClip;
use bevy::math::{Isometry3d, Vec3, Vec3A};
use bevy::platform::collections::HashMap;
use bevy::platform::time::Instant;

/// One figure under each of the three skinnings of the same points.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BySkinning<T> {
    /// Linear-blend skinning.
    pub lbs: T,
    /// Dual-quaternion skinning.
    pub dqs: T,
    /// The skin (reprojected and relaxed).
    pub fauna: T,
}

impl<T> BySkinning<T> {
    /// The figure made by `f` for each skinning.
    fn each(mut f: impl FnMut() -> T) -> Self {
        Self {
            lbs: f(),
            dqs: f(),
            fauna: f(),
        }
    }

    /// `f` of each figure.
    pub fn map<U>(self, mut f: impl FnMut(T) -> U) -> BySkinning<U> {
        BySkinning {
            lbs: f(self.lbs),
            dqs: f(self.dqs),
            fauna: f(self.fauna),
        }
    }

    /// The three as (LBS, DQS, skin) mutable references.
    fn each_mut(&mut self) -> [&mut T; 3] {
        [&mut self.lbs, &mut self.dqs, &mut self.fauna]
    }
}

/// How one bent joint holds under each skinning.
///
/// At joint J (the origin of `segment`, C, whose parent is P), the region
/// is the skin points within 0.6 |C − J| of J at rest (|C − J| the child
/// bone's length, J to C's far end). For each of them d0 is its rest
/// distance to the nearer of the rest bone segments P→J and J→C, d the
/// same for the posed points and bone segments: `collapse_p5` is the 5th
/// percentile of d/d0 over the region's points and the clip's frames
/// (where a bend folds the inner side onto the bone it falls), `bulge_p95`
/// the 95th (where the outer side balloons it rises).
#[derive(Clone, Debug, PartialEq)]
pub struct JointFigure {
    /// The child segment whose origin is the joint.
    pub segment: SegmentId,
    /// The largest bend over the clip, degrees: the angle the child bone
    /// swings away from where the parent's motion alone would carry it.
    pub bend_deg: f32,
    /// Points in the region.
    pub points: usize,
    /// 5th percentile of d/d0.
    pub collapse_p5: BySkinning<f32>,
    /// 95th percentile of d/d0.
    pub bulge_p95: BySkinning<f32>,
}

/// Figures of one comparison.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Comparison {
    /// Frames run.
    pub frames: usize,
    /// Skin points.
    pub vertices: usize,
    /// Enclosed volume over rest volume, smallest and largest.
    pub volume_ratio: BySkinning<(f32, f32)>,
    /// Per point and frame, the skin's distance from LBS's point, over the
    /// rest bounding-box diagonal: mean and largest.
    pub deviation: (f32, f32),
    /// Non-finite coordinates seen (all three).
    pub nan_count: usize,
    /// Median milliseconds per frame: the LBS and DQS passes (positions and
    /// normals, as a skinning shader does) and the skin (reproject, relax,
    /// store, normals).
    pub frame_ms: BySkinning<f64>,
    /// Median milliseconds per frame of the anatomy all read: segment
    /// frames (all the blends need), muscles reshaped and every ellipsoid
    /// placed.
    pub anatomy_frame_ms: f64,
    /// The clip's four most bent joints with at least
    /// [`MIN_JOINT_POINTS`] region points, most bent first (and a joint
    /// asked for by name first of all).
    pub joints: Vec<JointFigure>,
    /// How much the surface creases: per interior edge (two triangles) of
    /// the skin and per frame, the change of its dihedral angle (between
    /// the two triangles' normals) from rest, in degrees; the 95th and the
    /// 99th percentile over every edge and frame (to 0.01°).
    pub surface_change_deg: BySkinning<(f32, f32)>,
    /// The most pairs of triangles that cross each other
    /// ([`intersecting_pairs`](super::intersect::intersecting_pairs)) on
    /// any one frame.
    pub crossings_max: BySkinning<usize>,
    /// Where the skin crosses itself on its worst frame: the pairs of
    /// segments (of the points anchoring each crossing pair of triangles'
    /// first corners, each pair's names in tree order) with how many
    /// crossing pairs, most first.
    pub crossings_at: Vec<(String, String, usize)>,
    /// With the model's own animation ([`CompareRun::authored`]): the
    /// median distance, over the points riding one joint and the frames,
    /// of each point from where the model's animation puts it, over the
    /// diagonal; for LBS and DQS (by the segment frames the clip sets:
    /// what resampling the clip onto the segment tree loses) and for the
    /// skin. `None` without the model's animation.
    pub pose_deviation: Option<BySkinning<f32>>,
}

/// Writes the positions of [`Authored::points`] at a time (seconds), one
/// per point, in the animal frame.
pub type PlaceAt<'a> = Box<dyn Fn(f32, &mut [Vec3]) + 'a>;

/// Where a model's own animation puts some of the skin's points (those
/// riding one joint): the reference for [`Comparison::pose_deviation`].
pub struct Authored<'a> {
    /// The points (indices into the skin's points).
    pub points: Vec<u32>,
    /// Writes their positions at a time (seconds), one per point, in the
    /// animal frame.
    pub at: PlaceAt<'a>,
}

impl std::fmt::Debug for Authored<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Authored")
            .field("points", &self.points.len())
            .finish_non_exhaustive()
    }
}

/// Fewest region points for a joint to be measured.
pub const MIN_JOINT_POINTS: usize = 10;

/// Joints measured when none is named: the clip's most bent.
pub const MEASURED_JOINTS: usize = 4;

/// The median of `v` (the upper one of an even count; 0 when empty).
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}

/// The `q` quantile of `v` (0 ≤ q ≤ 1; nearest rank; 0 when empty).
fn quantile(v: &mut [f32], q: f32) -> f32 {
    if v.is_empty() {
        return 0.0;
    }
    let k = ((v.len() - 1) as f32 * q).round() as usize;
    *v.select_nth_unstable_by(k, f32::total_cmp).1
}

/// Distance from `p` to the segment `a`→`b`.
fn to_segment(p: Vec3, a: Vec3, b: Vec3) -> f32 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
    p.distance(a + ab * t)
}

/// A joint's bone segments P→J and J→C in the frames given.
fn bones(anatomy: &Anatomy, frames: &[Isometry3d], child: SegmentId) -> Option<[Vec3; 3]> {
    let c = anatomy.tree.get(child);
    let parent = c.parent?;
    let (fc, fp) = (frames.get(child.index())?, frames.get(parent.index())?);
    let j = Vec3::from(fc.translation);
    Some([
        Vec3::from(fp.translation),
        j,
        Vec3::from(fc.transform_point(Vec3::Z * c.length)),
    ])
}

/// The bend of `child`'s joint in `frames`, radians (see
/// [`JointFigure::bend_deg`]).
fn bend(anatomy: &Anatomy, frames: &[Isometry3d], child: SegmentId) -> f32 {
    let c = anatomy.tree.get(child);
    let Some(parent) = c.parent else {
        return 0.0;
    };
    let p = anatomy.tree.get(parent);
    let carried = frames[parent.index()].rotation
        * p.rest_world.rotation.inverse()
        * c.rest_world.rotation
        * Vec3A::Z;
    let present = frames[child.index()].rotation * Vec3A::Z;
    carried.dot(present).clamp(-1.0, 1.0).acos()
}

/// A joint being measured: its region's points and their rest distances.
struct Region {
    segment: SegmentId,
    bend: f32,
    points: Vec<u32>,
    d0: Vec<f32>,
    /// d/d0 per point and frame, per skinning.
    ratios: BySkinning<Vec<f32>>,
}

impl Region {
    fn new(anatomy: &Anatomy, skin: &Skin, rest: &[Isometry3d], child: SegmentId) -> Option<Self> {
        let [p, j, c] = bones(anatomy, rest, child)?;
        let radius = 0.6 * j.distance(c);
        let (lo, hi) = super::point_bounds(&skin.rest_positions);
        let floor = 1e-4 * (hi - lo).length();
        let (mut points, mut d0) = (Vec::new(), Vec::new());
        for (i, x) in skin.rest_positions.iter().enumerate() {
            let d = to_segment(*x, p, j).min(to_segment(*x, j, c));
            if x.distance(j) <= radius && d > floor {
                points.push(i as u32);
                d0.push(d);
            }
        }
        Some(Self {
            segment: child,
            bend: 0.0,
            points,
            d0,
            ratios: BySkinning::each(Vec::new),
        })
    }

    fn record(&mut self, anatomy: &Anatomy, frames: &[Isometry3d], posed: [&[Vec3]; 3]) {
        let Some([p, j, c]) = bones(anatomy, frames, self.segment) else {
            return;
        };
        for (out, points) in self.ratios.each_mut().into_iter().zip(posed) {
            out.extend(self.points.iter().zip(&self.d0).map(|(&i, d0)| {
                let x = points[i as usize];
                to_segment(x, p, j).min(to_segment(x, j, c)) / d0
            }));
        }
    }

    fn figure(mut self) -> JointFigure {
        let [l, d, f] = self.ratios.each_mut();
        let p = |v: &mut Vec<f32>, q| quantile(v, q);
        JointFigure {
            segment: self.segment,
            bend_deg: self.bend.to_degrees(),
            points: self.points.len(),
            collapse_p5: BySkinning {
                lbs: p(l, 0.05),
                dqs: p(d, 0.05),
                fauna: p(f, 0.05),
            },
            bulge_p95: BySkinning {
                lbs: p(l, 0.95),
                dqs: p(d, 0.95),
                fauna: p(f, 0.95),
            },
        }
    }
}

/// The skin's interior edges as pairs of triangles, with their rest
/// dihedral angles, and a histogram of the angles' change per skinning.
struct Creases {
    pairs: Vec<[u32; 2]>,
    rest: Vec<f32>,
    histogram: BySkinning<Vec<u64>>,
    normals: Vec<Vec3>,
}

/// Histogram bins a degree (0.01° resolution).
const BINS_PER_DEGREE: f32 = 100.0;

/// Per pair of triangles, the angle between their normals in `points`
/// (degrees; NaN where one is degenerate). `normals` is scratch.
fn angles<'a>(
    pairs: &'a [[u32; 2]],
    normals: &'a mut Vec<Vec3>,
    skin: &Skin,
    points: &[Vec3],
) -> impl Iterator<Item = f32> + use<'a> {
    normals.clear();
    normals.extend(skin.triangles.iter().map(|t| {
        let [a, b, c] = t.map(|v| points[v as usize]);
        let n = (b - a).cross(c - a);
        let l = n.length();
        if l > 1e-20 { n / l } else { Vec3::NAN }
    }));
    let normals = &*normals;
    pairs.iter().map(move |[s, t]| {
        let d = normals[*s as usize].dot(normals[*t as usize]);
        d.clamp(-1.0, 1.0).acos().to_degrees()
    })
}

impl Creases {
    fn new(skin: &Skin) -> Self {
        let mut edges: HashMap<(u32, u32), Vec<u32>> = HashMap::default();
        for (t, tri) in skin.triangles.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                edges
                    .entry((a.min(b), a.max(b)))
                    .or_default()
                    .push(t as u32);
            }
        }
        let mut pairs: Vec<[u32; 2]> = edges
            .into_values()
            .filter(|t| t.len() == 2)
            .map(|t| [t[0], t[1]])
            .collect();
        pairs.sort_unstable();
        let mut normals = Vec::new();
        let rest = angles(&pairs, &mut normals, skin, &skin.rest_positions).collect();
        Self {
            pairs,
            rest,
            histogram: BySkinning::each(|| vec![0; (180.0 * BINS_PER_DEGREE) as usize + 1]),
            normals,
        }
    }

    fn record(&mut self, skin: &Skin, posed: [&[Vec3]; 3]) {
        let Self {
            pairs,
            rest,
            histogram,
            normals,
        } = self;
        for (histogram, points) in histogram.each_mut().into_iter().zip(posed) {
            for (a, r) in angles(pairs, normals, skin, points).zip(rest.iter()) {
                let change = (a - r).abs();
                if change.is_finite() {
                    histogram[(change * BINS_PER_DEGREE).round() as usize] += 1;
                }
            }
        }
    }

    /// The 95th and 99th percentiles of each histogram.
    fn figures(&self) -> BySkinning<(f32, f32)> {
        let at = |h: &Vec<u64>, q: f64| {
            let total: u64 = h.iter().sum();
            let want = (total as f64 * q).ceil() as u64;
            let mut seen = 0;
            for (bin, n) in h.iter().enumerate() {
                seen += n;
                if seen >= want.max(1) {
                    return bin as f32 / BINS_PER_DEGREE;
                }
            }
            0.0
        };
        self.histogram.clone().map(|h| (at(&h, 0.95), at(&h, 0.99)))
    }
}

/// What to run: the clip, how long, how the skin relaxes, and a joint to
/// measure whatever its bend.
#[derive(Clone, Copy, Debug)]
pub struct CompareRun<'a> {
    /// The clip played.
    pub clip: &'a JointClip,
    /// Frames run.
    pub frames: usize,
    /// Frames a second.
    pub fps: f32,
    /// The skin's relaxation.
    pub settings: &'a RelaxSettings,
    /// A joint measured first, besides the clip's most bent.
    pub joint: Option<SegmentId>,
    /// The model's own animation of the clip, where there is one.
    pub authored: Option<&'a Authored<'a>>,
}

/// The joints measured: `named` first, then the most bent over the clip
/// with enough region points, [`MEASURED_JOINTS`] of those.
fn choose_joints(anatomy: &Anatomy, skin: &Skin, run: &CompareRun) -> Vec<Region> {
    let mut pose = anatomy.rest_pose();
    let mut frames = Vec::new();
    let n = anatomy.tree.len();
    let mut most = vec![0.0f32; n];
    for f in 0..run.frames {
        run.clip.sample(f as f32 / run.fps, &mut pose);
        anatomy.tree.frames(&pose, &mut frames);
        for (i, m) in most.iter_mut().enumerate() {
            *m = m.max(bend(anatomy, &frames, SegmentId(i as u32)));
        }
    }
    let rest: Vec<Isometry3d> = anatomy
        .tree
        .segments()
        .iter()
        .map(|s| s.rest_world)
        .collect();
    let mut regions: Vec<Region> = (0..n as u32)
        .filter_map(|i| {
            let mut r = Region::new(anatomy, skin, &rest, SegmentId(i))?;
            r.bend = most[i as usize];
            Some(r)
        })
        .collect();
    let named = run
        .joint
        .and_then(|j| regions.iter().position(|r| r.segment == j))
        .map(|k| regions.swap_remove(k));
    regions.retain(|r| r.points.len() >= MIN_JOINT_POINTS && r.bend > 0.0);
    regions.sort_by(|a, b| b.bend.total_cmp(&a.bend));
    regions.truncate(MEASURED_JOINTS);
    named.into_iter().chain(regions).collect()
}

/// Runs `f`, its milliseconds pushed onto `into`.
fn timed<T>(into: &mut Vec<f64>, f: impl FnOnce() -> T) -> T {
    let t = Instant::now();
    let out = f();
    into.push(t.elapsed().as_secs_f64() * 1e3);
    out
}

/// Crossing triangle pairs counted by the segments anchoring their first
/// corners (see [`Comparison::crossings_at`]).
fn crossings_by_segment(
    anatomy: &Anatomy,
    skin: &Skin,
    pairs: &[[u32; 2]],
) -> Vec<(String, String, usize)> {
    let tags = anatomy.ellipsoid_tags();
    let segment = |t: u32| {
        let v = skin.triangles.get(t as usize)?[0] as usize;
        let e = *skin.ellipsoid.get(v)? as usize;
        Some(tags.get(e)?.segment)
    };
    let mut counts: std::collections::BTreeMap<(u32, u32), usize> = Default::default();
    for &[a, b] in pairs {
        if let (Some(a), Some(b)) = (segment(a), segment(b)) {
            *counts.entry((a.0.min(b.0), a.0.max(b.0))).or_default() += 1;
        }
    }
    let mut out: Vec<(String, String, usize)> = counts
        .into_iter()
        .map(|((a, b), n)| {
            let name = |s: u32| anatomy.tree.get(SegmentId(s)).name.clone();
            (name(a), name(b), n)
        })
        .collect();
    out.sort_by_key(|x| std::cmp::Reverse(x.2));
    out
}

/// Runs the clip through the skin, through LBS by `weights`' weights and
/// through DQS by the same weights.
pub fn compare(
    anatomy: &Anatomy,
    skin: &Skin,
    weights: &BlendSkinning,
    run: &CompareRun,
) -> Comparison {
    let (lo, hi) = super::point_bounds(&skin.rest_positions);
    let diagonal = (hi - lo).length().max(1e-9);
    let rest_volume = skin.enclosed_volume(&skin.rest_positions);
    let ratio = |p: &[Vec3]| {
        if rest_volume.abs() > 0.0 {
            skin.enclosed_volume(p) / rest_volume
        } else {
            1.0
        }
    };
    let frames = run.frames;
    let mut out = Comparison {
        frames,
        vertices: skin.len(),
        volume_ratio: BySkinning::each(|| (f32::INFINITY, f32::NEG_INFINITY)),
        ..Default::default()
    };
    let mut regions = choose_joints(anatomy, skin, run);
    let mut creases = Creases::new(skin);
    let mut pose = anatomy.rest_pose();
    let mut state = AnatomyState::default();
    let mut sim = SkinState::new(skin, anatomy);
    // All three produce positions and normals.
    let mut blend = weights.clone();
    if blend.rest_normals.len() != skin.len() {
        blend.rest_normals = sim.normals.clone();
    }
    let mut lbs = blend.clone().with_method(BlendMethod::Linear);
    let mut dqs = blend.with_method(BlendMethod::DualQuaternion);
    let (mut lbs_points, mut dqs_points) = (Vec::new(), Vec::new());
    let mut ms = BySkinning::each(Vec::new);
    let mut anatomy_ms = Vec::new();
    let mut sum = 0.0f64;
    let mut reference = Vec::new();
    let mut posed_from = BySkinning::each(Vec::new);
    for f in 0..frames {
        let t = f as f32 / run.fps;
        run.clip.sample(t, &mut pose);
        state.activations.resize(anatomy.muscles.len(), 0.0);
        run.clip.sample_activations(t, &mut state.activations);
        timed(&mut anatomy_ms, || state.update(anatomy, &pose));
        timed(&mut ms.lbs, || lbs.pose(&state.frames, &mut lbs_points));
        timed(&mut ms.dqs, || dqs.pose(&state.frames, &mut dqs_points));
        timed(&mut ms.fauna, || {
            sim.step(skin, &state.ellipsoids, run.settings)
        });
        out.nan_count += sim.nan_count()
            + [&lbs_points, &lbs.normals, &dqs_points, &dqs.normals]
                .iter()
                .map(|v| v.iter().filter(|p| !p.is_finite()).count())
                .sum::<usize>();
        let posed = [&lbs_points[..], &dqs_points[..], &sim.positions[..]];
        for (range, points) in out.volume_ratio.each_mut().into_iter().zip(posed) {
            let v = ratio(points);
            *range = (range.0.min(v), range.1.max(v));
        }
        for r in &mut regions {
            r.record(anatomy, &state.frames, posed);
        }
        creases.record(skin, posed);
        for (most, points) in out.crossings_max.each_mut().into_iter().zip(&posed[..2]) {
            *most = (*most).max(super::intersect::self_intersections(
                points,
                &skin.triangles,
            ));
        }
        let pairs = super::intersect::intersecting_pairs(&sim.positions, &skin.triangles);
        // A new worst frame (crossings_at is empty until the first frame
        // that crosses at all).
        if pairs.len() > out.crossings_max.fauna {
            out.crossings_max.fauna = pairs.len();
            out.crossings_at = crossings_by_segment(anatomy, skin, &pairs);
        }
        for (p, q) in sim.positions.iter().zip(&lbs_points) {
            let d = p.distance(*q) / diagonal;
            sum += d as f64;
            out.deviation.1 = out.deviation.1.max(d);
        }
        if let Some(a) = run.authored {
            reference.resize(a.points.len(), Vec3::ZERO);
            (a.at)(t, &mut reference);
            for (from, points) in posed_from.each_mut().into_iter().zip(posed) {
                from.extend(
                    a.points
                        .iter()
                        .zip(&reference)
                        .map(|(&i, r)| points[i as usize].distance(*r) / diagonal),
                );
            }
        }
    }
    out.pose_deviation = run
        .authored
        .map(|_| posed_from.map(|mut v| quantile(&mut v, 0.5)));
    out.deviation.0 = (sum / (frames * skin.len()).max(1) as f64) as f32;
    out.frame_ms = ms.map(median);
    out.anatomy_frame_ms = median(anatomy_ms);
    out.joints = regions.into_iter().map(Region::figure).collect();
    out.surface_change_deg = creases.figures();
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy::math::Quat;

    /// The joint-collapse figure: the two-armed elbow bent 120°, LBS
    /// folds the inner side onto the bone, DQS less, and the skin, held by
    /// its tissue, least (0.39, 0.43, 0.47 when written); the bend
    /// measured is the one put in.
    #[test]
    fn a_bent_elbow_holds_better_than_blend_skinning() {
        let a = crate::test_util::two_armed();
        let params = crate::skin::SkinParams {
            resolution: 40,
            min_anchor_distance: 0.01,
            ..Default::default()
        };
        let (skin, _) = crate::skin::grow(&a, &params).unwrap();
        let elbow = a.tree.find("l_lower_arm").unwrap();
        let weights = BlendSkinning::nearest_segments(&a, &skin.rest_positions);
        let clip = JointClip::bend(elbow, 120.0);
        let settings = RelaxSettings::default();
        let c = compare(
            &a,
            &skin,
            &weights,
            &CompareRun {
                clip: &clip,
                frames: 90,
                fps: 60.0,
                settings: &settings,
                joint: Some(elbow),
                authored: None,
            },
        );
        let j = &c.joints[0];
        eprintln!("{j:?}\n{:?}", c.surface_change_deg);
        assert_eq!(j.segment, elbow);
        // The clip's own largest turn about X (its spline overshoots the
        // 120° key on its way to the hold), perpendicular to the bone.
        let mut pose = a.rest_pose();
        let turned = (0..90)
            .map(|f| {
                clip.sample(f as f32 / 60.0, &mut pose);
                pose.get(elbow).angle_between(Quat::IDENTITY).to_degrees()
            })
            .fold(0.0f32, f32::max);
        assert!(turned > 120.0, "{turned}");
        assert!(
            (j.bend_deg - turned).abs() < 0.1,
            "{} vs {turned}",
            j.bend_deg
        );
        assert!(j.points >= MIN_JOINT_POINTS, "{}", j.points);
        let k = j.collapse_p5;
        assert!(k.lbs < 0.8, "LBS collapses: {k:?}");
        assert!(k.dqs > k.lbs, "DQS holds better than LBS: {k:?}");
        assert!(k.fauna > k.lbs + 0.05, "the skin holds: {k:?}");
        assert_eq!(c.nan_count, 0);
        // The rest pose's creases: none changed.
        let still = compare(
            &a,
            &skin,
            &weights,
            &CompareRun {
                clip: &JointClip::bend(elbow, 0.0),
                frames: 2,
                fps: 60.0,
                settings: &settings,
                joint: None,
                authored: None,
            },
        );
        assert!(
            still.joints.is_empty(),
            "no joint bends: {:?}",
            still.joints
        );
        assert!(
            still.surface_change_deg.lbs.1 < 0.02,
            "{:?}",
            still.surface_change_deg
        );
        assert!(
            c.surface_change_deg.lbs.1 > 1.0,
            "{:?}",
            c.surface_change_deg
        );
    }

    /// The measure's parts on a case worked by hand: a point beside a
    /// straight joint at distance 1 from both bones; the bend of a child
    /// turned 90° about its joint, and not of one turned with its parent.
    #[test]
    fn the_joint_measure_by_hand() {
        assert!((to_segment(Vec3::new(0.0, 1.0, 0.5), Vec3::ZERO, Vec3::Z) - 1.0).abs() < 1e-6);
        assert!((to_segment(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO, Vec3::Z) - 2.0).abs() < 1e-6);
        let a = crate::test_util::two_armed();
        let elbow = a.tree.find("l_lower_arm").unwrap();
        let upper = a.tree.get(elbow).parent.unwrap();
        let mut pose = a.rest_pose();
        let mut frames = Vec::new();
        pose.set(upper, Quat::from_rotation_x(0.7));
        a.tree.frames(&pose, &mut frames);
        assert!(
            bend(&a, &frames, elbow) < 1e-4,
            "carried by its parent alone"
        );
        pose.set(elbow, Quat::from_rotation_y(std::f32::consts::FRAC_PI_2));
        a.tree.frames(&pose, &mut frames);
        let b = bend(&a, &frames, elbow).to_degrees();
        assert!((b - 90.0).abs() < 0.01, "{b}");
        let mut v = vec![5.0, 1.0, 4.0, 2.0, 3.0];
        assert_eq!(quantile(&mut v, 0.0), 1.0);
        assert_eq!(quantile(&mut v, 0.5), 3.0);
        assert_eq!(quantile(&mut v, 1.0), 5.0);
    }
}
