//! Hostile input: every kind of bad data gets a named error or a flag bit — never a panic, a
//! hang or a silent drop. Through the library (predictor, pipeline, config, model) on generated
//! data; each test warms a predictor on the synthetic task first so that the bad frame meets a
//! running state, not an empty one.

use crate::testkit::{frames, motion, task_model};
use forewarn::config::RawConfig;
use forewarn::model::{Model, SKELETON_ID};
use forewarn::predict::{Predictor, PredictorError, PredictorSettings};
use forewarn::skeleton::NUM_JOINTS;
use forewarn::wire::{PoseFrame, reason};

const RATE: f64 = 30.0;

fn model() -> Model {
    task_model(RATE, 3.0, 2.0, 0.5)
}

/// A predictor fed `n` good frames; returns it and the frames (the next good one is `fr[n]`).
fn warm(n: usize) -> (Predictor, Vec<PoseFrame>) {
    let m = model();
    let mut p = Predictor::new(&m, &PredictorSettings::default()).expect("predictor");
    let mo = motion(RATE, 3.0, 6, 0.05, 0.05, 0.002, 11);
    let fr = frames(&mo.poses, RATE, 1, 5_000_000_000);
    for f in fr.iter().take(n) {
        let out = p.step(f, f.stamp_ns);
        assert!(out.steps > 0);
    }
    let last = p.step(&fr[n - 1], fr[n - 1].stamp_ns).reasons;
    let _ = last;
    (p, fr)
}

/// Every number of the forecast is finite and the spheres have a positive radius.
fn assert_forecast_sane(p: &Predictor, what: &str) {
    let f = p.forecast();
    assert!(f.steps > 0, "{what}: empty forecast");
    for s in 0..f.steps {
        for j in 0..NUM_JOINTS {
            assert!(f.positions[s][j].iter().all(|v| v.is_finite()), "{what}: step {s} joint {j} not finite");
            assert!(f.sigma[s][j].is_finite() && f.sigma[s][j] > 0.0, "{what}: sigma {}", f.sigma[s][j]);
        }
    }
}

fn hostile_coordinate_is_flagged(value: f32, what: &str) {
    let (mut p, fr) = warm(150);
    let mut f = fr[150];
    f.joints[9][0] = value; // right hand
    let out = p.step(&f, f.stamp_ns);
    assert_ne!(out.reasons & reason::POSE_INVALID, 0, "{what}: reasons {:#x}", out.reasons);
    assert_eq!(out.valid_joints & (1 << 9), 0, "{what}: the bad joint counted as valid");
    assert_forecast_sane(&p, what);
    assert!(p.counters().invalid_frames >= 1);
    // The stream recovers: good frames afterwards clear the flag.
    let mut last = 0;
    for g in &fr[151..200] {
        last = p.step(g, g.stamp_ns).reasons;
    }
    assert_eq!(last & reason::POSE_INVALID, 0, "{what}: POSE_INVALID stuck after good frames");
}

#[test]
fn nan_coordinate_is_pose_invalid() {
    hostile_coordinate_is_flagged(f32::NAN, "NaN");
}

#[test]
fn positive_infinity_is_pose_invalid() {
    hostile_coordinate_is_flagged(f32::INFINITY, "+inf");
}

#[test]
fn negative_infinity_is_pose_invalid() {
    hostile_coordinate_is_flagged(f32::NEG_INFINITY, "-inf");
}

#[test]
fn coordinate_of_1e30_is_pose_invalid() {
    hostile_coordinate_is_flagged(1e30, "1e30");
}

#[test]
fn every_joint_invalid_gives_a_conservative_flagged_forecast() {
    let (mut p, fr) = warm(150);
    let mut f = fr[150];
    f.valid = 0;
    let out = p.step(&f, f.stamp_ns);
    assert_ne!(out.reasons & reason::POSE_INVALID, 0, "{:#x}", out.reasons);
    assert_eq!(out.valid_joints, 0);
    assert_forecast_sane(&p, "valid = 0");
    let mut f = fr[151];
    f.joints = [[f32::NAN; 3]; NUM_JOINTS];
    let out = p.step(&f, f.stamp_ns);
    assert_ne!(out.reasons & reason::POSE_INVALID, 0);
    assert!(p.counters().empty_frames >= 2, "{:?}", p.counters());
}

#[test]
fn joint_jumping_two_metres_is_implausible_motion() {
    let (mut p, fr) = warm(150);
    let mut f = fr[150];
    f.joints[6][1] += 2.0; // left hand 2 m along y in one frame
    let out = p.step(&f, f.stamp_ns);
    assert_ne!(out.reasons & reason::IMPLAUSIBLE_MOTION, 0, "{:#x}", out.reasons);
    assert_eq!(out.valid_joints & (1 << 6), 0, "the jumped joint was accepted");
    // Held, not teleported: the current pose keeps the hand near where it was.
    let held = out.current[6];
    let before = fr[149].joints[6];
    assert!((held[1] - before[1] as f64).abs() < 0.3, "held hand at {held:?}, was {before:?}");
    assert_forecast_sane(&p, "2 m jump");
}

/// The predictor's defaults (`bone_tolerance_rel` 0.25 + `bone_tolerance_abs_m` 0.03) reject a
/// bone that is 50 % longer than the model's for every bone of this skeleton (0.18–0.29 m).
#[test]
fn bone_fifty_percent_longer_than_the_model_is_implausible_motion() {
    let (mut p, fr) = warm(150);
    let mut f = fr[150];
    // Right forearm (elbow 8 → hand 9) stretched to 150 %.
    for v in 0..3 {
        let e = f.joints[8][v];
        f.joints[9][v] = e + 1.5 * (f.joints[9][v] - e);
    }
    let out = p.step(&f, f.stamp_ns);
    assert_ne!(out.reasons & reason::IMPLAUSIBLE_MOTION, 0, "{:#x}", out.reasons);
    assert!(p.counters().implausible_joints >= 1);
}

#[test]
fn sequence_going_back_is_flagged_and_answered() {
    let (mut p, fr) = warm(150);
    let mut f = fr[150];
    f.seq = fr[100].seq;
    f.stamp_ns = fr[149].stamp_ns; // older seq, not newer stamp: a stale duplicate
    let out = p.step(&f, f.stamp_ns);
    assert_ne!(out.reasons & reason::SEQUENCE_ANOMALY, 0, "{:#x}", out.reasons);
    assert!(p.counters().seq_back + p.counters().seq_repeats + p.counters().time_back >= 1, "{:?}", p.counters());
}

#[test]
fn repeated_sequence_number_is_flagged() {
    let (mut p, fr) = warm(150);
    let f = fr[149];
    let out = p.step(&f, f.stamp_ns);
    assert_ne!(out.reasons & reason::SEQUENCE_ANOMALY, 0, "{:#x}", out.reasons);
    assert!(p.counters().seq_repeats >= 1);
}

#[test]
fn sequence_jumping_forward_is_flagged_and_the_frame_used() {
    let (mut p, fr) = warm(150);
    let mut f = fr[150];
    f.seq += 1000;
    let out = p.step(&f, f.stamp_ns);
    assert_ne!(out.reasons & reason::SEQUENCE_ANOMALY, 0, "{:#x}", out.reasons);
    assert_eq!(out.pose_seq, f.seq, "the jumped frame was not used");
    assert!(p.counters().seq_jumps >= 1);
}

#[test]
fn stamp_from_the_future_is_a_timing_anomaly() {
    let (mut p, fr) = warm(150);
    let mut f = fr[150];
    let now = f.stamp_ns;
    f.stamp_ns = now + 60_000_000_000; // one minute ahead of the receive time
    let out = p.step(&f, now);
    assert_ne!(out.reasons & reason::TIMING_ANOMALY, 0, "{:#x}", out.reasons);
    assert!(p.counters().future_stamps >= 1);
    assert_forecast_sane(&p, "future stamp");
}

#[test]
fn stamp_from_the_far_past_is_a_timing_anomaly() {
    let (mut p, fr) = warm(150);
    let f = fr[150];
    let now = f.stamp_ns + 3_600_000_000_000; // received an hour after capture
    let out = p.step(&f, now);
    assert_ne!(out.reasons & reason::TIMING_ANOMALY, 0, "{:#x}", out.reasons);
    assert_ne!(out.reasons & reason::CONSERVATIVE_FORECAST, 0, "an hour-old frame must not be trusted");
    assert_forecast_sane(&p, "far-past stamp");
}

#[test]
fn frame_rate_unlike_the_models_is_a_timing_anomaly() {
    let m = model(); // 30 Hz
    let mut p = Predictor::new(&m, &PredictorSettings::default()).unwrap();
    let mo = motion(RATE, 3.0, 3, 0.0, 0.0, 0.0, 3);
    // The same poses, stamped at 12 Hz (0.4 × the model's rate).
    let fr = frames(&mo.poses, 12.0, 1, 1_000_000_000);
    let mut seen = 0u32;
    for f in &fr {
        seen |= p.step(f, f.stamp_ns).reasons;
    }
    assert_ne!(seen & reason::TIMING_ANOMALY, 0, "{seen:#x}");
    assert!(p.counters().rate_anomalies > 0, "{:?}", p.counters());
    assert_forecast_sane(&p, "12 Hz stream");
}

#[test]
fn model_for_another_skeleton_is_refused_by_name() {
    let mut m = model();
    m.skeleton = "coco-17".to_string();
    let e = Predictor::new(&m, &PredictorSettings::default()).unwrap_err();
    assert!(matches!(e, PredictorError::Model(_)), "{e:?}");
    assert!(e.to_string().contains("coco-17") || e.to_string().contains("skeleton"), "{e}");
    assert_ne!(m.skeleton, SKELETON_ID);
}

#[test]
fn model_with_non_finite_coefficients_is_refused() {
    let mut m = model();
    m.models[0].b[7] = f64::NAN;
    let e = Predictor::new(&m, &PredictorSettings::default()).unwrap_err();
    assert!(e.to_string().contains("model 0"), "{e}");
}

#[test]
fn config_with_unknown_key_names_it() {
    let e = RawConfig::from_toml_str("[watchdog]\npose_ms = 100\nbogus_key = 3\n", "test.toml").unwrap_err();
    let s = e.to_string();
    assert!(s.contains("bogus_key"), "{s}");
    assert!(s.contains("test.toml"), "{s}");
}

#[test]
fn config_with_unknown_section_names_it() {
    let e = RawConfig::from_toml_str("[nonsense]\nx = 1\n", "test.toml").unwrap_err();
    assert!(e.to_string().contains("nonsense"), "{e}");
}

#[test]
fn config_with_impossible_watchdog_names_the_key() {
    let raw = RawConfig::from_toml_str("[watchdog]\npose_ms = 0\n", "test.toml").unwrap();
    let e = raw.validate().unwrap_err();
    assert!(e.to_string().contains("watchdog.pose_ms"), "{e}");
}

#[test]
fn config_with_wrong_type_is_a_parse_error() {
    let e = RawConfig::from_toml_str("[watchdog]\npose_ms = \"soon\"\n", "test.toml").unwrap_err();
    assert!(e.to_string().contains("pose_ms"), "{e}");
}

#[test]
fn bone_twice_the_models_length_is_implausible_motion() {
    let (mut p, fr) = warm(150);
    let mut f = fr[150];
    for v in 0..3 {
        let e = f.joints[8][v];
        f.joints[9][v] = e + 2.0 * (f.joints[9][v] - e);
    }
    let out = p.step(&f, f.stamp_ns);
    assert_ne!(out.reasons & reason::IMPLAUSIBLE_MOTION, 0, "{:#x}", out.reasons);
    assert_eq!(out.valid_joints & (1 << 9), 0);
}

mod model_files {
    use super::model;
    use forewarn::model_file::{self, FORMAT_VERSION, ModelFileError, Precision};

    fn bytes() -> Vec<u8> {
        model_file::to_bytes(&model(), Precision::F32).expect("encode the test model")
    }

    /// Recomputes the trailing CRC so that a deliberate edit is judged on its content.
    fn reseal(b: &mut [u8]) {
        let n = b.len() - 4;
        let crc = crc32fast::hash(&b[..n]);
        b[n..].copy_from_slice(&crc.to_le_bytes());
    }

    #[test]
    fn intact_file_loads() {
        let m = model_file::from_bytes(&bytes()).expect("round trip");
        assert_eq!(m.models.len(), model().models.len());
    }

    #[test]
    fn truncated_file_is_truncated_at_every_length() {
        let b = bytes();
        let cuts = [0, 3, 8, 12, 15, 16, 40, b.len() / 2, b.len() - 5, b.len() - 1];
        for cut in cuts {
            let e = model_file::from_bytes(&b[..cut]).expect_err("truncated file accepted");
            assert!(
                matches!(e, ModelFileError::Truncated { .. } | ModelFileError::BadMagic { .. } | ModelFileError::Header { .. }),
                "cut at {cut}: {e:?}"
            );
            assert!(!e.to_string().is_empty());
        }
    }

    #[test]
    fn corrupted_byte_fails_the_checksum() {
        let mut b = bytes();
        let i = b.len() * 3 / 4;
        b[i] ^= 0x40;
        let e = model_file::from_bytes(&b).unwrap_err();
        assert!(matches!(e, ModelFileError::Checksum { .. }), "{e:?}");
    }

    #[test]
    fn file_of_another_version_is_refused_by_version() {
        let mut b = bytes();
        b[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
        reseal(&mut b);
        let e = model_file::from_bytes(&b).unwrap_err();
        assert!(matches!(e, ModelFileError::UnsupportedVersion { .. }), "{e:?}");
        assert!(e.to_string().contains(&(FORMAT_VERSION + 1).to_string()), "{e}");
    }

    #[test]
    fn file_for_another_skeleton_is_refused_by_skeleton() {
        let mut m = model();
        m.skeleton = "coco-17: nose eyes ears shoulders elbows wrists hips knees ankles".to_string();
        // Writing may refuse it already; if it writes, loading must refuse it.
        match model_file::to_bytes(&m, Precision::F32) {
            Err(e) => assert!(e.to_string().contains("skeleton") || e.to_string().contains("coco"), "{e}"),
            Ok(b) => {
                let e = model_file::from_bytes(&b).unwrap_err();
                assert!(matches!(e, ModelFileError::Skeleton { .. }), "{e:?}");
            }
        }
    }

    #[test]
    fn garbage_is_bad_magic() {
        let e = model_file::from_bytes(b"this is not a model file, it is some text....").unwrap_err();
        assert!(matches!(e, ModelFileError::BadMagic { .. }), "{e:?}");
    }

    #[test]
    fn missing_file_names_the_path() {
        let p = std::path::Path::new("/nonexistent/forewarn/model.fwm");
        let e = model_file::load(p).unwrap_err();
        assert!(e.to_string().contains("model.fwm"), "{e}");
    }
}
