// The sun's shadow of the curtain on the realtime path: a filtered transmittance shadow map in
// depth slices (appended to curtain.wgsl; see shadow.rs).
//
// The curtain is drawn twice from the sun, orthographically. First its nearest depth per texel
// (`vs_shadow`, depth only). Then every layer again, each fragment multiplying its slice's
// channel of the transmittance targets by its straight-through share (1 − c)·t_h(μ) and adding
// to the same channel of the scatter targets what its yarn sends on, c·w_y·T_y(μ); the slice is
// the fragment's depth behind the texel's nearest layer. Multiplication and addition commute,
// so no sorting is needed. The coverage c is read from the pattern's mip chain at the level of
// a map texel's footprint (the filtering). Four slices, one per channel of an RGBA8 target each.
//
// A receiver reads the texels it projects to: a curtain point multiplies the slices before its
// own (self-shadowing by its folds), the floor all of them (bilinear over four texels). The
// scattered light of every slice, attenuated by the other slices' holes, is box-filtered into a
// pyramid (`cs_scatter_base`, `cs_scatter_levels`), which the floor reads over a narrow and a
// broad disc (the yarn's directional and diffuse lobes).

struct Shadow {
    // Light space: x = dot(p, ex.xyz) + ex.w and y likewise in [−1, 1], depth z in [0, 1].
    ex: vec4<f32>,
    ey: vec4<f32>,
    ez: vec4<f32>,
    // Texels per side, depth range (m), a texel's larger side (m), 1 when there is a map.
    map: vec4<f32>,
    // The curtain's mean depth (light-space z), radius per metre of distance of the narrow and
    // the broad scatter disc, the narrow disc's share.
    scatter: vec4<f32>,
}

// Written by the shadow passes.
@group(2) @binding(0) var<uniform> SW: Shadow;
@group(2) @binding(1) var shadow_first_w: texture_depth_2d;

// Read by the frame's passes.
@group(1) @binding(0) var<uniform> SR: Shadow;
@group(1) @binding(1) var shadow_first: texture_depth_2d;
@group(1) @binding(2) var shadow_t: texture_2d<f32>;
@group(1) @binding(3) var shadow_s: texture_2d<f32>;

// Upper edges of slices 0..2 in metres behind the nearest layer; slice 3 is everything beyond.
const SLICE_EDGES = vec3<f32>(0.01, 0.04, 0.12);

fn slice_of(behind_m: f32) -> u32 {
    let past = select(vec3<u32>(0u), vec3<u32>(1u), vec3<f32>(behind_m) >= SLICE_EDGES);
    return past.x + past.y + past.z;
}

fn product(v: vec4<f32>) -> f32 {
    return v.x * v.y * v.z * v.w;
}

fn light_space(s: Shadow, p: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(dot(p, s.ex.xyz) + s.ex.w, dot(p, s.ey.xyz) + s.ey.w, dot(p, s.ez.xyz) + s.ez.w);
}

// ---------------------------------------------------------------- writing the map

// The curtain's vertices without the lobe means.
struct ShadowVIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
}

struct ShadowVOut {
    @builtin(position) clip: vec4<f32>,
    // Pattern coordinates in tiles.
    @location(0) tile_uv: vec2<f32>,
    // Per vertex, interpolated: the holes' straight-through transmittance t_h(μ) and the yarn's
    // share w_y·T_y(μ) of what it receives (0 where the window does not let the sun reach).
    @location(1) shares: vec2<f32>,
}

@vertex
fn vs_shadow(v: ShadowVIn) -> ShadowVOut {
    var out: ShadowVOut;
    out.clip = vec4<f32>(light_space(SW, v.position), 1.0);
    out.tile_uv = v.uv / P.pattern.x;
    let mu = clamp(abs(dot(unit_or(v.normal, P.sun_dir.xyz), P.sun_dir.xyz)), 0.0, 1.0);
    var scattered = 0.0;
    if sun_visible(v.position) {
        scattered = P.btdf.w * gap_row(mu).z;
    }
    out.shares = vec2<f32>(hole_transmittance(mu), scattered);
    return out;
}

struct SliceOut {
    @location(0) t: vec4<f32>,
    @location(1) s: vec4<f32>,
}

@fragment
fn fs_shadow_slices(in: ShadowVOut) -> SliceOut {
    // The pattern filtered to a map texel's footprint (its side over the pattern's texels; a
    // fixed level is cheaper than derivatives and differs only where the fabric is oblique).
    let lod = log2(max(SW.map.z * f32(textureDimensions(pattern_map).x) / P.pattern.x, 1.0));
    let coverage = textureSampleLevel(pattern_map, repeat_sampler, in.tile_uv, lod).r;
    let first = textureLoad(shadow_first_w, vec2<i32>(in.clip.xy), 0);
    let k = slice_of(max(in.clip.z - first, 0.0) * SW.map.y);
    let through = (1.0 - coverage) * in.shares.x;
    let scattered = coverage * in.shares.y;
    let at = vec4<u32>(k) == vec4<u32>(0u, 1u, 2u, 3u);
    var out: SliceOut;
    out.t = select(vec4<f32>(1.0), vec4<f32>(through), at);
    out.s = select(vec4<f32>(0.0), vec4<f32>(scattered), at);
    return out;
}

// ---------------------------------------------------------------- reading it

fn shadow_on() -> bool {
    return SHADOW && SR.map.w > 0.5;
}

// Texel coordinates (continuous, texel centres at k + 0.5) of a light-space point.
fn shadow_texel_coords(q: vec3<f32>) -> vec2<f32> {
    return vec2<f32>(q.x * 0.5 + 0.5, 0.5 - q.y * 0.5) * SR.map.x;
}

fn inside_map(texel: vec2<i32>) -> bool {
    let n = i32(SR.map.x);
    return texel.x >= 0 && texel.y >= 0 && texel.x < n && texel.y < n;
}

// The sun's straight-through share at curtain point p with normal n: the product of the slices
// before p's own, p's depth lowered by a slope-scaled bias so a layer does not shadow itself.
fn sun_through_curtain(p: vec3<f32>, n: vec3<f32>) -> f32 {
    if !shadow_on() {
        return 1.0;
    }
    let q = light_space(SR, p);
    let texel = vec2<i32>(floor(shadow_texel_coords(q)));
    if !inside_map(texel) {
        return 1.0;
    }
    let first = textureLoad(shadow_first, texel, 0);
    if first >= 1.0 {
        return 1.0;
    }
    let mu = clamp(abs(dot(n, P.sun_dir.xyz)), 0.05, 1.0);
    let bias = 0.001 + SR.map.z * min(sqrt(1.0 - mu * mu) / mu, 8.0);
    let k = slice_of(max((q.z - first) * SR.map.y - bias, 0.0));
    let before = vec4<u32>(0u, 1u, 2u, 3u) < vec4<u32>(k);
    return product(select(vec4<f32>(1.0), textureLoad(shadow_t, texel, 0), before));
}

// Every slice's product at one texel (1 off the map).
fn through_all(texel: vec2<i32>) -> f32 {
    if !inside_map(texel) {
        return 1.0;
    }
    return product(textureLoad(shadow_t, texel, 0));
}

// One texel of the map (inside it): x the sun's share straight through every slice, y the
// scattered light leaving the curtain along it per unit sun irradiance, each slice's scatter
// times the other slices' straight-through shares.
fn map_texel(texel: vec2<i32>) -> vec2<f32> {
    let t = textureLoad(shadow_t, texel, 0);
    let s = textureLoad(shadow_s, texel, 0);
    // Products of the slices before each slice, and after it.
    let before = vec4<f32>(1.0, t.x, t.x * t.y, t.x * t.y * t.z);
    let after = vec4<f32>(t.y * t.z * t.w, t.z * t.w, t.w, 1.0);
    return vec2<f32>(before.w * t.w, dot(s, before * after));
}

// ---------------------------------------------------------------- the map, prefiltered

// The map box-filtered into a pyramid of two channels: x the sun's share straight through every
// slice, y the scattered light (`map_texel`). Level 0 has PYRAMID_SIDE²
// cells, each the mean of up to 4×4 texels spread evenly over its footprint (every texel for
// maps up to 512²), each further level half the side, the mean of four cells below, down to
// one cell, the map's mean. Level l starts at pyramid_offset(l).
const PYRAMID_SIDE: u32 = 128u;
const PYRAMID_LEVELS: u32 = 8u;
// Samples per side of a level-0 cell.
const PYRAMID_BASE_SAMPLES: u32 = 4u;

@group(2) @binding(0) var<storage, read_write> pyramid_w: array<vec2<f32>>;
@group(3) @binding(0) var<storage, read> pyramid: array<vec2<f32>>;

// Σ_{i<l} (S/2^i)² = 4(S² − (S/2^l)²)/3 for S a power of two.
fn pyramid_offset(level: u32) -> u32 {
    let side = PYRAMID_SIDE >> level;
    return (4u * PYRAMID_SIDE * PYRAMID_SIDE - 4u * side * side) / 3u;
}

@compute @workgroup_size(64)
fn cs_scatter_base(@builtin(global_invocation_id) id: vec3<u32>) {
    let cell = id.x;
    if cell >= PYRAMID_SIDE * PYRAMID_SIDE {
        return;
    }
    let ci = f32(cell % PYRAMID_SIDE);
    let cj = f32(cell / PYRAMID_SIDE);
    let cell_texels = SR.map.x / f32(PYRAMID_SIDE);
    let n = clamp(u32(cell_texels), 1u, PYRAMID_BASE_SAMPLES);
    var sum = vec2<f32>(0.0);
    for (var a = 0u; a < n; a = a + 1u) {
        for (var b = 0u; b < n; b = b + 1u) {
            let at = vec2<f32>(ci + (f32(a) + 0.5) / f32(n), cj + (f32(b) + 0.5) / f32(n))
                * cell_texels;
            sum = sum + map_texel(vec2<i32>(floor(at)));
        }
    }
    pyramid_w[cell] = sum / f32(n * n);
}

// The coarser levels, one workgroup, level by level.
@compute @workgroup_size(64)
fn cs_scatter_levels(@builtin(local_invocation_index) t: u32) {
    for (var l = 1u; l < PYRAMID_LEVELS; l = l + 1u) {
        let side = PYRAMID_SIDE >> l;
        let below = pyramid_offset(l - 1u);
        let here = pyramid_offset(l);
        for (var cell = t; cell < side * side; cell = cell + 64u) {
            let i = cell % side;
            let j = cell / side;
            let k = below + (2u * j) * (2u * side) + 2u * i;
            pyramid_w[here + cell] = 0.25 * (pyramid_w[k] + pyramid_w[k + 1u]
                + pyramid_w[k + 2u * side] + pyramid_w[k + 2u * side + 1u]);
        }
        storageBarrier();
        workgroupBarrier();
    }
}

// Off the map the sun passes unshadowed and nothing is scattered.
const OFF_MAP = vec2<f32>(1.0, 0.0);

fn pyramid_cell(level: u32, i: i32, j: i32) -> vec2<f32> {
    let side = i32(PYRAMID_SIDE >> level);
    if i < 0 || j < 0 || i >= side || j >= side {
        return OFF_MAP;
    }
    return pyramid[pyramid_offset(level) + u32(j * side + i)];
}

// Bilinear in one level at map texel coordinates `texel`.
fn pyramid_bilinear(level: u32, texel: vec2<f32>) -> vec2<f32> {
    let cell_texels = SR.map.x / f32(PYRAMID_SIDE >> level);
    let c = texel / cell_texels - 0.5;
    let i = vec2<i32>(floor(c));
    let f = c - floor(c);
    let top = mix(pyramid_cell(level, i.x, i.y), pyramid_cell(level, i.x + 1, i.y), f.x);
    let bottom = mix(pyramid_cell(level, i.x, i.y + 1), pyramid_cell(level, i.x + 1, i.y + 1), f.x);
    return mix(top, bottom, f.y);
}

// The pyramid filtered to a square footprint of side `footprint` texels (trilinear between
// levels); past the whole map, its mean over the footprint's overlap with the map, the rest of
// the footprint off the map.
fn pyramid_sample(texel: vec2<f32>, footprint: f32) -> vec2<f32> {
    let base = SR.map.x / f32(PYRAMID_SIDE);
    let top = f32(PYRAMID_LEVELS - 1u);
    let lod = log2(max(footprint / base, 1.0));
    if lod >= top {
        let lo = max(texel - 0.5 * footprint, vec2<f32>(0.0));
        let hi = min(texel + 0.5 * footprint, vec2<f32>(SR.map.x));
        let overlap = max(hi - lo, vec2<f32>(0.0));
        let share = overlap.x * overlap.y / (footprint * footprint);
        return mix(OFF_MAP, pyramid[pyramid_offset(PYRAMID_LEVELS - 1u)], share);
    }
    let l0 = u32(floor(lod));
    let l1 = min(l0 + 1u, PYRAMID_LEVELS - 1u);
    return mix(pyramid_bilinear(l0, texel), pyramid_bilinear(l1, texel), lod - f32(l0));
}

// A floor point in the map's light space: texel coordinates (texel centres at k + 0.5) and
// metres below the curtain's mean depth.
fn floor_in_map(x: vec3<f32>) -> vec3<f32> {
    let q = light_space(SR, x);
    return vec3<f32>(shadow_texel_coords(q), max(q.z - SR.scatter.x, 0.0) * SR.map.y);
}

// The scattered share over a square of side `spread` texels around map point `m`
// (`floor_in_map`): each yarn lobe's light spreads over a disc whose radius grows with the
// distance below the curtain, read from the pyramid at a square of the disc's area, its side
// combined with `spread` as the widths of two box filters (variances add).
fn scattered_around(m: vec3<f32>, spread: f32) -> f32 {
    let radii = vec2<f32>(SR.scatter.y, SR.scatter.z) * (m.z / SR.map.z);
    let sides = sqrt(vec2<f32>(spread * spread) + 3.1416 * radii * radii);
    return SR.scatter.w * pyramid_sample(m.xy, sides.x).y
        + (1.0 - SR.scatter.w) * pyramid_sample(m.xy, sides.y).y;
}

// The sun's share reaching floor point x: straight through the holes of every layer (bilinear
// over the four nearest texels) where the window lets the sun reach x, and scattered by the
// yarn.
fn sun_share_on_floor(x: vec3<f32>, direct_visible: bool) -> f32 {
    if !shadow_on() {
        return select(0.0, 1.0, direct_visible);
    }
    let m = floor_in_map(x);
    var share = 0.0;
    if direct_visible {
        let c = m.xy - 0.5;
        let i = vec2<i32>(floor(c));
        let f = c - floor(c);
        let top = mix(through_all(i), through_all(i + vec2<i32>(1, 0)), f.x);
        let bottom = mix(through_all(i + vec2<i32>(0, 1)), through_all(i + vec2<i32>(1, 1)), f.x);
        share = mix(top, bottom, f.y);
    }
    return share + scattered_around(m, 0.0);
}

// The sun's mean share over a patch of floor: `m` its centre (`floor_in_map`), `spread` its
// side in texels, `lit` the fraction of it the window lets the sun reach directly. The straight-
// through part is the pyramid's mean over the patch (at least a texel).
fn sun_share_on_floor_patch(m: vec3<f32>, spread: f32, lit: f32) -> f32 {
    if !shadow_on() {
        return lit;
    }
    return lit * pyramid_sample(m.xy, max(spread, 1.0)).x + scattered_around(m, spread);
}
