//! A render in pieces. A piece renders a range of the samples of the
//! render its settings and seed define (`--sample-offset`, `--total-spp`),
//! a window of its image (`--crop`, the EXR's data window in its display
//! window), or both, and its EXR keeps the exact per-pixel sums
//! (`film::Sums`) beside the image; `pipecast merge` adds up the sample
//! ranges of each window and places the windows.
//!
//! The path tracer's samples are indexed by sample (their random streams
//! and camera points), and its sums are exact integers, so merged pieces
//! are the single render of all their samples, bit for bit. A piece of a
//! pipe-casting render is a render of its own (its graph holds only its own
//! paths; its further camera samples are numbered after all of the whole
//! render's, so no two pieces share one): the merge is the mean of
//! independent renders weighted by their samples, with less sharing than
//! one render has. In both, the merged error estimate comes from the
//! merged halves' sums.
//!
//! A piece's file holds, per accumulator (`film`, and pipe casting's
//! `bias`) and colour C, four u32 channels `pipecast.NAME.C.sum0` to
//! `sum3` (the i128 sum, low word first) and one f32 channel
//! `pipecast.NAME.C.odd` (the odd-numbered samples' sum): 60 bytes a pixel
//! for the path tracer, 120 for pipe casting, before compression.

use crate::image::{read_exr_file, write_exr_with, Channel, ExrFile, Image, Placement};
use crate::render::estimate::estimate;
use crate::render::film::{Accumulator, Fixed, Sums};
use crate::render::Crop;
use anyhow::{anyhow, bail, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The sample ranges a file holds, of a whole render's `total`: half-open
/// `[first, end)`, sorted, disjoint; in metadata as `0-16,32-48 of 64`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Samples {
    pub ranges: Vec<(u32, u32)>,
    pub total: u32,
}

impl Samples {
    pub fn describe(&self) -> String {
        let ranges: Vec<String> = self.ranges.iter().map(|(a, b)| format!("{a}-{b}")).collect();
        format!("{} of {}", ranges.join(","), self.total)
    }

    pub fn parse(text: &str) -> Option<Samples> {
        let (ranges, total) = text.split_once(" of ")?;
        let ranges = ranges
            .split(',')
            .map(|r| {
                let (a, b) = r.split_once('-')?;
                Some((a.parse().ok()?, b.parse().ok()?))
            })
            .collect::<Option<Vec<(u32, u32)>>>()?;
        let total = total.parse().ok()?;
        let ordered = ranges.iter().all(|(a, b)| a < b && *b <= total) && ranges.windows(2).all(|w| w[0].1 <= w[1].0);
        ordered.then_some(Samples { ranges, total })
    }

    /// Samples per pixel in all the ranges.
    pub fn count(&self) -> u32 {
        self.ranges.iter().map(|(a, b)| b - a).sum()
    }
}

/// The metadata keys a piece adds: the render it belongs to (`key`, a
/// fingerprint of the scene's bytes and the settings that define the
/// render) and the samples it holds.
pub fn metadata(key: u64, samples: &Samples) -> Vec<(String, String)> {
    vec![("piece_render".into(), format!("{key:016x}")), ("piece_samples".into(), samples.describe())]
}

/// The EXR channels that keep a piece's sums (the module's comment).
pub fn channels(sums: &Sums) -> Vec<(String, Channel)> {
    let mut out = Vec::new();
    push_channels(&mut out, "film", &sums.film);
    if let Some(bias) = &sums.bias {
        push_channels(&mut out, "bias", bias);
    }
    out
}

const COLOURS: [&str; 3] = ["R", "G", "B"];

fn push_channels(out: &mut Vec<(String, Channel)>, name: &str, acc: &Accumulator) {
    let (sum, odd) = acc.fixed_sums();
    for (c, colour) in COLOURS.iter().enumerate() {
        for word in 0..4 {
            let words = sum.iter().map(|s| (s[c] >> (32 * word)) as u32).collect();
            out.push((format!("pipecast.{name}.{colour}.sum{word}"), Channel::U32(words)));
        }
        out.push((format!("pipecast.{name}.{colour}.odd"), Channel::F32(odd.iter().map(|o| o[c]).collect())));
    }
}

/// The accumulator `name` of a piece's file, None where it has none.
fn read_accumulator(file: &ExrFile, name: &str, path: &Path) -> Result<Option<Accumulator>> {
    if !file.channels.contains_key(&format!("pipecast.{name}.R.sum0")) {
        return Ok(None);
    }
    let pixels = file.image.pixels.len();
    let mut sum = vec![[0 as Fixed; 3]; pixels];
    let mut odd = vec![[0f32; 3]; pixels];
    for (c, colour) in COLOURS.iter().enumerate() {
        for word in 0..4 {
            let key = format!("pipecast.{name}.{colour}.sum{word}");
            let Some(Channel::U32(words)) = file.channels.get(&key) else {
                bail!("{}: channel {key} is missing or not u32: not a whole piece", path.display());
            };
            for (s, &w) in sum.iter_mut().zip(words) {
                s[c] = (s[c] as u128 | (w as u128) << (32 * word)) as i128;
            }
        }
        let key = format!("pipecast.{name}.{colour}.odd");
        let Some(Channel::F32(values)) = file.channels.get(&key) else {
            bail!("{}: channel {key} is missing or not f32: not a whole piece", path.display());
        };
        odd.iter_mut().zip(values).for_each(|(o, &v)| o[c] = v);
    }
    Ok(Some(Accumulator::from_sums(sum, odd)?))
}

/// A piece of a render, read from its EXR: its window of the render's
/// image (all of it for a range of samples alone) and its samples.
pub struct Piece {
    pub path: PathBuf,
    pub window: Crop,
    /// The render's image size (the EXR's display window).
    pub full: (u32, u32),
    pub metadata: BTreeMap<String, String>,
    pub render: String,
    pub samples: Samples,
    pub sums: Sums,
}

impl Piece {
    pub fn read(path: &Path) -> Result<Piece> {
        let name = path.display();
        let file = read_exr_file(path)?;
        let (Some(render), Some(samples)) = (file.metadata.get("piece_render"), file.metadata.get("piece_samples"))
        else {
            bail!("{name}: not a piece of a render (it was rendered without --sample-offset, --total-spp or --crop)");
        };
        let samples =
            Samples::parse(samples).ok_or_else(|| anyhow!("{name}: piece_samples {samples:?} is malformed"))?;
        let film = read_accumulator(&file, "film", path)?
            .ok_or_else(|| anyhow!("{name}: its sums (pipecast.film.* channels) are missing"))?;
        let bias = read_accumulator(&file, "bias", path)?;
        let (p, image) = (file.placement, &file.image);
        Ok(Piece {
            path: path.to_path_buf(),
            window: Crop { x0: p.x, y0: p.y, x1: p.x + image.width, y1: p.y + image.height },
            full: (p.full_width, p.full_height),
            render: render.clone(),
            samples,
            sums: Sums { film, bias },
            metadata: file.metadata,
        })
    }
}

/// Checks that `pieces` belong to one render: its fingerprint, image size
/// and total samples.
fn same_render(pieces: &[Piece]) -> Result<()> {
    let first = &pieces[0];
    for p in &pieces[1..] {
        if p.render != first.render {
            bail!(
                "{}: a piece of another render than {} (their scenes, sizes, depths, methods and settings, seeds or builds differ)",
                p.path.display(),
                first.path.display()
            );
        }
        if (p.full, p.samples.total) != (first.full, first.samples.total) {
            bail!("{}: its image size or total samples differ from {}'s", p.path.display(), first.path.display());
        }
        if p.sums.bias.is_some() != first.sums.bias.is_some() {
            bail!("{}: a piece of another method than {}", p.path.display(), first.path.display());
        }
    }
    Ok(())
}

/// The samples of `pieces` (of one window), checked: no sample in two
/// pieces, and at most one range of an odd number of samples (the error
/// estimate's halves, `estimate.rs`, count floor(spp / 2) odd-numbered
/// samples).
fn union(pieces: &[&Piece]) -> Result<Samples> {
    let mut ranges: Vec<(u32, u32, &Path)> =
        pieces.iter().flat_map(|p| p.samples.ranges.iter().map(|&(a, b)| (a, b, p.path.as_path()))).collect();
    ranges.sort();
    for w in ranges.windows(2) {
        let ((a0, a1, pa), (b0, _, pb)) = (w[0], w[1]);
        if b0 < a1 {
            bail!("{} and {} both hold samples {} to {}", pa.display(), pb.display(), b0.max(a0), a1 - 1);
        }
    }
    let mut merged: Vec<(u32, u32)> = Vec::new();
    for (a, b, _) in ranges {
        match merged.last_mut() {
            Some(last) if last.1 == a => last.1 = b,
            _ => merged.push((a, b)),
        }
    }
    let odd: Vec<String> =
        merged.iter().filter(|(a, b)| (b - a) % 2 == 1).map(|(a, b)| format!("{a} to {}", b - 1)).collect();
    if odd.len() > 1 {
        bail!(
            "samples {} are ranges of odd length: the error estimate pairs samples 2k and 2k + 1, so at most one range may be odd",
            odd.join(" and ")
        );
    }
    Ok(Samples { ranges: merged, total: pieces[0].samples.total })
}

/// One window of a merge and the pieces that render it (sample ranges of it).
struct Tile<'a> {
    window: Crop,
    pieces: Vec<&'a Piece>,
}

/// The pieces grouped by window, each window's pieces in the order given.
fn tiles(pieces: &[Piece]) -> Vec<Tile<'_>> {
    let mut tiles: Vec<Tile> = Vec::new();
    for p in pieces {
        match tiles.iter_mut().find(|t| t.window == p.window) {
            Some(t) => t.pieces.push(p),
            None => tiles.push(Tile { window: p.window, pieces: vec![p] }),
        }
    }
    tiles
}

/// The samples every tile holds, which must be the same for each.
fn common_samples(tiles: &[Tile]) -> Result<Samples> {
    let samples = tiles.iter().map(|t| union(&t.pieces)).collect::<Result<Vec<_>>>()?;
    for (t, s) in tiles.iter().zip(&samples).skip(1) {
        if *s != samples[0] {
            bail!(
                "{} holds samples {} of window {}, {} samples {} of window {}: every tile of a merge needs the same samples",
                t.pieces[0].path.display(),
                s.describe(),
                t.window.describe(),
                tiles[0].pieces[0].path.display(),
                samples[0].describe(),
                tiles[0].window.describe()
            );
        }
    }
    Ok(samples.into_iter().next().expect("at least one tile"))
}

/// The window the tiles make up, checked: no two overlap and together they
/// cover a rectangle, their bounding window.
fn covered(tiles: &[Tile]) -> Result<Crop> {
    for (i, a) in tiles.iter().enumerate() {
        for b in &tiles[i + 1..] {
            let (wa, wb) = (a.window, b.window);
            if wa.x0 < wb.x1 && wb.x0 < wa.x1 && wa.y0 < wb.y1 && wb.y0 < wa.y1 {
                bail!(
                    "{} and {} overlap: their windows {} and {} share pixel ({}, {})",
                    a.pieces[0].path.display(),
                    b.pieces[0].path.display(),
                    wa.describe(),
                    wb.describe(),
                    wa.x0.max(wb.x0),
                    wa.y0.max(wb.y0)
                );
            }
        }
    }
    let windows: Vec<Crop> = tiles.iter().map(|t| t.window).collect();
    let all = Crop {
        x0: windows.iter().map(|w| w.x0).min().expect("at least one tile"),
        y0: windows.iter().map(|w| w.y0).min().expect("at least one tile"),
        x1: windows.iter().map(|w| w.x1).max().expect("at least one tile"),
        y1: windows.iter().map(|w| w.y1).max().expect("at least one tile"),
    };
    let area: u64 = windows.iter().map(Crop::pixels).sum();
    if area < all.pixels() {
        // The topmost, then leftmost, pixel that no tile covers has a
        // covered pixel or the edge to its left and above it.
        let xs = std::iter::once(all.x0).chain(windows.iter().map(|w| w.x1));
        let ys: Vec<u32> = std::iter::once(all.y0).chain(windows.iter().map(|w| w.y1)).collect();
        let inside = |x: u32, y: u32| windows.iter().any(|w| (w.x0..w.x1).contains(&x) && (w.y0..w.y1).contains(&y));
        let gap = xs
            .flat_map(|x| ys.iter().map(move |&y| (y, x)))
            .filter(|&(y, x)| x < all.x1 && y < all.y1 && !inside(x, y))
            .min()
            .expect("an uncovered pixel at a tile's edge");
        bail!(
            "the tiles cover {area} of the {} pixels of window {} and not pixel ({}, {}): a tile is missing",
            all.pixels(),
            all.describe(),
            gap.1,
            gap.0
        );
    }
    Ok(all)
}

/// The sums of every tile's pieces, each tile placed in `window`.
fn merged_sums(tiles: &[Tile], window: Crop) -> Result<Sums> {
    let with_bias = tiles[0].pieces[0].sums.bias.is_some();
    let mut film = Accumulator::new(window.pixels())?;
    let mut bias = with_bias.then(|| Accumulator::new(window.pixels())).transpose()?;
    for t in tiles {
        let mut tile_film = Accumulator::new(t.window.pixels())?;
        let mut tile_bias = with_bias.then(|| Accumulator::new(t.window.pixels())).transpose()?;
        for p in &t.pieces {
            tile_film.merge(&p.sums.film);
            if let (Some(b), Some(other)) = (&mut tile_bias, &p.sums.bias) {
                b.merge(other);
            }
        }
        let at = (t.window.x0 - window.x0, t.window.y0 - window.y0);
        film.place(&tile_film, t.window.width(), at, window.width());
        if let (Some(b), Some(tile)) = (&mut bias, &tile_bias) {
            b.place(tile, t.window.width(), at, window.width());
        }
    }
    Ok(Sums { film, bias })
}

/// The metadata keys copied from the first piece: what defines the render.
const SHARED: [&str; 10] = [
    "method",
    "scene",
    "depth",
    "seed",
    "russian_roulette",
    "background",
    "environment",
    "version",
    "build",
    "piece_render",
];
/// The keys whose values the pieces' add up.
const SUMMED: [&str; 6] = ["render_seconds", "gpu_seconds", "rays", "dispatches", "submissions", "nonfinite_samples"];

/// The merged file's metadata: the render's, the pieces' summed figures
/// (GPU seconds per pass too), the most device memory a piece used, the
/// devices and the pieces it is made of.
fn merged_metadata(pieces: &[Piece], samples: &Samples) -> Vec<(String, String)> {
    let first = &pieces[0].metadata;
    let mut out: Vec<(String, String)> =
        SHARED.iter().filter_map(|k| first.get(*k).map(|v| (k.to_string(), v.clone()))).collect();
    out.push(("spp".into(), samples.count().to_string()));
    let passes: Vec<&String> = first.keys().filter(|k| k.starts_with("gpu_seconds_")).collect();
    for key in SUMMED.iter().map(|k| k.to_string()).chain(passes.into_iter().cloned()) {
        let values: Vec<f64> = pieces.iter().filter_map(|p| p.metadata.get(&key)?.parse().ok()).collect();
        if values.len() == pieces.len() {
            let total: f64 = values.iter().sum();
            let text = if key.contains("seconds") { format!("{total:.6}") } else { format!("{}", total as u64) };
            out.push((key, text));
        }
    }
    let peak = pieces.iter().filter_map(|p| p.metadata.get("peak_device_bytes")?.parse::<u64>().ok()).max();
    out.extend(peak.map(|b| ("peak_device_bytes".to_string(), b.to_string())));
    let mut devices: Vec<&str> = Vec::new();
    for device in pieces.iter().filter_map(|p| p.metadata.get("device").map(String::as_str)) {
        if !devices.contains(&device) {
            devices.push(device);
        }
    }
    out.push(("device".into(), devices.join("; ")));
    out.push(("piece_samples".into(), samples.describe()));
    out.push(("merged_pieces".into(), pieces.len().to_string()));
    let whole = Crop::whole(pieces[0].full.0, pieces[0].full.1);
    let from: Vec<String> = pieces
        .iter()
        .map(|p| match p.window == whole {
            true => format!("{} ({})", p.path.display(), p.samples.describe()),
            false => format!("{} ({}, crop {})", p.path.display(), p.samples.describe(), p.window.describe()),
        })
        .collect();
    out.push(("merged_from".into(), from.join(", ")));
    out
}

/// `pipecast merge OUT PIECE...`: the pieces of one render added up into
/// `out`: sample ranges of a window summed, windows placed (itself a piece,
/// so merges merge again); returns the summary line.
pub fn merge(out: &Path, inputs: &[PathBuf]) -> Result<String> {
    if out.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() != Some("exr") {
        bail!("{}: the merged file's name must end in .exr", out.display());
    }
    if inputs.is_empty() {
        bail!("merge needs at least one piece");
    }
    if let Some(p) = inputs.iter().find(|p| p.as_path() == out) {
        bail!("{}: the output is also a piece: name another file", p.display());
    }
    let pieces = inputs.iter().map(|p| Piece::read(p)).collect::<Result<Vec<_>>>()?;
    same_render(&pieces)?;
    let tiles = tiles(&pieces);
    let samples = common_samples(&tiles)?;
    let window = covered(&tiles)?;
    let (width, height) = pieces[0].full;
    let mut metadata = merged_metadata(&pieces, &samples);
    let cropped = window != Crop::whole(width, height);
    if cropped {
        metadata.push(("crop".into(), window.describe_in(width, height)));
    }
    let sums = merged_sums(&tiles, window)?;
    let spp = samples.count();
    let image: Image = sums.film.image(window.width(), window.height(), spp);
    let estimate = estimate(&sums.film, sums.bias.as_ref(), spp, window.width());
    metadata.extend(estimate.iter().flat_map(|e| e.pairs()));
    let placement = Placement { x: window.x0, y: window.y0, full_width: width, full_height: height };
    write_exr_with(out, &image, &placement, &metadata, channels(&sums))?;
    let seconds: f64 = pieces.iter().filter_map(|p| p.metadata.get("render_seconds")?.parse::<f64>().ok()).sum();
    let what = if tiles.len() > 1 { format!(" in {} tiles", tiles.len()) } else { String::new() };
    let crop = if cropped { format!(", crop {}", window.describe_in(width, height)) } else { String::new() };
    Ok(format!(
        "pipecast: merged {} pieces{what}, samples {} ({spp} spp, {seconds:.2} s of rendering{crop}) -> {}",
        pieces.len(),
        samples.describe(),
        out.display()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_ranges_read_back_and_refuse_what_is_not_one() {
        let s = Samples { ranges: vec![(0, 16), (32, 48)], total: 64 };
        assert_eq!(s.describe(), "0-16,32-48 of 64");
        assert_eq!(Samples::parse(&s.describe()), Some(s.clone()));
        assert_eq!(s.count(), 32);
        for bad in ["0-16", "16-0 of 64", "0-65 of 64", "0-16,8-20 of 64", "a-b of 4", ""] {
            assert_eq!(Samples::parse(bad), None, "{bad}");
        }
    }
}
