//! The glTF loader survives corrupted input: thousands of mutations of
//! valid files (bit flips, truncations, byte overwrites, changed and
//! spliced JSON numbers) load or fail with an error naming the file, never
//! a panic.

mod common;
use common::{glb, triangle_gltf};
use pipecast::scene::load::load_slice;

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
    // deeper checks ran on those too.
    assert!(loaded > 1000 && loaded < 28667, "{loaded} of 28667 mutations loaded");
}
