//! Meshes generated at load time, so that a scene file can ask for a large
//! mesh without carrying it: the benchmark suite's 819,200-triangle stand-in
//! for the thesis's Stanford dragon (scenes/suite/09-dense-mesh.gltf). A
//! glTF scene asks for one in its `extras`:
//!
//! ```json
//! "extras": {"pipecast_procedural": [{"mesh": "torus-knot", "triangles": 819200,
//!            "material": 6, "center": [0, -0.3, 0], "radius": 0.55}]}
//! ```

use anyhow::{bail, Result};
use glam::DVec3;
use std::f64::consts::TAU;

/// Most triangles one procedural mesh may have.
pub const MAX_TRIANGLES: u64 = 1 << 24;

/// Sides of the knot's tube.
const SIDES: usize = 200;

/// Rings of the knot's tube for about `triangles` triangles.
fn rings(triangles: u64) -> u64 {
    (triangles / (2 * SIDES as u64)).max(3)
}

/// The triangles `torus_knot` makes when asked for `triangles`.
pub fn torus_knot_triangles(triangles: u64) -> u64 {
    rings(triangles) * 2 * SIDES as u64
}

/// A (2, 3) torus knot tube with a ripple of bumps along and around it (the
/// "scales" that make a dragon's surface busy), `radius` its outer size, of
/// about `triangles` triangles (rounded to whole rings of 200 sides).
/// Returns vertex positions and smooth unit normals of each triangle.
pub fn torus_knot(center: DVec3, radius: f64, triangles: u64) -> Result<Vec<([DVec3; 3], [DVec3; 3])>> {
    if triangles == 0 || triangles > MAX_TRIANGLES {
        bail!("a procedural mesh has 1 to {MAX_TRIANGLES} triangles, not {triangles}");
    }
    if !(radius.is_finite() && radius > 0.0 && center.is_finite()) {
        bail!("a procedural mesh needs a finite positive radius and a finite centre");
    }
    let rings = rings(triangles) as usize;
    // The knot's centre line on a torus of major radius 2 and minor radius 1
    // (outer size 3 before the tube), scaled to `radius`.
    let curve = |t: f64| {
        let r = 2.0 + (3.0 * t).cos();
        DVec3::new(r * (2.0 * t).cos(), (3.0 * t).sin(), r * (2.0 * t).sin())
    };
    let scale = radius / 3.4;
    let tube = 0.32;
    let point = |i: usize, j: usize| {
        let t = TAU * i as f64 / rings as f64;
        let a = TAU * j as f64 / SIDES as f64;
        let c = curve(t);
        let tangent = (curve(t + 1e-4) - curve(t - 1e-4)).normalize();
        let core = DVec3::new((2.0 * t).cos(), 0.0, (2.0 * t).sin()) * 2.0;
        let n1 = tangent.cross(c - core).normalize();
        let n2 = tangent.cross(n1);
        let bump = 1.0 + 0.12 * (60.0 * t).sin() * (9.0 * a).sin();
        center + (c + (n1 * a.cos() + n2 * a.sin()) * tube * bump) * scale
    };
    let mut grid = Vec::with_capacity(rings * SIDES);
    for i in 0..rings {
        for j in 0..SIDES {
            grid.push(point(i, j));
        }
    }
    let at = |i: usize, j: usize| grid[(i % rings) * SIDES + j % SIDES];
    let normal = |i: usize, j: usize| {
        let du = at(i + 1, j) - at(i + rings - 1, j);
        let dv = at(i, j + 1) - at(i, j + SIDES - 1);
        du.cross(dv).normalize_or_zero()
    };
    let mut out = Vec::with_capacity(rings * SIDES * 2);
    for i in 0..rings {
        for j in 0..SIDES {
            let q = [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)];
            for tri in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
                out.push((tri.map(|(a, b)| at(a, b)), tri.map(|(a, b)| normal(a, b))));
            }
        }
    }
    Ok(out)
}
