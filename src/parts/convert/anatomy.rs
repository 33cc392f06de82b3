//! An [`Anatomy`] from its part files (`Anatomy::try_from(&parts)`),
//! checking every name and number against the tree.

use crate::anatomy::defaults::default_muscles;
use crate::anatomy::{Anatomy, Bone, Muscle, MuscleShape, SegmentId, Stuffing, Tree};
use crate::ellipsoid::{Ellipsoid, MIN_AXIS, rotation_from_degrees};
use crate::parts::load::{AnimalParts, INHERITED_DEFAULTS, Part};
use crate::parts::{
    BonesFile, Defaults, EllipsoidEntry, FaunaError, MAX_COORDINATE, MusclesFile, Problem, Result,
    StuffingFile, V3,
};
use bevy::math::{Isometry3d, Vec3};

fn v3(v: V3) -> Vec3 {
    Vec3::new(v.0, v.1, v.2)
}

/// Checks against one part file, with the name to point at.
struct Checker<'a, T> {
    part: &'a Part<T>,
}

impl<T> Checker<'_, T> {
    fn finite(&self, at: &str, what: String, v: V3) -> Result<Vec3> {
        match crate::parts::bad_component(v) {
            Some(value) => Err(self.part.invalid(at, Problem::NotFinite { what, value })),
            None => Ok(v3(v)),
        }
    }

    fn positive(&self, at: &str, what: String, v: f32) -> Result<f32> {
        if v.is_finite() && v > 0.0 && v <= MAX_COORDINATE {
            Ok(v)
        } else {
            Err(self
                .part
                .invalid(at, Problem::NotPositive { what, value: v }))
        }
    }

    fn axes(&self, at: &str, what: String, v: V3) -> Result<Vec3> {
        for c in [v.0, v.1, v.2] {
            if !(c.is_finite() && (MIN_AXIS..=MAX_COORDINATE).contains(&c)) {
                return Err(self
                    .part
                    .invalid(at, Problem::NotPositive { what, value: c }));
            }
        }
        Ok(v3(v))
    }

    fn segment(&self, tree: &Tree, name: &str) -> Result<SegmentId> {
        tree.find(name).ok_or_else(|| {
            self.part
                .invalid(name, Problem::UnknownSegment(name.into()))
        })
    }

    fn ellipsoid(&self, at: &str, what: &str, e: &EllipsoidEntry) -> Result<Ellipsoid> {
        let center = self.finite(at, format!("{what} center"), e.center)?;
        let axes = self.axes(at, format!("{what} axes"), e.axes)?;
        let rotate = self.finite(at, format!("{what} rotate"), e.rotate)?;
        Ok(Ellipsoid::new(axes).with_frame(Isometry3d::new(center, rotation_from_degrees(rotate))))
    }

    fn defaults(&self, tree: &Tree, defaults: &Defaults, joints: bool) -> Result<()> {
        let inherited = self.part.is_inherited(INHERITED_DEFAULTS);
        for name in defaults.names() {
            match tree.find(name) {
                // Inherited defaults may name segments this animal removed.
                None if inherited => {}
                Some(id) if joints && tree.get(id).parent.is_none() => {
                    return Err(self.part.invalid(name, Problem::UnknownJoint(name.clone())));
                }
                Some(_) => {}
                None if joints => {
                    return Err(self.part.invalid(name, Problem::UnknownJoint(name.clone())));
                }
                None => {
                    return Err(self
                        .part
                        .invalid(name, Problem::UnknownSegment(name.clone())));
                }
            }
        }
        Ok(())
    }
}

/// An entry inherited from a base file that names a segment this animal's
/// tree does not have is dropped: removing a segment from a derived tree
/// removes everything on it.
fn dropped<T>(tree: &Tree, file: &Part<T>, name: &str, segments: &[&str]) -> bool {
    file.is_inherited(name) && segments.iter().any(|s| tree.find(s).is_none())
}

impl TryFrom<&AnimalParts> for Anatomy {
    type Error = FaunaError;

    /// Builds the anatomy from its parsed part files: the tree and rest
    /// geometry, default and explicit bones, default and explicit muscles,
    /// and stuffing. Every error names the file, the line and column of the
    /// offending name, and what is wrong.
    fn try_from(parts: &AnimalParts) -> Result<Anatomy> {
        let tree = super::tree::tree(&parts.tree, &parts.geometry)?;
        let mut anatomy = Anatomy {
            name: parts.spec.value.name.clone(),
            tree,
            ..Default::default()
        };
        if let Some(bones) = &parts.bones {
            anatomy.bones = build_bones(&anatomy.tree, parts, bones)?;
        }
        if let Some(muscles) = &parts.muscles {
            anatomy.muscles = build_muscles(&anatomy.tree, parts, muscles)?;
        }
        if let Some(stuffing) = &parts.stuffing {
            anatomy.stuffings = build_stuffing(&anatomy.tree, stuffing)?;
        }
        Ok(anatomy)
    }
}

fn build_bones(tree: &Tree, parts: &AnimalParts, file: &Part<BonesFile>) -> Result<Vec<Bone>> {
    let check = Checker { part: file };
    check.defaults(tree, &file.value.defaults, false)?;
    let mut bones = Vec::new();
    for (i, s) in tree.segments().iter().enumerate() {
        if file.value.defaults.selects(&s.name) {
            if s.length.is_nan() || s.length <= MIN_AXIS {
                return Err(parts
                    .geometry
                    .invalid(&s.name, Problem::ZeroLength(s.name.clone())));
            }
            bones.push(Bone::default_for(SegmentId(i as u32), s));
        }
    }
    for b in &file.value.bones {
        if bones.iter().any(|o| o.name == b.name) {
            return Err(file.duplicate("bone", &b.name));
        }
        if dropped(tree, file, &b.name, &[&b.segment]) {
            continue;
        }
        let segment = check.segment(tree, &b.segment)?;
        let at = check.finite(&b.name, format!("bone \"{}\" at", b.name), b.at)?;
        let rot = check.finite(&b.name, format!("bone \"{}\" rotate", b.name), b.rotate)?;
        if b.ellipsoids.len() != 3 {
            return Err(file.invalid(
                &b.name,
                Problem::BoneEllipsoids {
                    bone: b.name.clone(),
                    count: b.ellipsoids.len(),
                },
            ));
        }
        let mut ellipsoids = [Ellipsoid::default(); 3];
        for (k, (e, entry)) in ellipsoids.iter_mut().zip(&b.ellipsoids).enumerate() {
            *e = check.ellipsoid(
                &b.name,
                &format!("bone \"{}\" ellipsoid {k}", b.name),
                entry,
            )?;
        }
        bones.push(Bone {
            name: b.name.clone(),
            segment,
            frame: Isometry3d::new(at, rotation_from_degrees(rot)),
            ellipsoids,
            is_default: false,
        });
    }
    Ok(bones)
}

fn build_muscles(
    tree: &Tree,
    parts: &AnimalParts,
    file: &Part<MusclesFile>,
) -> Result<Vec<Muscle>> {
    let check = Checker { part: file };
    check.defaults(tree, &file.value.defaults, true)?;
    let mut muscles = Vec::new();
    for joint in tree.joints() {
        let s = tree.get(joint);
        if !file.value.defaults.selects(&s.name) {
            continue;
        }
        for id in [s.parent.unwrap_or(joint), joint] {
            let seg = tree.get(id);
            if seg.length.is_nan() || seg.length <= MIN_AXIS {
                return Err(parts
                    .geometry
                    .invalid(&seg.name, Problem::ZeroLength(seg.name.clone())));
            }
        }
        muscles.extend(default_muscles(tree, joint).into_iter().flatten());
    }
    for m in &file.value.muscles {
        if muscles.iter().any(|o: &Muscle| o.name == m.name) {
            return Err(file.duplicate("muscle", &m.name));
        }
        if dropped(
            tree,
            file,
            &m.name,
            &[&m.origin.segment, &m.insertion.segment],
        ) {
            continue;
        }
        let origin_segment = check.segment(tree, &m.origin.segment)?;
        let insertion_segment = check.segment(tree, &m.insertion.segment)?;
        if !tree.is_ancestor(origin_segment, insertion_segment) {
            return Err(file.invalid(
                &m.name,
                Problem::NotDistal {
                    muscle: m.name.clone(),
                    origin: m.origin.segment.clone(),
                    insertion: m.insertion.segment.clone(),
                },
            ));
        }
        let what = |s: &str| format!("muscle \"{}\" {s}", m.name);
        let origin = check.finite(&m.name, what("origin point"), m.origin.point)?;
        let insertion = check.finite(&m.name, what("insertion point"), m.insertion.point)?;
        let p = m.shape.proportions;
        for v in p {
            check.positive(&m.name, what("shape proportions"), v)?;
        }
        let sum = p[0] + p[1] + p[2];
        if (sum - 1.0).abs() > 1e-3 {
            return Err(file.invalid(
                &m.name,
                Problem::ProportionsSum {
                    muscle: m.name.clone(),
                    sum,
                },
            ));
        }
        let shape = MuscleShape {
            proportions: p,
            width: check.positive(&m.name, what("shape width"), m.shape.width)?,
            ratio: check.positive(&m.name, what("shape ratio"), m.shape.ratio)?,
        };
        let muscle = Muscle::new(
            m.name.clone(),
            tree,
            (origin_segment, origin),
            (insertion_segment, insertion),
            shape,
        );
        if muscle.rest.length.is_nan() || muscle.rest.length <= 10.0 * MIN_AXIS {
            return Err(file.invalid(&m.name, Problem::ZeroLengthMuscle(m.name.clone())));
        }
        muscles.push(muscle);
    }
    Ok(muscles)
}

fn build_stuffing(tree: &Tree, file: &Part<StuffingFile>) -> Result<Vec<Stuffing>> {
    let check = Checker { part: file };
    let mut out: Vec<Stuffing> = Vec::new();
    for s in &file.value.stuffings {
        if out.iter().any(|o| o.name == s.name) {
            return Err(file.duplicate("stuffing", &s.name));
        }
        if dropped(tree, file, &s.name, &[&s.segment]) {
            continue;
        }
        let segment = check.segment(tree, &s.segment)?;
        let ellipsoid =
            check.ellipsoid(&s.name, &format!("stuffing \"{}\"", s.name), &s.ellipsoid())?;
        out.push(Stuffing {
            name: s.name.clone(),
            segment,
            ellipsoid,
        });
    }
    Ok(out)
}
