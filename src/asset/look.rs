//! A model's own look for its bound skin: its material as a Bevy
//! `StandardMaterial`, with its textures decoded by Bevy's image support
//! (`Image::from_buffer`) and added as labeled assets of the animal. Image
//! files beside the model are read through the load context, so editing
//! one reloads the animal, and a missing one is an error naming it.

use crate::gltf::{Model, ModelImage, ModelMaterial};
use crate::parts::load::resolve;
use bevy::asset::{AssetPath, Handle, LoadContext, RenderAssetUsages};
use bevy::color::{Color, LinearRgba};
use bevy::image::{CompressedImageFormats, Image, ImageSampler, ImageType};
use bevy::pbr::StandardMaterial;
use std::collections::HashMap;

/// `material` of `model` (read from `model_path`) as a labeled
/// `StandardMaterial`; its textures labeled `image<i>`.
pub(super) async fn material(
    load_context: &mut LoadContext<'_>,
    model_path: &str,
    model: &Model,
    material: &ModelMaterial,
) -> Result<Handle<StandardMaterial>, String> {
    // Colour textures are sRGB; normal and metallic-roughness maps linear.
    let mut wanted: Vec<(usize, bool)> = Vec::new();
    for (texture, srgb) in [
        (material.base_color_texture, true),
        (material.metallic_roughness_texture, false),
        (material.normal_texture, false),
    ] {
        if let Some(i) = texture
            && !wanted.contains(&(i, srgb))
        {
            wanted.push((i, srgb));
        }
    }
    let mut handles: HashMap<(usize, bool), Handle<Image>> = HashMap::new();
    for (i, srgb) in wanted {
        let image = model.images.get(i).ok_or_else(|| {
            format!(
                "{model_path}: material {:?} names image {i}, but the model has {}",
                material.name,
                model.images.len()
            )
        })?;
        let decoded = decode(load_context, model_path, i, image, srgb).await?;
        let label = format!("image{i}{}", if srgb { "" } else { "-linear" });
        handles.insert((i, srgb), load_context.add_labeled_asset(label, decoded));
    }
    let texture = |t: Option<usize>, srgb: bool| t.and_then(|i| handles.get(&(i, srgb)).cloned());
    let [r, g, b, a] = material.base_color;
    let [er, eg, eb] = material.emissive;
    let standard = StandardMaterial {
        base_color: Color::LinearRgba(LinearRgba::new(r, g, b, a)),
        base_color_texture: texture(material.base_color_texture, true),
        metallic: material.metallic,
        perceptual_roughness: material.roughness,
        metallic_roughness_texture: texture(material.metallic_roughness_texture, false),
        normal_map_texture: texture(material.normal_texture, false),
        emissive: LinearRgba::rgb(er, eg, eb),
        double_sided: material.double_sided,
        cull_mode: if material.double_sided {
            None
        } else {
            Some(bevy::render::render_resource::Face::Back)
        },
        alpha_mode: if material.blend {
            bevy::material::AlphaMode::Blend
        } else {
            bevy::material::AlphaMode::Opaque
        },
        ..Default::default()
    };
    Ok(load_context.add_labeled_asset("material".to_string(), standard))
}

/// One image's bytes (read beside the model, or carried by it), decoded.
async fn decode(
    load_context: &mut LoadContext<'_>,
    model_path: &str,
    index: usize,
    image: &ModelImage,
    srgb: bool,
) -> Result<Image, String> {
    let (bytes, name, kind) = match image {
        ModelImage::File(uri) => {
            let path = resolve(model_path, uri);
            let source = load_context.path().source().clone_owned();
            let bytes = load_context
                .read_asset_bytes(AssetPath::from(path.clone()).with_source(source))
                .await
                .map_err(|e| format!("{path}: cannot read: {e}"))?;
            let ext = path
                .rsplit('.')
                .next()
                .unwrap_or_default()
                .to_ascii_lowercase();
            (bytes, path, Kind::Extension(ext))
        }
        ModelImage::Embedded { bytes, mime } => (
            bytes.clone(),
            format!("{model_path}: image {index}"),
            Kind::Mime(mime.clone()),
        ),
    };
    let image_type = match &kind {
        Kind::Extension(e) => ImageType::Extension(e),
        Kind::Mime(m) if !m.is_empty() => ImageType::MimeType(m),
        // No type given: guess from the bytes.
        Kind::Mime(_) => ImageType::Format(
            bevy::image::ImageFormat::from_mime_type(guess_mime(&bytes))
                .ok_or_else(|| format!("{name}: not an image this build can read"))?,
        ),
    };
    Image::from_buffer(
        &bytes,
        image_type,
        CompressedImageFormats::NONE,
        srgb,
        ImageSampler::Default,
        RenderAssetUsages::default(),
    )
    .map_err(|e| format!("{name}: cannot decode: {e}"))
}

enum Kind {
    Extension(String),
    Mime(String),
}

/// The MIME type the first bytes say (PNG or JPEG), else PNG.
fn guess_mime(bytes: &[u8]) -> &'static str {
    if bytes.starts_with(&[0xFF, 0xD8, 0xFF]) {
        "image/jpeg"
    } else {
        "image/png"
    }
}
