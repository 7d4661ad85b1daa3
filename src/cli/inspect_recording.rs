//! `forewarn inspect-recording` (not yet built).

/// Arguments.
#[derive(clap::Args, Debug)]
pub struct Args {}

/// Entry point.
pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`forewarn inspect-recording` is not built yet")
}
