//! Evaluation: failure types, the per-episode results file, the
//! resumable parallel episode harness, SR/SPL summary tables, and ablation sweeps.

pub mod calibrate;
pub mod failure;
pub mod folder;
pub mod harness;
pub mod manifest;
pub mod paired;
pub mod results;
pub mod runner;
pub mod score_scale;
pub mod summary;
pub mod sweep;
