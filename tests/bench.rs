//! `pipecast bench --quick`: the whole pipeline on tiny images, checked for
//! the structure of its outputs (never its timings; the interpolation
//! arithmetic is tested on synthetic curves in src/bench/analysis.rs).

use std::process::Command;

#[test]
fn quick_bench_writes_every_output() {
    let dir = std::env::temp_dir().join(format!("pipecast-bench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (out, refs) = (dir.join("run"), dir.join("references"));
    let root = env!("CARGO_MANIFEST_DIR");
    let run = || {
        Command::new(env!("CARGO_BIN_EXE_pipecast"))
            .env("PIPECAST_VALIDATION", "1")
            .args(["bench", "--quick", "-q", "--suite", &format!("{root}/scenes/suite/suite.json"), "-o"])
            .arg(&out)
            .arg("--references")
            .arg(&refs)
            .output()
            .expect("run pipecast bench")
    };
    let first = run();
    assert!(first.status.success(), "{}", String::from_utf8_lossy(&first.stderr));
    // Sixteen scenes (the thesis's twelve, the material grid, the punctual
    // lights, the textured room and the material grid under the sky), each
    // with a cached reference and its command.
    let exrs: Vec<_> = std::fs::read_dir(&refs)
        .unwrap()
        .flatten()
        .filter(|e| e.path().extension().is_some_and(|x| x == "exr"))
        .collect();
    assert_eq!(exrs.len(), 16);
    let modified = |p: &std::path::Path| std::fs::metadata(p).unwrap().modified().unwrap();
    let before: Vec<_> = exrs.iter().map(|e| modified(&e.path())).collect();
    let results: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("results.json")).unwrap()).unwrap();
    let scenes = results["scenes"].as_array().unwrap();
    assert_eq!(scenes.len(), 16);
    for s in scenes {
        let points = s["points"].as_array().unwrap();
        // 3 spp x 2 repeats x 2 methods on the ladder, then the sweep.
        let ladder = points.iter().filter(|p| p["sweep"] == false).count();
        assert_eq!(ladder, 12, "{}", s["name"]);
        assert!(points.iter().any(|p| p["sweep"] == true && p["grid"] == 4));
        for p in points {
            for m in ["l1_gray", "l2_gray", "l1_rgb", "l2_rgb", "rmse", "rel_mse", "flip"] {
                let v = p["errors"][m].as_f64().unwrap();
                assert!(v.is_finite() && v >= 0.0, "{m} = {v}");
            }
            assert!(p["errors"]["flip"].as_f64().unwrap() <= 1.0);
            assert!(p["seconds"].as_f64().unwrap() > 0.0 && p["rays"].as_u64().unwrap() > 0);
        }
        // --method auto at path tracing's 4-spp error: its pilots and its render.
        let auto = &s["auto"];
        assert!(auto["seconds"].as_f64().unwrap() >= auto["pilot_seconds"].as_f64().unwrap());
        assert!((1..=3).contains(&auto["pilots"].as_array().unwrap().len()), "{auto}");
        assert_eq!(auto["fixed"].as_array().unwrap().len(), 2, "path and pipe with the same target");
        let a = &s["analysis"];
        assert_eq!(a["ratios"].as_array().unwrap().len(), 3);
        // Every path-tracing point is either bracketed (the same ratio) or a bound.
        let bounded = a["bounded"].as_array().unwrap();
        assert_eq!(bounded.len(), 3);
        for (b, r) in bounded.iter().zip(a["ratios"].as_array().unwrap()) {
            let (kind, value) = b.as_object().unwrap().iter().next().unwrap();
            assert!(["Exact", "AtMost", "AtLeast"].contains(&kind.as_str()) && value.as_f64().unwrap() > 0.0);
            assert_eq!(kind == "Exact", !r.is_null());
        }
        // The same for relative MSE.
        let rel = a["rel_mse_bounded"].as_array().unwrap();
        assert_eq!(rel.len(), 3);
        assert!(rel
            .iter()
            .all(|b| ["Exact", "AtMost", "AtLeast"].contains(&b.as_object().unwrap().keys().next().unwrap().as_str())));
        assert_eq!(a["path"].as_array().unwrap().len(), 3);
        assert!(s["reference_command"].as_str().unwrap().starts_with("pipecast render "));
    }
    let csv = std::fs::read_to_string(out.join("points.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.starts_with("scene,name,method,grid,sweep,spp"));
    assert!(header.ends_with("rel_mse,flip,estimated_rel_mse,estimated_rel_mse_bias"), "{header}");
    // Every render of 2 spp or more estimates its own error.
    let (spp, estimated) = (5, header.split(',').position(|c| c == "estimated_rel_mse").unwrap());
    for row in csv.lines().skip(1) {
        let cells: Vec<&str> = row.split(',').collect();
        let has = cells[estimated].parse::<f64>().is_ok_and(|e| e.is_finite());
        assert_eq!(has, cells[spp].parse::<u32>().unwrap() >= 2, "{row}");
    }
    // Pipe casting's rows say how many batches made them; path tracing's leave it empty.
    let column = header.split(',').position(|c| c == "batches").unwrap();
    for row in csv.lines().skip(1) {
        let cells: Vec<&str> = row.split(',').collect();
        assert_eq!(cells[2] == "pipe", cells[column].parse::<u32>().is_ok_and(|b| b >= 1), "{row}");
    }
    let rows = csv.lines().count() - 1;
    assert_eq!(rows, scenes.iter().map(|s| s["points"].as_array().unwrap().len()).sum::<usize>());
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains("| # | scene | depth | ratio (L2 RGB) |") && summary.contains("Suite: mean ratio"));
    assert!(summary.contains("| ratio (rel MSE) |") && summary.contains("Relative MSE: suite mean ratio"));
    // Three tables of the 16 scenes: the summary, and the ratio at every
    // ladder point (a percentage, or a bound where it is not bracketed) for
    // L2 RGB and for relative MSE.
    let estimates = |l: &&str| ["| path |", "| pipe |", "| method |"].iter().any(|p| l.starts_with(p));
    let rows: Vec<&str> = summary
        .lines()
        .filter(|l| l.starts_with("| ") && !l.starts_with("| #") && !l.starts_with("| -") && !estimates(l))
        .collect();
    // And a fourth: `--method auto` against the best fixed choice.
    assert_eq!(rows.len(), 64);
    // The error estimates' table: each method on each scene, estimated over
    // measured at the ladder's points from 2 spp (a number, or - where the
    // measured error does not exceed the reference's own).
    let table: Vec<&str> = summary.lines().filter(|l| l.starts_with("| path |") || l.starts_with("| pipe |")).collect();
    assert_eq!(table.len(), 32);
    for row in &table {
        let cells: Vec<&str> = row.trim_matches('|').split('|').skip(3).map(str::trim).collect();
        assert_eq!(cells.len(), 2, "{row}");
        assert!(cells.iter().all(|c| *c == "-" || c.parse::<f64>().is_ok_and(|r| r > 0.0)), "{row}");
    }
    assert!(summary.contains("within a factor of 1.5"));
    assert!(summary.contains("| # | scene | 1 | 2 | 4 |"));
    assert!(summary.contains("| # | scene | target | auto's choice |"));
    for row in &rows[48..] {
        let cells: Vec<&str> = row.trim_matches('|').split('|').map(str::trim).collect();
        assert_eq!(cells.len(), 15, "{row}");
        assert!(cells[3].starts_with("path") || cells[3].starts_with("pipe (cells "), "{row}");
        let positive = |c: &str| c.parse::<f64>().is_ok_and(|v| v > 0.0);
        assert!(positive(cells[5]) && positive(cells[7]), "{row}");
    }
    assert!(summary.contains("Auto over the best fixed choice"));
    for row in &rows[16..48] {
        for cell in row.trim_matches('|').split('|').skip(2) {
            let cell = cell.trim().trim_start_matches("<= ").trim_start_matches(">= ");
            assert!(cell.ends_with('%') && cell.trim_end_matches('%').parse::<f64>().is_ok(), "{row}");
        }
    }
    let plots: Vec<_> = std::fs::read_dir(out.join("plots")).unwrap().flatten().collect();
    assert_eq!(plots.len(), 17);
    for p in plots {
        let svg = std::fs::read_to_string(p.path()).unwrap();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>") && svg.contains("polyline"));
    }
    // A second run reuses the references.
    let second = run();
    assert!(second.status.success());
    let after: Vec<_> = exrs.iter().map(|e| modified(&e.path())).collect();
    assert_eq!(before, after, "references were rendered again");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bench_flags_are_checked() {
    for (args, needle) in [
        (&["--spp-ladder", "4,2"][..], "increase"),
        (&["--scenes", "17"], "scenes 1 to 16"),
        (&["--repeats", "0"], "--repeats"),
        (&["--grid-sweep", "4097"], "--grid-sweep 4097"),
        (&["--grid", "64", "--cell-pixels", "2"], "need grid adaptive"),
        (&["--grid", "adaptive", "--cell-growth", "32"], "'32' for '--cell-growth"),
        (&["--grid", "vertex"], "--grid vertex shares nothing"),
        (&["--suite", "no-such-suite.json"], "no-such-suite.json"),
        (&["--camera-samples", "0"], "'0' for '--camera-samples"),
        (&["--camera-samples", "65"], "1 to 64"),
        (&["--jitter", "maybe"], "--jitter"),
        (&["--short-segments", "100"], "'100' for '--short-segments"),
        (&["--memory", "1M"], "--memory"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_pipecast"))
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .args(["bench", "--quick", "-q", "-o", "/nonexistent-dir-never-created/x"])
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"));
    }
}
