//! The realtime path's sun shadow: a filtered transmittance shadow map of the curtain in depth
//! slices (the method is described in `shaders/shadow.wgsl`).
//!
//! Per frame the map is fitted to the curtain as the sun sees it (an orthographic box around the
//! mesh's light-space bounds), the curtain drawn into it twice (nearest depth, then every layer
//! into its slice), and the frame's passes read it: the curtain's own sunlit yarn
//! (self-shadowing by its folds), the floor's sun patch (the lace pattern and the folds, and the
//! light the yarn scatters), also in the lobe means behind the fabric.
//!
//! The scattered light is spread over two discs whose radii per metre of distance below the
//! curtain are the tangents of the median angles of the yarn's two Henyey–Greenstein lobes
//! (cos θ_½ = g(3 − g²)/2, the lobe's half-energy cone), the narrow disc taking the directional
//! lobe's share of the transmitted light and the broad one the rest. That spread is the
//! approximation; the accurate path gathers the scattered light exactly, and the two are
//! compared on the floor (`tests/sun_shadow.rs`).

use glam::DVec3;

use crate::envmap::ShadingTables;
use crate::look::FabricLook;
use crate::mesh::CurtainMesh;

/// Upper edges of the depth slices behind a texel's nearest layer, m (`SLICE_EDGES` in
/// shadow.wgsl; slice 3 holds everything beyond the last).
pub const SLICE_EDGES_M: [f64; 3] = [0.01, 0.04, 0.12];

/// Cells per side of the scattered light's pyramid's finest level and its levels
/// (`PYRAMID_SIDE`, `PYRAMID_LEVELS` in shadow.wgsl).
const PYRAMID_SIDE: u64 = 128;
const PYRAMID_LEVELS: u32 = 8;
/// `@workgroup_size` of the pyramid's compute entry points.
const PYRAMID_WORKGROUP: u32 = 64;

const TRANSMITTANCE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// `Shadow` in shadow.wgsl.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct ShadowParams {
    pub ex: [f32; 4],
    pub ey: [f32; 4],
    pub ez: [f32; 4],
    /// Texels per side, depth range (m), a texel's larger side (m), 1 when there is a map.
    pub map: [f32; 4],
    /// The curtain's mean light-space depth, narrow and broad radius per metre, narrow share.
    pub scatter: [f32; 4],
}

impl ShadowParams {
    /// No map this frame: every receiver reads full sun and no scattered light.
    pub fn off(size: u32) -> Self {
        ShadowParams {
            ex: [0.0; 4],
            ey: [0.0; 4],
            ez: [0.0; 4],
            map: [size.max(1) as f32, 1.0, 1.0, 0.0],
            scatter: [0.0; 4],
        }
    }
}

/// How the yarn's scattered sunlight spreads below the curtain (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Spread {
    pub narrow_per_m: f64,
    pub broad_per_m: f64,
    pub narrow_share: f64,
}

/// Tangent of a Henyey–Greenstein lobe's half-energy angle, at most 2 (63°): the lobe's median
/// cosine is g(3 − g²)/2 (the HG sampling formula at ξ = ½).
fn median_tangent(g: f64) -> f64 {
    let c = (g * (3.0 - g * g) / 2.0).clamp(0.0, 1.0);
    if c <= 0.0 {
        return 2.0;
    }
    ((1.0 - c * c).max(0.0).sqrt() / c).min(2.0)
}

impl Spread {
    pub fn of(look: &FabricLook, tables: &ShadingTables, sun_mu: f64) -> Self {
        let p = &look.btdf.params;
        let [t_d, t_s, t_r, _] = tables.at(sun_mu);
        let total = t_d + t_s + t_r;
        Spread {
            narrow_per_m: median_tangent(p.g_spec),
            broad_per_m: median_tangent(p.g_diff),
            narrow_share: if total > 0.0 { t_s / total } else { 0.0 },
        }
    }
}

/// The map's light-space box around `mesh` for a sun toward `sun` (unit), `size` texels per side
/// (`map[3] == 0`, no map, for an empty mesh or a size of 0).
pub(crate) fn fit(mesh: &CurtainMesh, sun: DVec3, size: u32, spread: Spread) -> ShadowParams {
    if mesh.positions.is_empty() || size == 0 {
        return ShadowParams::off(size);
    }
    let ez = -sun.normalize();
    let helper = if ez.y.abs() < 0.9 { DVec3::Y } else { DVec3::X };
    let ex = helper.cross(ez).normalize();
    let ey = ez.cross(ex);
    let (mut lo, mut hi) = (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY));
    let mut depth_sum = 0.0;
    for p in &mesh.positions {
        let q = DVec3::new(p.dot(ex), p.dot(ey), p.dot(ez));
        lo = lo.min(q);
        hi = hi.max(q);
        depth_sum += q.z;
    }
    // A margin of a centimetre and a texel or two, so no layer is clipped at the edges.
    let margin = 0.01 + 2.0 * (hi.x - lo.x).max(hi.y - lo.y) / f64::from(size);
    let (x0, x1) = (lo.x - margin, hi.x + margin);
    let (y0, y1) = (lo.y - margin, hi.y + margin);
    let (z0, z1) = (lo.z - 0.01, hi.z + 0.01);
    let (hx, hy, range) = (0.5 * (x1 - x0), 0.5 * (y1 - y0), z1 - z0);
    let (xc, yc) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    let row = |axis: DVec3, centre: f64, half: f64| {
        let a = axis / half;
        [a.x as f32, a.y as f32, a.z as f32, (-centre / half) as f32]
    };
    let mean_depth = depth_sum / mesh.positions.len() as f64;
    ShadowParams {
        ex: row(ex, xc, hx),
        ey: row(ey, yc, hy),
        ez: {
            let a = ez / range;
            [a.x as f32, a.y as f32, a.z as f32, (-z0 / range) as f32]
        },
        map: [
            size as f32,
            range as f32,
            (2.0 * hx.max(hy) / f64::from(size)) as f32,
            1.0,
        ],
        scatter: [
            ((mean_depth - z0) / range) as f32,
            spread.narrow_per_m as f32,
            spread.broad_per_m as f32,
            spread.narrow_share as f32,
        ],
    }
}

/// The map's textures, pipelines and bind groups.
pub(crate) struct ShadowMap {
    size: u32,
    uniform: wgpu::Buffer,
    depth_view: wgpu::TextureView,
    slice_views: [wgpu::TextureView; 2],
    depth_pipeline: wgpu::RenderPipeline,
    slice_pipeline: wgpu::RenderPipeline,
    depth_group: wgpu::BindGroup,
    slice_group: wgpu::BindGroup,
    scatter_base: wgpu::ComputePipeline,
    scatter_levels: wgpu::ComputePipeline,
    pyramid_write_group: wgpu::BindGroup,
    /// The map, bound at group 1 by the frame's passes.
    pub read_layout: wgpu::BindGroupLayout,
    pub read_group: wgpu::BindGroup,
    /// The scattered light's pyramid, bound at group 3 by the passes that draw the floor.
    pub pyramid_layout: wgpu::BindGroupLayout,
    pub pyramid_group: wgpu::BindGroup,
}

impl ShadowMap {
    /// A map of `size` texels per side (at least 1; a map that is never drawn reads as no
    /// shadow). `scene` is the scene's bind group layout (group 0), `vertex` the curtain's
    /// vertex layout (position, normal, uv).
    pub fn new(
        device: &wgpu::Device,
        scene: &wgpu::BindGroupLayout,
        shader: &wgpu::ShaderModule,
        compilation_options: &wgpu::PipelineCompilationOptions<'_>,
        vertex: wgpu::VertexBufferLayout<'_>,
        size: u32,
    ) -> Self {
        let size = size.max(1);
        let uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("shadow params"),
            size: std::mem::size_of::<ShadowParams>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let texture = |label: &str, format: wgpu::TextureFormat| {
            device
                .create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size: wgpu::Extent3d {
                        width: size,
                        height: size,
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                        | wgpu::TextureUsages::TEXTURE_BINDING,
                    view_formats: &[],
                })
                .create_view(&Default::default())
        };
        let depth_view = texture("shadow depth", DEPTH_FORMAT);
        let slice_views =
            ["shadow transmittance", "shadow scatter"].map(|l| texture(l, TRANSMITTANCE_FORMAT));

        let uniform_entry = |visibility| wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let texture_entry = |binding, visibility, sample_type| wgpu::BindGroupLayoutEntry {
            binding,
            visibility,
            ty: wgpu::BindingType::Texture {
                sample_type,
                view_dimension: wgpu::TextureViewDimension::D2,
                multisampled: false,
            },
            count: None,
        };
        let depth_sample = wgpu::TextureSampleType::Depth;
        let float_sample = wgpu::TextureSampleType::Float { filterable: false };
        let stages = wgpu::ShaderStages::FRAGMENT | wgpu::ShaderStages::COMPUTE;
        let depth_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadow depth"),
            entries: &[uniform_entry(wgpu::ShaderStages::VERTEX)],
        });
        let slice_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadow slices"),
            entries: &[
                uniform_entry(wgpu::ShaderStages::VERTEX_FRAGMENT),
                texture_entry(1, wgpu::ShaderStages::FRAGMENT, depth_sample),
            ],
        });
        let read_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadow read"),
            entries: &[
                uniform_entry(stages),
                texture_entry(1, stages, depth_sample),
                texture_entry(2, stages, float_sample),
                texture_entry(3, stages, float_sample),
            ],
        });
        fn view_entry(binding: u32, view: &wgpu::TextureView) -> wgpu::BindGroupEntry<'_> {
            wgpu::BindGroupEntry {
                binding,
                resource: wgpu::BindingResource::TextureView(view),
            }
        }
        let uniform_binding = wgpu::BindGroupEntry {
            binding: 0,
            resource: uniform.as_entire_binding(),
        };
        let depth_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("shadow depth"),
            layout: &depth_layout,
            entries: std::slice::from_ref(&uniform_binding),
        });
        let slice_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("shadow slices"),
            layout: &slice_layout,
            entries: &[uniform_binding.clone(), view_entry(1, &depth_view)],
        });
        let read_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("shadow read"),
            layout: &read_layout,
            entries: &[
                uniform_binding,
                view_entry(1, &depth_view),
                view_entry(2, &slice_views[0]),
                view_entry(3, &slice_views[1]),
            ],
        });

        let pyramid_cells: u64 = (0..PYRAMID_LEVELS)
            .map(|l| (PYRAMID_SIDE >> l).pow(2))
            .sum();
        let pyramid = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("scattered light pyramid"),
            size: pyramid_cells * 8,
            usage: wgpu::BufferUsages::STORAGE,
            mapped_at_creation: false,
        });
        let storage_layout = |label, read_only| {
            device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(label),
                entries: &[wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: stages,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Storage { read_only },
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                }],
            })
        };
        let pyramid_write_layout = storage_layout("pyramid write", false);
        let pyramid_layout = storage_layout("pyramid read", true);
        let pyramid_group_of = |layout: &wgpu::BindGroupLayout| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("pyramid"),
                layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: pyramid.as_entire_binding(),
                }],
            })
        };
        let pyramid_write_group = pyramid_group_of(&pyramid_write_layout);
        let pyramid_group = pyramid_group_of(&pyramid_layout);
        let pyramid_pipeline_layout =
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("pyramid"),
                bind_group_layouts: &[Some(scene), Some(&read_layout), Some(&pyramid_write_layout)],
                immediate_size: 0,
            });
        let compute = |entry: &str| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&pyramid_pipeline_layout),
                module: shader,
                entry_point: Some(entry),
                compilation_options: compilation_options.clone(),
                cache: None,
            })
        };
        let scatter_base = compute("cs_scatter_base");
        let scatter_levels = compute("cs_scatter_levels");

        let pipeline_layout = |label, group: &wgpu::BindGroupLayout| {
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(label),
                bind_group_layouts: &[Some(scene), None, Some(group)],
                immediate_size: 0,
            })
        };
        let primitive = wgpu::PrimitiveState {
            cull_mode: None,
            ..Default::default()
        };
        let vertex_state = wgpu::VertexState {
            module: shader,
            entry_point: Some("vs_shadow"),
            compilation_options: compilation_options.clone(),
            buffers: &[Some(vertex)],
        };
        let depth_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("shadow depth"),
            layout: Some(&pipeline_layout("shadow depth", &depth_layout)),
            vertex: vertex_state.clone(),
            primitive,
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: Default::default(),
            fragment: None,
            multiview_mask: None,
            cache: None,
        });
        let multiply = wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::Zero,
            dst_factor: wgpu::BlendFactor::Src,
            operation: wgpu::BlendOperation::Add,
        };
        let add = wgpu::BlendComponent {
            src_factor: wgpu::BlendFactor::One,
            dst_factor: wgpu::BlendFactor::One,
            operation: wgpu::BlendOperation::Add,
        };
        let target = |c: wgpu::BlendComponent| {
            Some(wgpu::ColorTargetState {
                format: TRANSMITTANCE_FORMAT,
                blend: Some(wgpu::BlendState { color: c, alpha: c }),
                write_mask: wgpu::ColorWrites::ALL,
            })
        };
        let slice_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("shadow slices"),
            layout: Some(&pipeline_layout("shadow slices", &slice_layout)),
            vertex: vertex_state,
            primitive,
            depth_stencil: None,
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: shader,
                entry_point: Some("fs_shadow_slices"),
                compilation_options: compilation_options.clone(),
                targets: &[target(multiply), target(add)],
            }),
            multiview_mask: None,
            cache: None,
        });
        Self {
            size,
            uniform,
            depth_view,
            slice_views,
            depth_pipeline,
            slice_pipeline,
            depth_group,
            slice_group,
            scatter_base,
            scatter_levels,
            pyramid_write_group,
            read_layout,
            read_group,
            pyramid_layout,
            pyramid_group,
        }
    }

    /// Writes the frame's box (`map[3] == 0`: no map this frame, nothing drawn) and, when
    /// there is one, encodes the two passes drawing `indices` triangles of `vertices` and the
    /// scattered light's pyramid.
    #[allow(clippy::too_many_arguments)]
    pub fn encode(
        &self,
        queue: &wgpu::Queue,
        encoder: &mut wgpu::CommandEncoder,
        scene: &wgpu::BindGroup,
        params: &ShadowParams,
        vertices: &wgpu::Buffer,
        indices: &wgpu::Buffer,
        index_count: u32,
    ) {
        debug_assert_eq!(params.map[0], self.size as f32);
        queue.write_buffer(&self.uniform, 0, bytemuck::bytes_of(params));
        if params.map[3] < 0.5 || index_count == 0 {
            return;
        }
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("shadow depth"),
                color_attachments: &[],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth_view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Store,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.depth_pipeline);
            pass.set_bind_group(0, scene, &[]);
            pass.set_bind_group(2, &self.depth_group, &[]);
            pass.set_vertex_buffer(0, vertices.slice(..));
            pass.set_index_buffer(indices.slice(..), wgpu::IndexFormat::Uint32);
            pass.draw_indexed(0..index_count, 0, 0..1);
        }
        let clear = |value: f64| wgpu::Operations {
            load: wgpu::LoadOp::Clear(wgpu::Color {
                r: value,
                g: value,
                b: value,
                a: value,
            }),
            store: wgpu::StoreOp::Store,
        };
        let attachments: Vec<Option<wgpu::RenderPassColorAttachment<'_>>> = self
            .slice_views
            .iter()
            .zip([1.0, 0.0])
            .map(|(view, value)| {
                Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: clear(value),
                })
            })
            .collect();
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("shadow slices"),
            color_attachments: &attachments,
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.slice_pipeline);
        pass.set_bind_group(0, scene, &[]);
        pass.set_bind_group(2, &self.slice_group, &[]);
        pass.set_vertex_buffer(0, vertices.slice(..));
        pass.set_index_buffer(indices.slice(..), wgpu::IndexFormat::Uint32);
        pass.draw_indexed(0..index_count, 0, 0..1);
        drop(pass);
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("scattered light pyramid"),
            timestamp_writes: None,
        });
        pass.set_bind_group(0, scene, &[]);
        pass.set_bind_group(1, &self.read_group, &[]);
        pass.set_bind_group(2, &self.pyramid_write_group, &[]);
        pass.set_pipeline(&self.scatter_base);
        pass.dispatch_workgroups(
            (PYRAMID_SIDE * PYRAMID_SIDE).div_ceil(u64::from(PYRAMID_WORKGROUP)) as u32,
            1,
            1,
        );
        pass.set_pipeline(&self.scatter_levels);
        pass.dispatch_workgroups(1, 1, 1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The value of `const NAME … = VALUE;` in the realtime shader's source, as written.
    fn shader_const(name: &str) -> String {
        let source = crate::gpu::REALTIME_METHOD.shader;
        let line = source
            .lines()
            .find(|l| l.starts_with(&format!("const {name}")))
            .unwrap_or_else(|| panic!("no const {name} in the shader"));
        let value = line.split_once('=').expect("a value").1;
        value.trim().trim_end_matches(';').to_string()
    }

    #[test]
    fn the_shader_uses_the_slices_and_pyramid_written_here() {
        let edges = shader_const("SLICE_EDGES");
        let inner = edges
            .strip_prefix("vec3<f32>(")
            .and_then(|s| s.strip_suffix(')'))
            .expect("vec3<f32>(…)");
        let parsed: Vec<f64> = inner
            .split(',')
            .map(|s| s.trim().parse().expect("a number"))
            .collect();
        assert_eq!(parsed, SLICE_EDGES_M);
        assert_eq!(
            shader_const("PYRAMID_SIDE: u32"),
            format!("{PYRAMID_SIDE}u")
        );
        assert_eq!(
            shader_const("PYRAMID_LEVELS: u32"),
            format!("{PYRAMID_LEVELS}u")
        );
    }

    fn apply(row: [f32; 4], p: DVec3) -> f64 {
        f64::from(row[0]) * p.x
            + f64::from(row[1]) * p.y
            + f64::from(row[2]) * p.z
            + f64::from(row[3])
    }

    const SPREAD: Spread = Spread {
        narrow_per_m: 0.3,
        broad_per_m: 2.0,
        narrow_share: 0.5,
    };

    #[test]
    fn the_box_holds_every_vertex_inside_the_map() {
        let mut mesh = CurtainMesh::flat_patch(0.0, 1.25, 0.0, 1.2, 1.7, 12);
        for p in &mut mesh.positions {
            p.z = 0.05 * (p.x * 15.0).sin();
        }
        for sun in [
            crate::lighting::sun_direction(40.0, 20.0),
            crate::lighting::sun_direction(8.0, -25.0),
            crate::lighting::sun_direction(89.0, 0.0),
        ] {
            let s = fit(&mesh, sun, 512, SPREAD);
            assert_eq!(s.map[3], 1.0);
            for p in &mesh.positions {
                let (x, y, z) = (apply(s.ex, *p), apply(s.ey, *p), apply(s.ez, *p));
                assert!(x.abs() < 0.999 && y.abs() < 0.999, "{x} {y}");
                assert!((0.0..1.0).contains(&z), "{z}");
            }
            // Depth grows along the sun's light: a point further along it is deeper.
            let p = mesh.positions[0];
            let deeper = p - sun * 0.1;
            let dz = (apply(s.ez, deeper) - apply(s.ez, p)) * f64::from(s.map[1]);
            assert!((dz - 0.1).abs() < 1e-6, "{dz}");
            // The texel's side covers the box.
            assert!(s.map[2] > 0.0 && s.map[2] < 0.01);
        }
    }

    #[test]
    fn no_mesh_or_no_map_draws_nothing() {
        let empty = CurtainMesh {
            positions: Vec::new(),
            normals: Vec::new(),
            uvs: Vec::new(),
            triangles: Vec::new(),
        };
        assert_eq!(fit(&empty, DVec3::Y, 256, SPREAD).map[3], 0.0);
        let mesh = CurtainMesh::flat_patch(0.0, 0.5, 0.0, 1.0, 1.0, 4);
        assert_eq!(fit(&mesh, DVec3::Y, 0, SPREAD).map[3], 0.0);
    }

    #[test]
    fn median_angles_follow_the_lobe() {
        // cos θ_½ = g(3 − g²)/2, checked against the CDF of HG in cos θ at ½.
        for g in [0.1f64, 0.5, 0.85, 0.97] {
            let c = g * (3.0 - g * g) / 2.0;
            // HG's CDF in μ = cos θ: (1 − g²)/(2g)·(1/√(1 + g² − 2gμ) − 1/(1 + g)).
            let cdf = |mu: f64| {
                (1.0 - g * g) / (2.0 * g)
                    * (1.0 / (1.0 + g * g - 2.0 * g * mu).sqrt() - 1.0 / (1.0 + g))
            };
            assert!((cdf(c) - 0.5).abs() < 1e-9, "g {g}: {}", cdf(c));
            let t = median_tangent(g);
            assert!((t - ((1.0 - c * c).sqrt() / c).min(2.0)).abs() < 1e-12);
        }
        assert_eq!(median_tangent(-0.5), 2.0);
    }
}
