//! The baked skin: a binary file beside the skin part file holding the grown
//! skin (mesh, anchors, per-point and per-edge settings), so it loads
//! without regenerating and edits to it persist (§4.1: "a binary surface
//! file").
//!
//! Layout (little-endian): magic `FAUNASKN`, format version (u32), the hash
//! of the inputs it was grown from (u64), vertex count, triangle count and
//! half-edge count (u32 each), then per vertex its rest position (3 × f32),
//! anchor ellipsoid (u32), anchor (3 × f32), virtual anchor (3 × f32),
//! anchor length and anchor stiffness (f32 each); per triangle three u32;
//! per half-edge (in adjacency order) its stiffness (f32). Edges and rest
//! lengths are rebuilt from the triangles and rest positions.

use super::{Skin, SkinParams};
use crate::anatomy::{Anatomy, AnatomyState};
use bevy::math::Vec3;

const MAGIC: &[u8; 8] = b"FAUNASKN";
const VERSION: u32 = 1;

/// The revision of the way skins are grown, in the input hash: a skin
/// baked by an older way is stale and grown again. 2: handles cut by
/// growing the inside again from simple samples (`grow::separate`). 3:
/// edges flipped between the smoothing rounds (`grow::flip`).
pub const GROWTH_REVISION: u32 = 3;

/// A stable hash (FNV-1a) of everything a skin is grown from: the rest
/// ellipsoids, their tissues and the generation parameters. A baked skin
/// whose hash differs is stale and is grown again.
pub fn input_hash(anatomy: &Anatomy, params: &SkinParams) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for b in bytes {
            h ^= *b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    let state = AnatomyState::new(anatomy, &anatomy.rest_pose());
    for (e, t) in state.ellipsoids.iter().zip(anatomy.ellipsoid_tags()) {
        for f in e
            .axes
            .to_array()
            .into_iter()
            .chain(e.to_world.translation.to_array())
        {
            eat(&f.to_le_bytes());
        }
        for f in e.to_world.rotation.to_array() {
            eat(&f.to_le_bytes());
        }
        eat(&[t.tissue as u8]);
        // The segments decide what `separation` keeps apart.
        eat(&t.segment.0.to_le_bytes());
    }
    eat(&GROWTH_REVISION.to_le_bytes());
    eat(&params.resolution.to_le_bytes());
    eat(&params.filter_iterations.to_le_bytes());
    eat(&params.smoothing.to_le_bytes());
    eat(&params.separation.to_le_bytes());
    eat(&[params.free_limbs as u8]);
    for f in [
        params.decay,
        params.threshold,
        params.min_anchor_distance,
        params.edge_stiffness,
        params.anchor_stiffness,
    ] {
        eat(&f.to_le_bytes());
    }
    h
}

/// Encodes a skin and the hash of its inputs.
pub fn encode(skin: &Skin, hash: u64) -> Vec<u8> {
    let n = skin.len();
    let mut out =
        Vec::with_capacity(32 + n * 48 + skin.triangles.len() * 12 + skin.edge_stiffness.len() * 4);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&hash.to_le_bytes());
    for c in [n, skin.triangles.len(), skin.edge_stiffness.len()] {
        out.extend_from_slice(&(c as u32).to_le_bytes());
    }
    let v3 = |out: &mut Vec<u8>, v: Vec3| {
        for f in v.to_array() {
            out.extend_from_slice(&f.to_le_bytes());
        }
    };
    for i in 0..n {
        v3(&mut out, skin.rest_positions[i]);
        out.extend_from_slice(&skin.ellipsoid[i].to_le_bytes());
        v3(&mut out, skin.anchor[i]);
        v3(&mut out, skin.virtual_anchor[i]);
        out.extend_from_slice(&skin.anchor_length[i].to_le_bytes());
        out.extend_from_slice(&skin.anchor_stiffness[i].to_le_bytes());
    }
    for t in &skin.triangles {
        for i in t {
            out.extend_from_slice(&i.to_le_bytes());
        }
    }
    for k in &skin.edge_stiffness {
        out.extend_from_slice(&k.to_le_bytes());
    }
    out
}

/// What is wrong with a baked skin file ([`decode`]); the message names the
/// byte or the element.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum BakeError {
    /// The file ends before what its header promises.
    #[error("truncated at byte {0}")]
    Truncated(usize),
    /// A NaN or infinity where a number is stored.
    #[error("non-finite number at byte {0}")]
    NonFinite(usize),
    /// Not a baked bevy_fauna skin.
    #[error("not a baked bevy_fauna skin (bad magic)")]
    Magic,
    /// Baked by a version of the format this one does not read.
    #[error("unsupported baked skin version {0}")]
    Version(u32),
    /// The counts in the header do not match the file's length.
    #[error(
        "size mismatch: {vertices} vertices, {triangles} triangles and {half_edges} half-edges need {need} bytes, the file has {len}"
    )]
    Size {
        /// Vertices in the header.
        vertices: usize,
        /// Triangles in the header.
        triangles: usize,
        /// Half-edges in the header.
        half_edges: usize,
        /// The bytes those counts need.
        need: usize,
        /// The file's length.
        len: usize,
    },
    /// A vertex anchored to an ellipsoid the anatomy does not have.
    #[error("vertex {vertex} anchored to ellipsoid {ellipsoid}, but the anatomy has {ellipsoids}")]
    Ellipsoid {
        /// The vertex.
        vertex: usize,
        /// The ellipsoid it names.
        ellipsoid: u32,
        /// The anatomy's ellipsoid count.
        ellipsoids: usize,
    },
    /// A triangle naming a vertex past the last.
    #[error("triangle {0} has a vertex out of range")]
    Triangle(usize),
    /// A stiffness count that is not the triangles' half-edge count.
    #[error("{stored} half-edge stiffnesses for a mesh with {mesh} half-edges")]
    HalfEdges {
        /// Stiffnesses stored.
        stored: usize,
        /// Half-edges of the stored triangles.
        mesh: usize,
    },
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> Result<[u8; N], BakeError> {
        let end = self.at + N;
        let s = self
            .bytes
            .get(self.at..end)
            .ok_or(BakeError::Truncated(self.at))?;
        self.at = end;
        Ok(s.try_into().expect("slice of N bytes"))
    }
    fn u32(&mut self) -> Result<u32, BakeError> {
        Ok(u32::from_le_bytes(self.take()?))
    }
    fn f32(&mut self) -> Result<f32, BakeError> {
        let at = self.at;
        let f = f32::from_le_bytes(self.take()?);
        if f.is_finite() {
            Ok(f)
        } else {
            Err(BakeError::NonFinite(at))
        }
    }
    fn v3(&mut self) -> Result<Vec3, BakeError> {
        Ok(Vec3::new(self.f32()?, self.f32()?, self.f32()?))
    }
}

/// Decodes a baked skin for an anatomy with `ellipsoids` ellipsoids,
/// checking every count, index and number. Returns the skin and the hash it
/// was baked with.
///
/// # Errors
///
/// A [`BakeError`] for a file that is not a baked skin, of another version,
/// truncated or padded, with a non-finite number, or with an index out of
/// range (an ellipsoid the anatomy lacks, a vertex past the last).
pub fn decode(bytes: &[u8], ellipsoids: usize) -> Result<(Skin, u64), BakeError> {
    let mut r = Reader { bytes, at: 0 };
    if &r.take::<8>()? != MAGIC {
        return Err(BakeError::Magic);
    }
    let version = r.u32()?;
    if version != VERSION {
        return Err(BakeError::Version(version));
    }
    let hash = u64::from_le_bytes(r.take()?);
    let (n, t, h) = (r.u32()? as usize, r.u32()? as usize, r.u32()? as usize);
    let need = 32usize
        .saturating_add(n.saturating_mul(48))
        .saturating_add(t.saturating_mul(12))
        .saturating_add(h.saturating_mul(4));
    if need != bytes.len() {
        return Err(BakeError::Size {
            vertices: n,
            triangles: t,
            half_edges: h,
            need,
            len: bytes.len(),
        });
    }
    let mut skin = Skin::default();
    for _ in 0..n {
        skin.rest_positions.push(r.v3()?);
        let e = r.u32()?;
        if e as usize >= ellipsoids {
            return Err(BakeError::Ellipsoid {
                vertex: skin.ellipsoid.len(),
                ellipsoid: e,
                ellipsoids,
            });
        }
        skin.ellipsoid.push(e);
        skin.anchor.push(r.v3()?);
        skin.virtual_anchor.push(r.v3()?);
        skin.anchor_length.push(r.f32()?);
        skin.anchor_stiffness.push(r.f32()?);
    }
    for _ in 0..t {
        let tri = [r.u32()?, r.u32()?, r.u32()?];
        if tri.iter().any(|&i| i as usize >= n) {
            return Err(BakeError::Triangle(skin.triangles.len()));
        }
        skin.triangles.push(tri);
    }
    let mut k = Vec::with_capacity(h);
    for _ in 0..h {
        k.push(r.f32()?);
    }
    skin.rebuild_edges(1.0);
    if skin.edge_stiffness.len() != h {
        return Err(BakeError::HalfEdges {
            stored: h,
            mesh: skin.edge_stiffness.len(),
        });
    }
    skin.edge_stiffness = k;
    skin.changed();
    Ok((skin, hash))
}
