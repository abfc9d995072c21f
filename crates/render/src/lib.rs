//! lacelab-render: turns a fabric's optics and a curtain animation into the images participants
//! see.
//!
//! One scene description, [`SceneSetup`] (a [`Lighting`] — sky through the window, sun, room —,
//! a [`Camera`], a [`FabricLook`] — the fabric's BTDF, BRDF and [`LacePattern`] —, image size and
//! [`Display`]), and the curtain's shape per frame, [`CurtainMesh`] (from a cloth animation
//! cache), are drawn by two paths:
//!
//! * [`RealtimeRenderer`] (wgpu, WGSL): the BTDF from crates/btdf's baked [`lacelab_btdf::BtdfLut`]
//!   (uploaded with its own warp), the BRDF analytic, the environment through prefiltered cube
//!   maps, MSAA; offscreen, and the pipeline the rating app draws with.
//! * [`render_accurate`] (CPU, rayon): the exact `WovenModel`/`BrdfParams` evaluated per sample
//!   with importance-sampled lobes, supersampled; also the fallback where no GPU adapter exists.
//!
//! Both produce a [`LinearImage`] in linear radiance; one exposure and one named tone map
//! ([`ToneMap`]) turn it into sRGB, the same for both. [`compare_images`] measures how far the
//! fast path is from the accurate one.
//!
//! How the pattern's holes and the BTDF's gap term I_D share the gap light (so that it is not
//! counted twice) is written once, in the `look` module's documentation ([`FabricLook`]).
//!
//! Conventions: world frame y up, the curtain near the plane z = 0, the window wall behind it at
//! negative z, the room (and the camera) at positive z. The fabric's local frame has its normal
//! on +z facing the viewer (both sides of the fabric scatter alike); directions point away from
//! the surface, as in crates/btdf. The renderer knows nothing of experiments, egui or the
//! terminal, and prints nothing.

mod accurate;
mod camera;
mod color;
mod envmap;
mod error;
mod gpu;
mod image_file;
mod lighting;
mod look;
mod mesh;
mod pattern;
mod scene;
mod shadow;

pub use accurate::{ACCURATE_METHOD, AccurateSettings, FloorSun, render_accurate};
pub use camera::{
    Bounds, Camera, CameraChoice, CameraPreset, DEFAULT_FOV_DEG, FIT_FILL, FIT_SNAP_M,
    camera_from_scene,
};
pub use color::{Display, ToneMap, srgb_decode, srgb_encode};
pub use envmap::{CubeMap, PrefilterSettings, PrefilteredEnvironment, ShadingTables};
pub use error::RenderError;
pub use gpu::{
    GpuContext, REALTIME_METHOD, RealtimeMethod, RealtimeRenderer, RealtimeSettings,
    require_adapter,
};
pub use lighting::{LightPreset, Lighting, Room, SkyMap, Sun, sun_direction};
pub use look::FabricLook;
pub use mesh::{Bvh, CurtainMesh, FabricSize, Hit, check_cache};
pub use pattern::{LacePattern, Motif, PATTERN_TEXELS};
pub use scene::{ImageDifference, LinearImage, RenderPath, SceneSetup, compare_images, write_png};
pub use shadow::SLICE_EDGES_M;
