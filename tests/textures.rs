//! Textures of glTF materials: a checkerboard seen head-on through
//! `--depth 1` emission reproduces its texels exactly (sRGB decoded, nearest
//! sampling), shifted by `KHR_texture_transform`'s offset and wrapped; a
//! base-colour texture under a uniform environment renders its albedos with
//! both methods; missing and broken images warn once and fall back to the
//! factor.

mod common;

use base64::Engine as _;
use common::*;
use pipecast::image::Image;
use pipecast::scene::load::load_slice;
use pipecast::scene::{Environment, Scene};
use serde_json::{json, Value};

/// A 4 x 4 RGBA checkerboard of distinct colours, as PNG bytes.
fn checker_png() -> (Vec<[u8; 4]>, Vec<u8>) {
    let texels: Vec<[u8; 4]> = (0..16u8)
        .map(|i| {
            let (x, y) = (i % 4, i / 4);
            if (x + y) % 2 == 0 {
                [200, 40 + 10 * x, 30 + 20 * y, 255]
            } else {
                [10 + 15 * y, 180, 250 - 30 * x, 255]
            }
        })
        .collect();
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, 4, 4);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().unwrap();
        w.write_image_data(&texels.concat()).unwrap();
    }
    (texels, bytes)
}

/// A 2 x 2 quad in z = 0 facing +z, its uv (0, 0) at the top left, filling
/// the view of a camera at z = 3, with `material`; textures, images and
/// samplers as given.
fn quad_gltf(material: Value, image: Value, sampler: Value) -> Vec<u8> {
    quad_glb_with(material, image, sampler, &[])
}

/// As `quad_gltf`, with `extra` bytes after the geometry in the GLB's
/// buffer as buffer view 3 (for an image stored there).
fn quad_glb_with(material: Value, image: Value, sampler: Value, extra: &[u8]) -> Vec<u8> {
    let (doc, bin) = quad_doc(material, image, sampler, extra);
    glb(&doc, &bin)
}

/// `quad_glb_with`'s document and buffer, to edit before `glb`.
fn quad_doc(material: Value, image: Value, sampler: Value, extra: &[u8]) -> (Value, Vec<u8>) {
    let pos: [[f32; 3]; 4] = [[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0]];
    let uv: [[f32; 2]; 4] = [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]];
    let idx: [u32; 6] = [0, 1, 2, 0, 2, 3];
    let mut bin = Vec::new();
    pos.iter().flatten().chain(uv.iter().flatten()).for_each(|f| bin.extend_from_slice(&f.to_le_bytes()));
    idx.iter().for_each(|i| bin.extend_from_slice(&i.to_le_bytes()));
    bin.extend_from_slice(extra);
    let doc = json!({
        "asset": {"version": "2.0"},
        "extensionsUsed": ["KHR_texture_transform"],
        "scene": 0,
        "scenes": [{"nodes": [0, 1]}],
        "nodes": [{"mesh": 0}, {"camera": 0, "translation": [0.0, 0.0, 3.0]}],
        "cameras": [{"type": "perspective", "perspective": {"yfov": 2.0 * (1.0f64 / 3.0).atan(), "znear": 0.01, "aspectRatio": 1.0}}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2, "material": 0}]}],
        "materials": [material],
        "textures": [{"source": 0, "sampler": 0}],
        "images": [image],
        "samplers": [sampler],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3"},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5125, "count": 6, "type": "SCALAR"}
        ],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 48},
            {"buffer": 0, "byteOffset": 48, "byteLength": 32},
            {"buffer": 0, "byteOffset": 80, "byteLength": 24}
        ],
        "buffers": [{"byteLength": bin.len()}]
    });
    let mut doc = doc;
    if !extra.is_empty() {
        doc["bufferViews"]
            .as_array_mut()
            .unwrap()
            .push(json!({"buffer": 0, "byteOffset": 104, "byteLength": extra.len()}));
    }
    (doc, bin)
}

fn data_uri(png: &[u8]) -> Value {
    json!({"uri": format!("data:image/png;base64,{}", base64::engine::general_purpose::STANDARD.encode(png))})
}

fn srgb_decode(v: u8) -> f32 {
    let c = v as f32 / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// Each pixel of a 16 x 16 render of the quad against texel
/// (x / 4 + shift) mod 4, y / 4 of `expect` (per texel, linear RGB).
fn check_texels(img: &Image, expect: &dyn Fn(usize, usize) -> [f32; 3], shift: usize, tol: f32, what: &str) {
    for y in 0..16 {
        for x in 0..16 {
            let want = expect((x / 4 + shift) % 4, y / 4);
            let got = img.at(x as u32, y as u32);
            for c in 0..3 {
                assert!(
                    (got[c] - want[c]).abs() <= tol * want[c].max(0.05),
                    "{what}: pixel ({x}, {y}) channel {c}: {} vs texel {}",
                    got[c],
                    want[c]
                );
            }
        }
    }
}

#[test]
fn an_emissive_checkerboard_shows_its_texels_exactly() {
    let (texels, png) = checker_png();
    let nearest = json!({"magFilter": 9728, "wrapS": 10497, "wrapT": 10497});
    let texel = |x: usize, y: usize| texels[y * 4 + x].map(srgb_decode);
    let expect = |x: usize, y: usize| {
        let t = texel(x, y);
        [t[0] * 2.0, t[1] * 2.0, t[2] * 2.0]
    };
    for (transform, shift) in [(json!(null), 0usize), (json!({"offset": [0.25, 0.0]}), 1)] {
        let mut info = json!({"index": 0});
        if !transform.is_null() {
            info["extensions"] = json!({"KHR_texture_transform": transform});
        }
        let material = json!({"pbrMetallicRoughness": {"baseColorFactor": [0.0, 0.0, 0.0, 1.0], "metallicFactor": 0.0},
            "emissiveFactor": [1.0, 1.0, 1.0], "emissiveTexture": info,
            "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 2.0}}});
        let bytes = quad_gltf(material, data_uri(&png), nearest.clone());
        let scene = load_slice(&bytes, "checker.glb", None, None).unwrap();
        assert!(scene.warnings.iter().all(|w| !w.contains("texture")), "{:?}", scene.warnings);
        let (img, _) = render(&scene, &settings(16, 4, 1));
        check_texels(&img, &expect, shift, 1e-5, &format!("offset shift {shift}"));
    }
}

#[test]
fn a_base_colour_texture_under_a_uniform_sky_renders_its_albedos() {
    let (texels, png) = checker_png();
    let nearest = json!({"magFilter": 9728});
    let material = json!({"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.0},
        "extensions": {"KHR_materials_specular": {"specularFactor": 0.0}}});
    let mut scene: Scene = load_slice(&quad_gltf(material, data_uri(&png), nearest), "albedo.glb", None, None).unwrap();
    let white = Image { width: 4, height: 2, pixels: vec![[1.0; 3]; 8] };
    scene.environment = Some(Environment { image: white, rotation: 0.0, strength: 1.0 });
    let s = settings(16, 256, 2);
    let (img, stats) = render(&scene, &s);
    assert_vertex_pipe_is_path(&scene, &s, &img, &stats, "base colour texture");
    // A Lambertian surface under a uniform white sky is its albedo; each
    // texel's 4 x 4 pixels (4096 samples) within 2%.
    for ty in 0..4 {
        for tx in 0..4 {
            let mut mean = [0.0f64; 3];
            for y in 4 * ty..4 * ty + 4 {
                for x in 4 * tx..4 * tx + 4 {
                    let p = img.at(x as u32, y as u32);
                    (0..3).for_each(|c| mean[c] += p[c] as f64 / 16.0);
                }
            }
            let want = texels[ty * 4 + tx].map(srgb_decode);
            for c in 0..3 {
                let rel = (mean[c] - want[c] as f64).abs() / (want[c] as f64).max(0.05);
                assert!(rel < 0.02, "texel ({tx}, {ty}) channel {c}: {} vs albedo {}", mean[c], want[c]);
            }
        }
    }
}

#[test]
fn missing_and_broken_images_warn_once_and_use_the_factor() {
    let (_, png) = checker_png();
    let material = json!({"pbrMetallicRoughness": {"baseColorFactor": [0.0, 0.0, 0.0, 1.0], "metallicFactor": 0.0},
        "emissiveFactor": [0.5, 0.25, 1.0], "emissiveTexture": {"index": 0}});
    let truncated = data_uri(&png[..png.len() / 2]);
    let not_an_image = json!({"uri": "data:image/png;base64,aGVsbG8gd29ybGQ="});
    let external = json!({"uri": "missing.png"});
    for (image, needle) in [(truncated, "PNG"), (not_an_image, "not a PNG or JPEG"), (external, "missing.png")] {
        let scene = load_slice(&quad_gltf(material.clone(), image, json!({})), "broken.glb", None, None).unwrap();
        let warned: Vec<_> = scene.warnings.iter().filter(|w| w.contains("texture 0")).collect();
        assert_eq!(warned.len(), 1, "{needle}: {:?}", scene.warnings);
        assert!(warned[0].contains(needle) && warned[0].starts_with("broken.glb: "), "{warned:?}");
        // The render goes on with the factor alone.
        let (img, _) = render(&scene, &settings(8, 2, 1));
        assert!(img.pixels.iter().all(|p| *p == [0.5, 0.25, 1.0]), "{needle}: {:?}", img.pixels[0]);
    }
    // A texture index out of range is a one-line error naming the file.
    let mut bad = material.clone();
    bad["emissiveTexture"]["index"] = json!(7);
    let e = load_slice(&quad_gltf(bad, data_uri(&png), json!({})), "bad.glb", None, None).unwrap_err().to_string();
    assert!(e.starts_with("bad.glb: ") && !e.contains('\n'), "{e}");
}

#[test]
fn a_glossy_metal_takes_its_roughness_from_the_texture() {
    // metallicRoughness: green = roughness, blue = metallic. A texture of
    // blue 255, green 0 makes a mirror; the factor's roughness 1 would not.
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, 1, 1);
        enc.set_color(png::ColorType::Rgb);
        let mut w = enc.write_header().unwrap();
        w.write_image_data(&[0, 0, 255]).unwrap();
    }
    let material = json!({"pbrMetallicRoughness": {"metallicFactor": 1.0, "roughnessFactor": 1.0,
        "metallicRoughnessTexture": {"index": 0}}});
    let scene = load_slice(&quad_gltf(material, data_uri(&bytes), json!({})), "mr.glb", None, None).unwrap();
    let mut with_sky = scene.clone();
    // A sky bright only towards +z, where the mirror sends the camera's rays
    // (-z is the image's edge column).
    let mut sky = Image::new(8, 4);
    for y in 0..4 {
        for x in 0..8 {
            sky.pixels[y * 8 + x] = if (3..5).contains(&x) { [1.0; 3] } else { [0.0; 3] };
        }
    }
    with_sky.environment = Some(Environment { image: sky, rotation: 0.0, strength: 1.0 });
    let (img, _) = render(&with_sky, &settings(8, 16, 2));
    // Rays reflected by a mirror at the quad's centre go straight back to
    // +z, into the bright columns: the centre pixels see 1 (the base
    // colour's default is white). A rough metal would spread them.
    let centre = img.at(4, 4);
    assert!(centre.iter().all(|&c| (c - 1.0).abs() < 1e-4), "centre {centre:?}");
}

#[test]
fn jpeg_images_decode() {
    // tests/data/two-tone.jpg: 16 x 8, its left half (200, 100, 50) and its
    // right half (30, 160, 220), written at quality 95 by Mitsuba 3's
    // Bitmap (JPEG is lossy: within 4 levels away from the edge).
    let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/two-tone.jpg")).unwrap();
    let (w, h, texels) = pipecast::scene::texture::decode(&bytes, &mut |_, _| Ok(())).unwrap();
    assert_eq!((w, h), (16, 8));
    for y in 0..8 {
        for x in [0usize, 1, 2, 3, 4, 5, 11, 12, 13, 14, 15] {
            let want: [i32; 3] = if x < 8 { [200, 100, 50] } else { [30, 160, 220] };
            let got = texels[y * 16 + x];
            assert!((0..3).all(|c| (got[c] as i32 - want[c]).abs() <= 4) && got[3] == 255, "({x}, {y}): {got:?}");
        }
    }
    // Through a scene, the image in the GLB's buffer: the emissive quad
    // shows the two halves.
    let material = json!({"pbrMetallicRoughness": {"baseColorFactor": [0.0, 0.0, 0.0, 1.0], "metallicFactor": 0.0},
        "emissiveFactor": [1.0, 1.0, 1.0], "emissiveTexture": {"index": 0}});
    let image =
        json!({"uri": format!("data:image/jpeg;base64,{}", base64::engine::general_purpose::STANDARD.encode(&bytes))});
    let scene = load_slice(&quad_gltf(material, image, json!({"magFilter": 9728})), "jpeg.glb", None, None).unwrap();
    assert!(scene.warnings.iter().all(|w| !w.contains("texture")), "{:?}", scene.warnings);
    let (img, _) = render(&scene, &settings(16, 4, 1));
    let (left, right) = (img.at(2, 8), img.at(13, 8));
    assert!(
        (left[0] - srgb_decode(200)).abs() < 0.02 && (right[2] - srgb_decode(220)).abs() < 0.02,
        "{left:?} {right:?}"
    );
}

#[test]
fn png_colour_types_and_depths_decode_to_rgba8() {
    use pipecast::scene::texture::decode;
    let encode = |color: png::ColorType, depth: png::BitDepth, data: &[u8], palette: Option<Vec<u8>>| {
        let mut bytes = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut bytes, 2, 1);
            enc.set_color(color);
            enc.set_depth(depth);
            if let Some(p) = palette {
                enc.set_palette(p);
            }
            let mut w = enc.write_header().unwrap();
            w.write_image_data(data).unwrap();
        }
        decode(&bytes, &mut |_, _| Ok(())).unwrap()
    };
    // 16-bit grey: the high byte of each sample.
    let (_, _, t) = encode(png::ColorType::Grayscale, png::BitDepth::Sixteen, &[0x12, 0x34, 0xab, 0xcd], None);
    assert_eq!(t, vec![[0x12, 0x12, 0x12, 255], [0xab, 0xab, 0xab, 255]]);
    // A palette, expanded.
    let (_, _, t) = encode(png::ColorType::Indexed, png::BitDepth::Eight, &[1, 0], Some(vec![10, 20, 30, 40, 50, 60]));
    assert_eq!(t, vec![[40, 50, 60, 255], [10, 20, 30, 255]]);
    // Grey with alpha.
    let (_, _, t) = encode(png::ColorType::GrayscaleAlpha, png::BitDepth::Eight, &[7, 8, 9, 10], None);
    assert_eq!(t, vec![[7, 7, 7, 8], [9, 9, 9, 10]]);
    // Wider than 16384 texels: refused before any texel is decoded.
    let mut wide = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut wide, 16385, 1);
        enc.set_color(png::ColorType::Rgb);
        enc.write_header().unwrap().write_image_data(&vec![0u8; 3 * 16385]).unwrap();
    }
    let e = decode(&wide, &mut |_, _| Ok(())).unwrap_err().to_string();
    assert!(e.contains("16384"), "{e}");
}

/// A one-texel PNG of `rgb`.
fn texel_png(rgb: [u8; 3]) -> Vec<u8> {
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, 1, 1);
        enc.set_color(png::ColorType::Rgb);
        enc.write_header().unwrap().write_image_data(&rgb).unwrap();
    }
    bytes
}

/// The normal a normal-map texel encodes, as the kernels decode it
/// (2 c - 1, x and y times `scale`, normalised): glTF's tangent space.
fn texel_normal(rgb: [u8; 3], scale: f32) -> glam::Vec3 {
    let c = rgb.map(|v| 2.0 * v as f32 / 255.0 - 1.0);
    glam::Vec3::new(c[0] * scale, c[1] * scale, c[2]).normalize()
}

#[test]
fn a_normal_map_turns_the_shading_normal_as_the_tangent_frame_says() {
    use glam::Vec3;
    use pipecast::scene::{Light, LightKind};
    // The quad faces +z with u along +x and v down the image (-y): its
    // tangent frame is (+x, +y, +z), so a texel's normal (x, y, z) is the
    // world normal (x, y, z). A directional light from `to_light` makes
    // each pixel of the Lambertian quad E / pi * max(0, n.l) at depth 2.
    let cases: [([u8; 3], f32, Vec3); 4] = [
        ([128, 200, 230], 1.0, Vec3::new(0.0, 0.6, 0.8)),
        ([220, 128, 200], 1.0, Vec3::new(0.6, 0.0, 0.8)),
        ([220, 128, 200], 1.0, Vec3::new(-0.6, 0.0, 0.8)),
        ([40, 90, 220], 0.5, Vec3::new(-0.48, -0.36, 0.8)),
    ];
    for (rgb, scale, to_light) in cases {
        let n = texel_normal(rgb, scale);
        let want = 2.0 / std::f32::consts::PI * n.dot(to_light).max(0.0);
        assert!((want - 2.0 / std::f32::consts::PI * 0.8).abs() > 0.05, "the case must differ from the flat normal");
        let material = json!({"pbrMetallicRoughness": {"metallicFactor": 0.0},
            "normalTexture": {"index": 0, "scale": scale},
            "extensions": {"KHR_materials_specular": {"specularFactor": 0.0}}});
        let (doc, bin) = quad_doc(material, data_uri(&texel_png(rgb)), json!({}), &[]);
        // Three ways to one frame: MikkTSpace's tangents; an explicit
        // TANGENT (+x, w = 1); and the quad mirrored by its node (x -> -x)
        // with u reversed to match, so the frame must come out the same.
        let mut with_tangent = doc.clone();
        let mut bin_t = bin.clone();
        let at = bin_t.len();
        for _ in 0..4 {
            [1.0f32, 0.0, 0.0, 1.0].iter().for_each(|f| bin_t.extend_from_slice(&f.to_le_bytes()));
        }
        with_tangent["buffers"][0]["byteLength"] = json!(bin_t.len());
        with_tangent["bufferViews"]
            .as_array_mut()
            .unwrap()
            .push(json!({"buffer": 0, "byteOffset": at, "byteLength": 64}));
        with_tangent["accessors"]
            .as_array_mut()
            .unwrap()
            .push(json!({"bufferView": 3, "componentType": 5126, "count": 4, "type": "VEC4"}));
        with_tangent["meshes"][0]["primitives"][0]["attributes"]["TANGENT"] = json!(3);
        let mut mirrored = doc.clone();
        let mut bin_m = bin.clone();
        let uv: [[f32; 2]; 4] = [[1.0, 1.0], [0.0, 1.0], [0.0, 0.0], [1.0, 0.0]];
        bin_m[48..80].copy_from_slice(&uv.iter().flatten().flat_map(|f| f.to_le_bytes()).collect::<Vec<u8>>());
        mirrored["nodes"][0]["scale"] = json!([-1.0, 1.0, 1.0]);
        for (what, doc, bin) in
            [("generated", &doc, &bin), ("TANGENT", &with_tangent, &bin_t), ("mirrored", &mirrored, &bin_m)]
        {
            let mut scene = load_slice(&glb(doc, bin), "normal.glb", None, None).unwrap();
            assert!(
                scene.warnings.iter().all(|w| !w.contains("normal m") && !w.contains("TANGENT")),
                "{:?}",
                scene.warnings
            );
            scene.lights.push(Light {
                kind: LightKind::Directional,
                position: Vec3::ZERO,
                direction: -to_light,
                intensity: Vec3::splat(2.0),
            });
            let s = settings(8, 4, 2);
            let (img, stats) = render(&scene, &s);
            for p in &img.pixels {
                assert!((0..3).all(|c| (p[c] - want).abs() < 1e-4 * want.max(1.0)), "{what} {rgb:?}: {p:?} vs {want}");
            }
            assert_vertex_pipe_is_path(&scene, &s, &img, &stats, what);
        }
    }
}

#[test]
fn alpha_mask_cuts_out_and_blend_lets_its_share_through() {
    // An emissive quad (radiance 1) before a background of 0.25, at depth 1.
    // MASK with a checkerboard of alpha 0.2 and 0.8 (cutoff 0.5): each
    // texel's 4 x 4 pixels see the quad or the background exactly.
    let texels: Vec<[u8; 4]> =
        (0..16u32).map(|i| [255, 255, 255, if (i % 4 + i / 4).is_multiple_of(2) { 204 } else { 51 }]).collect();
    let mut png_bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut png_bytes, 4, 4);
        enc.set_color(png::ColorType::Rgba);
        enc.write_header().unwrap().write_image_data(&texels.concat()).unwrap();
    }
    let mut s = settings(16, 16, 1);
    s.background = glam::Vec3::splat(0.25);
    let material = json!({"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}, "metallicFactor": 0.0},
        "emissiveFactor": [1.0, 1.0, 1.0], "alphaMode": "MASK"});
    let scene =
        load_slice(&quad_gltf(material, data_uri(&png_bytes), json!({"magFilter": 9728})), "mask.glb", None, None)
            .unwrap();
    assert!(scene.warnings.iter().all(|w| !w.contains("alpha")), "{:?}", scene.warnings);
    let (img, stats) = render(&scene, &s);
    let expect = |x: usize, y: usize| [if (x + y).is_multiple_of(2) { 1.0 } else { 0.25 }; 3];
    check_texels(&img, &expect, 0, 1e-6, "MASK");
    assert_vertex_pipe_is_path(&scene, &s, &img, &stats, "MASK");

    // BLEND at alpha 0.3 (the factor alone): each camera ray meets the quad
    // with probability 0.3, so the image is 0.3 + 0.7 x 0.25 = 0.475 in
    // expectation; 256 samples a pixel, each 0 or 1 of that choice.
    let material = json!({"pbrMetallicRoughness": {"baseColorFactor": [1.0, 1.0, 1.0, 0.3], "metallicFactor": 0.0},
        "emissiveFactor": [1.0, 1.0, 1.0], "alphaMode": "BLEND"});
    let scene = load_slice(&quad_gltf(material, data_uri(&png_bytes), json!({})), "blend.glb", None, None).unwrap();
    s.spp = 256;
    let (img, _) = render(&scene, &s);
    let per_sample = 0.75 * (0.3f64 * 0.7).sqrt();
    let mean = img.pixels.iter().map(|p| p[0] as f64).sum::<f64>() / 256.0;
    let sigma = per_sample / (256.0f64 * 256.0).sqrt();
    assert!((mean - 0.475).abs() < 4.0 * sigma, "image mean {mean} vs 0.475 (sigma {sigma})");
    // Per pixel within 5 sigma of 256 samples: the hash decides each ray
    // independently (a pixel whose rays all chose alike would be 1 or 0.25).
    let pixel_sigma = per_sample / 16.0;
    for p in &img.pixels {
        assert!((p[0] as f64 - 0.475).abs() < 5.0 * pixel_sigma, "pixel {p:?}");
    }
}

#[test]
fn light_through_a_blend_surface_and_from_a_cut_out_emitter_is_its_opacity() {
    use glam::Vec3;
    use pipecast::scene::{AlphaMode, Material, Scene};
    // A Lambertian floor (z = 0) lit by an emissive square above it (facing
    // down), with a square sheet between them. With the sheet and the
    // emitter opaque and the sheet absent the floor gets E; with the sheet
    // BLEND at alpha 0.4 it gets 0.6 E (the sheet black, one-sided: it
    // only absorbs); with the emitter MASK-cut to nothing, 0; with the
    // emitter BLEND at alpha 0.5, 0.5 E, through both next-event samples
    // and BSDF-sampled rays (depth 3: the floor's light, and the sheet's
    // second bounce is black).
    let floor = quad(
        Vec3::new(-4.0, -4.0, 0.0),
        Vec3::new(4.0, -4.0, 0.0),
        Vec3::new(4.0, 4.0, 0.0),
        Vec3::new(-4.0, 4.0, 0.0),
        0,
    );
    let sheet = quad(
        Vec3::new(-3.0, -3.0, 1.0),
        Vec3::new(3.0, -3.0, 1.0),
        Vec3::new(3.0, 3.0, 1.0),
        Vec3::new(-3.0, 3.0, 1.0),
        1,
    );
    let lamp = quad(
        Vec3::new(-1.0, -1.0, 2.0),
        Vec3::new(-1.0, 1.0, 2.0),
        Vec3::new(1.0, 1.0, 2.0),
        Vec3::new(1.0, -1.0, 2.0),
        2,
    );
    let scene_with = |sheet_alpha: Option<f32>, lamp_mode: AlphaMode, lamp_alpha: f32| {
        let mut tris = floor.to_vec();
        tris.extend_from_slice(&lamp);
        let mut s = Material::diffuse("sheet", Vec3::ZERO);
        if let Some(a) = sheet_alpha {
            tris.extend_from_slice(&sheet);
            s.alpha_mode = AlphaMode::Blend;
            s.alpha = a;
        }
        let mut l = Material::diffuse("lamp", Vec3::ZERO);
        l.emission = Vec3::splat(4.0);
        l.alpha_mode = lamp_mode;
        l.alpha = lamp_alpha;
        let camera = pipecast::scene::Camera {
            origin: Vec3::new(6.0, 0.0, 0.5),
            forward: Vec3::new(-6.0, 0.0, -0.5).normalize(),
            up: Vec3::new(-0.5, 0.0, 6.0).normalize(),
            yfov: 40f32.to_radians(),
            aspect: None,
        };
        Scene::new(tris, vec![Material::diffuse("floor", Vec3::splat(0.5)), s, l], camera)
    };
    // The image's lower half (the camera's up is +z): camera rays that meet
    // the floor before they could reach the sheet (its upper half sees the
    // lamp directly).
    let s = settings(32, 512, 3);
    let mean = |scene: &Scene| {
        let (img, _) = render(scene, &s);
        img.pixels[16 * 32..].iter().map(|p| p[0] as f64).sum::<f64>() / (16.0 * 32.0)
    };
    let open = mean(&scene_with(None, AlphaMode::Opaque, 1.0));
    assert!(open > 0.01, "{open}");
    for (what, scene, ratio) in [
        ("sheet BLEND 0.4", scene_with(Some(0.4), AlphaMode::Opaque, 1.0), 0.6),
        ("emitter MASK below cutoff", scene_with(None, AlphaMode::Mask { cutoff: 0.5 }, 0.3), 0.0),
        ("emitter BLEND 0.5", scene_with(None, AlphaMode::Blend, 0.5), 0.5),
    ] {
        let m = mean(&scene);
        assert!((m - ratio * open).abs() < 0.02 * open, "{what}: {m} vs {ratio} x {open}");
    }
}

#[test]
fn malformed_tangents_are_one_line_errors() {
    // TANGENT must be float VEC4 with one entry per vertex.
    let material = json!({"pbrMetallicRoughness": {"metallicFactor": 0.0}, "normalTexture": {"index": 0}});
    let (doc, bin) = quad_doc(material, data_uri(&texel_png([128, 128, 255])), json!({}), &[]);
    for (kind, count, needle) in [("VEC3", 4, "tangents: expected float Vec4"), ("VEC4", 3, "TANGENT and POSITION")] {
        let mut doc = doc.clone();
        let mut bin = bin.clone();
        let at = bin.len();
        bin.extend(std::iter::repeat_n(0u8, 64));
        doc["buffers"][0]["byteLength"] = json!(bin.len());
        doc["bufferViews"].as_array_mut().unwrap().push(json!({"buffer": 0, "byteOffset": at, "byteLength": 64}));
        doc["accessors"]
            .as_array_mut()
            .unwrap()
            .push(json!({"bufferView": 3, "componentType": 5126, "count": count, "type": kind}));
        doc["meshes"][0]["primitives"][0]["attributes"]["TANGENT"] = json!(3);
        let e = load_slice(&glb(&doc, &bin), "tangent.glb", None, None).unwrap_err().to_string();
        assert!(e.starts_with("tangent.glb: ") && e.contains(needle) && !e.contains('\n'), "{e}");
    }
}

#[test]
fn specular_textures_scale_the_layer_as_its_factors_do() {
    // KHR_materials_specular's specularColorTexture (sRGB: 255 and 0 decode
    // to 1 and 0 exactly) times the colour factor, and specularTexture's
    // alpha times the weight, render what the factors alone would.
    let rgba = |p: [u8; 4]| {
        let mut bytes = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut bytes, 1, 1);
            enc.set_color(png::ColorType::Rgba);
            enc.write_header().unwrap().write_image_data(&p).unwrap();
        }
        data_uri(&bytes)
    };
    let sky = |scene: &mut Scene| {
        let white = Image { width: 4, height: 2, pixels: vec![[1.0; 3]; 8] };
        scene.environment = Some(Environment { image: white, rotation: 0.0, strength: 1.0 });
    };
    let base = |ext: Value| {
        json!({"pbrMetallicRoughness": {"baseColorFactor": [0.3, 0.3, 0.3, 1.0], "metallicFactor": 0.0,
            "roughnessFactor": 0.4}, "extensions": {"KHR_materials_specular": ext}})
    };
    let s = settings(8, 64, 2);
    for (textured, image, plain) in [
        (
            json!({"specularColorFactor": [4.0, 1.5, 0.5], "specularColorTexture": {"index": 0}}),
            rgba([255, 0, 255, 255]),
            json!({"specularColorFactor": [4.0, 0.0, 0.5]}),
        ),
        (
            json!({"specularFactor": 1.0, "specularTexture": {"index": 0}}),
            rgba([9, 9, 9, 0]),
            json!({"specularFactor": 0.0}),
        ),
    ] {
        let mut a = load_slice(&quad_gltf(base(textured), image.clone(), json!({})), "a.glb", None, None).unwrap();
        let mut b = load_slice(&quad_gltf(base(plain), image, json!({})), "b.glb", None, None).unwrap();
        sky(&mut a);
        sky(&mut b);
        let (ia, _) = render(&a, &s);
        let (ib, _) = render(&b, &s);
        assert!(ia.mean()[0] > 0.05, "{:?}", ia.mean());
        for (p, q) in ia.pixels.iter().zip(&ib.pixels) {
            assert!((0..3).all(|c| (p[c] - q[c]).abs() <= 1e-6 * q[c].max(1.0)), "{p:?} vs {q:?}");
        }
    }
}
