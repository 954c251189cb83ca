//! Images: linear RGB float pixels, EXR, Radiance HDR and PNG files, and
//! error metrics.

pub mod hdr;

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

    /// The `width` x `height` window at column x, row y (within the image).
    pub fn window(&self, (x, y): (u32, u32), width: u32, height: u32) -> Image {
        let mut out = Image::new(width, height);
        for (row, y) in out.pixels.chunks_exact_mut(width as usize).zip(y..) {
            let start = (y * self.width + x) as usize;
            row.copy_from_slice(&self.pixels[start..start + width as usize]);
        }
        out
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

/// Where an image lies in the image it is a window of (a crop's): at
/// column `x`, row `y` of a `full_width` x `full_height` image. In an EXR,
/// the image is the data window and the full image the display window.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Placement {
    pub x: u32,
    pub y: u32,
    pub full_width: u32,
    pub full_height: u32,
}

impl Placement {
    /// An image that is all of its image.
    pub fn whole(image: &Image) -> Placement {
        Placement { x: 0, y: 0, full_width: image.width, full_height: image.height }
    }
}

/// Writes `image` as a float32 RGB OpenEXR file with `metadata` as text
/// attributes (prefixed `pipecast:`). Writes to a temporary name first so a
/// failed write never leaves a file that looks complete.
pub fn write_exr(path: &Path, image: &Image, metadata: &[(String, String)]) -> Result<()> {
    write_exr_with(path, image, &Placement::whole(image), metadata, Vec::new())
}

/// The samples of one extra EXR channel, a value a pixel in row order.
#[derive(Clone, Debug, PartialEq)]
pub enum Channel {
    F32(Vec<f32>),
    U32(Vec<u32>),
}

/// `write_exr` with `extra` channels (named, a value a pixel) beside R, G
/// and B, the image placed in its full image (its data window in the
/// display window).
pub fn write_exr_with(
    path: &Path,
    image: &Image,
    placement: &Placement,
    metadata: &[(String, String)],
    extra: Vec<(String, Channel)>,
) -> Result<()> {
    use exr::meta::attribute::{AttributeValue, Text};
    use exr::prelude::*;
    let rgb = (0..3).map(|c| {
        let name = ["R", "G", "B"][c].to_string();
        (name, Channel::F32(image.pixels.iter().map(|p| p[c]).collect()))
    });
    let mut list = SmallVec::new();
    for (name, samples) in rgb.chain(extra) {
        if samples.len() != image.pixels.len() {
            bail!("{}: channel {name} has {} values for {} pixels", path.display(), samples.len(), image.pixels.len());
        }
        let samples = match samples {
            Channel::F32(v) => FlatSamples::F32(v),
            Channel::U32(v) => FlatSamples::U32(v),
        };
        let name = Text::new_or_none(name.as_str()).ok_or_else(|| anyhow!("channel name {name} is not EXR text"))?;
        list.push(AnyChannel::new(name, samples));
    }
    let p = placement;
    let attributes = LayerAttributes {
        software_name: Some(Text::from("pipecast")),
        layer_position: Vec2(p.x as i32, p.y as i32),
        ..LayerAttributes::default()
    };
    let layer = Layer::new(
        (image.width as usize, image.height as usize),
        attributes,
        Encoding::SMALL_LOSSLESS,
        AnyChannels::sort(list),
    );
    let mut out = exr::image::Image::from_layer(layer);
    out.attributes.display_window = IntegerBounds::new((0, 0), (p.full_width as usize, p.full_height as usize));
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

impl Channel {
    pub fn len(&self) -> usize {
        match self {
            Channel::F32(v) => v.len(),
            Channel::U32(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// An EXR file's first layer as pipecast wrote it: the RGB image (its
/// data window), where it lies in the full image (the display window), the
/// `pipecast:` text attributes (without the prefix) and the other float
/// and integer channels by name.
pub struct ExrFile {
    pub image: Image,
    pub placement: Placement,
    pub metadata: std::collections::BTreeMap<String, String>,
    pub channels: std::collections::BTreeMap<String, Channel>,
}

/// Reads every channel and text attribute of an EXR file's first layer.
pub fn read_exr_file(path: &Path) -> Result<ExrFile> {
    use exr::meta::attribute::AttributeValue;
    use exr::prelude::*;
    let name = path.display();
    let file = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_file(path)
        .map_err(|e| anyhow!("{name}: cannot read EXR: {e}"))?;
    let layer = &file.layer_data;
    let (w, h) = (layer.size.width(), layer.size.height());
    let mut image = crate::image::Image::new(w as u32, h as u32);
    let mut channels = std::collections::BTreeMap::new();
    for channel in &layer.channel_data.list {
        let key = channel.name.to_string();
        let samples = match &channel.sample_data {
            FlatSamples::F32(v) => Channel::F32(v.clone()),
            FlatSamples::U32(v) => Channel::U32(v.clone()),
            FlatSamples::F16(v) => Channel::F32(v.iter().map(|x| x.to_f32()).collect()),
        };
        match (["R", "G", "B"].iter().position(|c| *c == key), &samples) {
            (Some(c), Channel::F32(v)) => image.pixels.iter_mut().zip(v).for_each(|(p, x)| p[c] = *x),
            (Some(_), _) => bail!("{name}: channel {key} is not a float channel"),
            (None, _) => {
                channels.insert(key, samples);
            }
        }
    }
    let placement = placement_of(file.attributes.display_window, layer.attributes.layer_position, &image);
    let mut metadata = std::collections::BTreeMap::new();
    // Text attributes written for the image come back as the layer's.
    for (k, v) in file.attributes.other.iter().chain(&layer.attributes.other) {
        if let (Some(k), AttributeValue::Text(v)) = (k.to_string().strip_prefix("pipecast:"), v) {
            metadata.insert(k.to_string(), v.to_string());
        }
    }
    Ok(ExrFile { image, placement, metadata, channels })
}

/// Where an EXR's first layer lies in its image, from its headers alone.
pub fn read_placement(path: &Path) -> Result<Placement> {
    let meta = exr::meta::MetaData::read_from_file(path, false)
        .map_err(|e| anyhow!("{}: cannot read EXR: {e}", path.display()))?;
    let h = meta.headers.first().ok_or_else(|| anyhow!("{}: EXR has no layer", path.display()))?;
    let image = Image::new(h.layer_size.width() as u32, h.layer_size.height() as u32);
    Ok(placement_of(h.shared_attributes.display_window, h.own_attributes.layer_position, &image))
}

/// The placement of a layer of `image`'s size at `position` in `display`;
/// a layer not inside its display window (overscan) is its own image.
fn placement_of(
    display: exr::meta::attribute::IntegerBounds,
    position: exr::math::Vec2<i32>,
    image: &Image,
) -> Placement {
    let (x, y) = (position.x() as i64 - display.position.x() as i64, position.y() as i64 - display.position.y() as i64);
    let (full_width, full_height) = (display.size.width() as i64, display.size.height() as i64);
    if x < 0 || y < 0 || x + image.width as i64 > full_width || y + image.height as i64 > full_height {
        return Placement::whole(image);
    }
    Placement { x: x as u32, y: y as u32, full_width: full_width as u32, full_height: full_height as u32 }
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

/// Reads a linear RGB image for an environment: OpenEXR (`.exr`) or
/// Radiance HDR (`.hdr`), by the file's extension; every texel finite and
/// non-negative. `check` sees the size its header gives before the texels
/// are allocated.
pub fn read_environment(path: &Path, check: &mut dyn FnMut(u32, u32) -> Result<()>) -> Result<Image> {
    let name = path.display();
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    let image = match ext.as_deref() {
        Some("exr") => {
            let meta = exr::meta::MetaData::read_from_file(path, false)
                .map_err(|e| anyhow!("{name}: cannot read EXR: {e}"))?;
            let size = meta.headers.first().map(|h| h.layer_size).ok_or_else(|| anyhow!("{name}: EXR has no layer"))?;
            check(size.width() as u32, size.height() as u32)?;
            read_exr(path)?
        }
        Some("hdr") => {
            let bytes = std::fs::read(path).map_err(|e| anyhow!("{name}: cannot read the file: {e}"))?;
            hdr::decode(&bytes, &name.to_string(), check)?
        }
        _ => bail!("{name}: an environment is an equirectangular .exr or .hdr image"),
    };
    if let Some(i) = image.pixels.iter().position(|p| p.iter().any(|c| !(c.is_finite() && *c >= 0.0))) {
        bail!("{name}: texel {i} is negative or not finite ({:?})", image.pixels[i]);
    }
    Ok(image)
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

/// Errors of an image against a reference, as the thesis defines them
/// (sums over pixels, no square root or mean: Ricks 2010, section 4.1) plus
/// two normalised ones. Grayscale is Rec. 709 luminance of linear RGB.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Errors {
    /// Sum over pixels of |gray(a) - gray(b)|.
    pub l1_gray: f64,
    /// Sum over pixels of (gray(a) - gray(b))^2.
    pub l2_gray: f64,
    /// Sum over pixels and channels of |a - b|.
    pub l1_rgb: f64,
    /// Sum over pixels and channels of (a - b)^2: the thesis's headline metric.
    pub l2_rgb: f64,
    /// Root mean square difference per channel.
    pub rmse: f64,
    /// Mean over pixels and channels of (a - b)^2 / (b^2 + 0.01).
    pub rel_mse: f64,
}

impl Errors {
    /// `image` against `reference`; both must have the same size.
    pub fn between(image: &Image, reference: &Image) -> Result<Errors> {
        if (image.width, image.height) != (reference.width, reference.height) {
            bail!(
                "the images differ in size ({}x{} vs a {}x{} reference)",
                image.width,
                image.height,
                reference.width,
                reference.height
            );
        }
        let gray = |p: &[f32; 3]| 0.2126 * p[0] as f64 + 0.7152 * p[1] as f64 + 0.0722 * p[2] as f64;
        let mut e = Errors { l1_gray: 0.0, l2_gray: 0.0, l1_rgb: 0.0, l2_rgb: 0.0, rmse: 0.0, rel_mse: 0.0 };
        for (a, b) in image.pixels.iter().zip(&reference.pixels) {
            let dg = gray(a) - gray(b);
            e.l1_gray += dg.abs();
            e.l2_gray += dg * dg;
            for c in 0..3 {
                let d = a[c] as f64 - b[c] as f64;
                e.l1_rgb += d.abs();
                e.l2_rgb += d * d;
                e.rel_mse += d * d / ((b[c] as f64).powi(2) + 0.01);
            }
        }
        let n = 3.0 * image.pixels.len().max(1) as f64;
        e.rmse = (e.l2_rgb / n).sqrt();
        e.rel_mse /= n;
        Ok(e)
    }

    /// (name, value) pairs, for printing and EXR metadata.
    pub fn named(&self) -> [(&'static str, f64); 6] {
        [
            ("l1_gray", self.l1_gray),
            ("l2_gray", self.l2_gray),
            ("l1_rgb", self.l1_rgb),
            ("l2_rgb", self.l2_rgb),
            ("rmse", self.rmse),
            ("rel_mse", self.rel_mse),
        ]
    }
}

/// Mean LDR-FLIP (Andersson et al. 2020, NVIDIA's implementation, through
/// the nv-flip crate) between the sRGB previews of `image` and `reference`
/// at `exposure` stops, for a viewer at 67 pixels per degree (FLIP's
/// default: a 0.7 m wide 4K monitor at 0.7 m). 0 is identical, 1 the most
/// visible difference.
pub fn flip(image: &Image, reference: &Image, exposure: f32) -> Result<f64> {
    if (image.width, image.height) != (reference.width, reference.height) {
        bail!("image is {}x{}, the reference {}x{}", image.width, image.height, reference.width, reference.height);
    }
    let ldr = |img: &Image| nv_flip::FlipImageRgb8::with_data(img.width, img.height, &tonemap(img, exposure));
    let map = nv_flip::flip(ldr(reference), ldr(image), nv_flip::DEFAULT_PIXELS_PER_DEGREE);
    Ok(nv_flip::FlipPool::from_image(&map).mean() as f64)
}
