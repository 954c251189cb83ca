//! Radiance RGBE (`.hdr`) images: the header, flat and run-length-encoded
//! scanlines (the "new" RLE of Greg Ward's format, which every current
//! writer uses), rows top to bottom (`-Y H +X W`).

use super::Image;
use anyhow::{bail, Result};

/// Widest and tallest image accepted (as the EXR reader's own limits keep
/// a malformed header from asking for an absurd allocation).
const MAX_SIDE: usize = 1 << 15;

/// Decodes an `.hdr` file's bytes; `name` names it in errors. `check`
/// sees the header's size before the texels are allocated.
pub fn decode(bytes: &[u8], name: &str, check: &mut dyn FnMut(u32, u32) -> Result<()>) -> Result<Image> {
    let mut pos = 0;
    let line = |pos: &mut usize| -> Option<&[u8]> {
        let start = *pos;
        let end = bytes[start..].iter().position(|&b| b == b'\n')? + start;
        *pos = end + 1;
        Some(&bytes[start..end])
    };
    match line(&mut pos) {
        Some(l) if l.starts_with(b"#?") => {}
        _ => bail!("{name}: not a Radiance HDR file (no #? signature)"),
    }
    loop {
        match line(&mut pos) {
            None => bail!("{name}: the HDR header has no end"),
            Some([]) => break,
            Some(l) if l.starts_with(b"FORMAT=") && l != b"FORMAT=32-bit_rle_rgbe" => {
                bail!("{name}: HDR format {} is not supported (only 32-bit_rle_rgbe)", String::from_utf8_lossy(l))
            }
            Some(_) => {}
        }
    }
    let resolution = line(&mut pos).map(String::from_utf8_lossy).unwrap_or_default().into_owned();
    let fields: Vec<&str> = resolution.split_whitespace().collect();
    let (height, width) = match fields[..] {
        ["-Y", h, "+X", w] => match (h.parse::<usize>(), w.parse::<usize>()) {
            (Ok(h), Ok(w)) if (1..=MAX_SIDE).contains(&h) && (1..=MAX_SIDE).contains(&w) => (h, w),
            _ => bail!("{name}: HDR size '{resolution}' is not 1 to {MAX_SIDE} pixels a side"),
        },
        _ => bail!("{name}: HDR orientation '{resolution}' is not supported (only -Y H +X W)"),
    };
    let data = &bytes[pos.min(bytes.len())..];
    // The fewest bytes a row can take: a run-length row of this width is
    // a 4-byte marker and, per channel, at least 2 bytes per 127 pixels.
    let rle_width = (8..=0x7fff).contains(&width);
    let least_row = if rle_width { 4 + 8 * width.div_ceil(127) } else { 4 * width };
    if data.len() < least_row * height {
        bail!("{name}: the HDR pixel data ends early ({} bytes for {width}x{height})", data.len());
    }
    check(width as u32, height as u32)?;
    let mut rgbe = vec![[0u8; 4]; width * height];
    let mut at = 0;
    let truncated = || anyhow::anyhow!("{name}: the HDR pixel data ends early");
    for row in rgbe.chunks_exact_mut(width) {
        let rle = rle_width && data.len() >= at + 4 && data[at] == 2 && data[at + 1] == 2 && data[at + 2] & 0x80 == 0;
        if !rle {
            for px in row.iter_mut() {
                let p = data.get(at..at + 4).ok_or_else(truncated)?;
                if p[0] == 1 && p[1] == 1 && p[2] == 1 {
                    bail!("{name}: old-style run-length HDR encoding is not supported");
                }
                px.copy_from_slice(p);
                at += 4;
            }
            continue;
        }
        if ((data[at + 2] as usize) << 8 | data[at + 3] as usize) != width {
            bail!("{name}: an HDR scanline's length does not match the image width");
        }
        at += 4;
        for channel in 0..4 {
            let mut x = 0;
            while x < width {
                let count = *data.get(at).ok_or_else(truncated)? as usize;
                at += 1;
                if count > 128 {
                    let run = count - 128;
                    let value = *data.get(at).ok_or_else(truncated)?;
                    at += 1;
                    if x + run > width {
                        bail!("{name}: an HDR run overflows its scanline");
                    }
                    row[x..x + run].iter_mut().for_each(|p| p[channel] = value);
                    x += run;
                } else {
                    if count == 0 || x + count > width {
                        bail!("{name}: an HDR run overflows its scanline");
                    }
                    let values = data.get(at..at + count).ok_or_else(truncated)?;
                    row[x..x + count].iter_mut().zip(values).for_each(|(p, &v)| p[channel] = v);
                    at += count;
                    x += count;
                }
            }
        }
    }
    let pixels = rgbe
        .iter()
        .map(|&[r, g, b, e]| {
            if e == 0 {
                [0.0; 3]
            } else {
                let scale = 2f32.powi(e as i32 - 136);
                [r as f32 * scale, g as f32 * scale, b as f32 * scale]
            }
        })
        .collect();
    Ok(Image { width: width as u32, height: height as u32, pixels })
}

/// Encodes `image` as a flat (uncompressed) Radiance HDR file, for tests
/// and tools: the exact inverse of `decode` for values RGBE represents.
pub fn encode_flat(image: &Image) -> Vec<u8> {
    let mut out =
        format!("#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {} +X {}\n", image.height, image.width).into_bytes();
    for p in &image.pixels {
        let m = p[0].max(p[1]).max(p[2]);
        if m < 1e-32 {
            out.extend_from_slice(&[0, 0, 0, 0]);
            continue;
        }
        // m = f 2^e with f in [0.5, 1): the largest channel's mantissa in 8 bits.
        let e = m.log2().floor() as i32 + 1;
        let scale = 2f32.powi(8 - e);
        out.extend(p.iter().map(|&c| (c * scale).min(255.0) as u8));
        out.push((e + 128) as u8);
    }
    out
}
