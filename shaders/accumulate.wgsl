// The film's sums, kept on the device: adds a dispatch's film (one entry per
// (pixel, sample), in rows of pixels, one row a sample, as the tracing
// kernels write it) to each pixel's sums, exactly as
// src/render/film.rs defines them: every sample's radiance as a fixed-point
// number in units of 2^-64 (`fixed`, film.rs's `fixed` bit for bit), added
// with saturation in 128-bit two's complement (four u32 words, least
// significant first); the odd-numbered samples' radiance in f32, in sample
// order; and the pixel's rays (64 bits), dropped samples and samples that
// came near the loop limit. One invocation a pixel loops over the rows in
// sample order, so a pixel's sums are the same whatever the dispatches and
// batches that made them (integer sums in any order, the odd half in the
// one order). No atomics, no barriers (on llvmpipe a workgroup's counts
// summed in shared memory doubled the kernel's time at 1024x1024), but one
// word that any sample near the loop limit raises, for the host to stop
// the render at once.

@group(0) @binding(0) var<storage, read> film: array<vec4<u32>>;
@group(0) @binding(1) var<storage, read_write> sums: array<FilmSums>;
// Raised (above 0) by a pixel with a sample near the loop limit.
@group(0) @binding(2) var<storage, read_write> near_loop_limit: atomic<u32>;
var<immediate> acc: AccumulateParams;

const I128_MAX = vec4<u32>(0xffffffffu, 0xffffffffu, 0xffffffffu, 0x7fffffffu);
const I128_MIN = vec4<u32>(0u, 0u, 0u, 0x80000000u);

fn carry(sum: u32, addend: u32) -> u32 {
    return select(0u, 1u, sum < addend);
}

// a + b modulo 2^128.
fn add128(a: vec4<u32>, b: vec4<u32>) -> vec4<u32> {
    let x = a.x + b.x;
    let y0 = a.y + b.y;
    let y = y0 + carry(x, b.x);
    let z0 = a.z + b.z;
    let z = z0 + (carry(y0, b.y) | carry(y, y0));
    let w = a.w + b.w + (carry(z0, b.z) | carry(z, z0));
    return vec4<u32>(x, y, z, w);
}

// i128::saturating_add.
fn saturating_add(a: vec4<u32>, b: vec4<u32>) -> vec4<u32> {
    let s = add128(a, b);
    let sign = a.w >> 31u;
    if sign == (b.w >> 31u) && (s.w >> 31u) != sign {
        return select(I128_MAX, I128_MIN, sign == 1u);
    }
    return s;
}

// A sample's value in units of 2^-64: every bit at or above 2^-64 kept,
// those below dropped; infinities, NaNs and magnitudes from 2^62 up held
// at i128::MAX >> 1 (film.rs's `fixed`).
fn fixed(bits: u32) -> vec4<u32> {
    let exponent = (bits >> 23u) & 0xffu;
    let mantissa = (bits & 0x7fffffu) | select(0u, 0x800000u, exponent > 0u);
    // v = mantissa * 2^(max(exponent, 1) - 150), so in units of 2^-64:
    let shift = i32(max(exponent, 1u)) - 86;
    var m = vec4<u32>(0u);
    if exponent == 0xffu || shift > 102 {
        m = vec4<u32>(0xffffffffu, 0xffffffffu, 0xffffffffu, 0x3fffffffu);
    } else if shift >= 0 {
        // The mantissa's 24 bits span words `word` and `word + 1`.
        let word = vec4<u32>(u32(shift) / 32u);
        let bit = u32(shift) % 32u;
        let low = mantissa << bit;
        let high = select(0u, mantissa >> (32u - bit), bit > 0u);
        let at = vec4<u32>(0u, 1u, 2u, 3u);
        m = select(vec4<u32>(0u), vec4<u32>(low), at == word) | select(vec4<u32>(0u), vec4<u32>(high), at == word + 1u);
    } else if shift > -32 {
        m.x = mantissa >> u32(-shift);
    }
    if (bits >> 31u) == 1u {
        m = add128(~m, vec4<u32>(1u, 0u, 0u, 0u));
    }
    return m;
}

@compute @workgroup_size(WORKGROUP_SIZE)
fn add(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = invocation(gid, groups);
    if i >= acc.pixel_count {
        return;
    }
    var s = sums[acc.sums_offset + i];
    var near_limit = 0u;
    for (var row = 0u; row < acc.row_count; row++) {
        let e = film[(acc.first_row + row) * acc.row_length + acc.first_column + i];
        s.red = saturating_add(s.red, fixed(e.x));
        s.green = saturating_add(s.green, fixed(e.y));
        s.blue = saturating_add(s.blue, fixed(e.z));
        if ((acc.first_sample + row) & 1u) == 1u {
            s.odd += vec4<f32>(bitcast<vec3<f32>>(e.xyz), 0.0);
        }
        let r = e.w & RAYS_MASK;
        s.counts.x += r;
        s.counts.y += carry(s.counts.x, r);
        s.counts.z += select(0u, 1u, (e.w & FLAG_NONFINITE) != 0u);
        near_limit += select(0u, 1u, (e.w & FLAG_LOOP_LIMIT) != 0u);
    }
    s.counts.w += near_limit;
    sums[acc.sums_offset + i] = s;
    if near_limit > 0u {
        atomicAdd(&near_loop_limit, 1u);
    }
}
