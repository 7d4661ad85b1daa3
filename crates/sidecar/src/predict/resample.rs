//! The resampler of [`super::Predictor::step`] (module doc step 4): the held pose at the frame's
//! stamp onto the model's time grid — a frame near the next slot fills it, a faster stream is
//! decimated, a gap up to `max_fill_s` is interpolated, a longer one resets the window — with
//! the measured input rate and the pause detector's speed. Each new slot goes to the phase
//! stage ([`super::Phase::observe`]). Allocates nothing.

use super::kernels::lerp_pose;
use super::{NO_POSE, Phase, PredictorCounters, PredictorSettings};
use crate::skeleton::{self, NUM_JOINTS, Pose};
use crate::wire::reason;

/// Grid-slot state of one stream.
#[derive(Debug, Clone)]
pub(super) struct Resampler {
    /// The model's frame period, s and ns.
    dt_s: f64,
    dt_ns: f64,
    /// Gaps of more slots than this reset the window.
    max_fill_slots: usize,
    /// A slot has been filled since the last reset.
    pub have_slot: bool,
    /// Time of the newest slot.
    pub slot_ns: u64,
    /// The newest slot's pose.
    pub slot_pose: Pose,
    /// The slot before `slot_pose` (the ensemble's observed velocity).
    pub prev_slot_pose: Pose,
    /// The previous input frame's pose and stamp.
    prev_in: Pose,
    prev_in_ns: u64,
    /// Slots since the last model forecast.
    pub slots_since_pred: usize,
    /// EMA of the input interval, s, and the number of intervals in it.
    interval_ema_s: f64,
    intervals: u32,
    /// Pause detector: EMA (≈ 0.5 s) of the mean joint speed between slots, m/s.
    pub speed_ema: f64,
}

impl Resampler {
    pub(super) fn new(dt_s: f64, max_fill_slots: usize) -> Resampler {
        Resampler {
            dt_s,
            dt_ns: dt_s * 1e9,
            max_fill_slots,
            have_slot: false,
            slot_ns: 0,
            slot_pose: NO_POSE,
            prev_slot_pose: NO_POSE,
            prev_in: NO_POSE,
            prev_in_ns: 0,
            slots_since_pred: 0,
            interval_ema_s: dt_s,
            intervals: 0,
            speed_ema: 1.0,
        }
    }

    /// Back to no slot (with the window: the caller resets the phase stage too).
    pub(super) fn reset(&mut self) {
        self.have_slot = false;
        self.slots_since_pred = 0;
        self.intervals = 0;
        self.interval_ema_s = self.dt_s;
        self.speed_ema = 1.0;
    }

    /// Turns the held pose `cur` at `stamp` into grid slots, each observed by `phase`. Returns
    /// reason bits and whether a long gap reset the window (the caller drops its model forecast).
    pub(super) fn resample(
        &mut self,
        stamp: u64,
        cur: &Pose,
        phase: &mut Phase,
        settings: &PredictorSettings,
        counters: &mut PredictorCounters,
    ) -> (u32, bool) {
        if !self.have_slot {
            self.push_slot(cur, phase);
            self.slot_ns = stamp;
            self.have_slot = true;
            self.prev_in = *cur;
            self.prev_in_ns = stamp;
            return (0, false);
        }
        let mut reasons = 0u32;
        let mut window_reset = false;
        let dt = self.dt_ns;
        // rate estimate from input intervals (gaps excluded)
        let interval = stamp.saturating_sub(self.prev_in_ns) as f64;
        if interval > 0.0 && interval < 3.0 * dt {
            self.interval_ema_s += 0.05 * (interval * 1e-9 - self.interval_ema_s);
            self.intervals = self.intervals.saturating_add(1);
        }
        if self.intervals >= 30 {
            let rate_ratio = self.dt_s / self.interval_ema_s.max(1e-9);
            if (rate_ratio - 1.0).abs() > settings.rate_tolerance {
                counters.rate_anomalies += 1;
                reasons |= reason::TIMING_ANOMALY;
            }
        }
        let gap = stamp.saturating_sub(self.slot_ns) as f64;
        let g = ((gap + 0.25 * dt) / dt).floor() as usize;
        if g >= 1 {
            if g - 1 > self.max_fill_slots {
                counters.gap_resets += 1;
                reasons |= reason::TIMING_ANOMALY;
                self.reset();
                phase.reset();
                window_reset = true;
                self.push_slot(cur, phase);
                self.slot_ns = stamp;
                self.have_slot = true;
            } else {
                if g > 1 && interval > 1.5 * dt {
                    counters.gaps_filled += 1;
                    reasons |= reason::TIMING_ANOMALY;
                }
                self.fill(g, stamp, cur, phase, counters);
            }
        }
        self.prev_in = *cur;
        self.prev_in_ns = stamp;
        (reasons, window_reset)
    }

    /// Fills the `g` slots up to `stamp`: the last one with `cur` when the frame is within
    /// ¼ dt of it, the others interpolated between the previous input frame and `cur`.
    fn fill(&mut self, g: usize, stamp: u64, cur: &Pose, phase: &mut Phase, counters: &mut PredictorCounters) {
        let dt = self.dt_ns;
        let prev = self.prev_in;
        let span = (stamp.saturating_sub(self.prev_in_ns) as f64).max(1.0);
        let base = self.slot_ns as f64;
        for s in 1..=g {
            let t = base + s as f64 * dt;
            if s == g && (t - stamp as f64).abs() <= 0.25 * dt {
                self.push_slot(cur, phase);
                self.slot_ns = stamp;
            } else {
                let a = ((t - self.prev_in_ns as f64) / span).clamp(0.0, 1.0);
                let mut p = NO_POSE;
                lerp_pose(&prev, cur, a, &mut p);
                self.push_slot(&p, phase);
                self.slot_ns = t.max(0.0) as u64;
                counters.slots_interpolated += 1;
            }
        }
    }

    fn push_slot(&mut self, pose: &Pose, phase: &mut Phase) {
        // pause detector: EMA (≈ 0.5 s) of the mean joint speed between slots
        if self.have_slot {
            let mut s = 0.0;
            for (a, b) in pose.iter().zip(&self.slot_pose) {
                s += skeleton::dist3(a, b);
            }
            let speed = s / NUM_JOINTS as f64 / self.dt_s;
            let alpha = (2.0 * self.dt_s).min(1.0);
            self.speed_ema += alpha * (speed - self.speed_ema);
        }
        self.prev_slot_pose = if self.have_slot { self.slot_pose } else { *pose };
        self.slot_pose = *pose;
        phase.observe(pose);
        self.slots_since_pred = self.slots_since_pred.saturating_add(1);
    }
}
