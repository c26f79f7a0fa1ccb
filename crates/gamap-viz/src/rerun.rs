//! The Rerun SDK as gamap uses it, under the name the Rerun docs use: `re_sdk` (recording
//! streams, sinks, blueprints, spawning the viewer) with `re_sdk_types`' archetypes, components
//! and datatypes. These two crates are what the `rerun` umbrella crate re-exports for logging;
//! the umbrella also compiles, unconditionally, the viewer side's entity database, chunk store,
//! query cache, video decoding and Redap client (about 70 crates more: 260 CPU-seconds of the
//! cold release build on a 2-core machine, measured with `cargo build --timings`), none of which
//! a logger runs. Same version as the viewer (`viz::viewer::RERUN_VERSION`).

pub use re_sdk::*;
pub use re_sdk_types::archetypes::*;
pub use re_sdk_types::components::{Color, ImageFormat, MediaType};
pub use re_sdk_types::datatypes::{ChannelDatatype, Quaternion};
pub use re_sdk_types::{archetypes, components, datatypes};
