//! The command line with good and bad input: bad input gets one clear line
//! naming the file and the problem, a non-zero exit, and no output file.

mod common;
use common::{glb, triangle_gltf};
use std::path::{Path, PathBuf};
use std::process::Command;

struct Run {
    ok: bool,
    stderr: String,
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pipecast-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn pipecast(dir: &Path, args: &[&str]) -> Run {
    let out = Command::new(env!("CARGO_BIN_EXE_pipecast"))
        .args(args)
        .current_dir(dir)
        .env("PIPECAST_VALIDATION", "1")
        .output()
        .expect("run pipecast");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "pipecast panicked: {stderr}");
    Run { ok: out.status.success(), stderr }
}

/// Renders `scene` tiny and expects a one-line error containing `needles`, and no files.
fn expect_error(dir: &Path, scene: &str, extra: &[&str], needles: &[&str]) {
    let mut args = vec!["render", scene, "--width", "8", "--height", "8", "--spp", "1", "-o", "out.exr", "-q"];
    args.extend_from_slice(extra);
    let r = pipecast(dir, &args);
    assert!(!r.ok, "expected failure for {scene} {extra:?}");
    let errors: Vec<&str> = r.stderr.lines().filter(|l| l.contains("error:")).collect();
    assert_eq!(errors.len(), 1, "one error line expected: {}", r.stderr);
    for n in needles {
        assert!(errors[0].contains(n), "error for {scene} {extra:?} should mention '{n}': {}", errors[0]);
    }
    assert!(!dir.join("out.exr").exists() && !dir.join("out.png").exists(), "no output after an error");
    let leftovers: Vec<_> =
        std::fs::read_dir(dir).unwrap().flatten().filter(|e| e.path().to_string_lossy().contains(".partial")).collect();
    assert!(leftovers.is_empty(), "partial files left: {leftovers:?}");
}

const TRI: [[f32; 3]; 3] = [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]];

#[test]
fn missing_and_malformed_files() {
    let d = dir("files");
    expect_error(&d, "nonexistent.gltf", &[], &["nonexistent.gltf", "cannot read"]);
    std::fs::write(d.join("text.gltf"), "this is not JSON").unwrap();
    expect_error(&d, "text.gltf", &[], &["text.gltf", "not a valid glTF"]);
    let (json, bin) = triangle_gltf(&TRI, [1.0, 1.0, 1.0]);
    let full = glb(&json, &bin);
    std::fs::write(d.join("cut.glb"), &full[..full.len() - 20]).unwrap();
    expect_error(&d, "cut.glb", &[], &["cut.glb"]);
    // External buffers: missing, then shorter than declared.
    let mut ext = json.clone();
    ext["buffers"][0]["uri"] = "mesh.bin".into();
    std::fs::write(d.join("external.gltf"), ext.to_string()).unwrap();
    expect_error(&d, "external.gltf", &[], &["external.gltf", "buffer"]);
    std::fs::write(d.join("mesh.bin"), &bin[..bin.len() / 2]).unwrap();
    expect_error(&d, "external.gltf", &[], &["external.gltf", "buffer"]);
    std::fs::write(d.join("mesh.bin"), &bin).unwrap();
    let ok = pipecast(
        &d,
        &["render", "external.gltf", "--width", "8", "--height", "8", "--spp", "1", "-o", "ext.exr", "-q"],
    );
    assert!(ok.ok, "a complete external buffer renders: {}", ok.stderr);
    // Percent-encoded file names are decoded; malformed escapes are an error.
    std::fs::write(d.join("my mesh.bin"), &bin).unwrap();
    ext["buffers"][0]["uri"] = "my%20mesh.bin".into();
    std::fs::write(d.join("spaced.gltf"), ext.to_string()).unwrap();
    let ok =
        pipecast(&d, &["render", "spaced.gltf", "--width", "8", "--height", "8", "--spp", "1", "-o", "sp.exr", "-q"]);
    assert!(ok.ok, "{}", ok.stderr);
    ext["buffers"][0]["uri"] = "bad%FFname.bin".into();
    std::fs::write(d.join("badname.gltf"), ext.to_string()).unwrap();
    expect_error(&d, "badname.gltf", &[], &["badname.gltf", "malformed URI"]);
}

#[test]
fn bad_geometry() {
    let d = dir("geometry");
    let (json, bin) = triangle_gltf(&[[f32::NAN, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [1.0; 3]);
    std::fs::write(d.join("nan.glb"), glb(&json, &bin)).unwrap();
    expect_error(&d, "nan.glb", &[], &["nan.glb", "non-finite"]);
    let (json, bin) = triangle_gltf(&[[f32::INFINITY, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], [1.0; 3]);
    std::fs::write(d.join("inf.glb"), glb(&json, &bin)).unwrap();
    expect_error(&d, "inf.glb", &[], &["inf.glb", "non-finite"]);
    let (json, bin) = triangle_gltf(&[[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]], [1.0; 3]);
    std::fs::write(d.join("flat.glb"), glb(&json, &bin)).unwrap();
    expect_error(&d, "flat.glb", &[], &["flat.glb", "no triangles"]);
    // An index past the vertices.
    let (mut json, mut bin) = triangle_gltf(&TRI, [1.0; 3]);
    let offset = bin.len();
    for i in [0u32, 1, 7] {
        bin.extend_from_slice(&i.to_le_bytes());
    }
    json["bufferViews"]
        .as_array_mut()
        .unwrap()
        .push(serde_json::json!({"buffer": 0, "byteOffset": offset, "byteLength": 12}));
    json["accessors"]
        .as_array_mut()
        .unwrap()
        .push(serde_json::json!({"bufferView": 1, "componentType": 5125, "count": 3, "type": "SCALAR"}));
    json["meshes"][0]["primitives"][0]["indices"] = 1.into();
    json["buffers"][0]["byteLength"] = bin.len().into();
    std::fs::write(d.join("index.glb"), glb(&json, &bin)).unwrap();
    expect_error(&d, "index.glb", &[], &["index.glb", "out of range"]);
    // An accessor that runs past its view.
    let (mut json, bin) = triangle_gltf(&TRI, [1.0; 3]);
    json["accessors"][0]["count"] = 300.into();
    std::fs::write(d.join("overrun.glb"), glb(&json, &bin)).unwrap();
    expect_error(&d, "overrun.glb", &[], &["overrun.glb"]);
}

#[test]
fn warnings_still_render() {
    let d = dir("warnings");
    // One good triangle and one of zero area.
    let mut tris = TRI.to_vec();
    tris.extend_from_slice(&[[0.0; 3], [1.0, 1.0, 1.0], [2.0, 2.0, 2.0]]);
    let (json, bin) = triangle_gltf(&tris, [1.0; 3]);
    std::fs::write(d.join("degenerate.glb"), glb(&json, &bin)).unwrap();
    let r =
        pipecast(&d, &["render", "degenerate.glb", "--width", "8", "--height", "8", "--spp", "1", "-o", "a.exr", "-q"]);
    assert!(r.ok && r.stderr.contains("zero-area"), "{}", r.stderr);
    assert!(d.join("a.exr").exists() && d.join("a.png").exists());
    // No emitters: a warning, and only the background lights the image.
    let (json, bin) = triangle_gltf(&TRI, [0.0; 3]);
    std::fs::write(d.join("dark.glb"), glb(&json, &bin)).unwrap();
    let r = pipecast(
        &d,
        &[
            "render",
            "dark.glb",
            "--width",
            "8",
            "--height",
            "8",
            "--spp",
            "4",
            "--background",
            "0.5,0.5,0.5",
            "-o",
            "b.exr",
            "-q",
        ],
    );
    assert!(r.ok && r.stderr.contains("no emissive"), "{}", r.stderr);
    let img = pipecast::image::read_exr(&d.join("b.exr")).unwrap();
    // Corner pixels miss the triangle and see the background exactly.
    assert_eq!(img.at(0, 0), [0.5; 3]);
}

#[test]
fn impossible_flags() {
    let d = dir("flags");
    for (flags, needle) in [
        (&["--spp", "0"][..], "--spp"),
        (&["--depth", "0"], "--depth"),
        (&["--depth", "100000"], "--depth"),
        (&["--width", "0"], "--width"),
        (&["--width", "1000000"], "1..=65536"),
        (&["--width", "20000", "--height", "20000"], "pixels"),
        (&["--batch", "0"], "--batch"),
        (&["--rr", "0"], "--rr"),
        (&["--progress-image", "watch.jpg"], "--progress-image watch.jpg"),
        (&["--progress-image", "no-such-folder/watch.png"], "no-such-folder"),
        (&["--time", "0"], "'0' for '--time"),
        (&["--time=-1"], "'-1' for '--time"),
        (&["--time", "inf"], "'inf' for '--time"),
        (&["--target-error", "0"], "'0' for '--target-error"),
        (&["--target-error", "nan"], "'nan' for '--target-error"),
        (&["--target-error=-0.5"], "'-0.5' for '--target-error"),
        (&["--method", "auto"], "--method auto needs --time or --target-error"),
        (&["--method", "auto", "--time", "1", "--grid", "64"], "whose settings --method auto chooses"),
        (&["--method", "auto", "--target-error", "0.01", "--jitter", "on"], "--jitter applies to pipe casting only"),
        (&["--method", "auto", "--target-error", "0.01", "--spp", "4"], "spp of at least 8"),
        (&["--exposure", "nan"], "--exposure"),
        (&["-o", "no-such-folder/x.exr"], "no-such-folder"),
        (&["-o", "picture.jpg"], ".exr"),
        (&["--camera", "3"], "--camera"),
        (&["--device", "no-such-gpu"], "no-such-gpu"),
        (&["--grid", "64"], "--method pipe"),
        (&["--gather"], "--method pipe"),
        (&["--max-triangles", "1"], "more than the limit of 1 (--memory and --max-triangles set it)"),
        (&["--jitter", "on"], "--method pipe"),
        (&["--camera-samples", "4"], "--method pipe"),
        (&["--method", "pipe", "--camera-samples", "0"], "'0' for '--camera-samples"),
        (&["--method", "pipe", "--camera-samples", "65"], "1 to 64"),
        (&["--method", "pipe", "--grid", "vertex", "--camera-samples", "2"], "with grid vertex"),
        (&["--method", "pipe", "--grid", "100000"], "'100000' for '--grid"),
        (&["--method", "pipe", "--grid", "4097"], "1 to 4096"),
        (&["--cell-pixels", "2"], "--method pipe"),
        (&["--cell-growth", "2"], "--method pipe"),
        (&["--short-segments", "1"], "--method pipe"),
        (&["--graph", "batches"], "--method pipe"),
        (&["--method", "pipe", "--short-segments", "65"], "'65' for '--short-segments"),
        (&["--method", "pipe", "--short-segments=-1"], "0 to 64 cell sides"),
        (&["--method", "pipe", "--grid", "vertex", "--short-segments", "1"], "with grid vertex"),
        (&["--method", "pipe", "--grid", "32", "--cell-pixels", "2"], "need grid adaptive"),
        (&["--method", "pipe", "--grid", "adaptive", "--cell-pixels", "0"], "--cell-pixels"),
        (&["--method", "pipe", "--grid", "adaptive", "--cell-pixels", "5000"], "'5000' for '--cell-pixels"),
        (&["--method", "pipe", "--grid", "adaptive", "--cell-growth", "0.5"], "'0.5' for '--cell-growth"),
        (&["--method", "pipe", "--memory", "1M"], "--memory"),
        (
            &[
                "--method", "pipe", "--memory", "16M", "--spp", "64", "--grid", "512", "--width", "256", "--height",
                "256",
            ],
            "memory budget",
        ),
    ] {
        let mut args = vec!["render", "-q"];
        if !flags.contains(&"--height") {
            args.extend_from_slice(&["--height", "8"]);
        }
        args.extend_from_slice(flags);
        if !flags.contains(&"-o") {
            args.extend_from_slice(&["-o", "out.exr"]);
        }
        let r = pipecast(&d, &args);
        assert!(!r.ok, "{flags:?} should fail");
        let line = r
            .stderr
            .lines()
            .find(|l| l.contains("error:"))
            .unwrap_or_else(|| panic!("{flags:?}: no error line: {}", r.stderr));
        assert!(line.contains(needle), "{flags:?}: error should mention {needle}: {line}");
        assert!(!d.join("out.exr").exists());
    }
    // clap rejects malformed values itself (exit code 2).
    for flags in [
        &["--background", "1,2"][..],
        &["--background", "-1,0,0"],
        &["--spp", "many"],
        &["--method", "photons"],
        &["--method", "pipe", "--grid", "0"],
        &["--method", "pipe", "--grid", "fine"],
        &["--method", "pipe", "--joint-normals", "maybe"],
        &["--method", "pipe", "--jitter", "yes"],
        &["--method", "pipe", "--camera-samples", "-1"],
        &["--method", "pipe", "--memory", "lots"],
        &["--method", "pipe", "--graph", "none"],
        &["--time", "soon"],
        &["--target-error", "small"],
    ] {
        let mut args = vec!["render", "-q"];
        args.extend_from_slice(flags);
        assert!(!pipecast(&d, &args).ok, "{flags:?} should fail");
    }
}

#[test]
fn pipe_casting_renders_with_its_statistics_in_the_exr() {
    let d = dir("pipe");
    let args = ["render", "--method", "pipe", "--width", "16", "--height", "16", "--spp", "2", "--stats"];
    let r = pipecast(&d, &args);
    assert!(r.ok, "{}", r.stderr);
    assert!(r.stderr.contains("pipecast: pipe 16x16"), "{}", r.stderr);
    for line in [
        "grid: adaptive",
        "cell_pixels:",
        "joints:",
        "records:",
        "edges:",
        "load_factor:",
        "longest_probe:",
        "paths_represented:",
        "graph: whole",
        "graph_batches: 1",
        // One batch: trace and sort, then the rest from its own buffers.
        "submissions_per_batch: 2.00",
        "sweep ",
    ] {
        assert!(r.stderr.contains(line), "--stats lacks '{line}': {}", r.stderr);
    }
    // Two batches in one graph: per batch trace and sort, level 0 with the
    // edge counts, and the writing of its segment; then the graph's sweeps
    // and each segment's resolve.
    let two = pipecast(&d, &[&args[..], &["--batch", "1"]].concat());
    assert!(two.ok, "{}", two.stderr);
    for line in ["graph_batches: 2", "submissions_per_batch: 4.50"] {
        assert!(two.stderr.contains(line), "--batch 1 --stats lacks '{line}': {}", two.stderr);
    }
    // Swept and resolved a batch at a time: trace and sort, then the rest.
    let batches = pipecast(&d, &[&args[..], &["--graph", "batches"]].concat());
    assert!(batches.ok, "{}", batches.stderr);
    for line in ["graph: batches", "graph_batches: 0", "submissions_per_batch: 2.00"] {
        assert!(batches.stderr.contains(line), "--graph batches --stats lacks '{line}': {}", batches.stderr);
    }
    let exr = String::from_utf8_lossy(&std::fs::read(d.join("render.exr")).unwrap()).into_owned();
    for key in
        ["pipecast:method", "pipecast:grid", "pipecast:joints", "pipecast:paths_per_ray", "pipecast:gpu_seconds_trace"]
    {
        assert!(exr.contains(key), "EXR metadata lacks {key}");
    }
    let img = pipecast::image::read_exr(&d.join("render.exr")).unwrap();
    assert!(img.pixels.iter().flatten().all(|v| v.is_finite()) && img.mean()[0] > 0.0);
}

#[test]
fn default_render_writes_exr_with_metadata_and_png() {
    let d = dir("default");
    let r = pipecast(&d, &["render", "--width", "16", "--height", "16", "--spp", "2", "--seed", "5", "--stats"]);
    assert!(r.ok, "{}", r.stderr);
    assert!(r.stderr.contains("Mrays/s"), "closing summary: {}", r.stderr);
    for line in [
        "statistics",
        "BVH of",
        "submissions: 1, dispatches: 2",
        "dispatch: 256 pixels x 2 samples",
        "rays:",
        "peak device memory",
        // The statistics kernel's counts: one camera ray a sample.
        "traversal (node visits and triangle tests per ray):",
        "camera: 512 rays,",
        "bounce: ",
        "shadow: ",
    ] {
        assert!(r.stderr.contains(line), "--stats lacks '{line}': {}", r.stderr);
    }
    let img = pipecast::image::read_exr(&d.join("render.exr")).unwrap();
    assert_eq!((img.width, img.height), (16, 16));
    let png = std::fs::read(d.join("render.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let exr = std::fs::read(d.join("render.exr")).unwrap();
    let text = String::from_utf8_lossy(&exr);
    for key in [
        "pipecast:method",
        "pipecast:spp",
        "pipecast:depth",
        "pipecast:seed",
        "pipecast:render_seconds",
        "pipecast:device",
        "pipecast:stopped_by",
        "pipecast:spp_limit",
        "pipecast:estimated_rel_mse",
        "pipecast:estimated_l2_rgb_variance",
        "pipecast:bvh_camera_rays",
        "pipecast:bvh_bounce_nodes_per_ray",
        "pipecast:bvh_shadow_tests_per_ray",
    ] {
        assert!(text.contains(key), "EXR metadata lacks {key}");
    }
    assert!(r.stderr.contains("estimated error: rel_mse"), "{}", r.stderr);
    // The render against itself has no error; a size mismatch is one clear line.
    let same = Command::new(env!("CARGO_BIN_EXE_pipecast"))
        .args(["compare", "render.exr", "render.exr"])
        .current_dir(&d)
        .output()
        .unwrap();
    assert!(same.status.success() && String::from_utf8_lossy(&same.stdout).contains("l2_rgb  0.000000e0"));
    let r =
        pipecast(&d, &["render", "--width", "8", "--spp", "1", "-o", "small.exr", "--reference", "render.exr", "-q"]);
    assert!(!r.ok && r.stderr.contains("--reference render.exr") && !d.join("small.exr").exists(), "{}", r.stderr);
    let r = pipecast(
        &d,
        &["render", "--width", "16", "--height", "16", "--spp", "1", "-o", "b.exr", "--reference", "render.exr"],
    );
    assert!(r.ok && r.stderr.contains("error against the reference: l1_gray"), "{}", r.stderr);
    let exr = String::from_utf8_lossy(&std::fs::read(d.join("b.exr")).unwrap()).into_owned();
    assert!(exr.contains("pipecast:error_l2_rgb"));
    let devices = Command::new(env!("CARGO_BIN_EXE_pipecast")).arg("devices").output().unwrap();
    assert!(devices.status.success() && String::from_utf8_lossy(&devices.stdout).contains("maxStorageBufferRange"));
}

#[test]
fn a_target_error_stops_the_render_and_says_so() {
    let d = dir("target");
    for method in ["path", "pipe", "auto"] {
        let args = ["render", "--width", "16", "--spp", "4096", "--target-error", "0.02", "--method", method];
        let r = pipecast(&d, &args);
        assert!(r.ok, "{}", r.stderr);
        assert!(r.stderr.contains("stopped by --target-error at"), "{method}: {}", r.stderr);
        let text = String::from_utf8_lossy(&std::fs::read(d.join("render.exr")).unwrap()).to_string();
        assert!(text.contains("target-error"), "{method}: the EXR says what stopped it");
        if method == "auto" {
            // The pilots and the choice, on the terminal and in the EXR.
            // (fewer than three pilots where one already met the target).
            assert!(r.stderr.contains("method auto"), "{}", r.stderr);
            let pilots = r.stderr.matches(" spp in ").count();
            assert!((1..=3).contains(&pilots), "one line per pilot: {}", r.stderr);
            assert!(text.contains("auto_choice") && text.contains("auto_pilot path"), "the EXR records the choice");
        }
    }
}

#[test]
fn a_progress_image_shows_the_render_so_far() {
    let d = dir("progress");
    for (file, magic) in [("watch.exr", &b"\x76\x2f\x31\x01"[..]), ("watch.png", &b"\x89PNG"[..])] {
        for method in ["path", "pipe"] {
            let args =
                ["render", "--width", "16", "--spp", "8", "--batch", "1", "--method", method, "--progress-image", file];
            let r = pipecast(&d, &args);
            assert!(r.ok, "{}", r.stderr);
            let bytes = std::fs::read(d.join(file)).unwrap();
            assert_eq!(&bytes[..4], magic, "{method}: {file} is an image");
            std::fs::remove_file(d.join(file)).unwrap();
        }
    }
    // The EXR's written image is a render of some of the samples.
    let r = pipecast(&d, &["render", "--width", "16", "--spp", "4", "--progress-image", "watch.exr", "--no-png"]);
    assert!(r.ok, "{}", r.stderr);
    let img = pipecast::image::read_exr(&d.join("watch.exr")).unwrap();
    assert_eq!((img.width, img.height), (16, 16));
    assert!(img.mean().iter().all(|&m| m > 0.0));
}
