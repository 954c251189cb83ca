//! The Cornell box rendered at scales from 1e-6 to 1e6, and far from the
//! origin, gives the same image with both methods: ray offsets and the
//! joint grid are relative to the scene, and world positions are rebased in
//! f64 before they become f32.

mod common;
use common::*;
use pipecast::image::Errors;
use pipecast::scene::load::load_slice;

/// The default scene under one more root node with this scale and translation.
fn transformed(scale: f64, translation: f64) -> Vec<u8> {
    let mut doc: serde_json::Value = serde_json::from_slice(pipecast::DEFAULT_SCENE).unwrap();
    let roots = doc["scenes"][0]["nodes"].clone();
    let nodes = doc["nodes"].as_array_mut().unwrap();
    nodes.push(serde_json::json!({
        "children": roots,
        "scale": [scale, scale, scale],
        "translation": [translation, -translation, translation],
    }));
    let root = nodes.len() - 1;
    doc["scenes"][0]["nodes"] = serde_json::json!([root]);
    doc.to_string().into_bytes()
}

#[test]
fn scale_and_translation_do_not_change_the_image() {
    let s = settings(32, 32, 8);
    let base = load_slice(pipecast::DEFAULT_SCENE, "base", None, None).unwrap();
    let (reference, _) = render(&base, &s);
    let rms = |img: &pipecast::image::Image| Errors::between(img, &reference).unwrap().rmse;
    for (scale, translation) in [(1e-6, 0.0), (1e-3, 0.0), (1e3, 0.0), (1e6, 0.0), (1.0, 1e5), (1e-3, 1e5), (1e6, 1e9)]
    {
        let scene = load_slice(&transformed(scale, translation), "moved", None, None).unwrap();
        let (img, stats) = render(&scene, &s);
        assert_eq!(stats.nonfinite, 0);
        // The same random numbers drive both renders; only rounding differs.
        let d = rms(&img);
        assert!(d < 0.003, "scale {scale}, translation {translation}: RMS difference {d}");
    }
}

#[test]
fn pipe_casting_does_not_depend_on_scale_or_translation() {
    // The joint grid spans the scene's bounds, so cells scale with it; a
    // vertex within rounding of a cell face may land in the neighbour cell,
    // which moves a few pixels a little.
    let s = settings(32, 16, 6);
    let p = pipecast::render::pipe::PipeSettings::default();
    let base = load_slice(pipecast::DEFAULT_SCENE, "base", None, None).unwrap();
    let (reference, base_stats) = render_pipe(&base, &s, &p);
    let joints = base_stats.pipe().unwrap().joints as f64;
    for (scale, translation) in [(1e-6, 0.0), (1e6, 0.0), (1.0, 1e5), (1e6, 1e9)] {
        let scene = load_slice(&transformed(scale, translation), "moved", None, None).unwrap();
        let (img, stats) = render_pipe(&scene, &s, &p);
        assert_eq!(stats.nonfinite, 0);
        let d = Errors::between(&img, &reference).unwrap().rmse;
        let moved = stats.pipe().unwrap().joints as f64;
        assert!(
            (moved - joints).abs() < 0.01 * joints,
            "scale {scale}, translation {translation}: {moved} joints vs {joints}"
        );
        assert!(d < 0.01, "scale {scale}, translation {translation}: RMS difference {d}");
    }
}
