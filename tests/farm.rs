//! scripts/farm.py's pieces (its `--plan`, the commands its Ray tasks run):
//! run here one after another and merged, they give the single render's
//! image bit for bit. (Ray's scheduling and retries are Ray's; the farm's
//! run on a local cluster is in docs/pieces.md.)

use pipecast::image::read_exr;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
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
    let dir: PathBuf = std::env::temp_dir().join(format!("pipecast-farm-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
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
    let bits = |f: &str| read_exr(&dir.join(f)).unwrap().pixels.iter().map(|p| p.map(f32::to_bits)).collect::<Vec<_>>();
    assert_eq!(bits("merged.exr"), bits("one.exr"));
    // The farm sets the sample ranges itself.
    let own = Command::new("python3")
        .arg(root().join("scripts/farm.py"))
        .args(["--plan", "--", "render", "--sample-offset", "2"])
        .output()
        .unwrap();
    assert!(!own.status.success() && String::from_utf8_lossy(&own.stderr).contains("farm.py sets them"));
}
