//! Every kernel compiles and validates with naga, for every combination of
//! its specialisation constants, so a WGSL error fails here with naga's
//! message, never first at render time.

use pipecast::gpu::shader::{compile, KernelSource};
use pipecast::render::gpu_scene::SceneFeatures;

#[test]
fn every_kernel_and_variant_compiles() {
    for kernel in KernelSource::ALL {
        let variants: Vec<Vec<(&str, f64)>> = if kernel == KernelSource::PathTrace {
            (0..8)
                .map(|bits| {
                    SceneFeatures { mirror: bits & 1 != 0, glass: bits & 2 != 0, emitters: bits & 4 != 0 }.overrides()
                })
                .collect()
        } else {
            vec![vec![]]
        };
        for o in variants {
            let spirv = compile(kernel, &o).unwrap_or_else(|e| panic!("{}: {e}", kernel.file()));
            assert_eq!(spirv[0], 0x0723_0203, "SPIR-V magic");
        }
    }
}

#[test]
fn specialisation_bakes_the_scene_features_in() {
    // naga folds each override into a constant (the driver's compiler then
    // drops the dead branch), so variants differ in their SPIR-V.
    let all =
        compile(KernelSource::PathTrace, &SceneFeatures { mirror: true, glass: true, emitters: true }.overrides())
            .unwrap();
    let lean = compile(KernelSource::PathTrace, &SceneFeatures::default().overrides()).unwrap();
    assert_ne!(lean, all);
}
