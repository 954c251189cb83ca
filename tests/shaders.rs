//! Every kernel compiles and validates with naga, for every combination of
//! its specialisation constants, so a WGSL error fails here with naga's
//! message, never first at render time.

use pipecast::gpu::shader::{compile, KernelSource};
use pipecast::render::gpu_scene::SceneFeatures;

fn variants() -> Vec<SceneFeatures> {
    (0..16)
        .map(|bits| SceneFeatures {
            mirror: bits & 1 != 0,
            glass: bits & 2 != 0,
            emitters: bits & 4 != 0,
            splits: if bits & 8 != 0 { [Some(12), Some(15), Some(1 << 20)] } else { [None; 3] },
        })
        .collect()
}

#[test]
fn every_kernel_and_variant_compiles() {
    for kernel in KernelSource::ALL {
        let sets: Vec<Vec<(&str, f64)>> = if kernel.steps() > 0 {
            (0..kernel.steps()).map(|step| vec![("STEP", step as f64)]).collect()
        } else if kernel.traces() {
            variants().iter().map(|f| f.overrides()).collect()
        } else {
            variants().iter().map(|f| f.layout_overrides()).collect()
        };
        for overrides in sets {
            let spirv = compile(kernel, &overrides).unwrap_or_else(|e| panic!("{}: {e}", kernel.file()));
            assert_eq!(spirv[0], 0x0723_0203, "SPIR-V magic");
        }
    }
}

#[test]
fn specialisation_bakes_the_scene_features_in() {
    // naga folds each override into a constant (the driver's compiler then
    // drops the dead branch), so variants differ in their SPIR-V.
    let v = variants();
    let all = compile(KernelSource::PathTrace, &v[7].overrides()).unwrap();
    let lean = compile(KernelSource::PathTrace, &v[0].overrides()).unwrap();
    assert_ne!(lean, all);
}
