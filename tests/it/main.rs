//! The integration tests, as one test binary (each file a module): every test binary links the
//! whole crate with the Rerun SDK, ONNX Runtime and egui, so one binary instead of fourteen is
//! what keeps the test build short. `cargo test --release NAME` still runs a single test.

mod support;

mod agent;
mod architecture;
mod cli;
mod clip_parity;
mod eval_resume;
mod habitat_step;
mod hm3d_like;
mod llm_client;
mod models_fetch;
mod navmesh;
mod record_failures;
mod results_reproduce;
mod scene_files;
mod scene_sim;
mod sensor_faults;
mod sim_clip_model;
mod sim_dataset;
mod sim_env;
mod slurm;
mod storeys;
mod sweep;
#[cfg(feature = "ui")]
mod ui_layout;
#[cfg(feature = "ui")]
mod ui_panel;
#[cfg(feature = "ui")]
mod ui_preview;
mod ui_state;
mod web_viewer;
