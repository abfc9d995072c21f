//! lacelab-stimuli: an experiment's stimuli, simulated and rendered into a baked stimulus set.
//!
//! [`bake`] takes an [`Experiment`] and [`BakeSettings`] and writes, per stimulus,
//! `DIR/<id>/frame-NNNN.png`, `DIR/<id>/preview.png` (an animated PNG), `DIR/<id>/motion.anim`
//! (the cloth cache the frames were drawn from) and `DIR/<id>/stimulus.json`, and
//! `DIR/manifest.json` for the whole set; `DIR/speed.json` says how fast the run drew. Each
//! stimulus has a [`content_key`]: SHA-256 over everything that changes its pixels (scene file,
//! fabric, mechanics, seed, cloth preset, loop, render path and settings, adapter and method for
//! the realtime path, a sky image's bytes, lacelab version). An unchanged stimulus is reused, a changed one is redone
//! alone. A stimulus is written under a temporary name and renamed when complete, so a killed
//! bake never leaves one that looks finished.
//!
//! [`stimulus_scene`] is the one place where a stimulus's mechanics override its cloth scene
//! (bend with the fabric's warp/weft ratio kept, shear, the fabric's weight, the seed).
//!
//! [`read_frame`] reads one frame back (the app's decode), refusing one larger than its entry
//! states before decoding it.
//!
//! Nothing here prints: progress goes to a callback.

//!
//! Where things are: [`settings`] (how to bake), [`scene`] (a stimulus's cloth scene, room and
//! fabric look, the simulation), [`key`] (content keys), [`shard`] (the split of a set between
//! machines), [`bake`] (the bake itself), [`preview`] (the animated preview), [`cache`] (the
//! shared cache of finished stimuli), [`manifest`] (`stimulus.json` and `manifest.json`),
//! [`check`] (the check of a baked set before a session), [`tradeoff`] (the renderer's knobs
//! measured against a reference).

pub mod bake;
pub mod cache;
pub mod check;
pub mod error;
mod frame;
pub mod key;
pub mod manifest;
pub mod preview;
pub mod scene;
pub mod settings;
pub mod shard;
pub mod tradeoff;

pub use bake::{BakeOutcome, Progress, StimulusTiming, bake, bake_shard};
pub use check::check_baked;
pub use error::BakeError;
pub use frame::{decode_frame, read_frame};
pub use key::content_key;
pub use manifest::{BakeSpeed, Manifest, PathSpeed, StimulusEntry};
pub use preview::write_preview;
pub use scene::{fabric_look, room_of, simulate, stimulus_camera, stimulus_scene};
pub use settings::BakeSettings;
pub use shard::{BakeScope, Shard};
pub use tradeoff::{AccurateRow, RealtimeRow, RenderTradeoff, render_tradeoff};
