//! Images: linear RGB float pixels, EXR and PNG files, and error metrics.

use anyhow::{anyhow, bail, Context as _, Result};
use std::path::Path;

/// A linear RGB image, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[f32; 3]>,
}

impl Image {
    pub fn new(width: u32, height: u32) -> Image {
        Image { width, height, pixels: vec![[0.0; 3]; width as usize * height as usize] }
    }

    pub fn at(&self, x: u32, y: u32) -> [f32; 3] {
        self.pixels[(y * self.width + x) as usize]
    }

    /// Mean of each channel.
    pub fn mean(&self) -> [f64; 3] {
        let mut m = [0.0f64; 3];
        for p in &self.pixels {
            for c in 0..3 {
                m[c] += p[c] as f64;
            }
        }
        m.map(|v| v / self.pixels.len().max(1) as f64)
    }
}

/// Writes `image` as a float32 RGB OpenEXR file with `metadata` as text
/// attributes (prefixed `pipecast:`). Writes to a temporary name first so a
/// failed write never leaves a file that looks complete.
pub fn write_exr(path: &Path, image: &Image, metadata: &[(String, String)]) -> Result<()> {
    use exr::meta::attribute::{AttributeValue, Text};
    use exr::prelude::*;
    let w = image.width as usize;
    let pixels = &image.pixels;
    let layer = Layer::new(
        (w, image.height as usize),
        LayerAttributes { software_name: Some(Text::from("pipecast")), ..LayerAttributes::default() },
        Encoding::SMALL_LOSSLESS,
        SpecificChannels::rgb(|pos: Vec2<usize>| {
            let p = pixels[pos.y() * w + pos.x()];
            (p[0], p[1], p[2])
        }),
    );
    let mut out = exr::image::Image::from_layer(layer);
    for (k, v) in metadata {
        let key =
            Text::new_or_none(format!("pipecast:{k}")).ok_or_else(|| anyhow!("metadata key {k} is not EXR text"))?;
        let value = Text::new_or_none(v.as_str()).unwrap_or_else(|| Text::from("(not representable)"));
        out.attributes.other.insert(key, AttributeValue::Text(value));
    }
    let tmp = tmp_name(path);
    out.write().to_file(&tmp).map_err(|e| anyhow!("{}: cannot write EXR: {e}", path.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("{}: cannot write", path.display()))
}

/// Reads the RGB channels of an EXR file's first layer.
pub fn read_exr(path: &Path) -> Result<Image> {
    use exr::prelude::read_first_rgba_layer_from_file;
    let img = read_first_rgba_layer_from_file(
        path,
        |res, _| Image::new(res.width() as u32, res.height() as u32),
        |img: &mut self::Image, pos, (r, g, b, _a): (f32, f32, f32, f32)| {
            let w = img.width as usize;
            img.pixels[pos.y() * w + pos.x()] = [r, g, b];
        },
    )
    .map_err(|e| anyhow!("{}: cannot read EXR: {e}", path.display()))?;
    Ok(img.layer_data.channel_data.pixels)
}

/// The sRGB transfer curve of a linear value in [0, 1].
fn srgb(v: f32) -> f32 {
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// 8-bit sRGB pixels after scaling by 2^exposure and clamping.
pub fn tonemap(image: &Image, exposure: f32) -> Vec<u8> {
    let scale = 2f32.powf(exposure);
    image.pixels.iter().flat_map(|p| p.map(|v| (srgb((v * scale).clamp(0.0, 1.0)) * 255.0 + 0.5) as u8)).collect()
}

/// Writes an 8-bit sRGB PNG preview: exposure in stops, then the sRGB curve.
pub fn write_png(path: &Path, image: &Image, exposure: f32) -> Result<()> {
    let tmp = tmp_name(path);
    let write = || -> Result<()> {
        let file = std::fs::File::create(&tmp)?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), image.width, image.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_source_srgb(png::SrgbRenderingIntent::Perceptual);
        let mut w = enc.write_header()?;
        w.write_image_data(&tonemap(image, exposure))?;
        w.finish()?;
        Ok(())
    };
    if let Err(e) = write() {
        let _ = std::fs::remove_file(&tmp);
        bail!("{}: cannot write PNG: {e}", path.display());
    }
    std::fs::rename(&tmp, path).with_context(|| format!("{}: cannot write", path.display()))
}

fn tmp_name(path: &Path) -> std::path::PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".partial");
    s.into()
}

/// The thesis's L2 RGB error: the square root of the summed squared
/// per-channel differences over all pixels.
pub fn l2_rgb(a: &Image, b: &Image) -> f64 {
    assert_eq!((a.width, a.height), (b.width, b.height), "l2_rgb needs images of one size");
    a.pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| (0..3).map(|c| (p[c] as f64 - q[c] as f64).powi(2)).sum::<f64>())
        .sum::<f64>()
        .sqrt()
}
