//! `forewarn fit` and `forewarn inspect` end to end, and the bundled default model.
//!
//! * the default model `models/synthetic-default.fwm` is regenerated with the command in
//!   `models/README.md` and compared with the shipped file: the same header (but for the
//!   recording's path in the provenance) and bit-identical arrays;
//! * `fit` on the HDM05 clips of one person writes a model that `inspect` reads;
//! * `inspect` names what is wrong with a damaged file.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_forewarn"))
}

fn run(args: &[&str]) -> std::process::Output {
    let out = Command::new(bin()).args(args).env("FOREWARN_LOG", "warn").output().expect("run forewarn");
    assert!(
        out.status.success(),
        "forewarn {args:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn repo(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(rel)
}

/// The regeneration commands of models/README.md, with the output paths moved to `dir`.
fn regenerate(dir: &Path) -> PathBuf {
    let readme = std::fs::read_to_string(repo("models/README.md")).expect("models/README.md");
    let block: Vec<&str> = readme
        .lines()
        .skip_while(|l| !l.starts_with("```sh"))
        .skip(1)
        .take_while(|l| !l.starts_with("```"))
        .filter(|l| l.trim_start().starts_with("forewarn "))
        .collect();
    assert_eq!(block.len(), 2, "models/README.md must hold the synth and fit commands in a ```sh block");
    let csv = dir.join("synthetic-default.csv");
    let fwm = dir.join("synthetic-default.fwm");
    for line in block {
        let args: Vec<String> = line
            .split_whitespace()
            .skip(1)
            .map(|a| match a {
                "target/synthetic-default.csv" => csv.display().to_string(),
                "models/synthetic-default.fwm" => fwm.display().to_string(),
                other => other.to_string(),
            })
            .collect();
        let mut a: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
        a.push("--no-progress");
        if a[0] == "synth" {
            a.pop();
        }
        run(&a);
    }
    fwm
}

#[test]
fn regenerating_the_default_model_reproduces_it() {
    let shipped = repo("models/synthetic-default.fwm");
    let want = forewarn::model_file::load(&shipped).expect("shipped default model loads");
    assert!(std::fs::metadata(&shipped).unwrap().len() <= 8 * 1024 * 1024, "default model must stay ≤ 8 MB");
    let dir = common::scratch("regen-default");
    let got = forewarn::model_file::load(&regenerate(&dir)).expect("regenerated model loads");
    // everything but the recording's path (which names the scratch folder) is identical
    let mut g = got.clone();
    g.provenance.recordings = want.provenance.recordings.clone();
    g.provenance.cycles = want.provenance.cycles.clone();
    assert_eq!(g, want, "regenerated model differs from models/synthetic-default.fwm");
    assert_eq!(got.provenance.cycles.len(), want.provenance.cycles.len());
    assert!(want.provenance.synthetic);
}

#[test]
fn fit_on_one_hdm05_person_writes_a_model_that_inspect_reads() {
    let train = common::data("hdm05-grab-deposit/train/1");
    let dir = common::scratch("fit-hdm05");
    let out = dir.join("bd.fwm");
    let report = dir.join("report.json");
    run(&[
        "fit",
        train.to_str().unwrap(),
        "--subject",
        "bd",
        "--downsample",
        "4",
        "--window-s",
        "1",
        "--horizon-s",
        "0.5",
        "--out",
        out.to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
        "--no-progress",
    ]);
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    for key in ["models", "reference_frames", "seconds_total", "seconds_per_model", "peak_memory_kb"] {
        assert!(r.get(key).is_some_and(|v| !v.is_null()), "report lacks {key}: {r}");
    }
    let m = forewarn::model_file::load(&out).unwrap();
    assert_eq!(r["models"].as_u64().unwrap() as usize, m.models.len());
    assert_eq!(m.cycles_used, 6, "six bd clips, one cycle each");
    assert!(m.provenance.recordings.iter().all(|p| p.contains("HDM_bd_")));
    assert_eq!(m.rate_hz, 30.0);
    assert_eq!((m.window, m.horizon), (30, 15));
    // the HDM05 subject's bones: a forearm is 0.2–0.35 m
    assert!(m.bone_lengths[5] > 0.2 && m.bone_lengths[5] < 0.35, "{:?}", m.bone_lengths);
    let text = run(&["inspect", out.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.contains(&format!("{} models", m.models.len())), "{text}");
    assert!(text.contains("HDM_bd_depositFloorR_001_120.amc"), "{text}");
    let js = run(&["inspect", "--json", out.to_str().unwrap()]);
    let js: serde_json::Value = serde_json::from_slice(&js.stdout).unwrap();
    assert_eq!(js["models"].as_u64().unwrap() as usize, m.models.len());
    assert_eq!(js["sigma_m_per_joint"].as_array().unwrap().len(), 10);
}

#[test]
fn inspect_names_a_damaged_file() {
    let dir = common::scratch("inspect-damaged");
    let p = dir.join("bad.fwm");
    let mut b = std::fs::read(repo("models/synthetic-default.fwm")).unwrap();
    let k = b.len() / 2;
    b[k] ^= 0xff;
    std::fs::write(&p, &b).unwrap();
    let out = Command::new(bin()).args(["inspect", p.to_str().unwrap()]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("CRC-32") && err.contains("bad.fwm"), "{err}");
    std::fs::write(&p, &b[..1000]).unwrap();
    let out = Command::new(bin()).args(["inspect", p.to_str().unwrap()]).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("truncated"));
}

#[test]
fn fit_rejects_bad_parameters_by_name() {
    let dir = common::scratch("fit-bad");
    let csv = dir.join("s.csv");
    run(&["synth", "--cycles", "3", "--rate", "30", "--out", csv.to_str().unwrap()]);
    let out = Command::new(bin())
        .args(["fit", csv.to_str().unwrap(), "--out", dir.join("x.fwm").to_str().unwrap(), "--horizon-s", "5"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("horizon"), "{err}");
}

#[test]
fn fit_can_detect_the_cycles_itself_and_names_the_file_when_it_finds_none() {
    let dir = common::scratch("fit-detect");
    let csv = dir.join("s.csv");
    run(&["synth", "--cycles", "5", "--rate", "30", "--out", csv.to_str().unwrap()]);
    let out = dir.join("d.fwm");
    let common_args =
        ["fit", csv.to_str().unwrap(), "--cycles", "detect", "--window-s", "2", "--horizon-s", "0.5", "--no-progress"];
    let mut args: Vec<&str> = common_args.to_vec();
    args.extend(["--out", out.to_str().unwrap()]);
    run(&args);
    let m = forewarn::model_file::load(&out).unwrap();
    // Five generated cycles; detection keeps the complete ones it finds between troughs.
    assert!((3..=5).contains(&m.cycles_used), "{} cycles detected", m.cycles_used);
    // 1000 peaks per cycle: no complete cycle in a ~70 s recording, a named error.
    let none = dir.join("none.fwm");
    let mut args: Vec<&str> = common_args.to_vec();
    args.extend(["--peaks-per-cycle", "1000", "--out", none.to_str().unwrap()]);
    let o = Command::new(bin()).args(&args).output().unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("s.csv") && err.contains("no complete cycle"), "{err}");
}
