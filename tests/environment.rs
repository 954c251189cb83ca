//! The environment (`--env`): Radiance HDR decoding, the equirectangular
//! mapping and its rotation, and its light: a horizontal Lambertian plane
//! under a piecewise-constant environment has the exact irradiance
//! E = sum over upper texels of L (pi / w)(sin^2 theta_1 - sin^2 theta_0),
//! which both methods render with next-event estimation and MIS; bad
//! environment files and flags are one-line errors.

mod common;

use common::*;
use glam::Vec3;
use pipecast::image::hdr::{decode, encode_flat};
use pipecast::image::Image;
use pipecast::render::pipe::PipeSettings;
use pipecast::scene::{Environment, Material, Scene};
use std::f64::consts::PI;
use std::process::Command;

#[test]
fn hdr_files_decode_exactly() {
    // Values RGBE holds exactly (8-bit mantissas), flat.
    let values = [[0.0, 0.0, 0.0], [0.5, 0.25, 0.125], [1.0, 3.0, 2.5], [1000.0, 8.0, 0.0], [1e-3, 5e-4, 0.0]];
    let img = Image { width: 5, height: 1, pixels: values.to_vec() };
    let back = decode(&encode_flat(&img), "flat.hdr", &mut |_, _| Ok(())).unwrap();
    assert_eq!((back.width, back.height), (5, 1));
    for (a, b) in values.iter().zip(&back.pixels) {
        for c in 0..3 {
            assert!((a[c] - b[c]).abs() <= a[c] * 1e-2 + 1e-9, "{a:?} came back as {b:?}");
        }
    }
    // A run-length-encoded row of 8: per channel, a run of 8 (128 + 8, value)
    // or literal counts; exponent 129 makes value v read as v / 128.
    let mut rle = b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 1 +X 8\n".to_vec();
    rle.extend_from_slice(&[2, 2, 0, 8]);
    rle.extend_from_slice(&[136, 64]); // red: eight 64s
    rle.extend_from_slice(&[8, 0, 16, 32, 48, 64, 80, 96, 112]); // green: literals
    rle.extend_from_slice(&[132, 128, 4, 1, 2, 3, 4]); // blue: a run of 4, then literals
    rle.extend_from_slice(&[136, 129]); // exponents
    let img = decode(&rle, "rle.hdr", &mut |_, _| Ok(())).unwrap();
    let expect_g = [0.0, 16.0, 32.0, 48.0, 64.0, 80.0, 96.0, 112.0];
    let expect_b = [128.0, 128.0, 128.0, 128.0, 1.0, 2.0, 3.0, 4.0];
    for (x, p) in img.pixels.iter().enumerate() {
        assert_eq!(*p, [0.5, expect_g[x] / 128.0, expect_b[x] / 128.0], "pixel {x}");
    }
    // Malformed files are errors naming the file.
    for (bytes, needle) in [
        (&b"P6\n1 1\n255\n"[..], "not a Radiance HDR"),
        (&b"#?RADIANCE\n\n+Y 1 +X 1\n\0\0\0\0"[..], "orientation"),
        (&b"#?RADIANCE\n\n-Y 99999999 +X 1\n"[..], "size"),
        (&rle[..rle.len() - 3], "ends early"),
        (&b"#?RADIANCE\nFORMAT=32-bit_rle_xyze\n\n-Y 1 +X 1\n\0\0\0\0"[..], "format"),
    ] {
        let e = decode(bytes, "bad.hdr", &mut |_, _| Ok(())).unwrap_err().to_string();
        assert!(e.starts_with("bad.hdr: ") && e.contains(needle), "{e}");
    }
    // A header of 32768 x 32768 texels (4 GiB decoded) over a few bytes is
    // refused before the texels are allocated, and the size check sees a
    // header that its data could fill before anything is decoded.
    let huge = b"#?RADIANCE\n\n-Y 32768 +X 32768\n\x02\x02\x80\x00";
    let e = decode(huge, "huge.hdr", &mut |_, _| panic!("checked")).unwrap_err().to_string();
    assert!(e.contains("ends early"), "{e}");
    let mut seen = None;
    let e = decode(&rle, "rle.hdr", &mut |w, h| {
        seen = Some((w, h));
        anyhow::bail!("over the budget")
    });
    assert_eq!((seen, e.unwrap_err().to_string()), (Some((8, 1)), "over the budget".to_string()));
}

/// A 6 x 6 Lambertian square facing +y, seen from 3 above with a 60
/// degree field of view, under `env`.
fn plane(env: Environment) -> Scene {
    let s = 3.0;
    Scene {
        triangles: quad(Vec3::new(-s, 0.0, s), Vec3::new(s, 0.0, s), Vec3::new(s, 0.0, -s), Vec3::new(-s, 0.0, -s), 0)
            .to_vec(),
        materials: vec![Material::diffuse("plane", Vec3::splat(0.5))],
        camera: camera(Vec3::new(0.0, 3.0, 0.0), Vec3::new(0.0, 0.0, -1e-3), 60.0),
        lights: vec![],
        environment: Some(env),
        textures: vec![],
        uvs: vec![],
        tangents: vec![],
        warnings: vec![],
    }
}

/// A sky: bluish above the horizon, brightening towards it, dark brown
/// below, and a small sun of 2 x 2 texels, 64 x 32 texels.
fn sky() -> Image {
    let (w, h) = (64u32, 32u32);
    let mut img = Image::new(w, h);
    for y in 0..h {
        for x in 0..w {
            let v = (y as f32 + 0.5) / h as f32;
            let mut c = if v < 0.5 { [0.3 + v, 0.5 + 0.5 * v, 1.0] } else { [0.25, 0.2, 0.15] };
            if (40..42).contains(&x) && (6..8).contains(&y) {
                c = [400.0, 350.0, 300.0];
            }
            img.pixels[(y * w + x) as usize] = c;
        }
    }
    img
}

/// The plane's exact radiance: albedo / pi times the irradiance from the
/// texels above the horizon.
fn plane_radiance(env: &Environment) -> [f64; 3] {
    let img = &env.image;
    let (w, h) = (img.width as usize, img.height as usize);
    let mut e = [0.0f64; 3];
    for y in 0..h / 2 {
        let (t0, t1) = (PI * y as f64 / h as f64, PI * (y + 1) as f64 / h as f64);
        let weight = PI / w as f64 * (t1.sin().powi(2) - t0.sin().powi(2));
        for x in 0..w {
            let p = img.pixels[y * w + x];
            (0..3).for_each(|c| e[c] += p[c] as f64 * weight * env.strength as f64);
        }
    }
    e.map(|v| v * 0.5 / PI)
}

#[test]
fn a_plane_under_an_environment_renders_its_exact_irradiance() {
    for (what, env) in [
        (
            "uniform",
            Environment {
                image: Image { width: 4, height: 2, pixels: vec![[0.75; 3]; 8] },
                rotation: 0.0,
                strength: 1.0,
            },
        ),
        ("sky with a sun", Environment { image: sky(), rotation: 0.0, strength: 1.0 }),
        ("the sky turned and halved", Environment { image: sky(), rotation: 1.0, strength: 0.5 }),
    ] {
        let expect = plane_radiance(&env);
        let scene = plane(env);
        // Noise only: at 4096 spp all three came within 0.1% of exact (a
        // development run, not committed).
        let s = settings(16, 512, 2);
        let (img, stats) = render(&scene, &s);
        assert_vertex_pipe_is_path(&scene, &s, &img, &stats, what);
        let (pipe, _) = render_pipe(&scene, &s, &PipeSettings::default());
        for (method, img) in [("path", &img), ("pipe", &pipe)] {
            let m = img.mean();
            eprintln!("{what}, {method}: {m:?} vs exact {expect:?}");
            for c in 0..3 {
                let rel = (m[c] - expect[c]).abs() / expect[c];
                assert!(rel < 5e-3, "{what}, {method}, channel {c}: {} vs exact {} ({rel:.2e})", m[c], expect[c]);
            }
        }
    }
}

#[test]
fn camera_rays_see_the_texel_the_mapping_names() {
    // 63 x 31 texels, each its own colour: the view along +z falls in the
    // middle of texel (31, 15) (u = 1/2); turned by +90 degrees (-z towards
    // -x) the view sees what was at u = 0.75, texel 47.
    let (w, h) = (63u32, 31u32);
    let mut image = Image::new(w, h);
    for y in 0..h {
        for x in 0..w {
            image.pixels[(y * w + x) as usize] = [x as f32 / 64.0, y as f32 / 32.0, 1.0];
        }
    }
    // A speck far behind the camera: the scene needs a triangle.
    let speck = quad(
        Vec3::new(0.0, 0.0, -100.0),
        Vec3::new(0.1, 0.0, -100.0),
        Vec3::new(0.1, 0.1, -100.0),
        Vec3::new(0.0, 0.1, -100.0),
        0,
    );
    for (rotation, texel) in [(0.0f32, (31u32, 15u32)), (90f32.to_radians(), (47, 15)), (-90f32.to_radians(), (15, 15))]
    {
        let scene = Scene {
            triangles: speck.to_vec(),
            materials: vec![Material::diffuse("speck", Vec3::ZERO)],
            camera: camera(Vec3::ZERO, Vec3::Z, 1.0),
            lights: vec![],
            environment: Some(Environment { image: image.clone(), rotation, strength: 1.0 }),
            textures: vec![],
            uvs: vec![],
            tangents: vec![],
            warnings: vec![],
        };
        let (img, _) = render(&scene, &settings(4, 4, 1));
        let expect = image.at(texel.0, texel.1);
        assert!(
            img.pixels.iter().all(|p| *p == expect),
            "rotation {rotation}: {:?}, expected texel {texel:?} = {expect:?}",
            img.pixels[0]
        );
    }
}

#[test]
fn bad_environments_and_flags_are_one_line_errors() {
    let dir = std::env::temp_dir().join(format!("pipecast-env-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = dir.join("notes.hdr");
    std::fs::write(&text, "not an image\n").unwrap();
    let png = dir.join("sky.png");
    std::fs::write(&png, b"\x89PNG").unwrap();
    let good = dir.join("sky.hdr");
    std::fs::write(&good, encode_flat(&sky())).unwrap();
    let out = dir.join("out.exr");
    let missing = dir.join("missing.hdr");
    let cases: Vec<(Vec<String>, String)> = vec![
        (vec!["--env".into(), missing.display().to_string()], format!("{}: cannot read", missing.display())),
        (vec!["--env".into(), text.display().to_string()], "not a Radiance HDR file".into()),
        (vec!["--env".into(), png.display().to_string()], "an environment is an equirectangular .exr or .hdr".into()),
        (vec!["--env-rotate".into(), "30".into()], "--env-rotate applies to an environment".into()),
        (vec!["--env".into(), good.display().to_string(), "--background".into(), "1,1,1".into()], "give one".into()),
        (
            vec!["--env".into(), good.display().to_string(), "--env-strength".into(), "-1".into()],
            "--env-strength -1".into(),
        ),
    ];
    for (args, needle) in cases {
        let o = Command::new(env!("CARGO_BIN_EXE_pipecast"))
            .args(["render", "--width", "8", "--spp", "2", "-q", "-o"])
            .arg(&out)
            .args(&args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(&needle), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: one line: {err}");
        assert!(!out.exists(), "{args:?} left an output file");
    }
    // And the good file renders, its name in the EXR.
    let o = Command::new(env!("CARGO_BIN_EXE_pipecast"))
        .args(["render", "--width", "8", "--spp", "2", "-q", "--env"])
        .arg(&good)
        .args(["--env-rotate", "-45", "--no-png", "-o"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_4096_by_2048_environment_fits_one_binding() {
    // 16 bytes a texel: exactly lavapipe's 128 MiB maxStorageBufferRange.
    let image = Image { width: 4096, height: 2048, pixels: vec![[0.5; 3]; 4096 * 2048] };
    let scene = plane(Environment { image, rotation: 0.0, strength: 1.0 });
    let (img, _) = render(&scene, &settings(4, 2, 2));
    let m = img.mean();
    assert!((m[0] - 0.25).abs() < 0.05, "a uniform 0.5 sky on albedo 0.5: {m:?}");
}
