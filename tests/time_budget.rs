//! `--time`: a render ends between 0.7 and 1.1 times its budget (at most a
//! tenth over it; a slow last sample on a loaded machine may leave up to
//! 0.3 of it unused). A test binary of its own, so that no other test
//! shares the machine while it runs.

mod common;
use common::*;
use pipecast::render::gpu_scene::GpuScene;
use pipecast::render::pipe::PipeSettings;
use pipecast::render::stop::StopReason;
use pipecast::render::{Method, RenderSettings, Renderer};

#[test]
fn a_time_budget_ends_the_render_near_its_budget() {
    // A ratio of the render's own reported time (kernels compiled before
    // it) to its budget; the machine may be loaded, so the lower bound
    // allows for a slow last sample.
    let budget = 1.5;
    let s = RenderSettings { time: Some(budget), ..settings(32, 4096, 8) };
    for method in [Method::Path, Method::Pipe(PipeSettings::default())] {
        let gpu = gpu();
        let scene = cornell();
        let gs = GpuScene::upload(&gpu, &scene).unwrap();
        let renderer = Renderer::new(&gpu, &gs, method.clone()).unwrap();
        let (_, stats) = renderer.render(&scene.camera, &s, |_| {}).unwrap();
        drop(renderer);
        drop(gs);
        assert_clean(&gpu);
        let ratio = stats.seconds / budget;
        eprintln!("{}: {} spp in {:.3} s of {budget} s (ratio {ratio:.3})", method.name(), stats.spp, stats.seconds);
        assert_eq!(stats.stopped, StopReason::Time, "{}", method.name());
        assert!((0.7..=1.1).contains(&ratio), "{}: {:.3} s for a {budget} s budget", method.name(), stats.seconds);
    }
    // --method auto: the pilots and the chosen method's render together.
    let budget = 3.0;
    let s = RenderSettings { time: Some(budget), ..s };
    let (choice, outcome) = render_auto(&cornell(), &s);
    let stats = &outcome.stats;
    let seconds = choice.pilot_seconds + outcome.race_seconds() + stats.seconds;
    eprintln!(
        "auto: pilots {:.3} s, then {} spp in {:.3} s: {:.3} of {budget} s",
        choice.pilot_seconds,
        stats.spp,
        stats.seconds,
        seconds / budget
    );
    assert_eq!(stats.stopped, StopReason::Time);
    assert!((0.7..=1.1).contains(&(seconds / budget)), "auto: {seconds:.3} s for a {budget} s budget");
}
