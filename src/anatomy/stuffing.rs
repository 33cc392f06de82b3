//! Stuffing (paper §3.2): soft tissue shaping the body, and features such
//! as ears, nose and eyes; one ellipsoid in its segment frame.

use super::tree::SegmentId;
use crate::ellipsoid::Ellipsoid;
use bevy::reflect::Reflect;

/// One stuffing ellipsoid.
#[derive(Clone, Debug, PartialEq, Reflect)]
pub struct Stuffing {
    /// Unique name.
    pub name: String,
    /// The segment it belongs to.
    pub segment: SegmentId,
    /// The ellipsoid, placed directly in the segment frame.
    pub ellipsoid: Ellipsoid,
}
