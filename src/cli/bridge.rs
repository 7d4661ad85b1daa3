//! `forewarn bridge` and `forewarn bridge-monitor` (cargo feature `bridge`): one sidecar's
//! iceoryx2 services on zenoh, and a remote reader of a cell's flags. The work is in the
//! `forewarn-bridge` crate ([`forewarn_bridge`]); docs/bridge.md is the guide.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use forewarn_bridge::{Bridge, BridgeOptions, GateSettings, SessionOptions};

/// Arguments of `forewarn bridge`.
#[derive(clap::Args, Debug)]
#[command(
    about = "Bridge the local sidecar's services to zenoh: pose in from remote trackers, flags and predictions out to remote monitors",
    long_about = "Opens a zenoh session (a router by default, listening on loopback only) and the local iceoryx2 \
services of PREFIX. Pose frames on PREFIX/pose (payload the PoseFrame bytes, attachment the type name, the \
publisher's source info) go through the gate — type name, size, a source pinned per person, the source's clock \
offset learned passively, the sidecar's maximum age, order — into the local pose service; anything refused is \
counted and logged, never written. The sidecar's HazardFlags and Predictions are mirrored to PREFIX/hazard and \
PREFIX/prediction for monitors (never a control input). PREFIX/bridge/status carries counters, delay percentiles \
and clock offsets; PREFIX/bridge/alive is the bridge's liveliness token. The built-in zenoh configuration \
(config/zenoh-bridge.json5) denies every remote put on PREFIX/hazard, PREFIX/prediction and PREFIX/bridge/**.\n\n\
Examples:\n  forewarn bridge\n  forewarn bridge --service-prefix cell3 --listen tcp/127.0.0.1:7447\n  \
forewarn bridge --zenoh-config config/zenoh-bridge-tls.json5 --listen tls/192.0.2.10:7447"
)]
pub struct Args {
    /// Service prefix: the iceoryx2 services PREFIX/pose, PREFIX/hazard, PREFIX/prediction and the zenoh keys of the same names.
    #[arg(long, default_value = "forewarn", value_name = "PREFIX")]
    pub service_prefix: String,
    /// zenoh endpoint to listen on (repeatable); default: the configuration's (tcp/127.0.0.1:7447).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// zenoh endpoint to connect to (repeatable), e.g. a plant router.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// zenoh session mode (router, peer or client); default: the configuration's (router).
    #[arg(long, value_name = "MODE")]
    pub mode: Option<String>,
    /// A zenoh JSON5 configuration instead of the built-in config/zenoh-bridge.json5.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// zenoh configuration override KEY:JSON5 (repeatable), e.g. `transport/link/tls/root_ca_certificate:"ca.pem"`.
    #[arg(long = "cfg", value_name = "KEY:JSON5")]
    pub cfg: Vec<String>,
    /// Frames delayed more than this are refused: the sidecar's `predictor.max_age_s`, ms.
    #[arg(long, default_value_t = 100)]
    pub max_age_ms: u64,
    /// A pinned source is live while its newest frame is younger than this; a second source for the person is refused until then, ms.
    #[arg(long, default_value_t = 500)]
    pub source_hold_ms: u64,
    /// A person whose source changed or whose clock jumped is untrusted (its frames refused: the sidecar's pose_stale STOP) this long, ms.
    #[arg(long, default_value_t = 1000)]
    pub quarantine_ms: u64,
    /// Window of the passive clock-offset estimate (the minimum of receive − stamp), ms.
    #[arg(long, default_value_t = 2000)]
    pub clock_window_ms: u64,
    /// People pinned at once (the sidecar's `max_people`).
    #[arg(long, default_value_t = 4)]
    pub max_people: usize,
    /// Status (PREFIX/bridge/status) period, ms.
    #[arg(long, default_value_t = 1000)]
    pub status_ms: u64,
    /// Do not mirror Predictions to PREFIX/prediction.
    #[arg(long)]
    pub no_prediction: bool,
    /// Write the final status (JSON) here on exit.
    #[arg(long, value_name = "FILE")]
    pub status_json: Option<PathBuf>,
}

/// Runs `forewarn bridge`.
pub fn run(a: Args) -> anyhow::Result<()> {
    anyhow::ensure!(a.max_people >= 1, "--max-people must be at least 1");
    anyhow::ensure!(a.status_ms >= 10, "--status-ms must be at least 10");
    anyhow::ensure!(a.clock_window_ms >= 8, "--clock-window-ms must be at least 8");
    let ms = Duration::from_millis;
    let options = BridgeOptions {
        prefix: a.service_prefix,
        session: SessionOptions {
            config_file: a.zenoh_config,
            mode: a.mode,
            listen: a.listen,
            connect: a.connect,
            overrides: a.cfg,
        },
        gate: GateSettings {
            max_people: a.max_people,
            source_hold: ms(a.source_hold_ms),
            quarantine: ms(a.quarantine_ms),
            max_age: ms(a.max_age_ms),
            clock: forewarn_bridge::clock::OffsetSettings { window_ns: a.clock_window_ms * 1_000_000, ..Default::default() },
        },
        capacities: forewarn::ipc::Capacities::default(),
        status_period: ms(a.status_ms),
        mirror_prediction: !a.no_prediction,
    };
    let bridge = Bridge::open(options).context("forewarn bridge")?;
    let status = bridge.run().context("forewarn bridge")?;
    if let Some(path) = a.status_json {
        let json = serde_json::to_string_pretty(&status)?;
        std::fs::write(&path, json).with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// Arguments of `forewarn bridge-monitor`.
#[derive(clap::Args, Debug)]
#[command(
    about = "Watch a remote cell through its bridge: hazard flags, bridge status and liveliness, one line each",
    long_about = "Connects to a bridge as a zenoh client and prints every HazardFlags on PREFIX/hazard (level, reasons, \
separation), every status on PREFIX/bridge/status, and whether the bridge's liveliness token is there (`bridge GONE` \
when it disappears). For people watching a cell: flags over the network are never a control input.\n\n\
Examples:\n  forewarn bridge-monitor --zenoh tcp/127.0.0.1:7447\n  forewarn bridge-monitor --zenoh tcp/127.0.0.1:7447 --duration 10"
)]
pub struct MonitorArgs {
    /// The bridge's endpoint (repeatable).
    #[arg(long = "zenoh", value_name = "ENDPOINT", default_value = forewarn_bridge::session::DEFAULT_LISTEN)]
    pub endpoints: Vec<String>,
    /// Service prefix of the cell.
    #[arg(long, default_value = "forewarn", value_name = "PREFIX")]
    pub service_prefix: String,
    /// zenoh configuration override KEY:JSON5 (repeatable), e.g. the TLS keys of a client certificate.
    #[arg(long = "cfg", value_name = "KEY:JSON5")]
    pub cfg: Vec<String>,
    /// Stop after this many seconds (default: run until interrupted).
    #[arg(long)]
    pub duration: Option<f64>,
}

/// Runs `forewarn bridge-monitor`.
pub fn monitor(a: MonitorArgs) -> anyhow::Result<()> {
    let duration = match a.duration {
        Some(s) if !(s.is_finite() && s > 0.0) => anyhow::bail!("--duration must be a positive number of seconds, got {s}"),
        Some(s) => Some(Duration::from_secs_f64(s)),
        None => None,
    };
    let config = forewarn_bridge::session::client(&a.endpoints, &a.cfg).context("forewarn bridge-monitor")?;
    let mut out = std::io::stdout().lock();
    let summary =
        forewarn_bridge::monitor::run(config, &a.service_prefix, duration, &mut out).context("forewarn bridge-monitor")?;
    tracing::info!(
        flags = summary.flags,
        refused = summary.refused,
        status = summary.status,
        bridge_gone = summary.bridge_gone,
        "monitor done"
    );
    Ok(())
}
