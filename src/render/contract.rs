//! What the renderers and their kernels share, defined once: the parameter
//! blocks, the scene's GPU records and the constants both sides read. Each
//! struct's WGSL declaration and each constant is generated from here and
//! prepended to every kernel (`kernels.rs`); `tests/shaders.rs` checks the
//! layouts against naga's.

use crate::gpu_constants;
use crate::gpu_structs;

gpu_structs! {
    structs;
    /// Immediate block of the tracing kernels (`params` in lib/shading.wgsl).
    #[repr(C, align(16))]
    pub struct Params {
        pub cam_origin: [f32; 4],
        /// Scaled so that a pixel's film position (sx, sy) in [-1, 1] maps
        /// to the direction forward + sx * right + sy * up.
        pub cam_right: [f32; 4],
        pub cam_up: [f32; 4],
        pub cam_forward: [f32; 4],
        pub background: [f32; 4],
        pub width: u32,
        pub height: u32,
        /// This dispatch covers pixels [pixel_offset, pixel_offset + pixel_count)
        /// of the render's window (its crop, or the whole image) and samples
        /// [sample_start, sample_start + sample_count).
        pub pixel_offset: u32,
        pub pixel_count: u32,
        pub sample_start: u32,
        pub sample_count: u32,
        pub seed: u32,
        pub max_depth: u32,
        pub emitter_count: u32,
        /// First segment at which Russian roulette may end a path; 0 = never.
        pub rr_depth: u32,
        /// The window's top left pixel (y0 * width + x0) and its width:
        /// window pixel i is image pixel window_origin + (i / window_width)
        /// * width + i % window_width (lib/walk.wgsl's `task`).
        pub window_origin: u32,
        pub window_width: u32,
    }

    /// A material as the kernels read it (`materials` in lib/scene.wgsl).
    #[repr(C, align(16))]
    pub struct Material {
        /// rgb: baseColorFactor; w: GGX alpha (0: smooth).
        pub base_color: [f32; 4],
        /// rgb: emitted radiance; w: 1 when emitting from both faces.
        pub emission: [f32; 4],
        /// x: metal weight, y: glass weight, z: IOR, w: the specular
        /// layer's weight over the rest (the dielectric; 0: pure Lambert).
        pub lobes: [f32; 4],
        /// rgb: the specular layer's colour (`KHR_materials_specular`'s
        /// specularColorFactor, scaling F0).
        pub specular: [f32; 4],
    }

    /// One entry of the emitter table (`emitters` in lib/scene.wgsl).
    #[repr(C)]
    pub struct Emitter {
        /// An emissive triangle's GPU index, or `LIGHT_EMITTER` | a light's.
        pub tri: u32,
        /// Inclusive cumulative selection probability.
        pub cdf: f32,
    }

    /// A material's textures as the kernels read them (`material_textures`
    /// in lib/scene.wgsl), one per material: for the base colour, the
    /// metallic-roughness, the emissive and the normal texture, two entries
    /// each: (texture index bits, NO_TEXTURE for none; TEXCOORD set bits;
    /// t0, t1) and (t2, t3, t4, t5), the uv transform `TextureRef::transform`.
    #[repr(C, align(16))]
    pub struct MaterialTextures {
        pub base_color: [[f32; 4]; 2],
        pub metallic_roughness: [[f32; 4]; 2],
        pub emissive: [[f32; 4]; 2],
        pub normal: [[f32; 4]; 2],
        /// `KHR_materials_specular`'s specularTexture (its alpha scales the
        /// layer's weight) and specularColorTexture (sRGB, scaling its colour).
        pub specular: [[f32; 4]; 2],
        pub specular_color: [[f32; 4]; 2],
        /// metallicFactor, roughnessFactor, the transmission factor, the
        /// normal map's scale.
        pub factors: [f32; 4],
        /// The alpha mode (ALPHA_* bits), the MASK cutoff and the base
        /// colour factor's alpha.
        pub alpha: [f32; 4],
    }

    /// A punctual light as the kernels read it (`lights` in lib/scene.wgsl).
    #[repr(C, align(16))]
    pub struct Light {
        /// xyz: position (point and spot lights); w: its `LIGHT_*` kind (bits).
        pub position: [f32; 4],
        /// xyz: the unit direction it shines along; w: its selection probability.
        pub direction: [f32; 4],
        /// rgb: radiant intensity (point, spot) or irradiance (directional).
        pub intensity: [f32; 4],
        /// x, y: a spot's falloff scale and offset, glTF's smooth cone:
        /// clamp(cos(angle) scale + offset, 0, 1)^2.
        pub cone: [f32; 4],
    }

    /// A query of bsdf_probe.wgsl: a material (`Material`'s fields), the
    /// direction towards the viewer and a direction to evaluate, in a frame
    /// whose normal is +z.
    #[repr(C, align(16))]
    pub struct BsdfQuery {
        pub base_color: [f32; 4],
        pub emission: [f32; 4],
        pub lobes: [f32; 4],
        pub specular: [f32; 4],
        /// xyz: towards the viewer; w: the random stream (bits).
        pub v: [f32; 4],
        /// xyz: the direction to evaluate; w: the lobe to evaluate (bits).
        pub l: [f32; 4],
    }

    /// A closest-hit query of bvh_probe.wgsl.
    #[repr(C, align(16))]
    pub struct RayQuery {
        pub org: [f32; 4],
        /// xyz: direction; w: t_max.
        pub dir: [f32; 4],
    }

    /// Pipe casting's graph parameters (`graph` in pipe_trace.wgsl).
    #[repr(C, align(16))]
    pub struct GraphParams {
        /// The joint grid: cell = floor((p - grid_lo) * grid_scale), grid_n per axis.
        pub grid_lo: [f32; 4],
        pub grid_scale: f32,
        pub grid_n: u32,
        /// 6 (dominant axis and sign of the normal) or 1 (position only).
        pub normal_buckets: u32,
        /// 1: every vertex is a joint of its own (keys from its path and index).
        pub per_vertex: u32,
        pub table_mask: u32,
        pub max_probe: u32,
        /// Record slots per path: light depth - 1 (at least 1).
        pub vertex_slots: u32,
        /// The sort key of an unused record slot (the table's size: above every slot).
        pub invalid_key: u32,
        /// 1: each vertex's position is offset by up to half a cell per axis
        /// before it is quantised (jittered cells).
        pub jitter: u32,
        pub seed: u32,
        /// Camera samples per path (the resolve traces camera_samples - 1 more).
        pub camera_samples: u32,
        /// Samples per pixel of the render (the first extra camera sample's index).
        pub spp: u32,
        /// 1: the final gather (pixels read joints from their second diffuse vertex on).
        pub gather: u32,
        /// The adaptive grid (0 for the uniform one): a vertex's footprint
        /// per unit of distance from the camera, as a share of the cube's
        /// side; the factor it grows by per diffuse vertex along the path;
        /// and the footprint at the scene's centre, whose power-of-two
        /// multiples are the cell sides (lib/joints.wgsl).
        pub footprint: f32,
        pub growth: f32,
        pub reference_footprint: f32,
        /// Short segments (0: off): an edge whose next vertex lies within
        /// this many cell sides of its own vertex takes its value from the
        /// path itself, not from the destination joint (pipe_sweep.wgsl).
        pub short_segments: f32,
        /// 1: the even- and the odd-numbered samples build separate joints
        /// (KEY_HALF in their keys), two independent halves whose
        /// difference estimates the image's variance (render/estimate.rs).
        pub halves: u32,
        /// 1: the resolve traces each path's own camera sample again
        /// instead of reading its pixel record (a graph's kept segments,
        /// which keep no pixel records: src/render/pipe/graph.rs).
        pub own_retraced: u32,
        pub pad: u32,
    }

    /// Immediate block of radix_sort.wgsl.
    #[repr(C)]
    pub struct SortParams {
        /// Records to sort.
        pub count: u32,
        /// Bit offset of this round's digit.
        pub shift: u32,
        pub chunks: u32,
        /// 1 on the first round: the values are the record indices themselves.
        pub first: u32,
        /// Histogram entries (RADIX_DIGITS * chunks) and scan blocks.
        pub hist_len: u32,
        pub blocks: u32,
        /// Keys at or above this (unused record slots) belong to no joint.
        pub invalid_key: u32,
    }

    /// Immediate block of pipe_sweep.wgsl.
    #[repr(C)]
    pub struct SweepParams {
        /// Invocations: record chunks (terms), runs (fold) or table slots
        /// (finish).
        pub count: u32,
        /// fold: this window covers blocks [window_start, window_start +
        /// window_len) of each run.
        pub window_start: u32,
        pub window_len: u32,
        /// The level being computed.
        pub level: u32,
        /// 1: one joint per vertex (a joint whose records all lead to joints
        /// without an estimate still has one).
        pub per_vertex: u32,
        /// Records in this batch that belong to a joint (they sort first).
        pub records: u32,
    }

    /// Immediate block of accumulate.wgsl: it adds columns [first_column,
    /// first_column + pixel_count) of rows [first_row, first_row +
    /// row_count) of a film of `row_length` entries a row (samples
    /// first_sample, first_sample + 1, ...) to sums[sums_offset ..
    /// sums_offset + pixel_count).
    #[repr(C)]
    pub struct AccumulateParams {
        pub sums_offset: u32,
        pub pixel_count: u32,
        pub row_length: u32,
        pub first_column: u32,
        pub first_row: u32,
        pub row_count: u32,
        pub first_sample: u32,
    }

    /// A pixel's film sums on the device (`sums` in accumulate.wgsl): each
    /// channel's sum of every sample in fixed point (`film::Fixed`, an i128
    /// as four u32 words, least significant first), the odd-numbered
    /// samples' sums in f32 (w unused), and its counts: rays (low and high
    /// words), non-finite samples dropped, samples near the loop limit.
    #[repr(C, align(16))]
    pub struct FilmSums {
        pub red: [u32; 4],
        pub green: [u32; 4],
        pub blue: [u32; 4],
        pub odd: [f32; 4],
        pub counts: [u32; 4],
    }

    /// Immediate block of pipe_hash.wgsl.
    #[repr(C)]
    pub struct HashParams {
        pub count: u32,
        pub mask: u32,
        pub max_probe: u32,
    }

    /// Pipe casting's record of a diffuse vertex x_k, k >= 1
    /// (`vertex_records` in pipe_trace.wgsl; docs/pipe-casting.md's names).
    #[repr(C, align(16))]
    pub struct VertexRecord {
        /// D_k: what x_k collects per unit albedo.
        pub d: [f32; 3],
        /// j(x_k), the joint the record belongs to (NO_JOINT: none, the
        /// path's open vertex at its end).
        pub joint: u32,
        /// T_k = S_k a_(k+1), the edge's throughput (0 without an edge).
        pub t: [f32; 3],
        /// SHORT_EDGE and SHORT_TARGET.
        pub flags: u32,
    }

    /// Pipe casting's record of a path's camera sample (`pixel_records` in
    /// pipe_trace.wgsl).
    #[repr(C, align(16))]
    pub struct PixelRecord {
        /// E_0: what the camera's chain reaches before a diffuse vertex.
        pub e0: [f32; 3],
        /// j(x_1), the joint the pixel reads (NO_JOINT: none).
        pub joint: u32,
        /// T_0 = S_0 a_1.
        pub t0: [f32; 3],
        /// Rays traced (RAYS_MASK) and the FLAG_* bits.
        pub flags: u32,
    }

    /// The head of the environment's sampling table (`env` in
    /// lib/scene.wgsl), before its CDFs: each row's inclusive CDF, then
    /// the rows'.
    #[repr(C)]
    pub struct EnvironmentHeader {
        pub width: u32,
        pub height: u32,
        /// Radians about +y (`--env-rotate`).
        pub rotation: f32,
        /// The environment's selection probability in the emitter table.
        pub select: f32,
    }
}

gpu_constants! {
    constants;
    /// Invocations per workgroup of every kernel.
    pub const WORKGROUP_SIZE: u32 = 64;

    /// llvmpipe ends every loop of an invocation, silently, after this many
    /// back-edges in all (docs/lavapipe.md). The tracing kernels flag an
    /// invocation that passes LOOP_GUARD of them (the host then fails the
    /// render); a sweep's fold adds at most FOLD_WINDOW blocks of a run per
    /// dispatch, so its loop stays far below the limit.
    pub const LOOP_LIMIT: u32 = 65535;
    pub const LOOP_GUARD: u32 = 60000;
    pub const FOLD_WINDOW: u32 = 8192;

    /// A film entry's `w` word: rays traced (low 24 bits) and flags.
    pub const RAYS_MASK: u32 = 0x00ff_ffff;
    /// In a pixel record's flags: x_1 has a record of its own (for --gather).
    pub const FLAG_FIRST_RECORD: u32 = 0x2000_0000;
    pub const FLAG_NONFINITE: u32 = 0x4000_0000;
    pub const FLAG_LOOP_LIMIT: u32 = 0x8000_0000;

    /// The BSDF lobes of lib/shading.wgsl (`choose_lobe`): the Lambertian
    /// base, a smooth metal (a perfect mirror), smooth glass, a rough metal
    /// (GGX), the dielectric's specular layer, smooth or rough (GGX), and
    /// rough glass (GGX reflection and transmission, Walter et al. 2007).
    pub const LOBE_DIFFUSE: u32 = 0;
    pub const LOBE_MIRROR: u32 = 1;
    pub const LOBE_GLASS: u32 = 2;
    pub const LOBE_METAL: u32 = 3;
    pub const LOBE_LAYER_MIRROR: u32 = 4;
    pub const LOBE_LAYER: u32 = 5;
    pub const LOBE_ROUGH_GLASS: u32 = 6;

    /// Punctual light kinds (`Light::position` w), and the flag of an
    /// emitter-table entry that is a light.
    pub const LIGHT_POINT: u32 = 0;
    pub const LIGHT_SPOT: u32 = 1;
    pub const LIGHT_DIRECTIONAL: u32 = 2;
    pub const LIGHT_EMITTER: u32 = 0x8000_0000;
    /// A texture slot without a texture (`MaterialTextures`).
    pub const NO_TEXTURE: u32 = u32::MAX;
    /// `tex_info` w: each axis's wrap mode (2 bits: TEX_WRAP_*, s then t),
    /// and TEX_NEAREST for nearest-texel magnification.
    pub const TEX_WRAP_REPEAT: u32 = 0;
    pub const TEX_WRAP_CLAMP: u32 = 1;
    pub const TEX_WRAP_MIRROR: u32 = 2;
    pub const TEX_NEAREST: u32 = 16;
    /// A triangle's flag (`tri_verts`' first w, bits): its material may
    /// let rays through (alpha MASK or BLEND).
    pub const TRI_ALPHA: u32 = 1;
    /// `MaterialTextures::alpha` x: glTF's alphaMode.
    pub const ALPHA_OPAQUE: u32 = 0;
    pub const ALPHA_MASK: u32 = 1;
    pub const ALPHA_BLEND: u32 = 2;
    /// Smallest GGX alpha of a rough lobe, as in Mitsuba: below it the
    /// distribution's peak (1 / (pi alpha^2)) nears single precision's range.
    pub const ALPHA_MIN: f32 = 1e-4;

    /// The emitter-table entry of the environment.
    pub const ENV_EMITTER: u32 = 0x4000_0000;

    /// In bsdf_probe's lobe word: the bounce continues the path.
    pub const BOUNCE_OK: u32 = 0x8000_0000;

    /// A closest hit that found nothing (bvh_probe's triangle word).
    pub const NO_HIT: u32 = u32::MAX;
    /// A record's destination, or a path's first joint, when there is none.
    pub const NO_JOINT: u32 = u32::MAX;
    /// A slot index that is no slot: a key that found none, or key 0.
    pub const NO_SLOT: u32 = u32::MAX;
    /// The word of an empty table slot.
    pub const EMPTY_KEY: u32 = 0;
    /// Set in both stored words of a joint key (lib/hash.wgsl), which
    /// therefore carry 31 bits each.
    pub const KEY_TAG: u32 = 0x8000_0000;
    /// A key's kind, in the high word from this bit: uniform-grid cells,
    /// adaptive-grid cells, or one joint per vertex.
    pub const KEY_KIND_SHIFT: u32 = 28;
    pub const KEY_KIND_UNIFORM: u32 = 0;
    pub const KEY_KIND_ADAPTIVE: u32 = 1;
    pub const KEY_KIND_VERTEX: u32 = 2;
    /// In a cell key's high word: the key belongs to the odd-numbered
    /// samples' joints (`GraphParams::halves`).
    pub const KEY_HALF: u32 = 1 << 16;
    /// Most cells per axis of a grid (12 bits of each key word per coordinate).
    pub const MAX_GRID: u32 = 4096;

    /// Indices of pipe casting's status counters (integer atomics).
    pub const STATUS_TABLE_FULL: u32 = 0;
    pub const STATUS_LONGEST_PROBE: u32 = 1;
    pub const STATUS_LONGEST_RUN: u32 = 2;
    pub const STATUS_JOINTS: u32 = 3;
    pub const STATUS_RECORDS: u32 = 4;
    pub const STATUS_EDGES: u32 = 5;
    pub const STATUS_NONFINITE_JOINTS: u32 = 6;
    pub const STATUS_SHORT_EDGES: u32 = 7;
    /// The joints a batch has records of (its runs, `list_runs`).
    pub const STATUS_RUNS: u32 = 8;
    pub const STATUS_WORDS: u32 = 9;

    /// Records per chunk of the radix sort's count and scatter.
    pub const SORT_CHUNK: u32 = 1024;
    /// Bits per round of the radix sort, and digits.
    pub const RADIX_BITS: u32 = 8;
    pub const RADIX_DIGITS: u32 = 256;
    /// Histogram entries per scan block.
    pub const SCAN_BLOCK: u32 = 256;

    /// Records per block of a joint's run in the sweeps.
    pub const SWEEP_BLOCK: u32 = 32;
    /// In a sorted edge's destination word: the last record of a block.
    pub const BLOCK_END: u32 = 0x8000_0000;
    /// In a vertex record's edge word and a sorted edge's destination
    /// word: the edge is short (its value comes from the path's next
    /// record, the record right after it); and the record is the next
    /// record of a short edge (its own value is kept per level).
    pub const SHORT_EDGE: u32 = 0x4000_0000;
    pub const SHORT_TARGET: u32 = 0x2000_0000;
    /// A sorted edge's destination (joint slot + 1, 0 for none) below the flags.
    pub const DEST_MASK: u32 = 0x1fff_ffff;
}

const _: () = assert!(FOLD_WINDOW < LOOP_GUARD && LOOP_GUARD < LOOP_LIMIT);
