//! The film's sums on the device (`shaders/accumulate.wgsl`) are the host's
//! fixed-point sums (`film::Accumulator::add`) bit for bit: for values
//! across f32's range (zero, negative zero, subnormals, the 2^-64 cut, the
//! 2^62 cap, infinities and NaNs, random bit patterns), through
//! saturation of either sign, for additions split into tiles and sample
//! ranges at any boundary, with the rays and flags counted.

mod common;
use common::*;
use pipecast::render::contract::{FLAG_LOOP_LIMIT, FLAG_NONFINITE};
use pipecast::render::device_film::{DeviceFilm, FilmKernel};
use pipecast::render::film::{fixed, Accumulator};
use pipecast::render::RenderStats;

/// Film entries of `rows` samples of `n` pixels: pixel i's value cycles
/// through `values`, its rays and flags through a pattern of their own.
fn film(values: &[f32], n: u32, rows: u32, flags: bool) -> Vec<[u32; 4]> {
    (0..n * rows)
        .map(|k| {
            let v = |c: u32| values[((k * 3 + c) as usize * 7 + k as usize / 5) % values.len()].to_bits();
            let mut w = k % 23;
            if flags && k % 97 == 5 {
                w |= FLAG_NONFINITE;
            }
            if flags && k == (rows - 1) * n + n / 2 {
                w |= FLAG_LOOP_LIMIT;
            }
            [v(0), v(1), v(2), w]
        })
        .collect()
}

fn random_bits(count: usize) -> Vec<f32> {
    let mut x = 0x9e37_79b9_7f4a_7c15u64;
    (0..count)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            f32::from_bits((x >> 32) as u32)
        })
        .collect()
}

/// Pixels [p0, p1) of rows (samples) [r0, r1).
type Piece = ((u32, u32), (u32, u32));

/// Adds the film on the host and on the device (in `pieces`, with tiles
/// of `tile` pixels) and compares.
fn compare(values: &[f32], n: u32, rows: u32, tile: u32, pieces: &[Piece], what: &str) {
    let gpu = gpu();
    let entries = film(values, n, rows, true);
    let mut host = Accumulator::new(n as u64).unwrap();
    let mut stats = RenderStats::default();
    let loop_limit = host.add(&entries, 0, n, (0, rows), &mut stats).unwrap_err().to_string();
    let kernel = FilmKernel::new(&gpu).unwrap();
    let device = DeviceFilm::new(&gpu, n as u64, tile).unwrap();
    for &((p0, p1), (r0, r1)) in pieces {
        let piece: Vec<[u32; 4]> =
            (r0..r1).flat_map(|r| entries[(r * n + p0) as usize..(r * n + p1) as usize].to_vec()).collect();
        let buffer = gpu.buffer_with(&piece, "a film").unwrap();
        gpu.record(|r| device.record_add(r, &kernel, &buffer, (p0 as u64, p1 - p0), (r0, r1 - r0))).unwrap();
    }
    let (sums, counts) = device.download(&gpu).unwrap();
    assert_eq!(sums.fixed_sums().0, host.fixed_sums().0, "{what}: fixed-point sums");
    // Bit for bit, but for a NaN's payload (infinities of both signs meet in the f32 sums).
    let bits = |v: &f32| if v.is_nan() { f32::NAN.to_bits() } else { v.to_bits() };
    let odd_bits = |a: &Accumulator| a.fixed_sums().1.iter().flatten().map(bits).collect::<Vec<_>>();
    assert_eq!(odd_bits(&sums), odd_bits(&host), "{what}: odd-sample sums");
    assert_eq!((counts.rays, counts.nonfinite, counts.near_loop_limit), (stats.rays, stats.nonfinite, 1), "{what}");
    assert_eq!(device.check(&gpu).unwrap_err().to_string(), loop_limit, "{what}: the loop limit's error");
    assert_clean(&gpu);
}

#[test]
fn device_sums_are_the_hosts_bit_for_bit() {
    let edges = [
        0.0f32,
        -0.0,
        1.0,
        -1.0,
        0.1,
        3.5e-7,
        -2.5e-13,
        1e-12,
        1e-30,
        5.421e-20, // about 2^-64
        2.0f32.powi(-64),
        2.0f32.powi(-65),
        2.0f32.powi(-41) * 1.5,
        f32::MIN_POSITIVE,
        1e-40, // subnormal
        123456.78,
        -65504.0,
        1e18,
        2.0f32.powi(61) * 1.9,
        2.0f32.powi(62),
        -2.0f32.powi(62),
        f32::MAX,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::NAN,
    ];
    // Subnormal addends of the odd half could be flushed on a device, so
    // the random values keep normal magnitudes beside the edge cases.
    let mut values: Vec<f32> = random_bits(400).into_iter().filter(|v| v.is_finite() && v.is_normal()).collect();
    values.extend(edges.iter().filter(|v| v.abs() >= f32::MIN_POSITIVE || **v == 0.0));
    assert!(values.iter().any(|&v| fixed(v) == i128::MAX >> 1));
    compare(&values, 37, 40, 37, &[((0, 37), (0, 40))], "one addition");
    compare(&values, 37, 40, 16, &[((0, 37), (0, 40))], "tiles of 16");
    compare(
        &values,
        37,
        40,
        10,
        &[((0, 37), (0, 3)), ((0, 13), (3, 40)), ((13, 37), (3, 17)), ((13, 37), (17, 40))],
        "pieces of pixels and samples across tiles of 10",
    );
    // The fixed-point cut and cap on their own, with subnormals, which a
    // subnormal-flushing device drops from the odd half's f32 sums but
    // not from the exact sums (they are below 2^-64).
    let sums = |values: &[f32]| {
        let gpu = gpu();
        let kernel = FilmKernel::new(&gpu).unwrap();
        let entries = film(values, 5, 4, false);
        let device = DeviceFilm::new(&gpu, 5, 5).unwrap();
        let buffer = gpu.buffer_with(&entries, "a film").unwrap();
        gpu.record(|r| device.record_add(r, &kernel, &buffer, (0, 5), (0, 4))).unwrap();
        let mut host = Accumulator::new(5).unwrap();
        host.add(&entries, 0, 5, (0, 4), &mut RenderStats::default()).unwrap();
        (device.download(&gpu).unwrap().0.fixed_sums().0.to_vec(), host.fixed_sums().0.to_vec())
    };
    let (device, host) = sums(&edges);
    assert_eq!(device, host, "edge values");
}

#[test]
fn device_sums_saturate_as_the_hosts_do() {
    // 4 rows of 1e18-scale values saturate i128 in units of 2^-64 (2^63 =
    // 9.2e18): positive, negative, and mixed pixels.
    let big = [4e18f32, 3e18, 4e18, 3e18, -4e18, -3e18, -4e18, -3e18, 4e18, -4e18];
    compare(&big, 11, 6, 11, &[((0, 11), (0, 6))], "saturation");
}
