//! The installed binary outside the repository: started with an empty working directory, it
//! finds its robot, model and configuration inside itself (`forewarn::assets`), and its error
//! messages print each cause once.

use std::path::Path;
use std::process::{Command, Output};

use crate::common;

fn forewarn_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_forewarn"))
        .args(args)
        .current_dir(dir)
        .env("FOREWARN_LOG", "info")
        .env("NO_COLOR", "1")
        .output()
        .expect("run forewarn")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

#[test]
fn run_finds_the_built_in_robot_and_model_from_an_empty_folder() {
    let dir = common::scratch("fresh_defaults");
    let o = forewarn_in(&dir, &["run", "--check-config"]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("configuration OK"), "{t}");
    assert!(t.contains("builtin:ur5e") && t.contains("builtin:synthetic-default"), "the fallback is logged: {t}");
    // --check-config says where the configuration and the model came from
    assert!(t.contains("config: none given"), "{t}");
    assert!(t.contains("model models/synthetic-default.fwm (not in the working directory: builtin:synthetic-default"), "{t}");
    // the same by name, with the built-in configuration
    let o = forewarn_in(
        &dir,
        &[
            "run",
            "--check-config",
            "--config",
            "builtin:config",
            "--model",
            "builtin:synthetic-default",
            "--robot-model",
            "builtin:ur5e",
        ],
    );
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("config: builtin:config (config/forewarn.toml as built into the binary)"), "{t}");
    assert!(t.contains("model builtin:synthetic-default (models/synthetic-default.fwm as built into the binary)"), "{t}");
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0, "nothing written");
}

#[test]
fn a_missing_or_unknown_file_is_a_clear_error_with_each_cause_once() {
    let dir = common::scratch("fresh_errors");
    // a path the user gave never falls back to the built-in copy
    let o = forewarn_in(&dir, &["run", "--check-config", "--robot-model", "my-robot.toml"]);
    let t = text(&o);
    assert!(!o.status.success());
    let err = t.lines().find(|l| l.starts_with("error:")).unwrap_or_else(|| panic!("no error line: {t}"));
    assert!(err.contains("my-robot.toml"), "{err}");
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
    assert!(!t.contains("panicked"), "{t}");

    let o = forewarn_in(&dir, &["run", "--check-config", "--robot-model", "builtin:ur10"]);
    let t = text(&o);
    assert!(!o.status.success());
    assert!(t.contains("builtin:ur10") && t.contains("known: builtin:ur5e"), "{t}");

    let o = forewarn_in(&dir, &["run", "--check-config", "--model", "builtin:nope"]);
    let t = text(&o);
    assert!(!o.status.success());
    assert!(t.contains("builtin:nope") && t.contains("builtin:synthetic-default"), "{t}");

    let o = forewarn_in(&dir, &["run", "--check-config", "--config", "missing.toml"]);
    let err = text(&o);
    assert!(!o.status.success());
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
}

#[cfg(feature = "tools")]
#[test]
fn demo_runs_from_an_empty_folder() {
    let dir = common::scratch("fresh_demo");
    let o = forewarn_in(&dir, &["demo", "--duration", "3", "--out", "out"]);
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("model builtin:synthetic-default"), "{t}");
    assert!(t.contains("comparison (same recording, same robot)"), "{t}");
    for f in ["synthetic-task.csv", "compare.png"] {
        assert!(dir.join("out").join(f).exists(), "{f} written");
    }
}
