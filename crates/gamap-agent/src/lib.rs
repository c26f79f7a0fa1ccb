//! gamap's agent: the obstacle, explored and GAMap grids and frontiers (`mapping`), the fast
//! marching method and the planner (`planning`), the run's config, every section in one TOML
//! (`config`), and the agent itself — policies, detectors, confirmation, inspection, last resort
//! (`agent`). It never sees the simulator: what it knows of the robot is `task::embodiment`.

pub mod agent;
pub mod config;
pub mod mapping;
pub mod planning;
