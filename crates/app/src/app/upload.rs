//! Frame upload to the GPU. With eframe's wgpu renderer each view owns a native texture in the
//! frames' own format (RGBA8, the bytes as decoded), and a new frame is one `write_texture` of
//! those bytes: no per-frame conversion into egui's `ColorImage` and no copy through egui's
//! texture deltas. Without it (the headless test harness) frames go through egui's textures.

use eframe::egui_wgpu::RenderState;
use eframe::wgpu;

/// One view's native texture.
pub(crate) struct NativeTexture {
    texture: wgpu::Texture,
    pub(crate) id: egui::TextureId,
    size: [u32; 2],
    nearest: bool,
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
        Self {
            texture,
            id,
            size: [width, height],
            nearest,
        }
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
