//! End-to-end latency measurement over real shared memory, against the measured transport floor.
//!
//! Input → output: a [`RunSpec`] (transport, wake-up, pacing, frame count) → three cooperating
//! roles, each meant to run in its own process (`forewarn latency` spawns them):
//!
//! ```text
//!  publisher ──PoseFrame──► sidecar ──HazardFlags──► subscriber (measures)
//!     e2e stream:   validate → compute → flags         pose stamp → flags received
//!     floor stream: the same payloads, no compute      (the transport floor, same run)
//! ```
//!
//! The two streams are interleaved frame by frame (floor frames half a period after the
//! end-to-end frames) so both see the same machine at the same moments; the ratio end to end ÷
//! floor is what the figures mean on any machine. Both travel the same services, queues and
//! wake-ups: a floor frame is a pose frame of person [`FLOOR_PERSON`], answered without compute.
//!
//! Transports: iceoryx2 shared memory through the sidecar's own IPC layer ([`Transport::Iceoryx2`]:
//! [`crate::ipc`]'s `Sender`/`Receiver`, the sidecar role's node opened with
//! [`Ipc::open_sidecar`] like `forewarn run`'s, so it creates and checks the services the same
//! way) and, as the baseline a user might pick instead, a Unix-domain datagram socket carrying
//! the same `repr(C)` bytes ([`Transport::UnixSocket`], see [`codec`]). The socket baseline is
//! kept because it answers a question the floor cannot — would plain sockets do as well? — and it
//! shares nothing with the iceoryx2 path to keep in step: no iceoryx2 code, no validation (the
//! sidecar role's compute is the real pipeline on either transport). Wake-up: blocking event wait
//! or busy polling. Pacing: a fixed rate or flat out (closed loop: the publisher sends the next
//! frame when the previous answer is back).
//!
//! Called by `src/cli/latency.rs`; costs what the run is configured to cost (a paced run of
//! N frames at R Hz takes N / R seconds).
//!
//! # Allocation
//! The roles allocate at start (histograms, sockets, ports). Per frame the sidecar role's own
//! code allocates nothing; what iceoryx2 allocates per sample is counted by the binary's
//! counting allocator ([`crate::alloc_count`]) and reported as `allocations_per_frame` (see
//! docs/latency.md).

pub mod codec;
pub mod product;
pub mod report;

use std::io::Write;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::time::Duration;

use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

use crate::clock::monotonic_ns;
use crate::ipc::{Capacities, Ipc, IpcSendError, IpcSetupError, Receiver, Sender, ServiceNames};
use crate::model::Model;
use crate::pipeline::{PipelineBuilder, SidecarPipeline};
use crate::plan::{self, Plan};
use crate::robot::RobotModel;
use crate::run::{EventWake, LoopSettings, Woke, serve_with};
use crate::skeleton::Pose;
use crate::synth;
use crate::wire::{self, HazardFlags, MAX_PLAN_STEPS, PoseFrame, RobotState};

/// `seq` of the frame that tells the sidecar and the subscriber to finish.
pub const STOP_SEQ: u64 = u64::MAX;

/// `person` of the floor stream's frames and answers: the sidecar role answers them without
/// compute (no person of the pipeline ever has this id in a latency run).
pub const FLOOR_PERSON: u32 = u32::MAX;

/// Transport between the three processes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum Transport {
    /// iceoryx2 publish-subscribe over shared memory (zero copy), event services for wake-up.
    Iceoryx2,
    /// Unix-domain datagram sockets carrying the structs' `repr(C)` bytes.
    UnixSocket,
}

/// How a waiting process learns that a message arrived.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum Wake {
    /// Sleep in a blocking wait (iceoryx2 `Listener::blocking_wait`, blocking `recv`).
    Event,
    /// Spin on a non-blocking receive (yielding the CPU between polls).
    Busy,
    /// Spin for 200 µs (`HYBRID_SPIN_NS`) after the last message, then sleep in the blocking
    /// event wait (iceoryx2 only): busy-polling latency while messages come back to back, event
    /// wake-up otherwise.
    Hybrid,
}

/// How long a [`Wake::Hybrid`] waiter spins after its last message before it blocks.
pub const HYBRID_SPIN_NS: u64 = 200_000;

/// One measured configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    /// Transport.
    pub transport: Transport,
    /// Wake-up.
    pub wake: Wake,
    /// Frames per second; `None` = flat out (closed loop).
    pub rate_hz: Option<f64>,
    /// End-to-end frames to publish (the same number of floor frames is interleaved).
    pub frames: u64,
    /// Leading frames of each stream left out of the statistics (connection set-up, caches).
    pub warmup: u64,
    /// Service-name prefix (iceoryx2) or socket directory (Unix socket); unique per run.
    pub channel: String,
    /// What the sidecar role does per end-to-end frame.
    #[serde(default)]
    pub compute: ComputeKind,
    /// Pin the roles to CPUs (sidecar alone on one, publisher and subscriber on another) when
    /// the process may run on at least two; see [`pin_role`].
    #[serde(default)]
    pub pin: bool,
}

/// Which role a process plays, for [`pin_role`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PinRole {
    /// The sidecar: the last allowed CPU, alone.
    Sidecar,
    /// Publisher or subscriber: the first allowed CPU (the publisher sleeps between frames, so
    /// the subscriber has that CPU to itself nearly all the time).
    Peer,
}

/// Restricts the calling process (its current thread and every thread it starts later) to
/// one CPU for `role`, chosen among the CPUs it may run on now. Returns the CPU, or `None`
/// when fewer than two CPUs are allowed (nothing is changed then).
///
/// # Errors
/// The OS refused (`sched_setaffinity`).
pub fn pin_role(role: PinRole) -> Result<Option<usize>, LatencyError> {
    use rustix::thread::{CpuSet, sched_getaffinity, sched_setaffinity};
    let allowed = sched_getaffinity(None).map_err(|e| LatencyError::Transfer(format!("sched_getaffinity: {e}")))?;
    let cpus: Vec<usize> = (0..CpuSet::MAX_CPU).filter(|&c| allowed.is_set(c)).collect();
    if cpus.len() < 2 {
        return Ok(None);
    }
    let cpu = match role {
        PinRole::Sidecar => cpus.last().copied(),
        PinRole::Peer => cpus.first().copied(),
    };
    let Some(cpu) = cpu else { return Ok(None) };
    let mut set = CpuSet::new();
    set.set(cpu);
    sched_setaffinity(None, &set).map_err(|e| LatencyError::Transfer(format!("sched_setaffinity to CPU {cpu}: {e}")))?;
    Ok(Some(cpu))
}

/// The sidecar role's per-frame compute. The validation-only stage this tool once had (a third
/// copy of the frame checks) is gone: the floor stream measures the transport alone, and the
/// pipeline validates frames with its own checks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum ComputeKind {
    /// The real pipeline of `forewarn run` (`PipelineCompute`): validation, predictor and
    /// hazard engine per frame, with the bundled default model and robot.
    #[default]
    Pipeline,
}

impl RunSpec {
    /// Short mode label, e.g. `iceoryx2/event/60Hz`.
    pub fn label(&self) -> String {
        let t = match self.transport {
            Transport::Iceoryx2 => "iceoryx2",
            Transport::UnixSocket => "uds",
        };
        let w = match self.wake {
            Wake::Event => "event",
            Wake::Busy => "busy",
            Wake::Hybrid => "hybrid",
        };
        let p = match self.rate_hz {
            Some(r) => format!("{r:.0}Hz"),
            None => "flat-out".to_string(),
        };
        if self.pin { format!("{t}/{w}/{p}/pinned") } else { format!("{t}/{w}/{p}") }
    }
}

/// Setup and protocol errors of the latency roles.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LatencyError {
    /// An iceoryx2 node, service or port could not be set up ([`crate::ipc`]'s error, which
    /// names the node or service).
    #[error(transparent)]
    Ipc(Box<IpcSetupError>),
    /// A socket operation failed.
    #[error("unix socket {path}: {source}")]
    Socket {
        /// Socket path.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A message could not be sent or received mid-run.
    #[error("{0}")]
    Transfer(String),
    /// A datagram of the wrong shape.
    #[error(transparent)]
    Codec(#[from] codec::CodecError),
    /// The per-frame compute could not be built (model, robot, pipeline).
    #[error("sidecar compute: {0}")]
    Compute(String),
}

impl From<IpcSetupError> for LatencyError {
    fn from(e: IpcSetupError) -> Self {
        LatencyError::Ipc(Box::new(e))
    }
}

fn transfer<E: core::fmt::Display>(what: &'static str) -> impl Fn(E) -> LatencyError {
    move |e| LatencyError::Transfer(format!("{what}: {e}"))
}

/// What the publisher reports when it is done.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PubResult {
    /// End-to-end frames sent.
    pub e2e_sent: u64,
    /// Floor frames sent.
    pub floor_sent: u64,
    /// Wall time of the run, s.
    pub seconds: f64,
}

/// What the sidecar role reports when it is done.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SidecarResult {
    /// Messages answered (both streams).
    pub answered: u64,
    /// Messages answered after the warm-up (the allocation window).
    pub steady_answered: u64,
    /// Heap allocations in the whole sidecar process during the steady window.
    pub steady_allocations: u64,
    /// Bytes allocated in the steady window.
    pub steady_alloc_bytes: u64,
    /// Name of the per-frame compute.
    pub compute: String,
}

impl SidecarResult {
    /// Heap allocations per answered message in steady state.
    pub fn allocations_per_frame(&self) -> f64 {
        if self.steady_answered == 0 { 0.0 } else { self.steady_allocations as f64 / self.steady_answered as f64 }
    }
}

/// Percentiles of one histogram, ns.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Samples.
    pub count: u64,
    /// Median.
    pub p50_ns: u64,
    /// 90th percentile.
    pub p90_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.9th percentile.
    pub p999_ns: u64,
    /// Largest.
    pub max_ns: u64,
    /// Mean.
    pub mean_ns: f64,
}

impl Summary {
    /// Percentiles of `h`.
    pub fn of(h: &Histogram<u64>) -> Summary {
        Summary {
            count: h.len(),
            p50_ns: h.value_at_quantile(0.50),
            p90_ns: h.value_at_quantile(0.90),
            p99_ns: h.value_at_quantile(0.99),
            p999_ns: h.value_at_quantile(0.999),
            max_ns: h.max(),
            mean_ns: h.mean(),
        }
    }
}

/// What the subscriber measured.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SubResult {
    /// Pose stamp → flags received, end-to-end stream (after warm-up).
    pub e2e: Summary,
    /// The same for the floor stream.
    pub floor: Summary,
    /// The sidecar's own compute time (`HazardFlags::compute_ns`), end-to-end stream.
    pub compute: Summary,
    /// Distinct end-to-end frames answered.
    pub e2e_received: u64,
    /// Distinct floor frames answered.
    pub floor_received: u64,
    /// Answers whose pose `seq` was not newer than the previous one of its stream.
    pub duplicates_or_reordered: u64,
    /// Union of the reason bits seen on the end-to-end stream.
    pub reasons_seen: u32,
    /// Recorded histogram of the end-to-end stream: (value ns, count).
    pub e2e_hist: Vec<(u64, u64)>,
    /// Recorded histogram of the floor stream: (value ns, count).
    pub floor_hist: Vec<(u64, u64)>,
}

fn new_hist() -> Result<Histogram<u64>, LatencyError> {
    // 1 ns .. 100 s at 3 significant digits; saturating records keep outliers as the max.
    Histogram::new_with_bounds(1, 100_000_000_000, 3).map_err(|e| LatencyError::Transfer(format!("histogram: {e}")))
}

fn recorded(h: &Histogram<u64>) -> Vec<(u64, u64)> {
    h.iter_recorded().map(|v| (v.value_iterated_to(), v.count_at_value())).collect()
}

// ---------------------------------------------------------------------------------------------
// The motion the publisher sends.

/// The pose frames the publisher sends, looped: a recording of the bundled synthetic task
/// ([`synth::generate`] with its defaults: 60 Hz, 9 cycles, one person), so the predictor in
/// the sidecar sees real, cyclic motion with measurement noise.
#[derive(Debug, Clone)]
pub struct Motion {
    frames: Vec<Pose>,
    valid: Vec<u32>,
    /// Frame rate of the recording, Hz.
    pub rate_hz: f64,
}

impl Motion {
    /// The synthetic default recording (≈ 0.1 s to generate; allocates).
    ///
    /// # Errors
    /// [`LatencyError::Transfer`] if the generator refuses its defaults (it does not).
    pub fn synthetic() -> Result<Motion, LatencyError> {
        let rec = synth::generate(&synth::SynthSettings::default())
            .map_err(|e| LatencyError::Transfer(format!("synthetic recording: {e}")))?;
        let track =
            rec.people.into_iter().next().ok_or_else(|| LatencyError::Transfer("synthetic recording has no track".into()))?;
        if track.frames.is_empty() {
            return Err(LatencyError::Transfer("synthetic recording has no frames".into()));
        }
        Ok(Motion { valid: track.valid, frames: track.frames, rate_hz: rec.rate_hz })
    }

    /// Frames in one loop.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// True when there are no frames (never for [`Motion::synthetic`]).
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Frame `seq` (the recording looped), `stamp_ns` left 0 for the sender to set.
    ///
    /// # Allocation
    /// None.
    pub fn frame(&self, seq: u64) -> PoseFrame {
        let n = self.frames.len().max(1) as u64;
        let i = (seq % n) as usize;
        let mut f = PoseFrame {
            seq,
            stamp_ns: 0,
            person: 0,
            valid: self.valid.get(i).copied().unwrap_or(wire::ALL_JOINTS_VALID),
            ..Default::default()
        };
        if let Some(p) = self.frames.get(i) {
            for (dst, src) in f.joints.iter_mut().zip(p.iter()) {
                *dst = [src[0] as f32, src[1] as f32, src[2] as f32];
            }
        }
        f
    }
}

// ---------------------------------------------------------------------------------------------
// Per-frame compute of the sidecar role.

/// What the sidecar role does with an end-to-end frame.
pub trait FrameCompute {
    /// Name for reports.
    fn name(&self) -> &'static str;
    /// Fills `out` (level, reasons, …) for `frame`.
    ///
    /// # Allocation
    /// Implementations must not allocate.
    fn compute(&mut self, frame: &PoseFrame, now_ns: u64, out: &mut HazardFlags);
    /// Called once before the first frame and after each answer has been sent, outside the
    /// timed compute and the pose → flags path (e.g. to make the robot state the next frame
    /// finds in its robot queue).
    ///
    /// # Allocation
    /// Implementations must not allocate.
    fn prepare(&mut self, _now_ns: u64) {}
}

/// The real per-frame work of `forewarn run`: [`crate::pipeline::SidecarPipeline`] (predictor +
/// hazard engine, built by [`PipelineBuilder`] with default settings) on every frame, against a
/// robot state refreshed at 125 Hz from the bundled cobot's pick-and-place plan (what
/// `forewarn robot-sim` publishes), made by [`FrameCompute::prepare`] between frames, off the
/// measured path, as another process would publish it into the sidecar's robot queue.
///
/// # Allocation
/// [`PipelineCompute::new`] allocates everything; per frame, none.
pub struct PipelineCompute {
    pipeline: SidecarPipeline,
    plan: Plan,
    robot: RobotState,
    robot_seq: u64,
    t0_ns: Option<u64>,
    last_robot_ns: u64,
}

impl core::fmt::Debug for PipelineCompute {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("PipelineCompute").field("pipeline", &self.pipeline).field("robot_seq", &self.robot_seq).finish()
    }
}

/// Robot-state refresh period of [`PipelineCompute`] (125 Hz, `robot-sim`'s default).
const ROBOT_PERIOD_NS: u64 = 8_000_000;

impl PipelineCompute {
    /// Builds the pipeline for `model` and `robot` with default settings, and the robot's
    /// default pick-and-place plan.
    ///
    /// # Errors
    /// [`LatencyError::Compute`] naming the stage that refused.
    pub fn new(model: &Model, robot: RobotModel) -> Result<PipelineCompute, LatencyError> {
        let plan = plan::pick_and_place(&robot, &plan::PickPlaceSettings::default())
            .map_err(|e| LatencyError::Compute(format!("robot plan: {e}")))?;
        let pipeline = PipelineBuilder::new(model).robot(robot).build().map_err(|e| LatencyError::Compute(e.to_string()))?;
        Ok(PipelineCompute { pipeline, plan, robot: RobotState::default(), robot_seq: 0, t0_ns: None, last_robot_ns: 0 })
    }

    /// Loads the model file and the robot file and builds [`PipelineCompute::new`].
    ///
    /// # Errors
    /// [`LatencyError::Compute`] naming the file and the cause.
    pub fn from_files(model: &Path, robot: &Path) -> Result<PipelineCompute, LatencyError> {
        let m = crate::model_file::load_model(model).map_err(|e| LatencyError::Compute(e.to_string()))?;
        let r = RobotModel::load(robot).map_err(|e| LatencyError::Compute(format!("robot model {}: {e}", robot.display())))?;
        Self::new(&m, r)
    }

    /// The pipeline's counters (frames, levels, overruns, …).
    pub fn counters(&self) -> &crate::pipeline::PipelineCounters {
        self.pipeline.counters()
    }
}

impl FrameCompute for PipelineCompute {
    fn name(&self) -> &'static str {
        "pipeline (predict+hazard)"
    }
    fn prepare(&mut self, now_ns: u64) {
        let t0 = *self.t0_ns.get_or_insert(now_ns);
        if self.robot_seq == 0 || now_ns.saturating_sub(self.last_robot_ns) >= ROBOT_PERIOD_NS {
            self.robot_seq += 1;
            let t = now_ns.saturating_sub(t0) as f64 * 1e-9;
            self.plan.fill_state(t, now_ns, self.robot_seq, MAX_PLAN_STEPS, &mut self.robot);
            self.last_robot_ns = now_ns;
        }
    }
    fn compute(&mut self, frame: &PoseFrame, now_ns: u64, out: &mut HazardFlags) {
        let seq = out.seq;
        *out = *self.pipeline.step(frame, Some(&self.robot), now_ns);
        out.seq = seq;
    }
}

fn answer(frame: &PoseFrame, compute: Option<&mut dyn FrameCompute>, seq: u64) -> HazardFlags {
    let t0 = monotonic_ns();
    let mut out =
        HazardFlags { seq, pose_seq: frame.seq, pose_stamp_ns: frame.stamp_ns, person: frame.person, ..Default::default() };
    match compute {
        Some(c) => c.compute(frame, t0, &mut out),
        None => {
            out.level = wire::Level::Clear as u32;
        }
    }
    let t1 = monotonic_ns();
    out.compute_ns = t1.saturating_sub(t0);
    out.publish_ns = t1;
    out
}

/// Prints `READY` on stdout (the parent waits for it before starting the next role).
fn ready() {
    let mut o = std::io::stdout().lock();
    let _ = writeln!(o, "READY");
    let _ = o.flush();
}

// ---------------------------------------------------------------------------------------------
// iceoryx2 plumbing: the sidecar's own IPC layer.

/// Queue length of every latency subscriber: flat out, answers come every ≈ 20 µs, and a
/// reader descheduled for 5 ms on a loaded 2-core machine would overrun a 256-deep queue.
const LATENCY_BUFFER: usize = 4096;

/// The latency services: [`Capacities::default`] with deep pose and hazard queues (no run fills
/// them unless a reader stalls for `LATENCY_BUFFER` messages; a full hazard queue overwrites
/// its oldest answer and the subscriber counts a lost frame, a full pose queue makes the
/// publisher give that frame up after the backpressure bound).
fn latency_capacities() -> Capacities {
    Capacities { pose_buffer: LATENCY_BUFFER, hazard_buffer: LATENCY_BUFFER, ..Capacities::default() }
}

/// The node of `role` on the run's services (`<channel>/pose`, `<channel>/hazard`).
fn latency_ipc(spec: &RunSpec, role: &str, sidecar: bool) -> Result<Ipc, LatencyError> {
    let names = ServiceNames::with_prefix(&spec.channel);
    let node = format!("forewarn-latency-{role}");
    let caps = latency_capacities();
    Ok(if sidecar { Ipc::open_sidecar(&node, &names, &caps)? } else { Ipc::open(&node, &names, &caps)? })
}

/// Sends one sample and wakes its readers. A pose frame given up on a full queue is not an
/// error here: it is never answered, and the subscriber counts it lost.
fn send<T: iceoryx2::prelude::ZeroCopySend + core::fmt::Debug + Copy + 'static>(
    tx: &Sender<T>,
    v: &T,
) -> Result<(), LatencyError> {
    match tx.send(v) {
        Ok(_) | Err(IpcSendError::NotDelivered) => Ok(()),
        Err(e) => Err(LatencyError::Transfer(format!("send: {e}"))),
    }
}

fn recv<T: iceoryx2::prelude::ZeroCopySend + core::fmt::Debug + Copy + 'static>(
    rx: &Receiver<T>,
) -> Result<Option<T>, LatencyError> {
    rx.receive().map_err(transfer("receive"))
}

/// Waits for the next message the way [`Wake`] says, on a [`Receiver`]'s wake-ups. With
/// [`Wake::Busy`] the wake-ups are never consumed: iceoryx2 then coalesces further notifications
/// without a system call, as if nobody listened.
struct Waiter {
    wake: Wake,
    idle_since: Option<u64>,
}

impl Waiter {
    fn new(wake: Wake) -> Waiter {
        Waiter { wake, idle_since: None }
    }

    /// A message arrived (or one is due now): spin again before blocking.
    fn active(&mut self) {
        self.idle_since = None;
    }

    /// Nothing was there: wait a little.
    fn idle<T: iceoryx2::prelude::ZeroCopySend + core::fmt::Debug + Copy + 'static>(
        &mut self,
        rx: &Receiver<T>,
    ) -> Result<(), LatencyError> {
        let block = match self.wake {
            Wake::Event => true,
            Wake::Busy => false,
            Wake::Hybrid => {
                let now = monotonic_ns();
                now.saturating_sub(*self.idle_since.get_or_insert(now)) >= HYBRID_SPIN_NS
            }
        };
        if block {
            rx.wait_wakeup(Duration::from_millis(500)).map(|_| ()).map_err(transfer("wait"))
        } else {
            // Busy polling: give the core away only if another task is runnable (on a
            // 2-core machine three processes share two cores), otherwise come straight back.
            std::thread::yield_now();
            Ok(())
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Unix-socket plumbing.

fn sock_path(dir: &str, name: &str) -> PathBuf {
    Path::new(dir).join(name)
}

fn bind(dir: &str, name: &str, wake: Wake) -> Result<UnixDatagram, LatencyError> {
    let path = sock_path(dir, name);
    let _ = std::fs::remove_file(&path);
    let s = UnixDatagram::bind(&path).map_err(|source| LatencyError::Socket { path: path.clone(), source })?;
    match wake {
        Wake::Busy => s.set_nonblocking(true),
        Wake::Event => s.set_read_timeout(Some(Duration::from_millis(500))),
        Wake::Hybrid => {
            return Err(LatencyError::Transfer("hybrid wake-up is implemented for iceoryx2 only".into()));
        }
    }
    .map_err(|source| LatencyError::Socket { path, source })?;
    Ok(s)
}

/// Receives one datagram; `Ok(None)` when nothing is there (busy) or the wait timed out (event).
fn dgram(s: &UnixDatagram, buf: &mut [u8]) -> Result<Option<usize>, LatencyError> {
    match s.recv(buf) {
        Ok(n) => Ok(Some(n)),
        Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {
            std::thread::yield_now();
            Ok(None)
        }
        Err(e) => Err(LatencyError::Transfer(format!("recv: {e}"))),
    }
}

fn send_dgram(s: &UnixDatagram, bytes: &[u8], to: &Path) -> Result<(), LatencyError> {
    loop {
        match s.send_to(bytes, to) {
            Ok(_) => return Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => core::hint::spin_loop(),
            Err(e) => return Err(LatencyError::Transfer(format!("send to {}: {e}", to.display()))),
        }
    }
}

/// Stream tags of the socket datagrams: byte 0; the struct bytes follow.
const TAG_E2E: u8 = 1;
const TAG_FLOOR: u8 = 2;

// ---------------------------------------------------------------------------------------------
// Roles.

/// Runs the pose publisher until `spec.frames` end-to-end frames (and as many floor frames) are
/// sent, then sends the stop frame.
///
/// # Errors
/// Setup failures and mid-run transfer failures.
pub fn run_publisher(spec: &RunSpec) -> Result<PubResult, LatencyError> {
    let start = monotonic_ns();
    let period_ns = spec.rate_hz.map(|r| (1e9 / r.max(0.001)) as u64);
    let mut res = PubResult::default();
    let motion = Motion::synthetic()?;
    if spec.pin {
        pin_role(PinRole::Peer)?;
    }
    match spec.transport {
        Transport::Iceoryx2 => {
            let ipc = latency_ipc(spec, "publisher", false)?;
            let pose = ipc.pose_sender()?;
            // Closed loop (flat out): the publisher also reads the answers.
            let mut back = if period_ns.is_none() { Some((ipc.hazard_receiver()?, Waiter::new(spec.wake))) } else { None };
            ready();
            std::thread::sleep(Duration::from_millis(50));
            let mut next = monotonic_ns();
            for k in 0..spec.frames {
                for floor in [false, true] {
                    if let Some(period) = period_ns {
                        let due = next + if floor { period / 2 } else { 0 };
                        sleep_until(due);
                    }
                    let mut f = motion.frame(k);
                    if floor {
                        f.person = FLOOR_PERSON;
                    }
                    f.stamp_ns = monotonic_ns();
                    send(&pose, &f)?;
                    if let Some((rx, waiter)) = &mut back {
                        let deadline = monotonic_ns() + 2_000_000_000;
                        waiter.active();
                        'wait: loop {
                            while let Some(a) = recv(rx)? {
                                if a.pose_seq == k && (a.person == FLOOR_PERSON) == floor {
                                    break 'wait;
                                }
                            }
                            if monotonic_ns() > deadline {
                                break; // a lost answer; the subscriber counts it
                            }
                            waiter.idle(rx)?;
                        }
                    }
                }
                res.e2e_sent += 1;
                res.floor_sent += 1;
                if let Some(period) = period_ns {
                    next += period;
                }
            }
            std::thread::sleep(Duration::from_millis(20));
            let stop = PoseFrame { seq: STOP_SEQ, stamp_ns: monotonic_ns(), person: FLOOR_PERSON, ..Default::default() };
            send(&pose, &stop)?;
        }
        Transport::UnixSocket => {
            let me = bind(&spec.channel, "pub.sock", spec.wake)?;
            let to = sock_path(&spec.channel, "pose.sock");
            ready();
            std::thread::sleep(Duration::from_millis(50));
            let mut buf = [0u8; 1 + codec::POSE_BYTES];
            let mut back = [0u8; 1 + codec::FLAGS_BYTES];
            let mut next = monotonic_ns();
            for k in 0..spec.frames {
                for tag in [TAG_E2E, TAG_FLOOR] {
                    if let Some(period) = period_ns {
                        sleep_until(next + if tag == TAG_E2E { 0 } else { period / 2 });
                    }
                    let mut f = motion.frame(k);
                    f.stamp_ns = monotonic_ns();
                    encode_tagged_pose(tag, &f, &mut buf);
                    send_dgram(&me, &buf, &to)?;
                    if period_ns.is_none() {
                        let deadline = monotonic_ns() + 2_000_000_000;
                        loop {
                            if let Some(n) = dgram(&me, &mut back)? {
                                let a = codec::decode_flags(back.get(1..n).unwrap_or(&[]))?;
                                if a.pose_seq == k {
                                    break;
                                }
                            }
                            if monotonic_ns() > deadline {
                                break;
                            }
                        }
                    }
                }
                res.e2e_sent += 1;
                res.floor_sent += 1;
                if let Some(period) = period_ns {
                    next += period;
                }
            }
            std::thread::sleep(Duration::from_millis(20));
            let stop = PoseFrame { seq: STOP_SEQ, stamp_ns: monotonic_ns(), ..Default::default() };
            encode_tagged_pose(TAG_FLOOR, &stop, &mut buf);
            send_dgram(&me, &buf, &to)?;
        }
    }
    res.seconds = (monotonic_ns() - start) as f64 * 1e-9;
    Ok(res)
}

fn encode_tagged_pose(tag: u8, f: &PoseFrame, buf: &mut [u8; 1 + codec::POSE_BYTES]) {
    let mut body = [0u8; codec::POSE_BYTES];
    codec::encode_pose(f, &mut body);
    buf[0] = tag;
    buf[1..].copy_from_slice(&body);
}

fn encode_tagged_flags(tag: u8, f: &HazardFlags, buf: &mut [u8; 1 + codec::FLAGS_BYTES]) {
    let mut body = [0u8; codec::FLAGS_BYTES];
    codec::encode_flags(f, &mut body);
    buf[0] = tag;
    buf[1..].copy_from_slice(&body);
}

fn sleep_until(due_ns: u64) {
    let now = monotonic_ns();
    if due_ns > now {
        std::thread::sleep(Duration::from_nanos(due_ns - now));
    }
}

/// The sidecar role's answer stage ([`crate::run::Answer`]): every end-to-end frame through
/// `compute`, every floor frame with no compute, the stop frame ends the run; the allocation
/// window from the first steady frame to the last answer.
struct RoleAnswer<'c> {
    compute: &'c mut dyn FrameCompute,
    alloc_count: &'c dyn Fn() -> (u64, u64),
    warmup: u64,
    res: SidecarResult,
    window_start: Option<(u64, u64)>,
    window_end: (u64, u64),
    done: bool,
}

impl<'c> RoleAnswer<'c> {
    fn new(spec: &RunSpec, compute: &'c mut dyn FrameCompute, alloc_count: &'c dyn Fn() -> (u64, u64)) -> Self {
        let res = SidecarResult { compute: compute.name().to_string(), ..Default::default() };
        // The robot state for the next frame is taken in after an answer has gone out: in the
        // running sidecar it comes from another process (`robot-sim`, the robot controller) and
        // waits in the robot queue; making it here is that process's work, not the sidecar's, so
        // it stays off the measured pose → flags path.
        compute.prepare(monotonic_ns());
        RoleAnswer { compute, alloc_count, warmup: spec.warmup, res, window_start: None, window_end: (0, 0), done: false }
    }

    fn result(mut self) -> SidecarResult {
        if let Some((a0, b0)) = self.window_start {
            self.res.steady_allocations = self.window_end.0.saturating_sub(a0);
            self.res.steady_alloc_bytes = self.window_end.1.saturating_sub(b0);
        }
        self.res
    }
}

impl crate::run::Answer for RoleAnswer<'_> {
    fn frame(&mut self, f: &PoseFrame, _robot: Option<&RobotState>, _now_ns: u64) -> HazardFlags {
        if f.seq == STOP_SEQ {
            self.done = true;
            return HazardFlags { pose_seq: STOP_SEQ, person: FLOOR_PERSON, ..Default::default() };
        }
        if self.window_start.is_none() && f.seq >= self.warmup {
            self.window_start = Some((self.alloc_count)());
        }
        let is_floor = f.person == FLOOR_PERSON;
        let a = answer(f, if is_floor { None } else { Some(&mut *self.compute) }, 0);
        self.res.answered += 1;
        if self.window_start.is_some() {
            self.res.steady_answered += 1;
        }
        a
    }
    fn published(&mut self, flags: &HazardFlags, _sent: bool) {
        if flags.pose_seq == STOP_SEQ {
            return;
        }
        if flags.person != FLOOR_PERSON {
            self.compute.prepare(monotonic_ns());
        }
        self.window_end = (self.alloc_count)();
    }
    fn finished(&self) -> bool {
        self.done
    }
}

/// [`Wake::Busy`] as a wake stage of the run loop: polls the pose queue, yielding the CPU
/// between polls; the wake-ups are never consumed (iceoryx2 then coalesces further
/// notifications without a system call, as if nobody listened).
struct BusyWake;

impl crate::run::Wake for BusyWake {
    fn wait(&mut self, pose: &Receiver<PoseFrame>, _: Option<u64>, _: u64, _: u64, _: &mut dyn FnMut(u64)) -> Woke {
        match pose.has_samples() {
            Ok(true) => Woke::Notified,
            Ok(false) => {
                // give the core away only if another task is runnable (on a 2-core machine
                // three processes share two cores), otherwise come straight back
                std::thread::yield_now();
                Woke::Idle
            }
            Err(_) => Woke::Failed("pose queue poll failed"),
        }
    }
}

/// [`Wake::Hybrid`] as a wake stage: busy polling for [`HYBRID_SPIN_NS`] after the last frame,
/// then the run loop's event wait.
#[derive(Default)]
struct HybridWake {
    last_frame_ns: u64,
}

impl crate::run::Wake for HybridWake {
    fn wait(&mut self, p: &Receiver<PoseFrame>, due: Option<u64>, now: u64, until: u64, b: &mut dyn FnMut(u64)) -> Woke {
        let woke = if now.saturating_sub(self.last_frame_ns) < HYBRID_SPIN_NS {
            BusyWake.wait(p, due, now, until, b)
        } else {
            EventWake.wait(p, due, now, until, b)
        };
        if woke == Woke::Notified {
            self.last_frame_ns = monotonic_ns();
        }
        woke
    }
}

/// The sidecar role's loop timing: a tick every 100 ms (no heartbeats to send: it only drains
/// the queues and checks for signals), no robot watchdog, no counter log, no predictions.
const ROLE_LOOP: LoopSettings =
    LoopSettings { tick_ns: 100_000_000, robot_watchdog_ns: u64::MAX, stats_ns: u64::MAX, publish_prediction: false };

/// Runs the sidecar role: answers every end-to-end frame through `compute` and every floor frame
/// with no compute, until the stop frame. Over iceoryx2 this is the sidecar's own loop
/// ([`crate::run::serve_with`]) with the role's answer stage and a wake stage for `spec.wake`;
/// over the Unix socket, the same answer stage behind a blocking or non-blocking `recv`.
/// `alloc_count` reads the process's allocation counter (number of allocations, bytes); the
/// binary passes its counting allocator's.
///
/// # Errors
/// Setup failures and mid-run transfer failures.
///
/// # Allocation
/// Per frame, none in this function; iceoryx2's per-sample residue is what `alloc_count` sees.
pub fn run_sidecar(
    spec: &RunSpec,
    compute: &mut dyn FrameCompute,
    alloc_count: &dyn Fn() -> (u64, u64),
) -> Result<SidecarResult, LatencyError> {
    if spec.pin {
        pin_role(PinRole::Sidecar)?;
    }
    let mut role = RoleAnswer::new(spec, compute, alloc_count);
    match spec.transport {
        Transport::Iceoryx2 => {
            let ipc = latency_ipc(spec, "sidecar", true)?;
            let options = crate::run::Options { ready: Some(&ready), ..Default::default() };
            let report = match spec.wake {
                Wake::Event => serve_with(&ipc, &mut role, EventWake, ROLE_LOOP, options),
                Wake::Busy => serve_with(&ipc, &mut role, BusyWake, ROLE_LOOP, options),
                Wake::Hybrid => serve_with(&ipc, &mut role, HybridWake::default(), ROLE_LOOP, options),
            }
            .map_err(|e| LatencyError::Transfer(e.to_string()))?;
            if report.counters.send_errors > 0 {
                return Err(LatencyError::Transfer(format!("{} hazard sends failed", report.counters.send_errors)));
            }
        }
        Transport::UnixSocket => socket_sidecar(spec, &mut role)?,
    }
    Ok(role.result())
}

/// The sidecar role over Unix-domain datagrams (the baseline transport: no iceoryx2 code).
fn socket_sidecar(spec: &RunSpec, role: &mut RoleAnswer<'_>) -> Result<(), LatencyError> {
    use crate::run::Answer;
    let me = bind(&spec.channel, "pose.sock", spec.wake)?;
    let sub = sock_path(&spec.channel, "flags.sock");
    let publ = sock_path(&spec.channel, "pub.sock");
    let closed_loop = spec.rate_hz.is_none();
    ready();
    let mut buf = [0u8; 1 + codec::POSE_BYTES];
    let mut out = [0u8; 1 + codec::FLAGS_BYTES];
    let mut seq = 0u64;
    while !role.finished() {
        let Some(nb) = dgram(&me, &mut buf)? else { continue };
        let tag = buf[0];
        let mut f = codec::decode_pose(buf.get(1..nb).unwrap_or(&[]))?;
        if tag == TAG_FLOOR && f.seq != STOP_SEQ {
            f.person = FLOOR_PERSON;
        }
        seq += 1;
        let mut a = role.frame(&f, None, monotonic_ns());
        a.seq = seq;
        if a.pose_seq == STOP_SEQ {
            a.person = 0;
            a.publish_ns = monotonic_ns();
        }
        encode_tagged_flags(if a.pose_seq == STOP_SEQ { TAG_FLOOR } else { tag }, &a, &mut out);
        send_dgram(&me, &out, &sub)?;
        if closed_loop && a.pose_seq != STOP_SEQ {
            send_dgram(&me, &out, &publ)?;
        }
        role.published(&a, true);
    }
    Ok(())
}

struct Tally {
    e2e: Histogram<u64>,
    floor: Histogram<u64>,
    compute: Histogram<u64>,
    last: [Option<u64>; 2],
    received: [u64; 2],
    dup: u64,
    reasons: u32,
    warmup: u64,
}

impl Tally {
    fn new(warmup: u64) -> Result<Self, LatencyError> {
        Ok(Self {
            e2e: new_hist()?,
            floor: new_hist()?,
            compute: new_hist()?,
            last: [None; 2],
            received: [0; 2],
            dup: 0,
            reasons: 0,
            warmup,
        })
    }
    /// Returns false on the stop answer.
    fn add(&mut self, is_floor: bool, a: &HazardFlags, now: u64) -> bool {
        if a.pose_seq == STOP_SEQ {
            return false;
        }
        let i = usize::from(is_floor);
        if let Some(l) = self.last.get(i).copied().flatten()
            && a.pose_seq <= l
        {
            self.dup += 1;
            return true;
        }
        if let Some(l) = self.last.get_mut(i) {
            *l = Some(a.pose_seq);
        }
        if let Some(r) = self.received.get_mut(i) {
            *r += 1;
        }
        if a.pose_seq < self.warmup {
            return true;
        }
        let lat = now.saturating_sub(a.pose_stamp_ns).max(1);
        if is_floor {
            self.floor.saturating_record(lat);
        } else {
            self.e2e.saturating_record(lat);
            self.compute.saturating_record(a.compute_ns.max(1));
            self.reasons |= a.reasons;
        }
        true
    }
    fn result(&self) -> SubResult {
        SubResult {
            e2e: Summary::of(&self.e2e),
            floor: Summary::of(&self.floor),
            compute: Summary::of(&self.compute),
            e2e_received: self.received[0],
            floor_received: self.received[1],
            duplicates_or_reordered: self.dup,
            reasons_seen: self.reasons,
            e2e_hist: recorded(&self.e2e),
            floor_hist: recorded(&self.floor),
        }
    }
}

/// Runs the flags subscriber: stamps every answer on arrival until the stop answer, or until
/// nothing arrived for `idle_timeout`.
///
/// # Errors
/// Setup failures and mid-run transfer failures.
pub fn run_subscriber(spec: &RunSpec, idle_timeout: Duration) -> Result<SubResult, LatencyError> {
    let mut t = Tally::new(spec.warmup)?;
    if spec.pin {
        pin_role(PinRole::Peer)?;
    }
    let idle_ns = idle_timeout.as_nanos() as u64;
    let mut last_rx = monotonic_ns();
    match spec.transport {
        Transport::Iceoryx2 => {
            let ipc = latency_ipc(spec, "subscriber", false)?;
            let hazard = ipc.hazard_receiver()?;
            let mut waiter = Waiter::new(spec.wake);
            ready();
            'run: loop {
                let mut any = false;
                while let Some(a) = recv(&hazard)? {
                    let now = monotonic_ns();
                    any = true;
                    last_rx = now;
                    if !t.add(a.person == FLOOR_PERSON, &a, now) {
                        break 'run;
                    }
                }
                if any {
                    waiter.active();
                } else {
                    if monotonic_ns() - last_rx > idle_ns {
                        break;
                    }
                    waiter.idle(&hazard)?;
                }
            }
        }
        Transport::UnixSocket => {
            let me = bind(&spec.channel, "flags.sock", spec.wake)?;
            ready();
            let mut buf = [0u8; 1 + codec::FLAGS_BYTES];
            loop {
                match dgram(&me, &mut buf)? {
                    Some(nb) => {
                        let now = monotonic_ns();
                        last_rx = now;
                        let a = codec::decode_flags(buf.get(1..nb).unwrap_or(&[]))?;
                        if !t.add(buf[0] == TAG_FLOOR, &a, now) {
                            break;
                        }
                    }
                    None => {
                        if monotonic_ns() - last_rx > idle_ns {
                            break;
                        }
                    }
                }
            }
        }
    }
    Ok(t.result())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::{self, NUM_JOINTS};
    use crate::wire::reason;

    #[test]
    fn synthetic_motion_moves_with_plausible_bones_and_loops() {
        let m = Motion::synthetic().expect("motion");
        assert!(m.len() > 600, "{} frames", m.len());
        assert_eq!(m.rate_hz, 60.0);
        let pose = |f: &PoseFrame| -> Pose { core::array::from_fn(|j| core::array::from_fn(|v| f64::from(f.joints[j][v]))) };
        let l0 = skeleton::segment_lengths(&pose(&m.frame(0)));
        let mut travel = 0.0;
        for k in 1..m.len() as u64 {
            let (a, b) = (m.frame(k - 1), m.frame(k));
            assert_eq!(b.seq, k);
            let l = skeleton::segment_lengths(&pose(&b));
            for j in 1..NUM_JOINTS {
                assert!((l[j] - l0[j]).abs() < 0.2 * l0[j], "joint {j} at frame {k}: {} vs {}", l[j], l0[j]);
            }
            travel += skeleton::dist3(&pose(&a)[9], &pose(&b)[9]);
        }
        // The right hand really moves (the task reaches to four screws per cycle).
        assert!(travel > 5.0, "right hand travelled only {travel} m");
        // Looped: frame n is frame 0 again, with its own seq.
        let n = m.len() as u64;
        assert_eq!(m.frame(n).joints, m.frame(0).joints);
        assert_eq!(m.frame(n).seq, n);
    }

    #[test]
    fn pipeline_compute_runs_the_real_predictor_and_hazard_engine_on_the_synthetic_task() {
        let mut c =
            PipelineCompute::from_files(Path::new("models/synthetic-default.fwm"), Path::new(crate::robot::DEFAULT_ROBOT_FILE))
                .expect("default model and robot");
        let m = Motion::synthetic().expect("motion");
        let dt = (1e9 / m.rate_hz) as u64;
        let t0 = 1_000_000_000u64;
        let mut warming = 0;
        let mut separations = Vec::new();
        for k in 0..600u64 {
            let now = t0 + k * dt;
            let mut f = m.frame(k);
            f.stamp_ns = now;
            let mut out = HazardFlags { seq: 77, ..Default::default() };
            c.prepare(now);
            c.compute(&f, now, &mut out);
            assert_eq!((out.seq, out.pose_seq, out.pose_stamp_ns), (77, k, now), "identity of the answer");
            assert!(out.robot_seq > 0, "robot state was given");
            assert_eq!(out.reasons & (reason::ROBOT_STATE_STALE | reason::POSE_INVALID), 0, "frame {k}: {:#x}", out.reasons);
            if out.reasons & reason::WARMING_UP != 0 {
                warming += 1;
            } else {
                assert_eq!(out.reasons & reason::CONSERVATIVE_FORECAST, 0, "frame {k}: model forecast after warm-up");
                separations.push(out.min_separation_m);
            }
        }
        // Warm-up is the model's window (4 s at 60 Hz), then model forecasts.
        assert!((200..=260).contains(&warming), "{warming} warming-up frames");
        assert_eq!(c.counters().frames, 600);
        // Separation to the moving robot varies over the cycle and is finite.
        let bad: Vec<_> = separations.iter().filter(|s| !s.is_finite()).collect();
        assert!(bad.is_empty(), "{} non-finite separations, e.g. {:?}", bad.len(), bad.first());
        let (lo, hi) = separations.iter().fold((f32::MAX, f32::MIN), |(a, b), &s| (a.min(s), b.max(s)));
        assert!(hi - lo > 0.05, "separation {lo}..{hi} m does not vary");
    }

    #[test]
    fn pin_role_restricts_the_calling_thread_to_one_allowed_cpu() {
        use rustix::thread::{CpuSet, sched_getaffinity};
        // On a thread of its own: affinity is per thread, the test harness keeps its own.
        std::thread::spawn(|| {
            let before = sched_getaffinity(None).expect("affinity");
            let allowed: Vec<usize> = (0..CpuSet::MAX_CPU).filter(|&c| before.is_set(c)).collect();
            let got = pin_role(PinRole::Sidecar).expect("pin");
            let after = sched_getaffinity(None).expect("affinity");
            let now: Vec<usize> = (0..CpuSet::MAX_CPU).filter(|&c| after.is_set(c)).collect();
            if allowed.len() < 2 {
                assert_eq!(got, None);
                assert_eq!(now, allowed, "nothing changed with a single CPU");
            } else {
                assert_eq!(got, allowed.last().copied());
                assert_eq!(now, vec![allowed[allowed.len() - 1]]);
            }
        })
        .join()
        .expect("thread");
    }

    #[test]
    fn tally_counts_distinct_answers_and_skips_warmup_in_the_histograms() {
        let mut t = Tally::new(2).unwrap();
        for s in 0..10u64 {
            let a = HazardFlags { pose_seq: s, pose_stamp_ns: 100, compute_ns: 5, ..Default::default() };
            assert!(t.add(false, &a, 100 + 1000 * (s + 1)));
        }
        let dup = HazardFlags { pose_seq: 4, ..Default::default() };
        assert!(t.add(false, &dup, 0));
        assert!(!t.add(true, &HazardFlags { pose_seq: STOP_SEQ, ..Default::default() }, 0));
        let r = t.result();
        assert_eq!(r.e2e_received, 10);
        assert_eq!(r.e2e.count, 8);
        assert_eq!(r.duplicates_or_reordered, 1);
        assert!(r.e2e.max_ns >= 9990 && r.e2e.max_ns <= 10_010, "{}", r.e2e.max_ns);
    }
}
