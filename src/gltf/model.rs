//! A rigged glTF model read into plain arrays: the node hierarchy with its
//! rest transforms, the skin's joints, the skinned mesh in its rest pose and
//! the animation channels, sampled as glTF defines them.

use super::GltfError;
use super::validate;
use base64::Engine;
use bevy::math::{Affine3A, Mat4, Quat, Vec3, Vec4};
use std::path::Path;

/// One node: its name, parent and rest transform (the file's TRS).
#[derive(Clone, Debug)]
pub struct Node {
    /// The node's name (`node<i>` when it has none).
    pub name: String,
    /// Parent node index.
    pub parent: Option<usize>,
    /// Rest translation, rotation and scale relative to the parent.
    pub trs: (Vec3, Quat, Vec3),
}

/// How an animation channel interpolates between keys.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interpolation {
    /// Hold the previous key.
    Step,
    /// Linear (spherical for rotations).
    Linear,
    /// Cubic Hermite with in- and out-tangents per key.
    CubicSpline,
}

/// Which part of a node's transform a channel animates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Path3 {
    /// Translation.
    Translation,
    /// Rotation (quaternion values as `Vec4`).
    Rotation,
    /// Scale.
    Scale,
}

/// One animation channel.
#[derive(Clone, Debug)]
pub struct Channel {
    /// The animated node.
    pub node: usize,
    /// Which part of its transform.
    pub path: Path3,
    /// Interpolation.
    pub interpolation: Interpolation,
    /// Key times (seconds, increasing).
    pub times: Vec<f32>,
    /// Values (for cubic splines: in-tangent, value, out-tangent per key).
    pub values: Vec<Vec4>,
}

/// One animation.
#[derive(Clone, Debug)]
pub struct Animation {
    /// The clip's name (`clip<i>` when it has none).
    pub name: String,
    /// Its channels.
    pub channels: Vec<Channel>,
    /// The last key time.
    pub duration: f32,
}

/// A material of the model's skinned mesh (glTF's metallic-roughness
/// model); textures name entries of [`Model::images`].
#[derive(Clone, Debug, PartialEq)]
pub struct ModelMaterial {
    /// Its name in the file (`material<i>` when it has none).
    pub name: String,
    /// Base colour factor, linear RGBA.
    pub base_color: [f32; 4],
    /// Base colour texture (sRGB).
    pub base_color_texture: Option<usize>,
    /// Metallic and roughness factors.
    pub metallic: f32,
    /// See `metallic`.
    pub roughness: f32,
    /// Metallic (blue) and roughness (green) texture (linear).
    pub metallic_roughness_texture: Option<usize>,
    /// Tangent-space normal map (linear).
    pub normal_texture: Option<usize>,
    /// Emissive factor, linear RGB.
    pub emissive: [f32; 3],
    /// Both faces drawn.
    pub double_sided: bool,
    /// Alpha-blended (`BLEND`) rather than opaque.
    pub blend: bool,
}

/// An image a material uses: a file beside the model, or bytes the model
/// carries (a buffer view or a `data:` URI).
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum ModelImage {
    /// A file, by its URI relative to the model.
    File(String),
    /// Encoded image bytes and their MIME type (may be empty).
    Embedded {
        /// The encoded bytes (PNG, JPEG, ...).
        bytes: Vec<u8>,
        /// e.g. `image/png`.
        mime: String,
    },
}

/// A rigged model.
#[derive(Clone, Debug)]
pub struct Model {
    /// Every node of the file.
    pub nodes: Vec<Node>,
    /// The skin's joints (node indices).
    pub joints: Vec<usize>,
    /// Per joint: its inverse bind matrix.
    pub inverse_bind: Vec<Mat4>,
    /// The skinned mesh in the rest pose, in the model's world frame.
    pub positions: Vec<Vec3>,
    /// Per vertex: up to four (joint index into `joints`, weight).
    pub weights: Vec<[(u16, f32); 4]>,
    /// Triangles over `positions`.
    pub triangles: Vec<[u32; 3]>,
    /// Per vertex: its material's base colour (linear RGB).
    pub colors: Vec<Vec3>,
    /// Per vertex: its texture coordinates (`TEXCOORD_0`; zero where a
    /// primitive has none); empty when no primitive has them.
    pub uvs: Vec<[f32; 2]>,
    /// The animations.
    pub animations: Vec<Animation>,
    /// The materials of the skinned primitives, in order of first use.
    pub materials: Vec<ModelMaterial>,
    /// Per vertex: carried rigidly by its one joint rather than blended (a
    /// part with no skin weight: a mesh node under a joint, such as eyes or
    /// a collar, or a skinned vertex whose weights are all zero).
    pub rigid: Vec<bool>,
    /// Every image of the file (textures name them by index).
    pub images: Vec<ModelImage>,
}

/// A primitive's triangles (its indices, or its vertices in threes),
/// offset by `base`; a triangle naming a vertex past `count` is dropped.
fn push_triangles(
    out: &mut Vec<[u32; 3]>,
    indices: Option<gltf::mesh::util::ReadIndices<'_>>,
    base: u32,
    count: usize,
) {
    let n = count as u32;
    let idx: Vec<u32> = match indices {
        Some(i) => i.into_u32().collect(),
        None => (0..n).collect(),
    };
    for t in idx.chunks_exact(3) {
        if t.iter().all(|&i| i < n) {
            out.push([base + t[0], base + t[1], base + t[2]]);
        }
    }
}

/// A material as the model's mesh uses it.
fn read_material(m: &gltf::Material) -> ModelMaterial {
    let pbr = m.pbr_metallic_roughness();
    ModelMaterial {
        name: m.name().map_or_else(
            || format!("material{}", m.index().unwrap_or(0)),
            str::to_string,
        ),
        base_color: pbr.base_color_factor(),
        base_color_texture: pbr
            .base_color_texture()
            .map(|t| t.texture().source().index()),
        metallic: pbr.metallic_factor(),
        roughness: pbr.roughness_factor(),
        metallic_roughness_texture: pbr
            .metallic_roughness_texture()
            .map(|t| t.texture().source().index()),
        normal_texture: m.normal_texture().map(|t| t.texture().source().index()),
        emissive: m.emissive_factor(),
        double_sided: m.double_sided(),
        blend: m.alpha_mode() == gltf::material::AlphaMode::Blend,
    }
}

/// Checks a triangle primitive's accessors before they are read: its
/// positions, texture coordinates and indices, and for a skinned one its
/// joints and weights.
fn check_primitive(
    prim: &gltf::Primitive,
    buffers: &[Vec<u8>],
    skinned: bool,
) -> Result<(), GltfError> {
    use gltf::Semantic;
    validate::each(
        [prim.get(&Semantic::Positions)],
        "POSITION",
        validate::POSITIONS,
        buffers,
    )?;
    validate::each(
        [prim.get(&Semantic::TexCoords(0))],
        "TEXCOORD_0",
        validate::TEX_COORDS,
        buffers,
    )?;
    validate::each([prim.indices()], "indices", validate::INDICES, buffers)?;
    if skinned {
        validate::each(
            [prim.get(&Semantic::Joints(0))],
            "JOINTS_0",
            validate::JOINTS,
            buffers,
        )?;
        validate::each(
            [prim.get(&Semantic::Weights(0))],
            "WEIGHTS_0",
            validate::WEIGHTS,
            buffers,
        )?;
    }
    Ok(())
}

/// Where an image's bytes are: a file, a buffer view, or a `data:` URI.
fn read_image(image: &gltf::Image, buffers: &[Vec<u8>]) -> Result<ModelImage, GltfError> {
    let bad = |what: String| GltfError::Invalid(format!("image {}: {what}", image.index()));
    match image.source() {
        gltf::image::Source::View { view, mime_type } => {
            let data = buffers
                .get(view.buffer().index())
                .ok_or_else(|| bad("its buffer is missing".into()))?;
            let bytes = view
                .offset()
                .checked_add(view.length())
                .and_then(|end| data.get(view.offset()..end))
                .ok_or_else(|| bad("its view runs past its buffer".into()))?;
            Ok(ModelImage::Embedded {
                bytes: bytes.to_vec(),
                mime: mime_type.to_string(),
            })
        }
        gltf::image::Source::Uri { uri, mime_type } => match uri.strip_prefix("data:") {
            Some(rest) => {
                let (mime, b64) = rest
                    .split_once(";base64,")
                    .ok_or_else(|| bad("a data URI that is not base64".into()))?;
                let bytes = base64::engine::general_purpose::STANDARD
                    .decode(b64)
                    .map_err(|e| bad(e.to_string()))?;
                Ok(ModelImage::Embedded {
                    bytes,
                    mime: mime_type.unwrap_or(mime).to_string(),
                })
            }
            None => Ok(ModelImage::File(uri.to_string())),
        },
    }
}

fn decode_buffers(
    doc: &gltf::Document,
    blob: Option<&[u8]>,
    external: &mut dyn FnMut(&str) -> Result<Vec<u8>, GltfError>,
) -> Result<Vec<Vec<u8>>, GltfError> {
    let mut out = Vec::new();
    for buffer in doc.buffers() {
        let data = match buffer.source() {
            gltf::buffer::Source::Bin => blob
                .ok_or_else(|| GltfError::Invalid("a buffer refers to a missing BIN chunk".into()))?
                .to_vec(),
            gltf::buffer::Source::Uri(uri) => {
                if let Some(rest) = uri.strip_prefix("data:") {
                    let (_, b64) = rest.split_once(";base64,").ok_or_else(|| {
                        GltfError::Invalid(format!(
                            "buffer {}: a data URI that is not base64",
                            buffer.index()
                        ))
                    })?;
                    base64::engine::general_purpose::STANDARD
                        .decode(b64)
                        .map_err(|e| {
                            GltfError::Invalid(format!("buffer {}: {e}", buffer.index()))
                        })?
                } else {
                    external(uri)?
                }
            }
        };
        if data.len() < buffer.length() {
            return Err(GltfError::Invalid(format!(
                "buffer {} holds {} bytes, the file says {}",
                buffer.index(),
                data.len(),
                buffer.length()
            )));
        }
        out.push(data);
    }
    Ok(out)
}

/// A vertex's rest blend: its joints' rest matrices (`mats`, by the
/// primitive's joint index) weighted and normalised, the model's
/// `(joint, weight)` entries (`joint_of` maps the primitive's joint index
/// to the model's) and the total weight. Joints out of range and weights
/// that are not finite and positive are skipped; with no weight left the
/// matrix is the identity (a rigid part).
pub(crate) fn rest_blend(
    mats: &[Mat4],
    joints: &[u16; 4],
    weights: &[f32; 4],
    joint_of: impl Fn(usize) -> u16,
) -> (Mat4, [(u16, f32); 4], f32) {
    let mut m = Mat4::ZERO;
    let mut entry = [(0u16, 0.0f32); 4];
    let mut total = 0.0;
    for k in 0..4 {
        let (j, w) = (joints[k] as usize, weights[k]);
        if j >= mats.len() || !w.is_finite() || w <= 0.0 {
            continue;
        }
        m += mats[j] * w;
        total += w;
        entry[k] = (joint_of(j), w);
    }
    let m = if total > 0.0 {
        m * (1.0 / total)
    } else {
        Mat4::IDENTITY
    };
    (m, entry, total)
}

impl Model {
    /// A model of `nodes` and the skin's `joints` with their inverse bind
    /// matrices, and no mesh, clip, material or image yet.
    pub(crate) fn skeleton(nodes: Vec<Node>, joints: Vec<usize>, inverse_bind: Vec<Mat4>) -> Self {
        Self {
            nodes,
            joints,
            inverse_bind,
            positions: Vec::new(),
            weights: Vec::new(),
            triangles: Vec::new(),
            colors: Vec::new(),
            uvs: Vec::new(),
            animations: Vec::new(),
            materials: Vec::new(),
            rigid: Vec::new(),
            images: Vec::new(),
        }
    }

    /// Reads a `.gltf` (with embedded or external buffers) or `.glb` file.
    ///
    /// # Errors
    /// [`GltfError::Io`] when a file cannot be read,
    /// [`GltfError::Invalid`] naming the accessor, node, key or matrix that
    /// is wrong in a damaged or unrigged model (every accessor is checked
    /// before it is read: never a panic).
    ///
    /// # Example
    /// ```no_run
    /// # use bevy_fauna::gltf::Model;
    /// let mut model = Model::read("assets/models/Husky.gltf".as_ref())?;
    /// model.scale(0.3);
    /// println!("{} vertices, {} clips", model.positions.len(), model.animations.len());
    /// # Ok::<(), bevy_fauna::gltf::GltfError>(())
    /// ```
    pub fn read(path: &Path) -> Result<Self, GltfError> {
        let bytes = std::fs::read(path).map_err(|source| GltfError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::from_slice(&bytes, dir)
    }

    /// Reads a model from the bytes of a `.gltf` or `.glb` file; external
    /// buffers are read relative to `dir`.
    ///
    /// # Errors
    ///
    /// As [`Model::read`], without the file's own I/O.
    pub fn from_slice(bytes: &[u8], dir: &Path) -> Result<Self, GltfError> {
        Self::from_slice_with(bytes, &mut |uri| {
            let path = dir.join(uri);
            std::fs::read(&path).map_err(|source| GltfError::Io { path, source })
        })
    }

    /// The external buffer files (`uri`s that are not data URIs) a `.gltf`
    /// names, for readers that fetch them first (the asset loader).
    ///
    /// # Errors
    ///
    /// [`GltfError::Invalid`]: bytes that are not glTF JSON or GLB.
    pub fn external_buffers(bytes: &[u8]) -> Result<Vec<String>, GltfError> {
        let gltf = gltf::Gltf::from_slice(bytes).map_err(|e| GltfError::Invalid(e.to_string()))?;
        Ok(gltf
            .document
            .buffers()
            .filter_map(|b| match b.source() {
                gltf::buffer::Source::Uri(uri) if !uri.starts_with("data:") => {
                    Some(uri.to_string())
                }
                _ => None,
            })
            .collect())
    }

    /// Reads a model from its bytes, with `external` giving the bytes of each
    /// external buffer by its `uri`.
    ///
    /// # Errors
    ///
    /// As [`Model::read`]; an error from `external` is returned as it is.
    pub fn from_slice_with(
        bytes: &[u8],
        external: &mut dyn FnMut(&str) -> Result<Vec<u8>, GltfError>,
    ) -> Result<Self, GltfError> {
        let gltf = gltf::Gltf::from_slice(bytes).map_err(|e| GltfError::Invalid(e.to_string()))?;
        let doc = &gltf.document;
        validate::animation_targets(doc)?;
        let buffers = decode_buffers(doc, gltf.blob.as_deref(), external)?;

        let nodes = read_nodes(doc)?;
        let skinned = doc
            .nodes()
            .find(|n| n.skin().is_some() && n.mesh().is_some())
            .ok_or_else(|| {
                GltfError::Invalid(
                    "no skinned mesh: the model has no node with both a mesh and a skin".into(),
                )
            })?;
        let (joints, inverse_bind) = read_skin(skinned.skin().unwrap(), &buffers)?;
        let mut model = Model::skeleton(nodes, joints, inverse_bind);
        model.images = doc
            .images()
            .map(|image| read_image(&image, &buffers))
            .collect::<Result<_, _>>()?;
        // The mesh in the rest pose: linear blend skinning with the rest
        // joint matrices (world × inverse bind), as a glTF viewer shows it.
        let world = model.world_transforms(&model.rest_locals());
        let (mut any_uvs, other_modes) =
            read_skinned_mesh(&mut model, skinned.mesh().unwrap(), &world, &buffers)?;
        any_uvs |= read_rigid_meshes(&mut model, doc, skinned.index(), &world, &buffers)?;
        if !any_uvs {
            model.uvs.clear();
        }
        if model.positions.is_empty() {
            return Err(GltfError::Invalid(if other_modes.is_empty() {
                "the skinned mesh has no triangles".into()
            } else {
                format!(
                    "the skinned mesh has no triangles (its primitives are {}: only a triangle mesh can be a skin)",
                    other_modes.join(", ")
                )
            }));
        }

        model.animations = read_animations(doc, &buffers)?;
        Ok(model)
    }

    /// Scales the model uniformly about the origin (positions, joint
    /// offsets, translation keys): for models authored in other units.
    pub fn scale(&mut self, s: f32) {
        for p in &mut self.positions {
            *p *= s;
        }
        for n in &mut self.nodes {
            n.trs.0 *= s;
        }
        for m in &mut self.inverse_bind {
            m.w_axis = (m.w_axis.truncate() * s).extend(m.w_axis.w);
        }
        for a in &mut self.animations {
            for c in a
                .channels
                .iter_mut()
                .filter(|c| c.path == Path3::Translation)
            {
                for v in &mut c.values {
                    *v *= s;
                }
            }
        }
    }

    /// The rest local transforms of every node.
    pub fn rest_locals(&self) -> Vec<(Vec3, Quat, Vec3)> {
        self.nodes.iter().map(|n| n.trs).collect()
    }

    /// World transforms of every node from local ones.
    pub fn world_transforms(&self, locals: &[(Vec3, Quat, Vec3)]) -> Vec<Affine3A> {
        let mut out: Vec<Option<Affine3A>> = vec![None; self.nodes.len()];
        fn world(
            i: usize,
            nodes: &[Node],
            locals: &[(Vec3, Quat, Vec3)],
            out: &mut Vec<Option<Affine3A>>,
        ) -> Affine3A {
            if let Some(w) = out[i] {
                return w;
            }
            let (t, r, s) = locals[i];
            let local = Affine3A::from_scale_rotation_translation(s, r, t);
            let w = match nodes[i].parent {
                Some(p) => world(p, nodes, locals, out) * local,
                None => local,
            };
            out[i] = Some(w);
            w
        }
        (0..self.nodes.len())
            .map(|i| world(i, &self.nodes, locals, &mut out))
            .collect()
    }

    /// Local transforms of every node at `time` of `animation`.
    pub fn locals_at(&self, animation: &Animation, time: f32) -> Vec<(Vec3, Quat, Vec3)> {
        let mut locals = self.rest_locals();
        for ch in &animation.channels {
            let Some(local) = locals.get_mut(ch.node) else {
                continue;
            };
            let v = ch.sample(time);
            match ch.path {
                Path3::Translation => local.0 = v.truncate(),
                Path3::Scale => local.2 = v.truncate(),
                Path3::Rotation => {
                    let q = Quat::from_vec4(v);
                    if q.length_squared() > 1e-12 {
                        local.1 = q.normalize();
                    }
                }
            }
        }
        locals
    }
}

impl Channel {
    /// The channel's value at `time` (clamped to its keys).
    pub fn sample(&self, time: f32) -> Vec4 {
        let n = self.times.len();
        let value = |k: usize| match self.interpolation {
            Interpolation::CubicSpline => self.values[3 * k + 1],
            _ => self.values[k],
        };
        if n == 1 || time <= self.times[0] {
            return value(0);
        }
        if time >= self.times[n - 1] {
            return value(n - 1);
        }
        let k = self.times.partition_point(|&t| t <= time) - 1;
        let (t0, t1) = (self.times[k], self.times[k + 1]);
        let dt = t1 - t0;
        let u = if dt > 0.0 { (time - t0) / dt } else { 0.0 };
        match self.interpolation {
            Interpolation::Step => value(k),
            Interpolation::Linear => {
                let (a, b) = (value(k), value(k + 1));
                if self.path == Path3::Rotation {
                    let (qa, qb) = (
                        Quat::from_vec4(a).normalize(),
                        Quat::from_vec4(b).normalize(),
                    );
                    Vec4::from(qa.slerp(qb, u))
                } else {
                    a.lerp(b, u)
                }
            }
            Interpolation::CubicSpline => {
                // glTF's cubic Hermite spline (glTF 2.0, appendix C).
                let p0 = self.values[3 * k + 1];
                let m0 = self.values[3 * k + 2] * dt;
                let p1 = self.values[3 * (k + 1) + 1];
                let m1 = self.values[3 * (k + 1)] * dt;
                let (u2, u3) = (u * u, u * u * u);
                let v = p0 * (2.0 * u3 - 3.0 * u2 + 1.0)
                    + m0 * (u3 - 2.0 * u2 + u)
                    + p1 * (-2.0 * u3 + 3.0 * u2)
                    + m1 * (u3 - u2);
                if self.path == Path3::Rotation {
                    Vec4::from(Quat::from_vec4(v).normalize())
                } else {
                    v
                }
            }
        }
    }
}

/// The file's nodes with their rest transforms and parents (parents that
/// loop are an error).
fn read_nodes(doc: &gltf::Document) -> Result<Vec<Node>, GltfError> {
    let mut nodes: Vec<Node> = doc
        .nodes()
        .map(|n| {
            let (t, r, s) = n.transform().decomposed();
            Node {
                name: n
                    .name()
                    .map_or_else(|| format!("node{}", n.index()), str::to_string),
                parent: None,
                trs: (
                    Vec3::from(t),
                    Quat::from_array(r).normalize(),
                    Vec3::from(s),
                ),
            }
        })
        .collect();
    for n in &nodes {
        let (t, r, s) = n.trs;
        validate::coordinate(t, || format!("node {:?}'s translation", n.name))?;
        if !(r.is_finite() && s.is_finite() && s.abs().min_element() > 0.0) {
            return Err(GltfError::Invalid(format!(
                "node {:?}'s rotation or scale is not finite or scales to nothing",
                n.name
            )));
        }
    }
    for n in doc.nodes() {
        for c in n.children() {
            nodes[c.index()].parent = Some(n.index());
        }
    }
    // Parents must not loop (a malformed file could say so).
    for i in 0..nodes.len() {
        let mut at = nodes[i].parent;
        let mut steps = 0;
        while let Some(p) = at {
            steps += 1;
            if steps > nodes.len() {
                return Err(GltfError::Invalid(format!(
                    "node {} is its own ancestor",
                    nodes[i].name
                )));
            }
            at = nodes[p].parent;
        }
    }
    Ok(nodes)
}

/// A skin's joints (node indices) and their inverse bind matrices,
/// checked.
fn read_skin(skin: gltf::Skin, buffers: &[Vec<u8>]) -> Result<(Vec<usize>, Vec<Mat4>), GltfError> {
    let get = |b: gltf::Buffer| buffers.get(b.index()).map(|d| d.as_slice());
    let joints: Vec<usize> = skin.joints().map(|j| j.index()).collect();
    validate::each(
        [skin.inverse_bind_matrices()],
        "inverse bind matrices",
        validate::MATRICES,
        buffers,
    )?;
    let inverse_bind: Vec<Mat4> = match skin.reader(get).read_inverse_bind_matrices() {
        Some(m) => m.map(|m| Mat4::from_cols_array_2d(&m)).collect(),
        None => vec![Mat4::IDENTITY; joints.len()],
    };
    if inverse_bind.len() != joints.len() {
        return Err(GltfError::Invalid(
            "the skin has a different number of inverse bind matrices and joints".into(),
        ));
    }
    if let Some(k) = inverse_bind
        .iter()
        .position(|m| !(m.is_finite() && m.determinant().abs() > 1e-12))
    {
        return Err(GltfError::Invalid(format!(
            "the inverse bind matrix of joint {k} is not finite or is singular"
        )));
    }
    Ok((joints, inverse_bind))
}

/// The skinned mesh's triangle primitives into `model`, each vertex
/// blended into the rest pose by its weights (`world`: each node's rest
/// transform); whether any had texture coordinates, and the modes of
/// the primitives that were not triangles.
fn read_skinned_mesh(
    model: &mut Model,
    mesh: gltf::Mesh,
    world: &[Affine3A],
    buffers: &[Vec<u8>],
) -> Result<(bool, Vec<String>), GltfError> {
    let get = |b: gltf::Buffer| buffers.get(b.index()).map(|d| d.as_slice());
    let mut any_uvs = false;
    let joint_mats: Vec<Mat4> = model
        .joints
        .iter()
        .zip(&model.inverse_bind)
        .map(|(&j, ib)| Mat4::from(world[j]) * *ib)
        .collect();
    let mut other_modes = Vec::new();
    for prim in mesh.primitives() {
        if prim.mode() != gltf::mesh::Mode::Triangles {
            other_modes.push(format!("{:?}", prim.mode()));
            continue;
        }
        check_primitive(&prim, buffers, true)?;
        let reader = prim.reader(get);
        let Some(pos) = reader.read_positions() else {
            continue;
        };
        let pos: Vec<Vec3> = pos.map(Vec3::from).collect();
        for (k, p) in pos.iter().enumerate() {
            validate::coordinate(*p, || format!("vertex {k} of the skinned mesh"))?;
        }
        let js: Vec<[u16; 4]> = match reader.read_joints(0) {
            Some(j) => j.into_u16().collect(),
            None => {
                return Err(GltfError::Invalid(
                    "a skinned primitive has no JOINTS_0".into(),
                ));
            }
        };
        let ws: Vec<[f32; 4]> = match reader.read_weights(0) {
            Some(w) => w.into_f32().collect(),
            None => {
                return Err(GltfError::Invalid(
                    "a skinned primitive has no WEIGHTS_0".into(),
                ));
            }
        };
        if js.len() != pos.len() || ws.len() != pos.len() {
            return Err(GltfError::Invalid(
                "JOINTS_0/WEIGHTS_0 and POSITION differ in length".into(),
            ));
        }
        let color = prim.material().pbr_metallic_roughness().base_color_factor();
        let material = read_material(&prim.material());
        if !model.materials.contains(&material) {
            model.materials.push(material);
        }
        let uvs: Vec<[f32; 2]> = match reader.read_tex_coords(0) {
            Some(t) => t.into_f32().collect(),
            None => Vec::new(),
        };
        any_uvs |= uvs.len() == pos.len();
        for k in 0..pos.len() {
            model.uvs.push(
                uvs.get(k)
                    .copied()
                    .filter(|u| u.iter().all(|x| x.is_finite()))
                    .unwrap_or([0.0; 2]),
            );
        }
        let base = model.positions.len() as u32;
        for ((p, j), w) in pos.iter().zip(&js).zip(&ws) {
            let (m, entry, total) = rest_blend(&joint_mats, j, w, |k| k as u16);
            let q = m.transform_point3(*p);
            validate::coordinate(q, || {
                "a vertex of the skinned mesh, in the rest pose,".into()
            })?;
            model.positions.push(q);
            model.weights.push(entry);
            model.rigid.push(total <= 0.0);
            model.colors.push(Vec3::new(color[0], color[1], color[2]));
        }
        push_triangles(&mut model.triangles, reader.read_indices(), base, pos.len());
    }
    Ok((any_uvs, other_modes))
}

/// The unskinned meshes of `doc` under a joint into `model`, each carried
/// rigidly by that joint; whether any had texture coordinates.
fn read_rigid_meshes(
    model: &mut Model,
    doc: &gltf::Document,
    skinned: usize,
    world: &[Affine3A],
    buffers: &[Vec<u8>],
) -> Result<bool, GltfError> {
    let get = |b: gltf::Buffer| buffers.get(b.index()).map(|d| d.as_slice());
    let mut any_uvs = false;
    // Unskinned meshes under a joint (eyes, a collar): carried rigidly
    // by that joint.
    for node in doc.nodes() {
        if node.skin().is_some() || node.index() == skinned {
            continue;
        }
        let Some(mesh) = node.mesh() else { continue };
        let mut at = Some(node.index());
        let joint = loop {
            match at {
                Some(i) => match model.joints.iter().position(|&j| j == i) {
                    Some(j) => break Some(j),
                    None => at = model.nodes[i].parent,
                },
                None => break None,
            }
        };
        let Some(joint) = joint else { continue };
        let to_world = world[node.index()];
        for prim in mesh.primitives() {
            if prim.mode() != gltf::mesh::Mode::Triangles {
                continue;
            }
            check_primitive(&prim, buffers, false)?;
            let reader = prim.reader(get);
            let Some(pos) = reader.read_positions() else {
                continue;
            };
            let pos: Vec<Vec3> = pos
                .map(|p| to_world.transform_point3(Vec3::from(p)))
                .collect();
            for p in &pos {
                validate::coordinate(*p, || {
                    format!("a vertex of mesh node {:?}", model.nodes[node.index()].name)
                })?;
            }
            let color = prim.material().pbr_metallic_roughness().base_color_factor();
            let material = read_material(&prim.material());
            if !model.materials.contains(&material) {
                model.materials.push(material);
            }
            let uvs: Vec<[f32; 2]> = reader
                .read_tex_coords(0)
                .map(|t| t.into_f32().collect())
                .unwrap_or_default();
            any_uvs |= uvs.len() == pos.len();
            let base = model.positions.len() as u32;
            let n = pos.len() as u32;
            for (k, p) in pos.into_iter().enumerate() {
                model.positions.push(p);
                model
                    .weights
                    .push([(joint as u16, 1.0), (0, 0.0), (0, 0.0), (0, 0.0)]);
                model.rigid.push(true);
                model.colors.push(Vec3::new(color[0], color[1], color[2]));
                model.uvs.push(uvs.get(k).copied().unwrap_or([0.0; 2]));
            }
            push_triangles(
                &mut model.triangles,
                reader.read_indices(),
                base,
                n as usize,
            );
        }
    }
    Ok(any_uvs)
}

/// The file's animations (translation, rotation and scale channels),
/// their keys checked.
fn read_animations(doc: &gltf::Document, buffers: &[Vec<u8>]) -> Result<Vec<Animation>, GltfError> {
    let get = |b: gltf::Buffer| buffers.get(b.index()).map(|d| d.as_slice());
    let mut animations = Vec::new();
    for (ai, anim) in doc.animations().enumerate() {
        let mut channels = Vec::new();
        let mut duration = 0.0f32;
        for ch in anim.channels() {
            let path = match ch.target().property() {
                gltf::animation::Property::Translation => Path3::Translation,
                gltf::animation::Property::Rotation => Path3::Rotation,
                gltf::animation::Property::Scale => Path3::Scale,
                gltf::animation::Property::MorphTargetWeights => continue,
            };
            let interpolation = match ch.sampler().interpolation() {
                gltf::animation::Interpolation::Step => Interpolation::Step,
                gltf::animation::Interpolation::Linear => Interpolation::Linear,
                gltf::animation::Interpolation::CubicSpline => Interpolation::CubicSpline,
            };
            let what = format!("animation {:?}'s keys", anim.name().unwrap_or("?"));
            validate::accessor(&ch.sampler().input(), &what, validate::TIMES, buffers)?;
            let outputs = match path {
                Path3::Rotation => validate::ROTATIONS,
                Path3::Translation | Path3::Scale => validate::VECTORS,
            };
            validate::accessor(&ch.sampler().output(), &what, outputs, buffers)?;
            let reader = ch.reader(get);
            let Some(times) = reader.read_inputs() else {
                continue;
            };
            let times: Vec<f32> = times.collect();
            let values: Vec<Vec4> = match reader.read_outputs() {
                Some(gltf::animation::util::ReadOutputs::Translations(t)) => {
                    t.map(|v| Vec3::from(v).extend(0.0)).collect()
                }
                Some(gltf::animation::util::ReadOutputs::Scales(t)) => {
                    t.map(|v| Vec3::from(v).extend(0.0)).collect()
                }
                Some(gltf::animation::util::ReadOutputs::Rotations(r)) => {
                    r.into_f32().map(Vec4::from).collect()
                }
                _ => continue,
            };
            let per_key = if interpolation == Interpolation::CubicSpline {
                3
            } else {
                1
            };
            if times.is_empty()
                || values.len() != times.len() * per_key
                || times.windows(2).any(|w| w[1] < w[0])
                || times.iter().any(|t| !t.is_finite())
            {
                return Err(GltfError::Invalid(format!(
                    "animation {}: a channel's keys are malformed",
                    anim.name().unwrap_or("?")
                )));
            }
            let last = *times.last().unwrap_or(&0.0);
            if last > validate::MAX_CLIP_SECONDS || times[0] < 0.0 {
                return Err(GltfError::Invalid(format!(
                    "animation {}: a channel's keys run from {}s to {last}s (a clip lies within 0 to {}s)",
                    anim.name().unwrap_or("?"),
                    times[0],
                    validate::MAX_CLIP_SECONDS
                )));
            }
            duration = duration.max(last);
            channels.push(Channel {
                node: ch.target().node().index(),
                path,
                interpolation,
                times,
                values,
            });
        }
        animations.push(Animation {
            name: anim
                .name()
                .map_or_else(|| format!("clip{ai}"), str::to_string),
            channels,
            duration,
        });
    }
    Ok(animations)
}
