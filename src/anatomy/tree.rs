//! The segment tree and its rest geometry (paper §3, figure 1).

use bevy::math::{Isometry3d, Quat, Vec3};
use bevy::reflect::Reflect;

/// Index of a segment in its [`Tree`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord, Reflect)]
pub struct SegmentId(pub u32);

impl SegmentId {
    /// The index into [`Tree::segments`].
    pub fn index(self) -> usize {
        self.0 as usize
    }
}

/// One body segment (upper arm, hand, ...), with its own frame.
///
/// The frame's origin is the joint to the parent; its Z axis is the
/// segment's longitudinal axis (§3.2).
#[derive(Clone, Debug, PartialEq, Reflect)]
pub struct Segment {
    /// Unique name.
    pub name: String,
    /// The proximal segment; `None` for the root.
    pub parent: Option<SegmentId>,
    /// Distal segments.
    pub children: Vec<SegmentId>,
    /// The default transform of the segment frame to its parent's frame
    /// (for the root, to the animal frame): the rest geometry (§3).
    pub rest: Isometry3d,
    /// The segment frame in the animal frame, at rest.
    pub rest_world: Isometry3d,
    /// Longitudinal (Z) extent of the bounding box of the neighbouring
    /// joints and the tip: the default bone length (§3.2).
    pub length: f32,
    /// Z of the proximal end of that box, normally 0 (the joint).
    pub start: f32,
}

/// The segment tree: segments stored parents before children, so one pass
/// in order computes every frame.
#[derive(Clone, Debug, Default, PartialEq, Reflect)]
pub struct Tree {
    segments: Vec<Segment>,
}

/// The state transform of every joint (§3): each segment's rotation about
/// its joint from the rest orientation, in its rest frame. The root's entry
/// turns the whole animal about the root joint, and the root may also move
/// from its rest place (root motion: a model's own clips carry it).
#[derive(Clone, Debug, Default, PartialEq, Reflect)]
pub struct Pose {
    /// One rotation per segment, by [`SegmentId`].
    pub rotations: Vec<Quat>,
    /// The root joint's translation from its rest place, in the animal
    /// frame (metres; zero at rest).
    pub root_offset: Vec3,
}

impl Pose {
    /// The rest pose of `tree`: every joint at identity.
    pub fn rest(tree: &Tree) -> Self {
        Self {
            rotations: vec![Quat::IDENTITY; tree.len()],
            root_offset: Vec3::ZERO,
        }
    }

    /// The rotation of one joint.
    pub fn get(&self, id: SegmentId) -> Quat {
        self.rotations
            .get(id.index())
            .copied()
            .unwrap_or(Quat::IDENTITY)
    }

    /// Sets one joint's rotation (normalised; non-finite input is ignored).
    pub fn set(&mut self, id: SegmentId, rotation: Quat) {
        if let Some(r) = self.rotations.get_mut(id.index())
            && rotation.is_finite()
            && rotation.length_squared() > 1e-12
        {
            *r = rotation.normalize();
        }
    }
}

impl Tree {
    /// A tree of `segments` stored parents before children (every
    /// segment's parent has a smaller index); `None` when they are not.
    pub fn from_segments(segments: Vec<Segment>) -> Option<Tree> {
        let ordered = segments.iter().enumerate().all(|(i, s)| {
            s.parent.is_none_or(|p| p.index() < i)
                && s.children
                    .iter()
                    .all(|c| c.index() > i && c.index() < segments.len())
        });
        let one_root = segments.iter().filter(|s| s.parent.is_none()).count() == 1;
        (ordered && one_root).then_some(Tree { segments })
    }

    /// Number of segments.
    pub fn len(&self) -> usize {
        self.segments.len()
    }

    /// Whether the tree has no segment (never true for a built tree).
    pub fn is_empty(&self) -> bool {
        self.segments.is_empty()
    }

    /// All segments, parents before children.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// One segment.
    pub fn get(&self, id: SegmentId) -> &Segment {
        &self.segments[id.index()]
    }

    /// The segment called `name`.
    pub fn find(&self, name: &str) -> Option<SegmentId> {
        self.segments
            .iter()
            .position(|s| s.name == name)
            .map(|i| SegmentId(i as u32))
    }

    /// The root segment.
    pub fn root(&self) -> SegmentId {
        SegmentId(0)
    }

    /// Every joint, named by its distal segment: all segments but the root.
    pub fn joints(&self) -> impl Iterator<Item = SegmentId> + '_ {
        (1..self.segments.len()).map(|i| SegmentId(i as u32))
    }

    /// Whether `ancestor` is a proper ancestor of `id` (proximal to it).
    pub fn is_ancestor(&self, ancestor: SegmentId, id: SegmentId) -> bool {
        let mut at = self.get(id).parent;
        while let Some(p) = at {
            if p == ancestor {
                return true;
            }
            at = self.get(p).parent;
        }
        false
    }

    /// The frame of `id` in its parent's frame for a joint state: rest
    /// transform × state transform (§3).
    pub fn local_frame(&self, id: SegmentId, rotation: Quat) -> Isometry3d {
        let s = self.get(id);
        Isometry3d::new(s.rest.translation, s.rest.rotation * rotation)
    }

    /// [`Self::local_frame`] for `pose`: its rotation of `id`, and for the
    /// root its [`Pose::root_offset`] too.
    pub fn posed_local_frame(&self, id: SegmentId, pose: &Pose) -> Isometry3d {
        let mut f = self.local_frame(id, pose.get(id));
        if self.get(id).parent.is_none() && pose.root_offset.is_finite() {
            f.translation += bevy::math::Vec3A::from(pose.root_offset);
        }
        f
    }

    /// Every segment's frame in the animal frame for `pose`, into `out`
    /// (resized; no allocation once it has the capacity).
    pub fn frames(&self, pose: &Pose, out: &mut Vec<Isometry3d>) {
        out.clear();
        for (i, s) in self.segments.iter().enumerate() {
            let local = self.posed_local_frame(SegmentId(i as u32), pose);
            let frame = match s.parent {
                Some(p) => out[p.index()] * local,
                None => local,
            };
            out.push(frame);
        }
    }
}
