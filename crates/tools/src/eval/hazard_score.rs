//! Hazard-detection scoring: the truth (contact of the true future skeleton with the robot) and
//! recall, precision, F1 and warning lead time of a sequence of flags against it.
//!
//! Input → output: per origin frame t, the flag a pipeline raised (level ≠ CLEAR, or STOP) and
//! the true future skeleton → [`HazardScore`]. Called by [`crate::eval::run_folds`].
//!
//! # Truth
//! The person's body is the 9 limb capsules of the **true** skeleton with radius
//! [`BODY_RADIUS_M`] (0.05 m: a forearm's half-thickness plus tracking slack; the head
//! as a sphere of [`HEAD_RADIUS_M`]). The robot is its link capsules swept over each frame
//! interval, approximated by the capsules at both ends of the interval and at
//! [`SWEEP_SUBSTEPS`] points between, each inflated by half the largest joint-point travel
//! between two samples (so the union covers the sweep). A frame is **in contact** when some body
//! capsule overlaps the robot in that interval. The truth for origin t is *contact within the
//! horizon*: some frame in (t, t + K] is in contact.
//!
//! # Scores
//! Frame-level: recall = TP / (TP + FN), precision = TP / (TP + FP), F1 their harmonic mean.
//! Event-level: a contact event starts at the first contact frame c of a run of contact frames;
//! its lead time is c − (start of the run of consecutive flagged frames that reaches c − 1),
//! in seconds; an event with no flag at c − 1 has lead time 0 and counts as missed.
//!
//! Cost: O(K · 10 · links · substeps) per origin for the truth. Allocation: callers' vectors.
//!
//! # Independent of the hazard stage's geometry, on purpose
//! The truth is the oracle the closed-loop figures of `forewarn cell` and the hazard-detection
//! scores of `forewarn eval` rest on, so it shares no geometry code with what it judges: it has
//! its own capsule ([`TruthCapsule`]), its own segment distance ([`truth_segment_distance`],
//! Ericson's closed form written out again) and its own vector helpers, and uses nothing of
//! [`crate::geom`], [`crate::collision`] or [`crate::shapes`]. A bug there then shows up as
//! a disagreement here instead of hiding in both. Do not replace these with the kernel's
//! (`tests/it/eval.rs` checks this one against brute-force sampling on its own).

use serde::Serialize;

use crate::skeleton::{BONES, Joint, NUM_JOINTS, Pose};

/// A point in the cell frame, m (the truth's own name for it).
type P3 = [f64; 3];

/// Radius of the body capsules of the truth, m.
pub const BODY_RADIUS_M: f64 = 0.05;
/// Radius of the head sphere of the truth, m.
pub const HEAD_RADIUS_M: f64 = 0.12;
/// The truth in one sentence (reports).
pub const HAZARD_TRUTH_DOC: &str = "contact within the horizon: some frame in (t, t+K] where a limb capsule (r = 0.05 m) or the head sphere (r = 0.12 m) of the true skeleton overlaps a robot link capsule swept over that frame interval";
/// Robot samples between two frames when sweeping.
pub const SWEEP_SUBSTEPS: usize = 2;

/// A capsule of the truth: segment a–b, radius r. Deliberately not [`crate::geom::Capsule`]
/// (module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthCapsule {
    /// One end, m.
    pub a: P3,
    /// Other end, m.
    pub b: P3,
    /// Radius, m.
    pub r: f64,
}

fn sub(a: &P3, b: &P3) -> P3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: &P3, b: &P3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn dist(a: &P3, b: &P3) -> f64 {
    let d = sub(a, b);
    dot(&d, &d).sqrt()
}

/// Exact distance between segments p1–q1 and p2–q2 (closed form, clamped parameters; Ericson,
/// *Real-Time Collision Detection* §5.1.9). The truth's own copy, deliberately not
/// [`crate::geom::dist_segment_segment`] (module doc).
pub fn truth_segment_distance(p1: &P3, q1: &P3, p2: &P3, q2: &P3) -> f64 {
    let d1 = sub(q1, p1);
    let d2 = sub(q2, p2);
    let r = sub(p1, p2);
    let a = dot(&d1, &d1);
    let e = dot(&d2, &d2);
    let f = dot(&d2, &r);
    let eps = 1e-18;
    let (s, t);
    if a <= eps && e <= eps {
        return dist(p1, p2);
    }
    if a <= eps {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = dot(&d1, &r);
        if e <= eps {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = dot(&d1, &d2);
            let denom = a * e - b * b;
            let mut s0 = if denom > eps { ((b * f - c * e) / denom).clamp(0.0, 1.0) } else { 0.0 };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    let c1 = [p1[0] + d1[0] * s, p1[1] + d1[1] * s, p1[2] + d1[2] * s];
    let c2 = [p2[0] + d2[0] * t, p2[1] + d2[1] * t, p2[2] + d2[2] * t];
    dist(&c1, &c2)
}

/// Signed distance between two capsules of the truth (negative = overlap).
pub fn truth_capsule_distance(x: &TruthCapsule, y: &TruthCapsule) -> f64 {
    truth_segment_distance(&x.a, &x.b, &y.a, &y.b) - x.r - y.r
}

/// The truth's body shapes of one pose: 9 limb capsules and the head sphere.
pub fn body_capsules(p: &Pose, out: &mut Vec<TruthCapsule>) {
    out.clear();
    for (a, b) in BONES {
        out.push(TruthCapsule { a: p[a], b: p[b], r: BODY_RADIUS_M });
    }
    let h = p[Joint::Head as usize];
    out.push(TruthCapsule { a: h, b: h, r: HEAD_RADIUS_M });
}

/// The robot's link capsules as a function of time (seconds from the start of its plan).
pub trait RobotTrack {
    /// Link capsules at time `t_s` into `out` (cleared first).
    fn links_at(&self, t_s: f64, out: &mut Vec<TruthCapsule>);
}

/// Minimum signed distance between the body `body` and the robot swept over [t0, t1].
pub fn min_distance_swept(
    body: &[TruthCapsule],
    robot: &dyn RobotTrack,
    t0: f64,
    t1: f64,
    scratch: &mut [Vec<TruthCapsule>; 2],
) -> f64 {
    let n = SWEEP_SUBSTEPS + 2;
    let mut best = f64::INFINITY;
    robot.links_at(t0, &mut scratch[0]);
    for i in 1..n {
        let t = t0 + (t1 - t0) * i as f64 / (n - 1) as f64;
        robot.links_at(t, &mut scratch[1]);
        let (prev, cur) = (&scratch[0], &scratch[1]);
        for (l0, l1) in prev.iter().zip(cur.iter()) {
            let travel = dist(&l0.a, &l1.a).max(dist(&l0.b, &l1.b));
            let inflated = TruthCapsule { a: l0.a, b: l0.b, r: l0.r + 0.5 * travel };
            let inflated1 = TruthCapsule { a: l1.a, b: l1.b, r: l1.r + 0.5 * travel };
            for c in body {
                best = best.min(truth_capsule_distance(c, &inflated)).min(truth_capsule_distance(c, &inflated1));
            }
        }
        scratch.swap(0, 1);
    }
    best
}

/// Per frame of a cycle: is the true skeleton in contact with the robot during the interval
/// ending at that frame? `t_offset_s` = robot time of frame 0; `dt_s` = frame period.
pub fn contact_frames(frames: &[Pose], robot: &dyn RobotTrack, t_offset_s: f64, dt_s: f64) -> Vec<bool> {
    let mut body = Vec::with_capacity(NUM_JOINTS + 1);
    let mut scratch = [Vec::new(), Vec::new()];
    frames
        .iter()
        .enumerate()
        .map(|(i, p)| {
            body_capsules(p, &mut body);
            let t1 = t_offset_s + i as f64 * dt_s;
            min_distance_swept(&body, robot, t1 - dt_s, t1, &mut scratch) <= 0.0
        })
        .collect()
}

/// Truth per origin: contact in (t, t + k] (frames beyond the cycle end do not count).
pub fn truth_within(contact: &[bool], k: usize) -> Vec<bool> {
    let n = contact.len();
    (0..n).map(|t| (t + 1..=(t + k).min(n.saturating_sub(1))).any(|i| contact[i])).collect()
}

/// Counts and scores of one flag sequence against the truth.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct HazardScore {
    /// Frames with truth and flag.
    pub tp: u64,
    /// Flag without truth.
    pub fp: u64,
    /// Truth without flag.
    pub fn_: u64,
    /// Neither.
    pub tn: u64,
    /// Contact events.
    pub events: u64,
    /// Events flagged in the frame before contact.
    pub events_warned: u64,
    /// Sum of event lead times, s (for the mean).
    pub lead_sum_s: f64,
    /// Lead times of the events, s (for the median), kept for merging.
    #[serde(skip)]
    pub leads: Vec<f64>,
}

impl HazardScore {
    /// Adds one cycle: `flag[t]`, `truth[t]` per origin and `contact[t]` per frame; `dt_s`.
    pub fn add_cycle(&mut self, flag: &[bool], truth: &[bool], contact: &[bool], dt_s: f64) {
        for (f, t) in flag.iter().zip(truth) {
            match (*f, *t) {
                (true, true) => self.tp += 1,
                (true, false) => self.fp += 1,
                (false, true) => self.fn_ += 1,
                (false, false) => self.tn += 1,
            }
        }
        let n = contact.len().min(flag.len());
        for c in 0..n {
            let onset = contact[c] && (c == 0 || !contact[c - 1]);
            if !onset {
                continue;
            }
            self.events += 1;
            if c == 0 || !flag[c - 1] {
                self.leads.push(0.0);
                continue;
            }
            let mut s = c - 1;
            while s > 0 && flag[s - 1] {
                s -= 1;
            }
            let lead = (c - s) as f64 * dt_s;
            self.events_warned += 1;
            self.lead_sum_s += lead;
            self.leads.push(lead);
        }
    }
    /// Merges another score.
    pub fn merge(&mut self, o: &HazardScore) {
        self.tp += o.tp;
        self.fp += o.fp;
        self.fn_ += o.fn_;
        self.tn += o.tn;
        self.events += o.events;
        self.events_warned += o.events_warned;
        self.lead_sum_s += o.lead_sum_s;
        self.leads.extend_from_slice(&o.leads);
    }
    /// TP / (TP + FN); NaN without positives.
    pub fn recall(&self) -> f64 {
        ratio(self.tp, self.tp + self.fn_)
    }
    /// TP / (TP + FP); NaN without flags.
    pub fn precision(&self) -> f64 {
        ratio(self.tp, self.tp + self.fp)
    }
    /// Harmonic mean of recall and precision.
    pub fn f1(&self) -> f64 {
        let (r, p) = (self.recall(), self.precision());
        if r + p > 0.0 { 2.0 * r * p / (r + p) } else { f64::NAN }
    }
    /// Median lead time over events (missed events count as 0), s.
    pub fn lead_time_median_s(&self) -> f64 {
        super::stats::quantile(&self.leads, 0.5)
    }
}

fn ratio(a: u64, b: u64) -> f64 {
    if b == 0 { f64::NAN } else { a as f64 / b as f64 }
}
