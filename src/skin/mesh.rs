//! The Bevy mesh of a skin: built once when the animal spawns, then its
//! positions and normals rewritten in place every frame (§3.8's result).
//! A grown skin draws one vertex per point; a model's own mesh is drawn
//! through the model's own split vertices ([`Drawing`]), each taking its
//! welded point's position and normal, so seams never open.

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

/// How a skin is drawn through a model's own vertices.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Drawing {
    /// Per drawn vertex: its skin point.
    pub vertex_point: Vec<u32>,
    /// The model's triangles over the drawn vertices.
    pub triangles: Vec<[u32; 3]>,
    /// Per drawn vertex: its colour (linear RGBA), when the model has them.
    pub colors: Vec<[f32; 4]>,
    /// Per drawn vertex: its texture coordinates, when the model has them.
    pub uvs: Vec<[f32; 2]>,
    /// How many skin points it was made for.
    pub points: usize,
}

impl Drawing {
    /// Whether it draws `skin` (same points; every index in range).
    pub fn fits(&self, skin: &Skin) -> bool {
        self.points == skin.len()
            && self.vertex_point.iter().all(|&p| (p as usize) < skin.len())
            && self
                .triangles
                .iter()
                .flatten()
                .all(|&v| (v as usize) < self.vertex_point.len())
    }
}

/// The mesh of a skin drawn through a model's own vertices.
pub fn drawn_mesh(drawing: &Drawing, state: &SkinState) -> Mesh {
    let gather = |src: &[Vec3]| -> Vec<[f32; 3]> {
        drawing
            .vertex_point
            .iter()
            .map(|&p| src.get(p as usize).map_or([0.0; 3], |v| v.to_array()))
            .collect()
    };
    let mut mesh = Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::default(),
    )
    .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, gather(&state.positions))
    .with_inserted_attribute(Mesh::ATTRIBUTE_NORMAL, gather(&state.normals))
    .with_inserted_indices(Indices::U32(
        drawing.triangles.iter().flatten().copied().collect(),
    ));
    if drawing.uvs.len() == drawing.vertex_point.len() {
        mesh.insert_attribute(Mesh::ATTRIBUTE_UV_0, drawing.uvs.clone());
    }
    if drawing.colors.len() == drawing.vertex_point.len() {
        mesh.insert_attribute(Mesh::ATTRIBUTE_COLOR, drawing.colors.clone());
    }
    mesh
}

/// Copies the state's positions and normals into `mesh`'s own buffers (no
/// reallocation), through `drawing` when the skin has one; a buffer of
/// another length is left alone.
pub fn write_state(mesh: &mut Mesh, state: &SkinState, drawing: Option<&Drawing>) {
    for (attribute, src) in [
        (Mesh::ATTRIBUTE_POSITION, &state.positions),
        (Mesh::ATTRIBUTE_NORMAL, &state.normals),
    ] {
        let Some(VertexAttributeValues::Float32x3(dst)) = mesh.attribute_mut(attribute) else {
            continue;
        };
        match drawing {
            Some(d) if dst.len() == d.vertex_point.len() => {
                for (out, &p) in dst.iter_mut().zip(&d.vertex_point) {
                    if let Some(v) = src.get(p as usize) {
                        *out = v.to_array();
                    }
                }
            }
            None if dst.len() == src.len() => {
                for (d, s) in dst.iter_mut().zip(src) {
                    *d = s.to_array();
                }
            }
            _ => {}
        }
    }
}
