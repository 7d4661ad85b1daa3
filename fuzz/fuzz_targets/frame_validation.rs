//! Per-frame validation and prediction on arbitrary pose frames: the bytes are cut into
//! 144-byte `PoseFrame`s (little-endian `repr(C)` layout) and stepped through a predictor
//! built on the synthetic test model. Every forecast must stay finite.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;

use forewarn::latency::codec::{POSE_BYTES, decode_pose};
use forewarn::predict::{Predictor, PredictorSettings};

#[allow(dead_code)]
#[path = "../../tests/testkit.rs"]
mod testkit;

fn model() -> &'static forewarn::model::Model {
    static M: OnceLock<forewarn::model::Model> = OnceLock::new();
    M.get_or_init(|| testkit::task_model(30.0, 3.0, 1.0, 0.5))
}

fuzz_target!(|data: &[u8]| {
    let Ok(mut p) = Predictor::new(model(), &PredictorSettings::default()) else { return };
    for chunk in data.chunks_exact(POSE_BYTES) {
        let Ok(f) = decode_pose(chunk) else { continue };
        let now = f.stamp_ns.wrapping_add(u64::from(f.person) % 1_000_000);
        let out = p.step(&f, now);
        for s in 0..out.steps {
            for j in 0..forewarn::skeleton::NUM_JOINTS {
                assert!(out.positions[s][j].iter().all(|v| v.is_finite()));
                assert!(out.sigma[s][j].is_finite());
            }
        }
    }
});
