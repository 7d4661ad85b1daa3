//! `forewarn latency --transport zenoh`: pose → flags through the bridge over loopback, against
//! the iceoryx2 path, in the same run.
//!
//! Input → output: a [`LatencySpec`] → a [`LatencyReport`] with p50/p99/p99.9 per path. One
//! process runs the sidecar's loop (`forewarn_sidecar::run::serve`, the bundled model, the real
//! pipeline; the pose service with two publisher slots), the bridge (its zenoh router on a
//! loopback port) and two trackers, interleaved frame by frame at the rate:
//!
//! ```text
//!  person 1: iceoryx2 pose sender ───────────────► sidecar ──► iceoryx2 flags receiver
//!  person 2: zenoh client put ──► bridge ─iceoryx2─► sidecar ─► bridge ──► zenoh client subscriber
//! ```
//!
//! Each figure is send → answer received, on one host's `CLOCK_MONOTONIC`, by the thread that
//! sent the frame (it waits for the answer before the next frame of that path). No robot state
//! is published, so every answer is the pipeline's STOP + `robot_state_stale` after its full
//! forecast — the same compute on both paths; what differs is the transport.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use forewarn_sidecar::clock::monotonic_ns;
use forewarn_sidecar::config::RawConfig;
use forewarn_sidecar::ipc::{Capacities, Ipc, ServiceNames};
use forewarn_sidecar::pipeline::PipelineBuilder;
use forewarn_sidecar::wire::{ALL_JOINTS_VALID, PoseFrame, reason, type_names};
use serde::Serialize;
use zenoh::Wait;
use zenoh::sample::SourceInfo;

use crate::bridge::{Bridge, BridgeError, BridgeOptions, DelayStats};
use crate::gate::GateSettings;
use crate::monitor::decode_flags;
use crate::session::{SessionOptions, client};
use crate::wire_bytes::bytes_of;

/// What to measure.
#[derive(Debug, Clone)]
pub struct LatencySpec {
    /// Frames per path (after the warm-up).
    pub frames: u64,
    /// Leading frames per path left out.
    pub warmup: u64,
    /// Frames per second per path.
    pub rate_hz: f64,
    /// Loopback TCP port of the bridge's router.
    pub port: u16,
}

/// One path's figures, µs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PathStats {
    /// Frames answered (after the warm-up).
    pub n: usize,
    /// Frames not answered within 1 s.
    pub lost: u64,
    /// Median.
    pub p50_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// 99.9th percentile.
    pub p999_us: f64,
    /// Largest.
    pub max_us: f64,
}

/// Both paths of one run.
#[derive(Debug, Clone, Serialize)]
pub struct LatencyReport {
    /// Frames per second per path.
    pub rate_hz: f64,
    /// pose → flags over iceoryx2 directly.
    pub iceoryx2: PathStats,
    /// pose → flags through the bridge (zenoh client → router → iceoryx2 → sidecar → back).
    pub zenoh: PathStats,
    /// The bridge's own delay figures (network delay above the fastest frame).
    pub bridge_delay: DelayStats,
}

fn stats(mut v: Vec<u64>, lost: u64) -> PathStats {
    if v.is_empty() {
        return PathStats { lost, ..PathStats::default() };
    }
    v.sort_unstable();
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
    PathStats { n: v.len(), lost, p50_us: at(0.5), p99_us: at(0.99), p999_us: at(0.999), max_us: at(1.0) }
}

fn frame(seq: u64, person: u32) -> PoseFrame {
    let mut f = PoseFrame { seq, stamp_ns: monotonic_ns(), person, valid: ALL_JOINTS_VALID, ..PoseFrame::default() };
    for (j, p) in f.joints.iter_mut().enumerate() {
        *p = [0.05 * (j % 3) as f32, -0.30, 1.0 + 0.07 * j as f32];
    }
    f.joints[9][0] += 0.02 * (seq as f32 * 0.05).sin();
    f
}

/// Runs the measurement (module doc).
///
/// # Errors
/// [`BridgeError`] when a part cannot be set up.
pub fn measure(spec: &LatencySpec) -> Result<LatencyReport, BridgeError> {
    let zerr = |e: zenoh::Error| BridgeError::Zenoh(e.to_string());
    let prefix = format!("fw-latency-zenoh-{}", std::process::id());
    let mut raw = RawConfig::default();
    raw.services.pose = format!("{prefix}/pose");
    raw.services.robot = format!("{prefix}/robot");
    raw.services.hazard = format!("{prefix}/hazard");
    raw.services.prediction = format!("{prefix}/prediction");
    raw.ipc.max_trackers = 2;
    let settings = raw.validate().map_err(|e| BridgeError::Zenoh(format!("sidecar config: {e}")))?;
    let caps = settings.capacities;
    let stop = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), String>>();
    let sidecar = {
        let stop = Arc::clone(&stop);
        let settings = settings.clone();
        std::thread::spawn(move || {
            let setup = || -> Result<_, String> {
                let model = forewarn_sidecar::run::load_model(&settings.model_path).map_err(|e| e.to_string())?;
                let pipeline = PipelineBuilder::new(&model).settings(&settings).build().map_err(|e| e.to_string())?;
                let ipc = Ipc::open_sidecar("forewarn-latency-sidecar", &settings.services.names, &settings.capacities)
                    .map_err(|e| e.to_string())?;
                Ok((pipeline, ipc))
            };
            match setup() {
                Ok((mut pipeline, ipc)) => {
                    let _ = ready_tx.send(Ok(()));
                    let _ = forewarn_sidecar::run::serve(&ipc, &mut pipeline, &settings, Some(&stop));
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e));
                }
            }
        })
    };
    let stop_all = |bridge_stop: Option<&AtomicBool>| {
        stop.store(true, Ordering::Relaxed);
        if let Some(b) = bridge_stop {
            b.store(true, Ordering::Relaxed);
        }
    };
    match ready_rx.recv_timeout(Duration::from_secs(60)) {
        Ok(Ok(())) => {}
        Ok(Err(e)) => return Err(BridgeError::Zenoh(format!("sidecar: {e}"))),
        Err(_) => return Err(BridgeError::Zenoh("sidecar did not start".into())),
    }
    let endpoint = format!("tcp/127.0.0.1:{}", spec.port);
    let bridge = Bridge::open(BridgeOptions {
        prefix: prefix.clone(),
        session: SessionOptions { listen: vec![endpoint.clone()], ..SessionOptions::default() },
        gate: GateSettings::default(),
        capacities: caps,
        status_period: Duration::from_millis(500),
        mirror_prediction: false,
    })?;
    let bridge_stop = bridge.stop_flag();
    let bridge_thread = std::thread::spawn(move || bridge.run());

    let result = (|| -> Result<LatencyReport, BridgeError> {
        let ipc =
            Ipc::open("forewarn-latency-tracker", &ServiceNames::with_prefix(&prefix), &Capacities { max_trackers: 2, ..caps })?;
        let direct = ipc.pose_sender()?;
        let flags = ipc.hazard_receiver()?;
        let session = zenoh::open(client(std::slice::from_ref(&endpoint), &[])?).wait().map_err(zerr)?;
        let publisher = session.declare_publisher(format!("{prefix}/pose")).express(true).wait().map_err(zerr)?;
        let answers = session.declare_subscriber(format!("{prefix}/hazard")).wait().map_err(zerr)?;
        let status = session.declare_subscriber(format!("{prefix}/bridge/status")).wait().map_err(zerr)?;
        let deadline = Instant::now() + Duration::from_secs(30);
        while !publisher.matching_status().wait().map_err(zerr)?.matching() {
            if Instant::now() > deadline {
                return Err(BridgeError::Zenoh("the bridge's pose subscriber never matched".into()));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let period = Duration::from_secs_f64(1.0 / spec.rate_hz);
        let (mut iox, mut zen) = (Vec::new(), Vec::new());
        let (mut iox_lost, mut zen_lost) = (0u64, 0u64);
        let total = spec.frames + spec.warmup;
        let start = Instant::now();
        for seq in 1..=total {
            // iceoryx2 direct, person 1
            let t0 = monotonic_ns();
            let _ = direct.send(&frame(seq, 1));
            let until = Instant::now() + Duration::from_secs(1);
            let mut got = None;
            while got.is_none() && Instant::now() < until {
                while let Ok(Some(f)) = flags.receive() {
                    if f.person == 1 && f.pose_seq == seq && f.reasons & reason::HEARTBEAT == 0 {
                        got = Some(monotonic_ns());
                    }
                }
                if got.is_none() {
                    let _ = flags.wait_wakeup(Duration::from_millis(5));
                }
            }
            match got {
                Some(t1) if seq > spec.warmup => iox.push(t1 - t0),
                Some(_) => {}
                None => iox_lost += 1,
            }
            // half a period later: through the bridge, person 2
            std::thread::sleep((start + period.mul_f64(seq as f64 - 0.5)).saturating_duration_since(Instant::now()));
            let t0 = monotonic_ns();
            publisher
                .put(bytes_of(&frame(seq, 2)).to_vec())
                .attachment(type_names::POSE_FRAME)
                .source_info(SourceInfo::new(publisher.id(), seq as u32))
                .wait()
                .map_err(zerr)?;
            let until = Instant::now() + Duration::from_secs(1);
            let mut got = None;
            while got.is_none() && Instant::now() < until {
                if let Ok(Some(s)) = answers.recv_timeout(Duration::from_millis(5))
                    && let Some(f) = decode_flags(&s.payload().to_bytes(), s.attachment().map(|a| a.to_bytes()).as_deref())
                    && f.person == 2
                    && f.pose_seq == seq
                    && f.reasons & reason::HEARTBEAT == 0
                {
                    got = Some(monotonic_ns());
                }
            }
            match got {
                Some(t1) if seq > spec.warmup => zen.push(t1 - t0),
                Some(_) => {}
                None => zen_lost += 1,
            }
            std::thread::sleep((start + period.mul_f64(seq as f64)).saturating_duration_since(Instant::now()));
        }
        let mut bridge_delay = DelayStats::default();
        let until = Instant::now() + Duration::from_secs(2);
        while Instant::now() < until {
            if let Ok(Some(s)) = status.recv_timeout(Duration::from_millis(100))
                && let Ok(st) = serde_json::from_slice::<crate::bridge::Status>(&s.payload().to_bytes())
            {
                bridge_delay = st.delay;
                if st.forwarded >= total {
                    break;
                }
            }
        }
        Ok(LatencyReport { rate_hz: spec.rate_hz, iceoryx2: stats(iox, iox_lost), zenoh: stats(zen, zen_lost), bridge_delay })
    })();
    stop_all(Some(&bridge_stop));
    let _ = bridge_thread.join();
    let _ = sidecar.join();
    result
}
