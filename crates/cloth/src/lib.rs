//! Curtain motion for lacelab: XPBD small-step cloth simulation in f64, driven by KES bend and
//! shear values.
//!
//! A [`Scene`] (parsed from TOML) builds into [`ClothParams`] — the static [`ClothModel`]
//! (grid, masses, stretch/shear/bending constraints), the [`Environment`] (gravity, air, wind,
//! colliders) and [`SolverSettings`] — and a [`ClothState`] (positions, velocities, time: plain
//! data). [`step`] advances the state, on every core, with frames that do not depend on the
//! number of threads. [`KesValues`] is the fabric's measured mechanics in KES
//! units; the conversion to SI happens once, in `kes.rs`. The animation cache
//! ([`CacheWriter`], [`read_cache`]) is what the renderer reads.
//!
//! World frame: y is up (gravity −y); a hanging cloth hangs in the plane z = 0 with its width
//! along x; the wall is behind it (smaller z) and a breeze through the window blows along +z.
//! Vertex order everywhere is row-major along the length: index = row · n_across + col.

mod cache;
mod kes;
mod mesh;
mod model;
mod preset;
mod scene;
mod solver;
mod statics;
mod team;
pub mod validation;
mod wind;

pub use cache::{
    AnimationCache, CACHE_MAGIC, CACHE_VERSION, CacheError, CacheFrame, CacheHeader, CacheWriter,
    read_cache, write_obj,
};
pub use kes::{
    BEND_HYST_KES_TO_N, BEND_KES_TO_NM, KesValues, SHEAR_HYST_KES_TO_N_M, SHEAR_KES_TO_N_M_RAD,
    WEIGHT_KES_TO_KG_M2,
};
pub use mesh::{BendConstraint, DistanceConstraint, Grid};
pub use model::{
    BENDING_SCALE, Clamp, ClothModel, ClothParams, Environment, Material, Plane, SolverSettings,
};
pub use preset::{Preset, PresetSettings, UnknownPreset};
pub use scene::{
    BuiltScene, Orientation, OverBudget, ResolutionChoice, Rod, Scene, SceneError, SimMode,
    WindSpec, WorkEstimate,
};
pub use solver::{
    ClothState, Energy, StretchResidual, energy, n_substeps, step, stretch_residual, vertex_normals,
};
pub use statics::{StaticReport, StaticSettings, max_residual_force_n, solve_static};
pub use wind::{Wind, WindowOpening};
