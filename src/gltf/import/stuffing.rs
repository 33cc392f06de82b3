//! The stuffing phase: one to a few ellipsoids fitted by principal axes to
//! each segment's own vertices (those whose strongest weight is its joint),
//! in the segment's frame.

use super::{ImportOptions, degrees, v3};
use crate::ellipsoid::symmetric_eigen;
use crate::parts::StuffingEntry;
use bevy::math::{Isometry3d, Mat3, Quat, Vec3};
use std::collections::HashMap;

/// The stuffing of every segment: `tree_joint[i]` is segment `i`'s joint,
/// `frames[i]` its rest frame, `own` each joint's vertices.
pub(super) fn fit(
    tree_joint: &[usize],
    frames: &[Isometry3d],
    own: &HashMap<usize, Vec<Vec3>>,
    options: &ImportOptions,
    seg_name: &dyn Fn(usize) -> String,
) -> Vec<StuffingEntry> {
    let mut stuffings = Vec::new();
    for (i, &j) in tree_joint.iter().enumerate() {
        let Some(pts) = own.get(&j) else { continue };
        let to_local = frames[i].inverse();
        let local: Vec<Vec3> = pts
            .iter()
            .map(|p| Vec3::from(to_local.transform_point(*p)))
            .collect();
        for (k, (center, axes, rotation)) in fit_stuffing(&local, options.max_stuffing_per_segment)
            .into_iter()
            .enumerate()
        {
            stuffings.push(StuffingEntry {
                name: format!("{}_flesh{}", seg_name(j), k + 1),
                segment: seg_name(j),
                center: v3(center),
                axes: v3(axes.max(Vec3::splat(2e-4))),
                rotate: v3(degrees(rotation)),
            });
        }
    }
    stuffings
}

/// One stuffing ellipsoid fitted to points (in a segment frame): centre at
/// their mean, axes along their principal directions, each semi-axis the
/// 90th percentile of the points' distance from the centre along it (exact
/// for points on an ellipsoid, robust to a few strays).
fn fit_ellipsoid(points: &[Vec3]) -> Option<(Vec3, Vec3, Quat)> {
    if points.len() < 4 {
        return None;
    }
    let n = points.len() as f32;
    let mean = points.iter().copied().sum::<Vec3>() / n;
    let mut c = Mat3::ZERO;
    for p in points {
        let d = *p - mean;
        c += Mat3::from_cols(d * d.x, d * d.y, d * d.z);
    }
    let (_, axes) = symmetric_eigen(c * (1.0 / n));
    let mut extent = [0.0f32; 3];
    for (k, e) in extent.iter_mut().enumerate() {
        let dir = axes.col(k);
        let mut d: Vec<f32> = points.iter().map(|p| (*p - mean).dot(dir).abs()).collect();
        d.sort_by(f32::total_cmp);
        *e = d[((d.len() - 1) as f32 * 0.9) as usize];
    }
    let largest = extent[0].max(extent[1]).max(extent[2]);
    if !(largest.is_finite() && largest > 1e-4) {
        return None;
    }
    // Flat point sets (one side of a segment) still get some thickness.
    let a = Vec3::from(extent).max(Vec3::splat(largest * 0.15));
    let rotation = Quat::from_mat3(&axes).normalize();
    Some((mean, a, rotation))
}

/// Splits points along their main principal axis into up to `max` slabs
/// when they are long and thin, and fits one ellipsoid to each.
fn fit_stuffing(points: &[Vec3], max: usize) -> Vec<(Vec3, Vec3, Quat)> {
    let Some((center, axes, rotation)) = fit_ellipsoid(points) else {
        return Vec::new();
    };
    let sorted = {
        let mut a = [axes.x, axes.y, axes.z];
        a.sort_by(|x, y| y.total_cmp(x));
        a
    };
    let slabs = ((sorted[0] / sorted[1].max(1e-6)).round() as usize).clamp(1, max.max(1));
    if slabs == 1 || points.len() < 30 * slabs {
        return vec![(center, axes, rotation)];
    }
    let main = rotation * Vec3::X;
    let mut by: Vec<(f32, Vec3)> = points
        .iter()
        .map(|p| ((*p - center).dot(main), *p))
        .collect();
    by.sort_by(|a, b| a.0.total_cmp(&b.0));
    by.chunks(by.len().div_ceil(slabs))
        .filter_map(|chunk| {
            let pts: Vec<Vec3> = chunk.iter().map(|(_, p)| *p).collect();
            fit_ellipsoid(&pts)
        })
        .collect()
}
