//! The reachable rule's human acceleration (`[hazard.ssm] reach_accel_mps2`) is never below
//! what the data shows: the hands' largest acceleration in every shared recording (central
//! second differences at the recording's own rate, no smoothing) and the sudden reach's launch
//! (a step to its speed within one frame interval at the closed loop's rate). Prints the
//! 99.9th percentile and the largest value of each, for docs/predictive-separation.md.

use std::path::Path;

use forewarn::recording::{self, LoadOptions};
use forewarn::skeleton::Joint;
use forewarn::ssm::SsmSettings;

use crate::common;

fn hand_accels(path: &Path, out: &mut Vec<f64>) {
    let rec = recording::load(path, &LoadOptions::default()).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let dt = 1.0 / rec.rate_hz;
    for t in &rec.people {
        for j in [Joint::LHand as usize, Joint::RHand as usize] {
            for k in 1..t.frames.len().saturating_sub(1) {
                let ok = [k - 1, k, k + 1].iter().all(|&i| t.valid[i] & (1 << j) != 0);
                if !ok {
                    continue;
                }
                let (a, b, c) = (t.frames[k - 1][j], t.frames[k][j], t.frames[k + 1][j]);
                let acc: f64 = (0..3).map(|x| ((c[x] - 2.0 * b[x] + a[x]) / (dt * dt)).powi(2)).sum::<f64>().sqrt();
                out.push(acc);
            }
        }
    }
}

fn p999_max(v: &mut [f64]) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    let i = ((v.len() as f64 * 0.999).ceil() as usize).clamp(1, v.len()) - 1;
    (v[i], v[v.len() - 1])
}

#[test]
fn the_reachable_rules_acceleration_is_never_below_the_data() {
    fn amc_under(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
        let mut entries: Vec<_> = std::fs::read_dir(dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect();
        entries.sort();
        for p in entries {
            if p.is_dir() {
                amc_under(&p, out);
            } else if p.extension().is_some_and(|x| x == "amc") {
                out.push(p);
            }
        }
    }
    let mut files = Vec::new();
    amc_under(&common::data("hdm05-grab-deposit"), &mut files);
    assert!(files.len() >= 3, "the shared HDM05 clips: {files:?}");
    files.push(common::data("kth-handover-sample"));
    let mut all = Vec::new();
    for f in &files {
        let mut a = Vec::new();
        hand_accels(f, &mut a);
        assert!(!a.is_empty(), "{}: no hand acceleration", f.display());
        let (p, m) = p999_max(&mut a);
        println!("{}: hands p99.9 {p:.1} m/s², max {m:.1} m/s² ({} samples)", f.display(), a.len());
        all.extend(a);
    }
    let (p, m_rec) = p999_max(&mut all);
    // the sudden reach (forewarn cell --sudden-reach): rest → 2 m/s (ISO 13855's hand speed)
    // within one frame interval of the closed loop's 30 Hz
    let launch = 2.0 * 30.0;
    println!("all recordings: p99.9 {p:.1} m/s², max {m_rec:.1} m/s²; sudden reach launch {launch:.1} m/s²");
    let a = SsmSettings::default().reach_accel_mps2;
    assert!(a >= m_rec && a >= launch, "reach_accel_mps2 = {a} is below the data (max {m_rec:.1}, launch {launch:.1})");
}
