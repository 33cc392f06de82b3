//! glTF in and out (feature `gltf`): build an animal from a rigged glTF
//! model ([`import`]), bind the model's own mesh to it as the skin
//! ([`bind`]), and bake an animal's relaxed skin over a clip into a
//! glTF binary that any glTF viewer, and Bevy's own loader, plays
//! ([`export`]).

pub mod bind;
pub mod export;
pub mod import;
pub mod model;

pub use import::{ImportOptions, ImportReport, import_gltf};
pub use model::{Model, ModelImage, ModelMaterial};

/// What can go wrong reading or writing glTF.
#[derive(Debug, thiserror::Error)]
pub enum GltfError {
    /// A file could not be read or written.
    #[error("{0}")]
    Io(String),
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
