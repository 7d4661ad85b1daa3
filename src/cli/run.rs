//! `forewarn run`: the sidecar. Reads the TOML config (`--config`), applies the flag overrides,
//! validates everything, loads the model and the robot, builds the pipeline and serves over
//! iceoryx2 until SIGINT/SIGTERM (see [`forewarn::run`] for the loop and the fail-safe rules).
//! `--check-config` stops after validating (config, model, robot, pipeline) and prints a summary.
//! `--events FILE` writes one JSON line per level change, `--metrics ADDR` serves the counters
//! for scraping (docs/events.md).

use std::path::{Path, PathBuf};

use anyhow::Context;
use forewarn::assets::{
    BUILTIN_CONFIG, BUILTIN_MODEL, BUILTIN_ROBOT, DEFAULT_CONFIG_FILE, DEFAULT_MODEL_FILE, DEFAULT_ROBOT_FILE,
};
use forewarn::config::Overrides;
use forewarn::ipc::Ipc;
use forewarn::model_file::BUILTIN_SYNTHETIC_MODEL;
use forewarn::pipeline::{PipelineBuilder, SidecarPipeline};
use forewarn::robot::RobotModel;
use forewarn::run::events::{EventNames, EventQueue, EventWriter, LevelChanges, RotatingFile};
use forewarn::run::metrics::{Metrics, serve as serve_metrics};
use forewarn::run::{ConfiguredWake, Options, RunObservers, RunReport};
use std::net::TcpListener;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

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
    /// Why it stopped: one JSON line per level change of a person, appended to FILE
    /// (docs/events.md); moved aside to FILE.1 … when it reaches `--events-max-bytes`.
    #[arg(long, value_name = "FILE")]
    pub events: Option<PathBuf>,
    /// With `--events`: the size at which the file is moved aside, bytes.
    #[arg(long, value_name = "BYTES", default_value_t = 16 * 1024 * 1024, value_parser = clap::value_parser!(u64).range(1024..))]
    pub events_max_bytes: u64,
    /// With `--events`: older files kept (FILE.1 … FILE.N).
    #[arg(long, value_name = "N", default_value_t = 4, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub events_keep: u32,
    /// Serve the counters for scraping (Prometheus text format) at http://ADDR/metrics:
    /// `PORT` (on loopback, 127.0.0.1) or `HOST:PORT`.
    #[arg(long, value_name = "ADDR", value_parser = forewarn::run::metrics::parse_addr)]
    pub metrics: Option<std::net::SocketAddr>,
    /// Configuration overrides: one flag per key.
    #[command(flatten)]
    pub overrides: Overrides,
}

/// Entry point.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut raw = super::raw_config(args.config.as_deref())?;
    raw.apply(&args.overrides);
    let settings = raw.validate()?;
    let model = forewarn::model_file::load_model(&settings.model_path)?;
    let robot =
        RobotModel::load(&settings.robot_path).with_context(|| format!("robot model {}", settings.robot_path.display()))?;
    let mut pipeline = PipelineBuilder::new(&model)
        .settings(&settings)
        .robot(robot.clone())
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
            settings.services.names.pose,
            settings.services.names.robot,
            settings.services.names.hazard,
            settings.services.names.prediction,
            settings.watchdog.pose,
            settings.watchdog.robot,
            settings.watchdog.heartbeat_period,
        );
        return Ok(());
    }
    // Held for the whole run; dropping it (any return) ends the request.
    let cpu_latency = settings.cpu_latency_us.map(forewarn::pmqos::CpuLatencyRequest::hold).transpose()?;
    if let Some(r) = &cpu_latency {
        tracing::info!(us = r.micros(), device = %r.path().display(), "holding a PM QoS CPU wake-up latency request");
    }
    let outputs = Outputs::open(&args, &settings, &robot)?;
    let ipc = Ipc::open_sidecar(&args.node_name, &settings.services.names, &settings.capacities)?;
    let report = outputs.serve(&ipc, &mut pipeline, &settings)?;
    tracing::info!(end = ?report.end, frames = report.counters.pose_frames, flags = report.counters.flags_published, "sidecar stopped");
    Ok(())
}

/// What the run writes besides its flags: the events file and the metrics listener, opened
/// before the services so that a bad path or a taken port fails the start with its name.
struct Outputs {
    events: Option<(RotatingFile, EventNames)>,
    metrics: Option<TcpListener>,
}

impl Outputs {
    fn open(args: &Args, settings: &forewarn::config::Settings, robot: &RobotModel) -> anyhow::Result<Outputs> {
        let events = match &args.events {
            None => None,
            Some(path) => {
                let file = RotatingFile::open(path, args.events_max_bytes, args.events_keep)
                    .with_context(|| format!("--events {}: cannot open it for appending", path.display()))?;
                let names = EventNames {
                    links: robot.links.iter().map(|l| l.name.clone()).collect(),
                    speed_law: settings.hazard.speed_law,
                };
                tracing::info!(file = %path.display(), max_bytes = args.events_max_bytes, keep = args.events_keep, "writing level changes");
                Some((file, names))
            }
        };
        let metrics = match args.metrics {
            None => None,
            Some(addr) => {
                let l = TcpListener::bind(addr).with_context(|| format!("--metrics {addr}: cannot listen there"))?;
                if !addr.ip().is_loopback() {
                    tracing::warn!(%addr, "metrics served beyond loopback: anyone who reaches this address can read them");
                }
                tracing::info!(url = %format!("http://{}/metrics", l.local_addr().unwrap_or(addr)), "serving metrics");
                Some(l)
            }
        };
        Ok(Outputs { events, metrics })
    }

    /// Runs the loop, with the events writer and the metrics server on threads of their own
    /// (ended and joined when the loop returns).
    fn serve(
        self,
        ipc: &Ipc,
        pipeline: &mut SidecarPipeline,
        settings: &forewarn::config::Settings,
    ) -> anyhow::Result<RunReport> {
        let mut queue = Box::new(EventQueue::new());
        let (tx, rx) = queue.split();
        let metrics = Metrics::new();
        let done = AtomicBool::new(false);
        let count = || forewarn::alloc_count::process().allocations;
        std::thread::scope(|s| {
            let mut observers = RunObservers { events: None, metrics: self.metrics.as_ref().map(|_| &metrics) };
            if let Some((file, names)) = self.events {
                observers.events = Some(LevelChanges::new(tx));
                let mut writer = EventWriter::new(rx, file, names);
                let done = &done;
                std::thread::Builder::new().name("forewarn-events".into()).spawn_scoped(s, move || {
                    let lost = writer.run(done, Duration::from_millis(20));
                    tracing::info!(lines = writer.written(), lost, "events file closed");
                })?;
            }
            if let Some(listener) = &self.metrics {
                let (metrics, done) = (&metrics, &done);
                std::thread::Builder::new()
                    .name("forewarn-metrics".into())
                    .spawn_scoped(s, move || serve_metrics(listener, metrics, done))?;
            }
            let options = Options { alloc_count: Some(&count), observer: Some(&mut observers), ..Default::default() };
            forewarn::run::log_wake(settings);
            let wake = ConfiguredWake::new(&settings.wake);
            let report = forewarn::run::serve_with(ipc, pipeline, wake, settings.into(), options);
            if let Some(e) = &observers.events
                && e.dropped() > 0
            {
                tracing::warn!(
                    dropped = e.dropped(),
                    "level changes did not fit the events queue (each gap is noted in the file)"
                );
            }
            done.store(true, Ordering::Release);
            Ok(report?)
        })
    }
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
