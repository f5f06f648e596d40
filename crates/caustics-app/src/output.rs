//! Writing renders: a tone-mapped 8-bit sRGB PNG of the beauty layer and a linear
//! single-part multi-layer OpenEXR file whose channels are named `layer.channel`
//! (`beauty.R`, `direct.G`, `depth.Z`, `normal.X`, ...), which compositors read as layers.

use std::path::Path;

use anyhow::{Context, Result};
use caustics_core::image::ImageRgb;
use caustics_reference::Layers;
use glam::Vec3;

/// Middle grey the log-average luminance maps to before the exposure offset.
const KEY: f32 = 0.18;

/// Scale from radiance to display-referred values: the log-average luminance of the beauty
/// layer maps to middle grey (Reinhard et al. 2002), times 2^exposure.
pub fn exposure_scale(beauty: &ImageRgb, exposure_ev: f32) -> f32 {
    let mut sum = 0.0f64;
    let mut count = 0usize;
    for p in &beauty.pixels {
        let l = luminance(*p);
        if l.is_finite() && l > 0.0 {
            sum += (l as f64 + 1e-6).ln();
            count += 1;
        }
    }
    let log_average = if count == 0 {
        1.0
    } else {
        (sum / count as f64).exp() as f32
    };
    KEY / log_average * exposure_ev.exp2()
}

pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// The ACES filmic curve fitted by Narkowicz (2015), applied per channel.
fn filmic(x: f32) -> f32 {
    let x = x.max(0.0);
    ((x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)).clamp(0.0, 1.0)
}

fn srgb_encode(x: f32) -> f32 {
    if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    }
}

/// Tone-maps `image` to 8-bit sRGB.
pub fn tonemap(image: &ImageRgb, scale: f32) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(image.pixels.len() * 3);
    for p in &image.pixels {
        for c in [p.x, p.y, p.z] {
            let v = if c.is_finite() { c * scale } else { 0.0 };
            bytes.push((srgb_encode(filmic(v)) * 255.0 + 0.5) as u8);
        }
    }
    bytes
}

pub fn write_png(path: &Path, image: &ImageRgb, exposure_ev: f32) -> Result<()> {
    let scale = exposure_scale(image, exposure_ev);
    let file = std::fs::File::create(path)
        .with_context(|| format!("cannot create `{}`", path.display()))?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), image.width, image.height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
    let mut writer = encoder
        .write_header()
        .with_context(|| format!("cannot write `{}`", path.display()))?;
    writer
        .write_image_data(&tonemap(image, scale))
        .with_context(|| format!("cannot write `{}`", path.display()))?;
    writer
        .finish()
        .with_context(|| format!("cannot write `{}`", path.display()))?;
    Ok(())
}

/// Writes every radiance layer and the auxiliary buffers as one multi-layer EXR.
pub fn write_exr(path: &Path, layers: &Layers) -> Result<()> {
    use exr::prelude::*;
    let (w, h) = (layers.beauty.width as usize, layers.beauty.height as usize);
    let mut channels: Vec<AnyChannel<FlatSamples>> = Vec::new();
    let mut rgb = |name: &str, image: &ImageRgb, names: [&str; 3]| {
        for (k, c) in names.iter().enumerate() {
            let samples = image.pixels.iter().map(|p| p[k]).collect();
            channels.push(AnyChannel::new(
                format!("{name}.{c}").as_str(),
                FlatSamples::F32(samples),
            ));
        }
    };
    rgb("beauty", &layers.beauty, ["R", "G", "B"]);
    rgb("direct", &layers.direct, ["R", "G", "B"]);
    rgb(
        "surface_caustics",
        &layers.surface_caustics,
        ["R", "G", "B"],
    );
    rgb("volumetric", &layers.volumetric, ["R", "G", "B"]);
    rgb("environment", &layers.environment, ["R", "G", "B"]);
    rgb("normal", &layers.normal, ["X", "Y", "Z"]);
    rgb("albedo", &layers.albedo, ["R", "G", "B"]);
    channels.push(AnyChannel::new(
        "depth.Z",
        FlatSamples::F32(layers.depth.pixels.clone()),
    ));
    let mut attributes = LayerAttributes::named("caustics");
    attributes.comments = Some(Text::from(
        "linear radiance in W m^-2 sr^-1; beauty = direct + surface_caustics + volumetric + environment",
    ));
    let layer = Layer::new(
        (w, h),
        attributes,
        Encoding::FAST_LOSSLESS,
        AnyChannels::sort(channels.into()),
    );
    Image::from_layer(layer)
        .write()
        .to_file(path)
        .with_context(|| format!("cannot write `{}`", path.display()))?;
    Ok(())
}
