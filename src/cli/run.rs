//! `forewarn run`: the sidecar. Reads the TOML config (`--config`), applies the flag overrides,
//! validates everything, loads the model and the robot, builds the pipeline and serves over
//! iceoryx2 until SIGINT/SIGTERM (see [`forewarn::run`] for the loop and the fail-safe rules).
//! `--check-config` stops after validating (config, model, robot, pipeline) and prints a summary.

use std::path::PathBuf;

use anyhow::Context;
use forewarn::config::{Overrides, RawConfig};
use forewarn::ipc::Ipc;
use forewarn::pipeline::PipelineBuilder;

/// Arguments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// TOML configuration (see config/forewarn.toml); without it, the defaults.
    /// `builtin:config` is the default configuration built into the binary.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Only validate the configuration (and load the model and robot), then exit.
    #[arg(long)]
    pub check_config: bool,
    /// iceoryx2 node name of this sidecar.
    #[arg(long, default_value = "forewarn-sidecar")]
    pub node_name: String,
    /// Configuration overrides: one flag per key.
    #[command(flatten)]
    pub overrides: Overrides,
}

/// Entry point.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut raw = match &args.config {
        Some(path) => match forewarn::assets::config(path)? {
            forewarn::assets::Source::Builtin { spec, data } => RawConfig::from_toml_str(data, spec)?,
            forewarn::assets::Source::File => RawConfig::from_file(path)?,
        },
        None => RawConfig::default(),
    };
    raw.apply(&args.overrides);
    let settings = raw.validate()?;
    let model = forewarn::run::load_model(&settings.model_path)?;
    let mut pipeline = PipelineBuilder::new(&model)
        .settings(&settings)
        .build()
        .with_context(|| format!("building the pipeline (robot {})", settings.robot_path.display()))?;
    if args.check_config {
        println!(
            "configuration OK: model {} ({} models, {} Hz, window {}, horizon {}), robot {}, \
             {} people, services {} / {} / {} / {}, pose watchdog {:?}, robot watchdog {:?}, heartbeat every {:?}",
            settings.model_path.display(),
            model.models.len(),
            model.rate_hz,
            model.window,
            model.horizon,
            settings.robot_path.display(),
            settings.max_people,
            settings.services.pose,
            settings.services.robot,
            settings.services.hazard,
            settings.services.prediction,
            settings.pose_watchdog,
            settings.robot_watchdog,
            settings.heartbeat_period,
        );
        return Ok(());
    }
    // Held for the whole run; dropping it (any return) ends the request.
    let cpu_latency = settings.cpu_latency_us.map(forewarn::pmqos::CpuLatencyRequest::hold).transpose()?;
    if let Some(r) = &cpu_latency {
        tracing::info!(us = r.micros(), device = %r.path().display(), "holding a PM QoS CPU wake-up latency request");
    }
    let ipc = Ipc::open_sidecar(&args.node_name, &settings.services, &settings.capacities)?;
    let count = || forewarn::alloc_count::process().allocations;
    let report = forewarn::run::serve_counting(&ipc, &mut pipeline, &settings, None, Some(&count))?;
    tracing::info!(end = ?report.end, frames = report.counters.pose_frames, flags = report.counters.flags_published, "sidecar stopped");
    Ok(())
}
