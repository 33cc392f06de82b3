//! `fauna inspect`: counts, checks and the muscle sweep of an animal; its
//! skin grown afresh so the timings are real.

use crate::load;
use bevy_fauna::anatomy::sweep_muscles;
use serde_json::json;

/// Counts, checks and the muscle sweep.
#[derive(clap::Args)]
pub struct Args {
    /// The animal's spec file.
    #[arg(value_name = "SPEC.animal.ron")]
    pub spec: String,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Runs the command.
pub fn run(args: &Args) -> crate::Result<()> {
    let spec = args.spec.as_str();
    let (parts, a) = load(spec)?;
    let (drift, span) = sweep_muscles(&a);
    // Grown afresh (not read from the baked file) so the timings are real.
    let skin = match &parts.skin {
        Some(file) => {
            let (skin, mut stats) = file.value.grow(&a, file, parts.fit_target.as_ref())?;
            bevy_fauna::skin::diagnose(&a, &skin, &mut stats);
            Some((skin, stats))
        }
        None => None,
    };
    let default_bones = a.bones.iter().filter(|b| b.is_default).count();
    let default_muscles = a.muscles.iter().filter(|m| m.is_default).count();
    if args.json {
        // What the plugin's skin mesh sends to the GPU every frame.
        let coat = parts.skin.as_ref().and_then(|f| f.value.coat.as_ref());
        let upload = skin.as_ref().map(|(skin, _)| {
            let state = bevy_fauna::skin::SkinState::new(skin, &a);
            bevy_fauna::skin::mesh::upload_bytes(&bevy_fauna::skin::mesh::skin_mesh(
                skin, &state, coat,
            ))
        });
        let dihedral = skin.as_ref().map_or((0.0, 0.0), |(skin, _)| {
            bevy_fauna::skin::topology::dihedral_angles(&skin.rest_positions, &skin.triangles)
        });
        let out = json!({
            "name": a.name,
            "segments": a.tree.len(),
            "joints": a.tree.joints().count(),
            "bones": a.bones.len(),
            "muscles": a.muscles.len(),
            "stuffings": a.stuffings.len(),
            "ellipsoids": a.ellipsoid_count(),
            "default_bones": default_bones,
            "default_muscles": default_muscles,
            "muscle_volume_drift": drift,
            "muscle_span_error": span,
            "skin": skin.as_ref().map(|(skin, st)| json!({
                "vertices": skin.len(),
                "triangles": skin.triangles.len(),
                "edges": st.topology.edges.len(),
                "boundary_edges": st.topology.boundary_edges,
                "nonmanifold_edges": st.topology.nonmanifold_edges,
                "misoriented_edges": st.topology.misoriented_edges,
                "degenerate_triangles": st.topology.degenerate_triangles,
                "euler": st.topology.euler(skin.len(), skin.triangles.len()),
                "dihedral_mean_deg": dihedral.0,
                "dihedral_p95_deg": dihedral.1,
                "smoothing": parts.skin.as_ref().map(|f| f.value.params.smoothing),
                "separation": parts.skin.as_ref().map(|f| f.value.params.separation),
                "free_limbs": parts.skin.as_ref().map(|f| f.value.params.free_limbs),
                "separated_samples": st.separated_samples,
                "separated_pairs": st.separated_pairs.iter().map(|p| p.map(|s| a.tree.segments()[s as usize].name.clone())).collect::<Vec<_>>(),
                "resolution": st.resolution.to_array(),
                "filter_iterations": parts.skin.as_ref().map(|f| f.value.params.filter_iterations),
                "build_ms": st.build_ms,
                "voxelize_ms": st.voxelize_ms,
                "filter_ms": st.filter_ms,
                "separate_ms": st.separate_ms,
                "extract_ms": st.extract_ms,
                "anchor_ms": st.anchor_ms,
                "max_closest_point_error": st.max_closest_point_error,
                "pushed_points": st.pushed_points,
                "inside_points": st.inside_points,
                "dropped_specks": st.dropped_specks,
                "flipped_edges": st.flipped_edges,
                "fitted_points": st.fitted_points,
                "fit_ms": st.fit_ms,
                "adaptive": parts.skin.as_ref().map(|f| f.value.params.adaptive),
                "adapt_splits": st.adapted.splits,
                "adapt_collapses": st.adapted.collapses,
                "adapt_ms": st.adapt_ms,
                "inside_bone_points": st.inside_bone_points,
                "mesh_upload_bytes": upload,
            })),
        });
        out!("{out}");
    } else {
        out!("{} ({spec})", a.name);
        out!(
            "  segments    {:>5}  ({} joints)",
            a.tree.len(),
            a.tree.joints().count()
        );
        out!(
            "  bones       {:>5}  ({default_bones} default)",
            a.bones.len()
        );
        out!(
            "  muscles     {:>5}  ({default_muscles} default)",
            a.muscles.len()
        );
        out!("  stuffings   {:>5}", a.stuffings.len());
        out!("  ellipsoids  {:>5}", a.ellipsoid_count());
        let ok = |x: f32| if x < 1e-5 { "ok" } else { "TOO LARGE" };
        out!("  muscle sweep, every joint through ±90° about each axis:");
        out!("    volume drift {drift:.2e} ({})", ok(drift));
        out!("    span error   {span:.2e} ({})", ok(span));
        if let Some((skin, st)) = &skin {
            let t = &st.topology;
            let closed = if t.is_closed_manifold() {
                "closed"
            } else {
                "NOT CLOSED"
            };
            out!(
                "  skin        {:>5} vertices, {} triangles, {} edges, euler {} ({closed})",
                skin.len(),
                skin.triangles.len(),
                t.edges.len(),
                t.euler(skin.len(), skin.triangles.len())
            );
            let r = st.resolution;
            out!(
                "    volume {}×{}×{}; built in {:.1} ms (voxelize {:.1}, filter {:.1}, extract {:.1}, anchor {:.1})",
                r.x,
                r.y,
                r.z,
                st.build_ms,
                st.voxelize_ms,
                st.filter_ms,
                st.extract_ms,
                st.anchor_ms
            );
            out!(
                "    anchors: closest-point error {:.1e}, {} pushed out, {} left inside",
                st.max_closest_point_error,
                st.pushed_points,
                st.inside_points
            );
        }
    }
    Ok(())
}
