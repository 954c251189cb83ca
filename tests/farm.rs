//! scripts/farm.py: its pieces (`--plan`, the commands its Ray tasks run),
//! run here one after another and merged, give the single render's image
//! bit for bit; and on a local Ray cluster of two workers that the farm
//! starts and stops (`--local 2`), a piece whose render fails once and a
//! piece whose worker dies once are retried by Ray and the merge is the
//! single render's image, while a piece that fails every time stops the
//! farm with its error and no output. Ray is installed by the README's
//! install line (scripts/requirements-farm.txt); without it the Ray test
//! fails, saying so.

use pipecast::image::read_exr;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pipecast-farm-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn bits(path: &Path) -> Vec<[u32; 3]> {
    read_exr(path).unwrap().pixels.iter().map(|p| p.map(f32::to_bits)).collect()
}

fn pipecast(dir: &Path, args: &[&str]) {
    let out = Command::new(env!("CARGO_BIN_EXE_pipecast")).args(args).current_dir(dir).output().unwrap();
    assert!(out.status.success(), "pipecast {args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

/// farm.py's plan for `render ARGS` in `pieces`: each piece's arguments.
fn plan(pieces: u32, args: &[&str]) -> Vec<Vec<String>> {
    let out = Command::new("python3")
        .arg(root().join("scripts/farm.py"))
        .args(["--plan", "--pieces", &pieces.to_string(), "--", "render"])
        .args(args)
        .output()
        .expect("python3 (the install line installs it)");
    assert!(out.status.success(), "farm.py --plan: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).unwrap().lines().map(|l| l.split(' ').map(String::from).collect()).collect()
}

#[test]
fn the_farm_s_pieces_merge_into_the_single_render() {
    let dir = dir("plan");
    let scene = root().join("scenes/mirror-glass.gltf").display().to_string();
    let flags = [scene.as_str(), "--spp", "17", "--depth", "10", "--width", "32", "--height", "32"];
    let pieces = plan(3, &flags);
    assert_eq!(pieces.len(), 3);
    let mut names = Vec::new();
    for args in &pieces {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        pipecast(&dir, &args);
        names.push(args[args.iter().position(|a| *a == "-o").unwrap() + 1].to_string());
    }
    let mut merge = vec!["merge", "merged.exr"];
    merge.extend(names.iter().map(String::as_str));
    pipecast(&dir, &merge);
    pipecast(&dir, &[&["render"][..], &flags, &["-o", "one.exr", "--no-png", "-q"]].concat());
    assert_eq!(bits(&dir.join("merged.exr")), bits(&dir.join("one.exr")));
    // The farm sets the sample ranges itself.
    let own = Command::new("python3")
        .arg(root().join("scripts/farm.py"))
        .args(["--plan", "--", "render", "--sample-offset", "2"])
        .output()
        .unwrap();
    assert!(!own.status.success() && String::from_utf8_lossy(&own.stderr).contains("farm.py sets them"));
}

/// A stand-in for the pipecast binary on the workers: the pieces at sample
/// offset 2 fail on their first run with a render error (always, with
/// `always`), those at offset 4 kill their Ray worker on their first run;
/// every other run is pipecast's.
fn flaky_binary(dir: &Path, always: bool) -> PathBuf {
    let marker = |k: u32| dir.join(format!("failed-{k}")).display().to_string();
    let fail = if always { "true".to_string() } else { format!("[ ! -e {0} ] && touch {0}", marker(2)) };
    let script = format!(
        "#!/bin/sh\ncase \"$*\" in\n  *\"--sample-offset 2 \"*) if {fail}; then echo 'pipecast: error: injected failure' >&2; exit 1; fi ;;\n  *\"--sample-offset 4 \"*) if [ ! -e {m4} ]; then touch {m4}; kill -9 $PPID; exit 1; fi ;;\nesac\nexec {bin} \"$@\"\n",
        m4 = marker(4),
        bin = env!("CARGO_BIN_EXE_pipecast")
    );
    let path = dir.join("flaky.sh");
    std::fs::write(&path, script).unwrap();
    Command::new("chmod").arg("+x").arg(&path).status().unwrap();
    path
}

/// Runs farm.py in `dir` on a local cluster of two workers: (success, its output).
fn farm(dir: &Path, binary: &Path, args: &[&str]) -> (bool, String) {
    let out = Command::new("python3")
        .arg(root().join("scripts/farm.py"))
        .args(["--local", "2", "--retries", "2", "--pipecast"])
        .arg(binary)
        .args(args)
        .current_dir(dir)
        .env("RAY_USAGE_STATS_ENABLED", "0")
        .output()
        .unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    (out.status.success(), text)
}

#[test]
fn the_farm_on_a_local_ray_cluster_retries_failed_pieces() {
    let ray = Command::new("python3").args(["-c", "import ray; print(ray.__version__)"]).output().unwrap();
    assert!(
        ray.status.success(),
        "Ray is not installed (pip install -r scripts/requirements-farm.txt, as the README's install line does): {}",
        String::from_utf8_lossy(&ray.stderr).lines().last().unwrap_or("")
    );
    let dir = dir("ray");
    let binary = flaky_binary(&dir, false);
    let render = ["--pieces", "3", "--tiles", "2x1", "--", "render", "--spp", "6", "--width", "33", "--height", "21"];
    let (ok, stderr) = farm(&dir, &binary, &[&render[..], &["-o", "farm.exr"]].concat());
    assert!(ok, "farm.py: {stderr}");
    assert!(dir.join("failed-2").exists() && dir.join("failed-4").exists(), "both injected failures ran");
    assert!(stderr.contains("merged 6 pieces in 2 tiles, samples 0-6 of 6"), "{stderr}");
    let workers: std::collections::BTreeSet<&str> =
        stderr.lines().filter_map(|l| l.split(", worker ").nth(1)?.split(')').next()).collect();
    assert!(workers.len() >= 2, "the pieces ran on {workers:?}: {stderr}");
    pipecast(&dir, &["render", "--spp", "6", "--width", "33", "--height", "21", "-o", "one.exr", "--no-png", "-q"]);
    assert_eq!(bits(&dir.join("farm.exr")), bits(&dir.join("one.exr")), "the farm's render is the single render");
    // A piece that fails at every try: the farm stops, and merges nothing.
    let always = flaky_binary(&dir, true);
    let (ok, stderr) = farm(&dir, &always, &[&render[..], &["-o", "never.exr"]].concat());
    assert!(!ok, "{stderr}");
    assert!(
        stderr.contains("failed after its retries, nothing merged: ") && stderr.contains("injected failure"),
        "{stderr}"
    );
    assert!(!dir.join("never.exr").exists());
}
