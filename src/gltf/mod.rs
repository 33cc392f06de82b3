//! glTF in and out (feature `gltf`): build an animal from a rigged glTF
//! model ([`import`]), bind the model's own mesh to it as the skin
//! ([`bind`]), and bake an animal's relaxed skin over a clip into a
//! glTF binary that any glTF viewer, and Bevy's own loader, plays
//! ([`export`]).

pub mod bind;
pub mod export;
mod import;
mod model;
pub mod scene;
mod validate;

pub use validate::MAX_COORDINATE;

pub use import::{
    ImportOptions, ImportReport, ImportedAnimal, closest_on_triangle, import, import_gltf,
    silhouette_error,
};
pub use model::{Animation, Channel, Interpolation, Model, ModelImage, ModelMaterial, Node, Path3};

/// What can go wrong reading or writing glTF.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GltfError {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// A buffer the model keeps in another file could not be had (its URI
    /// and why).
    #[error("{uri}: {why}")]
    MissingBuffer {
        /// The buffer's URI, as the model names it.
        uri: String,
        /// Why it is missing.
        why: String,
    },
    /// The glTF file is malformed or is not a rigged model.
    #[error("{0}")]
    Invalid(String),
    /// The animal could not be loaded, built or skinned.
    #[error(transparent)]
    Animal(#[from] crate::parts::FaunaError),
}

/// The unit a model that spans `span` units probably is in, when that is
/// not metres: animals span 0.05 to 20 m, so 150 units is centimetres.
pub fn likely_unit(span: f32) -> Option<&'static str> {
    match span {
        s if s > 2000.0 => Some("millimetres"),
        s if s > 40.0 => Some("centimetres"),
        s if s > 0.0 && s < 0.01 => Some("kilometres or a scaled-down export"),
        _ => None,
    }
}

/// Reads the model a skin file's `fit:` names (the bytes the parts read,
/// [`AnimalParts::fit_model`](crate::parts::load::AnimalParts::fit_model))
/// into the surface the grown skin is fitted onto
/// ([`AnimalParts::fit_target`](crate::parts::load::AnimalParts::fit_target)):
/// every mesh at rest, scaled. The bytes are taken (a model is megabytes;
/// the surface is all the skin needs). A model that does not parse, or
/// that keeps its buffers in other files, is an error at the skin file's
/// `fit:`.
///
/// # Errors
///
/// [`FaunaError`](crate::parts::FaunaError) located at the skin file's
/// `fit:`, as above.
pub fn read_fit_target(
    parts: &mut crate::parts::load::AnimalParts,
) -> Result<(), crate::parts::FaunaError> {
    use crate::parts::{FaunaError, Problem, SourceLocation};
    let Some((path, bytes)) = parts.fit_model.take() else {
        return Ok(());
    };
    let Some(skin) = &parts.skin else {
        return Ok(());
    };
    let scale = skin.value.fit.as_ref().map_or(1.0, |f| f.scale);
    let mut model = Model::from_slice_with(&bytes, &mut |uri| {
        Err(GltfError::MissingBuffer {
            uri: uri.to_string(),
            why: "a fitted skin's model must hold its buffers (.glb or embedded)".into(),
        })
    })
    .map_err(|e| FaunaError::Invalid {
        location: SourceLocation::find(&skin.path, &skin.text, "fit:"),
        problem: Problem::Model {
            path: path.clone(),
            why: e.to_string(),
        },
    })?;
    model.scale(scale);
    parts.fit_target = Some(crate::skin::grow::isosurface::TriMesh {
        positions: model.positions,
        triangles: model.triangles,
    });
    Ok(())
}
