//! The bundled synthetic task: a repetitive screwing-assembly cycle, generated — **synthetic
//! data, never real motion capture**; every recording it makes has `synthetic = true`.
//!
//! Input → output: [`SynthSettings`] → a [`Recording`] (one [`Track`] per person, metres, cell
//! frame, z up) with the true `cycle_starts`. Called by `forewarn synth`, the demo, tests and
//! benches. Cost: O(frames × people), a few µs per frame; memory = the recording.
//!
//! # The task (cell layout of the project brief)
//! The person stands at the near edge of the workbench (top at z = 0.90) facing +y, hip near
//! (0, −0.30, 1.0). A plate is centred at (0, 0.30, 0.92) with screws at its four corners
//! (±0.12, 0.30 ± 0.10, 0.92); the screwdriver lies at the tool rest (0.35, 0.10, 0.92).
//! One cycle (≈ 12–16 s):
//! 1. wait upright, hands on the bench edge, looking towards the robot (≈ 0.8 s);
//! 2. fetch the screwdriver from the rest with the right hand;
//! 3. for each corner in turn (near-right, far-right, far-left, near-left): move above it,
//!    lower the tool onto the screw, screw (small wrist circles), lift; the left hand steadies
//!    the plate next to the corner;
//! 4. put the tool back on the rest and return to the upright pose.
//!
//! # The people
//! Each person has a height (drawn, or given) and a skeleton scaled from a 1.75 m template,
//! with fixed bone lengths. Arms are placed by two-link inverse kinematics (elbow swivel towards
//! a down-and-out pole), the torso leans forward as much as the reach needs, the head pitches
//! towards the gaze target, the hip shifts and sways a little. Key poses are joined by
//! minimum-jerk blends, so joint paths are smooth (C²) between stops.
//!
//! # Variation
//! * timing: each phase's duration × `exp(N(0, timing_variation))`, and a per-person speed
//!   factor (0.9–1.1) — a non-uniform time warp from cycle to cycle;
//! * path: via points jittered by `N(0, path_variation_m)` per axis (contact points — tool,
//!   screws — by a fifth of that);
//! * measurement noise: `N(0, noise_m)` per coordinate, added last (so measured bone lengths
//!   scatter by about `noise_m`; the true ones are fixed).
//!
//! Deterministic: the same settings and seed give the same recording on every machine (the
//! project's ChaCha8 stream, [`crate::rng`], person k on stream k; no platform-dependent
//! randomness). Person k's motion depends only on
//! the seed, k and its height.

pub mod surprise;

use crate::geom::{Vec3, add, cross, dot, lerp, norm3, scale, sub, unit_or};
use crate::recording::{ALL_VALID, Recording, Track};
use crate::rng::Rng;
use crate::skeleton::{NUM_JOINTS, Pose};

/// The direction a zero vector is normalised to.
const UP: Vec3 = [0.0, 0.0, 1.0];

/// Settings of the generator. `Default` is the bundled default (60 Hz, 9 cycles, one person).
#[derive(Debug, Clone, PartialEq)]
pub struct SynthSettings {
    /// Frame rate, Hz (any positive rate; 30, 60, 120 are typical).
    pub rate_hz: f64,
    /// Number of task cycles per person.
    pub cycles: usize,
    /// Number of people (tracks), each at the same station, as separate sessions.
    pub people: usize,
    /// Random seed.
    pub seed: u64,
    /// Measurement noise, 1-σ per coordinate, metres.
    pub noise_m: f64,
    /// Cycle-to-cycle timing variation, 1-σ of the log of each phase duration.
    pub timing_variation: f64,
    /// Cycle-to-cycle path variation, 1-σ per axis of the via points, metres.
    pub path_variation_m: f64,
    /// Body heights in metres, one per person (cycled if shorter). Empty: drawn from
    /// 1.68–1.82 m for one person, spread over 1.58–1.92 m for several.
    pub heights_m: Vec<f64>,
}

impl Default for SynthSettings {
    fn default() -> Self {
        SynthSettings {
            rate_hz: 60.0,
            cycles: 9,
            people: 1,
            seed: 1,
            noise_m: 0.002,
            timing_variation: 0.08,
            path_variation_m: 0.015,
            heights_m: Vec::new(),
        }
    }
}

/// A setting out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SynthError {
    /// The named setting is outside its range.
    #[error("synth setting `{name}` = {value}: expected {expected}")]
    Invalid {
        /// Setting name.
        name: &'static str,
        /// Its value.
        value: String,
        /// The accepted range.
        expected: &'static str,
    },
}

fn bad(name: &'static str, value: impl ToString, expected: &'static str) -> SynthError {
    SynthError::Invalid { name, value: value.to_string(), expected }
}

/// Cell layout constants (metres), shared with the demo and the hazard tests.
pub mod layout {
    use crate::skeleton::Vec3;
    /// Workbench top height.
    pub const BENCH_Z: f64 = 0.90;
    /// Plate centre.
    pub const PLATE_CENTRE: Vec3 = [0.0, 0.30, 0.92];
    /// The four screw corners in the order they are worked.
    pub const CORNERS: [Vec3; 4] = [[0.12, 0.20, 0.92], [0.12, 0.40, 0.92], [-0.12, 0.40, 0.92], [-0.12, 0.20, 0.92]];
    /// The tool rest.
    pub const TOOL_REST: Vec3 = [0.35, 0.10, 0.92];
    /// Nominal hip position of a 1.75 m person.
    pub const HIP: Vec3 = [0.0, -0.30, 1.0];
    /// Where the person looks while waiting (towards the robot).
    pub const ROBOT_LOOK: Vec3 = [0.1, 0.85, 1.15];
}

/// Generate the synthetic task.
///
/// # Errors
/// [`SynthError::Invalid`] for a rate outside (0, 10000] Hz, 0 or more than 100000 cycles,
/// 0 or more than 64 people, negative or non-finite variations, heights outside 1.2–2.3 m.
pub fn generate(s: &SynthSettings) -> Result<Recording, SynthError> {
    if !(s.rate_hz.is_finite() && s.rate_hz > 0.0 && s.rate_hz <= 10_000.0) {
        return Err(bad("rate_hz", s.rate_hz, "a rate in (0, 10000] Hz"));
    }
    if s.cycles == 0 || s.cycles > 100_000 {
        return Err(bad("cycles", s.cycles, "1 to 100000 cycles"));
    }
    if s.people == 0 || s.people > 64 {
        return Err(bad("people", s.people, "1 to 64 people"));
    }
    for (name, v) in [("noise_m", s.noise_m), ("timing_variation", s.timing_variation), ("path_variation_m", s.path_variation_m)]
    {
        if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
            return Err(bad(name, v, "a finite value in [0, 1]"));
        }
    }
    if let Some(h) = s.heights_m.iter().find(|h| !(h.is_finite() && (1.2..=2.3).contains(*h))) {
        return Err(bad("heights_m", h, "heights in 1.2–2.3 m"));
    }
    let mut people = Vec::with_capacity(s.people);
    let mut starts0 = None;
    for k in 0..s.people {
        let mut rng = Rng::with_stream(s.seed, k as u64);
        let height = if !s.heights_m.is_empty() {
            s.heights_m[k % s.heights_m.len()]
        } else if s.people == 1 {
            rng.uniform(1.68, 1.82)
        } else {
            1.58 + 0.34 * (k as f64 + rng.uniform(0.2, 0.8)) / s.people as f64
        };
        let body = Body::new(height, &mut rng);
        let (track, starts) = perform(s, &body, &mut rng, format!("p{k}"));
        if k == 0 {
            starts0 = Some(starts);
        }
        people.push(track);
    }
    // All tracks share one frame grid; pad shorter ones with invalid frames.
    let n = people.iter().map(|t| t.frames.len()).max().unwrap_or(0);
    for t in &mut people {
        while t.frames.len() < n {
            t.frames.push([[f64::NAN; 3]; NUM_JOINTS]);
            t.valid.push(0);
        }
    }
    Ok(Recording {
        source: format!("synthetic:seed={},rate={},cycles={},people={}", s.seed, s.rate_hz, s.cycles, s.people).into(),
        rate_hz: s.rate_hz,
        subject: Some(format!("synthetic-seed{}", s.seed)),
        task: Some("screwing".into()),
        synthetic: true,
        // Cycle starts of the first person; with several people each has its own timing,
        // so they are only recorded for one person.
        cycle_starts: if s.people == 1 { starts0 } else { None },
        people,
    })
}

// ---------------------------------------------------------------------------------------------
// the body

/// One person's fixed body: segment lengths from a 1.75 m template scaled to the height.
struct Body {
    hip: Vec3,
    lower_spine: f64,
    upper_spine: f64,
    neck_head: f64,
    shoulder_half: f64,
    shoulder_drop: f64,
    upper_arm: f64,
    forearm: f64,
    speed: f64,
    sway: [[(f64, f64, f64); 2]; 3],
}

impl Body {
    fn new(height: f64, rng: &mut Rng) -> Self {
        let s = height / 1.75;
        // per-person proportions vary by a few percent around the template
        let mut p = |x: f64| x * s * (1.0 + 0.03 * rng.normal().clamp(-2.0, 2.0));
        let lower_spine = p(0.16);
        let upper_spine = p(0.30);
        let neck_head = p(0.16);
        let shoulder_half = p(0.17);
        let shoulder_drop = 0.03 * s;
        let upper_arm = p(0.29);
        let forearm = p(0.25);
        let stance = [rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), 0.0];
        let hip = add([layout::HIP[0], layout::HIP[1], layout::HIP[2] * s], stance);
        let speed = rng.uniform(0.9, 1.1);
        let mut sway = [[(0.0, 0.0, 0.0); 2]; 3];
        for axis in &mut sway {
            for c in axis.iter_mut() {
                *c = (rng.uniform(0.001, 0.003), rng.uniform(0.08, 0.3), rng.uniform(0.0, std::f64::consts::TAU));
            }
        }
        Body { hip, lower_spine, upper_spine, neck_head, shoulder_half, shoulder_drop, upper_arm, forearm, speed, sway }
    }

    /// Torso and shoulders for lean θ (forward pitch), yaw ψ and hip offset.
    fn torso(&self, theta: f64, psi: f64, hip_off: Vec3, t: f64) -> (Vec3, Vec3, Vec3, Vec3, Vec3, Vec3) {
        let mut hip = add(self.hip, hip_off);
        for (a, axis) in self.sway.iter().enumerate() {
            for &(amp, f, ph) in axis {
                hip[a] += amp * (2.0 * std::f64::consts::PI * f * t + ph).sin();
            }
        }
        let fwd = [psi.sin(), psi.cos(), 0.0];
        let right = [psi.cos(), -psi.sin(), 0.0];
        let z = [0.0, 0.0, 1.0];
        let lower = add(scale(z, (0.5 * theta).cos()), scale(fwd, (0.5 * theta).sin()));
        let upper = add(scale(z, theta.cos()), scale(fwd, theta.sin()));
        let spine = add(hip, scale(lower, self.lower_spine));
        let neck = add(spine, scale(upper, self.upper_spine));
        let down = scale(upper, -self.shoulder_drop);
        let rs = add(add(neck, scale(right, self.shoulder_half)), down);
        let ls = add(add(neck, scale(right, -self.shoulder_half)), down);
        (hip, spine, neck, ls, rs, right)
    }

    /// Smallest lean that keeps both wrist targets within 92 % of arm reach.
    fn lean_for(&self, rw: Vec3, lw: Vec3, min_lean: f64) -> (f64, f64, Vec3) {
        let reach = 0.92 * (self.upper_arm + self.forearm);
        let psi = (0.25 * (rw[0] - self.hip[0]).atan2(rw[1] - self.hip[1])).clamp(-0.35, 0.35);
        let mut theta = min_lean;
        loop {
            let off = hip_offset(rw, theta);
            let (_, _, _, ls, rs, _) = self.torso(theta, psi, off, 0.0);
            if (norm3(&sub(rw, rs)) <= reach && norm3(&sub(lw, ls)) <= reach) || theta >= 0.9 {
                return (theta, psi, off);
            }
            theta += 0.01;
        }
    }
}

/// The hip shifts back as the torso leans and sideways towards the working hand.
fn hip_offset(rw: Vec3, theta: f64) -> Vec3 {
    [0.06 * rw[0].clamp(-0.4, 0.4), -0.08 * theta.sin(), -0.03 * (1.0 - theta.cos())]
}

/// Two-link IK: elbow and wrist for shoulder `s`, target `w`, lengths `a`, `b`, pole direction.
/// Bone lengths are kept exactly; an unreachable target is approached along its direction.
fn two_link(s: Vec3, w: Vec3, a: f64, b: f64, pole: Vec3) -> (Vec3, Vec3) {
    let d_vec = sub(w, s);
    let d = norm3(&d_vec).clamp((a - b).abs() + 1e-4, (a + b) * 0.9995);
    let u = unit_or(d_vec, UP);
    let cos_b = ((a * a + d * d - b * b) / (2.0 * a * d)).clamp(-1.0, 1.0);
    let sin_b = (1.0 - cos_b * cos_b).sqrt();
    let mut v = sub(pole, scale(u, dot(pole, u)));
    if norm3(&v) < 1e-9 {
        v = cross(u, [1.0, 0.0, 0.0]);
    }
    let v = unit_or(v, UP);
    let elbow = add(s, add(scale(u, a * cos_b), scale(v, a * sin_b)));
    let wrist = add(elbow, scale(unit_or(sub(add(s, scale(u, d)), elbow), UP), b));
    (elbow, wrist)
}

// ---------------------------------------------------------------------------------------------
// the timeline of key states

#[derive(Clone, Copy, Debug)]
struct Key {
    rw: Vec3,
    lw: Vec3,
    gaze: Vec3,
    theta: f64,
    psi: f64,
    hip_off: Vec3,
}

#[derive(Clone, Copy, Debug)]
struct Segment {
    t0: f64,
    dur: f64,
    from: Key,
    to: Key,
    screw: bool,
}

struct Timeline {
    segs: Vec<Segment>,
    t: f64,
    cur: Key,
}

impl Timeline {
    fn go(&mut self, dur: f64, to: Key, screw: bool) {
        self.segs.push(Segment { t0: self.t, dur, from: self.cur, to, screw });
        self.t += dur;
        self.cur = to;
    }
}

fn key(body: &Body, rw: Vec3, lw: Vec3, gaze: Vec3, min_lean: f64) -> Key {
    let (theta, psi, hip_off) = body.lean_for(rw, lw, min_lean);
    Key { rw, lw, gaze, theta, psi, hip_off }
}

/// Build all cycles' key states; returns the timeline and the cycle start times (s).
fn timeline(s: &SynthSettings, body: &Body, rng: &mut Rng) -> (Timeline, Vec<f64>) {
    let pv = s.path_variation_m;
    let cv = pv / 5.0;
    let neutral = |rng: &mut Rng| {
        let rw = add([0.20, -0.03, 0.95], rng.jitter(pv * 0.5));
        let lw = add([-0.20, -0.03, 0.95], rng.jitter(pv * 0.5));
        key(body, rw, lw, add(layout::ROBOT_LOOK, rng.jitter(pv * 3.0)), 0.0)
    };
    let start = neutral(rng);
    let mut tl = Timeline { segs: Vec::new(), t: 0.0, cur: start };
    let mut starts = Vec::with_capacity(s.cycles);
    let work_lean = 0.12;
    for _ in 0..s.cycles {
        starts.push(tl.t);
        let d = |nominal: f64, rng: &mut Rng| nominal / body.speed * (s.timing_variation * rng.normal().clamp(-3.0, 3.0)).exp();
        let here = tl.cur;
        tl.go(d(0.8, rng), here, false); // wait
        // fetch the tool
        let lw_rest = tl.cur.lw;
        let tool = layout::TOOL_REST;
        let above_tool = add(add(tool, [0.0, -0.05, 0.17]), rng.jitter(pv));
        let grasp = add(add(tool, [0.0, -0.02, 0.07]), rng.jitter(cv));
        let k = key(body, above_tool, lw_rest, tool, work_lean);
        tl.go(d(0.6, rng), k, false);
        let k = key(body, grasp, lw_rest, tool, work_lean);
        tl.go(d(0.4, rng), k, false);
        tl.go(d(0.3, rng), k, false);
        let k = key(body, above_tool, lw_rest, tool, work_lean);
        tl.go(d(0.35, rng), k, false);
        // the four corners
        for (i, c) in layout::CORNERS.iter().enumerate() {
            let above = add(add(*c, [0.0, -0.04, 0.30]), rng.jitter(pv));
            let on = add(add(*c, [0.0, -0.03, 0.20]), rng.jitter(cv));
            let rel = sub(*c, layout::PLATE_CENTRE);
            let lw = add(add(layout::PLATE_CENTRE, [-0.19 + 0.3 * rel[0], -0.05 + 0.3 * rel[1], 0.04]), rng.jitter(cv * 2.0));
            let k = key(body, above, lw, *c, work_lean);
            tl.go(d(if i == 0 { 0.6 } else { 0.5 }, rng), k, false);
            let k = key(body, on, lw, *c, work_lean);
            tl.go(d(0.3, rng), k, false);
            tl.go(d(1.2, rng), k, true);
            let k = key(body, above, lw, *c, work_lean);
            tl.go(d(0.25, rng), k, false);
        }
        // return the tool
        let above_tool = add(add(tool, [0.0, -0.05, 0.17]), rng.jitter(pv));
        let place = add(add(tool, [0.0, -0.02, 0.07]), rng.jitter(cv));
        let k = key(body, above_tool, lw_rest, tool, work_lean);
        tl.go(d(0.7, rng), k, false);
        let k = key(body, place, lw_rest, tool, work_lean);
        tl.go(d(0.35, rng), k, false);
        tl.go(d(0.25, rng), k, false);
        let k = key(body, above_tool, lw_rest, tool, work_lean);
        tl.go(d(0.3, rng), k, false);
        let n = neutral(rng);
        tl.go(d(0.7, rng), n, false);
    }
    // a short final hold so the last cycle ends at rest
    let here = tl.cur;
    tl.go(0.3, here, false);
    (tl, starts)
}

fn min_jerk(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
}

fn blend(a: &Key, b: &Key, s: f64) -> Key {
    Key {
        rw: lerp(a.rw, b.rw, s),
        lw: lerp(a.lw, b.lw, s),
        gaze: lerp(a.gaze, b.gaze, s),
        theta: a.theta + (b.theta - a.theta) * s,
        psi: a.psi + (b.psi - a.psi) * s,
        hip_off: lerp(a.hip_off, b.hip_off, s),
    }
}

/// The pose of `body` in key state `k` at time `t` (for the sway).
fn pose_of(body: &Body, k: &Key, t: f64) -> Pose {
    let (hip, spine, neck, ls, rs, right) = body.torso(k.theta, k.psi, k.hip_off, t);
    // head: pitched forward by the lean plus half the gaze depression, towards the gaze azimuth
    let eye = add(neck, [0.0, 0.0, body.neck_head]);
    let g = sub(k.gaze, eye);
    let horiz = (g[0] * g[0] + g[1] * g[1]).sqrt().max(1e-6);
    let depression = (-g[2]).atan2(horiz);
    let pitch = (0.8 * k.theta + 0.5 * depression).clamp(-0.3, 1.1);
    let az = [g[0] / horiz, g[1] / horiz, 0.0];
    let head = add(neck, scale(add(scale([0.0, 0.0, 1.0], pitch.cos()), scale(az, pitch.sin())), body.neck_head));
    let down = [0.0, 0.0, -1.0];
    let rpole = unit_or(add(add(scale(right, 0.6), down), [0.0, -0.2, 0.0]), UP);
    let lpole = unit_or(add(add(scale(right, -0.6), down), [0.0, -0.2, 0.0]), UP);
    let (re, rw) = two_link(rs, k.rw, body.upper_arm, body.forearm, rpole);
    let (le, lw) = two_link(ls, k.lw, body.upper_arm, body.forearm, lpole);
    [hip, spine, neck, head, ls, le, lw, rs, re, rw]
}

fn perform(s: &SynthSettings, body: &Body, rng: &mut Rng, name: String) -> (Track, Vec<usize>) {
    let (tl, starts_s) = timeline(s, body, rng);
    let n = (tl.t * s.rate_hz).floor() as usize + 1;
    let mut track = Track::new(name);
    track.frames.reserve(n);
    track.valid.reserve(n);
    let mut si = 0usize;
    let screw_turns_hz = 2.5;
    let screw_r = 0.006;
    for f in 0..n {
        let t = f as f64 / s.rate_hz;
        while si + 1 < tl.segs.len() && t >= tl.segs[si].t0 + tl.segs[si].dur {
            si += 1;
        }
        let seg = &tl.segs[si];
        let tau = ((t - seg.t0) / seg.dur).clamp(0.0, 1.0);
        let mut k = blend(&seg.from, &seg.to, min_jerk(tau));
        if seg.screw {
            let env = (std::f64::consts::PI * tau).sin().powi(2);
            let ph = 2.0 * std::f64::consts::PI * screw_turns_hz * (t - seg.t0);
            k.rw = add(k.rw, [screw_r * env * ph.cos(), screw_r * env * ph.sin(), -0.004 * env]);
        }
        let mut p = pose_of(body, &k, t);
        if s.noise_m > 0.0 {
            for j in p.iter_mut() {
                for v in j.iter_mut() {
                    *v += s.noise_m * rng.normal();
                }
            }
        }
        track.frames.push(p);
        track.valid.push(ALL_VALID);
    }
    let starts = starts_s.iter().map(|t| ((t * s.rate_hz).ceil() as usize).min(n - 1)).collect();
    (track, starts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::{BONES, dist3};

    #[test]
    fn same_seed_same_recording_other_seed_differs() {
        let s = SynthSettings { cycles: 2, ..Default::default() };
        let a = generate(&s).unwrap();
        let b = generate(&s).unwrap();
        assert_eq!(a, b);
        let c = generate(&SynthSettings { seed: 2, ..s }).unwrap();
        assert_ne!(a.people[0].frames, c.people[0].frames);
    }

    #[test]
    fn noiseless_bones_keep_their_length_and_cycles_last_12_to_16_s() {
        let s = SynthSettings { cycles: 6, noise_m: 0.0, rate_hz: 30.0, ..Default::default() };
        let r = generate(&s).unwrap();
        assert!(r.synthetic);
        let t = &r.people[0];
        for (b, &(p, c)) in BONES.iter().enumerate() {
            let l0 = dist3(&t.frames[0][p], &t.frames[0][c]);
            for f in &t.frames {
                let l = dist3(&f[p], &f[c]);
                assert!((l - l0).abs() < 1e-9, "bone {b}: {l} vs {l0}");
            }
        }
        let cs = r.cycle_starts.clone().unwrap();
        assert_eq!(cs.len(), 6);
        for w in cs.windows(2) {
            let dur = (w[1] - w[0]) as f64 / r.rate_hz;
            assert!((11.0..=17.0).contains(&dur), "cycle of {dur} s");
        }
    }

    #[test]
    fn the_right_hand_visits_the_tool_rest_and_all_four_corners_each_cycle() {
        let s = SynthSettings { cycles: 3, noise_m: 0.0, ..Default::default() };
        let r = generate(&s).unwrap();
        let t = &r.people[0];
        let cs = r.cycle_starts.clone().unwrap();
        for (i, &c0) in cs.iter().enumerate() {
            let c1 = cs.get(i + 1).copied().unwrap_or(t.frames.len());
            let near = |target: Vec3, up: f64| {
                let goal = add(target, [0.0, -0.03, up]);
                t.frames[c0..c1].iter().map(|f| dist3(&f[9], &goal)).fold(f64::INFINITY, f64::min)
            };
            assert!(near(layout::TOOL_REST, 0.07) < 0.04, "cycle {i} never reaches the tool");
            for c in layout::CORNERS {
                assert!(near(c, 0.20) < 0.04, "cycle {i} misses corner {c:?}");
            }
        }
    }

    #[test]
    fn joint_speeds_stay_human() {
        let s = SynthSettings { cycles: 2, noise_m: 0.0, rate_hz: 120.0, ..Default::default() };
        let r = generate(&s).unwrap();
        let t = &r.people[0];
        let mut vmax: f64 = 0.0;
        for w in t.frames.windows(2) {
            for (a, b) in w[0].iter().zip(&w[1]) {
                vmax = vmax.max(dist3(a, b) * r.rate_hz);
            }
        }
        assert!(vmax < 3.0, "fastest joint {vmax} m/s");
        assert!(vmax > 0.3, "the hands must move, fastest {vmax} m/s");
    }

    #[test]
    fn people_differ_in_size() {
        let s = SynthSettings { cycles: 1, people: 3, noise_m: 0.0, ..Default::default() };
        let r = generate(&s).unwrap();
        let heights: Vec<f64> = r.people.iter().map(|t| t.frames[0][3][2]).collect();
        assert!(heights[0] < heights[1] && heights[1] < heights[2], "{heights:?}");
        assert!(heights[2] - heights[0] > 0.1);
        assert!(r.people.iter().all(|t| t.frames.len() == r.people[0].frames.len()));
    }

    #[test]
    fn bad_settings_are_named() {
        let e = generate(&SynthSettings { rate_hz: 0.0, ..Default::default() }).unwrap_err();
        assert!(e.to_string().contains("rate_hz"));
        let e = generate(&SynthSettings { cycles: 0, ..Default::default() }).unwrap_err();
        assert!(e.to_string().contains("cycles"));
    }
}
