//! A render in pieces (`render --sample-offset --total-spp --crop`,
//! `pipecast merge`): the path tracer's merged sample ranges and tiles are
//! the single render's image bit for bit; pipe casting's sample ranges are
//! its pieces' images weighted by their samples, its tiles placed, and the
//! merge's error falls with the samples and is estimated as a single
//! render's is; a merge of anything but disjoint pieces of one render that
//! cover a window is refused in one line with no output.

use pipecast::image::{read_exr, read_exr_file, Image};
use std::path::{Path, PathBuf};
use std::process::Command;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pipecast-pieces-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs pipecast in `dir`: (success, stderr).
fn pipecast(dir: &Path, args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_pipecast")).args(args).current_dir(dir).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "pipecast panicked: {stderr}");
    (out.status.success(), stderr)
}

/// Renders `scene` at 32x32 into `out` with `extra` flags.
fn render(dir: &Path, scene: &str, out: &str, extra: &[&str]) {
    let mut args = vec!["render", scene, "--width", "32", "--height", "32", "-o", out, "--no-png", "-q"];
    args.extend_from_slice(extra);
    let (ok, stderr) = pipecast(dir, &args);
    assert!(ok, "{args:?}: {stderr}");
}

fn scene(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(name).display().to_string()
}

fn bits(path: &Path) -> Vec<[u32; 3]> {
    read_exr(path).unwrap().pixels.iter().map(|p| p.map(f32::to_bits)).collect()
}

fn estimate(path: &Path) -> f64 {
    read_exr_file(path).unwrap().metadata["estimated_rel_mse"].parse().unwrap()
}

#[test]
fn the_path_tracer_s_pieces_merge_into_the_single_render_bit_for_bit() {
    let d = dir("path");
    // Mirror and glass at depth 10: caustics' fireflies beside dark pixels.
    let s = scene("mirror-glass.gltf");
    let flags = ["--spp", "12", "--depth", "10", "--seed", "7"];
    render(&d, &s, "one.exr", &flags);
    let piece = |name: &str, first: &str, spp: &str| {
        render(
            &d,
            &s,
            name,
            &["--sample-offset", first, "--spp", spp, "--total-spp", "12", "--depth", "10", "--seed", "7"],
        )
    };
    piece("a.exr", "0", "4");
    piece("b.exr", "4", "6");
    piece("c.exr", "10", "2");
    let (ok, stderr) = pipecast(&d, &["merge", "abc.exr", "c.exr", "a.exr", "b.exr"]);
    assert!(ok, "{stderr}");
    assert!(stderr.contains("merged 3 pieces, samples 0-12 of 12 (12 spp"), "{stderr}");
    assert_eq!(bits(&d.join("abc.exr")), bits(&d.join("one.exr")), "the merge is the single render");
    // A merge of merges: the same bits.
    assert!(pipecast(&d, &["merge", "ab.exr", "a.exr", "b.exr"]).0);
    assert!(pipecast(&d, &["merge", "ab-c.exr", "ab.exr", "c.exr"]).0);
    assert_eq!(bits(&d.join("ab-c.exr")), bits(&d.join("one.exr")));
    // The error estimate from the merged halves (their f32 sums round in another order).
    let (merged, single) = (estimate(&d.join("abc.exr")), estimate(&d.join("one.exr")));
    assert!((merged / single - 1.0).abs() < 1e-4, "merged estimate {merged}, the single render's {single}");
    let meta = read_exr_file(&d.join("abc.exr")).unwrap().metadata;
    assert_eq!(meta["spp"], "12");
    assert_eq!(meta["merged_pieces"], "3");
    assert_eq!(meta["piece_samples"], "0-12 of 12");
    // A gap in the samples: the render of the samples there are.
    assert!(pipecast(&d, &["merge", "ac.exr", "a.exr", "c.exr"]).0);
    let gap = read_exr_file(&d.join("ac.exr")).unwrap().metadata;
    assert_eq!((gap["spp"].as_str(), gap["piece_samples"].as_str()), ("6", "0-4,10-12 of 12"));
    let seconds: f64 = ["a.exr", "b.exr", "c.exr"]
        .iter()
        .map(|f| read_exr_file(&d.join(f)).unwrap().metadata["render_seconds"].parse::<f64>().unwrap())
        .sum();
    let merged_seconds: f64 = meta["render_seconds"].parse().unwrap();
    assert!((merged_seconds - seconds).abs() < 1e-5, "{merged_seconds} against {seconds}");
}

#[test]
fn pipe_casting_s_pieces_are_weighted_by_their_samples() {
    let d = dir("pipe");
    let s = scene("cornell-box.gltf");
    let piece = |name: &str, first: &str, spp: &str| {
        render(&d, &s, name, &["--method", "pipe", "--sample-offset", first, "--spp", spp, "--total-spp", "12"])
    };
    piece("a.exr", "0", "4");
    piece("b.exr", "4", "8");
    let (ok, stderr) = pipecast(&d, &["merge", "ab.exr", "a.exr", "b.exr"]);
    assert!(ok, "{stderr}");
    let (a, b, ab) = (
        read_exr(&d.join("a.exr")).unwrap(),
        read_exr(&d.join("b.exr")).unwrap(),
        read_exr(&d.join("ab.exr")).unwrap(),
    );
    for ((pa, pb), m) in a.pixels.iter().zip(&b.pixels).zip(&ab.pixels) {
        for c in 0..3 {
            let weighted = (4.0 * pa[c] as f64 + 8.0 * pb[c] as f64) / 12.0;
            assert!((m[c] as f64 - weighted).abs() <= 1e-6 * weighted.abs().max(1e-3), "{} against {weighted}", m[c]);
        }
    }
    assert_ne!(a.pixels, b.pixels, "independent pieces");
    let meta = read_exr_file(&d.join("ab.exr")).unwrap().metadata;
    assert_eq!(meta["method"], "pipe");
    assert!(meta.contains_key("estimated_rel_mse_bias"), "the merged bias estimate");
}

/// A 37x29 image (odd sides) in four tiles that do not divide it evenly:
/// (name, window).
const TILES: [(&str, &str); 4] =
    [("tl.exr", "0,0,20,11"), ("tr.exr", "20,0,37,11"), ("bl.exr", "0,11,13,29"), ("br.exr", "13,11,37,29")];

#[test]
fn the_path_tracer_s_tiles_merge_into_the_single_render_bit_for_bit() {
    let d = dir("tiles");
    let s = scene("mirror-glass.gltf");
    let size = ["--width", "37", "--height", "29", "--depth", "10", "--seed", "5"];
    let run = |name: &str, extra: &[&str]| {
        let args = [&["render", &s, "-o", name, "--no-png", "-q"][..], &size, extra].concat();
        let (ok, stderr) = pipecast(&d, &args);
        assert!(ok, "{args:?}: {stderr}");
    };
    run("one.exr", &["--spp", "6"]);
    // Three tiles whole, the fourth as two sample ranges.
    for (name, window) in &TILES[..3] {
        run(name, &["--crop", window, "--spp", "6"]);
    }
    run("br-a.exr", &["--crop", TILES[3].1, "--spp", "2", "--total-spp", "6"]);
    run("br-b.exr", &["--crop", TILES[3].1, "--spp", "4", "--sample-offset", "2", "--total-spp", "6"]);
    let file = read_exr_file(&d.join("tr.exr")).unwrap();
    assert_eq!((file.image.width, file.image.height), (17, 11));
    let p = file.placement;
    assert_eq!((p.x, p.y, p.full_width, p.full_height), (20, 0, 37, 29), "the data window in the display window");
    assert_eq!(file.metadata["crop"], "20,0,37,11 of 37x29");
    let (ok, stderr) = pipecast(&d, &["merge", "all.exr", "br-b.exr", "tl.exr", "bl.exr", "br-a.exr", "tr.exr"]);
    assert!(ok, "{stderr}");
    assert!(stderr.contains("merged 5 pieces in 4 tiles, samples 0-6 of 6"), "{stderr}");
    assert_eq!(bits(&d.join("all.exr")), bits(&d.join("one.exr")), "the tiles are the single render");
    let (merged, single) = (estimate(&d.join("all.exr")), estimate(&d.join("one.exr")));
    assert!((merged / single - 1.0).abs() < 1e-4, "merged estimate {merged}, the single render's {single}");
    // Two tiles that make a rectangle: a crop of the single render, bit for bit.
    assert!(pipecast(&d, &["merge", "top.exr", "tr.exr", "tl.exr"]).0);
    let top = read_exr_file(&d.join("top.exr")).unwrap();
    assert_eq!(top.metadata["crop"], "0,0,37,11 of 37x29");
    let window = read_exr(&d.join("one.exr")).unwrap().window((0, 0), 37, 11);
    let tile_bits = |i: &Image| i.pixels.iter().map(|p| p.map(f32::to_bits)).collect::<Vec<_>>();
    assert_eq!(tile_bits(&top.image), tile_bits(&window));
    // A crop is compared with its window of the whole image, and measured against it.
    let o =
        Command::new(env!("CARGO_BIN_EXE_pipecast")).args(["compare", "tr.exr", "one.exr"]).current_dir(&d).output();
    let o = o.unwrap();
    let (ok, out) = (o.status.success(), String::from_utf8_lossy(&o.stdout).into_owned());
    assert!(ok && out.contains("(17x11)") && out.contains("l2_rgb  0.000000e0"), "{out}");
    run("ref.exr", &["--crop", "20,0,37,11", "--spp", "6", "--reference", "one.exr"]);
    let errors = read_exr_file(&d.join("ref.exr")).unwrap().metadata;
    assert_eq!(errors["error_l2_rgb"].parse::<f64>().unwrap(), 0.0);
    // The preview is the window alone.
    let (ok, stderr) =
        pipecast(&d, &[&["render", &s, "-o", "p.exr", "-q", "--spp", "2", "--crop", "3,4,10,6"][..], &size].concat());
    assert!(ok, "{stderr}");
    let png = std::fs::File::open(d.join("p.png")).unwrap();
    let info = png::Decoder::new(std::io::BufReader::new(png)).read_info().unwrap();
    assert_eq!((info.info().width, info.info().height), (7, 2));
}

/// Mitsuba 3's converged 64x64 Cornell box (tests/data).
fn mitsuba_cornell() -> Image {
    read_exr(&Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cornell-box-mitsuba-64.exr")).unwrap()
}

fn rel_mse(path: &Path, reference: &Image) -> f64 {
    pipecast::image::Errors::between(&read_exr(path).unwrap(), reference).unwrap().rel_mse
}

#[test]
fn pipe_casting_s_tiles_converge_and_estimate_their_error_as_one_render_does() {
    let d = dir("pipe-tiles");
    let s = scene("cornell-box.gltf");
    let reference = mitsuba_cornell();
    let quadrants = ["0,0,32,32", "32,0,64,32", "0,32,32,64", "32,32,64,64"];
    let mut measured = Vec::new();
    for spp in ["16", "64"] {
        let size = ["--method", "pipe", "--width", "64", "--height", "64", "--spp", spp];
        let mut names = Vec::new();
        for (i, window) in quadrants.iter().enumerate() {
            let name = format!("{spp}-{i}.exr");
            let (ok, stderr) =
                pipecast(&d, &[&["render", &s, "-o", &name, "--no-png", "-q", "--crop", window][..], &size].concat());
            assert!(ok, "{stderr}");
            names.push(name);
        }
        let merged = format!("{spp}.exr");
        let args: Vec<&str> = ["merge", merged.as_str()].into_iter().chain(names.iter().map(String::as_str)).collect();
        let (ok, stderr) = pipecast(&d, &args);
        assert!(ok, "{stderr}");
        let (e, est) = (rel_mse(&d.join(&merged), &reference), estimate(&d.join(&merged)));
        // A single render's estimate is within 1.5x of its measured error (tests/estimate.rs).
        assert!((1.0 / 1.5..=1.5).contains(&(est / e)), "{spp} spp in 4 tiles: estimated {est:.3e}, measured {e:.3e}");
        measured.push(e);
    }
    assert!(measured[1] < 0.5 * measured[0], "rel MSE {:.3e} at 16 spp, {:.3e} at 64", measured[0], measured[1]);
    // Each tile's graph holds only its own paths: docs/pieces.md measures
    // 1.5 times one render's relative MSE in 2x2 tiles.
    let one = ["render", &s, "-o", "one.exr", "--no-png", "-q", "--method", "pipe", "--width", "64", "--height", "64"];
    let (ok, stderr) = pipecast(&d, &[&one[..], &["--spp", "64"]].concat());
    assert!(ok, "{stderr}");
    let single = rel_mse(&d.join("one.exr"), &reference);
    assert!(measured[1] < 2.0 * single, "4 tiles {:.3e}, one render {single:.3e}", measured[1]);
}

/// `pipecast ARGS` fails with one error line containing `needles`, and
/// writes no `out`.
fn refused(d: &Path, args: &[&str], out: &str, needles: &[&str]) {
    let (ok, stderr) = pipecast(d, args);
    assert!(!ok, "{args:?} was accepted");
    let errors: Vec<&str> = stderr.lines().filter(|l| l.contains("error:")).collect();
    assert_eq!(errors.len(), 1, "{args:?}: {stderr}");
    for n in needles {
        assert!(errors[0].contains(n), "{args:?}: '{}' should name '{n}'", errors[0]);
    }
    assert!(!d.join(out).exists(), "{args:?} wrote {out}");
}

#[test]
fn merges_and_pieces_that_are_not_one_render_are_refused() {
    let d = dir("refused");
    let s = scene("cornell-box.gltf");
    let piece = |name: &str, first: &str, spp: &str, extra: &[&str]| {
        let mut args = vec!["--sample-offset", first, "--spp", spp, "--total-spp", "16"];
        args.extend_from_slice(extra);
        render(&d, &s, name, &args)
    };
    piece("a.exr", "0", "8", &[]);
    piece("overlap.exr", "4", "8", &[]);
    piece("seed.exr", "8", "8", &["--seed", "3"]);
    piece("pipe.exr", "8", "8", &["--method", "pipe"]);
    piece("odd1.exr", "0", "3", &[]);
    piece("odd2.exr", "4", "3", &[]);
    render(&d, &s, "whole.exr", &["--spp", "4"]);
    fn merge<'a>(pieces: &[&'a str]) -> Vec<&'a str> {
        [&["merge", "out.exr"][..], pieces].concat()
    }
    refused(&d, &merge(&["a.exr", "overlap.exr"]), "out.exr", &["a.exr", "overlap.exr", "both hold samples 4 to 7"]);
    refused(&d, &merge(&["a.exr", "seed.exr"]), "out.exr", &["seed.exr", "another render"]);
    refused(&d, &merge(&["a.exr", "pipe.exr"]), "out.exr", &["pipe.exr", "another render"]);
    refused(&d, &merge(&["odd1.exr", "odd2.exr"]), "out.exr", &["0 to 2", "4 to 6", "odd"]);
    refused(&d, &merge(&["a.exr", "whole.exr"]), "out.exr", &["whole.exr", "not a piece"]);
    refused(&d, &merge(&["a.exr", "missing.exr"]), "out.exr", &["missing.exr"]);
    refused(&d, &["merge", "a.exr", "a.exr"], "nothing.exr", &["a.exr", "also a piece"]);
    refused(&d, &["merge", "out.png", "a.exr"], "out.png", &["out.png", ".exr"]);
    // The pieces themselves.
    let tiny = ["render", &s, "--width", "8", "--height", "8", "-o", "bad.exr", "-q"];
    refused(&d, &[&tiny[..], &["--sample-offset", "3"]].concat(), "bad.exr", &["--sample-offset", "odd"]);
    let beyond = [&tiny[..], &["--sample-offset", "8", "--spp", "8", "--total-spp", "12"]].concat();
    refused(&d, &beyond, "bad.exr", &["8 to 15", "12"]);
    let auto = [&tiny[..], &["--method", "auto", "--time", "1", "--sample-offset", "2"]].concat();
    refused(&d, &auto, "bad.exr", &["--sample-offset", "--method path or pipe"]);
    let auto = [&tiny[..], &["--method", "auto", "--time", "1", "--crop", "0,0,4,4"]].concat();
    refused(&d, &auto, "bad.exr", &["--crop", "--method path or pipe"]);
    for (crop, needle) in [("0,0,9,4", "not a window of the 8x8 image"), ("2,0,2,4", "empty window"), ("1,2,3", "four")]
    {
        refused(&d, &[&tiny[..], &["--crop", crop]].concat(), "bad.exr", &[crop, needle]);
    }
}

#[test]
fn tiles_that_overlap_leave_a_gap_or_hold_other_samples_are_refused() {
    let d = dir("refused-tiles");
    let s = scene("cornell-box.gltf");
    let tile = |name: &str, window: &str, extra: &[&str]| {
        let mut args = vec!["--width", "37", "--height", "29", "--spp", "2", "--crop", window];
        args.extend_from_slice(extra);
        let full = [&["render", &s, "-o", name, "--no-png", "-q"][..], &args].concat();
        let (ok, stderr) = pipecast(&d, &full);
        assert!(ok, "{stderr}");
    };
    for (name, window) in TILES {
        tile(name, window, &["--total-spp", "4"]);
    }
    tile("wide.exr", "0,0,21,11", &["--total-spp", "4"]);
    tile("later.exr", "13,11,37,29", &["--sample-offset", "2", "--total-spp", "4"]);
    let merge = |pieces: &[&'static str]| -> Vec<&'static str> { [&["merge", "out.exr"][..], pieces].concat() };
    refused(
        &d,
        &merge(&["wide.exr", "tr.exr", "bl.exr", "br.exr"]),
        "out.exr",
        &["wide.exr", "tr.exr", "overlap", "(20, 0)"],
    );
    refused(
        &d,
        &merge(&["tl.exr", "tr.exr", "br.exr"]),
        "out.exr",
        &["cover 839 of the 1073 pixels", "(0, 11)", "a tile is missing"],
    );
    refused(
        &d,
        &merge(&["tl.exr", "tr.exr", "bl.exr", "later.exr"]),
        "out.exr",
        &["later.exr", "samples 2-4 of 4", "the same samples"],
    );
}
