//! Checks on what a glTF file says before it is read: the `gltf` crate's
//! readers trust their accessors (a `JOINTS_0` of floats reaches an
//! `unreachable!`, an accessor of no elements or one that runs past its
//! buffer makes them index out of bounds or overflow), so every accessor
//! this crate reads is checked here first, and the values read are bounded
//! (a vertex at 1e30 made the import run for minutes). Each failure is a
//! [`GltfError::Invalid`] that says which accessor, node or key is wrong.

use super::GltfError;
use gltf::accessor::{DataType, Dimensions};

/// The farthest a vertex, joint or translation may lie from the origin, in
/// the file's units (a million: a kilometre in millimetres).
pub const MAX_COORDINATE: f32 = 1e6;

pub use crate::animation::MAX_CLIP_SECONDS;

/// What a semantic's accessor may hold.
pub(super) type Kinds = &'static [(DataType, Dimensions)];

/// `POSITION`.
pub(super) const POSITIONS: Kinds = &[(DataType::F32, Dimensions::Vec3)];
/// `JOINTS_n`.
pub(super) const JOINTS: Kinds = &[
    (DataType::U8, Dimensions::Vec4),
    (DataType::U16, Dimensions::Vec4),
];
/// `WEIGHTS_n`.
pub(super) const WEIGHTS: Kinds = &[
    (DataType::F32, Dimensions::Vec4),
    (DataType::U8, Dimensions::Vec4),
    (DataType::U16, Dimensions::Vec4),
];
/// `TEXCOORD_n`.
pub(super) const TEX_COORDS: Kinds = &[
    (DataType::F32, Dimensions::Vec2),
    (DataType::U8, Dimensions::Vec2),
    (DataType::U16, Dimensions::Vec2),
];
/// A primitive's indices.
pub(super) const INDICES: Kinds = &[
    (DataType::U8, Dimensions::Scalar),
    (DataType::U16, Dimensions::Scalar),
    (DataType::U32, Dimensions::Scalar),
];
/// A skin's inverse bind matrices.
pub(super) const MATRICES: Kinds = &[(DataType::F32, Dimensions::Mat4)];
/// An animation sampler's key times.
pub(super) const TIMES: Kinds = &[(DataType::F32, Dimensions::Scalar)];
/// Translation and scale keys.
pub(super) const VECTORS: Kinds = &[(DataType::F32, Dimensions::Vec3)];
/// Rotation keys.
pub(super) const ROTATIONS: Kinds = &[
    (DataType::F32, Dimensions::Vec4),
    (DataType::I8, Dimensions::Vec4),
    (DataType::U8, Dimensions::Vec4),
    (DataType::I16, Dimensions::Vec4),
    (DataType::U16, Dimensions::Vec4),
];

/// An error about accessor `a` (read as `what`).
fn bad(a: &gltf::Accessor, what: &str, problem: String) -> GltfError {
    GltfError::Invalid(format!("accessor {} ({what}): {problem}", a.index()))
}

/// Whether `count` elements of `size` bytes, `stride` apart from `offset`,
/// fit in `length` bytes (in checked arithmetic: the file gives them all).
fn fits(offset: usize, stride: usize, count: usize, size: usize, length: usize) -> bool {
    count
        .checked_sub(1)
        .and_then(|last| last.checked_mul(stride))
        .and_then(|x| x.checked_add(offset))
        .and_then(|x| x.checked_add(size))
        .is_some_and(|end| end <= length)
}

/// The bytes of `view` in `buffers`, if the view lies inside its buffer.
fn view_length(view: &gltf::buffer::View, buffers: &[Vec<u8>]) -> Result<usize, String> {
    let buffer = buffers
        .get(view.buffer().index())
        .ok_or_else(|| format!("buffer view {} names a missing buffer", view.index()))?;
    let end = view.offset().checked_add(view.length());
    match end {
        Some(end) if end <= buffer.len() => Ok(view.length()),
        _ => Err(format!(
            "buffer view {} ({} bytes from {}) runs past its buffer of {} bytes",
            view.index(),
            view.length(),
            view.offset(),
            buffer.len()
        )),
    }
}

/// Checks that accessor `a`, read as `what`, holds one of `kinds` and lies
/// inside its buffers (sparse parts too), so the `gltf` crate's reader
/// neither panics nor reads out of bounds.
pub(super) fn accessor(
    a: &gltf::Accessor,
    what: &str,
    kinds: Kinds,
    buffers: &[Vec<u8>],
) -> Result<(), GltfError> {
    let (ty, dims) = (a.data_type(), a.dimensions());
    if !kinds.contains(&(ty, dims)) {
        let allowed: Vec<String> = kinds
            .iter()
            .map(|(t, d)| format!("{d:?} of {t:?}"))
            .collect();
        return Err(bad(
            a,
            what,
            format!(
                "holds {dims:?} of {ty:?}; it must be {}",
                allowed.join(" or ")
            ),
        ));
    }
    if a.count() == 0 {
        return Err(bad(a, what, "it has no elements".into()));
    }
    let size = a.size();
    if let Some(view) = a.view() {
        let length = view_length(&view, buffers).map_err(|e| bad(a, what, e))?;
        let stride = view.stride().unwrap_or(size);
        if stride < size {
            return Err(bad(
                a,
                what,
                format!("its stride of {stride} bytes is less than an element's {size}"),
            ));
        }
        if !fits(a.offset(), stride, a.count(), size, length) {
            return Err(bad(
                a,
                what,
                format!(
                    "{} elements of {size} bytes from byte {} run past its view of {length} bytes",
                    a.count(),
                    a.offset()
                ),
            ));
        }
    }
    if let Some(sparse) = a.sparse() {
        let indices = sparse.indices();
        let index_size = match indices.index_type() {
            gltf::accessor::sparse::IndexType::U8 => 1,
            gltf::accessor::sparse::IndexType::U16 => 2,
            gltf::accessor::sparse::IndexType::U32 => 4,
        };
        let count = sparse.count();
        let index_view = indices.view();
        let values = sparse.values();
        let value_view = values.view();
        let ok = count > 0
            && count <= a.count()
            && view_length(&index_view, buffers).is_ok_and(|l| {
                fits(
                    indices.offset(),
                    index_view.stride().unwrap_or(index_size),
                    count,
                    index_size,
                    l,
                )
            })
            && view_length(&value_view, buffers).is_ok_and(|l| {
                fits(
                    values.offset(),
                    value_view.stride().unwrap_or(size),
                    count,
                    size,
                    l,
                )
            });
        if !ok {
            return Err(bad(
                a,
                what,
                format!("its {count} sparse elements run past their views or its own count"),
            ));
        }
    }
    Ok(())
}

/// Checks `accessor` for each of `what`'s accessors that exist.
pub(super) fn each<'a>(
    accessors: impl IntoIterator<Item = Option<gltf::Accessor<'a>>>,
    what: &str,
    kinds: Kinds,
    buffers: &[Vec<u8>],
) -> Result<(), GltfError> {
    accessors
        .into_iter()
        .flatten()
        .try_for_each(|a| accessor(&a, what, kinds, buffers))
}

/// Checks a point (a vertex, a translation) is finite and within
/// [`MAX_COORDINATE`] of the origin; `what` names it.
pub(super) fn coordinate(
    p: bevy::math::Vec3,
    what: impl FnOnce() -> String,
) -> Result<(), GltfError> {
    if p.is_finite() && p.abs().max_element() <= MAX_COORDINATE {
        Ok(())
    } else {
        Err(GltfError::Invalid(format!(
            "{} is at {p}: not finite or more than {MAX_COORDINATE} from the origin",
            what()
        )))
    }
}

/// Every animation channel targets a node of the file. (The `gltf` crate
/// checks a channel's sampler but not its node, and panics reading a
/// channel whose node is not there.)
pub(super) fn animation_targets(doc: &gltf::Document) -> Result<(), GltfError> {
    let json = doc.as_json();
    for (a, animation) in json.animations.iter().enumerate() {
        for (c, channel) in animation.channels.iter().enumerate() {
            let node = channel.target.node.value();
            if node >= json.nodes.len() {
                return Err(GltfError::Invalid(format!(
                    "animation {a} channel {c} targets node {node}, and the file has {} nodes",
                    json.nodes.len()
                )));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bounds check in checked arithmetic: what fits, what runs one
    /// byte past, what overflows, no element.
    #[test]
    fn fits_is_exact_and_never_overflows() {
        assert!(fits(0, 12, 10, 12, 120));
        assert!(!fits(0, 12, 10, 12, 119));
        assert!(fits(4, 16, 2, 12, 32));
        assert!(!fits(5, 16, 2, 12, 32));
        assert!(!fits(usize::MAX, 1, 1, 1, usize::MAX));
        assert!(!fits(0, usize::MAX, 3, 4, usize::MAX));
        assert!(!fits(0, 4, 0, 4, 100));
    }
}
