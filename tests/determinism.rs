//! Seeds and batches: the same seed gives the same bits, another seed does
//! not, and the batch size does not change the image.

mod common;
use common::*;
use pipecast::app::load_scene;

#[test]
fn same_seed_is_bit_identical_and_batches_do_not_matter() {
    let scene = load_scene(None, None).unwrap();
    let mut s = settings(32, 8, 6);
    s.batch = Some(8);
    let (a, _) = render(&scene, &s);
    let (b, _) = render(&scene, &s);
    assert_eq!(a.pixels, b.pixels, "same seed, same settings");
    s.batch = Some(1);
    let (c, stats) = render(&scene, &s);
    // 8 batches, each a trace and the addition of its film to the sums.
    assert_eq!(stats.dispatches, 16);
    // Samples are summed in fixed point, in any order the same, so this is exact too.
    assert_eq!(a.pixels, c.pixels, "batch size 1 vs 8");
    s.batch = Some(3);
    assert_eq!(a.pixels, render(&scene, &s).0.pixels, "batch size 3 (a partial last batch)");
    s.seed = 2;
    let (d, _) = render(&scene, &s);
    let differing = a.pixels.iter().zip(&d.pixels).filter(|(p, q)| p != q).count();
    assert!(differing > a.pixels.len() / 2, "another seed changed only {differing} pixels");
}

#[test]
fn staged_transfers_give_the_same_image() {
    // Discrete GPUs copy through staging buffers; lavapipe's memory is all
    // host visible, so force that path and compare.
    use pipecast::gpu::{Gpu, GpuOptions};
    use pipecast::render::gpu_scene::GpuScene;
    let scene = load_scene(None, None).unwrap();
    let s = settings(24, 4, 5);
    let image = |staged| {
        let gpu = Gpu::new(&GpuOptions { validation: true, staged, ..GpuOptions::default() }).unwrap();
        let gs = GpuScene::upload(&gpu, &scene).unwrap();
        let img =
            pipecast::render::render(&gpu, &gs, &scene.camera, &s, &pipecast::render::Method::Path, |_| {}).unwrap().0;
        drop(gs);
        assert_clean(&gpu);
        img
    };
    assert_eq!(image(false).pixels, image(true).pixels);
}
