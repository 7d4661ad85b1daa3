//! Hazard stage benchmarks: `HazardEngine::evaluate` and shape building, 60 predicted steps,
//! 10 spheres + 9 limb cones per step, the 6-link UR5e.
//!
//! * `hazard/far` — the person is more than 1 m from every link over the whole horizon; the
//!   robot runs its pick-and-place plan (robot state unchanged between iterations, so the
//!   per-state cache is warm: the common case when poses arrive faster than robot states or
//!   the robot loop republishes the same plan).
//! * `hazard/near` — limbs within 5 cm of several links (no contact), robot holding still, so
//!   every slot reaches the exact distances; warm robot cache.
//! * `hazard/far_new_state`, `hazard/near_new_state` — the same with a new robot state every
//!   iteration (validation, waypoint path bounds and forward kinematics redone).
//! * `hazard/contact` — the near scene's person walking into the holding arm: the first
//!   predicted contact half-way through the horizon, where the search stops (the slots'
//!   shapes are built only as far as it goes).
//! * `hazard/shapes` — building the 61 slots of spheres and cones alone.
//!
//! Inputs are fixed and deterministic (scripted scenes, no randomness). Each id is measured
//! twice: `hazard/*` in wall time (criterion's default) and `hazard_cpu/*` in thread CPU time,
//! because the shared machine ran at a load average of 10–13 on its 2 cores during these runs,
//! which inflates wall time by 3–6× with waiting for a core.
//!
//! Results history (median, `cargo bench --bench hazard -- --warm-up-time 1
//! --measurement-time 4`, 2-core x86_64, shared):
//! | date (UTC)       | what                                 | far     | far_new_state | near     | near_new_state | shapes  |
//! |------------------|--------------------------------------|---------|---------------|----------|----------------|---------|
//! | 2026-12-13 18:06 | first version, wall, load 12.7       | 26.6 µs | 40.7 µs       | 202.7 µs | 260.6 µs       | 32.7 µs |
//! | 2026-12-13 18:08 | same code, CPU time                  | 6.71 µs | 10.65 µs      | 50.9 µs  | 63.2 µs        | 7.68 µs |
//! | 2026-12-13 18:14 | + link-level branch and bound, CPU   | 3.44 µs | 7.49 µs       | 49.4 µs  | 62.7 µs        | 7.89 µs |
//! | 2026-12-13 22:06 | + reach term in radii, wall, load 1.5–3 | 3.73 µs | 8.51 µs     | 51.5 µs  | 66.7 µs        | 9.00 µs |
//! | 2026-12-13 22:06 | same run, CPU                        | 3.71 µs | 7.88 µs       | 50.5 µs  | 61.2 µs        | 8.26 µs |
//!
//! `hazard/contact` (added 2026-12-14 02:30, CPU, load < 1; first contact at 0.54 s): 21.0 µs
//! building all 61 slots' shapes before the search, **16.97 µs** building them as the search
//! reaches them (34 of 61 slots); far 3.62 → 3.61 µs and near 49.7 → 50.6 µs in the same runs
//! (no contact: every slot is searched either way).
//!
//! Geometry kernel moved into `geom`, shapes as parry3d values (2026-12-16 20:20–20:33, Intel
//! Xeon family 6 model 167, load 7.6–9.3; `main` 66bc5b7 and branch `geom` built first and run
//! alternately, four runs each, median of criterion's medians; details in `benches/README.md`):
//! far 7.16 → 6.87 µs wall, 3.58 → 3.58 µs CPU; near 99.8 → 98.4 µs wall, 49.1 → 49.4 µs CPU.
//!
//! Since 2026-12-24 each of `far`, `far_new_state`, `near`, `near_new_state` is measured for the
//! default rule (the continuous speed law, no predicted-contact search), `*_ramp` (the ramp with
//! the contact search, the default before) and `*_anticipate`; figures in `benches/README.md`.
//!
//! `near` makes 430 exact cone–capsule distance queries per evaluation (printed on stderr).
//! Targets (issue 5): far ≤ 5 µs, near ≤ 60 µs median.

use std::hint::black_box;
use std::path::Path;

use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use criterion::{BenchmarkGroup, Criterion, criterion_group, criterion_main};
use forewarn::forecast::Forecast;
use forewarn::hazard::{HazardEngine, HazardSettings};
use forewarn::plan::{PickPlaceSettings, pick_and_place};
use forewarn::robot::{Capsule, MAX_LINKS, RobotModel};
use forewarn::shapes::{ShapeBuffer, ShapeSettings};
use forewarn::skeleton::{NUM_JOINTS, Pose, Vec3};
use forewarn::speed_law::SpeedLaw;
use forewarn::wire::{HazardFlags, RobotState, reason};

const DT: f64 = 1.0 / 60.0;
const STEPS: usize = 60;
const STAMP: u64 = 5_000_000_000;

fn ur5e() -> RobotModel {
    RobotModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("models/robots/ur5e.toml")).expect("ur5e")
}

const TEMPLATE: [Vec3; NUM_JOINTS] = [
    [0.0, 0.0, 0.0],
    [0.0, 0.02, 0.25],
    [0.0, 0.04, 0.50],
    [0.0, 0.05, 0.65],
    [-0.18, 0.04, 0.45],
    [-0.22, 0.10, 0.20],
    [-0.20, 0.25, 0.02],
    [0.18, 0.04, 0.45],
    [0.22, 0.10, 0.20],
    [0.20, 0.25, 0.02],
];

fn forecast_from(poses: impl Fn(f64) -> Pose, sigma_rate: f64) -> Forecast {
    let mut f = Forecast::with_capacity(STEPS);
    f.pose_seq = 1;
    f.pose_stamp_ns = STAMP;
    f.dt_s = DT;
    f.steps = STEPS;
    f.current = poses(0.0);
    f.current_sigma = [0.01; NUM_JOINTS];
    for k in 0..STEPS {
        let t = (k + 1) as f64 * DT;
        f.positions[k] = poses(t);
        f.sigma[k] = [0.01 + sigma_rate * t; NUM_JOINTS];
    }
    f
}

fn far_scene(model: &RobotModel) -> (Forecast, RobotState) {
    let plan = pick_and_place(model, &PickPlaceSettings::default()).expect("plan");
    let t_mid = 0.5 * (plan.keyframes[2].2 + plan.keyframes[3].2);
    let mut st = RobotState::default();
    plan.fill_state(t_mid, STAMP, 1, 128, &mut st);
    let f = forecast_from(
        |t| {
            let mut p = [[0.0; 3]; NUM_JOINTS];
            for j in 0..NUM_JOINTS {
                p[j] = [TEMPLATE[j][0] + 0.2 * t, -1.9 + TEMPLATE[j][1] + 0.1 * t, 1.0 + TEMPLATE[j][2]];
            }
            p
        },
        0.03,
    );
    (f, st)
}

/// The person's joints stacked alongside the robot's vertical column (links 0–2), on its −y
/// side, `gap` from contact; bones run parallel to the links, so nothing crosses the robot.
fn near_pose(caps: &[Capsule; MAX_LINKS], radii: &[f64; NUM_JOINTS], gap: f64) -> Pose {
    // Joint → (link, position along it).
    let at: [(usize, f64); NUM_JOINTS] =
        [(0, 0.1), (0, 0.9), (1, 0.3), (1, 0.6), (1, 0.45), (1, 0.9), (2, 0.3), (1, 0.5), (2, 0.1), (2, 0.6)];
    let mut p = [[0.0; 3]; NUM_JOINTS];
    for j in 0..NUM_JOINTS {
        let (l, u) = at[j];
        let c = &caps[l];
        let off = c.r + radii[j] + gap;
        for d in 0..3 {
            p[j][d] = c.a[d] + u * (c.b[d] - c.a[d]);
        }
        p[j][1] -= off;
    }
    p
}

/// The arm stretched up and holding still (shoulder pan 90°, so the links' lateral offsets run
/// along x): its robot state, link capsules and the radius of each joint's sphere at σ = 1 cm.
fn holding_arm(model: &RobotModel, settings: &HazardSettings) -> (RobotState, [Capsule; MAX_LINKS], [f64; NUM_JOINTS]) {
    let mut st = RobotState::default();
    let q = [std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2, 0.0, -std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0, 0.0];
    st.seq = 1;
    st.stamp_ns = STAMP;
    st.plan_start_ns = STAMP;
    st.plan_dt_ns = 8_000_000;
    st.n_joints = 6;
    st.n_plan = 128;
    for j in 0..8 {
        st.q[j] = q[j] as f32;
    }
    for i in 0..128 {
        st.plan[i] = st.q;
    }
    let mut caps = [Capsule::default(); MAX_LINKS];
    model.capsules_into(&q, &mut caps);
    let mut radii = [0.0; NUM_JOINTS];
    for j in 0..NUM_JOINTS {
        radii[j] = settings.shapes.z * 0.01 + settings.shapes.body_margin_m[j];
    }
    (st, caps, radii)
}

fn near_scene(model: &RobotModel, settings: &HazardSettings) -> (Forecast, RobotState) {
    let (st, caps, radii) = holding_arm(model, settings);
    let mut gap = 0.005 + settings.ssm.robot_uncertainty_m;
    loop {
        let pose = near_pose(&caps, &radii, gap);
        let f = forecast_from(|_| pose, 0.0);
        let mut e = HazardEngine::new(model.clone(), settings.clone()).expect("engine");
        let mut out = HazardFlags::default();
        e.evaluate(&f, Some(&st), STAMP, &mut out);
        if out.reasons & reason::PREDICTED_CONTACT == 0 {
            let close = e.separation_per_link().iter().filter(|d| **d < 0.05).count();
            assert!(close >= 3, "only {close} links within 5 cm at gap {gap}: {:?}", e.separation_per_link());
            assert!(e.separation_per_link().iter().all(|d| *d > 0.0));
            return (f, st);
        }
        gap += 0.005;
        assert!(
            gap < 0.05,
            "no contact-free near scene: limbs {:#x} links {:#x} sep {:?}",
            out.limbs,
            out.links,
            e.separation_per_link()
        );
    }
}

/// The person of the near scene walking into the holding arm at 0.6 m/s from 0.35 m away: the
/// first predicted contact lies about half-way through the horizon.
fn contact_scene(model: &RobotModel, settings: &HazardSettings) -> (Forecast, RobotState) {
    let (st, caps, radii) = holding_arm(model, settings);
    (forecast_from(|t| near_pose(&caps, &radii, 0.35 - 0.6 * t), 0.0), st)
}

/// Thread CPU time (`CLOCK_THREAD_CPUTIME_ID`): on a shared machine whose other users keep the
/// two cores busy, wall time mostly measures waiting for a core; CPU time measures the work.
struct ThreadCpu;

static WALL: WallTime = WallTime;

impl Measurement for ThreadCpu {
    type Intermediate = std::time::Duration;
    type Value = std::time::Duration;
    fn start(&self) -> Self::Intermediate {
        let t = rustix::time::clock_gettime(rustix::time::ClockId::ThreadCPUTime);
        std::time::Duration::new(t.tv_sec as u64, t.tv_nsec as u32)
    }
    fn end(&self, i: Self::Intermediate) -> Self::Value {
        self.start().saturating_sub(i)
    }
    fn add(&self, a: &Self::Value, b: &Self::Value) -> Self::Value {
        *a + *b
    }
    fn zero(&self) -> Self::Value {
        std::time::Duration::ZERO
    }
    fn to_f64(&self, v: &Self::Value) -> f64 {
        v.as_nanos() as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        WALL.formatter()
    }
}

fn benches_wall(c: &mut Criterion) {
    let mut g = c.benchmark_group("hazard");
    all(&mut g);
    g.finish();
}

fn benches_cpu(c: &mut Criterion<ThreadCpu>) {
    let mut g = c.benchmark_group("hazard_cpu");
    all(&mut g);
    g.finish();
}

fn all<M: Measurement>(g: &mut BenchmarkGroup<'_, M>) {
    let model = ur5e();
    let settings = HazardSettings::default();
    // the rule before the continuous law (ramp + predicted-contact search): the `*_ramp` pairs
    // give the default's cost against it in the same run
    let ramp = HazardSettings { speed_law: SpeedLaw::Ramp, predicted_contact: true, ..HazardSettings::default() };
    let anticipate = HazardSettings { anticipate: true, ..HazardSettings::default() };
    for (suffix, settings) in [("", &settings), ("_ramp", &ramp), ("_anticipate", &anticipate)] {
        let (f_far, st_far) = far_scene(&model);
        let mut engine = HazardEngine::new(model.clone(), settings.clone()).expect("engine");
        let mut out = HazardFlags::default();
        engine.evaluate(&f_far, Some(&st_far), STAMP, &mut out);
        assert!(out.min_separation_m > 1.0 && out.reasons & reason::PREDICTED_CONTACT == 0, "far scene is not far: {out:?}");
        g.bench_function(format!("far{suffix}"), |b| {
            b.iter(|| engine.evaluate(black_box(&f_far), Some(black_box(&st_far)), STAMP, &mut out))
        });
        let mut st = st_far;
        g.bench_function(format!("far_new_state{suffix}"), |b| {
            b.iter(|| {
                st.seq += 1;
                engine.evaluate(black_box(&f_far), Some(black_box(&st)), STAMP, &mut out)
            })
        });

        let (f_near, st_near) = near_scene(&model, settings);
        let mut engine = HazardEngine::new(model.clone(), settings.clone()).expect("engine");
        engine.evaluate(&f_near, Some(&st_near), STAMP, &mut out);
        let q0 = engine.counters().exact_queries;
        engine.evaluate(&f_near, Some(&st_near), STAMP, &mut out);
        eprintln!(
            "near{suffix}: {} exact distance queries per evaluation, level {}",
            engine.counters().exact_queries - q0,
            out.level
        );
        g.bench_function(format!("near{suffix}"), |b| {
            b.iter(|| engine.evaluate(black_box(&f_near), Some(black_box(&st_near)), STAMP, &mut out))
        });
        let mut st = st_near;
        g.bench_function(format!("near_new_state{suffix}"), |b| {
            b.iter(|| {
                st.seq += 1;
                engine.evaluate(black_box(&f_near), Some(black_box(&st)), STAMP, &mut out)
            })
        });
    }

    let settings = ramp;
    let mut out = HazardFlags::default();
    let (f_contact, st_contact) = contact_scene(&model, &settings);
    let mut engine = HazardEngine::new(model.clone(), settings.clone()).expect("engine");
    engine.evaluate(&f_contact, Some(&st_contact), STAMP, &mut out);
    assert!(out.reasons & reason::PREDICTED_CONTACT != 0 && out.time_to_contact_s > 0.3, "contact scene: {out:?}");
    eprintln!(
        "contact: first contact in {:.3} s, {} of {} slots built",
        out.time_to_contact_s,
        engine.human_shapes().len(),
        STEPS + 1
    );
    g.bench_function("contact", |b| {
        b.iter(|| engine.evaluate(black_box(&f_contact), Some(black_box(&st_contact)), STAMP, &mut out))
    });

    let mut buf = ShapeBuffer::new(STEPS);
    let s = ShapeSettings::default();
    let (f_far, _) = far_scene(&model);
    g.bench_function("shapes", |b| b.iter(|| buf.build(black_box(&f_far), &s)));
}

criterion_group!(wall, benches_wall);
criterion_group! {
    name = cpu;
    config = Criterion::default().with_measurement(ThreadCpu);
    targets = benches_cpu
}
criterion_main!(wall, cpu);
