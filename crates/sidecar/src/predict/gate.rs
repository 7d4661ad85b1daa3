//! The gate of [`super::Predictor::step`]: sequence and timing checks on the frame (module doc
//! steps 1–2, [`Gate`]) and the per-joint validation with the held pose (step 3, [`Joints`]).
//! Neither allocates.

use super::{NO_POSE, PredictorCounters, PredictorSettings};
use crate::skeleton::{self, Lengths, NUM_JOINTS, PARENT, Pose};
use crate::wire::{PoseFrame, reason};

/// Sequence and timing state of one stream.
#[derive(Debug, Clone, Default)]
pub(super) struct Gate {
    have_last: bool,
    last_seq: u64,
    last_stamp_raw: u64,
    last_stamp: u64,
    person: u32,
}

/// What the gate made of a frame.
pub(super) enum Gated {
    /// Dropped: hand out the previous forecast again with these extra reason bits.
    Reissue(u32),
    /// Accepted, with what the rest of the step needs to know.
    Pass(Admitted),
}

/// An accepted frame's running state through the rest of the step.
#[derive(Debug, Clone, Copy)]
pub(super) struct Admitted {
    /// The stamp used (a stamp from the future is replaced by `now_ns`).
    pub stamp: u64,
    /// Reason bits so far.
    pub reasons: u32,
    /// The forecast must be conservative.
    pub conservative: bool,
    /// Age of a stale stamp, s (0 otherwise): added to every reach bound of the current pose.
    pub extra_age_s: f64,
    /// The stream re-synced (person change, publisher restart): the caller forgets the
    /// window, the phase and the held joints before going on.
    pub resync: bool,
}

impl Gate {
    /// Forgets the stream: the next frame is accepted whatever its `seq` and stamp.
    pub(super) fn forget(&mut self) {
        self.have_last = false;
    }

    /// Steps 1 (sequence) and 2 (timing) of the module doc.
    pub(super) fn admit(
        &mut self,
        frame: &PoseFrame,
        now_ns: u64,
        settings: &PredictorSettings,
        counters: &mut PredictorCounters,
    ) -> Gated {
        let mut g = Admitted { stamp: frame.stamp_ns, reasons: 0, conservative: false, extra_age_s: 0.0, resync: false };
        if let Some(extra) = self.sequence(frame, &mut g, counters) {
            return Gated::Reissue(extra);
        }
        let future_ns = (settings.max_future_s * 1e9) as u64;
        if g.stamp > now_ns.saturating_add(future_ns) {
            counters.future_stamps += 1;
            g.reasons |= reason::TIMING_ANOMALY;
            g.conservative = true;
            g.stamp = now_ns;
        }
        let age_s = now_ns.saturating_sub(g.stamp) as f64 * 1e-9;
        if age_s > settings.max_age_s {
            counters.stale_stamps += 1;
            g.reasons |= reason::TIMING_ANOMALY;
            g.conservative = true;
            g.extra_age_s = age_s;
        }
        if self.have_last && g.stamp <= self.last_stamp {
            counters.time_back += 1;
            self.last_seq = frame.seq;
            return Gated::Reissue(g.reasons | reason::TIMING_ANOMALY);
        }
        self.have_last = true;
        self.last_seq = frame.seq;
        self.last_stamp_raw = frame.stamp_ns;
        self.last_stamp = g.stamp;
        self.person = frame.person;
        Gated::Pass(g)
    }

    /// Step 1: person change and publisher restart re-sync (`g.resync`), a jump forward is
    /// flagged, a repeated or older `seq` with an older or equal stamp is dropped (returns the
    /// reason bits to reissue with).
    fn sequence(&mut self, frame: &PoseFrame, g: &mut Admitted, counters: &mut PredictorCounters) -> Option<u32> {
        if self.have_last && frame.person != self.person {
            counters.resyncs += 1;
            g.reasons |= reason::SEQUENCE_ANOMALY;
            g.resync = true;
            self.forget();
        }
        if self.have_last {
            if frame.seq <= self.last_seq {
                if frame.stamp_ns > self.last_stamp_raw {
                    // publisher restart: start over with this frame
                    counters.resyncs += 1;
                    g.reasons |= reason::SEQUENCE_ANOMALY;
                    g.resync = true;
                    self.forget();
                } else {
                    if frame.seq == self.last_seq {
                        counters.seq_repeats += 1;
                    } else {
                        counters.seq_back += 1;
                    }
                    return Some(reason::SEQUENCE_ANOMALY);
                }
            } else if frame.seq > self.last_seq.saturating_add(1) {
                counters.seq_jumps += 1;
                g.reasons |= reason::SEQUENCE_ANOMALY;
            }
        }
        None
    }
}

/// The held pose: every joint at its last accepted position, with the time it was accepted.
#[derive(Debug, Clone)]
pub(super) struct Joints {
    /// Last accepted position per joint.
    pub held: Pose,
    seen_ns: [u64; NUM_JOINTS],
    /// Joints accepted at least once since the stream began.
    pub ever_seen: u32,
}

/// The validation's outcome for one frame.
#[derive(Debug, Clone, Copy)]
pub(super) struct Checked {
    /// Joints accepted in this frame.
    pub accepted: u32,
    /// Joints held (not accepted in this frame).
    pub held_mask: u32,
    /// Age of each held joint, s (0 for accepted ones).
    pub held_age: [f64; NUM_JOINTS],
    /// The oldest held joint's age, s.
    pub max_held_s: f64,
}

impl Joints {
    pub(super) fn new() -> Joints {
        Joints { held: NO_POSE, seen_ns: [0; NUM_JOINTS], ever_seen: 0 }
    }

    /// Forgets which joints were seen (the held positions stay until overwritten).
    pub(super) fn forget(&mut self) {
        self.ever_seen = 0;
    }

    /// Step 3: per-joint checks, the held pose updated, reason bits and counters for the
    /// rejected joints into `g`, the held joints' ages.
    pub(super) fn check(
        &mut self,
        frame: &PoseFrame,
        g: &mut Admitted,
        settings: &PredictorSettings,
        lengths: &Lengths,
        counters: &mut PredictorCounters,
    ) -> Checked {
        let stamp = g.stamp;
        let (accepted, invalid, implausible) = self.validate(frame, stamp, settings, lengths);
        if invalid != 0 {
            counters.invalid_frames += 1;
            g.reasons |= reason::POSE_INVALID;
        }
        if implausible != 0 {
            counters.implausible_joints += u64::from(implausible.count_ones());
            g.reasons |= reason::IMPLAUSIBLE_MOTION;
        }
        let held_mask = crate::wire::ALL_JOINTS_VALID & !accepted;
        let mut max_held_s = 0.0f64;
        let mut held_age = [0.0f64; NUM_JOINTS];
        for (j, a) in held_age.iter_mut().enumerate() {
            if held_mask & (1 << j) != 0 {
                let seen = self.seen_ns.get(j).copied().unwrap_or(0);
                *a = stamp.saturating_sub(seen) as f64 * 1e-9;
                max_held_s = max_held_s.max(*a);
            }
        }
        Checked { accepted, held_mask, held_age, max_held_s }
    }

    /// Per-joint checks; updates the held pose. Returns (accepted, invalid, implausible) masks.
    fn validate(&mut self, frame: &PoseFrame, stamp: u64, settings: &PredictorSettings, lengths: &Lengths) -> (u32, u32, u32) {
        let lim = settings.coordinate_limit_m;
        let mut obs = NO_POSE;
        let mut cand = 0u32;
        let mut invalid = 0u32;
        for (j, (o, p)) in obs.iter_mut().zip(frame.joints.iter()).enumerate() {
            let q = [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])];
            let ok = frame.valid & (1 << j) != 0 && q.iter().all(|c| c.is_finite() && c.abs() <= lim);
            if ok {
                *o = q;
                cand |= 1 << j;
            } else {
                invalid |= 1 << j;
            }
        }
        let implausible = self.jumps(&obs, cand, stamp, settings);
        let mut accepted = cand & !implausible;
        let bad_bones = self.bones(&obs, accepted, settings, lengths);
        accepted &= !bad_bones;
        for j in 0..NUM_JOINTS {
            if accepted & (1 << j) != 0
                && let (Some(h), Some(o), Some(s)) = (self.held.get_mut(j), obs.get(j), self.seen_ns.get_mut(j))
            {
                *h = *o;
                *s = stamp;
            }
        }
        self.ever_seen |= accepted;
        (accepted, invalid, implausible | bad_bones)
    }

    /// Joints of `cand` that moved faster than `max_joint_speed_mps` since last accepted.
    fn jumps(&self, obs: &Pose, cand: u32, stamp: u64, settings: &PredictorSettings) -> u32 {
        let mut implausible = 0u32;
        for j in 0..NUM_JOINTS {
            let bit = 1u32 << j;
            if cand & bit == 0 || self.ever_seen & bit == 0 {
                continue;
            }
            let (Some(o), Some(h), Some(seen)) = (obs.get(j), self.held.get(j), self.seen_ns.get(j)) else {
                continue;
            };
            let dt = stamp.saturating_sub(*seen) as f64 * 1e-9;
            let limit = settings.max_joint_speed_mps * dt + settings.jump_margin_m;
            if skeleton::dist3(o, h) > limit {
                implausible |= bit;
            }
        }
        implausible
    }

    /// Joints of `accepted` whose bone left the model's length by more than the tolerance,
    /// root first (parents precede children in joint order; a rejected joint's children are
    /// measured against its held position).
    fn bones(&self, obs: &Pose, accepted: u32, settings: &PredictorSettings, lengths: &Lengths) -> u32 {
        let tol_r = settings.bone_tolerance_rel;
        let tol_a = settings.bone_tolerance_abs_m;
        let mut accepted = accepted;
        let mut bad = 0u32;
        for j in 1..NUM_JOINTS {
            let bit = 1u32 << j;
            if accepted & bit == 0 {
                continue;
            }
            let Some(Some(p)) = PARENT.get(j).copied() else { continue };
            let parent_pos = if accepted & (1 << p) != 0 {
                obs.get(p)
            } else if self.ever_seen & (1 << p) != 0 {
                self.held.get(p)
            } else {
                None
            };
            let (Some(pp), Some(o)) = (parent_pos, obs.get(j)) else { continue };
            let want = lengths.get(j).copied().unwrap_or(0.0);
            if want <= 0.0 {
                continue;
            }
            let len = skeleton::dist3(o, pp);
            if (len - want).abs() > tol_r * want + tol_a {
                bad |= bit;
                accepted &= !bit;
            }
        }
        bad
    }
}
