// The film entry every tracing kernel writes per (pixel, sample): the
// radiance (f32 bits) and, in w, the rays traced (RAYS_MASK) with the FLAG_*
// flags of the prelude (src/render/film.rs reads them).

// False for NaN and infinities, which are counted and dropped where they arise.
fn finite(v: vec3<f32>) -> bool {
    return all(abs(v) <= vec3<f32>(3.0e38));
}
