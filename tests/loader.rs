//! The glTF loader: the material mapping of the README, cameras, node
//! transforms, primitive modes and the warnings for what is not modelled.

mod common;
use common::{glb, triangle_gltf};
use glam::Vec3;
use pipecast::render::RenderSettings;
use pipecast::scene::load::load_slice;
use serde_json::json;

const TRI: [[f32; 3]; 3] = [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]];

/// One triangle per material, each under its own node.
fn with_materials(materials: serde_json::Value, extensions: &[&str]) -> Vec<u8> {
    let (mut doc, bin) = triangle_gltf(&TRI, [0.0; 3]);
    let n = materials.as_array().unwrap().len();
    doc["materials"] = materials;
    doc["meshes"] = json!((0..n)
        .map(|i| json!({"primitives": [{"attributes": {"POSITION": 0}, "material": i}]}))
        .collect::<Vec<_>>());
    let mut nodes: Vec<serde_json::Value> =
        (0..n).map(|i| json!({"mesh": i, "translation": [0.0, 0.0, -(i as f64)]})).collect();
    nodes.push(json!({"camera": 0, "translation": [0.0, 0.0, 3.0]}));
    doc["nodes"] = json!(nodes);
    doc["scenes"] = json!([{"nodes": (0..=n).collect::<Vec<_>>()}]);
    doc["extensionsUsed"] = json!(extensions);
    glb(&doc, &bin)
}

#[test]
fn materials_map_as_documented() {
    let bytes = with_materials(
        json!([
            {"name": "lambert", "pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.25, 0.125, 1.0], "metallicFactor": 0.0},
             "extensions": {"KHR_materials_specular": {"specularFactor": 0.0}}},
            {"name": "mirror", "pbrMetallicRoughness": {"baseColorFactor": [0.9, 0.8, 0.7, 1.0], "metallicFactor": 1.0, "roughnessFactor": 0.0}},
            {"name": "glass", "pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 0.0},
             "extensions": {"KHR_materials_transmission": {"transmissionFactor": 1.0}, "KHR_materials_ior": {"ior": 1.33}}},
            {"name": "mixture", "pbrMetallicRoughness": {"metallicFactor": 0.25, "roughnessFactor": 0.0},
             "extensions": {"KHR_materials_transmission": {"transmissionFactor": 0.5}}},
            {"name": "rough metal", "pbrMetallicRoughness": {"metallicFactor": 1.0, "roughnessFactor": 0.5}},
            {"name": "plastic", "pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 0.25},
             "extensions": {"KHR_materials_ior": {"ior": 1.4}}},
            {"name": "half layer", "pbrMetallicRoughness": {"metallicFactor": 0.0},
             "extensions": {"KHR_materials_specular": {"specularFactor": 0.5}}},
            {"name": "lamp", "emissiveFactor": [1.0, 0.5, 0.25], "doubleSided": true, "pbrMetallicRoughness": {"metallicFactor": 0.0},
             "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 8.0}}}
        ]),
        &[
            "KHR_materials_specular",
            "KHR_materials_transmission",
            "KHR_materials_ior",
            "KHR_materials_emissive_strength",
        ],
    );
    let scene = load_slice(&bytes, "m.glb", None, None).unwrap();
    assert!(scene.warnings.is_empty(), "nothing here needs a warning: {:?}", scene.warnings);
    let m = |name: &str| scene.materials.iter().find(|m| m.name == name).unwrap().clone();
    let lambert = m("lambert");
    assert_eq!((lambert.w_dielectric, lambert.w_metal, lambert.w_glass), (1.0, 0.0, 0.0));
    assert_eq!(lambert.specular, 0.0, "specularFactor 0: pure Lambert");
    assert!(!lambert.has_coat() && !lambert.has_microfacets());
    assert_eq!(lambert.base_color, Vec3::new(0.5, 0.25, 0.125));
    let mirror = m("mirror");
    assert_eq!((mirror.w_dielectric, mirror.w_metal, mirror.w_glass), (0.0, 1.0, 0.0));
    assert_eq!(mirror.base_color, Vec3::new(0.9, 0.8, 0.7));
    let glass = m("glass");
    assert_eq!((glass.w_dielectric, glass.w_metal, glass.w_glass, glass.ior), (0.0, 0.0, 1.0, 1.33));
    let mix = m("mixture");
    assert_eq!((mix.w_metal, mix.w_glass, mix.w_dielectric), (0.25, 0.375, 0.375));
    assert_eq!(mix.ior, 1.5, "default IOR");
    let rough = m("rough metal");
    assert_eq!((rough.w_metal, rough.roughness), (1.0, 0.5));
    assert!(rough.has_microfacets() && !rough.has_coat());
    let plastic = m("plastic");
    assert_eq!((plastic.w_dielectric, plastic.roughness, plastic.specular, plastic.ior), (1.0, 0.25, 1.0, 1.4));
    assert!(plastic.has_coat() && plastic.has_microfacets());
    assert_eq!((m("half layer").specular, m("half layer").roughness), (0.5, 1.0), "glTF's default roughness is 1");
    assert!(!m("mirror").has_microfacets(), "roughness 0: a perfect mirror");
    let lamp = m("lamp");
    assert_eq!(lamp.emission, Vec3::new(8.0, 4.0, 2.0));
    assert!(lamp.double_sided);
    // Every triangle kept its material, through its node's transform.
    let used: Vec<u32> = scene.triangles.iter().map(|t| t.material).collect();
    assert_eq!(used, vec![0, 1, 2, 3, 4, 5, 6, 7]);
}

#[test]
fn what_is_not_modelled_is_reported_once() {
    let mut bytes_doc: serde_json::Value = {
        let b = with_materials(
            json!([
                {"name": "rough glass", "pbrMetallicRoughness": {"metallicFactor": 0.0, "roughnessFactor": 0.5},
                 "extensions": {"KHR_materials_transmission": {"transmissionFactor": 1.0}}},
                {"name": "tinted", "pbrMetallicRoughness": {"metallicFactor": 0.0},
                 "extensions": {"KHR_materials_specular": {"specularFactor": 0.5, "specularColorFactor": [1.0, -0.5, 0.5]}}}
            ]),
            &["KHR_lights_punctual", "KHR_materials_specular", "KHR_materials_transmission", "KHR_materials_clearcoat"],
        );
        // Unwrap the GLB's JSON chunk to edit it.
        let len = u32::from_le_bytes(b[12..16].try_into().unwrap()) as usize;
        serde_json::from_slice(&b[20..20 + len]).unwrap()
    };
    bytes_doc["textures"] = json!([{"source": 0}]);
    bytes_doc["images"] = json!([{"uri": "missing.png"}]);
    bytes_doc["materials"][1]["pbrMetallicRoughness"]["baseColorTexture"] = json!({"index": 0});
    bytes_doc["materials"][1]["occlusionTexture"] = json!({"index": 0});
    let (_, bin) = triangle_gltf(&TRI, [0.0; 3]);
    let scene = load_slice(&glb(&bytes_doc, &bin), "w.glb", None, None).unwrap();
    let all = scene.warnings.join("\n");
    for needle in ["KHR_materials_clearcoat", "occlusion", "specularColorFactor", "no emissive"] {
        assert_eq!(
            scene.warnings.iter().filter(|w| w.contains(needle)).count(),
            1,
            "one warning about {needle}: {all}"
        );
    }
    assert!(scene.warnings.iter().all(|w| w.starts_with("w.glb: ")), "{all}");
    // A negative specular colour falls back to white; a valid one is read.
    assert_eq!(scene.materials[1].specular_color, Vec3::ONE);
    bytes_doc["materials"][1]["extensions"]["KHR_materials_specular"]["specularColorFactor"] = json!([1.0, 0.5, 0.25]);
    let scene = load_slice(&glb(&bytes_doc, &bin), "w.glb", None, None).unwrap();
    assert_eq!(scene.materials[1].specular_color, Vec3::new(1.0, 0.5, 0.25));
}

#[test]
fn cameras_sizes_and_primitive_modes() {
    let (mut doc, bin) = triangle_gltf(&TRI, [1.0; 3]);
    // A second camera, rotated 90 degrees about y, with a 2:1 aspect.
    doc["cameras"]
        .as_array_mut()
        .unwrap()
        .push(json!({"type": "perspective", "perspective": {"yfov": 0.5, "znear": 0.1, "aspectRatio": 2.0}}));
    let s = std::f64::consts::FRAC_1_SQRT_2;
    doc["nodes"]
        .as_array_mut()
        .unwrap()
        .push(json!({"camera": 1, "rotation": [0.0, s, 0.0, s], "translation": [3.0, 0.0, 0.0]}));
    doc["scenes"][0]["nodes"] = json!([0, 1, 2]);
    // A line primitive next to the triangles: skipped with a warning.
    doc["meshes"][0]["primitives"].as_array_mut().unwrap().push(json!({"attributes": {"POSITION": 0}, "mode": 1}));
    let bytes = glb(&doc, &bin);
    let first = load_slice(&bytes, "c.glb", None, None).unwrap();
    assert!((first.camera.forward - -Vec3::Z).length() < 1e-6 && (first.camera.yfov - 0.8).abs() < 1e-6);
    assert!(first.warnings.iter().any(|w| w.contains("Lines")), "{:?}", first.warnings);
    assert_eq!(first.triangles.len(), 1);
    // Generated normals face the winding's front.
    assert!((first.triangles[0].n[0] - Vec3::Z).length() < 1e-6);
    let second = load_slice(&bytes, "c.glb", None, Some(1)).unwrap();
    assert!((second.camera.forward - -Vec3::X).length() < 1e-5, "{:?}", second.camera.forward);
    assert_eq!(RenderSettings::resolve_size(&second, Some(400), None), (400, 200));
    assert_eq!(RenderSettings::resolve_size(&second, None, Some(100)), (200, 100));
    assert_eq!(RenderSettings::resolve_size(&second, Some(64), Some(64)), (64, 64));
    assert!(load_slice(&bytes, "c.glb", None, Some(2)).unwrap_err().to_string().contains("--camera 2"));
    // No camera at all: a framing of the bounds, looking down -z at them.
    doc["nodes"] = json!([{"mesh": 0}]);
    doc["scenes"][0]["nodes"] = json!([0]);
    let framed = load_slice(&glb(&doc, &bin), "f.glb", None, None).unwrap();
    assert!(framed.camera.origin.z > 1.0 && framed.camera.forward == -Vec3::Z);
}

#[test]
fn procedural_meshes_from_the_scene_extras() {
    // The suite's dense mesh: generated at load time from a 10 KB file.
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/suite/09-dense-mesh.gltf");
    assert!(std::fs::metadata(&path).unwrap().len() < 20_000);
    let scene = pipecast::scene::load::load_file(&path, None).unwrap();
    assert!(scene.triangles.len() >= 819_200, "{} triangles", scene.triangles.len());
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    // Bad requests are one clear error each.
    let (mut json, bin) = common::triangle_gltf(&[[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]], [1.0; 3]);
    for (extras, needle) in [
        (serde_json::json!([{"mesh": "teapot", "triangles": 100, "center": [0, 0, 0], "radius": 1}]), "unknown mesh"),
        (serde_json::json!([{"mesh": "torus-knot", "triangles": 0, "center": [0, 0, 0], "radius": 1}]), "triangles"),
        (
            serde_json::json!([{"mesh": "torus-knot", "triangles": 1e12, "center": [0, 0, 0], "radius": 1}]),
            "procedural",
        ),
        (
            serde_json::json!([{"mesh": "torus-knot", "triangles": 800, "material": 9, "center": [0, 0, 0], "radius": 1}]),
            "material 9",
        ),
        (serde_json::json!([{"mesh": "torus-knot", "triangles": 800, "center": [0, 0, 0], "radius": -1}]), "radius"),
        (serde_json::json!({"mesh": "torus-knot"}), "pipecast_procedural"),
    ] {
        json["scenes"][0]["extras"] = serde_json::json!({ "pipecast_procedural": extras });
        let err = pipecast::scene::load::load_slice(&common::glb(&json, &bin), "x.glb", None, None).unwrap_err();
        assert!(format!("{err:#}").contains(needle), "{extras}: {err:#}");
    }
    json["scenes"][0]["extras"] = serde_json::json!({"pipecast_procedural": [
        {"mesh": "torus-knot", "triangles": 4000, "material": 0, "center": [0, 0, -2], "radius": 0.5}], "other": 1});
    let scene = pipecast::scene::load::load_slice(&common::glb(&json, &bin), "x.glb", None, None).unwrap();
    assert_eq!(scene.triangles.len(), 1 + 4000);
}
