//! Surprise motions for the closed-loop tests: people doing what no model was fitted on.
//! **Everything here is synthetic** (generated or edited motion, never real capture); every
//! recording it makes has `synthetic = true`.
//!
//! Input → output:
//! * [`sudden_reach`]: a pose sequence (any recording, in the cell frame), an onset frame and
//!   the robot's link capsules per frame → the same sequence in which, from the onset on, the
//!   person leaves their motion and reaches for the robot at [`SuddenReach::speed_mps`];
//! * [`other_motion`]: [`OtherSettings`] → a [`Recording`] of **walking** along the bench edge
//!   or **turning** on the spot (motions the shared data has no clips of).
//!
//! Called by `forewarn cell --sudden-reach`, `forewarn synth --sudden-reach` and
//! `forewarn synth --motion walking|turning`, and the tests. Cost: O(frames × links); allocates
//! the output.
//!
//! # The sudden reach, exactly
//! 1. **Onset** ([`pick_onset`]): a frame drawn uniformly (the first draw of the caller's seed's
//!    stream, [`crate::rng`]) from `[earliest_s, duration − latest_before_end_s]` of the sequence (the middle
//!    frame when that range is empty).
//! 2. **Hand**: of the two hands, the one nearest (capsule surface distance) to a robot link at
//!    the onset; links attached to the fixed base (frame 0) do not count.
//! 3. **Hand path**: from its onset position the hand moves in a straight line toward the
//!    closest point of the axis of the link nearest to it **at that frame** (re-aimed every
//!    frame: it chases the robot), at `speed_mps` (2 m/s by default, the ISO 13855 approach
//!    speed), for `duration_s`; when the point is closer than one frame's travel it lands on
//!    it. After `duration_s` the hand holds its last position.
//! 4. **Body**: every other joint keeps its pose of the onset frame (the person stops doing the
//!    task), translated as a whole by the smallest offset that keeps the reaching shoulder within
//!    `reach_fraction` × (upper arm + forearm) of the hand: the arm extends first and the body
//!    follows. The offset only grows, along the shoulder → hand direction, so the body moves no
//!    faster than the hand. A whole-body translation keeps every bone length exactly.
//! 5. **Elbow**: two-link inverse kinematics between the shoulder and the hand with the
//!    person's upper-arm and forearm lengths of the onset frame, bent toward the side the elbow
//!    was on at the onset. So every bone length stays as recorded and no joint moves faster than
//!    about the hand: the input validator passes the motion, and it is the forecast that is
//!    tested.
//! 6. **Return** (only with [`SuddenReach::return_s`], used by `forewarn synth`): after the
//!    chase the pose blends back to the recording over `return_s` (minimum-jerk weight on every
//!    joint position, the elbow re-solved with its lengths); bones other than the arm shorten by
//!    a few per cent at most during the blend. Without it (`forewarn cell`) the reached pose is
//!    held to the end of the clip.
//!
//! The robot positions used are the caller's (for `cell`, the robot running its plan
//! unobstructed, the same for every pipeline); the robot of the closed loop may be elsewhere.
//!
//! # Walking and turning ([`other_motion`])
//! A 10-joint skeleton scaled from a 1.75 m template (height drawn in 1.65–1.85 m), upright
//! torso, arms hanging with a pendulum swing, 2 mm measurement noise:
//! * **walking**: standing at (−0.9, −0.30) facing the bench (+y), a quarter turn, along the
//!   bench edge to (+0.9, −0.30) at about 1.1 m/s (arm swing at the step frequency, 1.8 Hz, hip
//!   bob 2 cm), a half turn on the spot in 0.8 s, back, and a quarter turn to face the bench
//!   again; one cycle = there and back;
//! * **turning**: standing at (0, −0.30), a full turn to the left in about 2.5 s and back to the
//!   right, arms swinging a little; one cycle = left and right.
//!
//! Each cycle's timing varies by `exp(N(0, 0.08))`, like the screwing task's phases.

use crate::geom::{Vec3, add, closest_point_segment, cross, dot, norm3, scale, sub};
use crate::recording::{ALL_VALID, Recording, Track};
use crate::robot::Capsule;
use crate::skeleton::{Joint, Pose};

/// Settings of the sudden reach.
#[derive(Debug, Clone, PartialEq)]
pub struct SuddenReach {
    /// Hand speed, m/s.
    pub speed_mps: f64,
    /// How long the hand chases the robot, s.
    pub duration_s: f64,
    /// Earliest onset after the start of the sequence, s.
    pub earliest_s: f64,
    /// Latest onset before the end of the sequence, s.
    pub latest_before_end_s: f64,
    /// Largest shoulder–hand distance as a share of upper arm + forearm.
    pub reach_fraction: f64,
    /// After the chase, return to the recorded motion over this long, s (`None`: hold the
    /// reached pose to the end).
    pub return_s: Option<f64>,
    /// A launch from rest: the person stands still for this long before the onset (the pose
    /// of the frame that long before it, held; as far as the sequence allows), s; 0: the
    /// recorded motion up to the onset.
    pub rest_s: f64,
}

impl Default for SuddenReach {
    fn default() -> Self {
        Self {
            speed_mps: 2.0,
            duration_s: 1.0,
            earliest_s: 0.3,
            latest_before_end_s: 0.5,
            reach_fraction: 0.95,
            return_s: None,
            rest_s: 0.0,
        }
    }
}

/// A setting out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SurpriseError {
    /// The named setting is outside its range.
    #[error("surprise setting `{name}` = {value}: expected {expected}")]
    Invalid {
        /// Setting.
        name: &'static str,
        /// Value.
        value: String,
        /// What is allowed.
        expected: &'static str,
    },
}

fn bad(name: &'static str, value: impl ToString, expected: &'static str) -> SurpriseError {
    SurpriseError::Invalid { name, value: value.to_string(), expected }
}

impl SuddenReach {
    /// Checks the ranges.
    ///
    /// # Errors
    /// [`SurpriseError::Invalid`] naming the setting.
    pub fn validate(&self) -> Result<(), SurpriseError> {
        if !(self.speed_mps.is_finite() && self.speed_mps > 0.0 && self.speed_mps <= 10.0) {
            return Err(bad("speed_mps", self.speed_mps, "a speed in (0, 10] m/s"));
        }
        for (n, v) in [
            ("duration_s", self.duration_s),
            ("earliest_s", self.earliest_s),
            ("latest_before_end_s", self.latest_before_end_s),
            ("rest_s", self.rest_s),
        ] {
            if !(v.is_finite() && (0.0..=3600.0).contains(&v)) {
                return Err(bad(n, v, "a time in [0, 3600] s"));
            }
        }
        if !(self.reach_fraction.is_finite() && self.reach_fraction > 0.5 && self.reach_fraction < 1.0) {
            return Err(bad("reach_fraction", self.reach_fraction, "a share in (0.5, 1)"));
        }
        if let Some(r) = self.return_s
            && !(r.is_finite() && r > 0.0 && r <= 60.0)
        {
            return Err(bad("return_s", r, "a time in (0, 60] s"));
        }
        Ok(())
    }
}

/// The onset frame of a sudden reach in a sequence of `n` frames at `rate_hz` (module doc, 1).
pub fn pick_onset(n: usize, rate_hz: f64, seed: u64, s: &SuddenReach) -> usize {
    if n == 0 {
        return 0;
    }
    let lo = (s.earliest_s * rate_hz).ceil() as usize;
    let hi = (n as f64 - 1.0 - s.latest_before_end_s * rate_hz).floor();
    if !(hi >= lo as f64) {
        return n / 2;
    }
    let hi = hi as usize;
    let u = crate::rng::Rng::new(seed).unit();
    lo + ((u * (hi - lo + 1) as f64) as usize).min(hi - lo)
}

/// Nearest moving link (frame ≥ 1) to `p`: (surface distance, closest axis point).
fn nearest_link(p: &Vec3, links: &[Capsule], movable: &[bool]) -> Option<(f64, Vec3)> {
    let mut best: Option<(f64, Vec3)> = None;
    for (c, &m) in links.iter().zip(movable) {
        if !m {
            continue;
        }
        let q = closest_point_segment(p, &c.a, &c.b);
        let d = norm3(&sub(*p, q)) - c.r;
        if best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, q));
        }
    }
    best
}

/// Elbow of a two-link arm from shoulder `s` to hand `h` (lengths `a`, `b`), bent toward `pole`
/// (a point the elbow should lie toward). Keeps both lengths exactly when `|h − s| ≤ a + b`.
fn elbow(s: &Vec3, h: &Vec3, a: f64, b: f64, pole: &Vec3) -> Vec3 {
    let d_vec = sub(*h, *s);
    let d = norm3(&d_vec).clamp((a - b).abs() + 1e-6, a + b);
    let u = if norm3(&d_vec) > 1e-12 { scale(d_vec, 1.0 / norm3(&d_vec)) } else { [0.0, 0.0, -1.0] };
    let cos_b = ((a * a + d * d - b * b) / (2.0 * a * d)).clamp(-1.0, 1.0);
    let sin_b = (1.0 - cos_b * cos_b).sqrt();
    let pv = sub(*pole, *s);
    let mut v = sub(pv, scale(u, dot(pv, u)));
    if norm3(&v) < 1e-9 {
        v = cross(u, [0.0, 0.0, 1.0]);
        if norm3(&v) < 1e-9 {
            v = [1.0, 0.0, 0.0];
        }
    }
    let v = scale(v, 1.0 / norm3(&v));
    add(*s, add(scale(u, a * cos_b), scale(v, a * sin_b)))
}

/// Which robot links move with the joints (frame ≥ 1), for [`sudden_reach`].
pub fn movable_links(model: &crate::robot::RobotModel) -> Vec<bool> {
    model.links.iter().map(|l| l.frame >= 1).collect()
}

/// Applies a sudden reach (module doc) from frame `onset` on. `links_at(i, out)` writes the
/// robot's link capsules at frame i into `out`; `movable[l]` says which links count.
/// Frames before the onset are returned unchanged, except with [`SuddenReach::rest_s`]: from
/// `rest_s` before the onset the pose there is held, and the reach starts from it (a launch
/// from rest).
pub fn sudden_reach(
    frames: &[Pose],
    rate_hz: f64,
    onset: usize,
    movable: &[bool],
    mut links_at: impl FnMut(usize, &mut Vec<Capsule>),
    s: &SuddenReach,
) -> Vec<Pose> {
    if onset >= frames.len() || !(rate_hz > 0.0) {
        return frames.to_vec();
    }
    // A launch from rest: the pose `rest_s` before the onset held up to it, the reach from there.
    let rest = if s.rest_s.is_finite() { ((s.rest_s * rate_hz).round() as usize).min(onset) } else { 0 };
    let held: Vec<Pose>;
    let frames = if rest > 0 {
        let mut v = frames.to_vec();
        let p = v[onset - rest];
        for q in &mut v[onset - rest..=onset] {
            *q = p;
        }
        held = v;
        &held[..]
    } else {
        frames
    };
    let mut out = frames.to_vec();
    let mut links = Vec::new();
    links_at(onset, &mut links);
    let p0 = frames[onset];
    let arms = [
        (Joint::LShoulder as usize, Joint::LElbow as usize, Joint::LHand as usize),
        (Joint::RShoulder as usize, Joint::RElbow as usize, Joint::RHand as usize),
    ];
    let dist = |h: usize| nearest_link(&p0[h], &links, movable).map_or(f64::INFINITY, |x| x.0);
    let (sh, el, ha) = if dist(arms[0].2) < dist(arms[1].2) { arms[0] } else { arms[1] };
    let a = norm3(&sub(p0[el], p0[sh]));
    let b = norm3(&sub(p0[ha], p0[el]));
    let reach = s.reach_fraction * (a + b);
    // The elbow stays on the side it was on: the pole is its onset offset from the shoulder.
    let pole_off = sub(p0[el], p0[sh]);
    let step = s.speed_mps / rate_hz;
    let chase = (s.duration_s * rate_hz).round() as usize;
    let back = s.return_s.map(|r| ((r * rate_hz).round() as usize).max(1));
    let mut hand = p0[ha];
    let mut offset = [0.0; 3];
    for (k, dst) in out.iter_mut().enumerate().skip(onset + 1) {
        if k - onset <= chase {
            links_at(k, &mut links);
            if let Some((_, target)) = nearest_link(&hand, &links, movable) {
                let to = sub(target, hand);
                let d = norm3(&to);
                hand = if d <= step { target } else { add(hand, scale(to, step / d)) };
            }
        }
        let shoulder = add(p0[sh], offset);
        let sh_to_hand = sub(hand, shoulder);
        let d = norm3(&sh_to_hand);
        if d > reach {
            offset = add(offset, scale(sh_to_hand, (d - reach) / d));
        }
        let mut p = p0;
        for q in p.iter_mut() {
            *q = add(*q, offset);
        }
        let shoulder = p[sh];
        p[ha] = hand;
        p[el] = elbow(&shoulder, &hand, a, b, &add(shoulder, pole_off));
        // The return: a minimum-jerk blend from the reached pose back to the recording.
        if let Some(back) = back
            && k - onset > chase
        {
            let w = (k - onset - chase) as f64 / back as f64;
            if w >= 1.0 {
                break;
            }
            let w = w * w * w * (10.0 - 15.0 * w + 6.0 * w * w);
            let rec = frames[k];
            for (q, r) in p.iter_mut().zip(rec.iter()) {
                *q = add(*q, scale(sub(*r, *q), w));
            }
            let (s2, h2) = (p[sh], p[ha]);
            let pole = add(s2, sub(rec[el], rec[sh]));
            p[el] = elbow(&s2, &h2, a, b, &pole);
        }
        *dst = p;
    }
    out
}

/// Which other motion to generate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OtherMotion {
    /// Walking along the bench edge and back.
    Walking,
    /// Turning on the spot, left then right.
    Turning,
}

impl OtherMotion {
    /// Task name in the recording.
    pub fn name(self) -> &'static str {
        match self {
            OtherMotion::Walking => "walking",
            OtherMotion::Turning => "turning",
        }
    }
}

/// Settings of [`other_motion`].
#[derive(Debug, Clone, PartialEq)]
pub struct OtherSettings {
    /// Which motion.
    pub motion: OtherMotion,
    /// Frame rate, Hz.
    pub rate_hz: f64,
    /// Cycles (there and back; left and right).
    pub cycles: usize,
    /// Random seed.
    pub seed: u64,
    /// Measurement noise, 1-σ per coordinate, m.
    pub noise_m: f64,
}

impl Default for OtherSettings {
    fn default() -> Self {
        Self { motion: OtherMotion::Walking, rate_hz: 60.0, cycles: 4, seed: 1, noise_m: 0.002 }
    }
}

/// The pose of an upright person: hip at `hip`, heading `psi` (0 = facing +y), arm swing
/// angles (rad, forward positive) `swing_l`, `swing_r`, height scale `k`.
fn upright(hip: Vec3, psi: f64, swing_l: f64, swing_r: f64, k: f64) -> Pose {
    let fwd = [psi.sin(), psi.cos(), 0.0];
    let right = [psi.cos(), -psi.sin(), 0.0];
    let z = [0.0, 0.0, 1.0];
    let spine = add(hip, scale(z, 0.16 * k));
    let neck = add(spine, scale(z, 0.30 * k));
    let head = add(neck, scale(z, 0.16 * k));
    let drop = scale(z, -0.03 * k);
    let rs = add(add(neck, scale(right, 0.17 * k)), drop);
    let ls = add(add(neck, scale(right, -0.17 * k)), drop);
    let arm = |s: Vec3, phi: f64| {
        let e = add(s, add(scale(fwd, 0.29 * k * phi.sin()), scale(z, -0.29 * k * phi.cos())));
        let f = phi + 0.35;
        let h = add(e, add(scale(fwd, 0.25 * k * f.sin()), scale(z, -0.25 * k * f.cos())));
        (e, h)
    };
    let (le, lh) = arm(ls, swing_l);
    let (re, rh) = arm(rs, swing_r);
    [hip, spine, neck, head, ls, le, lh, rs, re, rh]
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
}

/// Generates walking or turning (module doc).
///
/// # Errors
/// [`SurpriseError::Invalid`] for a rate outside (0, 10000] Hz, 0 or more than 10000 cycles,
/// noise outside [0, 0.1] m.
pub fn other_motion(s: &OtherSettings) -> Result<Recording, SurpriseError> {
    if !(s.rate_hz.is_finite() && s.rate_hz > 0.0 && s.rate_hz <= 10_000.0) {
        return Err(bad("rate_hz", s.rate_hz, "a rate in (0, 10000] Hz"));
    }
    if s.cycles == 0 || s.cycles > 10_000 {
        return Err(bad("cycles", s.cycles, "1 to 10000 cycles"));
    }
    if !(s.noise_m.is_finite() && (0.0..=0.1).contains(&s.noise_m)) {
        return Err(bad("noise_m", s.noise_m, "a noise in [0, 0.1] m"));
    }
    // stream 1 + motion of the seed: the walking and the turning person are not the same draws
    let mut rng = crate::rng::Rng::with_stream(s.seed, 1 + s.motion as u64);
    let height = rng.uniform(1.65, 1.85);
    let k = height / 1.75;
    let hip_z = 1.0 * k;
    let dt = 1.0 / s.rate_hz;
    // Each phase: (duration, start state, end state); state = (x, heading, walking?).
    struct Phase {
        dur: f64,
        x0: f64,
        x1: f64,
        psi0: f64,
        psi1: f64,
        walking: bool,
    }
    let half = std::f64::consts::FRAC_PI_2;
    let mut phases = Vec::new();
    let mut starts_t = Vec::new();
    let mut t_total = 0.0;
    for _ in 0..s.cycles {
        starts_t.push(t_total);
        let warp = (0.08 * rng.normal().clamp(-3.0, 3.0)).exp();
        let cycle: Vec<Phase> = match s.motion {
            OtherMotion::Walking => vec![
                Phase { dur: 0.5 * warp, x0: -0.9, x1: -0.9, psi0: 0.0, psi1: 0.0, walking: false },
                Phase { dur: 0.6 * warp, x0: -0.9, x1: -0.9, psi0: 0.0, psi1: half, walking: false },
                Phase { dur: 1.65 * warp, x0: -0.9, x1: 0.9, psi0: half, psi1: half, walking: true },
                Phase { dur: 0.8 * warp, x0: 0.9, x1: 0.9, psi0: half, psi1: -half, walking: false },
                Phase { dur: 1.65 * warp, x0: 0.9, x1: -0.9, psi0: -half, psi1: -half, walking: true },
                Phase { dur: 0.6 * warp, x0: -0.9, x1: -0.9, psi0: -half, psi1: 0.0, walking: false },
            ],
            OtherMotion::Turning => vec![
                Phase { dur: 0.5 * warp, x0: 0.0, x1: 0.0, psi0: 0.0, psi1: 0.0, walking: false },
                Phase { dur: 2.5 * warp, x0: 0.0, x1: 0.0, psi0: 0.0, psi1: -4.0 * half, walking: false },
                Phase { dur: 0.5 * warp, x0: 0.0, x1: 0.0, psi0: -4.0 * half, psi1: -4.0 * half, walking: false },
                Phase { dur: 2.5 * warp, x0: 0.0, x1: 0.0, psi0: -4.0 * half, psi1: 0.0, walking: false },
            ],
        };
        for p in cycle {
            t_total += p.dur;
            phases.push(p);
        }
    }
    let n = (t_total * s.rate_hz).floor() as usize + 1;
    let mut track = Track::new("p0".to_string());
    let mut pi = 0usize;
    let mut t0 = 0.0;
    let step_hz = 1.8;
    for f in 0..n {
        let t = f as f64 * dt;
        while pi + 1 < phases.len() && t >= t0 + phases[pi].dur {
            t0 += phases[pi].dur;
            pi += 1;
        }
        let p = &phases[pi];
        let u = ((t - t0) / p.dur).clamp(0.0, 1.0);
        // Walking moves at constant speed between the ends (smoothed over the first and last
        // tenth); turning and standing use minimum-jerk blends.
        let x = if p.walking {
            let v = u.clamp(0.0, 1.0);
            p.x0 + (p.x1 - p.x0) * (0.9 * v + 0.1 * smoothstep(v))
        } else {
            p.x0 + (p.x1 - p.x0) * smoothstep(u)
        };
        let psi = p.psi0 + (p.psi1 - p.psi0) * smoothstep(u);
        // The swing and the bob fade in and out over the first and last fifth of a walk.
        let env = if p.walking { smoothstep(u / 0.2).min(smoothstep((1.0 - u) / 0.2)) } else { 0.0 };
        let (amp, bob) = (0.06 + 0.24 * env, 0.02 * env);
        let ph = 2.0 * std::f64::consts::PI * step_hz * t;
        let hip = [x, -0.30, hip_z + bob * (2.0 * ph).cos()];
        let mut pose = upright(hip, psi, amp * ph.sin(), -amp * ph.sin(), k);
        if s.noise_m > 0.0 {
            for j in pose.iter_mut() {
                for v in j.iter_mut() {
                    *v += s.noise_m * rng.normal();
                }
            }
        }
        track.frames.push(pose);
        track.valid.push(ALL_VALID);
    }
    let starts = starts_t.iter().map(|t| ((t * s.rate_hz).ceil() as usize).min(n - 1)).collect();
    Ok(Recording {
        source: format!("synthetic:{}:seed={},rate={},cycles={}", s.motion.name(), s.seed, s.rate_hz, s.cycles).into(),
        rate_hz: s.rate_hz,
        subject: Some(format!("synthetic-seed{}", s.seed)),
        task: Some(s.motion.name().to_string()),
        synthetic: true,
        cycle_starts: Some(starts),
        people: vec![track],
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::{BONES, NUM_JOINTS, dist3};

    fn standing() -> Vec<Pose> {
        let p = upright([0.0, -0.3, 1.0], 0.0, 0.0, 0.0, 1.0);
        vec![p; 120]
    }

    /// One static link: a capsule 0.8 m in front of the person at bench height.
    fn link(_i: usize, out: &mut Vec<Capsule>) {
        out.clear();
        out.push(Capsule { a: [-0.3, 0.5, 1.0], b: [0.3, 0.5, 1.0], r: 0.05 });
    }

    #[test]
    fn the_hand_reaches_the_robot_at_the_set_speed_with_bone_lengths_kept() {
        let frames = standing();
        let s = SuddenReach::default();
        let out = sudden_reach(&frames, 60.0, 30, &[true], link, &s);
        assert_eq!(out[..31], frames[..31], "nothing changes up to the onset");
        let h = Joint::RHand as usize;
        let lh = Joint::LHand as usize;
        // The right hand (the nearer one, by symmetry the first found at equal distance is
        // either) moves at 2 m/s until it is on the link's axis.
        let moved = if dist3(&out[31][h], &frames[31][h]) > 1e-9 { h } else { lh };
        let v = dist3(&out[31][moved], &out[30][moved]) * 60.0;
        assert!((v - 2.0).abs() < 1e-9, "hand speed {v}");
        let last = out[119][moved];
        assert!((last[1] - 0.5).abs() < 1e-9 && (last[2] - 1.0).abs() < 1e-9, "{last:?}");
        for f in &out {
            for (b, &(p, c)) in BONES.iter().enumerate() {
                let l0 = dist3(&frames[0][p], &frames[0][c]);
                assert!((dist3(&f[p], &f[c]) - l0).abs() < 1e-9, "bone {b}");
            }
        }
        // No joint moves faster than the hand (plus the elbow's swing).
        for w in out.windows(2) {
            for j in 0..NUM_JOINTS {
                assert!(dist3(&w[0][j], &w[1][j]) * 60.0 <= 2.0 * 1.5, "joint {j}");
            }
        }
    }

    #[test]
    fn a_launch_from_rest_holds_the_pose_then_reaches_at_the_set_speed() {
        // a person swaying along x: the recorded motion does not stand still by itself
        let frames: Vec<Pose> =
            (0..120).map(|k| upright([0.1 * (k as f64 * 0.2).sin(), -0.3, 1.0], 0.0, 0.0, 0.0, 1.0)).collect();
        let s = SuddenReach { rest_s: 0.5, ..SuddenReach::default() };
        let out = sudden_reach(&frames, 60.0, 60, &[true], link, &s);
        assert_eq!(out[..30], frames[..30], "nothing changes before the rest");
        assert!(out[30..=60].iter().all(|p| *p == frames[30]), "the pose 0.5 s before the onset held up to it");
        let h = Joint::RHand as usize;
        let lh = Joint::LHand as usize;
        let moved = if dist3(&out[61][h], &out[60][h]) > 1e-9 { h } else { lh };
        let v = dist3(&out[61][moved], &out[60][moved]) * 60.0;
        assert!((v - 2.0).abs() < 1e-9, "launched from rest at 2 m/s: {v}");
        assert!(SuddenReach { rest_s: -1.0, ..s }.validate().unwrap_err().to_string().contains("rest_s"));
    }

    #[test]
    fn onsets_fall_in_the_allowed_range_and_depend_on_the_seed() {
        let s = SuddenReach::default();
        let mut seen = std::collections::BTreeSet::new();
        for seed in 0..50 {
            let o = pick_onset(300, 30.0, seed, &s);
            assert!((9..=284).contains(&o), "{o}");
            seen.insert(o);
        }
        assert!(seen.len() > 20);
        assert_eq!(pick_onset(10, 30.0, 1, &s), 5);
        assert!(SuddenReach { speed_mps: 0.0, ..s }.validate().unwrap_err().to_string().contains("speed_mps"));
    }

    #[test]
    fn walking_and_turning_are_synthetic_with_fixed_bones_and_human_speeds() {
        for motion in [OtherMotion::Walking, OtherMotion::Turning] {
            let r = other_motion(&OtherSettings { motion, noise_m: 0.0, cycles: 2, ..Default::default() }).unwrap();
            assert!(r.synthetic);
            assert_eq!(r.task.as_deref(), Some(motion.name()));
            assert_eq!(r.cycle_starts.as_ref().map(|c| c.len()), Some(2));
            let t = &r.people[0];
            for (b, &(p, c)) in BONES.iter().enumerate() {
                let l0 = dist3(&t.frames[0][p], &t.frames[0][c]);
                assert!(t.frames.iter().all(|f| (dist3(&f[p], &f[c]) - l0).abs() < 1e-9), "{motion:?} bone {b}");
            }
            let vmax = t
                .frames
                .windows(2)
                .flat_map(|w| (0..NUM_JOINTS).map(move |j| dist3(&w[0][j], &w[1][j]) * 60.0))
                .fold(0.0, f64::max);
            assert!(vmax > 0.5 && vmax < 4.0, "{motion:?}: fastest joint {vmax} m/s");
        }
        let a = other_motion(&OtherSettings::default()).unwrap();
        assert_eq!(a, other_motion(&OtherSettings::default()).unwrap());
        assert!(other_motion(&OtherSettings { cycles: 0, ..Default::default() }).is_err());
    }
}
