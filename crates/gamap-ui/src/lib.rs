//! `gamap ui`: an interactive panel that edits the one [`Config`](gamap_agent::config::Config) the CLI
//! reads, drives the same episode runner on a worker thread, and logs every run to Rerun as a
//! recording of its own, named after its config.
//!
//! The logic lives in plain types so it can be tested without a window:
//! - [`attrs`]: attribute-set operations (reset to the cached set, ask the LLM again).
//! - [`preview`]: the live preview's thread (one frame re-scored after every edit) and state.
//! - [`worker`]: the episode worker thread (run, pause, step, cancel) and its events, which
//!   carry the preview's step snapshots.
//! - [`state`]: [`PanelState`](state::PanelState), everything the panel shows and edits, split
//!   along the panel's sections; [`error`]: [`PanelError`], why an action did nothing.
//! - `panel` (feature `ui`): the egui drawing of a `PanelState` and the eframe window.

pub mod attrs;
pub mod error;
#[cfg(feature = "ui")]
pub mod panel;
pub mod preview;
pub mod state;
pub mod worker;

/// Called after each event of the worker or the preview so the window redraws (egui's
/// `request_repaint`); both threads take one, neither knows the other.
pub type Waker = std::sync::Arc<dyn Fn() + Send + Sync>;

pub use error::PanelError;
pub use state::{AbRow, EpisodeFilter, OutcomeFilter, PanelOptions, PanelState, RunRow};
pub use worker::{RecordTo, StepStatus};
