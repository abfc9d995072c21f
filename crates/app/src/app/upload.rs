//! Frame upload to the GPU. With eframe's wgpu renderer each view owns a native texture in the
//! frames' own format (RGBA8, the bytes as decoded), and a new frame is one `write_texture` of
//! those bytes: no per-frame conversion into egui's `ColorImage` and no copy through egui's
//! texture deltas. Without it (the headless test harness) frames go through egui's textures.
//!
//! A view shown at a whole number of screen pixels per stimulus pixel is drawn by its own
//! pipeline ([`ViewCallback`]): each screen pixel fetches its texel (`textureLoad`, no sampler,
//! no blending), so the stimulus's bytes reach a non-sRGB framebuffer exactly as baked. On a
//! software rasteriser this is also far cheaper per pixel than egui's sampled, blended quads.

use eframe::egui_wgpu::RenderState;
use eframe::wgpu;

/// One view's native texture.
pub(crate) struct NativeTexture {
    texture: wgpu::Texture,
    pub(crate) id: egui::TextureId,
    size: [u32; 2],
    nearest: bool,
    /// The texture for [`ViewCallback`] (when the framebuffer is not sRGB).
    direct: Option<wgpu::BindGroup>,
}

impl NativeTexture {
    /// A `width`×`height` texture registered with egui's renderer, sampled nearest (shown at a
    /// whole number of screen pixels per texel) or bilinear.
    pub(crate) fn new(state: &RenderState, width: u32, height: u32, nearest: bool) -> Self {
        let texture = state.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("lacelab view"),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            // egui's renderer takes native textures as Rgba8Unorm and the bytes as they are
            // (gamma-encoded, as egui blends), like its own sRGB textures once sampled.
            format: wgpu::TextureFormat::Rgba8Unorm,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        let id = state.renderer.write().register_native_texture(
            &state.device,
            &view,
            if nearest {
                wgpu::FilterMode::Nearest
            } else {
                wgpu::FilterMode::Linear
            },
        );
        let direct = (!state.target_format.is_srgb()).then(|| {
            let mut renderer = state.renderer.write();
            let resources = &mut renderer.callback_resources;
            if resources.get::<ViewPipeline>().is_none() {
                resources.insert(ViewPipeline::new(&state.device, state.target_format));
            }
            let layout = &resources.get::<ViewPipeline>().expect("inserted").layout;
            state.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("lacelab view frame"),
                layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: wgpu::BindingResource::TextureView(&view),
                }],
            })
        });
        Self {
            texture,
            id,
            size: [width, height],
            nearest,
            direct,
        }
    }

    /// The paint callback that draws this texture texel for pixel into `rect` (a whole number
    /// of screen pixels per texel), if the framebuffer allows it.
    pub(crate) fn direct(&self, rect: egui::Rect) -> Option<egui::PaintCallback> {
        let bind_group = self.direct.clone().filter(|_| self.nearest)?;
        Some(eframe::egui_wgpu::Callback::new_paint_callback(
            rect,
            ViewCallback { bind_group },
        ))
    }

    pub(crate) fn fits(&self, width: u32, height: u32, nearest: bool) -> bool {
        self.size == [width, height] && self.nearest == nearest
    }

    /// Uploads one frame (`rgba`: width × height × 4 bytes).
    pub(crate) fn write(&self, state: &RenderState, rgba: &[u8]) {
        let [width, height] = self.size;
        if rgba.len() != (width * height * 4) as usize {
            return;
        }
        state.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &self.texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            rgba,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(4 * width),
                rows_per_image: Some(height),
            },
            wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
        );
    }

    /// Gives the texture id back to the renderer.
    pub(crate) fn free(self, state: &RenderState) {
        state.renderer.write().free_texture(&self.id);
    }
}

/// The pipeline of [`ViewCallback`], kept in the renderer's callback resources.
struct ViewPipeline {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
}

const VIEW_SHADER: &str = r"
@group(0) @binding(0) var frame: texture_2d<f32>;

struct Out {
    @builtin(position) position: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

// A triangle strip over the whole viewport (the callback's rect).
@vertex
fn vs(@builtin(vertex_index) i: u32) -> Out {
    let uv = vec2<f32>(f32(i & 1u), f32((i >> 1u) & 1u));
    var out: Out;
    out.position = vec4<f32>(uv.x * 2.0 - 1.0, 1.0 - uv.y * 2.0, 0.0, 1.0);
    out.uv = uv;
    return out;
}

// The texel under the pixel's centre, as stored.
@fragment
fn fs(in: Out) -> @location(0) vec4<f32> {
    let size = vec2<f32>(textureDimensions(frame));
    let texel = vec2<i32>(min(floor(in.uv * size), size - vec2<f32>(1.0)));
    return textureLoad(frame, texel, 0);
}
";

impl ViewPipeline {
    fn new(device: &wgpu::Device, format: wgpu::TextureFormat) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("lacelab view"),
            source: wgpu::ShaderSource::Wgsl(VIEW_SHADER.into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("lacelab view"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Texture {
                    multisampled: false,
                    sample_type: wgpu::TextureSampleType::Float { filterable: false },
                    view_dimension: wgpu::TextureViewDimension::D2,
                },
                count: None,
            }],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("lacelab view"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        // egui's render pass as eframe sets it up here: one sample, no depth buffer.
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("lacelab view"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs"),
                buffers: &[],
                compilation_options: wgpu::PipelineCompilationOptions::default(),
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleStrip,
                ..Default::default()
            },
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs"),
                targets: &[Some(wgpu::ColorTargetState {
                    format,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
                compilation_options: wgpu::PipelineCompilationOptions::default(),
            }),
            multiview_mask: None,
            cache: None,
        });
        Self { pipeline, layout }
    }
}

/// Draws one view's texture into the callback's rect, texel for pixel.
struct ViewCallback {
    bind_group: wgpu::BindGroup,
}

impl eframe::egui_wgpu::CallbackTrait for ViewCallback {
    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        render_pass: &mut wgpu::RenderPass<'static>,
        resources: &eframe::egui_wgpu::CallbackResources,
    ) {
        let Some(p) = resources.get::<ViewPipeline>() else {
            return;
        };
        render_pass.set_pipeline(&p.pipeline);
        render_pass.set_bind_group(0, &self.bind_group, &[]);
        render_pass.draw(0..4, 0..1);
    }
}
