//! `forewarn run`: the sidecar. Reads the TOML config (`--config`), applies the flag overrides,
//! validates everything, loads the model and the robot, builds the pipeline and serves over
//! iceoryx2 until SIGINT/SIGTERM (see [`forewarn::run`] for the loop and the fail-safe rules).
//! `--check-config` stops after validating (config, model, robot, pipeline) and prints a summary.

use std::path::{Path, PathBuf};

use anyhow::Context;
use forewarn::assets::{
    BUILTIN_CONFIG, BUILTIN_MODEL, BUILTIN_ROBOT, DEFAULT_CONFIG_FILE, DEFAULT_MODEL_FILE, DEFAULT_ROBOT_FILE,
};
use forewarn::config::{Overrides, RawConfig};
use forewarn::ipc::Ipc;
use forewarn::pipeline::PipelineBuilder;
use forewarn::run::BUILTIN_SYNTHETIC_MODEL;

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
        .rehearsal(settings.wake.rehearse)
        .build()
        .with_context(|| format!("building the pipeline (robot {})", settings.robot_path.display()))?;
    if args.check_config {
        println!("config: {}", config_origin(args.config.as_deref()));
        println!(
            "configuration OK: model {} ({} models, {} Hz, window {}, horizon {}), robot {}, \
             {} people, services {} / {} / {} / {}, pose watchdog {:?}, robot watchdog {:?}, heartbeat every {:?}",
            file_origin(&settings.model_path, &[BUILTIN_MODEL, BUILTIN_SYNTHETIC_MODEL], DEFAULT_MODEL_FILE),
            model.models.len(),
            model.rate_hz,
            model.window,
            model.horizon,
            file_origin(&settings.robot_path, &[BUILTIN_ROBOT], DEFAULT_ROBOT_FILE),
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
    let options = forewarn::run::Options { alloc_count: Some(&count), ..Default::default() };
    forewarn::run::log_wake(&settings);
    let wake = forewarn::run::ConfiguredWake::new(&settings.wake);
    let report = forewarn::run::serve_with(&ipc, &mut pipeline, wake, (&settings).into(), options)?;
    tracing::info!(end = ?report.end, frames = report.counters.pose_frames, flags = report.counters.flags_published, "sidecar stopped");
    Ok(())
}

/// `--check-config`: where the configuration came from.
fn config_origin(spec: Option<&Path>) -> String {
    match spec {
        None => format!("none given: every key at its default (the values of {BUILTIN_CONFIG}, {DEFAULT_CONFIG_FILE})"),
        Some(p) if p.as_os_str() == BUILTIN_CONFIG => {
            format!("{BUILTIN_CONFIG} ({DEFAULT_CONFIG_FILE} as built into the binary)")
        }
        Some(p) => p.display().to_string(),
    }
}

/// `--check-config`: a model or robot path as given, and whether the copy built into the binary
/// stands in for it (a `builtin:` spec, or the default path absent from the working directory).
fn file_origin(path: &Path, builtins: &[&str], default_file: &str) -> String {
    let shown = path.display();
    if builtins.iter().any(|b| path.as_os_str() == *b) {
        format!("{shown} ({default_file} as built into the binary)")
    } else if path.as_os_str() == default_file && !path.exists() {
        let builtin = builtins.first().copied().unwrap_or("");
        format!("{shown} (not in the working directory: {builtin}, the copy built into the binary)")
    } else {
        shown.to_string()
    }
}
