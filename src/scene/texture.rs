//! Textures of glTF materials: images decoded to RGBA8 (PNG through `png`,
//! JPEG through `zune-jpeg`) with their samplers' wrap modes and filter,
//! and the references a material makes to them (texture, TEXCOORD set and
//! `KHR_texture_transform`). The kernels sample them in
//! `shaders/lib/textures.wgsl`.

use anyhow::{anyhow, bail, Result};

/// Largest side of a texture image: a larger one is taken as malformed.
pub const MAX_SIDE: u32 = 16384;

/// A sampler's wrap mode along one axis (glTF's codes 10497, 33071, 33648).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wrap {
    Repeat,
    Clamp,
    Mirror,
}

/// A decoded texture: RGBA8 texels, rows top to bottom (glTF's uv origin
/// is the image's top left), its wrap modes (s, t) and whether its sampler
/// magnifies by the nearest texel (else bilinearly).
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    pub name: String,
    pub width: u32,
    pub height: u32,
    pub texels: Vec<[u8; 4]>,
    pub wrap: [Wrap; 2],
    pub nearest: bool,
}

/// A material's use of a texture: `Scene::textures[texture]`, read at
/// TEXCOORD_`texcoord` mapped by `transform` (row-major 2 x 3: u' = t[0] u +
/// t[1] v + t[2], v' = t[3] u + t[4] v + t[5]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TextureRef {
    pub texture: u32,
    pub texcoord: u32,
    pub transform: [f32; 6],
}

impl TextureRef {
    /// `KHR_texture_transform`'s matrix: translation x rotation x scale,
    /// the rotation counter-clockwise in uv space (the specification's).
    pub fn transform(offset: [f32; 2], rotation: f32, scale: [f32; 2]) -> [f32; 6] {
        let (s, c) = rotation.sin_cos();
        [c * scale[0], s * scale[1], offset[0], -s * scale[0], c * scale[1], offset[1]]
    }
}

/// Checks an image's size (width, height) from its header, before its
/// texels are allocated.
pub type SizeCheck<'c> = &'c mut dyn FnMut(u32, u32) -> Result<()>;

/// Decodes a PNG or JPEG (by its first bytes) to RGBA8, once `check` has
/// accepted the size its header gives.
pub fn decode(bytes: &[u8], check: SizeCheck) -> Result<(u32, u32, Vec<[u8; 4]>)> {
    let (w, h, texels) = if bytes.starts_with(b"\x89PNG\r\n\x1a\n") {
        decode_png(bytes, check)?
    } else if bytes.starts_with(&[0xff, 0xd8]) {
        decode_jpeg(bytes, check)?
    } else {
        bail!("not a PNG or JPEG image");
    };
    if w == 0 || h == 0 || w > MAX_SIDE || h > MAX_SIDE {
        bail!("{w}x{h} pixels is not 1 to {MAX_SIDE} a side");
    }
    Ok((w, h, texels))
}

fn decode_png(bytes: &[u8], check: SizeCheck) -> Result<(u32, u32, Vec<[u8; 4]>)> {
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    // Palettes expanded, 16-bit samples cut to 8, every colour type to its channels.
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder.read_info().map_err(|e| anyhow!("PNG: {e}"))?;
    let (w, h) = (reader.info().width, reader.info().height);
    if w == 0 || h == 0 || w > MAX_SIDE || h > MAX_SIDE {
        bail!("PNG of {w}x{h} pixels is not 1 to {MAX_SIDE} a side");
    }
    check(w, h)?;
    let size = reader.output_buffer_size().ok_or_else(|| anyhow!("PNG: its size overflows"))?;
    let mut buf = vec![0u8; size];
    let frame = reader.next_frame(&mut buf).map_err(|e| anyhow!("PNG: {e}"))?;
    let data = &buf[..frame.buffer_size()];
    let channels = frame.color_type.samples();
    let texels = data
        .chunks_exact(channels)
        .map(|p| match channels {
            1 => [p[0], p[0], p[0], 255],
            2 => [p[0], p[0], p[0], p[1]],
            3 => [p[0], p[1], p[2], 255],
            _ => [p[0], p[1], p[2], p[3]],
        })
        .collect::<Vec<_>>();
    if texels.len() != (w * h) as usize {
        bail!("PNG: {} pixels decoded for {w}x{h}", texels.len());
    }
    Ok((w, h, texels))
}

fn decode_jpeg(bytes: &[u8], check: SizeCheck) -> Result<(u32, u32, Vec<[u8; 4]>)> {
    use zune_jpeg::zune_core::colorspace::ColorSpace;
    use zune_jpeg::zune_core::options::DecoderOptions;
    let options = DecoderOptions::default().jpeg_set_out_colorspace(ColorSpace::RGBA);
    let mut decoder = zune_jpeg::JpegDecoder::new_with_options(bytes, options);
    decoder.decode_headers().map_err(|e| anyhow!("JPEG: {e:?}"))?;
    let info = decoder.info().ok_or_else(|| anyhow!("JPEG: no image header"))?;
    let (w, h) = (info.width as u32, info.height as u32);
    if w == 0 || h == 0 || w > MAX_SIDE || h > MAX_SIDE {
        bail!("JPEG of {w}x{h} pixels is not 1 to {MAX_SIDE} a side");
    }
    check(w, h)?;
    let data = decoder.decode().map_err(|e| anyhow!("JPEG: {e:?}"))?;
    if data.len() != (w * h * 4) as usize {
        bail!("JPEG: {} bytes decoded for {w}x{h}", data.len());
    }
    Ok((w, h, data.chunks_exact(4).map(|p| [p[0], p[1], p[2], p[3]]).collect()))
}
