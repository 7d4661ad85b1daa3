//! The fuzz targets' entry points (fuzz/fuzz_targets/*) under a short, deterministic
//! proptest run that CI can afford on the stable toolchain, plus every seed in fuzz/corpus/.
//! Each entry point must return an error or a value — never panic — and the predictor's
//! forecast must stay finite whatever frames it is fed. Longer, coverage-guided runs:
//! `cargo +nightly fuzz run <target>` (see docs/latency.md).

use std::path::{Path, PathBuf};

use crate::testkit::task_model;
use forewarn::config::RawConfig;
use forewarn::latency::codec::{POSE_BYTES, decode_pose, encode_pose};
use forewarn::predict::{Predictor, PredictorSettings};
use forewarn::recording::{asf, csv, kth};
use forewarn::skeleton::NUM_JOINTS;
use forewarn::wire::PoseFrame;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};

fn config(cases: u32) -> Config {
    Config { cases, rng_seed: RngSeed::Fixed(0x5eed_f00d), failure_persistence: None, ..Config::default() }
}

fn csv_entry(data: &[u8]) {
    let _ = csv::parse(data, Path::new("fuzz.csv"));
}

fn acclaim_entry(data: &[u8]) {
    let (a, m) = match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &[][..]),
    };
    if let Ok(skel) = asf::parse_asf(a, Path::new("fuzz.asf")) {
        let _ = asf::to_recording(m, Path::new("fuzz.amc"), &skel, None);
    }
}

fn kth_entry(data: &[u8]) {
    let _ = kth::parse_segment(data, Path::new("fuzz.csv"));
}

fn config_entry(data: &[u8]) {
    if let Ok(text) = std::str::from_utf8(data)
        && let Ok(raw) = RawConfig::from_toml_str(text, "fuzz.toml")
    {
        let _ = raw.validate();
    }
}

fn model_file_entry(data: &[u8]) {
    let _ = forewarn::model_file::header_of(data);
    let _ = forewarn::model_file::from_bytes(data);
}

fn model() -> &'static forewarn::model::Model {
    static M: std::sync::OnceLock<forewarn::model::Model> = std::sync::OnceLock::new();
    M.get_or_init(|| task_model(30.0, 3.0, 1.0, 0.5))
}

fn frames_entry(data: &[u8]) {
    let mut p = Predictor::new(model(), &PredictorSettings::default()).expect("predictor on the test model");
    for chunk in data.chunks_exact(POSE_BYTES) {
        let Ok(f) = decode_pose(chunk) else { continue };
        let now = f.stamp_ns.wrapping_add(u64::from(f.person) % 1_000_000);
        let out = p.step(&f, now);
        for s in 0..out.steps {
            for j in 0..NUM_JOINTS {
                assert!(out.positions[s][j].iter().all(|v| v.is_finite()), "position not finite for {f:?}");
                assert!(out.sigma[s][j].is_finite(), "sigma not finite for {f:?}");
            }
        }
    }
}

fn small_model_bytes() -> &'static Vec<u8> {
    static B: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    B.get_or_init(|| {
        forewarn::model_file::to_bytes(&task_model(10.0, 2.0, 0.5, 0.3), forewarn::model_file::Precision::F32).expect("encode")
    })
}

fn corpus(target: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz").join("corpus").join(target);
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    v.sort();
    v
}

#[test]
fn every_seed_in_the_corpus_runs_through_its_entry_point() {
    type Entry = (&'static str, fn(&[u8]));
    let targets: [Entry; 6] = [
        ("model_file", model_file_entry),
        ("recording_csv", csv_entry),
        ("recording_acclaim", acclaim_entry),
        ("recording_kth", kth_entry),
        ("config", config_entry),
        ("frame_validation", frames_entry),
    ];
    let mut n = 0;
    for (t, f) in targets {
        for p in corpus(t) {
            f(&std::fs::read(&p).unwrap());
            n += 1;
        }
    }
    assert!(n >= 5, "only {n} seeds");
}

#[test]
fn corpus_seeds_are_meaningful_inputs() {
    // The seeds must exercise the parsers' success paths, not just their first error.
    let csv_seed = std::fs::read(&corpus("recording_csv")[0]).unwrap();
    let rec = csv::parse(&csv_seed, Path::new("seed.csv")).expect("csv seed parses");
    assert!(rec.people[0].frames.len() >= 5);
    let cfg = corpus("config").into_iter().find(|p| p.ends_with("forewarn.toml")).unwrap();
    RawConfig::from_toml_str(&std::fs::read_to_string(cfg).unwrap(), "seed").unwrap().validate().unwrap();
}

/// Byte strings biased towards the structure of each format: lines of comma-separated fields
/// drawn from numbers, special values and junk.
fn texty() -> impl Strategy<Value = Vec<u8>> {
    let field = prop_oneof![
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-1e30".to_string()),
        Just(String::new()),
        any::<f32>().prop_map(|v| v.to_string()),
        any::<i64>().prop_map(|v| v.to_string()),
        "[a-z_]{1,8}",
        "[ -~]{0,6}",
    ];
    let line = prop::collection::vec(field, 0..40).prop_map(|f| f.join(","));
    prop::collection::vec(line, 0..30).prop_map(|l| l.join("\n").into_bytes())
}

fn csv_like() -> impl Strategy<Value = Vec<u8>> {
    let seed = std::fs::read(&corpus("recording_csv")[0]).unwrap_or_default();
    (texty(), 0usize..2000, any::<u8>()).prop_map(move |(tail, cut, b)| {
        // A real header and a few real rows, cut and mutated, with junk after.
        let mut v = seed.clone();
        let cut = cut.min(v.len());
        v.truncate(cut);
        if let Some(x) = v.get_mut(cut / 2) {
            *x = b;
        }
        v.extend_from_slice(&tail);
        v
    })
}

fn toml_like() -> impl Strategy<Value = Vec<u8>> {
    let key = prop_oneof![
        Just("pose_ms"),
        Just("robot_ms"),
        Just("heartbeat_hz"),
        Just("person_forget_s"),
        Just("max_people"),
        Just("model"),
        Just("bogus"),
    ];
    let value = prop_oneof![
        any::<i64>().prop_map(|v| v.to_string()),
        any::<f64>().prop_map(|v| format!("{v:?}")),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("\"x\"".to_string()),
        Just("true".to_string()),
    ];
    let section = prop_oneof![Just(""), Just("[watchdog]"), Just("[services]"), Just("[ipc]"), Just("[log]"), Just("[nope]")];
    prop::collection::vec((section, key, value), 0..12).prop_map(|items| {
        let mut s = String::new();
        for (sec, k, v) in items {
            s.push_str(&format!("{sec}\n{k} = {v}\n"));
        }
        s.into_bytes()
    })
}

fn frame_strategy() -> impl Strategy<Value = PoseFrame> {
    let coord = prop_oneof![
        8 => -2.0f32..2.0,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(-1e30f32),
        1 => any::<f32>(),
    ];
    (0u64..50, 0u64..4_000_000_000, 0u32..3, any::<u32>(), prop::array::uniform30(coord)).prop_map(
        |(seq, stamp, person, valid, c)| {
            let mut f = PoseFrame { seq, stamp_ns: stamp, person, valid, ..Default::default() };
            for (j, p) in f.joints.iter_mut().enumerate() {
                *p = [c[3 * j], c[3 * j + 1], c[3 * j + 2]];
            }
            f
        },
    )
}

proptest! {
    #![proptest_config(config(200))]

    #[test]
    fn csv_parser_never_panics(data in csv_like()) {
        csv_entry(&data);
    }

    #[test]
    fn kth_parser_never_panics(data in texty()) {
        kth_entry(&data);
    }

    #[test]
    fn acclaim_parsers_never_panic(a in texty(), m in texty()) {
        let mut data = a;
        data.push(0);
        data.extend_from_slice(&m);
        acclaim_entry(&data);
    }

    #[test]
    fn config_loader_never_panics(data in toml_like()) {
        config_entry(&data);
    }

    #[test]
    fn model_loader_never_panics_on_mutated_files(cut in 0usize..100_000, flips in prop::collection::vec((0usize..100_000, any::<u8>()), 0..6), reseal in any::<bool>()) {
        let mut b = small_model_bytes().clone();
        for (i, x) in flips {
            let n = b.len();
            b[i % n] ^= x;
        }
        if reseal && b.len() > 4 {
            let n = b.len() - 4;
            let crc = crc32fast::hash(&b[..n]);
            b[n..].copy_from_slice(&crc.to_le_bytes());
        }
        b.truncate(cut.min(b.len()));
        model_file_entry(&b);
    }

    #[test]
    fn arbitrary_bytes_never_panic_any_parser(data in prop::collection::vec(any::<u8>(), 0..600)) {
        csv_entry(&data);
        kth_entry(&data);
        acclaim_entry(&data);
        config_entry(&data);
        model_file_entry(&data);
    }
}

proptest! {
    #![proptest_config(config(48))]

    #[test]
    fn predictor_forecast_stays_finite_on_hostile_frame_streams(frames in prop::collection::vec(frame_strategy(), 1..120)) {
        let mut bytes = Vec::with_capacity(frames.len() * POSE_BYTES);
        for f in &frames {
            let mut b = [0u8; POSE_BYTES];
            encode_pose(f, &mut b);
            bytes.extend_from_slice(&b);
        }
        frames_entry(&bytes);
    }
}
