//! The Bevy mesh of a skin: built once when the animal spawns, then its
//! positions and normals rewritten in place every frame (§3.8's result).

use super::coat::Coat;
use super::{Skin, SkinState};
use bevy::asset::RenderAssetUsages;
use bevy::math::Vec3;
use bevy::mesh::{Indices, Mesh, PrimitiveTopology, VertexAttributeValues};

/// The skin mesh at its present state: positions, normals, UVs from the
/// anchor parameterisation, the coat as vertex colours, and the triangles.
pub fn skin_mesh(skin: &Skin, state: &SkinState, coat: Option<&Coat>) -> Mesh {
    let uv: Vec<[f32; 2]> = skin
        .anchor
        .iter()
        .map(|a| {
            let u = a.y.atan2(a.x) / std::f32::consts::TAU + 0.5;
            let v = a.z.clamp(-1.0, 1.0).acos() / std::f32::consts::PI;
            [u, v]
        })
        .collect();
    let mut mesh = Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::default(),
    )
    .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, arrays(&state.positions))
    .with_inserted_attribute(Mesh::ATTRIBUTE_NORMAL, arrays(&state.normals))
    .with_inserted_attribute(Mesh::ATTRIBUTE_UV_0, uv)
    .with_inserted_indices(Indices::U32(
        skin.triangles.iter().flatten().copied().collect(),
    ));
    if let Some(coat) = coat {
        mesh.insert_attribute(Mesh::ATTRIBUTE_COLOR, coat.colors(&skin.rest_positions));
    }
    mesh
}

fn arrays(v: &[Vec3]) -> Vec<[f32; 3]> {
    v.iter().map(|p| p.to_array()).collect()
}

/// Copies the state's positions and normals into `mesh`'s own buffers (no
/// reallocation); a buffer of another length is left alone.
pub fn write_state(mesh: &mut Mesh, state: &SkinState) {
    for (attribute, src) in [
        (Mesh::ATTRIBUTE_POSITION, &state.positions),
        (Mesh::ATTRIBUTE_NORMAL, &state.normals),
    ] {
        if let Some(VertexAttributeValues::Float32x3(dst)) = mesh.attribute_mut(attribute)
            && dst.len() == src.len()
        {
            for (d, s) in dst.iter_mut().zip(src) {
                *d = s.to_array();
            }
        }
    }
}
