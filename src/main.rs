//! The `forewarn` binary: thin clap front-end over the library.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cli;

/// The binary counts its heap allocations (`forewarn::alloc_count`): `forewarn run` logs them
/// per frame, `forewarn latency` reports them.
#[global_allocator]
static GLOBAL: forewarn::alloc_count::CountingAlloc = forewarn::alloc_count::CountingAlloc;

/// The bundled files, for `--help`.
const BUNDLED_HELP: &str = "Bundled files: the binary carries three robots from URDF (builtin:ur5e, builtin:panda, \
builtin:ur10e; docs/robots.md), the UR5e DH robot file (builtin:ur5e-dh), the default model \
(builtin:synthetic-default) and the default configuration (builtin:config). The default paths models/robots/ur5e.toml \
and models/synthetic-default.fwm are read from the working directory when they are there, else the built-in copies \
are used, so `forewarn demo` runs from any folder.";

/// forewarn — predictive safety sidecar for human-robot collaboration.
#[derive(Parser, Debug)]
#[command(name = "forewarn", version, about, long_about = None, propagate_version = true, after_help = BUNDLED_HELP)]
struct Cli {
    /// Log filter: a level, or `target=level` pairs separated by commas, e.g. `info`, `info,forewarn=debug`.
    #[arg(long, global = true, default_value = "info", env = "FOREWARN_LOG")]
    log: String,
    #[command(subcommand)]
    command: Command,
}

// Parsed once at start-up: the size of the largest variant (`run`'s settings; without the
// tools' subcommands the others are small) costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand, Debug)]
enum Command {
    /// Run sidecar, replay and robot-sim on the bundled synthetic task and summarise.
    Demo(cli::demo::Args),
    /// Run the sidecar: pose frames in, hazard flags out, over iceoryx2.
    Run(cli::run::Args),
    /// Watch a running sidecar live: per person level, reasons, separation vs S_p, rate, latency.
    Watch(cli::watch::Args),
    /// Publish a recording as pose frames at its real rate.
    Replay(cli::replay::Args),
    /// Publish the bundled cobot's state and planned pick-and-place motion.
    RobotSim(cli::robot_sim::Args),
    /// Fit a model collection from recordings.
    Fit(cli::fit::Args),
    /// Print a model file's contents.
    Inspect(cli::inspect::Args),
    /// Evaluate prediction error (SEE), baselines, coverage and hazard detection.
    Eval(cli::eval::Args),
    /// Simulate the closed loop (people, sidecar, obeying robot) on recordings: contacts and throughput per policy.
    Cell(cli::cell::Args),
    /// Measure end-to-end latency over real shared memory.
    Latency(cli::latency::Args),
    /// Generate the synthetic repetitive assembly task as CSV.
    Synth(cli::synth::Args),
    /// Print what a recording holds: joints, rate, bone lengths, cycles, warnings.
    InspectRecording(cli::inspect_recording::Args),
    /// Convert a body tracker's keypoint CSV (COCO, OpenPose, MediaPipe, Azure Kinect, ZED) to forewarn CSV.
    Convert(cli::convert::Args),
    /// Fit the tracker's camera → cell transform from measured point pairs (CSV).
    Calibrate(cli::calibrate::Args),
    /// Bridge the sidecar's services to zenoh: pose in from remote trackers, flags out to remote monitors.
    #[cfg(feature = "bridge")]
    Bridge(cli::bridge::Args),
    /// Watch a remote cell's flags, bridge status and liveliness through its zenoh bridge.
    #[cfg(feature = "bridge")]
    BridgeMonitor(cli::bridge::MonitorArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let filter: tracing_subscriber::filter::Targets = match cli.log.parse() {
        Ok(f) => f,
        Err(e) => {
            eprintln!(
                "forewarn: --log / FOREWARN_LOG {:?}: {e} (expected a level, or `target=level` pairs separated by commas, e.g. `info,forewarn=debug`)",
                cli.log
            );
            return ExitCode::from(2);
        }
    };
    {
        use std::io::IsTerminal;
        use tracing_subscriber::layer::SubscriberExt;
        use tracing_subscriber::util::SubscriberInitExt;
        let fmt = tracing_subscriber::fmt::layer().with_writer(std::io::stderr).with_ansi(std::io::stderr().is_terminal());
        tracing_subscriber::registry().with(fmt).with(filter).init();
    }
    let result = match cli.command {
        Command::Demo(a) => cli::demo::run(a),
        Command::Run(a) => cli::run::run(a),
        Command::Watch(a) => cli::watch::run(a),
        Command::Replay(a) => cli::replay::run(a),
        Command::RobotSim(a) => cli::robot_sim::run(a),
        Command::Fit(a) => cli::fit::run(a),
        Command::Inspect(a) => cli::inspect::run(a),
        Command::Eval(a) => cli::eval::run(a),
        Command::Cell(a) => cli::cell::run(a),
        Command::Latency(a) => cli::latency::run(a),
        Command::Synth(a) => cli::synth::run(a),
        Command::InspectRecording(a) => cli::inspect_recording::run(a),
        Command::Convert(a) => cli::convert::run(a),
        Command::Calibrate(a) => cli::calibrate::run(a),
        #[cfg(feature = "bridge")]
        Command::Bridge(a) => cli::bridge::run(a),
        #[cfg(feature = "bridge")]
        Command::BridgeMonitor(a) => cli::bridge::monitor(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_chain(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes joined by ": ", each cause once: a cause whose text the message
/// so far already contains (an error that prints its source and also returns it from
/// `source()`) is left out.
fn error_chain(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = cause.to_string();
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::error_chain;

    #[derive(Debug, thiserror::Error)]
    #[error("robot file x.toml: {source}")]
    struct Shows {
        source: std::io::Error,
    }

    #[test]
    fn each_cause_is_printed_once() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file or directory");
        let e = anyhow::Error::new(Shows { source: io }).context("building the pipeline");
        assert_eq!(format!("{e:#}").matches("No such file").count(), 2, "the case this guards against");
        assert_eq!(error_chain(&e), "building the pipeline: robot file x.toml: No such file or directory");
        let plain = anyhow::anyhow!("inner").context("outer");
        assert_eq!(error_chain(&plain), "outer: inner");
    }
}
