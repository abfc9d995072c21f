//! lacelab-server: the rating session in participants' browsers.
//!
//! The same experiment folder, schedules and CSV as the window: [`store`] keeps each
//! participant's position and every judgement exactly once (SQLite file by default,
//! PostgreSQL at scale, one schema and code path), [`api`] serves the embedded participant
//! page and its JSON API, [`export`] writes the store out as the response log's files.
//! All experiment rules (ids, schedules, ratings, the CSV) come from `lacelab-session`.

pub mod api;
pub mod body;
pub mod export;
pub mod settings;
pub mod store;

pub use api::{AppState, FrameSet, StimulusSet, router, serve};
pub use settings::OnlineSettings;
pub use store::{Backend, Store, StoreError};
