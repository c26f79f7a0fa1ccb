//! The gamap command line.

use clap::Parser;

/// Zero-shot object-goal navigation with Geometric-part and Affordance Maps.
#[derive(Parser)]
#[command(name = "gamap", version, about)]
struct Cli {}

fn main() -> anyhow::Result<()> {
    let _cli = Cli::parse();
    Ok(())
}
