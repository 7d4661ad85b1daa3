//! Recording readers on the real data in ../shared/data, the CSV round trip, synth →
//! inspect-recording, and parser robustness.

use crate::common;

use std::path::PathBuf;

use forewarn::recording::{self, LoadOptions, Recording};
use forewarn::skeleton::{BONE_NAMES, BONES, dist3};

fn amc_clips() -> Vec<PathBuf> {
    let root = common::data("hdm05-grab-deposit");
    let mut out = Vec::new();
    for split in ["train", "test"] {
        for class in ["1", "3"] {
            let d = root.join(split).join(class);
            for e in std::fs::read_dir(&d).unwrap_or_else(|e| panic!("{}: {e}", d.display())) {
                let p = e.unwrap().path();
                if p.extension().is_some_and(|x| x == "amc") {
                    out.push(p);
                }
            }
        }
    }
    out.sort();
    out
}

fn bone_spread(rec: &Recording, b: usize) -> (f64, f64) {
    track_bone_spread(&rec.people[0], b)
}

fn track_bone_spread(t: &forewarn::recording::Track, b: usize) -> (f64, f64) {
    let (p, c) = BONES[b];
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for f in &t.frames {
        let l = dist3(&f[p], &f[c]);
        lo = lo.min(l);
        hi = hi.max(l);
    }
    (lo, hi)
}

/// Bones of the ten-joint skeleton that are single rigid Acclaim bones (see `recording::asf`).
const RIGID_ASF: [usize; 7] = [0, 3, 4, 5, 6, 7, 8];

#[test]
fn every_hdm05_clip_reads_with_plausible_heads_and_rigid_bones() {
    let clips = amc_clips();
    assert_eq!(clips.len(), 48, "SOURCE.md lists 48 clips");
    let mut composite_worst = [0.0f64; 9];
    for clip in &clips {
        let rec = recording::load(clip, &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        let name = clip.file_name().unwrap().to_string_lossy().to_string();
        assert_eq!(rec.rate_hz, 120.0);
        assert_eq!(rec.people.len(), 1);
        assert_eq!(rec.subject.as_deref(), name.split('_').nth(1));
        let t = &rec.people[0];
        assert!(t.frames.len() >= 170, "{name}: {} frames", t.frames.len());
        assert!(t.valid.iter().all(|&v| v == recording::ALL_VALID));
        // standing at the start: head (top) between 1.5 and 2.0 m, hip near 1 m
        let head_start = t.frames[0][3][2];
        let head_max = t.frames.iter().map(|f| f[3][2]).fold(f64::MIN, f64::max);
        assert!((1.5..=2.0).contains(&head_start), "{name}: head at {head_start}");
        assert!((1.5..=2.0).contains(&head_max), "{name}: head up to {head_max}");
        assert!((0.8..=1.2).contains(&t.frames[0][0][2]), "{name}: hip at {}", t.frames[0][0][2]);
        for b in RIGID_ASF {
            let (lo, hi) = bone_spread(&rec, b);
            assert!(hi - lo < 0.001, "{name} {}: {lo}..{hi} m", BONE_NAMES[b]);
            assert!(lo > 0.05, "{name} {}: {lo} m", BONE_NAMES[b]);
        }
        for b in 0..9 {
            let (lo, hi) = bone_spread(&rec, b);
            composite_worst[b] = composite_worst[b].max(hi - lo);
        }
        // the SOURCE.md sanity check of the right wrist (end of rradius) per class; measured
        // here: grabHighR peaks 1.569–1.679 m, depositFloorR lows 0.137–0.243 m
        let wz: Vec<f64> = t.frames.iter().map(|f| f[9][2]).collect();
        let (lo, hi) = wz.iter().fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        if name.contains("grabHighR") {
            assert!((1.50..=1.75).contains(&hi), "{name}: right wrist up to {hi}");
        } else {
            assert!((0.10..=0.30).contains(&lo), "{name}: right wrist down to {lo}");
        }
    }
    // spine–neck and neck–head span several Acclaim bones: they bend, within a few cm
    eprintln!("worst per-clip bone length spread (m): {composite_worst:?}");
    assert!(composite_worst[1] < 0.02 && composite_worst[2] < 0.05, "{composite_worst:?}");
}

#[test]
fn acclaim_forward_kinematics_keeps_all_thirty_bone_lengths() {
    use forewarn::recording::asf;
    for subject in ["bd", "bk", "dg", "mm"] {
        let asf_path = common::data(&format!("hdm05-grab-deposit/asf/HDM_{subject}.asf"));
        let skel = asf::read_asf(&asf_path).unwrap();
        assert_eq!(skel.bones.len(), 30);
        let clip = amc_clips().into_iter().find(|c| c.to_string_lossy().contains(&format!("HDM_{subject}_"))).unwrap();
        let frames = asf::parse_amc(&std::fs::read(&clip).unwrap(), &clip, &skel).unwrap();
        let mut ends = Vec::new();
        for f in frames.iter().step_by(7) {
            let root = skel.forward(f, &mut ends);
            for (b, bone) in skel.bones.iter().enumerate() {
                let start = bone.parent.map_or(root, |p| ends[p]);
                let l = dist3(&start, &ends[b]);
                assert!((l - bone.length * skel.metres_per_unit).abs() < 1e-9, "{subject} {}", bone.name);
            }
        }
    }
}

#[test]
fn amc_without_asf_flag_finds_its_skeleton_and_an_explicit_one_wins() {
    let clip = common::data("hdm05-grab-deposit/train/3/HDM_bd_grabHighR_001_120.amc");
    let found = forewarn::recording::asf::find_skeleton(&clip).unwrap();
    assert!(found.ends_with("asf/HDM_bd.asf"), "{}", found.display());
    let a = recording::load(&clip, &LoadOptions::default()).unwrap();
    assert_eq!(a.people[0].frames.len(), 253);
    let other = common::data("hdm05-grab-deposit/asf/HDM_mm.asf");
    let b = recording::load(&clip, &LoadOptions { asf: Some(other), ..Default::default() }).unwrap();
    assert_ne!(a.people[0].frames[0], b.people[0].frames[0], "another subject's skeleton gives other bones");
    let scratch = common::scratch("amc_alone");
    let lone = scratch.join("HDM_bd_grabHighR_001_120.amc");
    std::fs::copy(&clip, &lone).unwrap();
    let e = recording::load(&lone, &LoadOptions::default()).unwrap_err().to_string();
    assert!(e.contains("HDM_bd.asf") && e.contains("--asf"), "{e}");
}

#[test]
fn kth_sample_reads_as_giver_and_taker_facing_each_other() {
    let dir = common::data("kth-handover-sample");
    let rec = recording::load(&dir, &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(rec.rate_hz, 120.0);
    assert_eq!(rec.people.len(), 2);
    assert_eq!(rec.people[0].name, "giver");
    assert_eq!(rec.people[1].name, "taker");
    for t in &rec.people {
        assert_eq!(t.frames.len(), 801);
        assert!(t.valid.iter().all(|&v| v == recording::ALL_VALID));
        let f = &t.frames[0];
        assert!((0.85..0.93).contains(&f[0][2]), "{} hip z {}", t.name, f[0][2]);
        assert!((1.40..1.52).contains(&f[3][2]), "{} head z {}", t.name, f[3][2]);
        // arm bones of adult size; Motive's solved skeleton lets them vary a few cm
        for b in [4, 5, 7, 8] {
            let (lo, hi) = track_bone_spread(t, b);
            eprintln!("{} {}: {lo:.4}..{hi:.4} m", t.name, BONE_NAMES[b]);
            assert!(lo > 0.15 && hi < 0.40 && hi - lo < 0.08, "{} {}: {lo}..{hi}", t.name, BONE_NAMES[b]);
            if b == 4 || b == 7 {
                assert!(hi - lo < 0.001, "upper arms are rigid in the solve: {lo}..{hi}");
            }
        }
    }
    let gx = rec.people[0].frames[0][0][0];
    let tx = rec.people[1].frames[0][0][0];
    assert!((gx + 0.57).abs() < 0.05 && (tx - 0.68).abs() < 0.05, "hips at x {gx}, {tx}");
    // a single segment file loads its whole folder
    let one = recording::load(&dir.join("giver_hip_pose_saved.csv"), &LoadOptions::default()).unwrap();
    assert_eq!(one.people.len(), 2);
}

fn forewarn(args: &[&str]) -> (bool, String, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_forewarn"))
        .args(args)
        .env("FOREWARN_LOG", "warn")
        .output()
        .expect("run forewarn");
    (out.status.success(), String::from_utf8_lossy(&out.stdout).into(), String::from_utf8_lossy(&out.stderr).into())
}

#[test]
fn synth_then_inspect_recording_reports_nine_cycles() {
    let dir = common::scratch("synth9");
    let csv = dir.join("X.csv");
    let (ok, _, err) = forewarn(&["synth", "--rate", "60", "--cycles", "9", "--out", csv.to_str().unwrap()]);
    assert!(ok, "{err}");
    let (ok, out, err) = forewarn(&["inspect-recording", csv.to_str().unwrap(), "--json"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["cycles"], 9);
    assert_eq!(v["people"][0]["cycles"]["source"], "recorded");
    assert_eq!(v["rate_hz"], 60.0);
    assert_eq!(v["synthetic"], true);
    let frames = v["frames"].as_u64().unwrap();
    assert!((frames as f64 / 60.0 - v["duration_s"].as_f64().unwrap()).abs() < 1e-9);
    assert!((9.0 * 12.0..=9.0 * 16.0).contains(&(frames as f64 / 60.0)), "{frames} frames");
    assert_eq!(v["joints"].as_array().unwrap().len(), 10);
    // the detection agrees when the file's cycle_starts are removed
    let text = std::fs::read_to_string(&csv).unwrap();
    let stripped: String = text.lines().filter(|l| !l.starts_with("# cycle_starts")).map(|l| format!("{l}\n")).collect();
    let csv2 = dir.join("no_starts.csv");
    std::fs::write(&csv2, stripped).unwrap();
    let (ok, out, err) = forewarn(&["inspect-recording", csv2.to_str().unwrap(), "--json"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["cycles"], 9);
    assert_eq!(v["people"][0]["cycles"]["source"], "detected");
    // the text form says the same
    let (ok, out, _) = forewarn(&["inspect-recording", csv.to_str().unwrap()]);
    assert!(ok && out.contains("cycles    9 (recorded)") && out.contains("SYNTHETIC"), "{out}");
}

#[test]
fn inspect_recording_on_an_hdm05_clip_prints_the_json_keys() {
    let clip = common::data("hdm05-grab-deposit/train/3/HDM_bd_grabHighR_001_120.amc");
    let asf = common::data("hdm05-grab-deposit/asf/HDM_bd.asf");
    let (ok, out, err) = forewarn(&["inspect-recording", clip.to_str().unwrap(), "--asf", asf.to_str().unwrap(), "--json"]);
    assert!(ok, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["rate_hz"], 120.0);
    assert_eq!(v["frames"], 253);
    assert!((v["duration_s"].as_f64().unwrap() - 253.0 / 120.0).abs() < 1e-9);
    assert_eq!(v["joints"].as_array().unwrap().len(), 10);
    let arm = v["bone_length_median_m"]["r_shoulder-r_elbow"].as_f64().unwrap();
    assert!((0.2..0.35).contains(&arm), "upper arm {arm}");
    assert_eq!(v["synthetic"], false);
    // a malformed file: error naming file and line, non-zero exit
    let dir = common::scratch("bad_amc");
    let bad = dir.join("HDM_bd_grabHighR_001_120.amc");
    let mut bytes = std::fs::read(&clip).unwrap();
    bytes.truncate(bytes.len() / 2);
    bytes.extend_from_slice(b"\nrhumerus 1 2\n");
    std::fs::write(&bad, bytes).unwrap();
    let (ok, _, err) = forewarn(&["inspect-recording", bad.to_str().unwrap(), "--asf", asf.to_str().unwrap()]);
    assert!(!ok);
    assert!(err.contains("HDM_bd_grabHighR_001_120.amc:") && err.contains("expected 3 values for bone `rhumerus`"), "{err}");
}

#[test]
fn csv_round_trip_of_real_and_synthetic_recordings() {
    let dir = common::scratch("csv_rt");
    let kth = recording::load(&common::data("kth-handover-sample"), &LoadOptions::default()).unwrap();
    let clip =
        recording::load(&common::data("hdm05-grab-deposit/test/1/HDM_mm_depositFloorR_019_120.amc"), &LoadOptions::default())
            .unwrap();
    let mut syn =
        forewarn::synth::generate(&forewarn::synth::SynthSettings { cycles: 2, people: 2, rate_hz: 30.0, ..Default::default() })
            .unwrap();
    syn.people[1].valid[5] &= !(1 << 4);
    for (i, rec) in [kth, clip, syn].iter().enumerate() {
        let p = dir.join(format!("r{i}.csv"));
        recording::csv::write(&p, rec).unwrap();
        let back = recording::load(&p, &LoadOptions::default()).unwrap();
        assert_eq!(back.rate_hz, rec.rate_hz);
        assert_eq!((&back.subject, &back.task, back.synthetic), (&rec.subject, &rec.task, rec.synthetic));
        assert_eq!(back.cycle_starts, rec.cycle_starts);
        assert_eq!(back.people.len(), rec.people.len());
        for (a, b) in rec.people.iter().zip(&back.people) {
            assert_eq!(a.name, b.name);
            assert_eq!(a.valid, b.valid);
            assert_eq!(a.frames.len(), b.frames.len());
            for ((fa, fb), &v) in a.frames.iter().zip(&b.frames).zip(&a.valid) {
                for j in 0..10 {
                    if v & (1 << j) != 0 {
                        assert!(dist3(&fa[j], &fb[j]) < 1e-6, "{} joint {j}", a.name);
                    } else {
                        assert!(fb[j].iter().all(|x| x.is_nan()), "a missing joint reads back as NaN");
                    }
                }
            }
        }
    }
}

#[test]
fn hand_made_bvh_in_centimetres_gives_the_known_positions() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/tiny_cm.bvh");
    let rec = recording::load(&path, &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    assert!((rec.rate_hz - 30.0).abs() < 1e-3);
    let t = &rec.people[0];
    assert_eq!(t.frames.len(), 2);
    // frame 1: T-pose, 1.65 m tall → centimetres; Y up → z up
    let want1 = [
        [0.0, 0.0, 0.95],
        [0.0, 0.0, 1.10],
        [0.0, 0.0, 1.45],
        [0.0, 0.0, 1.70],
        [0.18, 0.0, 1.45],
        [0.46, 0.0, 1.45],
        [0.71, 0.0, 1.45],
        [-0.18, 0.0, 1.45],
        [-0.46, 0.0, 1.45],
        [-0.71, 0.0, 1.45],
    ];
    // frame 2: the body turned 90° about the vertical (left arm now points +y in the cell
    // frame) and the right elbow bent 90° so the forearm hangs down
    let want2 = [
        [0.0, 0.0, 0.95],
        [0.0, 0.0, 1.10],
        [0.0, 0.0, 1.45],
        [0.0, 0.0, 1.70],
        [0.0, 0.18, 1.45],
        [0.0, 0.46, 1.45],
        [0.0, 0.71, 1.45],
        [0.0, -0.18, 1.45],
        [0.0, -0.46, 1.45],
        [0.0, -0.46, 1.20],
    ];
    for (f, want) in [want1, want2].iter().enumerate() {
        for j in 0..10 {
            assert!(dist3(&t.frames[f][j], &want[j]) < 1e-6, "frame {f} joint {j}: {:?} vs {:?}", t.frames[f][j], want[j]);
        }
    }
    // an explicit unit overrides the guess
    let m = recording::load(&path, &LoadOptions { bvh_scale: Some(0.02), ..Default::default() }).unwrap();
    assert!((m.people[0].frames[0][3][2] - 3.40).abs() < 1e-6);
}

// ---------------------------------------------------------------------------------------------
// robustness: every parser returns Ok or an error naming the file, never panics

mod robustness {
    use super::*;
    use forewarn::recording::{asf, bvh, csv, inspect, kth};
    use proptest::prelude::*;
    use std::path::Path;
    use std::sync::OnceLock;

    struct Fixtures {
        amc: Vec<u8>,
        asf: Vec<u8>,
        skel: asf::Skeleton,
        kth: Vec<u8>,
        csv: Vec<u8>,
        bvh: Vec<u8>,
    }

    fn fixtures() -> &'static Fixtures {
        static F: OnceLock<Fixtures> = OnceLock::new();
        F.get_or_init(|| {
            let asf_path = common::data("hdm05-grab-deposit/asf/HDM_bk.asf");
            let amc = std::fs::read(common::data("hdm05-grab-deposit/train/3/HDM_bk_grabHighR_008_120.amc")).unwrap();
            let rec = forewarn::synth::generate(&forewarn::synth::SynthSettings {
                cycles: 1,
                people: 2,
                rate_hz: 30.0,
                ..Default::default()
            })
            .unwrap();
            let mut csv = Vec::new();
            csv::write_to(&mut csv, &rec, Path::new("synth.csv")).unwrap();
            let keep = csv[..40_000].iter().rposition(|&c| c == b'\n').unwrap() + 1;
            csv.truncate(keep);
            Fixtures {
                amc: amc[..amc.len().min(30_000)].to_vec(),
                asf: std::fs::read(&asf_path).unwrap(),
                skel: asf::read_asf(&asf_path).unwrap(),
                kth: std::fs::read(common::data("kth-handover-sample/taker_RHand_pose_saved.csv")).unwrap()[..20_000].to_vec(),
                csv,
                bvh: std::fs::read(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/tiny_cm.bvh")).unwrap(),
            }
        })
    }

    /// Run every parser on `bytes`; errors must name the file (and a line, for parse errors).
    fn all_parsers(bytes: &[u8]) {
        let f = fixtures();
        let check = |name: &str, r: Result<Option<Recording>, forewarn::recording::RecordingError>| match r {
            Ok(Some(rec)) => {
                let _ = inspect::inspect(&rec, &inspect::InspectSettings::default());
            }
            Ok(None) => {}
            Err(e) => {
                let msg = e.to_string();
                assert!(msg.starts_with(name), "error does not name the file: {msg}");
                if let forewarn::recording::RecordingError::Parse { expected, .. } = &e {
                    assert!(!expected.is_empty());
                    assert!(msg[name.len()..].starts_with(':'), "parse error without a line: {msg}");
                }
            }
        };
        check("fuzz.csv", csv::parse(bytes, Path::new("fuzz.csv")).map(Some));
        check("fuzz.asf", asf::parse_asf(bytes, Path::new("fuzz.asf")).map(|_| None));
        check("fuzz.amc", asf::to_recording(bytes, Path::new("fuzz.amc"), &f.skel, None).map(Some));
        check("fuzz.bvh", bvh::to_recording(bytes, Path::new("fuzz.bvh"), &LoadOptions::default()).map(Some));
        check("fuzz_seg.csv", kth::parse_segment(bytes, Path::new("fuzz_seg.csv")).map(|_| None));
    }

    fn real(i: usize) -> &'static [u8] {
        let f = fixtures();
        match i % 5 {
            0 => &f.amc,
            1 => &f.asf,
            2 => &f.kth,
            3 => &f.csv,
            _ => &f.bvh,
        }
    }

    fn huge() -> impl Strategy<Value = String> {
        prop_oneof![
            Just("1e308".to_string()),
            Just("-1e400".to_string()),
            Just("99999999999999999999999".to_string()),
            Just("nan".to_string()),
            Just("inf".to_string()),
            Just("-0".to_string()),
            Just("18446744073709551616".to_string()),
            any::<f64>().prop_map(|v| v.to_string()),
            any::<u64>().prop_map(|v| v.to_string()),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

        #[test]
        fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..3000)) {
            all_parsers(&bytes);
        }

        #[test]
        fn truncated_real_files_never_panic(which in 0usize..5, cut in 0.0f64..1.0) {
            let b = real(which);
            all_parsers(&b[..(b.len() as f64 * cut) as usize]);
        }

        #[test]
        fn mutated_real_files_never_panic(
            which in 0usize..5,
            edits in proptest::collection::vec((0.0f64..1.0, any::<u8>()), 1..20),
        ) {
            let mut b = real(which).to_vec();
            for (at, byte) in edits {
                let i = ((b.len() as f64 * at) as usize).min(b.len().saturating_sub(1));
                if !b.is_empty() {
                    b[i] = byte;
                }
            }
            all_parsers(&b);
        }

        #[test]
        fn huge_numbers_in_real_files_never_panic(
            which in 0usize..5,
            at in proptest::collection::vec(0.0f64..1.0, 1..6),
            nums in proptest::collection::vec(huge(), 6),
        ) {
            let text: String = real(which).iter().map(|&c| c as char).collect();
            let mut toks: Vec<String> = text.split(' ').map(|s| s.to_string()).collect();
            for (k, a) in at.iter().enumerate() {
                let i = ((toks.len() as f64 * a) as usize).min(toks.len() - 1);
                toks[i] = nums[k].clone();
            }
            let s = toks.join(" ");
            let bytes: Vec<u8> = s.chars().map(|c| c as u32 as u8).collect();
            all_parsers(&bytes);
        }
    }

    #[test]
    fn malformed_files_name_file_line_and_expectation() {
        let f = fixtures();
        // a CSV with a bad coordinate in its 12th line
        let text = String::from_utf8(f.csv.clone()).unwrap();
        let mut lines: Vec<String> = text.lines().map(|l| l.to_string()).collect();
        lines[11] = lines[11].replacen(",p1,", ",p1,oops,", 1);
        assert!(csv::parse(text.as_bytes(), Path::new("rec.csv")).is_ok());
        let e = csv::parse(lines.join("\n").as_bytes(), Path::new("rec.csv")).unwrap_err().to_string();
        assert!(e.starts_with("rec.csv:12: expected 32 comma-separated fields"), "{e}");
        // an ASF bone without a length
        let asf_text: String = f.asf.iter().map(|&c| c as char).collect();
        let bad = asf_text.replacen("length 7.", "lenght 7.", 1);
        let e = asf::parse_asf(bad.as_bytes(), Path::new("s.asf")).unwrap_err().to_string();
        assert!(e.starts_with("s.asf:") && e.contains("expected a `length` for bone lfemur"), "{e}");
    }
}
