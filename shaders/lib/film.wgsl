// The film entry every tracing kernel writes per (pixel, sample): the
// radiance (f32 bits) and, in w, the rays traced (low 24 bits) with flags
// (src/render/film.rs reads them).

const RAYS_MASK: u32 = 0x00ffffffu;
const FLAG_NONFINITE: u32 = 0x40000000u;
const FLAG_LOOP_LIMIT: u32 = 0x80000000u;

// False for NaN and infinities, which are counted and dropped where they arise.
fn finite(v: vec3<f32>) -> bool {
    return all(abs(v) <= vec3<f32>(3.0e38));
}
