//! Recording readers on the real data in ../shared/data, the CSV round trip, synth →
//! inspect-recording, and parser robustness.

mod common;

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
