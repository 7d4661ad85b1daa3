//! One file per subcommand. The tool subcommands (demo, eval, fit, cell, latency,
//! inspect-recording) need the cargo feature `tools` (default on); without it each is a stub
//! that says so ([`no_tools`]). `bridge` and `bridge-monitor` need the feature `bridge`.
#[cfg(feature = "bridge")]
pub mod bridge;
pub mod calibrate;
#[cfg(feature = "tools")]
pub mod cell;
pub mod convert;
#[cfg(feature = "tools")]
pub mod demo;
#[cfg(feature = "tools")]
pub mod eval;
#[cfg(feature = "tools")]
pub mod fit;
pub mod inspect;
#[cfg(feature = "tools")]
pub mod inspect_recording;
#[cfg(feature = "tools")]
pub mod latency;
#[cfg(feature = "tools")]
pub mod recording_args;
pub mod replay;
pub mod robot_sim;
pub mod run;
pub mod synth;
pub mod watch;

#[cfg(not(feature = "tools"))]
pub mod no_tools;
#[cfg(not(feature = "tools"))]
pub use no_tools::{cell, demo, eval, fit, inspect_recording, latency};

/// The sidecar's configuration as `forewarn run` reads it: `path` (a file, or a built-in
/// config's name, [`forewarn::assets::config`]), or the defaults without one. Shared by `run`
/// and `watch`, so that both read the same file the same way.
pub fn raw_config(path: Option<&std::path::Path>) -> anyhow::Result<forewarn::config::RawConfig> {
    use forewarn::config::RawConfig;
    Ok(match path {
        Some(path) => match forewarn::assets::config(path)? {
            forewarn::assets::Source::Builtin { spec, data } => RawConfig::from_toml_str(data, spec)?,
            forewarn::assets::Source::File => RawConfig::from_file(path)?,
        },
        None => RawConfig::default(),
    })
}
