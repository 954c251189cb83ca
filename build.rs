//! Records what built the binary, for the benchmark's records and the
//! reference cache (`src/bench`): the commit and whether the renderer's
//! sources differed from it (from git, "unknown" without it), a hash of
//! those sources themselves (the Rust, the kernels, the lock file), and the
//! build profile.

use std::path::{Path, PathBuf};
use std::process::Command;

/// What the renderer is made of: a change here changes its images.
const SOURCES: [&str; 5] = ["src", "shaders", "Cargo.toml", "Cargo.lock", "build.rs"];

fn main() {
    for s in SOURCES {
        println!("cargo:rerun-if-changed={s}");
    }
    for g in [".git/HEAD", ".git/index"] {
        if Path::new(g).exists() {
            println!("cargo:rerun-if-changed={g}");
        }
    }
    let git = |args: &[&str]| {
        Command::new("git")
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
    };
    let commit = git(&["rev-parse", "--short=7", "HEAD"]).unwrap_or_else(|| "unknown".into());
    let mut status = vec!["status", "--porcelain", "--"];
    status.extend(SOURCES);
    let dirty = git(&status).map_or("unknown".to_string(), |s| (!s.is_empty()).to_string());
    println!("cargo:rustc-env=PIPECAST_COMMIT={commit}");
    println!("cargo:rustc-env=PIPECAST_DIRTY={dirty}");
    println!("cargo:rustc-env=PIPECAST_SOURCE_HASH={:016x}", source_hash());
    println!("cargo:rustc-env=PIPECAST_PROFILE={}", std::env::var("PROFILE").unwrap_or_default());
}

/// FNV-1a over every source file's path and bytes, in path order.
fn source_hash() -> u64 {
    let mut files = Vec::new();
    for s in SOURCES {
        collect(Path::new(s), &mut files);
    }
    files.sort();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h = (h ^ b as u64).wrapping_mul(0x100_0000_01b3);
        }
        h = (h ^ 0xff).wrapping_mul(0x100_0000_01b3);
    };
    for f in files {
        eat(f.to_string_lossy().as_bytes());
        eat(&std::fs::read(&f).unwrap_or_default());
    }
    h
}

fn collect(path: &Path, out: &mut Vec<PathBuf>) {
    if path.is_dir() {
        for entry in std::fs::read_dir(path).into_iter().flatten().flatten() {
            collect(&entry.path(), out);
        }
    } else if path.is_file() {
        out.push(path.to_path_buf());
    }
}
