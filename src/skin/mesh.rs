//! The Bevy mesh of a skin: built once when the animal spawns, then its
//! positions and normals rewritten in place every frame (§3.8's result).
//! A grown skin draws one vertex per point; a model's own mesh is drawn
//! through the model's own split vertices ([`Drawing`]), each taking its
//! welded point's position and normal, so seams never open.
//!
//! What a frame costs the GPU side: Bevy 0.19 re-extracts a modified
//! `Mesh` whole, and its mesh allocator frees the old allocation and
//! uploads every attribute and the indices again (a TODO in
//! `bevy_render`'s `mesh/allocator.rs` says so); there is no way through
//! the `Mesh` asset to send only the positions and normals that changed.
//! So the mesh is kept small: 16-bit indices wherever the vertices fit
//! ([`indices`]), which is every shipped animal; [`upload_bytes`] is the
//! size sent per frame.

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
    .with_inserted_indices(indices(&skin.triangles, skin.len()));
    if let Some(coat) = coat {
        mesh.insert_attribute(Mesh::ATTRIBUTE_COLOR, coat.colors(&skin.rest_positions));
    }
    mesh
}

/// The triangles as an index buffer over `vertices` vertices: 16-bit
/// where they all fit, half the bytes re-sent every frame (see the module
/// doc), else 32-bit.
pub fn indices(triangles: &[[u32; 3]], vertices: usize) -> Indices {
    let corners = triangles.iter().flatten().copied();
    if vertices <= usize::from(u16::MAX) + 1 {
        Indices::U16(corners.map(|v| v as u16).collect())
    } else {
        Indices::U32(corners.collect())
    }
}

/// The bytes Bevy 0.19 uploads for `mesh` each time it is modified (every
/// frame for a moving skin): every attribute of every vertex, and the
/// indices. The formula of its `RenderMesh::byte_len`.
pub fn upload_bytes(mesh: &Mesh) -> usize {
    let vertex: usize = mesh
        .attributes()
        .map(|(attribute, _)| attribute.format.size() as usize)
        .sum();
    let indices = match mesh.indices() {
        Some(Indices::U16(i)) => 2 * i.len(),
        Some(Indices::U32(i)) => 4 * i.len(),
        None => 0,
    };
    vertex * mesh.count_vertices() + indices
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
        let mut dst = vec![[0.0; 3]; drawing.vertex_point.len()];
        gather_into(&mut dst, src, Some(drawing));
        dst
    };
    let mut mesh = Mesh::new(
        PrimitiveTopology::TriangleList,
        RenderAssetUsages::default(),
    )
    .with_inserted_attribute(Mesh::ATTRIBUTE_POSITION, gather(&state.positions))
    .with_inserted_attribute(Mesh::ATTRIBUTE_NORMAL, gather(&state.normals))
    .with_inserted_indices(indices(&drawing.triangles, drawing.vertex_point.len()));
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
        if dst.len() == drawn_len(src, drawing) {
            gather_into(dst, src, drawing);
        }
    }
}

/// How many vertices draw `points` through `drawing` (one a point without).
fn drawn_len(points: &[Vec3], drawing: Option<&Drawing>) -> usize {
    drawing.map_or(points.len(), |d| d.vertex_point.len())
}

/// Per drawn vertex, its point's value from `src` (`dst` as long as
/// [`drawn_len`]); a point out of range leaves its vertex as it was.
fn gather_into(dst: &mut [[f32; 3]], src: &[Vec3], drawing: Option<&Drawing>) {
    match drawing {
        Some(d) => {
            for (out, &p) in dst.iter_mut().zip(&d.vertex_point) {
                if let Some(v) = src.get(p as usize) {
                    *out = v.to_array();
                }
            }
        }
        None => {
            for (out, v) in dst.iter_mut().zip(src) {
                *out = v.to_array();
            }
        }
    }
}

/// A skin's next mesh positions and normals, gathered on every core (a
/// system per skin, after everything that moves the points) and then
/// swapped into the mesh's own buffers by the one system that may touch
/// `Assets<Mesh>`: that system moves two buffers a skin instead of copying
/// them (a herd of a hundred cats copied 14 MB on one thread, 1.6 ms a
/// frame). The buffers the mesh gives back are refilled next frame.
#[derive(Clone, Debug, Default)]
pub struct MeshVertices {
    positions: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    filled: bool,
}

impl MeshVertices {
    /// Gathers the state's positions and normals, through `drawing` when the
    /// skin has one (a point out of range keeps what the buffer held).
    pub fn fill(&mut self, state: &SkinState, drawing: Option<&Drawing>) {
        for (dst, src) in [
            (&mut self.positions, &state.positions),
            (&mut self.normals, &state.normals),
        ] {
            dst.resize(drawn_len(src, drawing), [0.0; 3]);
            gather_into(dst, src, drawing);
        }
        self.filled = true;
    }

    /// Whether [`Self::fill`] ran since the last [`Self::swap_into`].
    pub fn is_filled(&self) -> bool {
        self.filled
    }

    /// Swaps the filled buffers with `mesh`'s positions and normals; false
    /// (and the mesh untouched) when nothing was filled or the mesh's
    /// buffers are not Float32x3 of the same length.
    pub fn swap_into(&mut self, mesh: &mut Mesh) -> bool {
        let fits = |mesh: &Mesh, attribute, len| {
            matches!(mesh.attribute(attribute),
                Some(VertexAttributeValues::Float32x3(v)) if v.len() == len)
        };
        if !self.filled
            || !fits(mesh, Mesh::ATTRIBUTE_POSITION, self.positions.len())
            || !fits(mesh, Mesh::ATTRIBUTE_NORMAL, self.normals.len())
        {
            return false;
        }
        for (attribute, mine) in [
            (Mesh::ATTRIBUTE_POSITION, &mut self.positions),
            (Mesh::ATTRIBUTE_NORMAL, &mut self.normals),
        ] {
            if let Some(VertexAttributeValues::Float32x3(theirs)) = mesh.attribute_mut(attribute) {
                std::mem::swap(theirs, mine);
            }
        }
        self.filled = false;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skin::bind::{BindMesh, bind};
    use crate::test_util::two_armed;

    /// 16-bit indices up to 65,536 vertices, the same triangles either
    /// way; 32-bit beyond.
    #[test]
    fn indices_are_16_bit_where_the_vertices_fit() {
        let triangles = [[0, 1, 2], [2, 1, 65_535]];
        match indices(&triangles, 65_536) {
            Indices::U16(i) => assert_eq!(i, [0, 1, 2, 2, 1, 65_535]),
            other => panic!("{other:?}"),
        }
        let far = [[0, 1, 65_536]];
        match indices(&far, 65_537) {
            Indices::U32(i) => assert_eq!(i, [0, 1, 65_536]),
            other => panic!("{other:?}"),
        }
    }

    /// A drawing carries the model's UVs and colours per drawn vertex, and
    /// every frame writes each split vertex from its point.
    #[test]
    fn a_drawing_draws_split_vertices_from_their_points() {
        let a = two_armed();
        // A tetrahedron around the body, its first corner split in two (a
        // UV seam): 5 vertices, 4 points.
        let c = Vec3::from(a.tree.get(a.tree.root()).rest_world.translation);
        let corners = [Vec3::X, Vec3::Y, Vec3::Z, -Vec3::ONE].map(|v| c + v * 0.3);
        let positions = vec![corners[0], corners[1], corners[2], corners[3], corners[0]];
        let triangles = vec![[0, 2, 1], [4, 1, 3], [1, 2, 3], [2, 0, 3]];
        let root = a.tree.root().0;
        let mesh = BindMesh {
            positions,
            triangles: triangles.clone(),
            weights: vec![[(root, 1.0), (0, 0.0), (0, 0.0), (0, 0.0)]; 5],
            ..Default::default()
        };
        let bound = bind(&a, &mesh, 1.0, 1.0).unwrap();
        assert_eq!(bound.skin.len(), 4);
        let drawing = Drawing {
            vertex_point: bound.vertex_point.clone(),
            triangles,
            colors: vec![[1.0, 0.0, 0.0, 1.0]; 5],
            uvs: (0..5).map(|i| [i as f32 * 0.25, 1.0]).collect(),
            points: bound.skin.len(),
        };
        assert!(drawing.fits(&bound.skin));
        let mut state = SkinState::new(&bound.skin, &a);
        let mut m = drawn_mesh(&drawing, &state);
        assert_eq!(m.count_vertices(), 5);
        match m.attribute(Mesh::ATTRIBUTE_UV_0) {
            Some(VertexAttributeValues::Float32x2(uv)) => assert_eq!(uv[4], [1.0, 1.0]),
            other => panic!("{other:?}"),
        }
        assert!(m.attribute(Mesh::ATTRIBUTE_COLOR).is_some());
        // Move the points; both copies of the split corner follow it.
        for p in &mut state.positions {
            *p += Vec3::X;
        }
        write_state(&mut m, &state, Some(&drawing));
        match m.attribute(Mesh::ATTRIBUTE_POSITION) {
            Some(VertexAttributeValues::Float32x3(p)) => {
                assert_eq!(p[0], p[4], "the seam stays shut");
                assert_eq!(Vec3::from(p[0]), corners[0] + Vec3::X);
            }
            other => panic!("{other:?}"),
        }
        // 16-bit indices: 5 vertices × (position, normal, UV, colour) and
        // 12 corners.
        assert!(matches!(m.indices(), Some(Indices::U16(_))));
        assert_eq!(upload_bytes(&m), 5 * (12 + 12 + 8 + 16) + 12 * 2);
        // A drawing made for another skin does not fit it.
        assert!(
            !Drawing {
                points: 3,
                ..drawing.clone()
            }
            .fits(&bound.skin)
        );
        // The buffers gathered per skin and swapped in give the
        // mesh what the copy gave it, frame after frame (the buffers the
        // mesh hands back are refilled whole).
        let mut out = MeshVertices::default();
        let mut swapped = m.clone();
        for step in 0..3 {
            for p in &mut state.positions {
                *p += Vec3::Y * step as f32;
            }
            write_state(&mut m, &state, Some(&drawing));
            assert!(!out.swap_into(&mut swapped), "nothing filled yet");
            out.fill(&state, Some(&drawing));
            assert!(out.is_filled());
            assert!(out.swap_into(&mut swapped));
            assert!(!out.is_filled());
            for attribute in [Mesh::ATTRIBUTE_POSITION, Mesh::ATTRIBUTE_NORMAL] {
                assert_eq!(
                    format!("{:?}", swapped.attribute(attribute)),
                    format!("{:?}", m.attribute(attribute))
                );
            }
        }
        // A mesh of another vertex count is left alone.
        let grown = skin_mesh(&bound.skin, &state, None);
        out.fill(&state, Some(&drawing));
        let mut other = grown.clone();
        assert!(!out.swap_into(&mut other));
        assert_eq!(
            format!("{:?}", other.attribute(Mesh::ATTRIBUTE_POSITION)),
            format!("{:?}", grown.attribute(Mesh::ATTRIBUTE_POSITION))
        );
        // Without a drawing, one vertex per point.
        out.fill(&state, None);
        assert!(out.swap_into(&mut other));
        match other.attribute(Mesh::ATTRIBUTE_POSITION) {
            Some(VertexAttributeValues::Float32x3(p)) => {
                assert_eq!(p.len(), state.positions.len());
                assert_eq!(Vec3::from(p[1]), state.positions[1]);
            }
            other => panic!("{other:?}"),
        }
    }
}
