//! The model → file direction: a built anatomy as explicit part-file
//! entries (defaults baked in), for saving an edited animal.

use crate::anatomy::Anatomy;
use crate::ellipsoid::Ellipsoid;
use crate::parts::{
    Attachment, BoneEntry, BonesFile, Defaults, EllipsoidEntry, MuscleEntry, MusclesFile,
    StuffingEntry, StuffingFile, V3,
};
use bevy::math::{EulerRot, Isometry3d, Quat, Vec3};

fn v(v: impl Into<Vec3>) -> V3 {
    let v = v.into();
    // Rounded to 0.1 µm: keeps saved files readable, far below any use.
    let r = |x: f32| (x as f64 * 1e7).round() as f32 / 1e7;
    (r(v.x), r(v.y), r(v.z))
}

fn degrees(q: Quat) -> V3 {
    let (x, y, z) = q.to_euler(EulerRot::XYZ);
    let r = |a: f32| ((a.to_degrees() as f64) * 1e4).round() as f32 / 1e4;
    (r(x), r(y), r(z))
}

fn entry(e: &Ellipsoid) -> EllipsoidEntry {
    EllipsoidEntry {
        center: v(e.frame.translation),
        axes: v(e.axes),
        rotate: degrees(e.frame.rotation),
    }
}

fn frame_parts(f: &Isometry3d) -> (V3, V3) {
    (v(f.translation), degrees(f.rotation))
}

impl From<&Anatomy> for BonesFile {
    /// The bones as a bones file with every bone listed explicitly
    /// (defaults baked in).
    fn from(a: &Anatomy) -> Self {
        BonesFile {
            base: None,
            remove: Vec::new(),
            defaults: Defaults::None,
            bones: a
                .bones
                .iter()
                .map(|b| {
                    let (at, rotate) = frame_parts(&b.frame);
                    BoneEntry {
                        name: b.name.clone(),
                        segment: a.tree.get(b.segment).name.clone(),
                        at,
                        rotate,
                        ellipsoids: b.ellipsoids.iter().map(entry).collect(),
                    }
                })
                .collect(),
        }
    }
}

impl From<&Anatomy> for MusclesFile {
    /// The muscles as a muscles file with every muscle listed explicitly.
    fn from(a: &Anatomy) -> Self {
        MusclesFile {
            base: None,
            remove: Vec::new(),
            defaults: Defaults::None,
            muscles: a
                .muscles
                .iter()
                .map(|m| MuscleEntry {
                    name: m.name.clone(),
                    origin: Attachment {
                        segment: a.tree.get(m.origin_segment).name.clone(),
                        point: v(m.origin),
                    },
                    insertion: Attachment {
                        segment: a.tree.get(m.insertion_segment).name.clone(),
                        point: v(m.insertion),
                    },
                    shape: m.shape,
                })
                .collect(),
        }
    }
}

impl From<&Anatomy> for StuffingFile {
    /// The stuffing as a stuffing file.
    fn from(a: &Anatomy) -> Self {
        StuffingFile {
            base: None,
            remove: Vec::new(),
            stuffings: a
                .stuffings
                .iter()
                .map(|s| {
                    let e = entry(&s.ellipsoid);
                    StuffingEntry {
                        name: s.name.clone(),
                        segment: a.tree.get(s.segment).name.clone(),
                        center: e.center,
                        axes: e.axes,
                        rotate: e.rotate,
                    }
                })
                .collect(),
        }
    }
}
