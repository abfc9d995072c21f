//! lacelab-server: the rating session in participants' browsers.
//!
//! The same experiment folder, schedules and CSV as the window: [`store`] keeps each
//! participant's position and every judgement exactly once (SQLite file by default,
//! PostgreSQL at scale, one schema and code path), [`api`] serves the embedded participant
//! page and its JSON API, [`export`] writes the store out as the response log's files.
//! All experiment rules (ids, schedules, ratings, the CSV) come from `lacelab-session`.

//!
//! Without the default `server` feature only [`body`] is built (the fuzz target's parser).

#[cfg(feature = "server")]
pub mod api;
pub mod body;
#[cfg(feature = "server")]
pub mod export;
#[cfg(feature = "server")]
pub mod settings;
#[cfg(feature = "server")]
pub mod store;

#[cfg(feature = "server")]
pub use api::{AppState, FrameSet, StimulusSet, router, serve};
#[cfg(feature = "server")]
pub use settings::OnlineSettings;
#[cfg(feature = "server")]
pub use store::{Backend, Store, StoreError};
