//! A render in pieces (`render --sample-offset --total-spp`, `pipecast
//! merge`): the path tracer's merged pieces are the single render's image
//! bit for bit; pipe casting's are its pieces' images weighted by their
//! samples; a merge of anything but disjoint pieces of one render is
//! refused in one line with no output.

use pipecast::image::{read_exr, read_exr_file};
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
}
