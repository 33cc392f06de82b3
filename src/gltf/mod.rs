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
pub use model::Model;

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
