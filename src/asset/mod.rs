//! The `.animal.ron` asset: a spec file and every part file it names, loaded
//! as one [`AnimalAsset`] (in the two-layer way of Bevy's animation-graph
//! loader: the serialized spec holds paths, resolved through the load
//! context). Every part file is a loader dependency, so editing any of them
//! reloads the animal when Bevy's `file_watcher` is on.

#[cfg(all(feature = "render", feature = "gltf"))]
mod look;

use crate::anatomy::Anatomy;
use crate::animation::{JointClip, segment_target_ids};
use crate::parts::FaunaError;
use crate::parts::convert::{SkinOrigin, load_or_grow};
use crate::parts::load::{AnimalParts, PartSource};
use crate::skin::Skin;
use bevy::animation::AnimationClip;
use bevy::animation::graph::{AnimationGraph, AnimationNodeIndex};
use bevy::asset::io::AssetSourceId;
use bevy::asset::io::Reader;
use bevy::asset::{Asset, AssetLoader, AssetPath, Handle, LoadContext};
use bevy::log::info;
use bevy::reflect::TypePath;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// One keyframe clip of an animal.
#[derive(Clone, Debug)]
pub struct AnimalClip {
    /// The clip's name.
    pub name: String,
    /// The clip as joint keys (for headless playback and baking).
    pub joints: Arc<JointClip>,
    /// The clip as a Bevy animation clip targeting the segment entities.
    pub clip: Handle<AnimationClip>,
    /// Its node in [`AnimalAsset::graph`].
    pub node: AnimationNodeIndex,
}

/// A loaded animal: its anatomy, its skin (baked or grown), and its clips.
#[derive(Asset, TypePath, Clone, Debug)]
pub struct AnimalAsset {
    /// The anatomy in its rest state.
    pub anatomy: Arc<Anatomy>,
    /// The skin, if the spec names a skin file.
    pub skin: Option<Arc<Skin>>,
    /// Keyframe clips.
    pub clips: Vec<AnimalClip>,
    /// An animation graph holding every clip (for `AnimationPlayer`).
    pub graph: Handle<AnimationGraph>,
    /// The skin's colouring, if the skin file gives one.
    pub coat: Option<crate::skin::coat::Coat>,
    /// How the skin is drawn through a model's own vertices, when the skin
    /// is the model's mesh (a spec naming a `model:`).
    pub drawing: Option<Arc<crate::skin::mesh::Drawing>>,
    /// The model's own skin weights per skin point (a model's mesh as the
    /// skin): what [`crate::components::Skinning::LinearBlend`] blends by.
    pub weights: Option<Arc<Vec<crate::skin::blend::SegmentWeights>>>,
    /// The model's own material for its skin, when its skinned mesh has one
    /// material: colour, metallic/roughness, emissive, and its textures
    /// decoded by Bevy's image support (labeled assets of this one).
    #[cfg(feature = "render")]
    pub material: Option<Handle<bevy::pbr::StandardMaterial>>,
}

impl AnimalAsset {
    /// The clip called `name`.
    pub fn clip(&self, name: &str) -> Option<&AnimalClip> {
        self.clips.iter().find(|c| c.name == name)
    }
}

/// Loads `.animal.ron` files.
///
/// Grown skins are cached by the hash of their inputs, so a reload that did
/// not change the anatomy or the skin parameters (a clip edit, say) does not
/// grow the skin again.
#[derive(Default, TypePath)]
pub struct AnimalAssetLoader {
    cache: Arc<Mutex<HashMap<u64, Arc<Skin>>>>,
    /// Whether the app has the asset types of a model's own look (`Image`,
    /// `StandardMaterial`): without them (a headless app) a model keeps
    /// its vertex colours, since labeled assets of an unknown type cannot
    /// be made.
    pub(crate) look: Arc<std::sync::atomic::AtomicBool>,
}

/// Why an animal could not be loaded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum AnimalAssetLoaderError {
    /// A part file is missing, malformed or inconsistent (names the file,
    /// line and column).
    #[error(transparent)]
    Fauna(#[from] FaunaError),
}

impl AssetLoader for AnimalAssetLoader {
    type Asset = AnimalAsset;
    type Settings = ();
    type Error = AnimalAssetLoaderError;

    async fn load(
        &self,
        reader: &mut dyn Reader,
        _settings: &(),
        load_context: &mut LoadContext<'_>,
    ) -> Result<AnimalAsset, AnimalAssetLoaderError> {
        let spec_path = load_context
            .path()
            .path()
            .to_string_lossy()
            .replace('\\', "/");
        let source = load_context.path().source().clone_owned();
        let mut bytes = Vec::new();
        reader
            .read_to_end(&mut bytes)
            .await
            .map_err(|e| FaunaError::Io {
                path: spec_path.clone(),
                message: e.to_string(),
            })?;
        if crate::parts::ModelSpecFile::is_model_spec(&String::from_utf8_lossy(&bytes)) {
            return self.load_model_spec(&spec_path, bytes, load_context).await;
        }
        let mut src = ContextSource {
            context: load_context,
            source,
            spec: Some((spec_path.clone(), bytes)),
        };
        #[cfg_attr(
            not(feature = "gltf"),
            expect(unused_mut, reason = "only `gltf` changes it")
        )]
        let mut parts = AnimalParts::read(&spec_path, &mut src).await?;
        #[cfg(feature = "gltf")]
        crate::gltf::read_fit_target(&mut parts)?;
        let load_context = src.context;
        let anatomy = Anatomy::try_from(&parts)?;
        let clips = parts.joint_clips(&anatomy)?;
        if let Some(model_skin) = &parts.spec.value.model {
            #[cfg(feature = "gltf")]
            {
                let worn = self
                    .model_skin(load_context, &parts, &anatomy, model_skin)
                    .await?;
                let skin = Some(worn.skin.clone());
                return Ok(finish_worn(
                    load_context,
                    anatomy,
                    skin,
                    clips,
                    None,
                    Some(worn),
                ));
            }
            #[cfg(not(feature = "gltf"))]
            {
                let _ = model_skin;
                return Err(needs_gltf(&spec_path).into());
            }
        }
        let skin = self.skin(&anatomy, &parts)?;
        let coat = parts.skin.as_ref().and_then(|s| s.value.coat.clone());
        Ok(finish(load_context, anatomy, skin, clips, coat, None))
    }

    fn extensions(&self) -> &[&str] {
        &["animal.ron"]
    }
}

/// Part files read through the load context, so each is a dependency of the
/// animal (editing it reloads the animal).
struct ContextSource<'a, 'b> {
    context: &'a mut LoadContext<'b>,
    source: AssetSourceId<'static>,
    /// The spec file, already read by the loader.
    spec: Option<(String, Vec<u8>)>,
}

impl PartSource for ContextSource<'_, '_> {
    async fn read(&mut self, path: &str) -> Result<Vec<u8>, String> {
        if let Some((p, _)) = &self.spec
            && p == path
        {
            return Ok(self.spec.take().map(|s| s.1).unwrap_or_default());
        }
        let asset_path = AssetPath::from(path.to_string()).with_source(self.source.clone());
        self.context
            .read_asset_bytes(asset_path)
            .await
            .map_err(|e| e.to_string())
    }
}

/// The asset from its parts: the clips as labeled Bevy clips and a graph.
fn finish(
    load_context: &mut LoadContext<'_>,
    anatomy: Anatomy,
    skin: Option<Arc<Skin>>,
    clips: Vec<JointClip>,
    coat: Option<crate::skin::coat::Coat>,
    drawing: Option<Arc<crate::skin::mesh::Drawing>>,
) -> AnimalAsset {
    let targets = segment_target_ids(&anatomy.tree);
    let muscle_targets = crate::animation::muscle_target_ids(&anatomy);
    let handles: Vec<Handle<AnimationClip>> = clips
        .iter()
        .map(|c| {
            load_context.add_labeled_asset(
                format!("clip/{}", c.name),
                c.to_animation_clip(&anatomy.tree, &targets, &muscle_targets, 60.0),
            )
        })
        .collect();
    let (graph, nodes) = AnimationGraph::from_clips(handles.iter().cloned());
    let graph = load_context.add_labeled_asset("graph".to_string(), graph);
    AnimalAsset {
        anatomy: Arc::new(anatomy),
        skin,
        clips: clips
            .into_iter()
            .zip(handles)
            .zip(nodes)
            .map(|((joints, clip), node)| AnimalClip {
                name: joints.name.clone(),
                joints: Arc::new(joints),
                clip,
                node,
            })
            .collect(),
        graph,
        coat,
        drawing,
        weights: None,
        #[cfg(feature = "render")]
        material: None,
    }
}

/// A spec naming a model, read without the `gltf` feature.
#[cfg(not(feature = "gltf"))]
fn needs_gltf(spec_path: &str) -> FaunaError {
    FaunaError::Invalid {
        location: crate::parts::SourceLocation::file(spec_path),
        problem: crate::parts::Problem::NeedsFeature {
            what: "the spec names a model",
            feature: "gltf",
        },
    }
}

/// A model's own mesh as a skin, with how it is drawn.
#[cfg(feature = "gltf")]
struct Worn {
    skin: Arc<Skin>,
    drawing: Arc<crate::skin::mesh::Drawing>,
    weights: Arc<Vec<crate::skin::blend::SegmentWeights>>,
    #[cfg(feature = "render")]
    material: Option<Handle<bevy::pbr::StandardMaterial>>,
}

/// [`finish`], drawn through a model's mesh when it wears one.
#[cfg(feature = "gltf")]
fn finish_worn(
    load_context: &mut LoadContext<'_>,
    anatomy: Anatomy,
    skin: Option<Arc<Skin>>,
    clips: Vec<JointClip>,
    coat: Option<crate::skin::coat::Coat>,
    worn: Option<Worn>,
) -> AnimalAsset {
    let mut asset = finish(
        load_context,
        anatomy,
        skin,
        clips,
        coat,
        worn.as_ref().map(|w| w.drawing.clone()),
    );
    asset.weights = worn.as_ref().map(|w| w.weights.clone());
    #[cfg(feature = "render")]
    {
        asset.material = worn.and_then(|w| w.material);
    }
    asset
}

/// A glTF model and the buffers it names, read through the load context
/// (so editing any of them reloads the animal).
#[cfg(feature = "gltf")]
async fn read_model(
    load_context: &mut LoadContext<'_>,
    model_path: &str,
) -> Result<crate::gltf::Model, String> {
    use crate::gltf::Model;
    use crate::parts::load::resolve;
    let source = load_context.path().source().clone_owned();
    let read = |p: &str| AssetPath::from(p.to_string()).with_source(source.clone());
    let model_bytes = load_context
        .read_asset_bytes(read(model_path))
        .await
        .map_err(|e| format!("{model_path}: cannot read: {e}"))?;
    let mut external = HashMap::new();
    for uri in Model::external_buffers(&model_bytes).map_err(|e| format!("{model_path}: {e}"))? {
        let p = resolve(model_path, &uri);
        let b = load_context
            .read_asset_bytes(read(&p))
            .await
            .map_err(|e| format!("{p}: cannot read: {e}"))?;
        external.insert(uri, b);
    }
    Model::from_slice_with(&model_bytes, &mut |uri| {
        external
            .remove(uri)
            .ok_or_else(|| crate::gltf::GltfError::MissingBuffer {
                uri: uri.to_string(),
                why: "not read".into(),
            })
    })
    .map_err(|e| format!("{model_path}: {e}"))
}

impl AnimalAssetLoader {
    /// A spec naming a `model:`: the model read through the load context
    /// (so editing it reloads the animal), imported and its mesh bound as
    /// the skin, or a skin grown over the imported anatomy.
    #[cfg(feature = "gltf")]
    async fn load_model_spec(
        &self,
        spec_path: &str,
        bytes: Vec<u8>,
        load_context: &mut LoadContext<'_>,
    ) -> Result<AnimalAsset, AnimalAssetLoaderError> {
        use crate::parts::{ModelSpecFile, Problem, SkinSource, load::Part, load::resolve};
        let text = String::from_utf8(bytes).map_err(|e| FaunaError::Invalid {
            location: crate::parts::SourceLocation::file(spec_path),
            problem: Problem::NotUtf8 {
                byte: e.as_bytes()[e.utf8_error().valid_up_to()],
            },
        })?;
        let spec: Part<ModelSpecFile> = Part::parse(spec_path, text)?;
        let invalid = |problem: String| -> AnimalAssetLoaderError {
            FaunaError::Invalid {
                location: crate::parts::SourceLocation::find(&spec.path, &spec.text, "model:"),
                problem: Problem::Other(problem),
            }
            .into()
        };
        crate::parts::check_model_numbers_in(&spec, spec.value.scale, spec.value.subdivision)?;
        let model_path = resolve(spec_path, &spec.value.model);
        let model = read_model(load_context, &model_path)
            .await
            .map_err(&invalid)?;
        let (model, bound, warning) = crate::gltf::bind::bind_spec(&spec.value, model)
            .map_err(|e| invalid(format!("{model_path}: {e}")))?;
        if let Some(w) = warning {
            bevy::log::warn!("{spec_path}: {w}");
        }
        let worn = match spec.value.skin {
            SkinSource::Model => Some(
                self.worn(load_context, &model_path, &model, bound.bound)
                    .await
                    .map_err(invalid)?,
            ),
            SkinSource::Grown => None,
        };
        let mut parts = bound.parts;
        if worn.is_none() {
            // The grown skin fitted onto the model it was imported from.
            parts.fit_target = Some(crate::skin::grow::isosurface::TriMesh {
                positions: model.positions.clone(),
                triangles: model.triangles.clone(),
            });
            if let Some(file) = parts.skin.as_mut() {
                // Named, so the skin cache tells it from an unfitted one.
                file.value.fit = Some(crate::parts::SkinFit {
                    model: spec.value.model.clone(),
                    scale: spec.value.scale,
                });
            }
        }
        let (skin, coat) = match &worn {
            Some(w) => (Some(w.skin.clone()), None),
            None => (
                self.skin(&bound.anatomy, &parts)?,
                parts.skin.as_ref().and_then(|s| s.value.coat.clone()),
            ),
        };
        Ok(finish_worn(
            load_context,
            bound.anatomy,
            skin,
            bound.clips,
            coat,
            worn,
        ))
    }

    /// A part-file spec naming a `model:` (`fauna import --skin model`):
    /// the model read through the load context and its mesh bound to the
    /// anatomy of the part files.
    #[cfg(feature = "gltf")]
    async fn model_skin(
        &self,
        load_context: &mut LoadContext<'_>,
        parts: &AnimalParts,
        anatomy: &Anatomy,
        model_skin: &crate::parts::ModelSkin,
    ) -> Result<Worn, FaunaError> {
        use crate::parts::{Problem, load::resolve};
        let spec = &parts.spec;
        let invalid = |problem: String| FaunaError::Invalid {
            location: crate::parts::SourceLocation::find(&spec.path, &spec.text, "model:"),
            problem: Problem::Other(problem),
        };
        crate::parts::check_model_numbers_in(spec, model_skin.scale, model_skin.subdivision)?;
        let model_path = resolve(&spec.path, &model_skin.path);
        let mut model = read_model(load_context, &model_path)
            .await
            .map_err(invalid)?;
        model.scale(model_skin.scale);
        let bound = crate::gltf::bind::bind_parts(&model, parts, anatomy, model_skin.subdivision)
            .map_err(|e| invalid(format!("{model_path}: {e}")))?;
        self.worn(load_context, &model_path, &model, bound)
            .await
            .map_err(invalid)
    }

    /// A model's bound mesh as the skin it wears: one material gives the
    /// skin its look (its textures, its factors); several, each vertex
    /// keeps its material's colour.
    #[cfg(feature = "gltf")]
    async fn worn(
        &self,
        #[cfg_attr(
            not(feature = "render"),
            expect(unused_variables, reason = "read for `render`")
        )]
        load_context: &mut LoadContext<'_>,
        #[cfg_attr(
            not(feature = "render"),
            expect(unused_variables, reason = "read for `render`")
        )]
        model_path: &str,
        #[cfg_attr(
            not(feature = "render"),
            expect(unused_variables, reason = "read for `render`")
        )]
        model: &crate::gltf::Model,
        bound: crate::skin::bind::BoundSkin,
    ) -> Result<Worn, String> {
        #[cfg(feature = "render")]
        let material = match model.materials.as_slice() {
            [m] if self.look.load(std::sync::atomic::Ordering::Relaxed) => {
                Some(look::material(load_context, model_path, model, m).await?)
            }
            _ => None,
        };
        #[cfg(feature = "render")]
        let one_material = material.is_some();
        #[cfg(not(feature = "render"))]
        let one_material = false;
        let drawing = crate::skin::mesh::Drawing {
            vertex_point: bound.vertex_point,
            triangles: bound.drawn_triangles,
            // The material's factor is the colour: not twice.
            colors: if one_material {
                Vec::new()
            } else {
                bound.colors
            },
            uvs: bound.uvs,
            points: bound.skin.len(),
        };
        Ok(Worn {
            skin: Arc::new(bound.skin),
            drawing: Arc::new(drawing),
            weights: Arc::new(bound.point_weights),
            #[cfg(feature = "render")]
            material,
        })
    }

    /// Without the `gltf` feature a model spec is an error naming it.
    #[cfg(not(feature = "gltf"))]
    async fn load_model_spec(
        &self,
        spec_path: &str,
        _bytes: Vec<u8>,
        _load_context: &mut LoadContext<'_>,
    ) -> Result<AnimalAsset, AnimalAssetLoaderError> {
        Err(needs_gltf(spec_path).into())
    }

    fn skin(
        &self,
        anatomy: &Anatomy,
        parts: &AnimalParts,
    ) -> Result<Option<Arc<Skin>>, FaunaError> {
        let Some(file) = &parts.skin else {
            return Ok(None);
        };
        let hash = file.value.input_hash(anatomy);
        if parts.baked_skin.is_none()
            && let Some(skin) = self.cache.lock().ok().and_then(|c| c.get(&hash).cloned())
        {
            return Ok(Some(skin));
        }
        let Some((skin, origin)) = load_or_grow(anatomy, parts)? else {
            return Ok(None);
        };
        if let SkinOrigin::Grown(stats) = &origin {
            info!(
                "{}: grew a skin of {} vertices in {:.0} ms",
                file.path,
                skin.len(),
                stats.build_ms
            );
        }
        let skin = Arc::new(skin);
        if let Ok(mut c) = self.cache.lock() {
            // Skins no asset uses any more (only the cache holds them) go.
            c.retain(|_, s| Arc::strong_count(s) > 1);
            c.insert(hash, skin.clone());
        }
        Ok(Some(skin))
    }
}
