// The environment (`--env`): an equirectangular image of the radiance
// arriving from directions the scene leaves open, importance-sampled in
// proportion to luminance x sin(theta) per texel (src/render/gpu_scene.rs
// builds the tables). Mapping (docs/materials.md; Mitsuba 3's `envmap`):
// texel coordinates (u, v) in [0, 1)^2, theta = pi v from +y,
// phi = 2 pi u - rotation, direction (sin theta sin phi, cos theta,
// -sin theta cos phi): the image's left and right edges look along -z,
// its centre along +z, its top along +y, u grows towards +x from -z, and
// a positive rotation turns it about +y by the right-hand rule (-z
// towards -x). Lookups take the nearest texel, the piecewise-constant function the
// sampling density follows exactly.
// env_table holds its size, rotation and selection probability in the
// emitter table (EnvironmentHeader), then each row's inclusive CDF, then
// the rows'.

fn env_size() -> vec2<u32> {
    return vec2<u32>(env_table.header.width, env_table.header.height);
}

fn env_rotation() -> f32 {
    return env_table.header.rotation;
}

// The environment's probability of being chosen for a next-event sample.
fn env_select() -> f32 {
    return env_table.header.select;
}

// The texel a direction falls in.
fn env_texel(d: vec3<f32>) -> vec2<u32> {
    let size = env_size();
    var u = (atan2(d.x, -d.z) + env_rotation()) * (0.5 * INV_PI);
    u -= floor(u);
    let v = acos(clamp(d.y, -1.0, 1.0)) * INV_PI;
    return min(vec2<u32>(vec2<f32>(u, v) * vec2<f32>(size)), size - 1u);
}

fn env_radiance(d: vec3<f32>) -> vec3<f32> {
    let t = env_texel(d);
    return env_texels[t.y * env_size().x + t.x].xyz;
}

// The probability of texel t: its row's share times its share of the row.
fn env_texel_probability(t: vec2<u32>) -> f32 {
    let size = env_size();
    let rows = size.x * size.y;
    let row = env_table.cdf[rows + t.y] - select(0.0, env_table.cdf[rows + t.y - 1u], t.y > 0u);
    let i = t.y * size.x + t.x;
    return row * (env_table.cdf[i] - select(0.0, env_table.cdf[i - 1u], t.x > 0u));
}

// The solid-angle density of env_sample's directions at d: a texel's
// probability spread uniformly over its (u, v) area, 1 / (w h), which
// covers 2 pi^2 sin(theta) of solid angle per unit (u, v) area.
fn env_pdf(d: vec3<f32>) -> f32 {
    let sin_t = sqrt(max(0.0, 1.0 - d.y * d.y));
    if sin_t <= 0.0 {
        return 0.0;
    }
    let size = env_size();
    return env_texel_probability(env_texel(d)) * f32(size.x * size.y) / (2.0 * PI * PI * sin_t);
}

// The first index in [lo, lo + n) whose CDF value exceeds u.
fn env_search(lo: u32, n: u32, u: f32) -> u32 {
    var a = lo;
    var b = lo + n - 1u;
    while a < b {
        let mid = (a + b) / 2u;
        if env_table.cdf[mid] <= u {
            a = mid + 1u;
        } else {
            b = mid;
        }
    }
    return a;
}

// A direction with density env_pdf: a row by the marginal CDF, a texel in
// it by the row's, a point uniform in the texel (from what is left of each
// random number). Returns the direction and its density.
fn env_sample(u1: f32, u2: f32) -> vec4<f32> {
    let size = env_size();
    let rows = size.x * size.y;
    let y = env_search(rows, size.y, u2) - rows;
    let y_lo = select(0.0, env_table.cdf[rows + y - 1u], y > 0u);
    let fy = clamp((u2 - y_lo) / max(env_table.cdf[rows + y] - y_lo, 1e-30), 0.0, 0.999999);
    let row = y * size.x;
    let x = env_search(row, size.x, u1) - row;
    let i = row + x;
    let x_lo = select(0.0, env_table.cdf[i - 1u], x > 0u);
    let fx = clamp((u1 - x_lo) / max(env_table.cdf[i] - x_lo, 1e-30), 0.0, 0.999999);
    let uv = (vec2<f32>(f32(x), f32(y)) + vec2<f32>(fx, fy)) / vec2<f32>(size);
    let theta = PI * uv.y;
    let phi = 2.0 * PI * uv.x - env_rotation();
    let d = vec3<f32>(sin(theta) * sin(phi), cos(theta), -sin(theta) * cos(phi));
    return vec4<f32>(d, env_pdf(d));
}
