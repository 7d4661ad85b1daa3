//! Helpers shared by the integration-test binaries (`mod common;` in each).
#![allow(dead_code)]

use std::path::PathBuf;

/// The shared data folder: `$FOREWARN_SHARED`, else `../shared` beside the project root.
pub fn shared_dir() -> PathBuf {
    match std::env::var_os("FOREWARN_SHARED") {
        Some(p) => PathBuf::from(p),
        None => PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join("shared"),
    }
}

/// `../shared/data/<rel>`.
pub fn data(rel: &str) -> PathBuf {
    shared_dir().join("data").join(rel)
}

/// A fresh, empty scratch directory under the target dir, unique per test name.
pub fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("create scratch dir");
    d
}
