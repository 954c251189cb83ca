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
    glb(&doc, &bin)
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
    let (w, h, texels) = pipecast::scene::texture::decode(&bytes).unwrap();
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
        decode(&bytes).unwrap()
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
    let e = decode(&wide).unwrap_err().to_string();
    assert!(e.contains("16384"), "{e}");
}
