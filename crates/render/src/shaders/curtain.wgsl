// The realtime path. Mirrors the CPU definitions: `Lighting::radiance` (room trace),
// `FabricLook` (holes and yarn), `BtdfLut::eval` (warped ln-f table), `BrdfParams::eval`.
// Colours are linear radiance; the frame is written to an Rgba16Float target.

struct Params {
    clip_from_world: mat4x4<f32>,
    cam_pos: vec4<f32>,
    // xyz: camera right, up, forward; right.w = tan(fov/2)·aspect, up.w = tan(fov/2).
    cam_right: vec4<f32>,
    cam_up: vec4<f32>,
    cam_fwd: vec4<f32>,
    // width, height.
    viewport: vec4<f32>,
    // wall_z, floor_y, has_room, floor_albedo.
    room: vec4<f32>,
    // x0, x1, y0, y1 of the window opening.
    window: vec4<f32>,
    wall_radiance: vec4<f32>,
    floor_radiance: vec4<f32>,
    fill_radiance: vec4<f32>,
    // xyz toward the sun, w = cos(angular radius).
    sun_dir: vec4<f32>,
    // rgb irradiance, w = 1 if there is a sun.
    sun_irradiance: vec4<f32>,
    sun_disc: vec4<f32>,
    env_centre: vec4<f32>,
    // I_D, occluded-gap aspect, openness h, 1/(1 − h).
    btdf: vec4<f32>,
    // LUT width, height, lobe width w, asinh(1/w).
    lut_meta: vec4<f32>,
    // ρ_d, k_s, α, distribution (0 GGX, 1 Beckmann).
    brdf: vec4<f32>,
    // pattern tile (m).
    pattern: vec4<f32>,
    // Per |cosθo| (64 entries): diffuse-lobe, directional-lobe, residual-gap transmitted
    // fraction, specular albedo.
    tables: array<vec4<f32>, 64>,
    // Per |cosθ| (64 entries): hole transmittance t_h, light the holes take from the yarn
    // BTDF s (FabricLook's own values, with or without a direct term), the yarn's transmitted
    // fraction of light arriving at that incidence T_y.
    gaps: array<vec4<f32>, 64>,
    // Fixed lobe directions around +z: 0..32 HG(g_diff), 32..48 HG(g_spec), 48..64 cosine.
    lobe_dirs: array<vec4<f32>, 64>,
}

@group(0) @binding(0) var<uniform> P: Params;
@group(0) @binding(1) var sky_map: texture_2d<f32>;
@group(0) @binding(2) var clamp_sampler: sampler;
@group(0) @binding(3) var lut: texture_2d<f32>;
@group(0) @binding(4) var pattern_map: texture_2d<f32>;
@group(0) @binding(5) var repeat_sampler: sampler;
@group(0) @binding(6) var cube_diffuse: texture_cube<f32>;
@group(0) @binding(7) var cube_directional: texture_cube<f32>;
@group(0) @binding(8) var cube_cosine: texture_cube<f32>;
@group(0) @binding(9) var cube_specular: texture_cube<f32>;
@group(0) @binding(10) var sky_sampler: sampler;

const PI: f32 = 3.14159265358979;

// What the scene holds, fixed per renderer (pipeline-overridable constants, set from the same
// values as `P`): branches on them are compiled out. The software rasterizer runs both sides
// of a branch its lanes disagree on, and a branch on a uniform value is no exception, so code
// behind a scene-wide condition would cost every fragment whether or not it runs.
override ROOM: bool = true;
override SUN: bool = true;
// The BRDF's microfacet distribution is Beckmann (else GGX).
override BECKMANN: bool = false;
// There is a shadow map (shadow.wgsl).
override SHADOW: bool = true;

fn sky(d: vec3<f32>) -> vec3<f32> {
    let u = atan2(d.x, -d.z) / (2.0 * PI) + 0.5;
    let v = acos(clamp(d.y, -1.0, 1.0)) / PI;
    return textureSampleLevel(sky_map, sky_sampler, vec2<f32>(u, v), 0.0).rgb;
}

fn in_window(x: f32, y: f32) -> bool {
    return x >= P.window.x && x <= P.window.y && y >= P.window.z && y <= P.window.w;
}

fn sun_visible(p: vec3<f32>) -> bool {
    if !SUN {
        return false;
    }
    if !ROOM {
        return true;
    }
    let d = P.sun_dir.xyz;
    if d.z >= 0.0 || p.z <= P.room.x {
        return false;
    }
    let t = (P.room.x - p.z) / d.z;
    let hit = p + d * t;
    return in_window(hit.x, hit.y);
}

// A ray through the room: the radiance it meets, without the sunlight on the floor, and where
// it ends on the floor (`on_floor`, `floor_at`).
struct RoomRay {
    radiance: vec3<f32>,
    on_floor: bool,
    floor_at: vec3<f32>,
}

// Lighting::radiance without the floor's sun patch.
fn trace_room(p: vec3<f32>, d: vec3<f32>, with_sun_disc: bool) -> RoomRay {
    var ray = RoomRay(P.fill_radiance.rgb, false, vec3<f32>(0.0));
    var s = sky(d);
    if with_sun_disc && SUN && dot(d, P.sun_dir.xyz) >= P.sun_dir.w {
        s = s + P.sun_disc.rgb;
    }
    if !ROOM {
        ray.radiance = s;
        return ray;
    }
    var t_wall = 1e30;
    if d.z < 0.0 && p.z > P.room.x {
        t_wall = (P.room.x - p.z) / d.z;
    }
    var t_floor = 1e30;
    if d.y < 0.0 && p.y > P.room.y {
        t_floor = (P.room.y - p.y) / d.y;
    }
    if t_wall < t_floor {
        let hit = p + d * t_wall;
        ray.radiance = select(P.wall_radiance.rgb, s, in_window(hit.x, hit.y));
    } else if t_floor < 1e29 {
        ray.radiance = P.floor_radiance.rgb;
        ray.on_floor = true;
        ray.floor_at = p + d * t_floor;
    }
    return ray;
}

// Whether the window lets the sun reach floor point x directly.
fn floor_sunlit(x: vec3<f32>) -> bool {
    return sun_visible(x + vec3<f32>(0.0, 1e-5, 0.0));
}

// The floor's radiance from a share of the sun's irradiance reaching it.
fn floor_sun_radiance(share: f32) -> vec3<f32> {
    return P.sun_irradiance.rgb * (share * P.room.w * max(P.sun_dir.y, 0.0) / PI);
}

// ---------------------------------------------------------------- background

struct BgOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) ndc: vec2<f32>,
}

@vertex
fn vs_background(@builtin(vertex_index) i: u32) -> BgOut {
    let xy = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u)) * 2.0 - 1.0;
    var out: BgOut;
    out.clip = vec4<f32>(xy, 0.0, 1.0);
    out.ndc = xy;
    return out;
}

// The room seen from the camera, without the floor's sun patch: static, so drawn once per
// renderer into `room_image` (`fs_room`) and copied into every frame (`fs_background`); the
// sun patch, which the curtain's shadow changes, is added by the floor's own pass
// (`vs_floor`, `fs_floor_sun`), so only floor pixels pay for the shadow lookups.
@group(2) @binding(0) var room_image: texture_2d<f32>;

@fragment
fn fs_room(in: BgOut) -> @location(0) vec4<f32> {
    let d = normalize(P.cam_fwd.xyz + P.cam_right.xyz * (in.ndc.x * P.cam_right.w)
        + P.cam_up.xyz * (in.ndc.y * P.cam_up.w));
    return vec4<f32>(trace_room(P.cam_pos.xyz, d, true).radiance, 1.0);
}

@fragment
fn fs_background(in: BgOut) -> @location(0) vec4<f32> {
    return vec4<f32>(textureLoad(room_image, vec2<i32>(in.clip.xy), 0).rgb, 1.0);
}

// How far the floor's quad reaches past the camera (m): the room's floor has no far edge.
const FLOOR_REACH_M: f32 = 100.0;

struct FloorOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(perspective, centroid) world: vec3<f32>,
}

// The floor from the wall to FLOOR_REACH_M past the camera, two triangles.
@vertex
fn vs_floor(@builtin(vertex_index) i: u32) -> FloorOut {
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 0.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(0.0, 0.0), vec2<f32>(1.0, 1.0), vec2<f32>(0.0, 1.0),
    );
    let c = corners[i];
    let world = vec3<f32>(
        P.cam_pos.x + (2.0 * c.x - 1.0) * FLOOR_REACH_M,
        P.room.y,
        mix(P.room.x, P.cam_pos.z + FLOOR_REACH_M, c.y),
    );
    var out: FloorOut;
    out.clip = P.clip_from_world * vec4<f32>(world, 1.0);
    out.world = world;
    return out;
}

// The floor's sunlight, added to the room: through the curtain's holes and scattered by its
// yarn (shadow.wgsl), as the accurate path's `Lighting::radiance_lit`.
@fragment
fn fs_floor_sun(in: FloorOut) -> @location(0) vec4<f32> {
    let x = vec3<f32>(in.world.x, P.room.y, in.world.z);
    return vec4<f32>(floor_sun_radiance(sun_share_on_floor(x, floor_sunlit(x))), 0.0);
}

// ---------------------------------------------------------------- curtain

struct VIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    // The vertex's lobe means behind the fabric (`cs_lobes`).
    @location(3) lobe_diffuse: vec4<f32>,
    @location(4) lobe_directional: vec4<f32>,
    @location(5) lobe_cosine: vec4<f32>,
}

// Centroid interpolation: with multisampling a pixel partly covered by a triangle is shaded
// once, and at its centre the attributes would be extrapolated past the triangle's edge (at a
// silhouette, lobe means far below zero: black specks along the curtain's edges).
struct VOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(perspective, centroid) world: vec3<f32>,
    @location(1) @interpolate(perspective, centroid) normal: vec3<f32>,
    @location(2) @interpolate(perspective, centroid) uv: vec2<f32>,
    @location(3) @interpolate(perspective, centroid) lobe_diffuse: vec3<f32>,
    @location(4) @interpolate(perspective, centroid) lobe_directional: vec3<f32>,
    @location(5) @interpolate(perspective, centroid) lobe_cosine: vec3<f32>,
}

@vertex
fn vs_curtain(v: VIn) -> VOut {
    var out: VOut;
    out.clip = P.clip_from_world * vec4<f32>(v.position, 1.0);
    out.world = v.position;
    out.normal = v.normal;
    out.uv = v.uv;
    out.lobe_diffuse = v.lobe_diffuse.rgb;
    out.lobe_directional = v.lobe_directional.rgb;
    out.lobe_cosine = v.lobe_cosine.rgb;
    return out;
}

// `v` made unit length, or `fallback` where it has none: normals interpolated across a fold
// that turns over cancel, and normalize(0) is NaN, which would blend into a black pixel.
fn unit_or(v: vec3<f32>, fallback: vec3<f32>) -> vec3<f32> {
    let len = length(v);
    if len > 1e-6 {
        return v / len;
    }
    return fallback;
}

fn table(mu: f32) -> vec4<f32> {
    let x = clamp(mu, 0.0, 1.0) * 63.0;
    let i = min(u32(floor(x)), 62u);
    let f = x - f32(i);
    return mix(P.tables[i], P.tables[i + 1u], f);
}

fn gap_row(mu: f32) -> vec4<f32> {
    let x = clamp(mu, 0.0, 1.0) * 63.0;
    let i = min(u32(floor(x)), 62u);
    let f = x - f32(i);
    return mix(P.gaps[i], P.gaps[i + 1u], f);
}

fn carried_by_holes(mu: f32) -> f32 {
    return gap_row(mu).y;
}

fn hole_transmittance(mu: f32) -> f32 {
    return gap_row(mu).x;
}

fn lut_texel(i: u32, j: u32) -> f32 {
    return textureLoad(lut, vec2<u32>(i, j), 0).r;
}

// BtdfLut::eval for a transmission pair with |cosθi| = mu_i.
fn lut_eval(mu_i: f32, wi: vec3<f32>, wo: vec3<f32>) -> f32 {
    let w = P.lut_meta.z;
    let theta_i = acos(clamp(mu_i, 0.0, 1.0));
    let s = 0.5 * length(wi + wo);
    let q = s / w;
    let t = log(q + sqrt(q * q + 1.0)) / P.lut_meta.w;
    let x = clamp(t, 0.0, 1.0) * (P.lut_meta.x - 1.0);
    let y = clamp(theta_i / (0.5 * PI), 0.0, 1.0) * (P.lut_meta.y - 1.0);
    let i = min(u32(floor(x)), u32(P.lut_meta.x) - 2u);
    let j = min(u32(floor(y)), u32(P.lut_meta.y) - 2u);
    let fx = x - f32(i);
    let fy = y - f32(j);
    let top = mix(lut_texel(i, j), lut_texel(i + 1u, j), fx);
    let bottom = mix(lut_texel(i, j + 1u), lut_texel(i + 1u, j + 1u), fx);
    return exp(mix(top, bottom, fy));
}

fn smith_lambda(cos_t: f32) -> f32 {
    let c = clamp(abs(cos_t), 1e-6, 1.0);
    if c >= 1.0 {
        return 0.0;
    }
    let tan_t = sqrt(1.0 - c * c) / c;
    let alpha = max(P.brdf.z, 1e-4);
    if !BECKMANN {
        return 0.5 * (sqrt(1.0 + alpha * alpha * tan_t * tan_t) - 1.0);
    }
    // Beckmann: Walter et al.'s rational approximation of the exact Λ (the CPU uses erfc).
    let a = 1.0 / (alpha * tan_t);
    if a >= 1.6 {
        return 0.0;
    }
    return (1.0 - 1.259 * a + 0.396 * a * a) / (3.535 * a + 2.181 * a * a);
}

// BrdfParams::eval with cosines against the normal.
fn brdf_eval(n: vec3<f32>, wi: vec3<f32>, wo: vec3<f32>) -> f32 {
    let ci = dot(n, wi);
    let co = dot(n, wo);
    if ci <= 0.0 || co <= 0.0 {
        return 0.0;
    }
    let h = normalize(wi + wo);
    let ch = dot(n, h);
    let alpha = max(P.brdf.z, 1e-4);
    let a2 = alpha * alpha;
    var d = 0.0;
    if !BECKMANN {
        let t = ch * ch * (a2 - 1.0) + 1.0;
        d = a2 / (PI * t * t);
    } else {
        let c2 = ch * ch;
        d = exp(-(1.0 - c2) / (c2 * a2)) / (PI * a2 * c2 * c2);
    }
    let g2 = 1.0 / (1.0 + smith_lambda(ci) + smith_lambda(co));
    return P.brdf.x / PI + P.brdf.y * d * g2 / (4.0 * ci * co);
}

// A lookup behind the curtain, corrected for parallax: the ray from p is met with the wall
// plane and the cube map (captured at the curtain's centre) is read toward that point.
fn back_direction(p: vec3<f32>, d: vec3<f32>) -> vec3<f32> {
    if ROOM && d.z < 0.0 && p.z > P.room.x {
        let t = (P.room.x - p.z) / d.z;
        let q = p + d * t;
        return normalize(q - P.env_centre.xyz);
    }
    return d;
}

// Mean radiance behind the fabric over the fixed directions [first, first + count) of a lobe
// around `axis`, each weighted by |cos| to the normal and kept only on the far side (the
// transmission side), traced through the room from p itself; where no direction is on the far
// side, cube map `which` read toward the wall. This resolves the window's edges at the
// vertices (see `cs_lobes`); a cube map captured at one point cannot, 12 cm in front of the
// wall.
//
// The sunlight on the floor is read once per lobe, not per direction: over the patch of floor
// the lobe's directions meet (its weighted centre and spread in the shadow map), the map's mean
// share (`sun_share_on_floor_patch`) times the weight of those directions, and the share of
// them the window lets the sun reach. A mean over the patch is what the lobe's directions
// sample; read at each it would cost a shadow lookup per direction.
fn back_lobe_mean(p: vec3<f32>, n: vec3<f32>, axis: vec3<f32>, first: u32, count: u32, which: u32) -> vec3<f32> {
    var t = vec3<f32>(1.0, 0.0, 0.0);
    if abs(axis.x) > 0.9 {
        t = vec3<f32>(0.0, 1.0, 0.0);
    }
    let b = normalize(cross(axis, t));
    let a = cross(b, axis);
    var sum = vec3<f32>(0.0);
    var weight = 0.0;
    // The floor's hits: their weight, the part of it sunlit through the window, and their
    // weighted first and second moments in the map.
    var floor_weight = 0.0;
    var lit_weight = 0.0;
    var m1 = vec3<f32>(0.0);
    var m2 = 0.0;
    for (var i = first; i < first + count; i = i + 1u) {
        let l = P.lobe_dirs[i].xyz;
        let w = a * l.x + b * l.y + axis * l.z;
        let c = -dot(w, n);
        if c > 0.0 {
            let ray = trace_room(p, w, false);
            sum = sum + ray.radiance * c;
            weight = weight + c;
            if SUN && ray.on_floor {
                floor_weight = floor_weight + c;
                lit_weight = lit_weight + select(0.0, c, floor_sunlit(ray.floor_at));
                if SHADOW {
                    let m = floor_in_map(ray.floor_at);
                    m1 = m1 + c * m;
                    m2 = m2 + c * dot(m.xy, m.xy);
                }
            }
        }
    }
    if weight <= 0.0 {
        return cube(which, back_direction(p, axis));
    }
    if SUN && floor_weight > 0.0 {
        let centre = m1 / floor_weight;
        // A square's side from the spread: a uniform square of side s has s²/6 as the sum of
        // its two axes' variances.
        let variance = max(m2 / floor_weight - dot(centre.xy, centre.xy), 0.0);
        let share = sun_share_on_floor_patch(centre, sqrt(6.0 * variance), lit_weight / floor_weight);
        sum = sum + floor_sun_radiance(share) * floor_weight;
    }
    return sum / weight;
}

fn cube(which: u32, d: vec3<f32>) -> vec3<f32> {
    switch which {
        case 0u: { return textureSampleLevel(cube_diffuse, clamp_sampler, d, 0.0).rgb; }
        case 1u: { return textureSampleLevel(cube_directional, clamp_sampler, d, 0.0).rgb; }
        case 2u: { return textureSampleLevel(cube_cosine, clamp_sampler, d, 0.0).rgb; }
        default: { return textureSampleLevel(cube_specular, clamp_sampler, d, 0.0).rgb; }
    }
}

@fragment
fn fs_curtain(in: VOut) -> @location(0) vec4<f32> {
    let coverage = textureSample(pattern_map, repeat_sampler, in.uv / P.pattern.x).r;
    let p = in.world;
    let wo = normalize(P.cam_pos.xyz - p);
    var n = unit_or(in.normal, wo);
    if dot(n, wo) < 0.0 {
        n = -n;
    }
    let mu_o = clamp(dot(n, wo), 0.0, 1.0);
    let hole = (1.0 - coverage) * hole_transmittance(mu_o);
    let yarn = coverage * P.btdf.w;
    let tab = table(mu_o);

    let axis = -wo;
    var transmitted = vec3<f32>(0.0);
    if ROOM {
        // A room: the lobes behind the fabric, traced at the vertices and interpolated.
        transmitted = tab.x * in.lobe_diffuse + tab.y * in.lobe_directional
            + tab.z * in.lobe_cosine;
    } else {
        // A distant surround: the prefiltered maps are exact up to their resolution.
        transmitted = tab.x * cube(0u, axis) + tab.y * cube(1u, axis) + tab.z * cube(2u, -n);
    }
    let r = reflect(-wo, n);
    let reflected = P.brdf.x * cube(2u, n) + tab.w * cube(3u, r);
    var sun = vec3<f32>(0.0);
    if sun_visible(p) {
        // Through the holes of the folds between p and the sun (self-shadowing).
        let through = sun_through_curtain(p, n);
        let s = P.sun_dir.xyz;
        let cs = dot(n, s);
        if cs < 0.0 {
            let f = max(lut_eval(-cs, s, wo) - carried_by_holes(-cs), 0.0);
            sun = P.sun_irradiance.rgb * (through * f * -cs);
        } else {
            sun = P.sun_irradiance.rgb * (through * brdf_eval(n, s, wo) * cs);
        }
    }
    let colour = yarn * (transmitted + reflected + sun);
    // Blended as colour + destination · alpha: alpha is what the hole lets through.
    return vec4<f32>(colour, hole);
}

// ---------------------------------------------------------------- lobe means per vertex

// The curtain's vertices as uploaded: position xyz, normal xyz, uv (8 floats each).
@group(2) @binding(0) var<storage, read> vertices: array<f32>;
// Per vertex: the diffuse-lobe, directional-lobe and cosine-lobe means behind the fabric.
@group(2) @binding(1) var<storage, read_write> lobe_means: array<vec4<f32>>;

// The three lobe means behind the fabric at each vertex, seen from the camera (the normal
// turned toward it, as `fs_curtain` turns it), for `vs_curtain` to interpolate. The room trace
// over 64 directions thus runs once per vertex instead of once per fragment and layer.
@compute @workgroup_size(64)
fn cs_lobes(@builtin(global_invocation_id) id: vec3<u32>) {
    let k = id.x;
    if k * 3u + 2u >= arrayLength(&lobe_means) {
        return;
    }
    let b = k * 8u;
    let p = vec3<f32>(vertices[b], vertices[b + 1u], vertices[b + 2u]);
    let wo = normalize(P.cam_pos.xyz - p);
    var n = unit_or(vec3<f32>(vertices[b + 3u], vertices[b + 4u], vertices[b + 5u]), wo);
    if dot(n, wo) < 0.0 {
        n = -n;
    }
    let axis = -wo;
    lobe_means[k * 3u] = vec4<f32>(back_lobe_mean(p, n, axis, 0u, 32u, 0u), 0.0);
    lobe_means[k * 3u + 1u] = vec4<f32>(back_lobe_mean(p, n, axis, 32u, 16u, 1u), 0.0);
    lobe_means[k * 3u + 2u] = vec4<f32>(back_lobe_mean(p, n, -n, 48u, 16u, 2u), 0.0);
}
