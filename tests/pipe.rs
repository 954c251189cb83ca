//! Pipe casting: its ties to the path tracer and to analytic answers, the
//! joint hash, convergence in the grid, and determinism.

mod common;

use common::*;
use pipecast::render::pipe::{Grid, PipeSettings};

/// Largest relative difference between two images' pixels (with a floor).
fn max_rel_diff(a: &pipecast::image::Image, b: &pipecast::image::Image) -> f64 {
    a.pixels
        .iter()
        .zip(&b.pixels)
        .flat_map(|(p, q)| {
            (0..3).map(move |c| ((p[c] - q[c]).abs() as f64) / (p[c].abs().max(q[c].abs()) as f64).max(1e-3))
        })
        .fold(0.0, f64::max)
}

#[test]
fn one_joint_per_vertex_reproduces_the_path_tracer() {
    let mirror_glass =
        pipecast::scene::load::load_file(std::path::Path::new("scenes/mirror-glass.gltf"), None).unwrap();
    let cases = [
        (cornell(), 1, None),
        (cornell(), 2, None),
        (cornell(), 3, None),
        (cornell(), 8, None),
        (cornell(), 12, Some(3)),
        (mirror_glass, 8, None),
    ];
    for (scene, depth, rr) in cases {
        let mut s = settings(32, 4, depth);
        s.russian_roulette = rr;
        s.background = glam::Vec3::new(0.2, 0.3, 0.4);
        let (pt, pt_stats) = render(&scene, &s);
        let p = PipeSettings { grid: Grid::PerVertex, ..PipeSettings::default() };
        let (pc, pc_stats) = render_pipe(&scene, &s, &p);
        let diff = max_rel_diff(&pt, &pc);
        eprintln!("depth {depth}: max rel diff {diff:e}, rays {} vs {}", pt_stats.rays, pc_stats.rays);
        assert_eq!(pt_stats.rays, pc_stats.rays, "the same paths, ray for ray");
        assert!(
            diff < 1e-4,
            "depth {depth}: pipe casting with per-vertex joints differs from the path tracer by {diff}"
        );
    }
}
