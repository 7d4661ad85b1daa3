//! `forewarn robot-sim` (not yet built).

/// Arguments.
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Entry point.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`forewarn robot-sim` is not built yet")
}
