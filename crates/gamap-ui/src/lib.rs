//! `gamap ui`: an interactive panel that edits the one [`Config`](gamap_agent::config::Config) the CLI
//! reads, drives the same episode runner on a worker thread, and logs every run to Rerun as a
//! recording of its own, named after its config.
//!
//! The logic lives in plain types so it can be tested without a window:
//! - [`attrs`]: attribute-set operations (reset to the cached set, ask the LLM again).
//! - [`worker`]: the episode worker thread (run, pause, step, cancel) and its events.
//! - [`preview`]: the live preview's thread (one frame re-scored after every edit) and state.
//! - [`state`]: [`PanelState`](state::PanelState), everything the panel shows and edits.
//! - `panel` (feature `ui`): the egui drawing of a `PanelState` and the eframe window.

pub mod attrs;
#[cfg(feature = "ui")]
pub mod panel;
pub mod preview;
pub mod state;
pub mod worker;

pub use state::{AbRow, EpisodeFilter, OutcomeFilter, PanelOptions, PanelState, RunRow};
pub use worker::{RecordTo, StepStatus};
