//! The glTF loader survives corrupted and hostile input: thousands of
//! mutations of valid files (bit flips, truncations, byte overwrites,
//! changed and spliced JSON numbers) load or fail with an error naming the
//! file, never a panic; and files built to ask for more than they hold
//! (shared-subtree node graphs, instancing fans, huge accessor counts,
//! procedural bombs, oversized and truncated images, overflowing
//! transforms, empty and degenerate everything) are refused in one line or
//! loaded within the load budget, each in under 2 s, the whole test binary
//! under 512 MiB resident.

mod common;
use common::{glb, triangle_gltf};
use pipecast::scene::budget::LoadBudget;
use pipecast::scene::load::{load_slice, load_slice_within};
use serde_json::{json, Value};
use std::time::Instant;

struct Rng(u64);

impl Rng {
    fn below(&mut self, n: usize) -> usize {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 % n.max(1) as u64) as usize
    }
}

fn mutate(rng: &mut Rng, input: &[u8]) -> Vec<u8> {
    let mut v = input.to_vec();
    match rng.below(5) {
        0 => {
            for _ in 0..1 + rng.below(8) {
                let i = rng.below(v.len());
                v[i] ^= 1 << rng.below(8);
            }
        }
        1 => v.truncate(rng.below(v.len())),
        2 => {
            let i = rng.below(v.len());
            let junk = [0u8, 0xff, b'9', b'-', b'"', b'{', b']'];
            for k in 0..1 + rng.below(4) {
                if i + k < v.len() {
                    v[i + k] = junk[rng.below(junk.len())];
                }
            }
        }
        3 => {
            // Change one digit: other indices, counts, offsets and strides.
            let digits: Vec<usize> = (0..v.len()).filter(|&i| v[i].is_ascii_digit()).collect();
            if let Some(&i) = digits.get(rng.below(digits.len())) {
                v[i] = b'0' + rng.below(10) as u8;
            }
        }
        _ => {
            // Replace a digit with a huge or negative number.
            let digits: Vec<usize> = (0..v.len()).filter(|&i| v[i].is_ascii_digit()).collect();
            if let Some(&i) = digits.get(rng.below(digits.len())) {
                let big: &[u8] = [&b"4294967295"[..], b"-1", b"99999999999999999999", b"1e38"][rng.below(4)];
                v.splice(i..i + 1, big.iter().copied());
            }
        }
    }
    v
}

/// Loads a mutated file; true when it loaded.
fn check(name: &str, bytes: &[u8]) -> bool {
    let result = std::panic::catch_unwind(|| load_slice(bytes, name, None, None));
    match result {
        Err(_) => panic!("the loader panicked on a mutation of {name}"),
        Ok(Err(e)) => {
            assert!(e.to_string().contains(name), "error without the file name: {e}");
            false
        }
        Ok(Ok(scene)) => {
            // Whatever the numbers, every material the kernels see is in range.
            for m in &scene.materials {
                let unit = |x: f32| (0.0..=1.0).contains(&x);
                assert!(
                    unit(m.roughness) && unit(m.specular) && unit(m.w_metal) && unit(m.w_glass) && unit(m.w_dielectric),
                    "{name}: material out of range: {m:?}"
                );
                assert!((m.w_metal + m.w_glass + m.w_dielectric - 1.0).abs() < 1e-5, "{name}: weights of {m:?}");
                assert!(m.ior.is_finite() && m.ior >= 1.0, "{name}: IOR of {m:?}");
                assert!(m.base_color.is_finite() && m.emission.is_finite(), "{name}: colours of {m:?}");
            }
            true
        }
    }
}

#[test]
fn thousands_of_mutations_never_panic() {
    let (json, bin) = triangle_gltf(&[[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]], [1.0; 3]);
    let binary = glb(&json, &bin);
    let text = pipecast::DEFAULT_SCENE;
    // Rough metals and layered dielectrics: roughness, metallic and
    // specular factors to mutate.
    let grid = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/material-grid.gltf")).unwrap();
    let json_end = grid.windows(9).position(|w| w == b"\"buffers\"").unwrap();
    let textured = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/scenes/textured.gltf")).unwrap();
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut loaded = 0;
    for i in 0..20000 {
        loaded += check("fuzz.glb", &mutate(&mut rng, &binary)) as usize;
        if i % 3 == 0 {
            loaded += check("fuzz.gltf", &mutate(&mut rng, text)) as usize;
        }
        if i % 20 == 0 {
            // Mutations of the JSON before the (large) buffer.
            let mut bytes = mutate(&mut rng, &grid[..json_end]);
            bytes.extend_from_slice(&grid[json_end..]);
            loaded += check("fuzz-grid.gltf", &bytes) as usize;
        }
        if i % 20 == 10 {
            // Textures, samplers, images (embedded PNGs) and their uses.
            loaded += check("fuzz-textured.gltf", &mutate(&mut rng, &textured)) as usize;
        }
    }
    // Many mutations hit only geometry bytes and still load: the loader's
    // deeper checks ran on those too (measured: 4774 of the 28667, the
    // mutations being the same every run; a loader that refused far more,
    // or accepted far more, of them would leave this range).
    eprintln!("{loaded} of 28667 mutations loaded");
    assert!((3000..7000).contains(&loaded), "{loaded} of 28667 mutations loaded");
}

/// The budget the hostile files meet: 64 MiB (about 600,000 triangles).
const HOSTILE_BUDGET: LoadBudget = LoadBudget { bytes: 64 << 20, max_triangles: None };

/// Most seconds one file may take to load or be refused.
const MAX_SECONDS: f64 = 2.0;

/// A file of `nodes`, `scene_nodes` as its scene's roots, and a mesh of
/// `triangles` small triangles (accessor 0), optionally textured with a
/// PNG of `image` bytes (as a data URI) and with scene `extras`.
fn hostile(nodes: Value, scene_nodes: Value, triangles: usize, image: Option<&[u8]>, extras: Option<Value>) -> Vec<u8> {
    use base64::Engine as _;
    let mut bin = Vec::with_capacity(36 * triangles);
    for i in 0..triangles {
        let x = i as f32 * 1e-3;
        for p in [[x, 0.0, 0.0], [x + 1e-3, 0.0, 0.0], [x, 1e-3, 0.0]] {
            p.iter().for_each(|c| bin.extend_from_slice(&c.to_le_bytes()));
        }
    }
    let mut material = json!({"emissiveFactor": [1.0, 1.0, 1.0]});
    let mut doc = json!({
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": scene_nodes}],
        "nodes": nodes,
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "material": 0}]}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3 * triangles, "type": "VEC3"}],
        "bufferViews": [{"buffer": 0, "byteLength": bin.len().max(4)}],
        "buffers": [{"byteLength": bin.len().max(4)}]
    });
    if let Some(png) = image {
        let uri = format!("data:image/png;base64,{}", base64::engine::general_purpose::STANDARD.encode(png));
        doc["images"] = json!([{"uri": uri}]);
        doc["textures"] = json!([{"source": 0}]);
        material["pbrMetallicRoughness"] = json!({"baseColorTexture": {"index": 0}});
    }
    doc["materials"] = json!([material]);
    if let Some(e) = extras {
        doc["scenes"][0]["extras"] = e;
    }
    bin.resize(bin.len().max(4), 0);
    glb(&doc, &bin)
}

/// The header (and, with `rows`, that many rows of data) of a PNG of
/// `w` x `h` RGBA texels: a truncated or an oversized image.
fn png_of(w: u32, h: u32, rows: u32) -> Vec<u8> {
    let mut bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut bytes, w, h);
        enc.set_color(png::ColorType::Rgba);
        let mut writer = enc.write_header().unwrap();
        if rows >= h {
            writer.write_image_data(&vec![128u8; 4 * (w * h) as usize]).unwrap();
        } else if rows > 0 {
            let mut stream = writer.stream_writer().unwrap();
            std::io::Write::write_all(&mut stream, &vec![0u8; ((4 * w + 1) * rows) as usize]).unwrap();
            std::mem::forget(stream);
        }
        std::mem::forget(writer);
    }
    bytes
}

/// A chain of `depth` nodes, each listing the next `fan` times, the last
/// holding the mesh (or nothing).
fn chain(depth: usize, fan: usize, mesh: bool) -> Value {
    let mut nodes: Vec<Value> = (0..depth.saturating_sub(1)).map(|i| json!({"children": vec![i + 1; fan]})).collect();
    nodes.push(if mesh { json!({"mesh": 0}) } else { json!({}) });
    Value::Array(nodes)
}

/// A hostile file: its name and what makes its bytes (made as it is
/// loaded, so that the files' own bytes do not add up).
type Hostile = (String, Box<dyn Fn() -> Vec<u8>>);

/// The structured hostile files.
fn hostile_files() -> Vec<Hostile> {
    let mut files: Vec<Hostile> = Vec::new();
    let mut add = |what: String, bytes: Box<dyn Fn() -> Vec<u8>>| files.push((what, bytes));
    // Shared-subtree graphs: 2^(depth-1) to 3^(depth-1) paths to the leaf.
    for depth in 1..=64 {
        for fan in 1..=3 {
            for mesh in [true, false] {
                add(
                    format!("dag-{depth}-{fan}-{mesh}.glb"),
                    Box::new(move || hostile(chain(depth, fan, mesh), json!([0]), 4, None, None)),
                );
            }
        }
    }
    // Instancing fans: n nodes instancing one mesh of t triangles.
    for (n, t) in [(1, 600_000), (10, 60_000), (100, 6_000), (1000, 600), (150_000, 2), (150_000, 20), (5, 200_000)] {
        let make = move || {
            let nodes: Vec<Value> = (0..n).map(|i| json!({"mesh": 0, "translation": [i as f32, 0.0, 0.0]})).collect();
            hostile(Value::Array(nodes), json!((0..n).collect::<Vec<usize>>()), t, None, None)
        };
        add(format!("fan-{n}x{t}.glb"), Box::new(make));
    }
    // One node listing the same child many times.
    for k in [10, 1000, 100_000] {
        add(
            format!("repeat-{k}.glb"),
            Box::new(move || hostile(json!([{"children": vec![1; k]}, {"mesh": 0}]), json!([0]), 1000, None, None)),
        );
    }
    // Accessor counts far beyond the buffer.
    for count in [u32::MAX as u64, 1 << 31, 1 << 28, 3_000_000_001] {
        let make = move || {
            let f = hostile(json!([{"mesh": 0}]), json!([0]), 2, None, None);
            String::from_utf8_lossy(&f).replacen("\"count\":6", &format!("\"count\":{count}"), 1).into_bytes()
        };
        add(format!("count-{count}.glb"), Box::new(make));
    }
    // Procedural bombs: many entries, each large.
    for (entries, triangles) in [(1, 1 << 24), (4096, 1 << 24), (100_000, 1), (40, 16_000), (2, 300_000)] {
        let make = move || {
            let mesh = json!({"mesh": "torus-knot", "triangles": triangles, "center": [0.0, 0.0, 0.0], "radius": 1.0});
            let extras = json!({"pipecast_procedural": vec![mesh; entries]});
            hostile(json!([{"mesh": 0}]), json!([0]), 1, None, Some(extras))
        };
        add(format!("procedural-{entries}x{triangles}.glb"), Box::new(make));
    }
    // Images: oversized headers (truncated), truncated data, a real one.
    for (w, h, rows) in [
        (16384, 16384, 0),
        (16384, 16384, 3),
        (4096, 4096, 0),
        (4096, 4096, 100),
        (8192, 2048, 0),
        (64, 64, 64),
        (1, 1, 1),
        (16385, 1, 0),
    ] {
        add(
            format!("image-{w}x{h}-{rows}.glb"),
            Box::new(move || hostile(json!([{"mesh": 0}]), json!([0]), 2, Some(&png_of(w, h, rows)), None)),
        );
    }
    // Many textures, each within the budget, all together beyond it.
    {
        let png = png_of(2048, 2048, 2048);
        let mut doc = json!({"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "material": 0}]}],
            "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
            "bufferViews": [{"buffer": 0, "byteLength": 36}, {"buffer": 0, "byteOffset": 36, "byteLength": png.len()}],
            "buffers": [{"byteLength": 36 + png.len()}]});
        let images: Vec<Value> = (0..8).map(|_| json!({"bufferView": 1, "mimeType": "image/png"})).collect();
        let textures: Vec<Value> = (0..8).map(|i| json!({"source": i})).collect();
        let materials: Vec<Value> =
            (0..8).map(|i| json!({"pbrMetallicRoughness": {"baseColorTexture": {"index": i}}})).collect();
        doc["images"] = Value::Array(images);
        doc["textures"] = Value::Array(textures);
        doc["materials"] = Value::Array(materials);
        let mut bin = Vec::new();
        for p in [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]] {
            p.iter().for_each(|c| bin.extend_from_slice(&c.to_le_bytes()));
        }
        bin.extend_from_slice(&png);
        add("textures-8x16MiB.glb".into(), Box::new(move || glb(&doc, &bin)));
    }
    // Transforms that overflow: huge scales compounded, huge and NaN-like
    // values, a camera and a light far away.
    for (scale, depth) in [(1e38f64, 1), (1e30, 2), (1e20, 3), (3.4e38, 1), (1e-38, 3)] {
        let mut nodes: Vec<Value> =
            (0..depth - 1).map(|i| json!({"children": [i + 1], "scale": [scale, scale, scale]})).collect();
        nodes.push(json!({"mesh": 0, "scale": [scale, scale, scale], "translation": [scale, 0.0, 0.0]}));
        add(
            format!("scale-{scale:e}-{depth}.glb"),
            Box::new(move || hostile(Value::Array(nodes.clone()), json!([0]), 3, None, None)),
        );
    }
    for value in ["1e39", "-1e39", "1e38", "3.4028235e38"] {
        let base = String::from_utf8_lossy(&hostile(
            json!([{"mesh": 0}, {"translation": [0.5, 0.0, 0.0]}]),
            json!([0, 1]),
            2,
            None,
            None,
        ))
        .into_owned();
        add(format!("translation-{value}.glb"), Box::new(move || base.replacen("0.5", value, 1).into_bytes()));
    }
    // Empty and degenerate: no nodes, a node of nothing, zero triangles,
    // a scene of only a camera.
    add("no-nodes.glb".into(), Box::new(move || hostile(json!([]), json!([]), 1, None, None)));
    add("empty-node.glb".into(), Box::new(move || hostile(json!([{}]), json!([0]), 1, None, None)));
    add("zero-triangles.glb".into(), Box::new(move || hostile(json!([{"mesh": 0}]), json!([0]), 0, None, None)));
    add(
        "self-child.glb".into(),
        Box::new(move || hostile(json!([{"children": [0], "mesh": 0}]), json!([0]), 1, None, None)),
    );
    add("dangling-root.glb".into(), Box::new(move || hostile(json!([{"mesh": 0}]), json!([7]), 1, None, None)));
    files
}

#[test]
fn hostile_files_are_refused_in_one_line_or_loaded_within_the_budget() {
    let files = hostile_files();
    let (mut refused, mut loaded, mut slowest) = (0, 0, (0.0, String::new()));
    for (name, make) in &files {
        let bytes = make();
        let start = Instant::now();
        let result = std::panic::catch_unwind(|| load_slice_within(&bytes, name, None, None, &HOSTILE_BUDGET));
        let seconds = start.elapsed().as_secs_f64();
        if seconds > slowest.0 {
            slowest = (seconds, name.clone());
        }
        assert!(seconds < MAX_SECONDS, "{name} took {seconds:.2} s");
        match result {
            Err(_) => panic!("the loader panicked on {name}"),
            Ok(Err(e)) => {
                let line = format!("{e:#}");
                assert!(line.starts_with(name.as_str()) && !line.contains('\n'), "{name}: {line}");
                refused += 1;
            }
            Ok(Ok(scene)) => {
                assert!(scene.triangles.len() as u64 <= HOSTILE_BUDGET.triangles(true, true).max(600_000), "{name}");
                assert!(scene.triangles.iter().all(|t| t.p.iter().all(|p| p.is_finite())), "{name}");
                loaded += 1;
            }
        }
    }
    let resident = peak_resident_mib();
    eprintln!(
        "{} hostile files: {refused} refused, {loaded} loaded; slowest {:.3} s ({}); peak resident {resident} MiB",
        files.len(),
        slowest.0,
        slowest.1
    );
    assert!(refused > 0 && loaded > 0);
    assert!(resident < 512, "peak resident {resident} MiB");
}

/// The process's peak resident memory (VmHWM), in MiB.
fn peak_resident_mib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok())
        .map_or(0, |kb| kb >> 10)
}
