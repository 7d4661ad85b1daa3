//! The per-frame pipeline: predict + hazard for several people, no I/O.
//!
//! Input → output: a [`PoseFrame`] (+ the newest fresh [`RobotState`], or `None` when it is
//! missing or stale) → the [`HazardFlags`] answering that frame, and the person's [`Forecast`]
//! (for the `Prediction` payload, [`Pipeline::fill_prediction`]). Called by [`crate::run`]
//! (the sidecar loop), `demo`, the latency tools and the tests.
//!
//! # People
//! A fixed, configured number of slots ([`PipelineSettings::max_people`]), each with its own
//! predictor and hazard-engine state, keyed by `PoseFrame::person`. A new person takes a free
//! slot (its state is reset first); when every slot is taken, the frame is answered with
//! `STOP` + [`reason::PERSON_CAPACITY`] (fail safe: the sidecar cannot vouch for someone it does
//! not track) and counted. A person with no frame for [`PipelineSettings::person_forget`] is
//! forgotten and the slot freed.
//!
//! # Fail-safe timing ([`Pipeline::heartbeats`])
//! Called on a timer. For each tracked person whose last answer is older than the heartbeat
//! period, it emits a heartbeat ([`reason::HEARTBEAT`]): the person's last forecast re-checked
//! against the current robot state, or — when the person's newest frame is older than the pose
//! watchdog — `STOP` + [`reason::POSE_STALE`]. With nobody tracked it emits `STOP` +
//! `POSE_STALE` for [`NO_PERSON`]: no pose input at all is a hazard, never silence.
//! No robot state (`robot = None`) always gives `STOP` + [`reason::ROBOT_STATE_STALE`].
//!
//! # A stream that resumes
//! A frame for a tracked person whose previous frame is older than the pose watchdog (the
//! heartbeats have been answering `STOP` + `POSE_STALE`) **resumes** the person's stream: a
//! change of tracker (the zenoh bridge's source change, docs/bridge.md), a tracker restart, an
//! identity swap all look like this, and in each the person's recent motion is unknown. From
//! that frame on, every answer for the person — frames and heartbeats — is `STOP`, speed scale
//! 0, with [`reason::RESUMED_COLD`], until a frame after the resumption gives a forecast that
//! is no longer warming up ([`reason::WARMING_UP`] clear): that answer and the later ones follow
//! the usual rules. A gap the predictor bridges by interpolation (up to `max_fill_s`) does not
//! restart its warm-up, so such a resumption clears on its first frame; a frame the predictor
//! drops (a repeated `seq`, a stamp that does not advance) hands out the forecast from before
//! the gap, which does not count as warm. A person's **first appearance** (a free slot taken, also after
//! `person_forget`) keeps the warm-up's usual answer, `SLOW` at `degraded_speed_scale` within
//! reach: a person enters a cell from outside its reach and is seen on the way in, while a
//! stream can resume anywhere, next to the robot; and every closed-loop scenario of
//! docs/cell.md starts with a first appearance, whose figures this rule leaves as they are.
//! The state is part of each copy of the stages (see "Rehearsal"): the rehearsed copy replays
//! the resumption with the frame and holds the same.
//!
//! # Rehearsal ([`Pipeline::rehearse`], `run.rehearse`)
//! A frame that comes after 16.7 ms of idling costs the stages about twice what the same frame
//! costs back to back (docs/latency.md): their code, the model's tables and above all the
//! person's own state (windows, bands, horizon buffers) have left the caches. Running the same
//! code on another copy of the state warms the first two only; warming the state itself needs
//! that state. With rehearsal on ([`PipelineBuilder::rehearsal`]) every slot keeps a **second
//! copy** of its stages, one event (frame or heartbeat evaluation) behind the live one: the run
//! loop calls [`Pipeline::rehearse`] shortly before the next frame is due, which replays the
//! missed events on the copy — the same inputs, the same order, so the copy ends in exactly the
//! state of the live one — and the frame is then answered by the copy just rehearsed, warm,
//! while the other becomes the one behind. The roles swap on every frame that finds the copy up
//! to date; a frame that does not (no rehearsal in time) is answered by the live copy as
//! without rehearsal, and the copy replays the older events after the answer is out
//! ([`Pipeline::catch_up`]).
//!
//! The replay is also a check: it recomputes each answer the live copy gave and compares the
//! decision (level, reasons, masks, distances, bit for bit). A difference can only come from a
//! fault (nondeterminism, corrupted memory) and is counted
//! ([`PipelineCounters::rehearsal_mismatches`]); that slot's copy is then no longer used until
//! the slot is reset. A copy is never more than [`REHEARSAL_QUEUE`] events behind: at that
//! depth (a burst of queued frames) the oldest is replayed when the next is recorded. Cost:
//! twice the stage state per slot and twice the compute, the second off the frame's path.
//!
//! # Cost and allocation
//! [`PipelineBuilder::build`] allocates every buffer (slots, forecasts, predictor and hazard
//! state). The slots are a `Vec` of exactly `max_people` (≤ [`MAX_PEOPLE`]) entries made once
//! there and never grown, not a `heapless::Vec<_, MAX_PEOPLE>`: that would hold `MAX_PEOPLE`
//! predictor + hazard states inline whatever `max_people` is configured to (4 by default). The
//! run loop's per-tick heartbeat table, whose bound is the constant, is a `heapless::Vec`. [`Pipeline::step`], [`Pipeline::heartbeats`] and [`Pipeline::fill_prediction`]
//! allocate nothing and cannot fail; cost = one predictor step + one hazard evaluation
//! (see the `predict` and `hazard` modules) + a scan over at most `max_people` slots.

use std::time::Duration;

use crate::clock::monotonic_ns;
use crate::config::Settings;
use crate::forecast::Forecast;
use crate::hazard::{HazardEngine, HazardSettings};
use crate::model::Model;
use crate::predict::{Predictor, PredictorSettings};
use crate::robot::RobotModel;
use crate::skeleton::NUM_JOINTS;
use crate::wire::{HazardFlags, Level, MAX_HORIZON, PoseFrame, Prediction, RobotState, reason};

/// Events a slot's second copy may be behind; recording one more first replays the oldest
/// (see "Rehearsal").
pub const REHEARSAL_QUEUE: usize = 4;

/// `HazardFlags::person` of a heartbeat sent while nobody is tracked.
pub const NO_PERSON: u32 = u32::MAX;

/// Most people one pipeline tracks at once (defined with the `max_people` check).
pub use crate::config::MAX_PEOPLE;

impl ForecastStage for crate::predict::Predictor {
    fn step(&mut self, frame: &PoseFrame, now_ns: u64) -> &Forecast {
        crate::predict::Predictor::step(self, frame, now_ns)
    }
    fn forecast(&self) -> &Forecast {
        crate::predict::Predictor::forecast(self)
    }
    fn reset(&mut self) {
        crate::predict::Predictor::reset(self)
    }
}

impl HazardStage for crate::hazard::HazardEngine {
    fn evaluate(&mut self, forecast: &Forecast, robot: Option<&RobotState>, now_ns: u64, out: &mut HazardFlags) {
        crate::hazard::HazardEngine::evaluate(self, forecast, robot, now_ns, out)
    }
    fn sphere_radius(&self, joint: usize, sigma_m: f64, reach_m: f64) -> f64 {
        self.settings().shapes.sphere_radius(joint, sigma_m, reach_m)
    }
    fn reset(&mut self) {
        crate::hazard::HazardEngine::reset(self)
    }
    fn counters(&self) -> crate::hazard::HazardCounters {
        crate::hazard::HazardEngine::counters(self)
    }
}

/// The sidecar's pipeline: the model's predictor and the robot's hazard engine per person.
pub type SidecarPipeline = Pipeline<Predictor, HazardEngine>;

/// Building the pipeline failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PipelineError {
    /// The predictor rejected the model or its settings.
    #[error("predictor: {0}")]
    Predictor(#[from] crate::predict::PredictorError),
    /// The hazard engine rejected its settings.
    #[error("hazard engine: {0}")]
    Hazard(#[from] crate::hazard::HazardSettingsError),
    /// The robot model could not be loaded.
    #[error("robot model: {0}")]
    Robot(#[from] crate::robot::RobotFileError),
}

/// Builds a [`SidecarPipeline`]: `PipelineBuilder::new(&model).settings(&settings).build()`.
#[derive(Debug, Clone)]
pub struct PipelineBuilder<'m> {
    model: &'m Model,
    pipeline: PipelineSettings,
    predictor: PredictorSettings,
    hazard: HazardSettings,
    robot: Option<RobotModel>,
    robot_path: Option<std::path::PathBuf>,
}

impl<'m> PipelineBuilder<'m> {
    /// Starts from the defaults for `model`.
    pub fn new(model: &'m Model) -> Self {
        Self {
            model,
            pipeline: PipelineSettings::default(),
            predictor: PredictorSettings::default(),
            hazard: HazardSettings::default(),
            robot: None,
            robot_path: None,
        }
    }

    /// Takes people, watchdogs, budget, hazard settings and the robot file from `settings`.
    pub fn settings(mut self, settings: &Settings) -> Self {
        self.pipeline = PipelineSettings::from(settings);
        self.hazard = settings.hazard.clone();
        self.predictor.method = settings.predictor_method;
        self.robot_path = Some(settings.robot_path.clone());
        self
    }

    /// Overrides the pipeline's share of the settings.
    pub fn pipeline_settings(mut self, s: PipelineSettings) -> Self {
        self.pipeline = s;
        self
    }

    /// Predictor settings (default: [`PredictorSettings::default`]).
    pub fn predictor_settings(mut self, s: PredictorSettings) -> Self {
        self.predictor = s;
        self
    }

    /// Hazard settings (default: [`HazardSettings::default`]).
    pub fn hazard_settings(mut self, s: HazardSettings) -> Self {
        self.hazard = s;
        self
    }

    /// Rehearsal on or off (see the module doc; off by default, `forewarn run` takes it from
    /// `run.rehearse`).
    pub fn rehearsal(mut self, on: bool) -> Self {
        self.pipeline.rehearsal = on;
        self
    }

    /// The robot model (else it is loaded from the settings' robot file, else the bundled
    /// UR5e file).
    pub fn robot(mut self, robot: RobotModel) -> Self {
        self.robot = Some(robot);
        self
    }

    /// Builds one predictor and one hazard engine per person slot. Allocates everything the
    /// per-frame path uses.
    ///
    /// # Errors
    /// [`PipelineError`] naming the stage that refused.
    pub fn build(self) -> Result<SidecarPipeline, PipelineError> {
        let robot = match self.robot {
            Some(r) => r,
            None => {
                let path = self.robot_path.unwrap_or_else(|| crate::robot::DEFAULT_ROBOT_FILE.into());
                RobotModel::load(&path)?
            }
        };
        // one predictor and engine built, the others cloned from them: the model's read-only
        // tables (coefficients, references, the ensemble's cycles) are shared, not copied
        let predictor = Predictor::new(self.model, &self.predictor)?;
        let hazard = HazardEngine::new(robot, self.hazard)?;
        let n = self.pipeline.max_people.clamp(1, MAX_PEOPLE);
        let copies = if self.pipeline.rehearsal { 2 } else { 1 };
        let stages = (0..n * copies).map(|_| (predictor.clone(), hazard.clone())).collect();
        Ok(Pipeline::from_pairs(self.pipeline, stages))
    }
}

/// The prediction stage as the pipeline uses it (implemented by [`crate::predict::Predictor`]).
pub trait ForecastStage {
    /// Consumes one frame and returns the updated forecast. Never fails, never allocates.
    fn step(&mut self, frame: &PoseFrame, now_ns: u64) -> &Forecast;
    /// The newest forecast.
    fn forecast(&self) -> &Forecast;
    /// Forgets all history (a new person takes the slot).
    fn reset(&mut self);
}

/// The hazard stage as the pipeline uses it (implemented by [`crate::hazard::HazardEngine`]).
pub trait HazardStage {
    /// Fills `out` (level, reasons, joints, limbs, links, separation, S_p, time to contact,
    /// speed scale) from a forecast and the robot state. Never fails, never allocates.
    fn evaluate(&mut self, forecast: &Forecast, robot: Option<&RobotState>, now_ns: u64, out: &mut HazardFlags);
    /// Sphere radius of joint `joint` with 1-σ spread `sigma_m` and reach bound `reach_m`, m (for the `Prediction`
    /// payload).
    fn sphere_radius(&self, joint: usize, sigma_m: f64, reach_m: f64) -> f64;
    /// Forgets hysteresis state (a new person takes the slot).
    fn reset(&mut self);
    /// The stage's counters so far (a stage without them: zeros).
    fn counters(&self) -> crate::hazard::HazardCounters {
        crate::hazard::HazardCounters::default()
    }
}

/// The pipeline's share of [`Settings`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipelineSettings {
    /// Number of person slots (≥ 1).
    pub max_people: usize,
    /// A person's newest frame older than this → `STOP` + `POSE_STALE` on the heartbeat.
    pub pose_watchdog: Duration,
    /// Longest gap between two answers for one person.
    pub heartbeat_period: Duration,
    /// A person silent this long is forgotten.
    pub person_forget: Duration,
    /// Compute time above this sets `INTERNAL_OVERRUN`.
    pub frame_budget: Duration,
    /// A second, rehearsed copy of each slot's stages (see the module doc).
    pub rehearsal: bool,
    /// The tracker's camera → cell transform, applied to every frame as it comes in (`None`:
    /// frames are in the cell frame).
    pub extrinsics: Option<crate::config::Extrinsics>,
}

impl From<&Settings> for PipelineSettings {
    fn from(s: &Settings) -> Self {
        Self {
            max_people: s.max_people,
            pose_watchdog: s.watchdog.pose,
            heartbeat_period: s.watchdog.heartbeat_period,
            person_forget: s.watchdog.person_forget,
            frame_budget: s.frame_budget,
            rehearsal: false,
            extrinsics: s.extrinsics,
        }
    }
}

impl Default for PipelineSettings {
    fn default() -> Self {
        Self {
            max_people: 4,
            pose_watchdog: Duration::from_millis(200),
            heartbeat_period: Duration::from_millis(50),
            person_forget: Duration::from_secs(10),
            frame_budget: Duration::from_millis(1),
            rehearsal: false,
            extrinsics: None,
        }
    }
}

/// Counters of the pipeline (read on the slow log tick).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PipelineCounters {
    /// Frames stepped (answered), including capacity refusals.
    pub frames: u64,
    /// Answers per level (index = `Level as usize`), frames only.
    pub per_level: [u64; 3],
    /// Frames refused for lack of a free slot.
    pub capacity_refusals: u64,
    /// Frames answered without (fresh) robot state.
    pub robot_missing: u64,
    /// Frames over the compute budget.
    pub overruns: u64,
    /// Heartbeats emitted.
    pub heartbeats: u64,
    /// Heartbeats that were pose-stale STOPs.
    pub stale_heartbeats: u64,
    /// People forgotten after `person_forget`.
    pub people_forgotten: u64,
    /// Frames that resumed a person's stream after a pose-stale gap (see "A stream that
    /// resumes"; the answers then carry [`reason::RESUMED_COLD`] until the forecast is warm).
    pub resumptions: u64,
    /// Events replayed on the second copies ([`Pipeline::rehearse`]).
    pub rehearsed: u64,
    /// Frames answered by a just-rehearsed copy.
    pub rehearsed_answers: u64,
    /// Replayed answers that differed from the live one's (a fault; that copy is given up).
    pub rehearsal_mismatches: u64,
    /// Replays made when an event was recorded, because the copy was [`REHEARSAL_QUEUE`]
    /// events behind (after the frame's compute time, before its answer is published).
    pub rehearsal_forced: u64,
    /// Largest compute time of a frame, ns.
    pub max_compute_ns: u64,
}

struct Slot<F, H> {
    active: bool,
    person: u32,
    /// Local receive time of the newest frame.
    last_frame_ns: u64,
    /// When the last answer (frame or heartbeat) for this person went out.
    last_out_ns: u64,
    last_pose_seq: u64,
    last_pose_stamp_ns: u64,
    /// The live stages (boxed: the roles swap by pointer).
    stages: Box<Stages<F, H>>,
    /// The rehearsed copy, if rehearsal is on.
    copy: Option<Box<Rehearsed<F, H>>>,
    flags: HazardFlags,
}

struct Stages<F, H> {
    predictor: F,
    hazard: H,
    /// The person's stream resumed after a pose-stale gap and no warm forecast has come from
    /// a frame since: `Some(the pose stamp of the forecast held when it resumed)` (see
    /// "A stream that resumes"). Part of the stages' state, so that the rehearsed copy, which
    /// replays the same events, holds the same.
    cold: Option<u64>,
}

impl<F: ForecastStage, H: HazardStage> Stages<F, H> {
    fn new(predictor: F, hazard: H) -> Self {
        Self { predictor, hazard, cold: None }
    }

    /// Forgets everything (a new person takes the slot).
    fn reset(&mut self) {
        self.predictor.reset();
        self.hazard.reset();
        self.cold = None;
    }

    /// One answer of these stages into `out`: the frame's step (`None`: a heartbeat's
    /// evaluation of the last forecast, marked [`reason::HEARTBEAT`]), the hazard evaluation
    /// and [`finish`] with the answer's identity (person, pose seq, pose stamp). `resumed`:
    /// the frame resumes the person's stream after a pose-stale gap. The live answers and the
    /// rehearsal's replays both come from here, so that a replay recomputes exactly what was
    /// answered.
    fn answer(
        &mut self,
        frame: Option<&PoseFrame>,
        resumed: bool,
        robot: Option<&RobotState>,
        now_ns: u64,
        (person, pose_seq, pose_stamp_ns): (u32, u64, u64),
        out: &mut HazardFlags,
    ) {
        if resumed {
            self.cold = Some(self.predictor.forecast().pose_stamp_ns);
        }
        let forecast = match frame {
            Some(f) => self.predictor.step(f, now_ns),
            None => self.predictor.forecast(),
        };
        *out = HazardFlags::default();
        self.hazard.evaluate(forecast, robot, now_ns, out);
        out.reasons |= resumed_cold(&mut self.cold, forecast);
        finish(out, person, pose_seq, pose_stamp_ns, forecast, robot);
        if frame.is_none() {
            out.reasons |= reason::HEARTBEAT;
        }
    }
}

/// The rule for a stream that resumed (module doc, "A stream that resumes"): while `cold`,
/// [`reason::RESUMED_COLD`] (a STOP, [`finish`]) until a forecast from a frame after the
/// resumption — not the one held when it resumed, which a dropped frame hands out again — is
/// no longer warming up; that forecast clears `cold` and gets no bit.
fn resumed_cold(cold: &mut Option<u64>, forecast: &Forecast) -> u32 {
    match *cold {
        Some(held) if forecast.reasons & reason::WARMING_UP == 0 && forecast.pose_stamp_ns != held => {
            *cold = None;
            0
        }
        Some(_) => reason::RESUMED_COLD,
        None => 0,
    }
}

/// A slot's second copy of its stages and the events it has not replayed yet.
struct Rehearsed<F, H> {
    stages: Box<Stages<F, H>>,
    behind: heapless::Deque<Event, REHEARSAL_QUEUE>,
    /// False once given up (a replay that answered differently) until the slot is reset.
    usable: bool,
    scratch: HazardFlags,
}

/// What the live stages did: a frame step, or a heartbeat's evaluation of the last forecast,
/// with the decision they answered.
struct Event {
    frame: Option<PoseFrame>,
    /// The frame resumed the person's stream after a pose-stale gap.
    resumed: bool,
    robot: Option<RobotState>,
    now_ns: u64,
    answer: HazardFlags,
}

impl<F: ForecastStage, H: HazardStage> Rehearsed<F, H> {
    /// Notes an event of the live stages. A copy [`REHEARSAL_QUEUE`] events behind (a burst
    /// of queued frames, or no rehearsal for a while) first replays its oldest one, here.
    fn record(&mut self, counters: &mut PipelineCounters, event: Event) {
        if !self.usable {
            return;
        }
        if self.behind.is_full() {
            counters.rehearsal_forced += 1;
            self.replay_one(counters);
        }
        if self.behind.push_back(event).is_err() {
            // unreachable: there is room now (or the replay gave the copy up and cleared it)
            self.usable = false;
            self.behind.clear();
        }
    }

    /// Replays the oldest event; false when there is none (or the copy is given up).
    fn replay_one(&mut self, counters: &mut PipelineCounters) -> bool {
        if !self.usable {
            return false;
        }
        let Some(ev) = self.behind.pop_front() else { return false };
        let id = (ev.answer.person, ev.answer.pose_seq, ev.answer.pose_stamp_ns);
        self.stages.answer(ev.frame.as_ref(), ev.resumed, ev.robot.as_ref(), ev.now_ns, id, &mut self.scratch);
        counters.rehearsed += 1;
        if !same_decision(&self.scratch, &ev.answer) {
            counters.rehearsal_mismatches += 1;
            self.usable = false;
            self.behind.clear();
        }
        true
    }
}

/// Whether two answers carry the same decision, bit for bit (the floats by their bits, so that
/// two NaNs compare equal and 0.0 and −0.0 do not); the compute time and the overrun bit are
/// not part of it.
fn same_decision(a: &HazardFlags, b: &HazardFlags) -> bool {
    let r = |f: &HazardFlags| f.reasons & !reason::INTERNAL_OVERRUN;
    let ints =
        |f: &HazardFlags| [f.pose_seq, f.pose_stamp_ns, f.robot_seq, u64::from(f.person), u64::from(f.level), u64::from(r(f))];
    let masks = |f: &HazardFlags| [f.joints, f.limbs, f.links, f.phase_index, f.model_index];
    let floats = |f: &HazardFlags| {
        [f.min_separation_m, f.protective_distance_m, f.time_to_contact_s, f.speed_scale, f.match_cost, f.phase].map(f32::to_bits)
    };
    ints(a) == ints(b) && masks(a) == masks(b) && floats(a) == floats(b)
}

/// Predict + hazard for up to `max_people` people. Build with [`PipelineBuilder`] (the real
/// stages) or [`Pipeline::from_stages`].
pub struct Pipeline<F, H> {
    settings: PipelineSettings,
    slots: Vec<Slot<F, H>>,
    /// Answer for a frame that found no free slot.
    refusal: HazardFlags,
    /// Heartbeat while nobody is tracked.
    nobody: HazardFlags,
    last_nobody_ns: u64,
    /// Slot of the newest answer (for [`Pipeline::last_forecast`]); `usize::MAX` = refusal.
    last_slot: usize,
    counters: PipelineCounters,
}

impl<F, H> std::fmt::Debug for Pipeline<F, H> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Pipeline").field("settings", &self.settings).field("counters", &self.counters).finish()
    }
}

fn dur_ns(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

impl<F: ForecastStage, H: HazardStage> Pipeline<F, H> {
    /// A pipeline whose slots get their stages from `make` (called `max_people` times, at
    /// most [`MAX_PEOPLE`]). Allocates; call once at start-up.
    pub fn from_stages(settings: PipelineSettings, mut make: impl FnMut() -> (F, H)) -> Self {
        let n = settings.max_people.clamp(1, MAX_PEOPLE) * if settings.rehearsal { 2 } else { 1 };
        Self::from_pairs(settings, (0..n).map(|_| make()).collect())
    }

    /// A pipeline with one slot per stage pair — with `settings.rehearsal`, per two pairs, the
    /// second the slot's rehearsed copy — (`max_people` = the number of slots, at least one
    /// expected; with none, every frame is a capacity refusal; slots beyond [`MAX_PEOPLE`] are
    /// dropped). The pairs of a slot must start in the same state.
    pub fn from_pairs(settings: PipelineSettings, pairs: Vec<(F, H)>) -> Self {
        let per = if settings.rehearsal { 2 } else { 1 };
        let n = (pairs.len() / per).min(MAX_PEOPLE);
        let mut slots = Vec::with_capacity(n);
        let mut pairs = pairs.into_iter();
        for _ in 0..n {
            let Some((predictor, hazard)) = pairs.next() else { break };
            let copy = if settings.rehearsal {
                pairs.next().map(|(predictor, hazard)| {
                    Box::new(Rehearsed {
                        stages: Box::new(Stages::new(predictor, hazard)),
                        behind: heapless::Deque::new(),
                        usable: true,
                        scratch: HazardFlags::default(),
                    })
                })
            } else {
                None
            };
            slots.push(Slot {
                active: false,
                person: 0,
                last_frame_ns: 0,
                last_out_ns: 0,
                last_pose_seq: 0,
                last_pose_stamp_ns: 0,
                stages: Box::new(Stages::new(predictor, hazard)),
                copy,
                flags: HazardFlags::default(),
            });
        }
        Self {
            settings: PipelineSettings { max_people: n, ..settings },
            slots,
            refusal: HazardFlags::default(),
            nobody: HazardFlags::default(),
            last_nobody_ns: 0,
            last_slot: usize::MAX,
            counters: PipelineCounters::default(),
        }
    }

    /// The settings in force.
    pub fn settings(&self) -> &PipelineSettings {
        &self.settings
    }

    /// Counters so far.
    pub fn counters(&self) -> &PipelineCounters {
        &self.counters
    }

    /// The hazard stages' counters summed over the person slots (the answering copies: a
    /// rehearsal copy repeats the same evaluations and is not counted).
    pub fn hazard_counters(&self) -> crate::hazard::HazardCounters {
        let mut t = crate::hazard::HazardCounters::default();
        for c in self.slots.iter().map(|s| s.stages.hazard.counters()) {
            t.evaluations += c.evaluations;
            t.stops += c.stops;
            t.slows += c.slows;
            t.robot_invalid += c.robot_invalid;
            t.robot_stale += c.robot_stale;
            t.geometry_failures += c.geometry_failures;
            t.exact_queries += c.exact_queries;
            t.predicted += c.predicted;
            t.surprises += c.surprises;
        }
        t
    }

    /// Number of people tracked now.
    pub fn people(&self) -> usize {
        self.slots.iter().filter(|s| s.active).count()
    }

    /// The slot of `person` and whether it was taken just now (a first appearance).
    fn slot_for(&mut self, person: u32) -> Option<(usize, bool)> {
        if let Some(i) = self.slots.iter().position(|s| s.active && s.person == person) {
            return Some((i, false));
        }
        let i = self.slots.iter().position(|s| !s.active)?;
        let s = self.slots.get_mut(i)?;
        s.stages.reset();
        if let Some(c) = s.copy.as_deref_mut() {
            c.stages.reset();
            c.behind.clear();
            c.usable = true;
        }
        s.active = true;
        s.person = person;
        s.flags = HazardFlags::default();
        Some((i, true))
    }

    /// Runs one frame through its person's predictor and hazard engine and returns the
    /// answer. `robot` is the newest robot state if it is fresh, else `None` (→ `STOP` +
    /// `ROBOT_STATE_STALE`). `now_ns` is the receive time (CLOCK_MONOTONIC).
    ///
    /// The returned flags have `seq = 0` and `publish_ns = 0`; the publisher sets both.
    ///
    /// # Allocation
    /// None.
    pub fn step(&mut self, frame: &PoseFrame, robot: Option<&RobotState>, now_ns: u64) -> &HazardFlags {
        let t0 = monotonic_ns();
        let in_cell;
        let frame = match &self.settings.extrinsics {
            Some(x) => {
                in_cell = to_cell(x, frame);
                &in_cell
            }
            None => frame,
        };
        self.counters.frames += 1;
        let budget_ns = dur_ns(self.settings.frame_budget);
        let Some((i, first)) = self.slot_for(frame.person) else {
            self.counters.capacity_refusals += 1;
            self.counters.per_level[Level::Stop as usize] += 1;
            let r = &mut self.refusal;
            *r = HazardFlags::default();
            identify(r, frame.person, frame.seq, frame.stamp_ns, robot);
            r.level = Level::Stop as u32;
            r.reasons = reason::PERSON_CAPACITY;
            r.speed_scale = 0.0;
            r.compute_ns = monotonic_ns().saturating_sub(t0);
            self.last_slot = usize::MAX;
            return &self.refusal;
        };
        self.last_slot = i;
        let counters = &mut self.counters;
        let Some(slot) = self.slots.get_mut(i) else {
            // Unreachable: `slot_for` returned a valid index.
            return &self.refusal;
        };
        // a frame after a pose-stale gap (the heartbeats' STOP + POSE_STALE) resumes the stream
        let resumed = !first && now_ns.saturating_sub(slot.last_frame_ns) > dur_ns(self.settings.pose_watchdog);
        counters.resumptions += u64::from(resumed);
        slot.last_frame_ns = now_ns;
        slot.last_out_ns = now_ns;
        slot.last_pose_seq = frame.seq;
        slot.last_pose_stamp_ns = frame.stamp_ns;
        // a copy that has replayed everything is in the live stages' state, and warm: it answers
        if let Some(c) = slot.copy.as_deref_mut()
            && c.usable
            && c.behind.is_empty()
        {
            std::mem::swap(&mut slot.stages, &mut c.stages);
            counters.rehearsed_answers += 1;
        }
        let out = &mut slot.flags;
        slot.stages.answer(Some(frame), resumed, robot, now_ns, (frame.person, frame.seq, frame.stamp_ns), out);
        if robot.is_none() {
            counters.robot_missing += 1;
        }
        let compute = monotonic_ns().saturating_sub(t0);
        if compute > budget_ns {
            out.reasons |= reason::INTERNAL_OVERRUN;
            counters.overruns += 1;
        }
        out.compute_ns = compute;
        counters.max_compute_ns = counters.max_compute_ns.max(compute);
        let lvl = Level::from_u32(out.level) as usize;
        if let Some(c) = counters.per_level.get_mut(lvl) {
            *c += 1;
        }
        // the other copy is now this frame behind
        if let Some(c) = slot.copy.as_deref_mut() {
            c.record(counters, Event { frame: Some(*frame), resumed, robot: robot.copied(), now_ns, answer: slot.flags });
        }
        &slot.flags
    }

    /// Replays, on each slot's second copy (rehearsal on, see the module doc), the events it
    /// has not replayed yet, oldest first, starting none after `until_ns` (CLOCK_MONOTONIC):
    /// the run loop calls it when it wakes before a due frame, with `until_ns` early enough
    /// for the frame not to wait. Returns the events replayed (0 with rehearsal off).
    ///
    /// # Allocation
    /// None.
    pub fn rehearse(&mut self, until_ns: u64) -> usize {
        self.replay(0, || monotonic_ns() < until_ns)
    }

    /// Replays on each second copy all but its newest missed event, so that the next
    /// [`Pipeline::rehearse`] has one replay to do: the run loop calls it after answering a
    /// burst of frames and after the heartbeats, off the frames' path (a frame that found its
    /// copy behind, because the rehearsal did not run in time, leaves it two behind; heartbeats
    /// while frames pause add one each). Returns the events replayed.
    ///
    /// # Allocation
    /// None.
    pub fn catch_up(&mut self) -> usize {
        self.replay(1, || true)
    }

    /// Replays, on the active slots' second copies, events until `keep` are left behind or
    /// `more` says stop (asked before each replay). Returns the events replayed.
    fn replay(&mut self, keep: usize, mut more: impl FnMut() -> bool) -> usize {
        let mut n = 0;
        for slot in self.slots.iter_mut().filter(|s| s.active) {
            let Some(c) = slot.copy.as_deref_mut() else { continue };
            while c.behind.len() > keep && more() && c.replay_one(&mut self.counters) {
                n += 1;
            }
        }
        n
    }

    /// The forecast behind the newest [`Pipeline::step`] answer (`None` after a capacity
    /// refusal).
    pub fn last_forecast(&self) -> Option<&Forecast> {
        self.slots.get(self.last_slot).map(|s| s.stages.predictor.forecast())
    }

    /// Emits the heartbeats that are due at `now_ns` (see the module doc), each through
    /// `emit`, and forgets people silent for longer than `person_forget`.
    ///
    /// # Allocation
    /// None.
    pub fn heartbeats(&mut self, robot: Option<&RobotState>, now_ns: u64, mut emit: impl FnMut(&HazardFlags)) {
        let period = dur_ns(self.settings.heartbeat_period);
        let watchdog = dur_ns(self.settings.pose_watchdog);
        let forget = dur_ns(self.settings.person_forget);
        let counters = &mut self.counters;
        let mut any = false;
        for slot in self.slots.iter_mut().filter(|s| s.active) {
            let silent = now_ns.saturating_sub(slot.last_frame_ns);
            let due = now_ns.saturating_sub(slot.last_out_ns) >= period;
            if silent > forget {
                slot.active = false;
                counters.people_forgotten += 1;
                continue;
            }
            any = true;
            if !due {
                continue;
            }
            let out = &mut slot.flags;
            if silent > watchdog {
                *out = HazardFlags::default();
                out.level = Level::Stop as u32;
                out.reasons = reason::POSE_STALE | reason::HEARTBEAT;
                identify(out, slot.person, slot.last_pose_seq, slot.last_pose_stamp_ns, robot);
                if robot.is_none() {
                    out.reasons |= reason::ROBOT_STATE_STALE;
                }
                counters.stale_heartbeats += 1;
            } else {
                let t0 = monotonic_ns();
                slot.stages.answer(None, false, robot, now_ns, (slot.person, slot.last_pose_seq, slot.last_pose_stamp_ns), out);
                out.compute_ns = monotonic_ns().saturating_sub(t0);
                if let Some(c) = slot.copy.as_deref_mut() {
                    c.record(counters, Event { frame: None, resumed: false, robot: robot.copied(), now_ns, answer: *out });
                }
            }
            slot.last_out_ns = now_ns;
            counters.heartbeats += 1;
            emit(out);
        }
        if !any && now_ns.saturating_sub(self.last_nobody_ns) >= period {
            let out = &mut self.nobody;
            *out = HazardFlags::default();
            out.level = Level::Stop as u32;
            out.reasons = reason::POSE_STALE | reason::HEARTBEAT;
            identify(out, NO_PERSON, 0, 0, robot);
            if robot.is_none() {
                out.reasons |= reason::ROBOT_STATE_STALE;
            }
            self.last_nobody_ns = now_ns;
            counters.heartbeats += 1;
            counters.stale_heartbeats += 1;
            emit(out);
        }
    }

    /// Writes the `Prediction` payload for `flags` (an answer from this pipeline) into `out`:
    /// the person's forecast positions and sphere radii (at most [`MAX_HORIZON`] steps).
    /// Leaves `n_steps = 0` when the person is not tracked.
    ///
    /// # Allocation
    /// None.
    pub fn fill_prediction(&self, flags: &HazardFlags, out: &mut Prediction) {
        out.seq = flags.seq;
        out.pose_seq = flags.pose_seq;
        out.pose_stamp_ns = flags.pose_stamp_ns;
        out.person = flags.person;
        out.level = flags.level;
        out._pad = 0;
        let Some(slot) = self.slots.iter().find(|s| s.active && s.person == flags.person) else {
            out.n_steps = 0;
            out.step_dt_ns = 0;
            return;
        };
        let f = slot.stages.predictor.forecast();
        let h = &slot.stages.hazard;
        let n = f.steps.min(MAX_HORIZON).min(f.positions.len()).min(f.sigma.len()).min(f.reach.len());
        out.n_steps = n as u32;
        out.step_dt_ns = if f.dt_s.is_finite() && f.dt_s > 0.0 { (f.dt_s * 1e9) as u64 } else { 0 };
        for j in 0..NUM_JOINTS {
            out.current[j] = [f.current[j][0] as f32, f.current[j][1] as f32, f.current[j][2] as f32];
            out.current_radius[j] = h.sphere_radius(j, f.current_sigma[j], f.current_reach[j]) as f32;
        }
        let src = f.positions.iter().zip(f.sigma.iter()).zip(f.reach.iter());
        for ((dst, dst_r), ((pos, sig), rc)) in out.positions.iter_mut().zip(out.radii.iter_mut()).zip(src).take(n) {
            for j in 0..NUM_JOINTS {
                dst[j] = [pos[j][0] as f32, pos[j][1] as f32, pos[j][2] as f32];
                dst_r[j] = h.sphere_radius(j, sig[j], rc[j]) as f32;
            }
        }
    }
}

/// Which answer this is: person, pose frame and robot state answered. The pipeline is the only
/// writer of these fields (the hazard stage writes the decision only), and writes them once
/// per answer, here.
/// The frame with every joint moved from the tracker's camera frame into the cell frame (the
/// ingest: before validation, prediction and the rehearsal's record). A copy on the stack.
fn to_cell(x: &crate::config::Extrinsics, frame: &PoseFrame) -> PoseFrame {
    let mut f = *frame;
    for j in f.joints.iter_mut() {
        *j = x.apply(*j);
    }
    f
}

fn identify(out: &mut HazardFlags, person: u32, pose_seq: u64, pose_stamp_ns: u64, robot: Option<&RobotState>) {
    out.person = person;
    out.pose_seq = pose_seq;
    out.pose_stamp_ns = pose_stamp_ns;
    out.robot_seq = robot.map_or(0, |r| r.seq);
}

/// Common post-processing of an evaluated answer: identity fields ([`identify`]), the
/// forecast's phase match, and the fail-safe rules the pipeline guarantees whatever the hazard
/// stage did.
fn finish(
    out: &mut HazardFlags,
    person: u32,
    pose_seq: u64,
    pose_stamp_ns: u64,
    forecast: &Forecast,
    robot: Option<&RobotState>,
) {
    identify(out, person, pose_seq, pose_stamp_ns, robot);
    out.reasons |= forecast.reasons;
    out.phase_index = u32::try_from(forecast.phase_index).unwrap_or(u32::MAX);
    out.model_index = u32::try_from(forecast.model_index).unwrap_or(u32::MAX);
    out.phase = forecast.phase as f32;
    out.match_cost = forecast.match_cost as f32;
    if robot.is_none() {
        out.reasons |= reason::ROBOT_STATE_STALE;
    }
    let must_stop = reason::ROBOT_STATE_STALE | reason::POSE_STALE | reason::RESUMED_COLD;
    if out.reasons & must_stop != 0 || out.level > Level::Stop as u32 {
        out.level = Level::Stop as u32;
    }
    if out.level == Level::Stop as u32 {
        out.speed_scale = 0.0;
    }
    out._reserved = [0; 2];
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::ALL_JOINTS_VALID;

    /// A stand-in predictor: holds the newest pose, 2 steps, σ = 0.05 m.
    struct HoldStage {
        f: Forecast,
        resets: u32,
    }
    impl ForecastStage for HoldStage {
        fn step(&mut self, frame: &PoseFrame, _now: u64) -> &Forecast {
            self.f.person = frame.person;
            self.f.pose_seq = frame.seq;
            self.f.pose_stamp_ns = frame.stamp_ns;
            self.f.steps = 2;
            self.f.dt_s = 0.5;
            for j in 0..NUM_JOINTS {
                let p = [frame.joints[j][0] as f64, frame.joints[j][1] as f64, frame.joints[j][2] as f64];
                self.f.current[j] = p;
                self.f.positions[0][j] = p;
                self.f.positions[1][j] = p;
                self.f.sigma[0][j] = 0.05;
                self.f.sigma[1][j] = 0.05;
            }
            &self.f
        }
        fn forecast(&self) -> &Forecast {
            &self.f
        }
        fn reset(&mut self) {
            self.resets += 1;
            self.f.steps = 0;
        }
    }

    /// A stand-in hazard stage: separation = distance of the right hand from the origin;
    /// STOP below 0.5 m, SLOW below 1 m.
    struct DistStage;
    impl HazardStage for DistStage {
        fn evaluate(&mut self, f: &Forecast, _robot: Option<&RobotState>, _now: u64, out: &mut HazardFlags) {
            let h = f.current[9];
            let d = (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt();
            out.min_separation_m = d as f32;
            out.protective_distance_m = 0.5;
            out.level = if d < 0.5 {
                2
            } else if d < 1.0 {
                1
            } else {
                0
            };
            out.speed_scale = if d < 1.0 { 0.5 } else { 1.0 };
        }
        fn sphere_radius(&self, _joint: usize, sigma_m: f64, reach_m: f64) -> f64 {
            3.0 * sigma_m + reach_m + 0.1
        }
        fn reset(&mut self) {}
    }

    fn pipeline(max_people: usize) -> Pipeline<HoldStage, DistStage> {
        let s = PipelineSettings { max_people, ..PipelineSettings::default() };
        Pipeline::from_stages(s, || (HoldStage { f: Forecast::with_capacity(4), resets: 0 }, DistStage))
    }

    fn frame(person: u32, seq: u64, hand_x: f32) -> PoseFrame {
        let mut f = PoseFrame { seq, stamp_ns: seq * 16_666_667, person, valid: ALL_JOINTS_VALID, ..Default::default() };
        f.joints[9] = [hand_x, 0.0, 0.0];
        f
    }

    const MS: u64 = 1_000_000;

    #[test]
    fn each_person_keeps_its_own_state_and_answer() {
        let mut p = pipeline(2);
        let robot = RobotState { seq: 5, ..Default::default() };
        let a = *p.step(&frame(7, 1, 2.0), Some(&robot), 10 * MS);
        let b = *p.step(&frame(9, 1, 0.7), Some(&robot), 11 * MS);
        assert_eq!((a.person, a.pose_seq, a.level, a.robot_seq), (7, 1, Level::Clear as u32, 5));
        assert_eq!((b.person, b.pose_seq, b.level), (9, 1, Level::Slow as u32));
        assert_eq!(p.people(), 2);
        let a2 = *p.step(&frame(7, 2, 0.2), Some(&robot), 12 * MS);
        assert_eq!((a2.person, a2.pose_seq, a2.level), (7, 2, Level::Stop as u32));
        assert_eq!(a2.speed_scale, 0.0);
        assert_eq!(p.last_forecast().map(|f| f.person), Some(7));
        assert_eq!(p.counters().per_level, [1, 1, 1]);
    }

    #[test]
    fn frames_come_in_through_the_tracker_extrinsics() {
        // camera → cell: 90° about z, then 3 m along x: a hand at camera (0.2, 0, 0) is at
        // cell (3, 0.2, 0), beyond the stand-in's STOP and SLOW distances
        let x = crate::config::Extrinsics { r: [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], t: [3.0, 0.0, 0.0] };
        let s = PipelineSettings { max_people: 1, extrinsics: Some(x), ..PipelineSettings::default() };
        let mut p = Pipeline::from_stages(s, || (HoldStage { f: Forecast::with_capacity(4), resets: 0 }, DistStage));
        let a = *p.step(&frame(1, 1, 0.2), Some(&RobotState::default()), 10 * MS);
        assert_eq!(a.level, Level::Clear as u32);
        let hand = p.last_forecast().expect("forecast").current[9];
        assert!((hand[0] - 3.0).abs() < 1e-6 && (hand[1] - 0.2).abs() < 1e-6 && hand[2].abs() < 1e-6, "{hand:?}");
        // without them the same frame is a STOP
        assert_eq!(pipeline(1).step(&frame(1, 1, 0.2), Some(&RobotState::default()), 10 * MS).level, Level::Stop as u32);
    }

    #[test]
    fn a_person_beyond_capacity_gets_stop_with_person_capacity() {
        let mut p = pipeline(1);
        let robot = RobotState::default();
        p.step(&frame(1, 1, 2.0), Some(&robot), MS);
        let f = *p.step(&frame(2, 1, 2.0), Some(&robot), 2 * MS);
        assert_eq!(f.person, 2);
        assert_eq!(f.pose_seq, 1);
        assert_eq!(f.level(), Level::Stop);
        assert_ne!(f.reasons & reason::PERSON_CAPACITY, 0);
        assert!(p.last_forecast().is_none());
        assert_eq!(p.counters().capacity_refusals, 1);
    }

    #[test]
    fn missing_robot_state_forces_stop() {
        let mut p = pipeline(1);
        let f = *p.step(&frame(1, 1, 5.0), None, MS);
        assert_eq!(f.level(), Level::Stop);
        assert_ne!(f.reasons & reason::ROBOT_STATE_STALE, 0);
        assert_eq!(f.robot_seq, 0);
    }

    #[test]
    fn heartbeats_fill_gaps_then_turn_to_pose_stale_stop_then_forget() {
        let mut p = pipeline(2);
        let robot = RobotState { seq: 3, ..Default::default() };
        // Nobody tracked yet: a stale STOP for NO_PERSON.
        let mut got = Vec::new();
        p.heartbeats(Some(&robot), 100 * MS, |f| got.push(*f));
        assert_eq!(got.len(), 1);
        assert_eq!((got[0].person, got[0].level()), (NO_PERSON, Level::Stop));
        assert_eq!(got[0].reasons & (reason::POSE_STALE | reason::HEARTBEAT), reason::POSE_STALE | reason::HEARTBEAT);

        p.step(&frame(4, 1, 2.0), Some(&robot), 1000 * MS);
        got.clear();
        p.heartbeats(Some(&robot), 1020 * MS, |f| got.push(*f));
        assert!(got.is_empty(), "answered 20 ms ago, period 50 ms");
        p.heartbeats(Some(&robot), 1060 * MS, |f| got.push(*f));
        assert_eq!(got.len(), 1);
        assert_eq!((got[0].person, got[0].pose_seq, got[0].level()), (4, 1, Level::Clear));
        assert_ne!(got[0].reasons & reason::HEARTBEAT, 0);
        assert_eq!(got[0].reasons & reason::POSE_STALE, 0);

        got.clear();
        p.heartbeats(Some(&robot), 1250 * MS, |f| got.push(*f));
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].level(), Level::Stop);
        assert_ne!(got[0].reasons & reason::POSE_STALE, 0);

        // After person_forget (10 s) the slot is freed and the NO_PERSON heartbeat resumes.
        got.clear();
        p.heartbeats(Some(&robot), 12_000 * MS, |f| got.push(*f));
        assert_eq!(p.people(), 0);
        assert_eq!(got.len(), 1);
        assert_eq!(got[0].person, NO_PERSON);
        assert_eq!(p.counters().people_forgotten, 1);
    }

    #[test]
    fn max_people_bounds_the_config_and_the_slots() {
        use crate::config::RawConfig;
        let ok = RawConfig { max_people: MAX_PEOPLE as u64, ..RawConfig::default() }.validate().expect("MAX_PEOPLE is valid");
        assert_eq!(ok.max_people, MAX_PEOPLE);
        let e = RawConfig { max_people: MAX_PEOPLE as u64 + 1, ..RawConfig::default() }.validate().unwrap_err().to_string();
        assert!(e.contains("max_people") && e.contains(&format!("1..={MAX_PEOPLE}")), "{e}");
        assert_eq!(pipeline(MAX_PEOPLE + 5).settings().max_people, MAX_PEOPLE);
    }

    #[test]
    fn a_freed_slot_is_reset_before_reuse() {
        let mut p = pipeline(1);
        p.step(&frame(1, 1, 2.0), Some(&RobotState::default()), MS);
        p.heartbeats(None, 20_000 * MS, |_| {});
        p.step(&frame(2, 1, 2.0), Some(&RobotState::default()), 20_001 * MS);
        assert_eq!(p.slots[0].stages.predictor.resets, 2);
        assert_eq!(p.slots[0].person, 2);
    }

    #[test]
    fn prediction_payload_carries_positions_and_radii() {
        let mut p = pipeline(1);
        let mut flags = *p.step(&frame(3, 8, 1.5), Some(&RobotState::default()), MS);
        flags.seq = 77;
        let mut pred = Prediction::default();
        p.fill_prediction(&flags, &mut pred);
        assert_eq!((pred.seq, pred.pose_seq, pred.person, pred.n_steps), (77, 8, 3, 2));
        assert_eq!(pred.step_dt_ns, 500_000_000);
        assert_eq!(pred.positions[1][9], [1.5, 0.0, 0.0]);
        assert!((pred.radii[0][9] - 0.25).abs() < 1e-6);
        assert!((pred.current_radius[0] - 0.1).abs() < 1e-6);
    }

    /// A hazard stage whose answer depends on something outside its state (a process-wide
    /// count): the fault the rehearsal's comparison exists to catch.
    struct Drifting;
    static DRIFT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    impl HazardStage for Drifting {
        fn evaluate(&mut self, _f: &Forecast, _robot: Option<&RobotState>, _now: u64, out: &mut HazardFlags) {
            let n = DRIFT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            out.level = 0;
            out.min_separation_m = if n == 3 { 1.25 } else { 1.0 };
        }
        fn sphere_radius(&self, _joint: usize, sigma_m: f64, _reach_m: f64) -> f64 {
            sigma_m
        }
        fn reset(&mut self) {}
    }

    #[test]
    fn a_rehearsed_copy_that_answers_differently_is_counted_and_no_longer_used() {
        let s = PipelineSettings { max_people: 1, rehearsal: true, ..PipelineSettings::default() };
        let mut p = Pipeline::from_stages(s, || (HoldStage { f: Forecast::with_capacity(4), resets: 0 }, Drifting));
        let robot = RobotState::default();
        for seq in 1..=8 {
            p.rehearse(u64::MAX);
            p.step(&frame(1, seq, 2.0), Some(&robot), seq * 16_666_667);
        }
        let c = *p.counters();
        assert_eq!(c.rehearsal_mismatches, 1, "{c:?}");
        // frames 1 and 2 were answered by a rehearsed copy; the replay of frame 2 (the fourth
        // evaluation) differed, and from then on the live copy answers alone
        assert_eq!(c.rehearsed_answers, 2, "{c:?}");
        assert_eq!(p.rehearse(u64::MAX), 0);
        // a new person in the slot (after the old one is forgotten) gets a usable copy again
        let later = 8 * 16_666_667 + 20_000_000_000;
        p.heartbeats(Some(&robot), later, |_| {});
        assert_eq!(p.people(), 0);
        p.step(&frame(2, 1, 2.0), Some(&robot), later);
        assert_eq!(p.counters().rehearsed_answers, 3);
    }

    /// A stand-in predictor that warms up like the real one: `WARMING_UP` for its first
    /// [`WARM_FRAMES`] frames after a reset or after a stamp gap longer than it fills (250 ms);
    /// a `seq` not above the last one is dropped (the previous forecast handed out again with
    /// `SEQUENCE_ANOMALY`).
    struct WarmStage {
        hold: HoldStage,
        since_warm_up: u32,
        last: Option<(u64, u64)>,
    }
    const WARM_FRAMES: u32 = 3;
    impl ForecastStage for WarmStage {
        fn step(&mut self, frame: &PoseFrame, now: u64) -> &Forecast {
            match self.last {
                Some((seq, _)) if frame.seq <= seq => {
                    self.hold.f.reasons |= reason::SEQUENCE_ANOMALY;
                    return &self.hold.f;
                }
                Some((_, stamp)) if frame.stamp_ns.saturating_sub(stamp) > 250 * MS => self.since_warm_up = 0,
                _ => {}
            }
            self.last = Some((frame.seq, frame.stamp_ns));
            self.since_warm_up += 1;
            self.hold.step(frame, now);
            self.hold.f.reasons = if self.since_warm_up <= WARM_FRAMES { reason::WARMING_UP } else { 0 };
            &self.hold.f
        }
        fn forecast(&self) -> &Forecast {
            &self.hold.f
        }
        fn reset(&mut self) {
            self.hold.reset();
            self.hold.f.reasons = reason::WARMING_UP;
            self.since_warm_up = 0;
            self.last = None;
        }
    }

    /// How a test drives the rehearsal: off; a rehearsal before every frame (every frame
    /// answered by the copy just rehearsed); on but never rehearsed (the copy replays when it
    /// falls [`REHEARSAL_QUEUE`] behind, and at the end).
    #[derive(Debug, Clone, Copy, PartialEq)]
    enum Rehearsal {
        Off,
        EveryFrame,
        Forced,
    }

    fn warm_pipeline(mode: Rehearsal) -> Pipeline<WarmStage, DistStage> {
        let s = PipelineSettings { max_people: 2, rehearsal: mode != Rehearsal::Off, ..PipelineSettings::default() };
        let stage = || WarmStage { hold: HoldStage { f: Forecast::with_capacity(4), resets: 0 }, since_warm_up: 0, last: None };
        Pipeline::from_stages(s, || (stage(), DistStage))
    }

    /// Frames of person 1 at 2 m (CLEAR for the stand-in hazard stage) at 60 Hz from `t0`,
    /// one per `seq`, each answer kept. Returns the last frame's time.
    fn run(
        p: &mut Pipeline<WarmStage, DistStage>,
        mode: Rehearsal,
        seqs: std::ops::Range<u64>,
        t0: u64,
        got: &mut Vec<HazardFlags>,
    ) -> u64 {
        let robot = RobotState::default();
        let mut t = t0;
        for (k, seq) in seqs.enumerate() {
            t = t0 + k as u64 * 16_666_667;
            if mode == Rehearsal::EveryFrame {
                p.rehearse(u64::MAX);
            }
            let mut f = frame(1, seq, 2.0);
            f.stamp_ns = t;
            got.push(*p.step(&f, Some(&robot), t));
        }
        t
    }

    const COLD: u32 = reason::RESUMED_COLD;

    #[test]
    fn a_stream_resuming_after_a_pose_stale_gap_stops_until_the_forecast_is_warm() {
        let robot = RobotState::default();
        let mut decisions = Vec::new();
        for mode in [Rehearsal::Off, Rehearsal::EveryFrame, Rehearsal::Forced] {
            let mut p = warm_pipeline(mode);
            // a first appearance: warming up, no STOP, no bit
            let mut first = Vec::new();
            let t = run(&mut p, mode, 1..11, 1_000 * MS, &mut first);
            assert!(first.iter().all(|f| f.reasons & COLD == 0 && f.level() == Level::Clear), "{mode:?}: {first:?}");
            assert_eq!(first.iter().filter(|f| f.reasons & reason::WARMING_UP != 0).count(), WARM_FRAMES as usize, "{mode:?}");
            // the gap: the heartbeats' pose-stale STOP
            let mut gap = Vec::new();
            p.heartbeats(Some(&robot), t + 300 * MS, |h| gap.push(*h));
            assert_eq!((gap.len(), gap[0].level(), gap[0].reasons & reason::POSE_STALE), (1, Level::Stop, reason::POSE_STALE));
            // the stream resumes 600 ms later (a new tracker, a restart): STOP + RESUMED_COLD on
            // every answer, frames and heartbeats, while the forecast warms up; then as usual
            let mut resumed = Vec::new();
            let t = run(&mut p, mode, 11..12, t + 600 * MS, &mut resumed);
            p.heartbeats(Some(&robot), t + 60 * MS, |h| resumed.push(*h));
            assert_eq!(resumed.len(), 2, "{mode:?}: a heartbeat 60 ms after the frame");
            run(&mut p, mode, 12..21, t + 66_666_667, &mut resumed);
            let cold: Vec<&HazardFlags> = resumed.iter().filter(|f| f.reasons & COLD != 0).collect();
            let frames_cold = cold.iter().filter(|f| f.reasons & reason::HEARTBEAT == 0).count();
            assert_eq!(frames_cold, WARM_FRAMES as usize, "{mode:?}: {resumed:?}");
            assert!(cold.iter().any(|f| f.reasons & reason::HEARTBEAT != 0), "{mode:?}: a heartbeat while cold carries the bit");
            for f in &resumed {
                let warming = f.reasons & reason::WARMING_UP != 0;
                assert_eq!(f.reasons & COLD != 0, warming, "{mode:?}: the bit exactly while warming up: {f:?}");
                if warming {
                    assert_eq!((f.level(), f.speed_scale), (Level::Stop, 0.0), "{mode:?}: {f:?}");
                } else {
                    assert_eq!(f.level(), Level::Clear, "{mode:?}: {f:?}");
                }
            }
            assert!(resumed.iter().rev().take(5).all(|f| f.reasons & COLD == 0 && f.level() == Level::Clear));
            p.catch_up();
            p.rehearse(u64::MAX);
            let c = *p.counters();
            assert_eq!((c.resumptions, c.rehearsal_mismatches), (1, 0), "{mode:?}: {c:?}");
            match mode {
                Rehearsal::Off => assert_eq!(c.rehearsed, 0),
                Rehearsal::EveryFrame => assert_eq!(c.rehearsed_answers, 20, "{c:?}"),
                Rehearsal::Forced => assert!(c.rehearsal_forced > 0 && c.rehearsed_answers < 20, "{c:?}"),
            }
            let d: Vec<_> =
                first.iter().chain(&resumed).map(|f| (f.pose_seq, f.level, f.reasons & !reason::INTERNAL_OVERRUN)).collect();
            decisions.push(d);
        }
        // whichever copy answered, the same answers
        assert_eq!(decisions[0], decisions[1]);
        assert_eq!(decisions[0], decisions[2]);
    }

    #[test]
    fn a_dropped_frame_after_the_gap_does_not_count_as_warm_and_a_filled_gap_resumes_warm() {
        for mode in [Rehearsal::Off, Rehearsal::EveryFrame] {
            let mut p = warm_pipeline(mode);
            let mut got = Vec::new();
            let t = run(&mut p, mode, 1..11, 1_000 * MS, &mut got);
            // the first frame after the gap repeats the last seq: the stand-in hands out the warm
            // forecast from before the gap, which must not clear the rule
            got.clear();
            let t = run(&mut p, mode, 10..16, t + 600 * MS, &mut got);
            let frames: Vec<&HazardFlags> = got.iter().filter(|f| f.reasons & reason::HEARTBEAT == 0).collect();
            assert_eq!(
                frames[0].reasons & (COLD | reason::SEQUENCE_ANOMALY | reason::WARMING_UP),
                COLD | reason::SEQUENCE_ANOMALY
            );
            assert_eq!(frames[0].level(), Level::Stop);
            let cold = frames.iter().filter(|f| f.reasons & COLD != 0).count();
            assert_eq!(cold, 1 + WARM_FRAMES as usize, "{mode:?}: {frames:?}");
            assert_eq!(frames.last().map(|f| f.reasons & COLD), Some(0));
            // a gap over the watchdog (200 ms) that the predictor fills (≤ 250 ms): the stream
            // resumes, but the forecast is warm at once, so no STOP
            got.clear();
            run(&mut p, mode, 16..18, t + 230 * MS, &mut got);
            assert!(got.iter().all(|f| f.reasons & COLD == 0 && f.level() == Level::Clear), "{mode:?}: {got:?}");
            assert_eq!(p.counters().resumptions, 2);
            p.rehearse(u64::MAX);
            assert_eq!(p.counters().rehearsal_mismatches, 0);
        }
    }

    #[test]
    fn a_person_back_after_being_forgotten_is_a_first_appearance() {
        let mut p = warm_pipeline(Rehearsal::Off);
        let mut got = Vec::new();
        let t = run(&mut p, Rehearsal::Off, 1..11, 1_000 * MS, &mut got);
        p.heartbeats(Some(&RobotState::default()), t + 11_000 * MS, |_| {});
        assert_eq!(p.people(), 0);
        got.clear();
        run(&mut p, Rehearsal::Off, 1..11, t + 11_100 * MS, &mut got);
        assert!(got.iter().all(|f| f.reasons & COLD == 0), "{got:?}");
        assert_eq!(got.iter().filter(|f| f.reasons & reason::WARMING_UP != 0).count(), WARM_FRAMES as usize);
        assert_eq!(p.counters().resumptions, 0);
    }
}
