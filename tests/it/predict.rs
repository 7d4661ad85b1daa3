//! Behaviour of the online predictor on generated recordings: every bad-input case, accuracy
//! against holding the pose, fast vs exact phase agreement.

use crate::testkit::{self, Motion};
use forewarn::forecast::Forecast;
use forewarn::model::Model;
use forewarn::predict::{Anchor, BackTransform, PhaseMode, Predictor, PredictorMethod, PredictorSettings};
use forewarn::skeleton::{self, NUM_JOINTS};
use forewarn::wire::{PoseFrame, reason};

const RATE: f64 = 30.0;
const T0: u64 = 5_000_000_000;

fn model() -> Model {
    // 3 s cycle, l = 2 s, k = 0.5 s at 30 Hz: small enough for debug-build tests
    testkit::task_model(RATE, 3.0, 2.0, 0.5)
}

fn held_out(seed: u64, cycles: usize) -> Motion {
    testkit::motion(RATE, 3.0, cycles, 0.1, 0.05, 0.002, seed)
}

fn predictor(m: &Model, mode: PhaseMode) -> Predictor {
    let s = PredictorSettings { phase_mode: mode, ..PredictorSettings::default() };
    Predictor::new(m, &s).unwrap()
}

/// Feed frames, each processed at its own stamp; returns the last forecast (cloned).
fn feed(p: &mut Predictor, frames: &[PoseFrame]) -> Forecast {
    for f in frames {
        p.step(f, f.stamp_ns);
    }
    p.forecast().clone()
}

fn has(f: &Forecast, bits: u32) -> bool {
    f.reasons & bits == bits
}

fn warm(m: &Model, mode: PhaseMode, mo: &Motion, n: usize) -> (Predictor, Vec<PoseFrame>) {
    let fr = testkit::frames(&mo.poses, RATE, 1, T0);
    let mut p = predictor(m, mode);
    feed(&mut p, &fr[..n]);
    (p, fr)
}

#[test]
fn warm_up_is_conservative_until_the_window_is_full_then_model_forecasts_follow() {
    let m = model();
    let mo = held_out(11, 3);
    let fr = testkit::frames(&mo.poses, RATE, 1, T0);
    let mut p = predictor(&m, PhaseMode::Fast);
    for (i, f) in fr.iter().enumerate().take(m.window + 20) {
        let out = p.step(f, f.stamp_ns);
        if i + 1 < m.window {
            assert!(has(out, reason::WARMING_UP | reason::CONSERVATIVE_FORECAST), "frame {i}");
            assert_eq!(out.steps, m.horizon);
            // conservative: held pose, tracking σ, reach bound growing at 2 m/s
            let last = out.steps - 1;
            assert_eq!(out.positions[last], out.current);
            let want = 2.0 * (last + 1) as f64 / RATE;
            assert!((out.sigma[last][9] - 0.01).abs() < 1e-9, "σ {}", out.sigma[last][9]);
            assert!((out.reach[last][9] - want).abs() < 1e-9, "reach {} vs {want}", out.reach[last][9]);
        }
    }
    let out = p.forecast();
    assert_eq!(out.reasons & (reason::WARMING_UP | reason::CONSERVATIVE_FORECAST), 0, "{:#x}", out.reasons);
    assert!(p.counters().predictions >= 15);
}

/// Mean SEE at the last forecast step against the true pose k frames later, for the model
/// and for holding the current pose, over the non-conservative frames after warm-up.
fn accuracy(m: &Model, settings: &PredictorSettings, mo: &Motion) -> (f64, f64, usize) {
    let fr = testkit::frames(&mo.poses, RATE, 1, T0);
    let mut p = Predictor::new(m, settings).unwrap();
    let k = m.horizon;
    let (mut e_model, mut e_hold, mut n) = (0.0, 0.0, 0usize);
    for (i, f) in fr.iter().enumerate() {
        let out = p.step(f, f.stamp_ns);
        let Some(truth) = mo.poses.get(i + k) else { break };
        if i < m.window + 30 || out.reasons & reason::CONSERVATIVE_FORECAST != 0 {
            continue;
        }
        e_model += skeleton::see(&out.positions[k - 1], truth);
        e_hold += skeleton::see(&out.current, truth);
        n += 1;
    }
    (e_model / n as f64, e_hold / n as f64, n)
}

#[test]
fn forecast_beats_holding_the_pose_on_held_out_cycles_in_every_variant() {
    let m = model();
    let mo = held_out(23, 6);
    for mode in [PhaseMode::Fast, PhaseMode::Exact] {
        for bt in [BackTransform::Faithful, BackTransform::Normalized] {
            for anchor in [Anchor::Offset, Anchor::Hip] {
                let s = PredictorSettings { phase_mode: mode, back_transform: bt, anchor, ..PredictorSettings::default() };
                let (em, eh, n) = accuracy(&m, &s, &mo);
                assert!(n > 300, "{mode:?} {bt:?} {anchor:?}: only {n} model forecasts");
                assert!(em < 0.6 * eh, "{mode:?} {bt:?} {anchor:?}: SEE at k {em:.3} m vs hold {eh:.3} m");
            }
        }
    }
}

/// Fast vs exact phase on generated recordings of eight held-out people (seeds): the banded
/// matcher picks the exact matcher's model (±1) in ≥ 95.5 % of the pooled frames and ≥ 94 % of
/// any one person's, and where the two differ its match is (nearly) as good by the exact
/// matcher's own cost in ≥ 95 %. (The disagreements are the re-localisations: 5–13 per person,
/// up to 21 frames apart for a few frames each. Measured per seed: 95.0–98.4 % within one
/// model, 95.7–100 % near optimal; the bounds hold across people, not one tuned seed.)
#[test]
#[cfg(feature = "tools")] // the agreement count is evaluation code (eval::agreement)
fn fast_and_exact_phase_pick_the_same_model_on_a_generated_recording() {
    let m = model();
    let s = forewarn::phase::PhaseSettings::for_model(&m, PhaseMode::Fast);
    let (mut frames_all, mut within_all) = (0usize, 0usize);
    for seed in [31, 1, 2, 3, 4, 5, 6, 7] {
        let mo = held_out(seed, 8);
        let frames: Vec<_> = mo.poses.iter().map(forewarn::skeleton::flat_angles).collect();
        let a = forewarn::eval::agreement::agreement(&m, &s, &frames).unwrap();
        assert!(a.frames > 500, "seed {seed}: {a:?}");
        assert!(a.fraction_within_one >= 0.94, "seed {seed}: {a:?}");
        // where the two differ, the fast match is (nearly) as good by the exact matcher's own cost
        assert!(a.fraction_near_optimal >= 0.95, "seed {seed}: {a:?}");
        frames_all += a.frames;
        within_all += a.within_one_model;
    }
    let pooled = within_all as f64 / frames_all as f64;
    assert!(pooled >= 0.955, "pooled within one model {pooled:.4} over {frames_all} frames");
}

#[test]
#[cfg(feature = "tools")] // the agreement count is evaluation code (eval::agreement)
fn fast_and_exact_phase_agree_at_the_paper_rate_and_window() {
    // 60 Hz, l = 4 s, k = 1 s, a 6 s cycle with a 0.9 s static hold; ±15 % speed between
    // cycles; three streams (seeds)
    let m = testkit::task_model(60.0, 6.0, 4.0, 1.0);
    let s = forewarn::phase::PhaseSettings::for_model(&m, PhaseMode::Fast);
    for seed in [3u64, 4, 5] {
        let mo = testkit::motion(60.0, 6.0, 6, 0.15, 0.05, 0.002, seed);
        let frames: Vec<_> = mo.poses.iter().map(forewarn::skeleton::flat_angles).collect();
        let a = forewarn::eval::agreement::agreement(&m, &s, &frames).unwrap();
        assert!(a.frames > 1500, "{a:?}");
        // the 0.9 s static hold matches a whole stretch of the reference equally well, so the
        // ±1-model count is loose there; the exact criterion is not
        assert!(a.fraction_within_one_excluding_end >= 0.98, "seed {seed}: {a:?}");
        assert!(a.fraction_within_one >= 0.975, "seed {seed}: {a:?}");
        assert!(a.fraction_near_optimal >= 0.995, "seed {seed}: {a:?}");
    }
}

#[test]
fn missing_joint_is_held_then_the_forecast_turns_conservative() {
    let m = model();
    let mo = held_out(41, 4);
    let start = m.window + 40;
    let (mut p, fr) = warm(&m, PhaseMode::Fast, &mo, start);
    let seen = p.forecast().current[9];
    // right hand missing for 2 frames (< max_hold 0.1 s = 3 frames): held, model for the others
    for (t, f) in fr[start..start + 2].iter().enumerate() {
        let mut f = *f;
        f.valid &= !(1 << 9);
        let out = p.step(&f, f.stamp_ns);
        assert!(has(out, reason::POSE_INVALID), "{:#x}", out.reasons);
        assert_eq!(out.reasons & reason::CONSERVATIVE_FORECAST, 0);
        assert_eq!(out.valid_joints & (1 << 9), 0);
        assert_eq!(out.current[9], seen, "held at its last accepted position");
        for step in 0..out.steps {
            assert_eq!(out.positions[step][9], seen);
        }
        let age = (t + 1) as f64 / RATE;
        assert!((out.current_sigma[9] - 0.01).abs() < 1e-6);
        assert!((out.current_reach[9] - 2.0 * age).abs() < 1e-6, "reach {} vs {}", out.current_reach[9], 2.0 * age);
    }
    // longer: the whole forecast is conservative
    for f in &fr[start + 2..start + 6] {
        let mut f = *f;
        f.valid &= !(1 << 9);
        p.step(&f, f.stamp_ns);
    }
    assert!(has(p.forecast(), reason::POSE_INVALID | reason::CONSERVATIVE_FORECAST));
    // back: the model forecast returns
    let out = feed(&mut p, &fr[start + 6..start + 8]);
    assert_eq!(out.reasons & (reason::POSE_INVALID | reason::CONSERVATIVE_FORECAST), 0, "{:#x}", out.reasons);
    assert!(p.counters().invalid_frames >= 6);
}

#[test]
fn nan_inf_and_out_of_range_coordinates_are_invalid_joints() {
    let m = model();
    let mo = held_out(43, 4);
    let start = m.window + 40;
    let (mut p, fr) = warm(&m, PhaseMode::Fast, &mo, start);
    for (j, bad) in [(3usize, f32::NAN), (6, f32::INFINITY), (0, 1.0e6)] {
        let mut f = fr[start];
        f.joints[j][1] = bad;
        let before = p.counters().invalid_frames;
        let out = p.step(&f, f.stamp_ns).clone();
        assert!(has(&out, reason::POSE_INVALID), "joint {j}");
        assert_eq!(out.valid_joints & (1 << j), 0);
        assert!(out.current.iter().flatten().all(|c| c.is_finite()));
        assert!(out.positions.iter().flatten().flatten().all(|c| c.is_finite()));
        assert_eq!(p.counters().invalid_frames, before + 1);
        p.reset();
        feed(&mut p, &fr[..start]);
    }
}

#[test]
fn bone_length_jump_and_teleporting_joint_are_implausible_motion() {
    let m = model();
    let mo = held_out(47, 4);
    let start = m.window + 40;
    let (mut p, fr) = warm(&m, PhaseMode::Fast, &mo, start);
    // the forearm stretched to double length (the hand moves ~0.26 m in one frame: also a jump)
    let mut f = fr[start];
    let (e, h) = (f.joints[8], f.joints[9]);
    for v in 0..3 {
        f.joints[9][v] = e[v] + 2.0 * (h[v] - e[v]);
    }
    let out = p.step(&f, f.stamp_ns).clone();
    assert!(has(&out, reason::IMPLAUSIBLE_MOTION), "{:#x}", out.reasons);
    assert_eq!(out.valid_joints & (1 << 9), 0);
    assert_eq!(out.valid_joints & (1 << 8), 1 << 8);
    // a bone-length change without a jump: shoulder width doubled over a slow drift is
    // still caught by the length check
    let mut p2 = predictor(&m, PhaseMode::Fast);
    feed(&mut p2, &fr[..start]);
    let mut f = fr[start];
    let (n, s) = (f.joints[2], f.joints[4]);
    for v in 0..3 {
        f.joints[4][v] = n[v] + 1.6 * (s[v] - n[v]);
    }
    let out = p2.step(&f, f.stamp_ns).clone();
    assert!(has(&out, reason::IMPLAUSIBLE_MOTION));
    assert_eq!(out.valid_joints & (1 << 4), 0);
    // a teleport of the head by 0.5 m sideways (bone length kept as far as possible is not
    // needed: the jump check fires first)
    let mut p3 = predictor(&m, PhaseMode::Fast);
    feed(&mut p3, &fr[..start]);
    let mut f = fr[start];
    f.joints[3][0] += 0.5;
    let out = p3.step(&f, f.stamp_ns).clone();
    assert!(has(&out, reason::IMPLAUSIBLE_MOTION));
    assert_eq!(out.valid_joints & (1 << 3), 0);
    assert!(p3.counters().implausible_joints >= 1);
}

#[test]
fn repeated_and_older_sequence_numbers_are_dropped_and_flagged() {
    let m = model();
    let mo = held_out(53, 4);
    let start = m.window + 40;
    let (mut p, fr) = warm(&m, PhaseMode::Fast, &mo, start);
    let before = p.forecast().clone();
    // the same frame again
    let out = p.step(&fr[start - 1], fr[start - 1].stamp_ns + 1000).clone();
    assert!(has(&out, reason::SEQUENCE_ANOMALY));
    assert_eq!(out.positions, before.positions, "dropped: the previous forecast is handed out");
    assert_eq!(out.pose_seq, before.pose_seq);
    // an older one
    let out = p.step(&fr[start - 5], fr[start - 1].stamp_ns + 2000).clone();
    assert!(has(&out, reason::SEQUENCE_ANOMALY));
    assert_eq!(out.pose_seq, before.pose_seq);
    assert_eq!(p.counters().seq_repeats, 1);
    assert_eq!(p.counters().seq_back, 1);
    // the stream continues normally
    let out = feed(&mut p, &fr[start..start + 2]);
    assert_eq!(out.reasons & reason::SEQUENCE_ANOMALY, 0);
    assert_eq!(out.pose_seq, fr[start + 1].seq);
}

#[test]
fn sequence_jump_is_flagged_and_a_publisher_restart_resyncs() {
    let m = model();
    let mo = held_out(59, 4);
    let start = m.window + 40;
    let (mut p, fr) = warm(&m, PhaseMode::Fast, &mo, start);
    // frames lost: seq jumps by 3, time by 3 frames (gap filled)
    let out = p.step(&fr[start + 2], fr[start + 2].stamp_ns).clone();
    assert!(has(&out, reason::SEQUENCE_ANOMALY | reason::TIMING_ANOMALY), "{:#x}", out.reasons);
    assert_eq!(out.reasons & reason::CONSERVATIVE_FORECAST, 0, "a 3-frame gap is filled");
    assert_eq!(p.counters().seq_jumps, 1);
    assert_eq!(p.counters().gaps_filled, 1);
    // publisher restarts: seq back to 0, time moves on
    let mut f = fr[start + 3];
    f.seq = 0;
    let out = p.step(&f, f.stamp_ns).clone();
    assert!(has(&out, reason::SEQUENCE_ANOMALY | reason::WARMING_UP), "{:#x}", out.reasons);
    assert_eq!(p.counters().resyncs, 1);
    // and the new stream is accepted from there
    let mut g = fr[start + 4];
    g.seq = 1;
    let out = p.step(&g, g.stamp_ns).clone();
    assert_eq!(out.reasons & reason::SEQUENCE_ANOMALY, 0);
    assert_eq!(out.pose_seq, 1);
}

#[test]
fn stamps_from_the_future_or_far_past_give_conservative_forecasts() {
    let m = model();
    let mo = held_out(61, 4);
    let start = m.window + 40;
    let (mut p, fr) = warm(&m, PhaseMode::Fast, &mo, start);
    let f = fr[start];
    // the stamp is 0.5 s ahead of the host clock: from the future
    let mut fut = f;
    fut.stamp_ns += 500_000_000;
    let out = p.step(&fut, f.stamp_ns).clone();
    assert!(has(&out, reason::TIMING_ANOMALY | reason::CONSERVATIVE_FORECAST), "{:#x}", out.reasons);
    assert_eq!(out.pose_stamp_ns, f.stamp_ns, "stamp clamped to now");
    assert_eq!(p.counters().future_stamps, 1);
    // processed 0.3 s after capture: stale, σ grown by the age
    let mut p = predictor(&m, PhaseMode::Fast);
    feed(&mut p, &fr[..start]);
    let out = p.step(&f, f.stamp_ns + 300_000_000).clone();
    assert!(has(&out, reason::TIMING_ANOMALY | reason::CONSERVATIVE_FORECAST));
    assert!((out.current_reach[0] - 2.0 * 0.3).abs() < 1e-6, "{}", out.current_reach[0]);
    assert_eq!(p.counters().stale_stamps, 1);
    // a stamp that goes back while seq advances is dropped
    let mut g = fr[start + 1];
    g.stamp_ns = fr[start - 3].stamp_ns;
    let out = p.step(&g, f.stamp_ns + 300_000_000).clone();
    assert!(has(&out, reason::TIMING_ANOMALY));
    assert_eq!(out.pose_seq, f.seq);
    assert_eq!(p.counters().time_back, 1);
}

#[test]
fn a_long_gap_resets_the_window() {
    let m = model();
    let mo = held_out(67, 5);
    let start = m.window + 40;
    let (mut p, fr) = warm(&m, PhaseMode::Fast, &mo, start);
    // 1 s without frames (> max_fill 0.25 s)
    let later = start + 30;
    let out = p.step(&fr[later], fr[later].stamp_ns).clone();
    assert!(has(&out, reason::TIMING_ANOMALY | reason::WARMING_UP | reason::CONSERVATIVE_FORECAST), "{:#x}", out.reasons);
    assert_eq!(p.counters().gap_resets, 1);
    // a full window later the model is back
    let out = feed(&mut p, &fr[later + 1..later + m.window + 10]);
    assert_eq!(out.reasons & reason::CONSERVATIVE_FORECAST, 0, "{:#x}", out.reasons);
}

#[test]
fn a_stream_at_twice_the_models_rate_is_flagged_resampled_and_still_predicted() {
    let m = model();
    // generate at 60 Hz for a 30 Hz model
    let mo = testkit::motion(2.0 * RATE, 3.0, 5, 0.1, 0.05, 0.002, 71);
    let fr = testkit::frames(&mo.poses, 2.0 * RATE, 1, T0);
    let mut p = predictor(&m, PhaseMode::Fast);
    let k = m.horizon;
    let (mut em, mut eh, mut n) = (0.0, 0.0, 0);
    for (i, f) in fr.iter().enumerate() {
        let out = p.step(f, f.stamp_ns);
        // forecast step k−1 is (k)/30 s ahead = 2k frames at 60 Hz
        let Some(truth) = mo.poses.get(i + 2 * k) else { break };
        if i > 2 * m.window + 60 {
            assert!(has(out, reason::TIMING_ANOMALY), "rate flagged at frame {i}");
            if out.reasons & reason::CONSERVATIVE_FORECAST == 0 {
                em += skeleton::see(&out.positions[k - 1], truth);
                eh += skeleton::see(&out.current, truth);
                n += 1;
            }
        }
    }
    assert!(n > 400, "{n}");
    assert!(em < 0.6 * eh, "model {:.3} vs hold {:.3}", em / n as f64, eh / n as f64);
    assert!(p.counters().rate_anomalies > 400);
    assert!(
        p.counters().reused + 2 >= p.counters().predictions && p.counters().reused > 300,
        "frames between grid slots reuse the shifted forecast: {:?}",
        p.counters()
    );
}

#[test]
fn motion_unlike_the_task_is_a_poor_phase_match_and_conservative() {
    let m = model();
    let mo = held_out(73, 4);
    let start = m.window + 40;
    let (mut p, fr) = warm(&m, PhaseMode::Fast, &mo, start);
    // the person waves both arms overhead instead of doing the task, for 3 s
    let base = mo.poses[start];
    let mut last = p.forecast().clone();
    for t in 0..90 {
        let mut pose = base;
        let a = 0.5 * (t as f64 * 0.3).sin();
        for (sh, el, ha, side) in [(4, 5, 6, -1.0), (7, 8, 9, 1.0)] {
            let s: [f64; 3] = pose[sh];
            pose[el] = [s[0] + side * 0.1, s[1] + 0.05 * a, s[2] + 0.28];
            pose[ha] = [s[0] + side * (0.1 + 0.1 * a), s[1] + 0.05, s[2] + 0.53];
        }
        let f = &testkit::frames(&[pose], RATE, fr[start + t].seq, fr[start + t].stamp_ns)[0];
        last = p.step(f, f.stamp_ns).clone();
    }
    assert!(has(&last, reason::PHASE_MATCH_POOR | reason::CONSERVATIVE_FORECAST), "{:#x} cost {}", last.reasons, last.match_cost);
    assert!(p.counters().phase_poor > 10);
}

#[test]
fn a_pause_widens_the_reach_back_to_the_current_pose() {
    let m = model();
    let mo = held_out(79, 4);
    let fr = testkit::frames(&mo.poses, RATE, 1, T0);
    for (anchor, start) in [Anchor::Offset, Anchor::Hip]
        .into_iter()
        .flat_map(|a| [m.window + 30, m.window + 45, m.window + 60, m.window + 75].map(|s| (a, s)))
    {
        // the pause rule is the seed method's (module doc, step 9)
        let s = PredictorSettings {
            phase_mode: PhaseMode::Fast,
            anchor,
            method: PredictorMethod::Seed,
            ..PredictorSettings::default()
        };
        let mut p = Predictor::new(&m, &s).unwrap();
        feed(&mut p, &fr[..start]);
        let pose = mo.poses[start];
        let moving = p.forecast().clone();
        let mut out = moving.clone();
        for t in 0..30 {
            let f = &testkit::frames(&[pose], RATE, fr[start + t].seq, fr[start + t].stamp_ns)[0];
            out = p.step(f, f.stamp_ns).clone();
        }
        let mut widest: f64 = 0.0;
        for step in 0..out.steps {
            for j in 0..NUM_JOINTS {
                let d = skeleton::dist3(&out.positions[step][j], &out.current[j]);
                assert!(out.reach[step][j] >= d, "step {step} joint {j}: reach {} < {d}", out.reach[step][j]);
                widest = widest.max(d);
            }
        }
        assert_eq!(out.reasons & reason::CONSERVATIVE_FORECAST, 0, "a pause in the task is not poor");
        // the model alone predicts standing still; the widened reach covers the resumed motion
        let last = out.steps - 1;
        let reach = |f: &Forecast| (0..NUM_JOINTS).map(|j| f.sigma[last][j] + f.reach[last][j]).fold(0.0, f64::max);
        // With offset anchoring the model's own answer is "stays"; with hip anchoring its limbs
        // follow angles predicted from frames a window old (still moving), so they drift off the
        // held pose — the widened reach above covers the held pose either way.
        if anchor == Anchor::Offset {
            assert!(widest < 0.05, "start {start}: the model predicts standing still ({widest:.3} m)");
        }
        // Widened towards the resumed motion — the held-out task resumed where the person
        // paused (its frames from `start` on). (a) It stays within reach + 3σ of the forecast at
        // every step (up to 1 cm: the frames carry 2 mm noise per coordinate). (b) The reach at
        // the horizon grew by at least half of how far the fastest joint then moves with offset
        // anchoring, whose forecast sits on the held pose; a quarter with hip anchoring, whose
        // forecast has drifted part of the way already.
        let resumed = (0..NUM_JOINTS).map(|j| skeleton::dist3(&mo.poses[start + last + 1][j], &pose[j])).fold(0.0, f64::max);
        for step in 0..out.steps {
            for j in 0..NUM_JOINTS {
                let d = skeleton::dist3(&mo.poses[start + step + 1][j], &out.positions[step][j]);
                let r = out.reach[step][j] + 3.0 * out.sigma[step][j];
                assert!(
                    d <= r + 0.01,
                    "{anchor:?} start {start} step {step} joint {j}: resumed {d:.3} m from the forecast, reach + 3σ {r:.3} m"
                );
            }
        }
        let more = if anchor == Anchor::Offset { 0.5 } else { 0.25 } * resumed;
        assert!(resumed > 0.05, "start {start}: the task hardly moves after the pause ({resumed:.3} m): nothing checked");
        assert!(
            reach(&out) > reach(&moving) + more,
            "{anchor:?} start {start}: σ + reach at the horizon {:.3} m paused vs {:.3} m moving; resumed motion {resumed:.3} m",
            reach(&out),
            reach(&moving)
        );
    }
}

#[test]
fn update_every_u_reuses_the_shifted_forecast_in_between() {
    let m = model();
    let mo = held_out(83, 4);
    let fr = testkit::frames(&mo.poses, RATE, 1, T0);
    // the seed's method: its forecasts from neighbouring phases agree closely, so a fresh one
    // with the same model passes the same check (the shift itself is method-independent)
    let s = PredictorSettings { update_every: 5, method: PredictorMethod::Seed, ..PredictorSettings::default() };
    let mut p = Predictor::new(&m, &s).unwrap();
    let mut prev: Option<Forecast> = None;
    let mut checked = 0;
    for f in &fr[..m.window + 60] {
        let out = p.step(f, f.stamp_ns).clone();
        if let Some(pr) = &prev
            && out.reasons & reason::CONSERVATIVE_FORECAST == 0
            && pr.reasons & reason::CONSERVATIVE_FORECAST == 0
            && out.model_index == pr.model_index
        {
            // a reused forecast is the previous one moved on by one step, re-anchored:
            // step i now ≈ step i+1 before, up to the re-anchoring offset
            let off: Vec<f64> = (0..NUM_JOINTS).map(|j| skeleton::dist3(&out.current[j], &pr.positions[0][j])).collect();
            for j in 0..NUM_JOINTS {
                let d = skeleton::dist3(&out.positions[3][j], &pr.positions[4][j]);
                assert!(d <= off[j] + 1e-6, "joint {j}: {d} > {}", off[j]);
            }
            checked += 1;
        }
        prev = Some(out);
    }
    assert!(checked > 20);
    let c = p.counters();
    assert!(c.reused >= 3 * c.predictions, "u = 5: {} reused, {} predictions", c.reused, c.predictions);
}

#[test]
fn changing_person_id_resyncs_and_warms_up_again() {
    let m = model();
    let mo = held_out(89, 4);
    let start = m.window + 40;
    let (mut p, fr) = warm(&m, PhaseMode::Fast, &mo, start);
    let mut f = fr[start];
    f.person = 7;
    let out = p.step(&f, f.stamp_ns).clone();
    assert!(has(&out, reason::SEQUENCE_ANOMALY | reason::WARMING_UP));
    assert_eq!(out.person, 7);
    assert_eq!(p.counters().resyncs, 1);
}

#[test]
fn a_frame_with_no_valid_joint_before_any_pose_gives_no_forecast() {
    let m = model();
    let mut p = predictor(&m, PhaseMode::Exact);
    let f = PoseFrame { seq: 1, stamp_ns: T0, person: 1, valid: 0, joints: [[0.0; 3]; NUM_JOINTS] };
    let out = p.step(&f, T0);
    assert_eq!(out.steps, 0);
    assert!(has(out, reason::POSE_INVALID | reason::WARMING_UP));
}
