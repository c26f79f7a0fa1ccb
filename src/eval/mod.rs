//! Evaluation: Habitat's ObjectNav metrics and (later) the episode harness.

pub mod metrics;
