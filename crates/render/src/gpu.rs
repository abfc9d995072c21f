//! The realtime path on wgpu: pipelines built once per scene setup, per-frame curtain geometry
//! passed in, the frame read back as linear radiance.
//!
//! First, with a sun, the curtain's transmittance shadow map is drawn from the sun (shadow.rs).
//! Then a compute pass traces the lobe means behind the fabric per vertex. Pass 1 copies the
//! room (window, sky, sun disc, wall, floor), which is static and so drawn once per renderer by
//! casting the camera ray per pixel with the same room trace as the CPU, then adds the floor's
//! shadowed sun patch by drawing the floor plane (only its pixels read the shadow map). Pass 2
//! draws the curtain's triangles
//! sorted back to front, blended as `colour + destination · hole`, so a hole shows what lies
//! behind it (further folds, then the room) attenuated by its straight-through transmittance.
//! Both into a 4× multisampled Rgba16Float target, resolved and read back.

use std::sync::mpsc;

use glam::DVec3;
use lacelab_btdf::BtdfLut;
use rayon::prelude::*;
use wgpu::util::DeviceExt;

use crate::color::Display;
use crate::envmap::{
    CubeMap, PrefilterSettings, PrefilteredEnvironment, ShadingTables, TABLE_SIZE,
    yarn_transmittance_from,
};
use crate::error::RenderError;
use crate::mesh::CurtainMesh;
use crate::scene::{LinearImage, SceneSetup};
use crate::shadow::{self, ShadowMap, ShadowParams, Spread};

/// The realtime path's method, for content keys: a revision raised whenever a change to the
/// path (on the CPU or in its shader) changes its frames, and the shader's source, so that a
/// frame drawn by an earlier method is never taken for one drawn by this one. Revision 2 traces
/// the lobes behind the fabric once per vertex (`cs_lobes`) instead of once per fragment;
/// revision 3 adds the curtain's sun shadow (shadow.rs); revision 4 reads the floor's sunlight
/// once per lobe over the patch its directions meet (a mean from the map's pyramid) instead of
/// once per direction, and draws the room once per renderer.
pub const REALTIME_METHOD: RealtimeMethod = RealtimeMethod {
    revision: 4,
    shader: concat!(
        include_str!("shaders/curtain.wgsl"),
        include_str!("shaders/shadow.wgsl")
    ),
};

/// See [`REALTIME_METHOD`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct RealtimeMethod {
    pub revision: u32,
    pub shader: &'static str,
}

/// Whether GPU tests must find an adapter (`LACELAB_REQUIRE_ADAPTER=1`, set by CI).
pub fn require_adapter() -> bool {
    std::env::var("LACELAB_REQUIRE_ADAPTER").is_ok_and(|v| v == "1")
}

/// A device and queue, owned here or shared with the app's window.
#[derive(Debug, Clone)]
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    /// Adapter name and backend, e.g. "llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan)".
    pub adapter: String,
}

impl GpuContext {
    /// The adapter chosen by `WGPU_BACKEND` / `WGPU_ADAPTER_NAME` or the default; `Ok(None)`
    /// when the machine has none.
    pub fn new() -> Result<Option<Self>, RenderError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = match pollster::block_on(wgpu::util::initialize_adapter_from_env_or_default(
            &instance, None,
        )) {
            Ok(a) => a,
            Err(_) => return Ok(None),
        };
        let info = adapter.get_info();
        let limits = wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits());
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("lacelab-render"),
            required_features: wgpu::Features::empty(),
            required_limits: limits,
            ..Default::default()
        }))
        .map_err(|e| RenderError::Gpu(format!("requesting a device from {}: {e}", info.name)))?;
        Ok(Some(Self {
            device,
            queue,
            adapter: format!("{} ({:?})", info.name, info.backend),
        }))
    }
}

/// Quality knobs of the realtime path.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RealtimeSettings {
    /// LUT side (N×N texels of ln f).
    pub lut_size: usize,
    /// Multisample count: 1 or 4.
    pub msaa: u32,
    pub prefilter: PrefilterSettings,
    /// Texels per side of the sun's shadow map of the curtain; 0 draws no shadow.
    #[serde(default = "default_shadow_map")]
    pub shadow_map: u32,
}

fn default_shadow_map() -> u32 {
    512
}

impl Default for RealtimeSettings {
    fn default() -> Self {
        Self {
            lut_size: 128,
            msaa: 4,
            prefilter: PrefilterSettings::default(),
            shadow_map: default_shadow_map(),
        }
    }
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Params {
    clip_from_world: [[f32; 4]; 4],
    cam_pos: [f32; 4],
    cam_right: [f32; 4],
    cam_up: [f32; 4],
    cam_fwd: [f32; 4],
    viewport: [f32; 4],
    room: [f32; 4],
    window: [f32; 4],
    wall_radiance: [f32; 4],
    floor_radiance: [f32; 4],
    fill_radiance: [f32; 4],
    sun_dir: [f32; 4],
    sun_irradiance: [f32; 4],
    sun_disc: [f32; 4],
    env_centre: [f32; 4],
    btdf: [f32; 4],
    lut_meta: [f32; 4],
    brdf: [f32; 4],
    pattern: [f32; 4],
    tables: [[f32; 4]; TABLE_SIZE],
    /// Per |cosθ| (k/63): the hole transmittance t_h and the light s the holes take from the
    /// yarn BTDF, [`FabricLook::hole_transmittance`] and [`FabricLook::gap_carried_by_holes`]
    /// themselves, so the shader holds no copy of the rule (with or without a direct term).
    gaps: [[f32; 4]; TABLE_SIZE],
    lobe_dirs: [[f32; 4]; LOBE_DIRS],
}

/// Fixed lobe directions for the back side, in a local frame with the lobe axis on +z:
/// 32 from HG(g_diff), 16 from HG(g_spec), 16 uniform over the hemisphere (the shader weights
/// every direction by its cosine, so these give the cosine-weighted mean; see `fs_curtain`).
const LOBE_DIRS: usize = 64;

fn lobe_directions(look: &crate::look::FabricLook) -> [[f32; 4]; LOBE_DIRS] {
    let hammersley = |i: u32, n: u32| {
        [
            (f64::from(i) + 0.5) / f64::from(n),
            f64::from(i.reverse_bits()) / 4_294_967_296.0,
        ]
    };
    let mut out = [[0f32; 4]; LOBE_DIRS];
    let mut put = |k: usize, w: DVec3| out[k] = [w.x as f32, w.y as f32, w.z as f32, 0.0];
    for (lobe, n, offset) in [
        (look.diffuse_lobe(), 32u32, 0usize),
        (look.directional_lobe(), 16, 32),
    ] {
        for i in 0..n {
            let w = lobe.sample(hammersley(i, n)).map_or(DVec3::Z, |s| s.wo);
            put(offset + i as usize, w);
        }
    }
    for i in 0..16u32 {
        let u = hammersley(i, 16);
        let z = u[0];
        let r = (1.0 - z * z).max(0.0).sqrt();
        let phi = 2.0 * std::f64::consts::PI * u[1];
        put(48 + i as usize, DVec3::new(r * phi.cos(), r * phi.sin(), z));
    }
    out
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Vertex {
    position: [f32; 3],
    normal: [f32; 3],
    uv: [f32; 2],
}

fn v4(v: DVec3, w: f64) -> [f32; 4] {
    [v.x as f32, v.y as f32, v.z as f32, w as f32]
}

/// The realtime renderer of one scene setup.
pub struct RealtimeRenderer {
    width: u32,
    height: u32,
    camera_position: DVec3,
    background: wgpu::RenderPipeline,
    /// Adds the floor's sunlight over the room (`None` without a sun or a floor in view).
    floor: Option<wgpu::RenderPipeline>,
    /// The static room as the camera sees it (`fs_room`), copied into every frame.
    room_group: wgpu::BindGroup,
    curtain: wgpu::RenderPipeline,
    /// Per vertex: the mean radiance behind the fabric over each lobe (see `cs_lobes`).
    lobes: wgpu::ComputePipeline,
    lobes_layout: wgpu::BindGroupLayout,
    bind_group: wgpu::BindGroup,
    target: wgpu::Texture,
    resolve: Option<wgpu::Texture>,
    readback: wgpu::Buffer,
    padded_row: u32,
    vertex_buffer: Option<(wgpu::Buffer, usize)>,
    index_buffer: Option<(wgpu::Buffer, usize)>,
    /// Three vec4 per vertex, written by `cs_lobes`, read by `vs_curtain`.
    lobe_buffer: Option<(wgpu::Buffer, usize)>,
    /// The sun's shadow of the curtain, and what fits it to each frame's mesh (`None`: no sun,
    /// no room or a size of 0).
    shadow: ShadowMap,
    shadow_fit: Option<(DVec3, u32, Spread)>,
    shadow_params: ShadowParams,
    n_vertices: u32,
    /// 8-bit sRGB of every half float for one display (`render_rgba8`).
    srgb_table: Option<(Display, Vec<u8>)>,
    /// Bytes of the LUT on the GPU.
    pub lut_bytes: usize,
    /// Time spent baking the LUT, prefiltering and building tables, seconds.
    pub setup_s: f64,
}

const TARGET_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;

/// The three lobe means of one vertex (three vec4), as `cs_lobes` writes them.
const LOBE_BYTES_PER_VERTEX: u64 = 48;
/// `@workgroup_size` of `cs_lobes`.
const LOBE_WORKGROUP: u32 = 64;

fn half_to_f32(h: u16) -> f32 {
    let sign = if h & 0x8000 != 0 { -1.0 } else { 1.0 };
    let exp = (h >> 10) & 0x1f;
    let frac = f32::from(h & 0x3ff);
    sign * match exp {
        0 => frac * 2f32.powi(-24),
        31 => {
            if frac == 0.0 {
                f32::INFINITY
            } else {
                f32::NAN
            }
        }
        e => (1.0 + frac / 1024.0) * 2f32.powi(i32::from(e) - 15),
    }
}

fn f32_to_half(v: f32) -> u16 {
    // Round-to-nearest via f64; values here are finite radiances well inside f16's range.
    let v = v.clamp(-65504.0, 65504.0);
    if v == 0.0 {
        return 0;
    }
    let sign = if v < 0.0 { 0x8000u16 } else { 0 };
    let a = f64::from(v.abs());
    let e = a.log2().floor() as i32;
    if e < -14 {
        let m = (a / 2f64.powi(-24)).round() as u16;
        return sign | m.min(0x3ff);
    }
    let mut m = ((a / 2f64.powi(e) - 1.0) * 1024.0).round() as u32;
    let mut e = e;
    if m == 1024 {
        m = 0;
        e += 1;
    }
    sign | (((e + 15) as u16) << 10) | m as u16
}

/// A sampled texture filled from `data` (layer-major, then mip-major): `layers` 6 for a cube.
fn upload_texture(
    ctx: &GpuContext,
    label: &str,
    (width, height, layers): (u32, u32, u32),
    mips: u32,
    format: wgpu::TextureFormat,
    data: &[u8],
) -> wgpu::Texture {
    ctx.device.create_texture_with_data(
        &ctx.queue,
        &wgpu::TextureDescriptor {
            label: Some(label),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: layers,
            },
            mip_level_count: mips,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        },
        wgpu::util::TextureDataOrder::LayerMajor,
        data,
    )
}

fn cube_texture(ctx: &GpuContext, map: &CubeMap, label: &str) -> wgpu::TextureView {
    let data: Vec<u16> = map.texels.iter().flat_map(|t| t.map(f32_to_half)).collect();
    let texture = upload_texture(
        ctx,
        label,
        (map.size as u32, map.size as u32, 6),
        1,
        wgpu::TextureFormat::Rgba16Float,
        bytemuck::cast_slice(&data),
    );
    texture.create_view(&wgpu::TextureViewDescriptor {
        dimension: Some(wgpu::TextureViewDimension::Cube),
        ..Default::default()
    })
}

/// Box-filtered mip chain of an 8-bit square tile (sides halve down to 1).
fn mip_chain(size: usize, base: &[u8]) -> Vec<Vec<u8>> {
    let mut levels = vec![base.to_vec()];
    let mut s = size;
    while s > 1 && s.is_multiple_of(2) {
        let prev = levels.last().map(Vec::as_slice).unwrap_or(&[]);
        let h = s / 2;
        let mut next = Vec::with_capacity(h * h);
        for j in 0..h {
            for i in 0..h {
                let at = |x: usize, y: usize| u32::from(prev[y * s + x]);
                let sum = at(2 * i, 2 * j)
                    + at(2 * i + 1, 2 * j)
                    + at(2 * i, 2 * j + 1)
                    + at(2 * i + 1, 2 * j + 1);
                next.push(((sum + 2) / 4) as u8);
            }
        }
        levels.push(next);
        s = h;
    }
    levels
}

impl RealtimeRenderer {
    pub fn new(
        ctx: &GpuContext,
        setup: &SceneSetup,
        settings: &RealtimeSettings,
    ) -> Result<Self, RenderError> {
        let started = std::time::Instant::now();
        if !(settings.msaa == 1 || settings.msaa == 4) {
            return Err(RenderError::Invalid {
                field: "msaa",
                reason: format!("{} samples; use 1 or 4", settings.msaa),
            });
        }
        if setup.width == 0 || setup.height == 0 {
            return Err(RenderError::Invalid {
                field: "size",
                reason: format!("{}×{} is empty", setup.width, setup.height),
            });
        }
        let max = ctx.device.limits().max_texture_dimension_2d;
        if setup.width > max || setup.height > max {
            return Err(RenderError::Invalid {
                field: "size",
                reason: format!(
                    "{}×{} exceeds the adapter's {max}",
                    setup.width, setup.height
                ),
            });
        }
        let look = &setup.look;
        let lut =
            BtdfLut::bake(&look.btdf, settings.lut_size).map_err(|e| RenderError::Invalid {
                field: "lut_size",
                reason: e.to_string(),
            })?;
        let tables = ShadingTables::new(look, &lut);
        let yarn_from: Vec<f64> = (0..TABLE_SIZE)
            .into_par_iter()
            .map(|k| {
                let mu = (k as f64 / (TABLE_SIZE - 1) as f64).max(1e-3);
                yarn_transmittance_from(look, mu)
            })
            .collect();
        let centre = setup.camera.target;
        let env = PrefilteredEnvironment::new(&setup.lighting, look, centre, settings.prefilter);
        let device = &ctx.device;

        // Uniforms.
        let cam = &setup.camera;
        let (right, up, forward) = cam.basis();
        let tan_half = (0.5 * cam.vertical_fov_deg.to_radians()).tan();
        let aspect = f64::from(setup.width) / f64::from(setup.height);
        let lighting = &setup.lighting;
        let room = lighting.room;
        let sun = lighting.sun;
        let mut table_rows = [[0f32; 4]; TABLE_SIZE];
        table_rows.copy_from_slice(&tables.rows);
        let params = Params {
            clip_from_world: cam
                .clip_from_world(setup.width, setup.height)
                .as_mat4()
                .to_cols_array_2d(),
            cam_pos: v4(cam.position, 1.0),
            cam_right: v4(right, tan_half * aspect),
            cam_up: v4(up, tan_half),
            cam_fwd: v4(forward, 0.0),
            viewport: [setup.width as f32, setup.height as f32, 0.0, 0.0],
            room: match room {
                Some(r) => [
                    r.wall_z_m as f32,
                    r.floor_y_m as f32,
                    1.0,
                    r.floor_albedo as f32,
                ],
                None => [0.0; 4],
            },
            window: match room {
                Some(r) => [
                    r.window_x_m[0] as f32,
                    r.window_x_m[1] as f32,
                    r.window_y_m[0] as f32,
                    r.window_y_m[1] as f32,
                ],
                None => [0.0; 4],
            },
            wall_radiance: v4(room.map_or(DVec3::ZERO, |r| r.wall_radiance), 0.0),
            floor_radiance: v4(room.map_or(DVec3::ZERO, |r| r.floor_radiance), 0.0),
            fill_radiance: v4(lighting.fill_radiance, 0.0),
            sun_dir: match sun {
                Some(s) => v4(s.direction, s.angular_radius.cos()),
                None => [0.0, 1.0, 0.0, 2.0],
            },
            sun_irradiance: match sun {
                Some(s) => v4(s.irradiance, 1.0),
                None => [0.0; 4],
            },
            sun_disc: v4(sun.map_or(DVec3::ZERO, |s| s.disc_radiance()), 0.0),
            env_centre: v4(centre, 0.0),
            btdf: [
                look.btdf.params.gap_transmittance as f32,
                look.gap_aspect() as f32,
                look.openness() as f32,
                look.yarn_weight() as f32,
            ],
            lut_meta: [
                lut.width as f32,
                lut.height as f32,
                lut.lobe_width as f32,
                (1.0 / lut.lobe_width).asinh() as f32,
            ],
            brdf: [
                look.brdf.diffuse_reflectance as f32,
                look.brdf.specular_rate as f32,
                look.brdf.roughness as f32,
                match look.brdf.distribution {
                    lacelab_btdf::MicrofacetDistribution::Ggx => 0.0,
                    lacelab_btdf::MicrofacetDistribution::Beckmann => 1.0,
                },
            ],
            pattern: [look.pattern().tile_m as f32, 0.0, 0.0, 0.0],
            tables: table_rows,
            gaps: std::array::from_fn(|k| {
                let mu = (k as f64 / (TABLE_SIZE - 1) as f64).max(1e-3);
                [
                    look.hole_transmittance(mu) as f32,
                    look.gap_carried_by_holes(mu) as f32,
                    yarn_from[k] as f32,
                    0.0,
                ]
            }),
            lobe_dirs: lobe_directions(look),
        };
        let uniforms = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        });

        // Textures.
        let sky = &lighting.sky;
        let sky_data: Vec<u16> = sky
            .texels
            .iter()
            .flat_map(|t| [t[0], t[1], t[2], 1.0].map(f32_to_half))
            .collect();
        let sky_texture = upload_texture(
            ctx,
            "sky",
            (sky.width as u32, sky.height as u32, 1),
            1,
            wgpu::TextureFormat::Rgba16Float,
            bytemuck::cast_slice(&sky_data),
        );
        let lut_texture = upload_texture(
            ctx,
            "btdf lut",
            (lut.width as u32, lut.height as u32, 1),
            1,
            wgpu::TextureFormat::R32Float,
            bytemuck::cast_slice(&lut.log_values),
        );
        let lut_bytes = lut.log_values.len() * 4;
        if settings.shadow_map > max {
            return Err(RenderError::Invalid {
                field: "shadow_map",
                reason: format!(
                    "{} texels per side exceeds the adapter's {max}",
                    settings.shadow_map
                ),
            });
        }
        let pattern = look.pattern();
        let mips = mip_chain(pattern.size, &pattern.coverage);
        let pattern_texture = upload_texture(
            ctx,
            "lace pattern",
            (pattern.size as u32, pattern.size as u32, 1),
            mips.len() as u32,
            wgpu::TextureFormat::R8Unorm,
            &mips.concat(),
        );
        let cubes = [
            cube_texture(ctx, &env.diffuse_lobe, "env diffuse lobe"),
            cube_texture(ctx, &env.directional_lobe, "env directional lobe"),
            cube_texture(ctx, &env.cosine, "env cosine"),
            cube_texture(ctx, &env.specular, "env specular"),
        ];
        let clamp_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("clamp"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let sky_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("sky"),
            address_mode_u: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let repeat_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("repeat"),
            address_mode_u: wgpu::AddressMode::Repeat,
            address_mode_v: wgpu::AddressMode::Repeat,
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            mipmap_filter: wgpu::MipmapFilterMode::Linear,
            anisotropy_clamp: 1,
            ..Default::default()
        });

        let texture_entry = |binding: u32, dim: wgpu::TextureViewDimension, filterable: bool| {
            wgpu::BindGroupLayoutEntry {
                binding,
                visibility: wgpu::ShaderStages::FRAGMENT | wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable },
                    view_dimension: dim,
                    multisampled: false,
                },
                count: None,
            }
        };
        let sampler_entry = |binding: u32| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::FRAGMENT | wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
            count: None,
        };
        use wgpu::TextureViewDimension as D;
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("scene"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX_FRAGMENT | wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                texture_entry(1, D::D2, true),
                sampler_entry(2),
                texture_entry(3, D::D2, false),
                texture_entry(4, D::D2, true),
                sampler_entry(5),
                texture_entry(6, D::Cube, true),
                texture_entry(7, D::Cube, true),
                texture_entry(8, D::Cube, true),
                texture_entry(9, D::Cube, true),
                sampler_entry(10),
            ],
        });
        let sky_view = sky_texture.create_view(&Default::default());
        let lut_view = lut_texture.create_view(&Default::default());
        let pattern_view = pattern_texture.create_view(&Default::default());
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("scene"),
            layout: &layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: uniforms.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&sky_view),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(&clamp_sampler),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: wgpu::BindingResource::TextureView(&lut_view),
                },
                wgpu::BindGroupEntry {
                    binding: 4,
                    resource: wgpu::BindingResource::TextureView(&pattern_view),
                },
                wgpu::BindGroupEntry {
                    binding: 5,
                    resource: wgpu::BindingResource::Sampler(&repeat_sampler),
                },
                wgpu::BindGroupEntry {
                    binding: 6,
                    resource: wgpu::BindingResource::TextureView(&cubes[0]),
                },
                wgpu::BindGroupEntry {
                    binding: 7,
                    resource: wgpu::BindingResource::TextureView(&cubes[1]),
                },
                wgpu::BindGroupEntry {
                    binding: 8,
                    resource: wgpu::BindingResource::TextureView(&cubes[2]),
                },
                wgpu::BindGroupEntry {
                    binding: 9,
                    resource: wgpu::BindingResource::TextureView(&cubes[3]),
                },
                wgpu::BindGroupEntry {
                    binding: 10,
                    resource: wgpu::BindingResource::Sampler(&sky_sampler),
                },
            ],
        });

        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("curtain.wgsl"),
            source: wgpu::ShaderSource::Wgsl(REALTIME_METHOD.shader.into()),
        });
        let curtain_vertices = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x2],
        };
        let shadow_fit = match (lighting.sun, room) {
            (Some(sun), Some(_)) if settings.shadow_map > 0 => Some((
                sun.direction,
                settings.shadow_map,
                Spread::of(look, &tables, sun.direction.z.abs()),
            )),
            _ => None,
        };
        // The scene's fixed conditions, compiled into every pipeline (see the shader's `override`s).
        let flag = |on: bool| if on { 1.0 } else { 0.0 };
        let constants = [
            ("ROOM", flag(room.is_some())),
            ("SUN", flag(sun.is_some())),
            (
                "BECKMANN",
                flag(look.brdf.distribution == lacelab_btdf::MicrofacetDistribution::Beckmann),
            ),
            ("SHADOW", flag(shadow_fit.is_some())),
        ];
        let compilation_options = wgpu::PipelineCompilationOptions {
            constants: &constants,
            ..Default::default()
        };
        let shadow = ShadowMap::new(
            device,
            &layout,
            &shader,
            &compilation_options,
            curtain_vertices.clone(),
            if shadow_fit.is_some() {
                settings.shadow_map
            } else {
                1
            },
        );
        let room_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("room image"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    sample_type: wgpu::TextureSampleType::Float { filterable: false },
                    view_dimension: wgpu::TextureViewDimension::D2,
                    multisampled: false,
                },
                count: None,
            }],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene"),
            bind_group_layouts: &[
                Some(&layout),
                Some(&shadow.read_layout),
                Some(&room_layout),
                Some(&shadow.pyramid_layout),
            ],
            immediate_size: 0,
        });
        let multisample = wgpu::MultisampleState {
            count: settings.msaa,
            ..Default::default()
        };
        // The frame's render pipelines: triangles, unculled and without depth, into one target.
        let pipeline = |label: &str,
                        layout: &wgpu::PipelineLayout,
                        (vertex, buffers): (&str, &[Option<wgpu::VertexBufferLayout<'_>>]),
                        fragment: &str,
                        multisample: wgpu::MultisampleState,
                        blend: Option<wgpu::BlendState>| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some(vertex),
                    compilation_options: compilation_options.clone(),
                    buffers,
                },
                primitive: wgpu::PrimitiveState {
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: None,
                multisample,
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some(fragment),
                    compilation_options: compilation_options.clone(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: TARGET_FORMAT,
                        blend,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let background = pipeline(
            "background",
            &pipeline_layout,
            ("vs_background", &[]),
            "fs_background",
            multisample,
            None,
        );
        // The floor's sunlight, added over the room where the camera sees the floor (in the room,
        // above the floor).
        let sees_floor =
            room.is_some_and(|r| cam.position.y > r.floor_y_m && cam.position.z > r.wall_z_m);
        let floor = (sun.is_some() && sees_floor).then(|| {
            pipeline(
                "floor sun",
                &pipeline_layout,
                ("vs_floor", &[]),
                "fs_floor_sun",
                multisample,
                Some(wgpu::BlendState {
                    color: wgpu::BlendComponent {
                        src_factor: wgpu::BlendFactor::One,
                        dst_factor: wgpu::BlendFactor::One,
                        operation: wgpu::BlendOperation::Add,
                    },
                    alpha: wgpu::BlendComponent {
                        src_factor: wgpu::BlendFactor::Zero,
                        dst_factor: wgpu::BlendFactor::One,
                        operation: wgpu::BlendOperation::Add,
                    },
                }),
            )
        });
        let room_pipeline = pipeline(
            "room",
            &device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("room"),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            }),
            ("vs_background", &[]),
            "fs_room",
            wgpu::MultisampleState::default(),
            None,
        );
        let curtain = pipeline(
            "curtain",
            &pipeline_layout,
            (
                "vs_curtain",
                &[
                    Some(curtain_vertices),
                    Some(wgpu::VertexBufferLayout {
                        array_stride: LOBE_BYTES_PER_VERTEX,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &wgpu::vertex_attr_array![3 => Float32x4, 4 => Float32x4, 5 => Float32x4],
                    }),
                ],
            ),
            "fs_curtain",
            multisample,
            Some(wgpu::BlendState {
                color: wgpu::BlendComponent {
                    src_factor: wgpu::BlendFactor::One,
                    dst_factor: wgpu::BlendFactor::SrcAlpha,
                    operation: wgpu::BlendOperation::Add,
                },
                alpha: wgpu::BlendComponent::OVER,
            }),
        );

        let storage_entry = |binding: u32, read_only: bool| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let lobes_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("lobes"),
            entries: &[storage_entry(0, true), storage_entry(1, false)],
        });
        let lobes = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("lobes"),
            layout: Some(
                &device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                    label: Some("lobes"),
                    bind_group_layouts: &[
                        Some(&layout),
                        Some(&shadow.read_layout),
                        Some(&lobes_layout),
                        Some(&shadow.pyramid_layout),
                    ],
                    immediate_size: 0,
                }),
            ),
            module: &shader,
            entry_point: Some("cs_lobes"),
            compilation_options: compilation_options.clone(),
            cache: None,
        });

        let target_desc = |samples: u32, usage: wgpu::TextureUsages| wgpu::TextureDescriptor {
            label: Some("frame"),
            size: wgpu::Extent3d {
                width: setup.width,
                height: setup.height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: samples,
            dimension: wgpu::TextureDimension::D2,
            format: TARGET_FORMAT,
            usage,
            view_formats: &[],
        };
        let room_texture = device.create_texture(&target_desc(
            1,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
        ));
        let room_view = room_texture.create_view(&Default::default());
        {
            let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("room"),
            });
            {
                let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("room"),
                    color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                        view: &room_view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                            store: wgpu::StoreOp::Store,
                        },
                    })],
                    depth_stencil_attachment: None,
                    timestamp_writes: None,
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                pass.set_pipeline(&room_pipeline);
                pass.set_bind_group(0, &bind_group, &[]);
                pass.draw(0..3, 0..1);
            }
            ctx.queue.submit([encoder.finish()]);
        }
        let room_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("room image"),
            layout: &room_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::TextureView(&room_view),
            }],
        });
        let target = device.create_texture(&target_desc(
            settings.msaa,
            wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
        ));
        let resolve = (settings.msaa > 1).then(|| {
            device.create_texture(&target_desc(
                1,
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            ))
        });
        let padded_row = (setup.width * 8).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: u64::from(padded_row) * u64::from(setup.height),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        Ok(Self {
            width: setup.width,
            height: setup.height,
            camera_position: cam.position,
            background,
            curtain,
            floor,
            room_group,
            lobes,
            lobes_layout,
            bind_group,
            target,
            resolve,
            readback,
            padded_row,
            vertex_buffer: None,
            index_buffer: None,
            lobe_buffer: None,
            shadow_params: ShadowParams::off(shadow_fit.map_or(1, |(_, size, _)| size)),
            shadow,
            shadow_fit,
            n_vertices: 0,
            srgb_table: None,
            lut_bytes,
            setup_s: started.elapsed().as_secs_f64(),
        })
    }

    /// Uploads `mesh` with its triangles sorted back to front from the camera.
    fn upload(&mut self, ctx: &GpuContext, mesh: &CurtainMesh) {
        let vertices: Vec<Vertex> = mesh
            .positions
            .iter()
            .zip(&mesh.normals)
            .zip(&mesh.uvs)
            .map(|((p, n), uv)| Vertex {
                position: p.as_vec3().to_array(),
                normal: n.as_vec3().to_array(),
                uv: [uv[0] as f32, uv[1] as f32],
            })
            .collect();
        let mut order: Vec<(f64, usize)> = mesh
            .triangles
            .iter()
            .enumerate()
            .map(|(k, t)| {
                let c = (mesh.positions[t[0] as usize]
                    + mesh.positions[t[1] as usize]
                    + mesh.positions[t[2] as usize])
                    / 3.0;
                (c.distance_squared(self.camera_position), k)
            })
            .collect();
        // Farthest first; ties by index, so no two keys are equal and the unstable sort's
        // order is deterministic.
        order.sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        let indices: Vec<u32> = order.iter().flat_map(|&(_, k)| mesh.triangles[k]).collect();
        let write = |slot: &mut Option<(wgpu::Buffer, usize)>,
                     bytes: &[u8],
                     usage: wgpu::BufferUsages,
                     label: &str| {
            match slot {
                Some((buffer, len)) if *len == bytes.len() => {
                    ctx.queue.write_buffer(buffer, 0, bytes)
                }
                _ => {
                    *slot = Some((
                        ctx.device
                            .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                                label: Some(label),
                                contents: bytes,
                                usage: usage | wgpu::BufferUsages::COPY_DST,
                            }),
                        bytes.len(),
                    ))
                }
            }
        };
        write(
            &mut self.vertex_buffer,
            bytemuck::cast_slice(&vertices),
            wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::STORAGE,
            "vertices",
        );
        self.n_vertices = vertices.len() as u32;
        if let Some((sun, size, spread)) = self.shadow_fit {
            self.shadow_params = shadow::fit(mesh, sun, size, spread);
        }
        let lobe_bytes = vertices.len() * LOBE_BYTES_PER_VERTEX as usize;
        if self
            .lobe_buffer
            .as_ref()
            .is_none_or(|(_, len)| *len != lobe_bytes)
        {
            self.lobe_buffer = Some((
                ctx.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("lobe means"),
                    size: lobe_bytes.max(16) as u64,
                    usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::STORAGE,
                    mapped_at_creation: false,
                }),
                lobe_bytes,
            ));
        }
        write(
            &mut self.index_buffer,
            bytemuck::cast_slice(&indices),
            wgpu::BufferUsages::INDEX,
            "indices",
        );
    }

    /// Encodes the two passes for `mesh` into the renderer's target.
    fn encode(&mut self, ctx: &GpuContext, mesh: &CurtainMesh) -> wgpu::CommandEncoder {
        self.upload(ctx, mesh);
        let mut encoder = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("frame"),
            });
        if let (Some((vb, _)), Some((ib, len))) = (&self.vertex_buffer, &self.index_buffer) {
            self.shadow.encode(
                &ctx.queue,
                &mut encoder,
                &self.bind_group,
                &self.shadow_params,
                vb,
                ib,
                (*len / 4) as u32,
            );
        }
        if let (Some((vb, _)), Some((lb, _))) = (&self.vertex_buffer, &self.lobe_buffer)
            && self.n_vertices > 0
        {
            let group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("lobes"),
                layout: &self.lobes_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: vb.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: lb.as_entire_binding(),
                    },
                ],
            });
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("lobes"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.lobes);
            pass.set_bind_group(0, &self.bind_group, &[]);
            pass.set_bind_group(1, &self.shadow.read_group, &[]);
            pass.set_bind_group(2, &group, &[]);
            pass.set_bind_group(3, &self.shadow.pyramid_group, &[]);
            pass.dispatch_workgroups(self.n_vertices.div_ceil(LOBE_WORKGROUP), 1, 1);
        }
        let target_view = self.target.create_view(&Default::default());
        let resolve_view = self
            .resolve
            .as_ref()
            .map(|t| t.create_view(&Default::default()));
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("frame"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &target_view,
                    depth_slice: None,
                    resolve_target: resolve_view.as_ref(),
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.bind_group, &[]);
            pass.set_bind_group(1, &self.shadow.read_group, &[]);
            pass.set_bind_group(2, &self.room_group, &[]);
            pass.set_bind_group(3, &self.shadow.pyramid_group, &[]);
            pass.set_pipeline(&self.background);
            pass.draw(0..3, 0..1);
            if let Some(floor) = &self.floor {
                pass.set_pipeline(floor);
                pass.draw(0..6, 0..1);
            }
            if let (Some((vb, _)), Some((ib, len)), Some((lb, _))) =
                (&self.vertex_buffer, &self.index_buffer, &self.lobe_buffer)
            {
                pass.set_pipeline(&self.curtain);
                pass.set_vertex_buffer(0, vb.slice(..));
                pass.set_vertex_buffer(1, lb.slice(..));
                pass.set_index_buffer(ib.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..(*len / 4) as u32, 0, 0..1);
            }
        }
        encoder
    }

    /// Renders one frame and reads it back as linear radiance.
    pub fn render(
        &mut self,
        ctx: &GpuContext,
        mesh: &CurtainMesh,
    ) -> Result<LinearImage, RenderError> {
        let mut image = LinearImage::new(self.width, self.height);
        self.render_half(ctx, mesh, |k, rgb| {
            image.pixels[k] = rgb.map(half_to_f32);
        })?;
        Ok(image)
    }

    /// Renders one frame and encodes it for `display` as 8-bit sRGB RGBA: the same bytes as
    /// `render(ctx, mesh)?.to_rgba8(display)`, read from the target's half floats through a
    /// table of what `display` makes of each of the 65 536 (built once per display).
    pub fn render_rgba8(
        &mut self,
        ctx: &GpuContext,
        mesh: &CurtainMesh,
        display: &Display,
    ) -> Result<Vec<u8>, RenderError> {
        if self.srgb_table.as_ref().is_none_or(|(d, _)| d != display) {
            let table = (0..=u16::MAX)
                .map(|h| display.to_srgb8(DVec3::splat(f64::from(half_to_f32(h))))[0])
                .collect();
            self.srgb_table = Some((*display, table));
        }
        let mut rgba = vec![255u8; self.width as usize * self.height as usize * 4];
        let mut table = self.srgb_table.take().map(|(_, t)| t).unwrap_or_default();
        let result = self.render_half(ctx, mesh, |k, rgb| {
            for c in 0..3 {
                rgba[k * 4 + c] = table[usize::from(rgb[c])];
            }
        });
        self.srgb_table = Some((*display, std::mem::take(&mut table)));
        result.map(|()| rgba)
    }

    /// Renders one frame and hands each pixel's red, green and blue half floats (row-major
    /// index, bits) to `pixel`.
    fn render_half(
        &mut self,
        ctx: &GpuContext,
        mesh: &CurtainMesh,
        mut pixel: impl FnMut(usize, [u16; 3]),
    ) -> Result<(), RenderError> {
        let mut encoder = self.encode(ctx, mesh);
        let source = self.resolve.as_ref().unwrap_or(&self.target);
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: source,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d {
                width: self.width,
                height: self.height,
                depth_or_array_layers: 1,
            },
        );
        ctx.queue.submit([encoder.finish()]);
        let slice = self.readback.slice(..);
        let (tx, rx) = mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        ctx.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Gpu(format!("waiting for the frame: {e}")))?;
        rx.recv()
            .map_err(|e| RenderError::Gpu(format!("readback channel: {e}")))?
            .map_err(|e| RenderError::Gpu(format!("mapping the frame: {e}")))?;
        {
            let data = slice
                .get_mapped_range()
                .map_err(|e| RenderError::Gpu(format!("reading the frame: {e}")))?;
            let width = self.width as usize;
            for y in 0..self.height as usize {
                let row = &data[y * self.padded_row as usize..][..width * 8];
                for (x, px) in row.chunks_exact(8).enumerate() {
                    let h = |k: usize| u16::from_le_bytes([px[2 * k], px[2 * k + 1]]);
                    pixel(y * width + x, [h(0), h(1), h(2)]);
                }
            }
        }
        self.readback.unmap();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn half_float_conversion_round_trips() {
        for v in [
            0.0f32, 1.0, 0.5, 0.1, 3.25, 1e-3, 6.1e-5, 1e-6, 1000.0, 65504.0,
        ] {
            let back = half_to_f32(f32_to_half(v));
            assert!((back - v).abs() <= v * 1e-3 + 6e-8, "{v} → {back}");
        }
    }

    #[test]
    fn mip_chain_keeps_the_mean() {
        let base: Vec<u8> = (0..64 * 64).map(|k| ((k * 37) % 256) as u8).collect();
        let chain = mip_chain(64, &base);
        assert_eq!(chain.len(), 7);
        let mean = |v: &[u8]| v.iter().map(|&c| f64::from(c)).sum::<f64>() / v.len() as f64;
        for level in &chain {
            assert!((mean(level) - mean(&base)).abs() < 1.0);
        }
    }
}
