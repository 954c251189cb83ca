//! The film's sums kept on the device: each dispatch's film is added to
//! per-pixel sums there (`shaders/accumulate.wgsl`) in the same submission,
//! exactly as `film::Accumulator::add` would add it on the host, so the
//! host reads one word after each submission (whether a sample came near
//! llvmpipe's loop limit) and the sums, with the rays and dropped samples
//! counted per pixel, only when it needs an image or an estimate. Reading
//! a 1024x1024 film back and adding it on the host took 27 to 34 ms a
//! sample on this project's machine (docs/performance.md): a ceiling of
//! about 0.3 billion rays a second on the Cornell box, whatever the GPU.
//! Pipe casting's films are still added on the host (`film.rs`): their
//! sums on the device took its graph's memory (docs/performance.md).

use super::contract::{AccumulateParams, FilmSums};
use super::film::{check_loop_limit, Accumulator, Fixed};
use super::kernels::KernelSource;
use crate::gpu::{Buffer, Gpu, Kernel, Recording};
use anyhow::{anyhow, bail, Result};

/// Most film rows (samples) one accumulate dispatch adds: each invocation
/// loops over them, far below llvmpipe's loop limit.
const ROWS_PER_DISPATCH: u32 = 4096;

/// The accumulate kernel, compiled once.
pub struct FilmKernel(Kernel);

impl FilmKernel {
    pub fn new(gpu: &Gpu) -> Result<FilmKernel> {
        Ok(FilmKernel(gpu.kernel(&KernelSource::Accumulate.compile("add", &[])?)?))
    }
}

/// A render's film sums on the device, in tiles of pixels each in a
/// binding of its own.
pub struct DeviceFilm {
    /// The sums of pixels [i * tile, (i + 1) * tile), the last tile's
    /// buffer as long as its pixels.
    tiles: Vec<Buffer>,
    tile: u32,
    pixels: u64,
    /// Above zero once a sample came near the loop limit, and its copy
    /// where the host reads it after each submission.
    near_limit: Buffer,
    near_limit_read: Buffer,
}

/// What a render's film entries have counted so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FilmCounts {
    pub rays: u64,
    pub nonfinite: u64,
    pub near_loop_limit: u64,
}

impl DeviceFilm {
    /// Zero sums for `pixels` pixels, in tiles of `tile`.
    pub fn new(gpu: &Gpu, pixels: u64, tile: u32) -> Result<DeviceFilm> {
        let entry = std::mem::size_of::<FilmSums>() as u64;
        let tiles = (0..pixels.div_ceil(tile as u64))
            .map(|i| gpu.buffer((pixels - i * tile as u64).min(tile as u64) * entry, "the film's sums"))
            .collect::<Result<Vec<_>>>()?;
        Ok(DeviceFilm {
            tiles,
            tile,
            pixels,
            near_limit: gpu.buffer(4, "the film's loop-limit flag")?,
            near_limit_read: gpu.readback_buffer(4, "the film's loop-limit flag")?,
        })
    }

    /// Records adding a dispatch's film, `count` rows of `n` entries
    /// (samples `first_sample`, `first_sample + 1`, ...) of pixels from
    /// `offset`, to the sums, a dispatch for each tile the pixels reach
    /// and each `ROWS_PER_DISPATCH` rows; then the loop-limit flag's copy
    /// for `check`.
    pub fn record_add(
        &self,
        r: &mut Recording,
        kernel: &FilmKernel,
        film: &Buffer,
        (offset, n): (u64, u32),
        (first_sample, count): (u32, u32),
    ) -> Result<()> {
        let end = offset + n as u64;
        if end > self.pixels {
            bail!("internal error: film pixels {offset}..{end} of {}", self.pixels);
        }
        let tile = self.tile as u64;
        let mut start = offset;
        while start < end {
            let stop = end.min((start / tile + 1) * tile);
            let sums = &self.tiles[(start / tile) as usize];
            let bindings = [("film", film), ("sums", sums), ("near_loop_limit", &self.near_limit)];
            let mut row = 0;
            while row < count {
                let rows = (count - row).min(ROWS_PER_DISPATCH);
                let p = AccumulateParams {
                    sums_offset: (start % tile) as u32,
                    pixel_count: (stop - start) as u32,
                    row_length: n,
                    first_column: (start - offset) as u32,
                    first_row: row,
                    row_count: rows,
                    first_sample: first_sample + row,
                };
                r.dispatch(&kernel.0, &bindings, &p, p.pixel_count)?;
                row += rows;
            }
            start = stop;
        }
        r.copy(&self.near_limit, &self.near_limit_read, 4);
        Ok(())
    }

    /// Fails the render if, as of the last submission that recorded an
    /// addition, a sample came near the loop limit.
    pub fn check(&self, gpu: &Gpu) -> Result<()> {
        if gpu.download_as::<u32>(&self.near_limit_read)?[0] > 0 {
            check_loop_limit(self.download(gpu)?.1.near_loop_limit)?;
        }
        Ok(())
    }

    /// The sums, read back, and what their samples counted.
    pub fn download(&self, gpu: &Gpu) -> Result<(Accumulator, FilmCounts)> {
        let mut read = Read::new(self.pixels)?;
        for tile in &self.tiles {
            read.tile(gpu, tile)?;
        }
        read.finish()
    }

    /// The same, at the end of a render: each tile is freed once read, so
    /// where device memory is the host's (lavapipe) the sums take little
    /// more than their larger copy (80 bytes a pixel on the device, 60 on
    /// the host) rather than both.
    pub fn into_sums(self, gpu: &Gpu) -> Result<(Accumulator, FilmCounts)> {
        let mut read = Read::new(self.pixels)?;
        for tile in self.tiles {
            read.tile(gpu, &tile)?;
        }
        read.finish()
    }
}

/// Sums being read back, tile by tile.
struct Read {
    sum: Vec<[Fixed; 3]>,
    odd: Vec<[f32; 3]>,
    counts: FilmCounts,
}

impl Read {
    fn new(pixels: u64) -> Result<Read> {
        let too_big =
            || anyhow!("cannot allocate the host's {} MiB of film sums for {pixels} pixels", (pixels * 60) >> 20);
        let (mut sum, mut odd) = (Vec::new(), Vec::new());
        sum.try_reserve_exact(pixels as usize).map_err(|_| too_big())?;
        odd.try_reserve_exact(pixels as usize).map_err(|_| too_big())?;
        Ok(Read { sum, odd, counts: FilmCounts::default() })
    }

    fn tile(&mut self, gpu: &Gpu, tile: &Buffer) -> Result<()> {
        for s in gpu.download_as::<FilmSums>(tile)? {
            self.sum.push([s.red, s.green, s.blue].map(i128_of));
            self.odd.push([s.odd[0], s.odd[1], s.odd[2]]);
            self.counts.rays += s.counts[0] as u64 | (s.counts[1] as u64) << 32;
            self.counts.nonfinite += s.counts[2] as u64;
            self.counts.near_loop_limit += s.counts[3] as u64;
        }
        Ok(())
    }

    fn finish(self) -> Result<(Accumulator, FilmCounts)> {
        Ok((Accumulator::from_sums(self.sum, self.odd)?, self.counts))
    }
}

/// An i128 from its four u32 words, least significant first.
fn i128_of(w: [u32; 4]) -> Fixed {
    (w[0] as u128 | (w[1] as u128) << 32 | (w[2] as u128) << 64 | (w[3] as u128) << 96) as i128
}
