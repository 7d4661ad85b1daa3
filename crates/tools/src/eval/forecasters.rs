//! Forecasters scored by `eval`: the baselines a sceptical engineer tries first, and the
//! phase-matched replay of the reference without regression.
//!
//! Input → output: a stream of observed poses (one [`Forecaster::push`] per frame) → on request
//! the poses 1..=K frames ahead of the newest one ([`Forecaster::predict`]), optionally with a
//! 1-σ spread per joint and step. Called by [`crate::eval::run_folds`] for every held-out frame.
//!
//! * [`ZeroVelocity`]: hold the last pose. Exact on a static pose.
//! * [`ConstantVelocity`]: `p(t+h) = p(t) + h·(p(t) − p(t−lag))/lag`, per joint. Exact on
//!   linear motion.
//! * [`DampedVelocity`]: the same velocity decaying with time constant τ:
//!   `p(t+h) = p(t) + v·τ·(1 − e^{−h/τ})` (a person's reach slows to a stop).
//! * [`PhaseReplay`]: exact subsequence DTW of the last l frames (joint angles) against the
//!   extended reference (see [`dtw_subsequence_end`]), then the reference's own continuation
//!   after the matched index, back-transformed with the reference's median lengths and anchored
//!   at the last observed hip — the seed's prediction step with the regression left out. Its
//!   displacement modes ([`ReplayMode`]) add the reference's own motion after the match to the
//!   observed pose instead; they index the cycle clamped to its ends, since positions are not
//!   periodic (an HDM05 clip walks up to 1.75 m from its first to its last frame).
//!
//! The per-cycle replay ensemble that grew out of these baselines is the sidecar's own
//! forecaster now ([`crate::ensemble`], run inside [`crate::predict::Predictor`]); the
//! evaluation scores it through the predictor (`forewarn`), not through a copy here.
//!
//! Costs: the velocity baselines O(10) per call; the replay O(l · n_ext · 30) per call. These
//! run offline and allocate freely (the matched
//! index history grows with the stream).

use crate::skeleton::{self, Angles, Lengths, NUM_CHANNELS, NUM_JOINTS, Pose};

/// A causal forecaster fed one observed frame at a time.
pub trait Forecaster {
    /// Stable name (JSON key), e.g. `zero_velocity`.
    fn name(&self) -> String;
    /// Forget all history (start of a new cycle).
    fn reset(&mut self);
    /// Feed the next observed pose.
    fn push(&mut self, pose: &Pose);
    /// Writes the forecast for 1..=`out.len()` frames ahead of the newest pushed pose into
    /// `out` and, when the forecaster has an uncertainty model, the 1-σ spread per joint (m)
    /// into `sigma` (same length) and returns true. Returns false when it has no spread.
    fn predict(&mut self, out: &mut [Pose], sigma: &mut [[f64; NUM_JOINTS]]) -> bool;
}

/// Small ring of the newest poses (velocity baselines).
#[derive(Debug, Clone)]
struct History {
    buf: Vec<Pose>,
    len: usize,
    head: usize,
}

impl History {
    fn new(cap: usize) -> Self {
        Self { buf: vec![[[0.0; 3]; NUM_JOINTS]; cap.max(1)], len: 0, head: 0 }
    }
    fn clear(&mut self) {
        self.len = 0;
        self.head = 0;
    }
    fn push(&mut self, p: &Pose) {
        self.head = (self.head + 1) % self.buf.len();
        self.buf[self.head] = *p;
        self.len = (self.len + 1).min(self.buf.len());
    }
    /// `back` frames before the newest (0 = newest); clamps to the oldest held.
    fn get(&self, back: usize) -> Option<&Pose> {
        if self.len == 0 {
            return None;
        }
        let b = back.min(self.len - 1);
        let n = self.buf.len();
        Some(&self.buf[(self.head + n - b) % n])
    }
}

/// Hold the last pose.
#[derive(Debug, Clone)]
pub struct ZeroVelocity {
    last: Option<Pose>,
}

impl ZeroVelocity {
    /// A fresh forecaster.
    pub fn new() -> Self {
        Self { last: None }
    }
}

impl Default for ZeroVelocity {
    fn default() -> Self {
        Self::new()
    }
}

impl Forecaster for ZeroVelocity {
    fn name(&self) -> String {
        "zero_velocity".into()
    }
    fn reset(&mut self) {
        self.last = None;
    }
    fn push(&mut self, pose: &Pose) {
        self.last = Some(*pose);
    }
    fn predict(&mut self, out: &mut [Pose], _sigma: &mut [[f64; NUM_JOINTS]]) -> bool {
        let p = self.last.unwrap_or([[0.0; 3]; NUM_JOINTS]);
        for o in out.iter_mut() {
            *o = p;
        }
        false
    }
}

/// Extrapolate each joint's velocity (finite difference over `lag` frames), optionally damped.
#[derive(Debug, Clone)]
pub struct ConstantVelocity {
    lag: usize,
    /// Damping time constant in frames; `None` = undamped.
    tau_frames: Option<f64>,
    hist: History,
}

/// Constant velocity with exponential decay (see module doc).
pub type DampedVelocity = ConstantVelocity;

impl ConstantVelocity {
    /// Undamped; velocity from the difference over `lag` ≥ 1 frames.
    pub fn new(lag: usize) -> Self {
        let lag = lag.max(1);
        Self { lag, tau_frames: None, hist: History::new(lag + 1) }
    }
    /// Damped with time constant `tau_s` seconds at `rate_hz`.
    pub fn damped(lag: usize, tau_s: f64, rate_hz: f64) -> Self {
        let mut s = Self::new(lag);
        s.tau_frames = Some((tau_s * rate_hz).max(1e-6));
        s
    }
}

impl Forecaster for ConstantVelocity {
    fn name(&self) -> String {
        if self.tau_frames.is_some() { "damped_velocity".into() } else { "constant_velocity".into() }
    }
    fn reset(&mut self) {
        self.hist.clear();
    }
    fn push(&mut self, pose: &Pose) {
        self.hist.push(pose);
    }
    fn predict(&mut self, out: &mut [Pose], _sigma: &mut [[f64; NUM_JOINTS]]) -> bool {
        let Some(now) = self.hist.get(0).copied() else {
            for o in out.iter_mut() {
                *o = [[0.0; 3]; NUM_JOINTS];
            }
            return false;
        };
        let avail = self.hist.len - 1;
        let lag = self.lag.min(avail);
        let before = *self.hist.get(lag).unwrap_or(&now);
        for (i, o) in out.iter_mut().enumerate() {
            let h = (i + 1) as f64;
            let g = match (lag, self.tau_frames) {
                (0, _) => 0.0,
                (_, None) => h / lag as f64,
                (_, Some(tau)) => tau * (1.0 - (-h / tau).exp()) / lag as f64,
            };
            for j in 0..NUM_JOINTS {
                for v in 0..3 {
                    o[j][v] = now[j][v] + g * (now[j][v] - before[j][v]);
                }
            }
        }
        false
    }
}

/// A reference cycle in angle space, for the replay baseline and the reports.
#[derive(Debug, Clone)]
pub struct Reference {
    /// Mean angles per step (n frames).
    pub angles: Vec<Angles>,
    /// Per-step standard deviation across cycles.
    pub spread: Vec<Angles>,
    /// Median segment lengths over every frame of the cycles, m.
    pub lengths: Lengths,
    /// Mean joint positions per step (the cycles resampled the same way), m, cell frame.
    pub positions: Vec<Pose>,
}

/// Builds a reference the seed's way (§4.2.1): every cycle's angles resampled linearly to the
/// mean cycle length, then averaged per step; median segment lengths over all frames.
/// Returns `None` when no cycle has at least two frames.
pub fn build_reference(cycles: &[&[Pose]]) -> Option<Reference> {
    let used: Vec<&[Pose]> = cycles.iter().copied().filter(|c| c.len() >= 2).collect();
    if used.is_empty() {
        return None;
    }
    let n = (used.iter().map(|c| c.len()).sum::<usize>() as f64 / used.len() as f64).round() as usize;
    let n = n.max(2);
    let mut all_frames: Vec<Pose> = Vec::new();
    let mut resampled: Vec<Vec<Angles>> = Vec::new();
    let mut positions = vec![[[0.0; 3]; NUM_JOINTS]; n];
    for c in &used {
        all_frames.extend_from_slice(c);
        let mut ang: Vec<Angles> = Vec::with_capacity(c.len());
        let mut len = [0.0; NUM_JOINTS];
        for p in c.iter() {
            let mut a = [[0.0; 3]; NUM_JOINTS];
            skeleton::to_angles(p, &mut a, &mut len);
            ang.push(a);
        }
        let mut r = Vec::with_capacity(n);
        for i in 0..n {
            let s = i as f64 * (c.len() - 1) as f64 / (n - 1) as f64;
            let lo = (s.floor() as usize).min(c.len() - 1);
            let hi = (lo + 1).min(c.len() - 1);
            let w = s - lo as f64;
            let mut a = [[0.0; 3]; NUM_JOINTS];
            for j in 0..NUM_JOINTS {
                for v in 0..3 {
                    a[j][v] = ang[lo][j][v] + w * (ang[hi][j][v] - ang[lo][j][v]);
                    positions[i][j][v] += (c[lo][j][v] + w * (c[hi][j][v] - c[lo][j][v])) / used.len() as f64;
                }
            }
            r.push(a);
        }
        resampled.push(r);
    }
    let k = resampled.len() as f64;
    let mut angles = vec![[[0.0; 3]; NUM_JOINTS]; n];
    let mut spread = vec![[[0.0; 3]; NUM_JOINTS]; n];
    for i in 0..n {
        for j in 0..NUM_JOINTS {
            for v in 0..3 {
                let m = resampled.iter().map(|r| r[i][j][v]).sum::<f64>() / k;
                let var = resampled.iter().map(|r| (r[i][j][v] - m).powi(2)).sum::<f64>() / (k - 1.0).max(1.0);
                angles[i][j][v] = m;
                spread[i][j][v] = var.sqrt();
            }
        }
    }
    Some(Reference { angles, spread, lengths: skeleton::median_lengths(&all_frames), positions })
}

/// Subsequence DTW, open begin and open end: the window `w` (oldest first) against the whole
/// sequence `r`; local cost = Euclidean distance of the 30 flattened angles; step pattern
/// symmetric1 (`D(i,j) = c(i,j) + min(D(i−1,j), D(i,j−1), D(i−1,j−1))`, `D(0,j) = c(0,j)`).
/// Returns (index in `r` matched by the newest window frame, cost of the best path / window
/// length). `prev`/`cur` are scratch rows of `r.len()`.
pub fn dtw_subsequence_end(
    w: &[[f64; NUM_CHANNELS]],
    r: &[[f64; NUM_CHANNELS]],
    prev: &mut Vec<f64>,
    cur: &mut Vec<f64>,
) -> (usize, f64) {
    let m = r.len();
    if m == 0 || w.is_empty() {
        return (0, f64::INFINITY);
    }
    prev.clear();
    prev.resize(m, 0.0);
    cur.clear();
    cur.resize(m, 0.0);
    let dist = |a: &[f64; NUM_CHANNELS], b: &[f64; NUM_CHANNELS]| {
        let mut s = 0.0;
        for p in 0..NUM_CHANNELS {
            let d = a[p] - b[p];
            s += d * d;
        }
        s.sqrt()
    };
    for j in 0..m {
        prev[j] = dist(&w[0], &r[j]);
    }
    for wi in &w[1..] {
        for j in 0..m {
            let c = dist(wi, &r[j]);
            let mut best = prev[j];
            if j > 0 {
                best = best.min(cur[j - 1]).min(prev[j - 1]);
            }
            cur[j] = c + best;
        }
        std::mem::swap(prev, cur);
    }
    let mut bj = 0;
    for j in 1..m {
        if prev[j] < prev[bj] {
            bj = j;
        }
    }
    (bj, prev[bj] / w.len() as f64)
}

/// How [`PhaseReplay`] turns the matched reference continuation into positions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReplayMode {
    /// The reference's angles back-transformed with fixed lengths, hip held at the last observed
    /// position (the seed's back-transform and anchoring).
    Angles,
    /// The reference's own displacement in the cell frame added to the last observed pose:
    /// `p(t+h) = p(t) + P_ref(e+h) − P_ref(e)` (every joint, hip included), reference steps
    /// clamped to the cycle (`P_ref` past the end holds the last frame).
    Displacement,
    /// [`ReplayMode::Displacement`] plus a decaying velocity correction: the difference between
    /// the observed velocity and the reference's at the matched index, extrapolated with time
    /// constant `tau` frames: `+ (v_obs − v_ref) · τ (1 − e^{−h/τ})`.
    DisplacementVelocity {
        /// Time constant, frames.
        tau: f64,
    },
    /// [`ReplayMode::DisplacementVelocity`] replayed at the person's tempo: the reference is
    /// advanced by `rate · h` frames, `rate` = the matched index's advance over the last
    /// `lag` frames divided by `lag`, clamped to [0.5, 2].
    Tempo {
        /// Time constant, frames.
        tau: f64,
        /// Frames over which the tempo is measured.
        lag: usize,
    },
    /// [`ReplayMode::Tempo`] with the reference's displacement turned into the person's
    /// heading: the reference's horizontal displacement and velocity are rotated about z by
    /// the difference between the person's current heading (left→right shoulder direction)
    /// and the reference's heading at the matched step.
    TempoHeading {
        /// Time constant, frames.
        tau: f64,
        /// Frames over which the tempo is measured.
        lag: usize,
    },
}

/// Heading of a pose about z: the angle of the left→right shoulder direction in the x–y plane.
pub fn heading(p: &Pose) -> f64 {
    let rs = p[skeleton::Joint::RShoulder as usize];
    let ls = p[skeleton::Joint::LShoulder as usize];
    (rs[1] - ls[1]).atan2(rs[0] - ls[0])
}

/// Phase-matched replay of the reference, without regression (see module doc).
#[derive(Debug, Clone)]
pub struct PhaseReplay {
    mode: ReplayMode,
    reference: Reference,
    /// Extended reference, flattened (last `window` frames of the cycle prepended).
    ext: Vec<[f64; NUM_CHANNELS]>,
    window: usize,
    hist: Vec<[f64; NUM_CHANNELS]>,
    last_pose: Option<Pose>,
    prev_pose: Option<Pose>,
    prev: Vec<f64>,
    cur: Vec<f64>,
    /// Last matched extended index and cost (for reports).
    pub last_match: (usize, f64),
    matches: Vec<usize>,
}

impl PhaseReplay {
    /// From a reference and a window of `window` frames, in [`ReplayMode::Angles`].
    pub fn new(reference: Reference, window: usize) -> Self {
        Self::with_mode(reference, window, ReplayMode::Angles)
    }
    /// With an explicit mode.
    pub fn with_mode(reference: Reference, window: usize, mode: ReplayMode) -> Self {
        let n = reference.angles.len();
        let window = window.max(1);
        let mut ext = Vec::with_capacity(window + n);
        for e in 0..window + n {
            let idx = (e % n + n - window % n) % n;
            let mut x = [0.0; NUM_CHANNELS];
            skeleton::flatten_angles(&reference.angles[idx], &mut x);
            ext.push(x);
        }
        Self {
            mode,
            reference,
            ext,
            window,
            hist: Vec::with_capacity(window),
            last_pose: None,
            prev_pose: None,
            prev: Vec::new(),
            cur: Vec::new(),
            last_match: (0, 0.0),
            matches: Vec::new(),
        }
    }
    /// The reference it replays.
    pub fn reference(&self) -> &Reference {
        &self.reference
    }
}

impl Forecaster for PhaseReplay {
    fn name(&self) -> String {
        match self.mode {
            ReplayMode::Angles => "phase_replay".into(),
            ReplayMode::Displacement => "phase_replay_displacement".into(),
            ReplayMode::DisplacementVelocity { .. } => "phase_replay_velocity".into(),
            ReplayMode::Tempo { .. } => "phase_replay_tempo".into(),
            ReplayMode::TempoHeading { .. } => "phase_replay_heading".into(),
        }
    }
    fn reset(&mut self) {
        self.hist.clear();
        self.last_pose = None;
        self.prev_pose = None;
        self.matches.clear();
    }
    fn push(&mut self, pose: &Pose) {
        let mut a = [[0.0; 3]; NUM_JOINTS];
        let mut l = [0.0; NUM_JOINTS];
        skeleton::to_angles(pose, &mut a, &mut l);
        let mut x = [0.0; NUM_CHANNELS];
        skeleton::flatten_angles(&a, &mut x);
        if self.hist.len() == self.window {
            self.hist.remove(0);
        }
        self.hist.push(x);
        self.prev_pose = self.last_pose.or(Some(*pose));
        self.last_pose = Some(*pose);
    }
    fn predict(&mut self, out: &mut [Pose], _sigma: &mut [[f64; NUM_JOINTS]]) -> bool {
        let Some(now) = self.last_pose else {
            return false;
        };
        let (e, cost) = dtw_subsequence_end(&self.hist, &self.ext, &mut self.prev, &mut self.cur);
        self.last_match = (e, cost);
        self.matches.push(e);
        let n = self.reference.angles.len();
        let rate = match self.mode {
            ReplayMode::Tempo { lag, .. } | ReplayMode::TempoHeading { lag, .. } if self.matches.len() > lag && lag > 0 => {
                let old = self.matches[self.matches.len() - 1 - lag];
                ((e as f64 - old as f64) / lag as f64).clamp(0.5, 2.0)
            }
            _ => 1.0,
        };
        let w = self.window % n;
        let at = |fe: usize| (fe % n + n - w) % n;
        // Positions are not periodic (a clip may walk 1.5 m between its first and last frame):
        // the displacement modes index the reference cycle itself, clamped to [0, n − 1]. The
        // prepended part of the extended reference (e < window) is the cycle's end seen from
        // before its start, i.e. "the cycle is about to begin": step 0.
        let last = (n - 1) as f64;
        let step0 = (e as f64 - self.window as f64).clamp(0.0, last);
        let lerp_ref = |x: f64| -> Pose {
            let x = x.clamp(0.0, last);
            let lo = (x.floor() as usize).min(n - 1);
            let hi = (lo + 1).min(n - 1);
            let w = x - lo as f64;
            let a = &self.reference.positions[lo];
            let b = &self.reference.positions[hi];
            let mut p = [[0.0; 3]; NUM_JOINTS];
            for j in 0..NUM_JOINTS {
                for v in 0..3 {
                    p[j][v] = a[j][v] + w * (b[j][v] - a[j][v]);
                }
            }
            p
        };
        let base = lerp_ref(step0);
        let before = lerp_ref(step0 - 1.0);
        let prev = self.prev_pose.unwrap_or(now);
        let (rc, rs) = match self.mode {
            ReplayMode::TempoHeading { .. } => {
                let d = heading(&now) - heading(&base);
                (d.cos(), d.sin())
            }
            _ => (1.0, 0.0),
        };
        // the reference's displacement d (in its own frame) → the person's: rotate (x, y) by the
        // heading difference
        let turn = |d: [f64; 3]| -> [f64; 3] { [rc * d[0] - rs * d[1], rs * d[0] + rc * d[1], d[2]] };
        for (i, o) in out.iter_mut().enumerate() {
            let idx = at(e + i + 1);
            match self.mode {
                ReplayMode::Angles => {
                    skeleton::from_angles(&self.reference.angles[idx], &self.reference.lengths, Some(now[0]), o)
                }
                ReplayMode::Displacement
                | ReplayMode::DisplacementVelocity { .. }
                | ReplayMode::Tempo { .. }
                | ReplayMode::TempoHeading { .. } => {
                    let g = match self.mode {
                        ReplayMode::DisplacementVelocity { tau }
                        | ReplayMode::Tempo { tau, .. }
                        | ReplayMode::TempoHeading { tau, .. } => tau * (1.0 - (-((i + 1) as f64) / tau).exp()),
                        _ => 0.0,
                    };
                    let r = &lerp_ref(step0 + rate * (i + 1) as f64);
                    for j in 0..NUM_JOINTS {
                        let disp = turn([r[j][0] - base[j][0], r[j][1] - base[j][1], r[j][2] - base[j][2]]);
                        let vref = turn([base[j][0] - before[j][0], base[j][1] - before[j][1], base[j][2] - before[j][2]]);
                        for v in 0..3 {
                            let dv = (now[j][v] - prev[j][v]) - vref[v];
                            o[j][v] = now[j][v] + disp[v] + g * dv;
                        }
                    }
                }
            }
        }
        false
    }
}
