//! `forewarn bridge`: the local iceoryx2 services of one sidecar, on zenoh.
//!
//! Input → output: zenoh samples on `P/pose` → [`crate::gate`] → the local iceoryx2 pose
//! service; the local `HazardFlags` and `Prediction` services → zenoh `P/hazard` and
//! `P/prediction` (payload the `#[repr(C)]` bytes, attachment the type name), plus
//! `P/bridge/status` (counters, delay percentiles, clock offsets; JSON, once per
//! [`BridgeOptions::status_period`]) and the liveliness token `P/bridge/alive`.
//!
//! # Threads
//! * the caller's thread: the zenoh pose subscriber (a ring of [`POSE_RING`] samples: when the
//!   bridge falls behind, the newest win) → gate → the iceoryx2 pose sender; the status;
//!   SIGINT/SIGTERM (iceoryx2's handler, [`Ipc::termination_requested`]).
//! * `bridge-out`: its own iceoryx2 node, woken by the hazard service's event; every flags and
//!   prediction sample drained and put on zenoh.
//!
//! # Fail-safe
//! The bridge never makes up a frame: a lost link, a stalled source, a refused frame or a
//! clock jump are **silence** on the local pose service, which the sidecar answers with
//! `STOP` and `pose_stale` within its pose watchdog. A bridge that dies is silence too, and its
//! liveliness token disappears for remote monitors.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use forewarn_sidecar::clock::monotonic_ns;
use forewarn_sidecar::ipc::{Capacities, Ipc, IpcSendError, IpcSetupError, ServiceNames};
use forewarn_sidecar::wire::{HazardFlags, Prediction, type_names};
use serde::Serialize;
use zenoh::Wait;

use crate::gate::{Event, Gate, GateSettings, Refusal, SourceId};
use crate::session::{ConfigError, SessionOptions};
use crate::wire_bytes::bytes_of;

/// zenoh samples of `P/pose` buffered before the oldest is dropped.
pub const POSE_RING: usize = 256;
/// Delays kept for the status percentiles.
pub const DELAY_RING: usize = 4096;

/// The keys of one prefix.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    /// `P/pose`.
    pub pose: String,
    /// `P/hazard`.
    pub hazard: String,
    /// `P/prediction`.
    pub prediction: String,
    /// `P/bridge/status`.
    pub status: String,
    /// `P/bridge/alive` (liveliness).
    pub alive: String,
}

impl Keys {
    /// The keys under `prefix` (the iceoryx2 service names, the same strings).
    pub fn new(prefix: &str) -> Self {
        Self {
            pose: format!("{prefix}/pose"),
            hazard: format!("{prefix}/hazard"),
            prediction: format!("{prefix}/prediction"),
            status: format!("{prefix}/bridge/status"),
            alive: format!("{prefix}/bridge/alive"),
        }
    }
}

/// What `forewarn bridge` runs with.
#[derive(Debug, Clone)]
pub struct BridgeOptions {
    /// Service prefix `P` (iceoryx2 names and zenoh keys).
    pub prefix: String,
    /// The zenoh session.
    pub session: SessionOptions,
    /// The gate.
    pub gate: GateSettings,
    /// iceoryx2 capacities (as the sidecar's `[ipc]`).
    pub capacities: Capacities,
    /// Status publication and log period.
    pub status_period: Duration,
    /// Mirror `Prediction`s to `P/prediction`.
    pub mirror_prediction: bool,
}

/// Setting up the bridge failed.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// The zenoh configuration.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// zenoh refused to open the session or a declaration.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// The local iceoryx2 services.
    #[error("iceoryx2: {0}")]
    Ipc(#[from] IpcSetupError),
}

fn zerr(e: impl std::fmt::Display) -> BridgeError {
    BridgeError::Zenoh(e.to_string())
}

/// The bridge's counters (shared between its threads).
#[derive(Debug, Default)]
pub struct Counters {
    /// Samples received on `P/pose`.
    pub received: AtomicU64,
    /// Frames written to the local pose service.
    pub forwarded: AtomicU64,
    /// Refused samples, by [`Refusal::index`].
    pub refused: [AtomicU64; Refusal::ALL.len()],
    /// Frames the local pose service did not take (no sidecar queue, or a full one).
    pub not_delivered: AtomicU64,
    /// Frames sent while no sidecar was subscribed.
    pub no_sidecar: AtomicU64,
    /// Source changes (a person taken over by another source).
    pub source_changes: AtomicU64,
    /// `HazardFlags` put on `P/hazard`.
    pub flags_out: AtomicU64,
    /// `Prediction`s put on `P/prediction`.
    pub predictions_out: AtomicU64,
    /// zenoh puts that failed.
    pub put_errors: AtomicU64,
}

/// Percentiles of the delay above each source's fastest frame, µs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct DelayStats {
    /// Frames in the ring.
    pub n: usize,
    /// Median, µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// Largest, µs.
    pub max_us: f64,
}

/// `P/bridge/status` (JSON).
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct Status {
    /// The bridge's zenoh id.
    pub zid: String,
    /// Seconds since start.
    pub uptime_s: f64,
    /// Samples received on `P/pose`.
    pub received: u64,
    /// Frames forwarded to the sidecar.
    pub forwarded: u64,
    /// Refusals by name ([`Refusal::name`]).
    pub refused: std::collections::BTreeMap<String, u64>,
    /// Frames the local pose service did not take.
    pub not_delivered: u64,
    /// Frames sent while no sidecar was subscribed.
    pub no_sidecar: u64,
    /// Source changes.
    pub source_changes: u64,
    /// Flags mirrored.
    pub flags_out: u64,
    /// Predictions mirrored.
    pub predictions_out: u64,
    /// Failed zenoh puts.
    pub put_errors: u64,
    /// Network delay above each source's fastest frame (the last [`DELAY_RING`] frames).
    pub delay: DelayStats,
    /// Clock offset per person's source, ns (local − source).
    pub offsets_ns: std::collections::BTreeMap<u32, i64>,
}

#[derive(Debug, Default)]
struct Delays {
    ring: Vec<u64>,
    next: usize,
}

impl Delays {
    fn push(&mut self, d: u64) {
        if self.ring.len() < DELAY_RING {
            self.ring.push(d);
        } else {
            self.ring[self.next] = d;
        }
        self.next = (self.next + 1) % DELAY_RING;
    }

    fn stats(&self) -> DelayStats {
        let mut v = self.ring.clone();
        if v.is_empty() {
            return DelayStats::default();
        }
        v.sort_unstable();
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
        DelayStats { n: v.len(), p50_us: at(0.5), p99_us: at(0.99), max_us: at(1.0) }
    }
}

/// A running bridge (the zenoh session and the local ports are open).
pub struct Bridge {
    options: BridgeOptions,
    keys: Keys,
    session: zenoh::Session,
    counters: Arc<Counters>,
    stop: Arc<AtomicBool>,
}

impl std::fmt::Debug for Bridge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bridge").field("keys", &self.keys).field("zid", &self.session.zid().to_string()).finish()
    }
}

fn source_of(sample: &zenoh::sample::Sample) -> Option<SourceId> {
    let info = sample.source_info()?;
    let id = info.source_id();
    Some(SourceId { zid: u128::from_le_bytes(id.zid().to_le_bytes()), eid: id.eid() })
}

impl Bridge {
    /// Opens the zenoh session (listening or connecting as configured).
    ///
    /// # Errors
    /// [`BridgeError`] naming what failed.
    pub fn open(options: BridgeOptions) -> Result<Self, BridgeError> {
        let config = options.session.build()?;
        let session = zenoh::open(config).wait().map_err(zerr)?;
        let keys = Keys::new(&options.prefix);
        Ok(Self { options, keys, session, counters: Arc::default(), stop: Arc::new(AtomicBool::new(false)) })
    }

    /// The zenoh session (for tests and the latency tool).
    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    /// The counters.
    pub fn counters(&self) -> Arc<Counters> {
        Arc::clone(&self.counters)
    }

    /// A flag that ends [`Bridge::run`] when set.
    pub fn stop_flag(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.stop)
    }

    /// Runs until SIGINT/SIGTERM or the stop flag; returns the final status.
    ///
    /// # Errors
    /// [`BridgeError`] from setting up the ports; nothing after that fails the run (a failed
    /// send or put is counted).
    pub fn run(&self) -> Result<Status, BridgeError> {
        let o = &self.options;
        let names = ServiceNames::with_prefix(&o.prefix);
        let ipc = Ipc::open("forewarn-bridge-in", &names, &o.capacities)?;
        let pose_out = ipc.pose_sender()?;
        let subscriber = self
            .session
            .declare_subscriber(&self.keys.pose)
            .with(zenoh::handlers::RingChannel::new(POSE_RING))
            .wait()
            .map_err(zerr)?;
        let status_pub = self.session.declare_publisher(&self.keys.status).wait().map_err(zerr)?;
        let _alive = self.session.liveliness().declare_token(&self.keys.alive).wait().map_err(zerr)?;

        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), BridgeError>>();
        let out = {
            let session = self.session.clone();
            let keys = self.keys.clone();
            let counters = Arc::clone(&self.counters);
            let stop = Arc::clone(&self.stop);
            let caps = o.capacities;
            let mirror = o.mirror_prediction;
            std::thread::Builder::new()
                .name("bridge-out".into())
                .spawn(move || out_loop(&session, &keys, &names, &caps, mirror, &counters, &stop, ready_tx))
                .map_err(|e| BridgeError::Zenoh(format!("cannot start the output thread: {e}")))?
        };
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(e),
            Err(_) => return Err(BridgeError::Zenoh("the output thread ended during setup".into())),
        }
        tracing::info!(
            zid = %self.session.zid(), pose = %self.keys.pose, hazard = %self.keys.hazard,
            status = %self.keys.status, alive = %self.keys.alive,
            "bridge ready"
        );

        let mut gate = Gate::new(o.gate);
        let mut delays = Delays::default();
        let started = Instant::now();
        let mut next_status = Instant::now() + o.status_period;
        let mut logged = [0u64; Refusal::ALL.len()];
        let c = &*self.counters;
        let status_of = |gate: &Gate, delays: &Delays| self.status(gate, delays, started);
        loop {
            if self.stop.load(Ordering::Relaxed) || ipc.termination_requested(Duration::ZERO) {
                break;
            }
            match subscriber.recv_timeout(Duration::from_millis(20)) {
                Ok(Some(sample)) => {
                    c.received.fetch_add(1, Ordering::Relaxed);
                    let recv_ns = monotonic_ns();
                    let payload = sample.payload().to_bytes();
                    let attachment = sample.attachment().map(|a| a.to_bytes());
                    let verdict = gate.admit(&payload, attachment.as_deref(), source_of(&sample), recv_ns, |e| match e {
                        Event::Pinned { person, source } => tracing::info!(person, %source, "person pinned to its source"),
                        Event::SourceChanged { person, from, to } => {
                            c.source_changes.fetch_add(1, Ordering::Relaxed);
                            tracing::warn!(person, %from, %to, "source changed: person untrusted (silence → the sidecar's pose_stale STOP, then warm-up)")
                        }
                        Event::ClockJumped { person, by_ns } => {
                            tracing::warn!(person, by_ms = by_ns as f64 / 1e6, "source clock jumped: person untrusted")
                        }
                    });
                    match verdict {
                        Ok(admitted) => {
                            delays.push(admitted.delay_ns);
                            match pose_out.send(&admitted.frame) {
                                Ok(0) => {
                                    c.no_sidecar.fetch_add(1, Ordering::Relaxed);
                                }
                                Ok(_) | Err(IpcSendError::Notify) => {
                                    c.forwarded.fetch_add(1, Ordering::Relaxed);
                                }
                                Err(e) => {
                                    c.not_delivered.fetch_add(1, Ordering::Relaxed);
                                    tracing::warn!(
                                        person = admitted.frame.person,
                                        seq = admitted.frame.seq,
                                        "pose frame not delivered: {e}"
                                    );
                                }
                            }
                        }
                        Err(r) => {
                            let n = c.refused[r.index()].fetch_add(1, Ordering::Relaxed) + 1;
                            // the first of each kind at once, then at most one line per status period
                            if logged[r.index()] == 0 {
                                logged[r.index()] = n;
                                tracing::warn!(
                                    refusal = r.name(), key = %sample.key_expr(), bytes = payload.len(),
                                    "pose sample refused, not written to the sidecar"
                                );
                            }
                        }
                    }
                }
                Ok(None) => {}
                Err(e) => {
                    tracing::error!("pose subscriber closed: {e}");
                    break;
                }
            }
            if Instant::now() >= next_status {
                next_status += o.status_period;
                let st = status_of(&gate, &delays);
                for r in Refusal::ALL {
                    let n = c.refused[r.index()].load(Ordering::Relaxed);
                    if logged[r.index()] != 0 && n > logged[r.index()] {
                        tracing::warn!(refusal = r.name(), since = n - logged[r.index()], total = n, "pose samples refused");
                        logged[r.index()] = n;
                    }
                }
                tracing::debug!(forwarded = st.forwarded, p50_us = st.delay.p50_us, p99_us = st.delay.p99_us, "bridge status");
                if let Ok(json) = serde_json::to_vec(&st)
                    && status_pub.put(json).encoding(zenoh::bytes::Encoding::APPLICATION_JSON).wait().is_err()
                {
                    c.put_errors.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
        self.stop.store(true, Ordering::Relaxed);
        let _ = out.join();
        let st = status_of(&gate, &delays);
        tracing::info!(
            received = st.received, forwarded = st.forwarded, refused = ?st.refused, not_delivered = st.not_delivered,
            flags_out = st.flags_out, p50_us = st.delay.p50_us, p99_us = st.delay.p99_us, "bridge stopped"
        );
        Ok(st)
    }

    fn status(&self, gate: &Gate, delays: &Delays, started: Instant) -> Status {
        let c = &*self.counters;
        let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
        Status {
            zid: self.session.zid().to_string(),
            uptime_s: started.elapsed().as_secs_f64(),
            received: l(&c.received),
            forwarded: l(&c.forwarded),
            refused: Refusal::ALL.iter().map(|r| (r.name().to_string(), l(&c.refused[r.index()]))).collect(),
            not_delivered: l(&c.not_delivered),
            no_sidecar: l(&c.no_sidecar),
            source_changes: l(&c.source_changes),
            flags_out: l(&c.flags_out),
            predictions_out: l(&c.predictions_out),
            put_errors: l(&c.put_errors),
            delay: delays.stats(),
            offsets_ns: gate.offsets().collect(),
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn out_loop(
    session: &zenoh::Session,
    keys: &Keys,
    names: &ServiceNames,
    caps: &Capacities,
    mirror: bool,
    c: &Counters,
    stop: &AtomicBool,
    ready: std::sync::mpsc::Sender<Result<(), BridgeError>>,
) {
    let setup = || -> Result<_, BridgeError> {
        let ipc = Ipc::open("forewarn-bridge-out", names, caps)?;
        let flags_in = ipc.hazard_receiver()?;
        let prediction_in = if mirror { Some(ipc.prediction_receiver()?) } else { None };
        let express = |key: &str| {
            session
                .declare_publisher(key.to_string())
                .congestion_control(zenoh::qos::CongestionControl::Drop)
                .priority(zenoh::qos::Priority::RealTime)
                .express(true)
                .wait()
                .map_err(zerr)
        };
        let flags_pub = express(&keys.hazard)?;
        let prediction_pub = express(&keys.prediction)?;
        Ok((ipc, flags_in, prediction_in, flags_pub, prediction_pub))
    };
    let (_ipc, flags_in, prediction_in, flags_pub, prediction_pub) = match setup() {
        Ok(s) => {
            let _ = ready.send(Ok(()));
            s
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    while !stop.load(Ordering::Relaxed) {
        // woken by the flags' event; the timeout bounds the predictions' extra delay
        let _ = flags_in.wait_wakeup(Duration::from_millis(10));
        while let Ok(Some(flags)) = flags_in.receive() {
            let flags: HazardFlags = flags;
            match flags_pub.put(bytes_of(&flags).to_vec()).attachment(type_names::HAZARD_FLAGS).wait() {
                Ok(()) => c.flags_out.fetch_add(1, Ordering::Relaxed),
                Err(_) => c.put_errors.fetch_add(1, Ordering::Relaxed),
            };
        }
        if let Some(rx) = &prediction_in {
            while let Ok(Some(p)) = rx.receive() {
                let p: Prediction = p;
                match prediction_pub.put(bytes_of(&p).to_vec()).attachment(type_names::PREDICTION).wait() {
                    Ok(()) => c.predictions_out.fetch_add(1, Ordering::Relaxed),
                    Err(_) => c.put_errors.fetch_add(1, Ordering::Relaxed),
                };
            }
        }
    }
}
