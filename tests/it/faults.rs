//! Faults with real processes over real shared memory: `forewarn run` (the sidecar),
//! `forewarn replay` (pose publisher), `forewarn robot-sim` (robot-state publisher), and this
//! test process as the flags subscriber. Each test has its own service prefix (test + pid).
//!
//! No wall-clock assertion except where the requirement *is* a time (the watchdogs): those
//! compare CLOCK_MONOTONIC stamps carried in the flags against a generous bound (several
//! watchdog periods), never a benchmark figure.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use forewarn::ipc::{Capacities, Ipc, ServiceNames};
use forewarn::wire::{HazardFlags, Level, reason};

const BIN: &str = env!("CARGO_BIN_EXE_forewarn");
const WATCHDOG_MS: u64 = 200;

use crate::common::Proc;

fn prefix(test: &str) -> String {
    format!("fwfault-{test}-{}", std::process::id())
}

fn sidecar(dir: &Path, name: &str, p: &str) -> Proc {
    let wd = WATCHDOG_MS.to_string();
    Proc::spawn(
        name,
        dir,
        &[
            "run",
            "--model",
            "builtin:synthetic",
            "--service-prefix",
            p,
            "--pose-watchdog-ms",
            &wd,
            "--robot-watchdog-ms",
            &wd,
            "--heartbeat-hz",
            "20",
        ],
    )
}

fn synth(dir: &Path) -> PathBuf {
    let out = dir.join("synth.csv");
    let ok = Command::new(BIN)
        .args(["synth", "--cycles", "2", "--out"])
        .arg(&out)
        .stderr(Stdio::null())
        .status()
        .expect("forewarn synth")
        .success();
    assert!(ok, "forewarn synth failed");
    out
}

fn replay(dir: &Path, rec: &Path, p: &str) -> Proc {
    Proc::spawn("replay", dir, &["replay", rec.to_str().expect("utf-8"), "--loop", "--service-prefix", p])
}

fn robot(dir: &Path, p: &str) -> Proc {
    Proc::spawn("robot-sim", dir, &["robot-sim", "--service-prefix", p])
}

/// Reads flags until `pred` holds (returns the matching message) or `timeout`.
fn until(
    rx: &forewarn::ipc::Receiver<HazardFlags>,
    timeout: Duration,
    mut pred: impl FnMut(&HazardFlags) -> bool,
) -> Option<HazardFlags> {
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        while let Some(f) = rx.receive().expect("receive flags") {
            if pred(&f) {
                return Some(f);
            }
        }
        let _ = rx.wait_wakeup(Duration::from_millis(20));
    }
    None
}

fn is_answer(f: &HazardFlags) -> bool {
    f.reasons & reason::HEARTBEAT == 0 && f.pose_seq > 0
}

/// A running cell: sidecar, robot-sim, replay; returns once answers that are not robot-stale flow.
fn cell(test: &str) -> (PathBuf, String, Ipc, forewarn::ipc::Receiver<HazardFlags>, Proc, Proc, Proc) {
    let dir = common::scratch(test);
    let p = prefix(test);
    let ipc = Ipc::open(&format!("fwfault-{test}"), &ServiceNames::with_prefix(&p), &Capacities::default()).expect("ipc");
    let rx = ipc.hazard_receiver().expect("hazard receiver");
    let sc = sidecar(&dir, "sidecar", &p);
    until(&rx, Duration::from_secs(30), |_| true).unwrap_or_else(|| panic!("sidecar never published:\n{}", sc.log()));
    let rb = robot(&dir, &p);
    let rec = synth(&dir);
    let rp = replay(&dir, &rec, &p);
    until(&rx, Duration::from_secs(30), |f| is_answer(f) && f.reasons & reason::ROBOT_STATE_STALE == 0)
        .unwrap_or_else(|| panic!("no answer with fresh robot state:\nsidecar:\n{}\nrobot:\n{}", sc.log(), rb.log()));
    (dir, p, ipc, rx, sc, rb, rp)
}

#[test]
fn pose_publisher_sigkilled_mid_stream_gives_pose_stale_stop_within_the_watchdog() {
    let (_d, _p, _ipc, rx, _sc, _rb, mut rp) = cell("pose_kill");
    let last = until(&rx, Duration::from_secs(5), is_answer).expect("answers flow");
    rp.kill();
    // The newest answer to a real frame, then the first pose-stale STOP after it.
    let mut newest = last;
    let stale = until(&rx, Duration::from_secs(10), |f| {
        if is_answer(f) && f.reasons & reason::POSE_STALE == 0 {
            newest = *f;
        }
        f.reasons & reason::POSE_STALE != 0
    })
    .expect("no POSE_STALE after the publisher was killed");
    assert_eq!(stale.level(), Level::Stop, "{stale:?}");
    assert_eq!(stale.speed_scale, 0.0);
    // Within the watchdog (plus one heartbeat period and scheduling slack, bound generously).
    let after_ms = stale.publish_ns.saturating_sub(newest.pose_stamp_ns) as f64 / 1e6;
    assert!(after_ms <= 5.0 * WATCHDOG_MS as f64, "POSE_STALE {after_ms:.0} ms after the last frame");
    // And it keeps saying so (a heartbeat, not a one-off).
    let again = until(&rx, Duration::from_secs(2), |f| f.publish_ns > stale.publish_ns && f.reasons & reason::POSE_STALE != 0);
    assert!(again.is_some(), "pose-stale STOP not repeated");
}

#[test]
fn robot_state_publisher_killed_gives_robot_stale_stop() {
    let (_d, _p, _ipc, rx, _sc, mut rb, _rp) = cell("robot_kill");
    rb.kill();
    let f = until(&rx, Duration::from_secs(10), |f| f.reasons & reason::ROBOT_STATE_STALE != 0)
        .expect("no ROBOT_STATE_STALE after robot-sim was killed");
    assert_eq!(f.level(), Level::Stop, "{f:?}");
    // Answers to real frames (not only heartbeats) carry it too.
    let a = until(&rx, Duration::from_secs(5), |f| is_answer(f) && f.reasons & reason::ROBOT_STATE_STALE != 0);
    assert!(a.is_some_and(|a| a.level() == Level::Stop));
}

/// The sidecar is SIGKILLed (its node, ports, queues and shared memory stay behind) and a new
/// one is started at once on the same services. It must come up (the dead node's resources are
/// removed by its start-up cleanup, and it is not refused as a "second sidecar"), answer new
/// frames, and no frame may be answered twice across the two processes. The recovery time
/// (SIGKILL → first answer of the new process) is printed, not asserted: it is a wall-clock
/// figure (`forewarn latency --restart N` reports it).
#[test]
fn sidecar_sigkilled_and_restarted_recovers_its_services_and_answers() {
    let (dir, p, _ipc, rx, mut sc, _rb, _rp) = cell("sidecar_restart");
    let mut answered = std::collections::HashSet::new();
    let mut dup = Vec::new();
    let mut note = |f: &HazardFlags, dup: &mut Vec<u64>| {
        if is_answer(f) && !answered.insert((f.person, f.pose_seq)) {
            dup.push(f.pose_seq);
        }
    };
    // Answers of the first sidecar for a while.
    let mut n_before = 0;
    until(&rx, Duration::from_secs(10), |f| {
        note(f, &mut dup);
        n_before += usize::from(is_answer(f));
        n_before >= 30
    })
    .expect("answers from the first sidecar");
    let kill_ns = forewarn::clock::monotonic_ns();
    sc.kill(); // leaves its node, ports and shared memory behind
    let sc2 = sidecar(&dir, "sidecar2", &p);
    // What the dead one published before it died is still queued: read through it.
    let first_new = until(&rx, Duration::from_secs(30), |f| {
        note(f, &mut dup);
        f.publish_ns > kill_ns && is_answer(f)
    })
    .unwrap_or_else(|| panic!("restarted sidecar never answered:\n{}", sc2.log()));
    let recovery_ms = forewarn::clock::monotonic_ns().saturating_sub(kill_ns) as f64 / 1e6;
    eprintln!("sidecar restart: SIGKILL → first answer of the new process {recovery_ms:.0} ms (target ≤ 1000 ms; not asserted)");
    // The new process numbers its flags from the start again.
    assert!(first_new.seq < 1000, "first answer after the restart has seq {}", first_new.seq);
    // It keeps answering, frames newer than any answered before.
    let mut after = 0;
    until(&rx, Duration::from_secs(10), |f| {
        note(f, &mut dup);
        after += usize::from(is_answer(f) && f.publish_ns > kill_ns);
        after >= 30
    })
    .expect("answers keep flowing after the restart");
    assert!(dup.is_empty(), "frames answered twice across the restart: {dup:?}");
    // Who removed the dead node is not asserted: the new sidecar's start-up cleanup does it
    // when the node is still there, but iceoryx2 ports of the live peers (replay, robot-sim,
    // this test) may already have removed it when they noticed the dead connection.
}

#[test]
fn subscriber_that_stops_reading_does_not_block_the_sidecar() {
    let (_d, p, _ipc, rx, _sc, _rb, _rp) = cell("stuck_reader");
    // A second reader that never reads, in another node.
    let stuck_ipc = Ipc::open("fwfault-stuck", &ServiceNames::with_prefix(&p), &Capacities::default()).expect("ipc");
    let _stuck = stuck_ipc.hazard_receiver().expect("stuck receiver");
    // Far more answers than its queue holds must still reach the live reader.
    let cap = Capacities::default().hazard_buffer as u64;
    let first = until(&rx, Duration::from_secs(5), is_answer).expect("answers");
    let later = until(&rx, Duration::from_secs(60), |f| is_answer(f) && f.seq > first.seq + 2 * cap);
    assert!(later.is_some(), "sidecar stalled behind a reader that stopped reading");
}

#[test]
fn second_sidecar_on_the_same_services_is_refused_with_a_clear_message() {
    let (dir, p, _ipc, _rx, _sc, _rb, _rp) = cell("second_sidecar");
    let mut second = sidecar(&dir, "sidecar-second", &p);
    let status = second.wait_exit(Duration::from_secs(30));
    let log = second.log();
    assert!(status.is_some_and(|s| !s.success()), "a second sidecar kept running on the same services:\n{log}");
    assert!(log.contains("sidecar") && (log.contains("already") || log.contains("another")), "unclear refusal:\n{log}");
}

#[test]
fn shared_memory_unavailable_is_a_clear_error_at_start() {
    // /dev/shm read-only in a private mount namespace (needs root, as CI runs).
    let dir = common::scratch("no_shm");
    let p = prefix("no_shm");
    let cmd =
        format!("mount -t tmpfs -o ro,size=64k tmpfs /dev/shm && exec {BIN} run --model builtin:synthetic --service-prefix {p}");
    let out = Command::new("unshare").args(["-m", "sh", "-c", &cmd]).stdin(Stdio::null()).output().expect("unshare");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "sidecar started without shared memory:\n{err}");
    assert!(err.contains("/dev/shm") || err.contains("shared memory"), "unclear error:\n{err}");
    let _ = dir;
}

/// The latency tool's sidecar helper (a forewarn process opening iceoryx2 services) started
/// with a read-only `/dev/shm` in a private mount namespace: it must exit non-zero at once with
/// a message that names shared memory. Needs root (CI runs as root); `unshare` is util-linux.
#[test]
fn latency_helper_without_shared_memory_fails_at_start_with_a_clear_error() {
    let spec = forewarn::latency::RunSpec {
        transport: forewarn::latency::Transport::Iceoryx2,
        wake: forewarn::latency::Wake::Event,
        rate_hz: Some(60.0),
        frames: 100,
        warmup: 10,
        channel: prefix("no_shm_latency"),
        compute: forewarn::latency::ComputeKind::Pipeline,
        pin: false,
    };
    let spec = serde_json::to_string(&spec).expect("spec json");
    let cmd = format!("mount -t tmpfs -o ro,size=64k tmpfs /dev/shm && exec {BIN} latency --role sidecar --spec '{spec}'");
    let out = Command::new("unshare").args(["-m", "sh", "-c", &cmd]).stdin(Stdio::null()).output().expect("run unshare");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "started without shared memory:\n{err}");
    assert!(!String::from_utf8_lossy(&out.stdout).contains("READY"), "reported ready without shared memory");
    assert!(err.contains("/dev/shm"), "error does not name shared memory:\n{err}");
    assert!(err.contains("iceoryx2"), "error does not say what failed:\n{err}");
}

/// `--cpu-latency-us`: the sidecar holds the PM QoS request (an open `/dev/cpu_dma_latency`)
/// while it runs and answers as usual. Needs write access to the device (CI runs as root).
#[test]
fn pm_qos_request_is_held_while_the_sidecar_runs() {
    let dir = common::scratch("pm_qos_held");
    let p = prefix("pm_qos_held");
    let ipc = Ipc::open("fwfault-pm_qos_held", &ServiceNames::with_prefix(&p), &Capacities::default()).expect("ipc");
    let rx = ipc.hazard_receiver().expect("hazard receiver");
    let mut sc =
        Proc::spawn("sidecar", &dir, &["run", "--model", "builtin:synthetic", "--service-prefix", &p, "--cpu-latency-us", "0"]);
    until(&rx, Duration::from_secs(30), |_| true).unwrap_or_else(|| panic!("sidecar never published:\n{}", sc.log()));
    let fds = std::fs::read_dir(format!("/proc/{}/fd", sc.child.id())).expect("fd list");
    let held = fds
        .filter_map(|e| e.ok())
        .filter_map(|e| std::fs::read_link(e.path()).ok())
        .any(|t| t == Path::new("/dev/cpu_dma_latency"));
    assert!(held, "the running sidecar holds no /dev/cpu_dma_latency request:\n{}", sc.log());
    assert!(sc.log().contains("PM QoS"), "the request is not logged:\n{}", sc.log());
    sc.terminate();
    assert!(sc.wait_exit(Duration::from_secs(30)).is_some_and(|s| s.success()), "unclean exit:\n{}", sc.log());
}

/// `--cpu-latency-us` without write access to `/dev/cpu_dma_latency` (a read-only file bound
/// over it in a private mount namespace; needs root, as CI runs): a clear error at start that
/// names the device and the key, not a sidecar running without the asked-for request.
#[test]
fn pm_qos_request_unavailable_is_a_clear_error_at_start() {
    let dir = common::scratch("no_pm_qos");
    let p = prefix("no_pm_qos");
    let stand_in = dir.join("cpu_dma_latency");
    std::fs::write(&stand_in, b"").expect("stand-in file");
    let cmd = format!(
        "mount --bind {f} /dev/cpu_dma_latency && mount -o remount,ro,bind /dev/cpu_dma_latency && \
         exec timeout 30 {BIN} run --model builtin:synthetic --service-prefix {p} --cpu-latency-us 0",
        f = stand_in.display()
    );
    let out = Command::new("unshare").args(["-m", "sh", "-c", &cmd]).stdin(Stdio::null()).output().expect("unshare");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "sidecar started without its PM QoS request:\n{err}");
    assert!(err.contains("/dev/cpu_dma_latency") && err.contains("cpu_latency_us"), "unclear error:\n{err}");
    assert!(!err.contains("sidecar ready"), "reported ready before failing:\n{err}");
}
