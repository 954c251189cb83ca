//! The Rust–WGSL contract and the kernels: every entry point compiles and
//! validates with naga for 512 combinations of its specialisation
//! constants (each of the nine scene features on and off with the others;
//! normal maps and alpha cut-outs each on and off, with textures; the split
//! arrays with the statistics specialisation), so that a WGSL error fails
//! here with naga's message, never first at render time; every shared struct has the same size, alignment and member
//! offsets in every kernel as in Rust; kernels are bound by name.

use pipecast::render::gpu_scene::{SceneFeatures, Split};
use pipecast::render::kernels::{prelude, shared_structs, KernelSource};
use pipecast::wgsl::check_layout;

mod common;

fn variants() -> Vec<SceneFeatures> {
    (0..512)
        .map(|bits| SceneFeatures {
            mirror: bits & 1 != 0,
            glass: bits & 2 != 0,
            emitters: bits & 4 != 0,
            splits: if bits & 8 != 0 {
                [
                    Split { parts: 4, starts: [12, 24, 36] },
                    Split { parts: 3, starts: [15, 30, 0] },
                    Split { parts: 2, starts: [1 << 20, 0, 0] },
                ]
            } else {
                [Split::WHOLE; 3]
            },
            // The statistics specialisation with the split arrays.
            traversal_stats: bits & 8 != 0,
            coat: bits & 16 != 0,
            microfacets: bits & 32 != 0,
            lights: bits & 64 != 0,
            environment: bits & 128 != 0,
            textures: bits & 256 != 0,
            // Each on and off with the others varied (2048 variants would
            // quadruple the test's time for code that shares no branch).
            normal_maps: bits & 257 == 257,
            alpha: bits & 260 == 4 || bits & 258 == 258,
            scene_eps: 1e-6,
        })
        .collect()
}

#[test]
fn every_kernel_and_variant_compiles() {
    for kernel in KernelSource::ALL {
        let sets: Vec<Vec<(&str, f64)>> = if kernel.traces() {
            variants().iter().map(|f| f.overrides()).collect()
        } else if kernel == KernelSource::BvhProbe {
            variants().iter().map(|f| f.layout_overrides()).collect()
        } else {
            vec![vec![]]
        };
        let parsed = kernel.parse().unwrap_or_else(|e| panic!("{e}"));
        let entries = pipecast::gpu::shader::entry_points(&parsed.0);
        assert!(!entries.is_empty(), "{}: no entry point", kernel.file());
        for entry in &entries {
            for overrides in &sets {
                let spirv = pipecast::gpu::shader::compile(kernel.file(), &parsed, entry, overrides)
                    .unwrap_or_else(|e| panic!("{}::{entry}: {e}", kernel.file()));
                assert_eq!(spirv.words[0], 0x0723_0203, "SPIR-V magic");
                assert_eq!(spirv.workgroup_size, [64, 1, 1]);
                assert!(!spirv.bindings.is_empty(), "{}: binds nothing", spirv.name);
            }
        }
    }
}

#[test]
fn specialisation_bakes_the_scene_features_in() {
    // naga folds each override into a constant (the driver's compiler then
    // drops the dead branch), so variants differ in their SPIR-V.
    let v = variants();
    let all = KernelSource::PathTrace.compile("main", &v[511].overrides()).unwrap();
    let lean = KernelSource::PathTrace.compile("main", &v[0].overrides()).unwrap();
    assert_ne!(lean.words, all.words);
}

#[test]
fn every_shared_struct_has_the_rust_layout_in_every_kernel() {
    for kernel in KernelSource::ALL {
        let (module, _) = kernel.parse().unwrap();
        for layout in shared_structs() {
            check_layout(&module, &layout).unwrap_or_else(|e| panic!("{}: {e}", kernel.file()));
        }
    }
}

#[test]
fn a_layout_mismatch_names_the_member() {
    // The Rust twin of this declaration has `scale_interior` at 12; with a
    // vec3 in its place the WGSL pushes it to 16.
    let layout = shared_structs().into_iter().find(|l| l.name == "WideNode").unwrap();
    let rest = "child_base: u32, tri_base: u32, leaves: vec2<u32>, lo_x: vec2<u32>, lo_y: vec2<u32>, \
                lo_z: vec2<u32>, hi_x: vec2<u32>, hi_y: vec2<u32>, hi_z: vec2<u32>";
    let wrong = format!("struct WideNode {{ origin: vec3<f32>, scale_interior: vec3<u32>, {rest} }}");
    let module = naga::front::wgsl::parse_str(&wrong).unwrap();
    let e = check_layout(&module, &layout).unwrap_err().to_string();
    assert!(e.contains("WideNode") && e.contains("scale_interior"), "{e}");
    // And a member renamed on one side only.
    let renamed = format!("struct WideNode {{ origin: vec3<f32>, interior: u32, {rest} }}");
    let module = naga::front::wgsl::parse_str(&renamed).unwrap();
    let e = check_layout(&module, &layout).unwrap_err().to_string();
    assert!(e.contains("interior") && e.contains("scale_interior"), "{e}");
}

#[test]
fn the_prelude_declares_every_shared_constant_once() {
    let p = prelude();
    for name in ["WORKGROUP_SIZE", "RAYS_MASK", "STATUS_TABLE_FULL", "SWEEP_BLOCK", "BVH_STACK", "NO_SLOT"] {
        assert_eq!(p.matches(&format!("const {name}:")).count(), 1, "{name}");
    }
    // No kernel file or library piece declares one of its own.
    for kernel in KernelSource::ALL {
        let source = kernel.source();
        let own = &source[p.len()..];
        for line in p.lines().filter_map(|l| l.strip_prefix("const ")) {
            let name = line.split(':').next().unwrap();
            assert!(!own.contains(&format!("const {name}:")), "{} redeclares {name}", kernel.file());
        }
        for layout in shared_structs() {
            assert!(
                !own.contains(&format!("struct {} {{", layout.name)),
                "{} redeclares {}",
                kernel.file(),
                layout.name
            );
        }
    }
}

#[test]
fn a_kernel_bound_with_a_wrong_or_missing_name_fails_with_one_line() {
    let gpu = common::gpu();
    let kernel = gpu.kernel(&KernelSource::PipeHash.compile("insert", &[]).unwrap()).unwrap();
    let b = gpu.buffer(64, "a test buffer").unwrap();
    let params = pipecast::render::contract::HashParams { count: 1, mask: 15, max_probe: 16 };
    let right = [("keys", &b), ("table", &b), ("slots", &b), ("status", &b)];
    let missing = &right[..3];
    let e = gpu.dispatch(&kernel, missing, &params, 1).unwrap_err().to_string();
    assert_eq!(e, "kernel pipe_hash::insert: no buffer is bound to `status`");
    let mut wrong = right;
    wrong[1].0 = "tabel";
    let e = gpu.dispatch(&kernel, &wrong, &params, 1).unwrap_err().to_string();
    assert!(e.starts_with("kernel pipe_hash::insert has no binding `tabel`") && !e.contains('\n'), "{e}");
    let e = gpu.dispatch(&kernel, &right, &(), 1).unwrap_err().to_string();
    assert!(e.contains("immediate block is 12 bytes"), "{e}");
    common::assert_clean(&gpu);
}
