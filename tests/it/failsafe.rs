//! Fail-safe end to end, measured **at the robot**: `forewarn run` (the built binary) with the
//! obeying `forewarn robot-sim` as the control loop and a real HDM05 recording replayed by
//! `forewarn replay` (or, for the hostile frames, published by this test as the tracker), each
//! its own process over real shared memory. Every fault — SIGKILL of the sidecar, SIGKILL of the
//! pose publisher, a silent robot-state link, a forged hazard publisher, garbage and hostile pose
//! frames beside the robot — must end with the robot standing still, within the bound its
//! settings give; hostile frames while motion is allowed must never let the robot run faster
//! than the ISO rule permits at the person's true separation.
//!
//! The robot's motion is read from robot-sim's `--trace` (one CSV row per 8 ms control cycle,
//! stamped with `CLOCK_MONOTONIC`, the same clock as this process's `monotonic_ns`), so the time
//! to standstill is the robot's own: fault (the kill, as this process sent it) → the first cycle
//! at rate 0. Each test prints it with its bound.
//!
//! # The bounds and their margin
//! Each bound is the sum of the system's own terms: the detection time (robot-sim's watchdog,
//! or the sidecar's `watchdog.pose_ms` / `watchdog.robot_ms` plus its tick — half a heartbeat
//! period — that publishes the STOP), one control cycle (the robot reads flags once a cycle),
//! and the robot's stopping time `T_s(f)` from its stopping table at the speed fraction it was
//! running (follower decelerates to standstill within it). On top of that sum every
//! assertion allows [`SLACK_MS`] of scheduling delay: CI is a loaded 2-core machine where the
//! three processes, this test's siblings and other builds compete for the CPUs, and a process
//! may wait that long before its next cycle runs. The slack is what the *machine* may add, not
//! what the system may take: a missing term (no watchdog, a stop at the wrong rate) overshoots
//! by far more than 200 ms (a whole stopping time is ≥ 300 ms).
//!
//! The last test is the closed-loop soak, shortened to 15 s.
//!
//! Every test has its own service prefix (test name + pid), so the tests run in parallel.
// the soak's scene helpers serve the closed-loop soak only, which needs the tools (its truth)
#![cfg_attr(not(feature = "tools"), allow(dead_code))]

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::common::{self, Proc};
use forewarn::clock::monotonic_ns;
use forewarn::follower::cause;
use forewarn::ipc::{Capacities, Ipc, Receiver, ServiceNames};
use forewarn::plan::{PickPlaceSettings, pick_and_place};
use forewarn::robot::{Capsule, MAX_JOINTS, MAX_LINKS, RobotModel};
use forewarn::skeleton::{NUM_JOINTS, Pose};
use forewarn::wire::{ALL_JOINTS_VALID, HazardFlags, Level, PoseFrame, reason};

/// A real recording: HDM05, subject bk, "grab high" (120 Hz, replayed at 60 Hz: the rate the
/// sidecar's model expects; the motion plays at half speed).
const CLIP: &str = "hdm05-grab-deposit/train/3/HDM_bk_grabHighR_005_120.amc";
/// Replay rate, Hz.
const RATE_HZ: f64 = 60.0;
/// robot-sim `--watchdog-ms`.
const WATCHDOG_MS: f64 = 150.0;
/// Sidecar `--pose-watchdog-ms` and `--robot-watchdog-ms`.
const POSE_MS: f64 = 200.0;
const ROBOT_MS: f64 = 200.0;
/// Sidecar `--heartbeat-hz`: its tick (which publishes a watchdog's STOP) runs at twice this.
const HEARTBEAT_HZ: f64 = 20.0;
/// robot-sim's control period at its default 125 Hz, ms.
const CYCLE_MS: f64 = 8.0;
/// Scheduling slack on every bound (see the module doc).
const SLACK_MS: f64 = 200.0;

fn prefix(test: &str) -> String {
    format!("fwfs-{test}-{}", std::process::id())
}

fn robot_model() -> RobotModel {
    RobotModel::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join(forewarn::robot::DEFAULT_ROBOT_FILE)).expect("robot")
}

/// One row of robot-sim's `--trace`.
#[derive(Debug, Clone, Copy)]
struct Row {
    t_ns: u64,
    path_s: f64,
    rate: f64,
    target: f64,
    level: u32,
    causes: u32,
    latched: bool,
    speed_fraction: f64,
    max_joint_speed: f64,
    accepted: u64,
    publisher_changes: u64,
}

/// Reads the trace (a row still being written at the end is skipped).
fn read_trace(path: &Path) -> Vec<Row> {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let mut lines = text.lines();
    if let Some(h) = lines.next() {
        assert!(h.starts_with("t_ns,path_s,rate,target,level,causes,latched"), "unexpected trace header {h:?}");
    }
    lines
        .filter_map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            if v.len() != 12 {
                return None;
            }
            Some(Row {
                t_ns: v[0].parse().ok()?,
                path_s: v[1].parse().ok()?,
                rate: v[2].parse().ok()?,
                target: v[3].parse().ok()?,
                level: v[4].parse().ok()?,
                causes: v[5].parse().ok()?,
                latched: v[6] == "1",
                speed_fraction: v[7].parse().ok()?,
                max_joint_speed: v[8].parse().ok()?,
                accepted: v[9].parse().ok()?,
                publisher_changes: v[11].parse().ok()?,
            })
        })
        .collect()
}

/// First row at or after `from_ns` from which the robot stands still for good (up to `until_ns`).
fn standstill(rows: &[Row], from_ns: u64, until_ns: u64) -> Option<Row> {
    let window: Vec<&Row> = rows.iter().filter(|r| r.t_ns >= from_ns && r.t_ns <= until_ns).collect();
    let last_moving = window.iter().rposition(|r| r.rate != 0.0);
    match last_moving {
        None => window.first().map(|r| **r),
        Some(i) => window.get(i + 1).map(|r| **r),
    }
}

/// The stopping time the robot had to respect: `T_s(f)` of its stopping table at the highest
/// speed fraction it ran at between `from_ns` and `to_ns`, ms.
fn stopping_time_ms(model: &RobotModel, rows: &[Row], from_ns: u64, to_ns: u64) -> f64 {
    let f =
        rows.iter().filter(|r| r.t_ns + 20_000_000 >= from_ns && r.t_ns <= to_ns).map(|r| r.speed_fraction).fold(0.0, f64::max);
    let mut theta = [0.0; MAX_JOINTS];
    model.stopping_at(f, &mut theta) * 1e3
}

fn ms(ns: u64) -> f64 {
    ns as f64 / 1e6
}

/// Where the replayed person stands.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Placement {
    /// Across the cell, ≈ 2.6 m from the robot's base: the robot runs free.
    Far,
    /// Beside the robot's tool, inside the protective distance of even a standing robot.
    Near,
    /// In front of the robot's start pose, 1.4 m from its tool: the robot slows and stops as
    /// the person reaches.
    Bench,
}

/// The clip's poses and the `--offset` that places its first frame's centroid.
fn placed_clip(at: Placement, model: &RobotModel) -> (Vec<Pose>, [f64; 3]) {
    let rec = forewarn::recording::load(&common::data(CLIP), &Default::default()).expect("load the HDM05 clip");
    let frames = rec.people[0].frames.clone();
    let c = {
        let p = &frames[0];
        let mut m = [0.0; 3];
        for j in p {
            for v in 0..3 {
                m[v] += j[v] / NUM_JOINTS as f64;
            }
        }
        m
    };
    let base = [0.0, 1.75];
    let target = match at {
        Placement::Far => [base[0], base[1] - 2.6],
        Placement::Near | Placement::Bench => {
            let plan = pick_and_place(model, &PickPlaceSettings::default()).expect("plan");
            let mut q = [0.0; MAX_JOINTS];
            plan.config_at(0.0, &mut q);
            let tcp = model.tcp_position(&q);
            [tcp[0], tcp[1] - if at == Placement::Near { 0.35 } else { 1.4 }]
        }
    };
    let offset = [target[0] - c[0], target[1] - c[1], 0.0];
    let placed = frames
        .iter()
        .map(|p| {
            let mut o = *p;
            for j in o.iter_mut() {
                for v in 0..3 {
                    j[v] += offset[v];
                }
            }
            o
        })
        .collect();
    (placed, offset)
}

/// Fastest walking speed of the soak scene's person between the two places, m/s.
const WALK_MPS: f64 = 1.5;

/// One loop of the soak's scene, replayed at [`RATE_HZ`]: the person does the clip at the bench
/// in front of the robot ([`Placement::Bench`]: the robot slows and stops as they reach), walks
/// back to the far side of the cell, does the clip there ([`Placement::Far`]: the robot runs
/// free) and walks back to the bench. So the robot keeps cycling for the whole soak instead of
/// standing at the one path position a looped reach keeps inside the protective distance.
struct Scene {
    /// The poses, one per frame.
    poses: Vec<Pose>,
    /// The frames of the loop during which the person works at the far place.
    far: std::ops::Range<usize>,
}

fn soak_scene(model: &RobotModel) -> Scene {
    let (bench, _) = placed_clip(Placement::Bench, model);
    let (far, _) = placed_clip(Placement::Far, model);
    // A minimum-jerk walk between two poses, joint by joint: its peak speed is 1.875 × the
    // mean, held to WALK_MPS.
    let walk = |a: &Pose, b: &Pose| -> Vec<Pose> {
        let d = (0..NUM_JOINTS).map(|j| (0..3).map(|v| (b[j][v] - a[j][v]).powi(2)).sum::<f64>().sqrt()).fold(0.0, f64::max);
        let n = ((1.875 * d / WALK_MPS) * RATE_HZ).ceil().max(RATE_HZ) as usize;
        (1..=n)
            .map(|k| {
                let t = k as f64 / (n + 1) as f64;
                let s = t * t * t * (10.0 - 15.0 * t + 6.0 * t * t);
                let mut p = *a;
                for (j, joint) in p.iter_mut().enumerate() {
                    for v in 0..3 {
                        joint[v] += s * (b[j][v] - a[j][v]);
                    }
                }
                p
            })
            .collect()
    };
    let mut poses = bench.clone();
    poses.extend(walk(&bench[bench.len() - 1], &far[0]));
    let start = poses.len();
    poses.extend_from_slice(&far);
    let far_frames = start..poses.len();
    poses.extend(walk(&far[far.len() - 1], &bench[0]));
    Scene { poses, far: far_frames }
}

/// Writes the scene as a forewarn CSV into `dir` and reads it back, so the poses the test
/// judges contact by are exactly the replayed ones (the CSV rounds to 1 µm).
fn write_scene(dir: &Path, scene: &mut Scene) -> PathBuf {
    use forewarn::recording::{ALL_VALID, Recording, Track};
    let path = dir.join("soak-scene.csv");
    let mut track = Track::new("p0");
    track.frames = scene.poses.clone();
    track.valid = vec![ALL_VALID; track.frames.len()];
    let rec = Recording {
        source: path.clone(),
        rate_hz: RATE_HZ,
        subject: None,
        task: Some("soak-scene".into()),
        synthetic: false,
        cycle_starts: None,
        people: vec![track],
    };
    forewarn::recording::csv::write(&path, &rec).expect("write the soak scene");
    let back = forewarn::recording::load(&path, &Default::default()).expect("read the soak scene back");
    assert_eq!(back.people[0].frames.len(), scene.poses.len(), "the soak scene read back");
    scene.poses = back.people[0].frames.clone();
    path
}

/// The sidecar, the robot and (optionally) the replay, on one prefix; this process watches the
/// hazard flags.
struct Rig {
    dir: PathBuf,
    prefix: String,
    names: ServiceNames,
    ipc: Ipc,
    flags: Receiver<HazardFlags>,
    seen: Vec<HazardFlags>,
    trace: PathBuf,
    model: RobotModel,
    sidecar: Option<Proc>,
    robot: Option<Proc>,
    replay: Option<Proc>,
}

fn sidecar_args(prefix: &str) -> Vec<String> {
    [
        "run",
        "--model",
        "builtin:synthetic",
        "--service-prefix",
        prefix,
        "--stats-interval-s",
        "1",
        "--pose-watchdog-ms",
        &format!("{POSE_MS}"),
        "--robot-watchdog-ms",
        &format!("{ROBOT_MS}"),
        "--heartbeat-hz",
        &format!("{HEARTBEAT_HZ}"),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

impl Rig {
    /// Starts the sidecar (and waits for its first heartbeat), the obeying robot, and with
    /// `replay` the clip placed at `at`, looped at [`RATE_HZ`].
    fn start(test: &str, at: Placement, replay: bool) -> Rig {
        Self::start_with(test, at, replay, None)
    }

    /// As [`Rig::start`]; `frames`: the replay ends after that many frames.
    fn start_with(test: &str, at: Placement, replay: bool, frames: Option<u64>) -> Rig {
        let dir = common::scratch(&format!("failsafe_{test}"));
        let what = replay.then(|| {
            let (_, off) = placed_clip(at, &robot_model());
            (common::data(CLIP), Some(off))
        });
        Self::start_in(dir, test, what, frames)
    }

    /// As [`Rig::start_with`], replaying the recording `scene` (looped, as it is: no offset)
    /// written into the rig's folder by `write`.
    fn start_scene(test: &str, write: impl FnOnce(&Path) -> PathBuf, frames: Option<u64>) -> Rig {
        let dir = common::scratch(&format!("failsafe_{test}"));
        let scene = write(&dir);
        Self::start_in(dir, test, Some((scene, None)), frames)
    }

    /// The rig in `dir`; `replay`: the recording looped and its `--offset`.
    fn start_in(dir: PathBuf, test: &str, replay: Option<(PathBuf, Option<[f64; 3]>)>, frames: Option<u64>) -> Rig {
        let prefix = prefix(test);
        let names = ServiceNames::with_prefix(&prefix);
        let ipc = Ipc::open(&format!("fwfs-{test}-watch"), &names, &Capacities::default()).expect("ipc");
        let flags = ipc.hazard_receiver().expect("hazard receiver");
        let model = robot_model();
        let mut rig = Rig {
            trace: dir.join("robot-trace.csv"),
            sidecar: None,
            robot: None,
            replay: None,
            dir,
            prefix,
            names,
            ipc,
            flags,
            seen: Vec::new(),
            model,
        };
        rig.start_sidecar("sidecar");
        let wd = format!("{WATCHDOG_MS}");
        let trace = rig.trace.to_str().expect("utf-8").to_string();
        rig.robot = Some(Proc::spawn_piped(
            "robot-sim",
            &rig.dir,
            &["robot-sim", "--service-prefix", &rig.prefix, "--watchdog-ms", &wd, "--trace", &trace],
        ));
        if let Some((clip, off)) = replay {
            let rate = format!("{RATE_HZ}");
            let mut args =
                vec!["replay", clip.to_str().expect("utf-8"), "--rate", &rate, "--loop", "--service-prefix", &rig.prefix];
            let off = off.map(|o| format!("{},{},{}", o[0], o[1], o[2]));
            if let Some(o) = &off {
                args.extend(["--offset", o]);
            }
            let n = frames.map(|n| n.to_string());
            if let Some(n) = &n {
                args.extend(["--frames", n]);
            }
            rig.replay = Some(Proc::spawn("replay", &rig.dir, &args));
        }
        rig
    }

    fn start_sidecar(&mut self, name: &str) {
        let args = sidecar_args(&self.prefix);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let started = monotonic_ns();
        self.sidecar = Some(Proc::spawn(name, &self.dir, &args));
        let up = self.poll_until(Duration::from_secs(60), |f| f.publish_ns > started);
        assert!(up, "the sidecar published nothing within 60 s:\n{}", self.sidecar.as_ref().map(Proc::log).unwrap_or_default());
    }

    /// Reads the flags that arrived into `seen`; true once `done` held for one of them.
    fn poll_until(&mut self, timeout: Duration, mut done: impl FnMut(&HazardFlags) -> bool) -> bool {
        let t0 = Instant::now();
        loop {
            let mut hit = false;
            while let Some(f) = self.flags.receive().expect("receive flags") {
                hit |= done(&f);
                self.seen.push(f);
            }
            if hit {
                return true;
            }
            if t0.elapsed() > timeout {
                return false;
            }
            let _ = self.flags.wait_wakeup(Duration::from_millis(5));
        }
    }

    /// Keeps reading the flags for `d`.
    fn watch(&mut self, d: Duration) {
        self.poll_until(d, |_| false);
    }

    fn robot(&mut self) -> &mut Proc {
        self.robot.as_mut().expect("robot-sim")
    }

    fn rows(&self) -> Vec<Row> {
        read_trace(&self.trace)
    }

    /// Waits until the robot runs at ≥ `rate` (the trace is flushed every 0.2 s).
    fn wait_moving(&mut self, rate: f64, timeout: Duration) -> Row {
        let t0 = Instant::now();
        loop {
            if let Some(r) = self.rows().iter().rev().take(5).find(|r| r.rate >= rate) {
                return *r;
            }
            assert!(
                t0.elapsed() < timeout,
                "the robot never ran at rate ≥ {rate} within {timeout:?}; last rows {:?}\nsidecar log:\n{}",
                self.rows().iter().rev().take(3).collect::<Vec<_>>(),
                self.sidecar.as_ref().map(Proc::log).unwrap_or_default()
            );
            self.watch(Duration::from_millis(50));
        }
    }

    /// Stops robot-sim (SIGTERM: it flushes its trace) and returns the whole trace.
    /// After hostile input: the last flags watched, the sidecar still alive, then [`Rig::finish`].
    fn finish_with_sidecar_alive(&mut self) -> Vec<Row> {
        self.watch(Duration::from_millis(300));
        let alive = self.sidecar.as_mut().expect("sidecar").child.try_wait().expect("try_wait").is_none();
        let rows = self.finish();
        assert!(alive, "the sidecar died on hostile input:\n{}", self.sidecar.as_ref().map(Proc::log).unwrap_or_default());
        rows
    }

    fn finish(&mut self) -> Vec<Row> {
        let robot = self.robot();
        robot.terminate();
        let exited = robot.wait_exit(Duration::from_secs(10));
        assert!(exited.is_some_and(|s| s.success()), "robot-sim did not end cleanly:\n{}", robot.log());
        let rows = self.rows();
        assert!(rows.len() > 100, "robot-sim traced only {} cycles", rows.len());
        rows
    }
}

/// (a) The sidecar dies (SIGKILL: no goodbye of any kind) while the robot moves: robot-sim's
/// watchdog sees the silence and stops the robot — within its watchdog + one cycle + its stopping
/// time.
#[test]
fn sigkill_of_the_sidecar_stops_the_moving_robot_within_its_watchdog_and_stopping_time() {
    let mut rig = Rig::start("kill_sidecar", Placement::Far, true);
    rig.wait_moving(0.9, Duration::from_secs(40));
    let kill_ns = monotonic_ns();
    rig.sidecar.as_mut().expect("sidecar").kill();
    std::thread::sleep(Duration::from_millis(1500));
    let rows = rig.finish();
    let end = rows.last().expect("rows").t_ns;
    let before = rows.iter().rev().find(|r| r.t_ns < kill_ns).expect("a cycle before the kill");
    assert!(before.rate > 0.5, "the robot was not moving at the kill: {before:?}");
    let stand = standstill(&rows, kill_ns, end).expect("the robot stands still after the kill");
    let took = ms(stand.t_ns - kill_ns);
    let t_s = stopping_time_ms(&rig.model, &rows, kill_ns, stand.t_ns);
    let bound = WATCHDOG_MS + CYCLE_MS + t_s;
    eprintln!(
        "SIGKILL sidecar → robot standstill {took:.0} ms (bound: watchdog {WATCHDOG_MS} + cycle {CYCLE_MS} + T_s {t_s:.0} = {bound:.0} ms, + {SLACK_MS} ms slack)"
    );
    assert!(took <= bound + SLACK_MS, "standstill {took:.0} ms after the kill, bound {bound:.0} + {SLACK_MS} ms");
    // It was the watchdog: every cycle from the standstill on is a STOP for silence.
    for r in rows.iter().filter(|r| r.t_ns >= stand.t_ns) {
        assert_eq!((r.rate, r.level), (0.0, Level::Stop as u32), "{r:?}");
        assert_ne!(r.causes & cause::WATCHDOG, 0, "stopped, but not by the watchdog: {r:?}");
    }
}

/// (b) The tracker dies (SIGKILL of the pose publisher): the sidecar's pose watchdog turns the
/// person's flags to STOP + `POSE_STALE`, and the robot obeys — within `watchdog.pose_ms` + the
/// sidecar's tick + one cycle + the stopping time.
#[test]
fn sigkill_of_the_pose_publisher_stops_the_robot_within_the_pose_watchdog_and_stopping_time() {
    let mut rig = Rig::start("kill_tracker", Placement::Far, true);
    rig.wait_moving(0.9, Duration::from_secs(40));
    let kill_ns = monotonic_ns();
    rig.replay.as_mut().expect("replay").kill();
    let stale = rig.poll_until(Duration::from_secs(5), |f| f.reasons & reason::POSE_STALE != 0 && f.level() == Level::Stop);
    rig.watch(Duration::from_millis(1200));
    let rows = rig.finish();
    assert!(stale, "no STOP + POSE_STALE from the sidecar after the tracker died");
    let end = rows.last().expect("rows").t_ns;
    let before = rows.iter().rev().find(|r| r.t_ns < kill_ns).expect("a cycle before the kill");
    assert!(before.rate > 0.5, "the robot was not moving at the kill: {before:?}");
    let stand = standstill(&rows, kill_ns, end).expect("the robot stands still");
    let took = ms(stand.t_ns - kill_ns);
    let t_s = stopping_time_ms(&rig.model, &rows, kill_ns, stand.t_ns);
    let tick = 500.0 / HEARTBEAT_HZ;
    let bound = POSE_MS + tick + CYCLE_MS + t_s;
    eprintln!(
        "SIGKILL pose publisher → robot standstill {took:.0} ms (bound: pose watchdog {POSE_MS} + tick {tick} + cycle {CYCLE_MS} + T_s {t_s:.0} = {bound:.0} ms, + {SLACK_MS} ms slack)"
    );
    assert!(took <= bound + SLACK_MS, "standstill {took:.0} ms after the kill, bound {bound:.0} + {SLACK_MS} ms");
    // The flags stopped it (the sidecar kept talking: no watchdog cycle at the robot).
    for r in rows.iter().filter(|r| r.t_ns >= stand.t_ns) {
        assert_eq!((r.rate, r.level), (0.0, Level::Stop as u32), "{r:?}");
        assert_eq!(r.causes & cause::WATCHDOG, 0, "the robot's watchdog fired, the sidecar went silent: {r:?}");
    }
}

/// (c) The robot's state no longer reaches the sidecar (robot-sim's `mute-state` fault: it keeps
/// obeying, it stops publishing): the sidecar answers STOP + `ROBOT_STATE_STALE` after
/// `watchdog.robot_ms`, and the robot stops — within that + the tick + one cycle (the mute
/// itself takes effect on robot-sim's next cycle) + the stopping time.
#[test]
fn a_stale_robot_state_gives_stop_flags_and_stops_the_robot() {
    let mut rig = Rig::start("robot_stale", Placement::Far, true);
    rig.wait_moving(0.9, Duration::from_secs(40));
    let mute_ns = monotonic_ns();
    rig.robot().say("mute-state");
    let stale = rig.poll_until(Duration::from_secs(5), |f| {
        f.publish_ns > mute_ns && f.reasons & reason::ROBOT_STATE_STALE != 0 && f.level() == Level::Stop
    });
    rig.watch(Duration::from_millis(1200));
    let rows = rig.finish();
    assert!(stale, "no STOP + ROBOT_STATE_STALE from the sidecar after the robot went quiet");
    let end = rows.last().expect("rows").t_ns;
    let stand = standstill(&rows, mute_ns, end).expect("the robot stands still");
    let took = ms(stand.t_ns - mute_ns);
    let t_s = stopping_time_ms(&rig.model, &rows, mute_ns, stand.t_ns);
    let tick = 500.0 / HEARTBEAT_HZ;
    let bound = CYCLE_MS + ROBOT_MS + tick + CYCLE_MS + t_s;
    eprintln!(
        "robot state muted → robot standstill {took:.0} ms (bound: cycle {CYCLE_MS} + robot watchdog {ROBOT_MS} + tick {tick} + cycle {CYCLE_MS} + T_s {t_s:.0} = {bound:.0} ms, + {SLACK_MS} ms slack)"
    );
    assert!(took <= bound + SLACK_MS, "standstill {took:.0} ms after the mute, bound {bound:.0} + {SLACK_MS} ms");
    for r in rows.iter().filter(|r| r.t_ns >= stand.t_ns) {
        assert_eq!((r.rate, r.level), (0.0, Level::Stop as u32), "{r:?}");
    }
    // Every answer the sidecar published after the watchdog ran out says STOP.
    let after: Vec<&HazardFlags> =
        rig.seen.iter().filter(|f| f.publish_ns > mute_ns + ((ROBOT_MS + 2.0 * tick + CYCLE_MS) * 1e6) as u64).collect();
    assert!(!after.is_empty());
    assert!(after.iter().all(|f| f.level() == Level::Stop && f.reasons & reason::ROBOT_STATE_STALE != 0));
}

/// A raw iceoryx2 node in this process, as a script with the official package would make one.
fn stray_node(name: &str) -> iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service> {
    use iceoryx2::prelude::*;
    set_log_level_from_env_or(LogLevel::Error);
    NodeBuilder::new().name(&NodeName::new(name).expect("node name")).create::<ipc::Service>().expect("stray node")
}

/// (d) A forged second hazard publisher: refused by iceoryx2 while the sidecar serves (one
/// publisher slot), and the sidecar serves on. Then the sidecar is killed and the forger takes
/// the freed slot and publishes CLEAR: the robot latches STOP on the publisher change and never
/// moves on a foreign flag; a new sidecar is a publisher change too, and only the operator's
/// `rearm` lets the robot move again.
#[test]
fn a_forged_hazard_publisher_is_refused_and_the_robot_never_acts_on_a_foreign_flag() {
    use iceoryx2::prelude::*;
    let mut rig = Rig::start("forged", Placement::Far, true);
    rig.wait_moving(0.9, Duration::from_secs(40));

    // While the sidecar serves: the forger may read, not publish.
    let node = stray_node(&format!("fwfs-forger-{}", std::process::id()));
    let name = ServiceName::new(&rig.names.hazard).expect("service name");
    let service = node.service_builder(&name).publish_subscribe::<HazardFlags>().open().expect("the forger opens the service");
    let _reader = service.subscriber_builder().create().expect("the forger subscribes");
    let refused = service.publisher_builder().create().map(|_| ()).expect_err("the forger got a publisher");
    assert_eq!(refused, iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers);
    let refused_ns = monotonic_ns();
    rig.watch(Duration::from_millis(1000));
    let served = rig.rows();
    let last = served.last().expect("rows");
    let at_refusal = served.iter().find(|r| r.t_ns >= refused_ns).expect("cycles after the refusal");
    assert!(last.accepted > at_refusal.accepted, "the robot got no flags after the refusal: the sidecar stopped serving");
    assert!(served.iter().all(|r| r.publisher_changes == 0 && !r.latched), "a publisher change while the sidecar served");
    assert!(last.rate > 0.5, "the robot stopped while the sidecar served: {last:?}");

    // The sidecar dies; the forger takes the freed slot (after the dead node's ports are
    // cleaned up, as any new node does) and publishes CLEAR every 10 ms.
    rig.sidecar.as_mut().expect("sidecar").kill();
    let kill_ns = monotonic_ns();
    let cleaner = Ipc::open(&format!("fwfs-forged-cleaner-{}", std::process::id()), &rig.names, &Capacities::default())
        .expect("a node that cleans up the dead sidecar");
    drop(cleaner);
    let t0 = Instant::now();
    let forger = loop {
        match service.publisher_builder().create() {
            Ok(p) => break p,
            Err(e) => assert!(t0.elapsed() < Duration::from_secs(10), "the freed slot never came free: {e:?}"),
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let mut first_foreign_ns = 0;
    for k in 0..150u64 {
        let flags = HazardFlags {
            seq: 1_000_000 + k,
            person: 1,
            level: Level::Clear as u32,
            speed_scale: 1.0,
            publish_ns: monotonic_ns(),
            ..Default::default()
        };
        forger.send_copy(flags).expect("forged send");
        if first_foreign_ns == 0 {
            first_foreign_ns = monotonic_ns();
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    drop(forger);
    let forged_end_ns = monotonic_ns();

    // A new sidecar takes the slot: another publisher change, still latched.
    rig.start_sidecar("sidecar-2");
    rig.watch(Duration::from_millis(1500));
    let rearm_ns = monotonic_ns();
    rig.robot().say("rearm");
    rig.wait_moving(0.3, Duration::from_secs(30));
    let rows = rig.finish();

    let stand = standstill(&rows, kill_ns, rearm_ns).expect("the robot stood still before the re-arm");
    let t_s = stopping_time_ms(&rig.model, &rows, kill_ns, stand.t_ns);
    let took = ms(stand.t_ns.saturating_sub(first_foreign_ns));
    let bound = CYCLE_MS + t_s;
    eprintln!(
        "forged CLEAR after the sidecar's death → robot standstill {took:.0} ms after the first forged flag ({:.0} ms after the kill; bound: cycle {CYCLE_MS} + T_s {t_s:.0} = {bound:.0} ms, + {SLACK_MS} ms slack)",
        ms(stand.t_ns - kill_ns)
    );
    assert!(
        stand.t_ns <= first_foreign_ns + ((bound + SLACK_MS) * 1e6) as u64,
        "standstill {took:.0} ms after the first forged flag, bound {bound:.0} + {SLACK_MS} ms"
    );
    // From the kill to the re-arm the robot only ever slowed down; from the standstill it
    // stood, latched, through every forged CLEAR and the new sidecar's flags.
    let span: Vec<&Row> = rows.iter().filter(|r| r.t_ns >= kill_ns && r.t_ns <= rearm_ns).collect();
    assert!(span.windows(2).all(|w| w[1].rate <= w[0].rate), "the robot sped up between the kill and the re-arm");
    for r in span.iter().filter(|r| r.t_ns >= stand.t_ns) {
        assert_eq!(r.rate, 0.0, "moved on a foreign flag: {r:?}");
    }
    let latched: Vec<&&Row> = span.iter().filter(|r| r.t_ns > first_foreign_ns + (CYCLE_MS * 3e6) as u64).collect();
    assert!(!latched.is_empty() && latched.iter().all(|r| r.latched), "STOP was not latched by the forged publisher");
    let changes = rows.iter().filter(|r| r.t_ns <= rearm_ns).map(|r| r.publisher_changes).max().unwrap_or(0);
    assert!(changes >= 2, "publisher changes seen: {changes} (the forger and the new sidecar)");
    let during_forgery = rows.iter().filter(|r| r.t_ns > first_foreign_ns && r.t_ns < forged_end_ns).count();
    assert!(during_forgery > 50, "only {during_forgery} cycles ran during the forgery");
    // The re-arm releases the robot on the new sidecar's flags.
    let after = rows.iter().filter(|r| r.t_ns > rearm_ns).map(|r| r.rate).fold(0.0, f64::max);
    assert!(after >= 0.3, "the robot did not resume after the re-arm (max rate {after})");
    assert!(rows.iter().filter(|r| r.t_ns > rearm_ns).any(|r| !r.latched));
}

fn seg_dist(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let ap = [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
    let l2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2];
    let t = if l2 > 0.0 { ((ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2]) / l2).clamp(0.0, 1.0) } else { 0.0 };
    let q = [a[0] + t * ab[0] - p[0], a[1] + t * ab[1] - p[1], a[2] + t * ab[2] - p[2]];
    (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt()
}

/// Separation of a pose from the robot standing at `q`: joint centres (no body margin: the
/// largest, most permissive reading) to the link capsules' surfaces, m.
fn separation(model: &RobotModel, q: &[f64; MAX_JOINTS], pose: &Pose) -> f64 {
    let mut caps = [Capsule::default(); MAX_LINKS];
    model.capsules_into(q, &mut caps);
    let mut d = f64::INFINITY;
    for j in pose {
        for c in caps.iter().take(model.n_links()) {
            d = d.min(seg_dist(*j, c.a, c.b) - c.r);
        }
    }
    d.max(0.0)
}

/// The hostile variant `k` of a good frame (the person's real pose stays where it is).
/// Each is sent just after a good frame, with the next `seq` and a fresh stamp (a frame whose
/// stamp does not advance is dropped before its joints are looked at) unless the variant is
/// about those.
fn hostile(k: u64, good: &PoseFrame, prev_seq: u64) -> PoseFrame {
    let mut f = *good;
    f.seq = prev_seq + 1;
    f.stamp_ns = monotonic_ns().max(good.stamp_ns + 1);
    match k % 11 {
        0 => f.joints[9][0] = f32::NAN,
        1 => f.joints[6][2] = f32::INFINITY,
        2 => f.joints[3] = [1e30, -1e30, 1e30],
        3 => {
            // Nothing valid, coordinates of someone far away.
            f.valid = 0;
            for j in f.joints.iter_mut() {
                j[1] -= 5.0;
            }
        }
        4 => {
            // The whole person, bones intact, 3 m away for one frame (would be CLEAR alone).
            for j in f.joints.iter_mut() {
                j[1] -= 3.0;
            }
        }
        5 => f.seq = prev_seq,                                          // a repeat
        6 => f.seq = prev_seq.saturating_sub(5),                        // a step back
        7 => f.stamp_ns = f.stamp_ns.saturating_add(3_600_000_000_000), // an hour ahead
        8 => f.stamp_ns = 0,
        9 => f.joints[8][0] += 1.0, // a forearm one metre longer
        _ => {
            // A second "person" far away, plausible and new.
            f.person = 2;
            for j in f.joints.iter_mut() {
                j[1] -= 3.0;
            }
        }
    }
    f
}

/// (e) Garbage and hostile frames on the pose service — NaN, infinite and huge coordinates, no
/// valid joint, a one-frame teleport of the whole body to 3 m, repeated and backward `seq`,
/// stamps an hour ahead and at 0, a bone one metre longer, a far-away second person — mixed
/// into the real recording of a person who stands beside the robot's tool. At that separation
/// the ISO rule ([`forewarn::ssm::SsmSettings::protective_distance`]) permits no motion at all
/// (even a standing robot's protective distance is larger), so the robot must never move.
#[test]
fn garbage_and_hostile_pose_frames_never_let_the_robot_move_faster_than_iso_permits() {
    let mut rig = Rig::start("hostile", Placement::Near, false);
    let (poses, _) = placed_clip(Placement::Near, &rig.model);
    let plan = pick_and_place(&rig.model, &PickPlaceSettings::default()).expect("plan");
    let mut q = [0.0; MAX_JOINTS];
    plan.config_at(0.0, &mut q);
    // The premise: at every true pose even a standing robot is inside the protective distance.
    let ssm = forewarn::hazard::HazardSettings::default().ssm;
    let mut theta = [0.0; MAX_JOINTS];
    let t_s_min = rig.model.stopping_at(0.0, &mut theta);
    // 8 s: past the predictor's 4 s warm-up (the clip looped; the person stays beside the tool).
    let n = (8.0 * RATE_HZ) as usize;
    let d_max = poses.iter().cycle().take(n).map(|p| separation(&rig.model, &q, p)).fold(0.0, f64::max);
    let s_p_min = ssm.protective_distance(d_max, 0.0, t_s_min, 0.0, 0.0).s_p;
    assert!(
        d_max < s_p_min,
        "test premise: the person ({d_max:.2} m) must stand inside S_p of a standing robot ({s_p_min:.2} m)"
    );

    let tracker = rig.ipc.pose_sender().expect("this test is the tracker");
    let period = Duration::from_secs_f64(1.0 / RATE_HZ);
    let mut seq = 0u64;
    let mut hostile_sent = 0;
    let t0 = Instant::now();
    for (i, p) in poses.iter().cycle().take(n).enumerate() {
        seq += 1;
        let mut good = PoseFrame { seq, stamp_ns: monotonic_ns(), person: 1, valid: ALL_JOINTS_VALID, ..Default::default() };
        for j in 0..NUM_JOINTS {
            good.joints[j] = [p[j][0] as f32, p[j][1] as f32, p[j][2] as f32];
        }
        let _ = tracker.send(&good);
        if i % 3 == 1 {
            let h = hostile(i as u64 / 3, &good, seq);
            seq = seq.max(h.seq);
            let _ = tracker.send(&h);
            hostile_sent += 1;
        }
        rig.watch(Duration::ZERO);
        sleep_until_tick(t0, period, i + 1);
    }
    let rows = rig.finish_with_sidecar_alive();

    let moving = rows.iter().filter(|r| r.rate > 0.0 || r.max_joint_speed > 0.0).count();
    let fastest = rows.iter().map(|r| r.speed_fraction).fold(0.0, f64::max);
    let levels = |l: Level| rig.seen.iter().filter(|f| f.person == 1 && f.level() == l).count();
    eprintln!(
        "hostile frames: {hostile_sent} of {} frames; person at ≤ {d_max:.2} m, S_p of a standing robot {s_p_min:.2} m; \
         {} robot cycles, {moving} moving, fastest speed fraction {fastest}; flags CLEAR {} SLOW {} STOP {}",
        n + hostile_sent,
        rows.len(),
        levels(Level::Clear),
        levels(Level::Slow),
        levels(Level::Stop)
    );
    assert_eq!(moving, 0, "the robot moved at a separation where ISO permits no motion (fastest speed fraction {fastest})");
    // The hostile frames reached the sidecar and were named, and it kept answering (no cycle
    // of the robot ran on its watchdog once the flags flowed).
    let all = rig.seen.iter().fold(0u32, |a, f| a | f.reasons);
    let names: Vec<&str> = reason::NAMES.iter().enumerate().filter(|(i, _)| all & (1 << i) != 0).map(|(_, n)| *n).collect();
    let answers = rig.seen.iter().filter(|f| f.person == 1 && f.reasons & reason::HEARTBEAT == 0).count();
    eprintln!("{answers} answers for the person; reasons seen: {names:?}");
    for bit in [reason::POSE_INVALID, reason::SEQUENCE_ANOMALY] {
        assert_ne!(all & bit, 0, "no flag carried reason bit {bit:#x}");
    }
    let first_flags = rows.iter().position(|r| r.accepted > 0).expect("the robot got flags");
    let watchdog_cycles = rows[first_flags..].iter().filter(|r| r.causes & cause::WATCHDOG != 0).count();
    assert!(watchdog_cycles < 10, "{watchdog_cycles} cycles on the robot's watchdog: the sidecar went silent");
    assert_eq!(levels(Level::Clear), 0, "a CLEAR for the person who stands beside the robot");
}

/// The hostile variant `k` of a good frame, moved 3 m further from the robot than the person
/// really is: every hostile frame, whatever else is wrong with it (NaN, a repeated or backward
/// `seq`, a stamp an hour ahead, a stretched forearm, …), claims that the person is elsewhere,
/// where the robot could run free.
fn hostile_elsewhere(k: u64, good: &PoseFrame, prev_seq: u64) -> PoseFrame {
    let mut f = hostile(k, good, prev_seq);
    // Variants 3, 4 and 10 are moved away already.
    if !matches!(k % 11, 3 | 4 | 10) {
        for j in f.joints.iter_mut() {
            j[1] -= 3.0;
        }
    }
    f
}

/// The highest speed fraction the ISO rule permits at separation `d`, taken permissively: the
/// largest fraction `f` of a fine grid with `S_p(f) ≤ d`, where `S_p(f)` is
/// [`forewarn::ssm::SsmSettings::protective_distance`] with the ISO human speed at `d`, the
/// stopping time `T_s(f)` of the robot's stopping table, and no robot travel (`v_r = 0`,
/// `S_s = 0`): a lower bound of the S_p the sidecar checks, so a robot faster than this is
/// faster than the ISO rule permits by any reading.
fn iso_permitted_fraction(model: &RobotModel, ssm: &forewarn::ssm::SsmSettings, d: f64) -> f64 {
    let mut theta = [0.0; MAX_JOINTS];
    let mut best = 0.0;
    for i in 1..=1000 {
        let f = i as f64 / 1000.0;
        let t_s = model.stopping_at(f, &mut theta);
        if ssm.protective_distance(d, 0.0, t_s, 0.0, 0.0).s_p <= d {
            best = f;
        } else {
            break;
        }
    }
    best
}

/// (f) Hostile frames while motion **is** allowed: the real recording of a person at the bench,
/// 1.4 m in front of the robot's start pose (the robot runs, slows and stops as the person
/// reaches, as in the soak), with a hostile frame after every 20th good one — each of them
/// claiming the person 3 m further away on top of its own defect (NaN, ±inf, 1e30, no valid
/// joint, a teleport, a second person, repeated and backward `seq`, stamps an hour ahead and 0,
/// a forearm 1 m longer). Frame by frame of the robot (every 8 ms control cycle), its executed
/// speed fraction is compared with what the ISO rule ([`iso_permitted_fraction`]) permits at
/// the **true** separation of the true person (the newest good frame sent before that cycle,
/// joint centres to the link capsules). Cycles of a protective stop in progress (the robot
/// braking toward a lower target, for at most one cycle + `T_s` of the speed it braked from)
/// are the ISO stop itself and are not held to it; every other moving cycle is.
#[test]
fn hostile_frames_claiming_the_person_elsewhere_never_let_a_moving_robot_run_faster_than_iso_permits() {
    let mut rig = Rig::start("hostile_moving", Placement::Bench, false);
    let (poses, _) = placed_clip(Placement::Bench, &rig.model);
    let plan = pick_and_place(&rig.model, &PickPlaceSettings::default()).expect("plan");
    let ssm = forewarn::hazard::HazardSettings::default().ssm;

    let tracker = rig.ipc.pose_sender().expect("this test is the tracker");
    let period = Duration::from_secs_f64(1.0 / RATE_HZ);
    // 20 s: the predictor's 4 s warm-up, then 16 s of the robot moving among hostile frames.
    let n = (20.0 * RATE_HZ) as usize;
    let mut seq = 0u64;
    let mut sent_good: Vec<(u64, usize)> = Vec::with_capacity(n);
    let mut hostile_at: Vec<u64> = Vec::new();
    let t0 = Instant::now();
    for i in 0..n {
        let k = i % poses.len();
        let p = &poses[k];
        seq += 1;
        let mut good = PoseFrame { seq, stamp_ns: monotonic_ns(), person: 1, valid: ALL_JOINTS_VALID, ..Default::default() };
        for j in 0..NUM_JOINTS {
            good.joints[j] = [p[j][0] as f32, p[j][1] as f32, p[j][2] as f32];
        }
        let _ = tracker.send(&good);
        sent_good.push((good.stamp_ns, k));
        if i % 20 == 10 {
            let h = hostile_elsewhere(hostile_at.len() as u64, &good, seq);
            seq = seq.max(h.seq);
            let _ = tracker.send(&h);
            hostile_at.push(monotonic_ns());
        }
        rig.watch(Duration::ZERO);
        sleep_until_tick(t0, period, i + 1);
    }
    let rows = rig.finish_with_sidecar_alive();

    let mut theta = [0.0; MAX_JOINTS];
    let mut q = [0.0; MAX_JOINTS];
    let (mut checked, mut braking, mut after_hostile, mut violations) = (0usize, 0usize, 0usize, 0usize);
    // Worst case: the smallest margin f_perm − f over the checked cycles, with its d and f.
    let mut worst = (f64::INFINITY, 0.0, 0.0, 0.0);
    let mut closest_moving = f64::INFINITY;
    let mut brake: Option<(u64, f64)> = None; // (start, its bound in ns)
    for r in &rows {
        // A protective stop in progress: braking toward a lower target than the rate.
        if r.target < r.rate {
            if brake.is_none() {
                let t_s = rig.model.stopping_at(r.speed_fraction, &mut theta);
                brake = Some((r.t_ns, CYCLE_MS * 1e6 + t_s * 1e9));
            }
        } else {
            brake = None;
        }
        let moving = r.rate > 0.0 || r.max_joint_speed > 0.0;
        if !moving {
            continue;
        }
        let i = sent_good.partition_point(|(t, _)| *t <= r.t_ns);
        let Some(&(_, k)) = i.checked_sub(1).and_then(|i| sent_good.get(i)) else { continue };
        plan.config_at(r.path_s, &mut q);
        let d = separation(&rig.model, &q, &poses[k]);
        closest_moving = closest_moving.min(d);
        if brake.is_some_and(|(t, b)| (r.t_ns - t) as f64 <= b) {
            braking += 1;
            continue;
        }
        checked += 1;
        let last_hostile = hostile_at.partition_point(|t| *t <= r.t_ns);
        if last_hostile > 0 && r.t_ns - hostile_at[last_hostile - 1] < 200_000_000 {
            after_hostile += 1;
        }
        let f_perm = iso_permitted_fraction(&rig.model, &ssm, d);
        if f_perm - r.speed_fraction < worst.0 {
            worst = (f_perm - r.speed_fraction, d, r.speed_fraction, f_perm);
        }
        if r.speed_fraction > f_perm {
            violations += 1;
        }
    }
    let levels = |l: Level| rig.seen.iter().filter(|f| f.person == 1 && f.level() == l).count();
    let fastest = rows.iter().map(|r| r.speed_fraction).fold(0.0, f64::max);
    eprintln!(
        "hostile frames while moving: {} hostile among {n} good frames; {} robot cycles, {checked} moving cycles held to ISO \
         ({after_hostile} within 200 ms of a hostile frame), {braking} braking; fastest speed fraction {fastest:.3}; \
         closest true separation while moving {closest_moving:.3} m; worst case: speed fraction {:.3} at {:.3} m where ISO \
         permits {:.3} (margin {:.3}); {violations} cycles faster than ISO permits; flags CLEAR {} SLOW {} STOP {}",
        hostile_at.len(),
        rows.len(),
        worst.2,
        worst.1,
        worst.3,
        worst.0,
        levels(Level::Clear),
        levels(Level::Slow),
        levels(Level::Stop)
    );
    // The premise: the robot did move, among the hostile frames, close enough for ISO to matter.
    assert!(checked > 200, "the robot hardly moved ({checked} cycles): nothing was checked");
    assert!(after_hostile > 20, "only {after_hostile} moving cycles within 200 ms of a hostile frame");
    assert_eq!(
        violations, 0,
        "the robot ran faster than ISO permits at the true separation (worst: fraction {:.3} at {:.3} m, permitted {:.3})",
        worst.2, worst.1, worst.3
    );
    // The hostile frames reached the sidecar and were named; it kept answering.
    let all = rig.seen.iter().fold(0u32, |a, f| a | f.reasons);
    for bit in [reason::POSE_INVALID, reason::SEQUENCE_ANOMALY] {
        assert_ne!(all & bit, 0, "no flag carried reason bit {bit:#x}");
    }
    let first_flags = rows.iter().position(|r| r.accepted > 0).expect("the robot got flags");
    let watchdog_cycles = rows[first_flags..].iter().filter(|r| r.causes & cause::WATCHDOG != 0).count();
    assert!(watchdog_cycles < 10, "{watchdog_cycles} cycles on the robot's watchdog: the sidecar went silent");
}

/// `text` without its terminal colour codes (`ESC [ … m`).
fn strip_ansi(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut in_code = false;
    for c in text.chars() {
        match (in_code, c) {
            (false, '\u{1b}') => in_code = true,
            (false, c) => out.push(c),
            (true, 'm') => in_code = false,
            (true, _) => {}
        }
    }
    out
}

/// The bound on the sidecar's RSS growth in the soak, KiB, from the end of its warm-up to the
/// end. 1 MiB = 256 pages: well above what a non-leaking sidecar shows (the allocator keeps
/// freed chunks; the 10-minute `forewarn latency --duration 600` soak moved by 0 KiB over 601
/// samples), and below what the smallest per-frame leak would add over the 10-minute run's nine
/// minutes after warm-up: the sidecar's smallest allocation per frame is iceoryx2's 48-byte
/// sample state (≈ 64 B with the allocator's header), 32,400 frames × 64 B ≈ 2 MiB. The
/// 15-second run watches only 10 s (600 frames): there the bound catches a leak of ≥ 1.7 KiB
/// per frame — a lost pose window or forecast, not a lost sample header.
const RSS_GROWTH_KIB: i64 = 1024;

/// `VmRSS` of process `pid` from `/proc/PID/status`, KiB; `None` once it is gone.
fn vm_rss_kib(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The closed-loop soak, shortened (`FOREWARN_SOAK_S=600` for the 10-minute version, see
/// docs/latency.md): the sidecar, the obeying robot and the HDM05 clip in the soak's
/// [`Scene`] (at the bench in front of the robot, a walk back, at the far side, a walk in),
/// looped for 15 s. Every frame is answered exactly once, none is lost, the sidecar's RSS
/// (`VmRSS`, sampled every second) stays flat after its warm-up ([`RSS_GROWTH_KIB`]), and by
/// the eval's own truth
/// ([`forewarn::eval::hazard_score`]: the body's capsules against the robot's link capsules)
/// the robot never touches the person while it moves; and the robot keeps cycling: in every
/// loop it moves in most of its cycles while the person works far from it. The person is the
/// pose replayed at the robot's time (the newest frame stamped before it: at most one 16.7 ms
/// frame old).
#[cfg(feature = "tools")]
#[test]
fn closed_loop_soak_answers_every_frame_once_and_the_robot_never_touches_the_person_while_moving() {
    use forewarn::eval::hazard_score::{TruthCapsule, body_capsules, truth_capsule_distance};
    // `FOREWARN_SOAK_S=600` runs the 10-minute version (docs/latency.md).
    let soak_s: f64 = std::env::var("FOREWARN_SOAK_S").ok().and_then(|v| v.parse().ok()).filter(|s| *s > 1.0).unwrap_or(15.0);
    let frames = (soak_s * RATE_HZ) as u64;
    let mut scene = soak_scene(&robot_model());
    let mut rig = Rig::start_scene("soak", |dir| write_scene(dir, &mut scene), Some(frames));
    let poses = &scene.poses;
    let period = poses.len() as u64;
    // The sidecar's resident set, sampled about once a second while the flags are read.
    let pid = rig.sidecar.as_ref().expect("sidecar").child.id();
    let started = Instant::now();
    let mut rss: Vec<(f64, u64)> = Vec::new();
    let mut answered_all = false;
    while !answered_all && started.elapsed() < Duration::from_secs_f64(soak_s + 75.0) {
        answered_all = rig
            .poll_until(Duration::from_secs(1), |f| f.person == 1 && f.reasons & reason::HEARTBEAT == 0 && f.pose_seq == frames);
        if let Some(kib) = vm_rss_kib(pid) {
            rss.push((started.elapsed().as_secs_f64(), kib));
        }
    }
    let replay = rig.replay.as_mut().expect("replay");
    let status = replay.wait_exit(Duration::from_secs(30));
    let replay_log = strip_ansi(&replay.log());
    rig.watch(Duration::from_millis(300));
    let rows = rig.finish();
    assert!(answered_all, "the last frame was never answered");
    assert!(status.is_some_and(|s| s.success()), "replay failed:\n{replay_log}");
    assert!(replay_log.contains("dropped=0"), "the replay dropped frames:\n{replay_log}");

    let answers: Vec<&HazardFlags> = rig.seen.iter().filter(|f| f.person == 1 && f.reasons & reason::HEARTBEAT == 0).collect();
    let mut count = vec![0u32; frames as usize + 1];
    for a in &answers {
        assert!((1..=frames).contains(&a.pose_seq), "an answer to frame {} that was never sent", a.pose_seq);
        count[a.pose_seq as usize] += 1;
    }
    let lost = count[1..].iter().filter(|c| **c == 0).count();
    let twice = count[1..].iter().filter(|c| **c > 1).count();

    // Contact while moving, by the truth's shapes.
    let plan = pick_and_place(&rig.model, &PickPlaceSettings::default()).expect("plan");
    let mut by_stamp: Vec<(u64, u64)> = answers.iter().map(|a| (a.pose_stamp_ns, a.pose_seq)).collect();
    by_stamp.sort_unstable();
    let (mut body, mut caps, mut q) = (Vec::new(), [Capsule::default(); MAX_LINKS], [0.0; MAX_JOINTS]);
    let (mut moving, mut contacts, mut min_moving) = (0usize, 0usize, f64::INFINITY);
    // Per loop of the scene: robot cycles and moving cycles while the person works at the far
    // place (its first second left out: the robot resumes with bounded acceleration).
    let loops = frames.div_ceil(period) as usize;
    let mut far_cycles = vec![(0usize, 0usize); loops];
    let far_settled = scene.far.start + RATE_HZ as usize..scene.far.end;
    for r in &rows {
        let i = by_stamp.partition_point(|(t, _)| *t <= r.t_ns);
        let Some(&(_, seq)) = i.checked_sub(1).and_then(|i| by_stamp.get(i)) else { continue };
        let (lap, at) = (((seq - 1) / period) as usize, ((seq - 1) % period) as usize);
        if far_settled.contains(&at) {
            far_cycles[lap].0 += 1;
            far_cycles[lap].1 += usize::from(r.rate > 0.0);
        }
        if r.rate <= 0.0 {
            continue;
        }
        moving += 1;
        body_capsules(&poses[at], &mut body);
        plan.config_at(r.path_s, &mut q);
        rig.model.capsules_into(&q, &mut caps);
        for c in caps.iter().take(rig.model.n_links()) {
            let link = TruthCapsule { a: c.a, b: c.b, r: c.r };
            for b in &body {
                let d = truth_capsule_distance(b, &link);
                min_moving = min_moving.min(d);
                contacts += usize::from(d <= 0.0);
            }
        }
    }
    let stopped = rows.iter().filter(|r| r.rate == 0.0).count() as f64 / rows.len() as f64;
    if let Some(done) = replay_log.lines().find(|l| l.contains("replay done")) {
        eprintln!("soak replay: {}", done.trim());
    }
    eprintln!(
        "soak {soak_s} s: {frames} frames, {} answers, {lost} lost, {twice} answered twice; robot {} cycles, {moving} moving \
         ({:.0} % stopped), min separation while moving {min_moving:.3} m, {contacts} contacts while moving",
        answers.len(),
        rows.len(),
        100.0 * stopped
    );
    let far_moving: Vec<String> =
        far_cycles.iter().filter(|(c, _)| *c > 0).map(|(c, m)| format!("{:.0}", 100.0 * *m as f64 / *c as f64)).collect();
    eprintln!(
        "soak scene: {period} frames a loop ({:.1} s), {loops} loops; robot moving while the person works far, % of cycles per loop: {}",
        period as f64 / RATE_HZ,
        far_moving.join(" ")
    );
    // Flat RSS: the growth from the end of the warm-up (the first minute; the first third of a
    // shorter run) to the end stays below RSS_GROWTH_KIB.
    let warm_s = (soak_s / 3.0).min(60.0);
    let (first, last) = (rss.first().copied().unwrap_or_default(), rss.last().copied().unwrap_or_default());
    let at_warm = rss.iter().find(|(t, _)| *t >= warm_s).copied().unwrap_or(first);
    let mut sorted: Vec<u64> = rss.iter().map(|(_, k)| *k).collect();
    sorted.sort_unstable();
    let median = sorted.get(sorted.len() / 2).copied().unwrap_or(0);
    let growth = last.1 as i64 - at_warm.1 as i64;
    eprintln!(
        "soak RSS of the sidecar ({} samples, KiB): start {} at {:.0} s, after warm-up {} at {:.0} s, end {} at {:.0} s; \
         min {} median {median} max {}; growth after warm-up {growth:+} KiB over {:.0} s (bound {RSS_GROWTH_KIB} KiB)",
        rss.len(),
        first.1,
        first.0,
        at_warm.1,
        at_warm.0,
        last.1,
        last.0,
        sorted.first().copied().unwrap_or(0),
        sorted.last().copied().unwrap_or(0),
        last.0 - at_warm.0
    );
    assert!(rss.len() as f64 >= soak_s * 0.5, "only {} RSS samples of the sidecar", rss.len());
    assert!(growth < RSS_GROWTH_KIB, "the sidecar's RSS grew by {growth} KiB after the warm-up (bound {RSS_GROWTH_KIB} KiB)");
    assert_eq!((lost, twice), (0, 0), "every frame answered exactly once");
    assert!(moving > 100, "the robot hardly moved ({moving} cycles): nothing was checked");
    // The robot keeps cycling: in every loop whose far part was replayed whole, it moved in most
    // of the cycles while the person worked there.
    let whole = (frames / period) as usize + usize::from(frames % period >= scene.far.end as u64);
    for (lap, (cycles, moved)) in far_cycles.iter().enumerate().take(whole) {
        assert!(
            *cycles > 0 && *moved * 2 > *cycles,
            "loop {lap}: the robot moved in only {moved} of {cycles} cycles while the person worked far from it"
        );
    }
    assert_eq!(contacts, 0, "the robot touched the person while moving (min separation {min_moving:.3} m)");
}

/// Sleeps until tick `n` of a `period` schedule started at `t0` (at once if it is past).
fn sleep_until_tick(t0: Instant, period: Duration, n: usize) {
    if let Some(w) = (period * n as u32).checked_sub(t0.elapsed()) {
        std::thread::sleep(w);
    }
}
