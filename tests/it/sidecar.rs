//! The sidecar as separate processes over real shared memory: `forewarn run`, `forewarn replay`
//! and `forewarn robot-sim` (the built binary), with this test process as the flags subscriber.
//! Every test uses its own service prefix (test name + pid), so they run in parallel.

use crate::common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use forewarn::clock::monotonic_ns;
use forewarn::ipc::{Capacities, Ipc, Receiver, ServiceNames};
use forewarn::pipeline::NO_PERSON;
use forewarn::plan::{PickPlaceSettings, pick_and_place};
use forewarn::recording::{self, Recording, Track};
use forewarn::robot::RobotModel;
use forewarn::skeleton::{NUM_JOINTS, Pose};
use forewarn::wire::{HazardFlags, Level, reason};

const BIN: &str = env!("CARGO_BIN_EXE_forewarn");

use crate::common::Proc;

fn prefix(test: &str) -> String {
    format!("fwtest-{test}-{}", std::process::id())
}

fn sidecar_args<'a>(prefix: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec!["run", "--model", "builtin:synthetic", "--service-prefix", prefix, "--stats-interval-s", "1"];
    v.extend_from_slice(extra);
    v
}

/// Collects everything on the hazard service, split into answers and heartbeats.
struct Flags {
    rx: Receiver<HazardFlags>,
    answers: Vec<HazardFlags>,
    heartbeats: Vec<HazardFlags>,
}

impl Flags {
    fn new(ipc: &Ipc) -> Flags {
        Flags { rx: ipc.hazard_receiver().expect("hazard receiver"), answers: Vec::new(), heartbeats: Vec::new() }
    }

    fn poll(&mut self) -> usize {
        let mut n = 0;
        while let Some(f) = self.rx.receive().expect("receive flags") {
            n += 1;
            if f.reasons & reason::HEARTBEAT != 0 { self.heartbeats.push(f) } else { self.answers.push(f) }
        }
        n
    }

    /// Polls until `done` holds or `timeout` passes.
    fn poll_until(&mut self, timeout: Duration, mut done: impl FnMut(&Flags) -> bool) -> bool {
        let t0 = Instant::now();
        loop {
            self.poll();
            if done(self) {
                return true;
            }
            if t0.elapsed() > timeout {
                return false;
            }
            let _ = self.rx.wait_wakeup(Duration::from_millis(5));
        }
    }

    fn wait_for_sidecar(&mut self) {
        let up = self.poll_until(Duration::from_secs(60), |f| f.heartbeats.iter().any(|h| h.person == NO_PERSON));
        assert!(up, "the sidecar published no heartbeat within 60 s");
    }
}

fn synth_recording(dir: &Path, people: usize, cycles: usize) -> PathBuf {
    let out = dir.join(format!("synth-{people}p.csv"));
    let status = Command::new(BIN)
        .args(["synth", "--cycles", &cycles.to_string(), "--people", &people.to_string(), "--out"])
        .arg(&out)
        .stderr(Stdio::null())
        .status()
        .expect("run forewarn synth");
    assert!(status.success(), "forewarn synth failed");
    out
}

#[test]
fn every_pose_frame_gets_exactly_one_answer_over_5000_frames() {
    let dir = common::scratch("sidecar_exactly_once");
    let p = prefix("once");
    let rec = synth_recording(&dir, 2, 3);
    let names = ServiceNames::with_prefix(&p);
    let ipc = Ipc::open("fwtest-once", &names, &Capacities::default()).expect("ipc");
    let mut flags = Flags::new(&ipc);
    let _sidecar = Proc::spawn("sidecar", &dir, &sidecar_args(&p, &["--max-people", "4"]));
    flags.wait_for_sidecar();
    let _robot = Proc::spawn("robot-sim", &dir, &["robot-sim", "--service-prefix", &p]);
    std::thread::sleep(Duration::from_millis(200));
    let per_person = 2600u64;
    let mut replay = Proc::spawn(
        "replay",
        &dir,
        &["replay", rec.to_str().expect("utf-8 path"), "--speed", "20", "--loop", "--frames", "2600", "--service-prefix", &p],
    );
    let total = 2 * per_person as usize;
    let all = flags.poll_until(Duration::from_secs(120), |f| f.answers.len() >= total);
    let status = replay.wait_exit(Duration::from_secs(30)).expect("replay ends by itself");
    assert!(status.success(), "replay failed");
    // A little longer: anything duplicated would show up now.
    flags.poll_until(Duration::from_millis(300), |_| false);
    assert!(all, "only {} of {total} frames answered", flags.answers.len());

    let mut count: BTreeMap<(u32, u64), u32> = BTreeMap::new();
    for a in &flags.answers {
        *count.entry((a.person, a.pose_seq)).or_default() += 1;
    }
    for person in [1u32, 2] {
        for seq in 1..=per_person {
            assert_eq!(count.get(&(person, seq)).copied(), Some(1), "person {person} frame {seq}");
        }
    }
    assert_eq!(count.len(), total, "answers for frames that were never sent");
    assert_eq!(flags.answers.len(), total, "duplicated answers");
    // The sidecar's own sequence numbers are strictly increasing over all messages.
    let mut all_msgs: Vec<&HazardFlags> = flags.answers.iter().chain(flags.heartbeats.iter()).collect();
    all_msgs.sort_by_key(|f| f.seq);
    assert!(all_msgs.windows(2).all(|w| w[0].seq < w[1].seq));
    // With the robot running, answers used its state.
    assert!(flags.answers.iter().filter(|a| a.robot_seq > 0).count() > total / 2);
}

/// Person standing at the bench, then walking (whole body, bone lengths fixed) towards the
/// robot's held tool until the body passes through it.
fn approach_recording(dir: &Path, robot_tcp: [f64; 3]) -> (PathBuf, Vec<Pose>) {
    let synth = forewarn::synth::generate(&forewarn::synth::SynthSettings { cycles: 1, noise_m: 0.0, ..Default::default() })
        .expect("synth");
    let stand = synth.people[0].frames[0];
    let rate = 60.0;
    let hand = stand[9];
    // Walk so that the right hand moves straight to the tool centre point and 0.3 m beyond.
    let d = [robot_tcp[0] - hand[0], robot_tcp[1] - hand[1], robot_tcp[2] - hand[2]];
    let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let dir_u = [d[0] / len, d[1] / len, d[2] / len];
    // Start 2 m further back than the bench edge, well outside any protective distance.
    let back = 2.0;
    let speed = 0.5; // m/s
    let hold = (5.0 * rate) as usize;
    let walk = (((back + len + 0.3) / speed) * rate) as usize;
    let mut frames = Vec::with_capacity(hold + walk);
    for i in 0..hold + walk {
        let s = -back + if i < hold { 0.0 } else { (i - hold) as f64 / rate * speed };
        let mut p = stand;
        for j in p.iter_mut() {
            for v in 0..3 {
                j[v] += dir_u[v] * s;
            }
        }
        frames.push(p);
    }
    let rec = Recording {
        source: dir.join("approach.csv"),
        rate_hz: rate,
        subject: Some("scripted-approach".into()),
        task: Some("approach".into()),
        synthetic: true,
        cycle_starts: None,
        people: vec![Track { name: "p0".into(), valid: vec![recording::ALL_VALID; frames.len()], frames: frames.clone() }],
    };
    let path = dir.join("approach.csv");
    recording::csv::write(&path, &rec).expect("write approach csv");
    (path, frames)
}

fn seg_dist(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let ap = [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
    let l2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2];
    let t = if l2 > 0.0 { ((ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2]) / l2).clamp(0.0, 1.0) } else { 0.0 };
    let q = [a[0] + t * ab[0] - p[0], a[1] + t * ab[1] - p[1], a[2] + t * ab[2] - p[2]];
    (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt()
}

#[test]
fn scripted_approach_gives_slow_then_stop_before_contact() {
    let dir = common::scratch("sidecar_approach");
    let p = prefix("approach");
    let robot = RobotModel::load(Path::new(forewarn::robot::DEFAULT_ROBOT_FILE)).expect("robot");
    let plan = pick_and_place(&robot, &PickPlaceSettings::default()).expect("plan");
    let mut q = [0.0; forewarn::wire::MAX_ROBOT_JOINTS];
    plan.config_at(0.0, &mut q);
    let tcp = robot.tcp_position(&q);
    let mut caps = [forewarn::robot::Capsule::default(); forewarn::robot::MAX_LINKS];
    robot.capsules_into(&q, &mut caps);
    let (rec, frames) = approach_recording(&dir, tcp);
    // Contact: the first frame where a joint (with its body margin) touches a link capsule.
    let margins = forewarn::hazard::HazardSettings::default().shapes.body_margin_m;
    let contact = frames
        .iter()
        .position(|pose| {
            (0..NUM_JOINTS).any(|j| caps.iter().take(robot.n_links()).any(|c| seg_dist(pose[j], c.a, c.b) <= c.r + margins[j]))
        })
        .expect("the scripted walk reaches the robot") as u64
        + 1; // pose_seq is 1-based

    let names = ServiceNames::with_prefix(&p);
    let ipc = Ipc::open("fwtest-approach", &names, &Capacities::default()).expect("ipc");
    let mut flags = Flags::new(&ipc);
    let _sidecar = Proc::spawn("sidecar", &dir, &sidecar_args(&p, &[]));
    flags.wait_for_sidecar();
    let _robot = Proc::spawn("robot-sim", &dir, &["robot-sim", "--hold", "--service-prefix", &p]);
    std::thread::sleep(Duration::from_millis(300));
    let mut replay = Proc::spawn("replay", &dir, &["replay", rec.to_str().expect("utf-8"), "--service-prefix", &p]);
    let n = frames.len();
    let done = flags.poll_until(Duration::from_secs(120), |f| f.answers.len() >= n);
    assert!(replay.wait_exit(Duration::from_secs(30)).is_some_and(|s| s.success()), "replay failed");
    assert!(done, "only {} of {n} frames answered", flags.answers.len());

    let level_at = |seq: u64| flags.answers.iter().find(|a| a.pose_seq == seq).map(|a| a.level());
    let first_slow = flags.answers.iter().find(|a| a.level() >= Level::Slow && a.pose_seq > 300).map(|a| a.pose_seq);
    let first_stop = flags.answers.iter().find(|a| a.level() == Level::Stop && a.pose_seq > 300).map(|a| a.pose_seq);
    eprintln!("first SLOW-or-worse after warm-up {first_slow:?}, first STOP {first_stop:?}, contact at {contact}");
    for s in [250u64, 290, 299] {
        if let Some(a) = flags.answers.iter().find(|a| a.pose_seq == s) {
            eprintln!(
                "frame {s}: level {:?} reasons {:#x} d {} S_p {}",
                a.level(),
                a.reasons,
                a.min_separation_m,
                a.protective_distance_m
            );
        }
    }
    // While the person stands far away (after the predictor's 4 s warm-up), the robot runs
    // at full speed: CLEAR, not merely "not STOP".
    assert!((250..=300).any(|s| level_at(s) == Some(Level::Clear)), "never CLEAR while standing far away");
    let first_slow = first_slow.expect("a SLOW during the approach");
    let first_stop = first_stop.expect("a STOP during the approach");
    assert!(first_slow < first_stop, "SLOW ({first_slow}) comes before STOP ({first_stop})");
    assert_eq!(level_at(first_slow), Some(Level::Slow), "the first raised level is SLOW");
    assert!(first_stop < contact, "STOP ({first_stop}) before contact ({contact})");
    // From the first STOP to contact the robot is never released.
    for s in first_stop..=contact {
        assert_eq!(level_at(s), Some(Level::Stop), "frame {s} between STOP and contact");
    }
}

#[test]
fn killing_the_pose_publisher_yields_pose_stale_stop_within_the_watchdog() {
    let dir = common::scratch("sidecar_kill_replay");
    let p = prefix("kill");
    let rec = synth_recording(&dir, 1, 2);
    let names = ServiceNames::with_prefix(&p);
    let ipc = Ipc::open("fwtest-kill", &names, &Capacities::default()).expect("ipc");
    let mut flags = Flags::new(&ipc);
    let watchdog_ms = 200u64;
    let heartbeat_hz = 20.0;
    let _sidecar = Proc::spawn("sidecar", &dir, &sidecar_args(&p, &["--pose-watchdog-ms", "200", "--heartbeat-hz", "20"]));
    flags.wait_for_sidecar();
    let _robot = Proc::spawn("robot-sim", &dir, &["robot-sim", "--service-prefix", &p]);
    let mut replay = Proc::spawn("replay", &dir, &["replay", rec.to_str().expect("utf-8"), "--loop", "--service-prefix", &p]);
    assert!(flags.poll_until(Duration::from_secs(60), |f| f.answers.len() >= 120), "frames are answered");
    replay.kill();
    let killed_ns = monotonic_ns();
    let found = flags.poll_until(Duration::from_secs(10), |f| {
        f.heartbeats.iter().any(|h| h.person == 1 && h.reasons & reason::POSE_STALE != 0)
    });
    assert!(found, "no pose-stale STOP after the replay was killed");
    let last = flags.answers.iter().filter(|a| a.person == 1).map(|a| a.pose_seq).max().expect("answers");
    let last_answer = *flags.answers.iter().find(|a| a.person == 1 && a.pose_seq == last).expect("last answer");
    let stale = *flags.heartbeats.iter().find(|h| h.person == 1 && h.reasons & reason::POSE_STALE != 0).expect("stale heartbeat");
    assert_eq!(stale.level(), Level::Stop);
    assert_eq!(stale.pose_seq, last, "the stale STOP names the last frame seen");
    // Between the last answered frame and the stale STOP, only heartbeats of the watchdog's
    // making: the STOP is due one watchdog after the last frame, published on the next tick
    // (half a heartbeat period); the bound adds one heartbeat period of scheduling slack.
    let bound_ns = (watchdog_ms * 1_000_000) + (2.0 * 1e9 / heartbeat_hz) as u64;
    let after_last = stale.publish_ns.saturating_sub(last_answer.publish_ns);
    assert!(after_last <= bound_ns, "stale STOP {} ms after the last answer", after_last / 1_000_000);
    assert!(stale.publish_ns >= killed_ns.saturating_sub(bound_ns));
    // Every later message for the person keeps saying STOP.
    flags.poll_until(Duration::from_millis(300), |_| false);
    assert!(flags.heartbeats.iter().filter(|h| h.person == 1 && h.seq > stale.seq).all(|h| h.level() == Level::Stop));
}

/// A raw iceoryx2 node in this process, as a script with the official package would make one:
/// nothing of `forewarn::ipc`, the service opened with nothing asked beyond its payload type.
fn stray_node(name: &str) -> iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service> {
    use iceoryx2::prelude::*;
    set_log_level_from_env_or(LogLevel::Error);
    NodeBuilder::new().name(&NodeName::new(name).expect("node name")).create::<ipc::Service>().expect("stray node")
}

/// The incident behind the single-writer rule: while `forewarn run` serves, another process of
/// the same user opens `PREFIX/hazard` and tries to publish a CLEAR. It may read the flags; its
/// publisher is refused by iceoryx2 (one publisher slot), and the sidecar keeps serving with the
/// same publisher id.
#[test]
fn a_foreign_process_reads_the_hazard_flags_but_is_refused_a_publisher_and_the_sidecar_serves_on() {
    use iceoryx2::prelude::*;
    let dir = common::scratch("sidecar_stray_publisher");
    let p = prefix("stray");
    let names = ServiceNames::with_prefix(&p);
    let ipc = Ipc::open("fwtest-stray", &names, &Capacities::default()).expect("ipc");
    let mut flags = Flags::new(&ipc);
    let mut sidecar = Proc::spawn("sidecar", &dir, &sidecar_args(&p, &[]));
    flags.wait_for_sidecar();

    let node = stray_node("fwtest-stray-script");
    let name = ServiceName::new(&names.hazard).expect("service name");
    let service = node.service_builder(&name).publish_subscribe::<HazardFlags>().open().expect("the stray opens the service");
    let subscriber = service.subscriber_builder().create().expect("the stray subscribes");
    let refused = service.publisher_builder().create().map(|_| ()).expect_err("the stray got a publisher");
    assert_eq!(refused, iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers);

    // The stray reads what the sidecar publishes (a heartbeat within a few periods).
    let t0 = Instant::now();
    let stray_got = loop {
        if let Some(s) = subscriber.receive().expect("stray receive") {
            break (*s.payload(), s.origin().value());
        }
        assert!(t0.elapsed() < Duration::from_secs(30), "the stray read nothing");
        std::thread::sleep(Duration::from_millis(5));
    };
    assert_eq!(stray_got.0.level(), Level::Stop, "nobody tracked: the sidecar says STOP");

    // The sidecar still serves: newer flags keep coming, all from one publisher, the one the
    // stray saw.
    let mut origins = std::collections::BTreeSet::new();
    let mut newer = 0;
    let t1 = Instant::now();
    while newer < 5 {
        if let Some((f, origin)) = flags.rx.receive_with_origin().expect("receive") {
            origins.insert(u128::from(origin));
            newer += usize::from(f.seq > stray_got.0.seq);
        }
        assert!(t1.elapsed() < Duration::from_secs(30), "the sidecar stopped publishing");
        let _ = flags.rx.wait_wakeup(Duration::from_millis(20));
    }
    assert_eq!(origins.into_iter().collect::<Vec<_>>(), vec![stray_got.1], "one publisher of hazard flags");
    assert!(sidecar.child.try_wait().expect("try_wait").is_none(), "the sidecar exited:\n{}", sidecar.log());
}

/// A service that another process created with other settings (here: the hazard service with
/// four publisher slots, as every forewarn process made it before the single-writer rule): the
/// sidecar refuses to start and says which setting differs.
#[test]
fn the_sidecar_refuses_to_start_on_a_hazard_service_with_other_settings_and_names_the_setting() {
    use iceoryx2::prelude::*;
    let dir = common::scratch("sidecar_other_settings");
    let p = prefix("settings");
    let names = ServiceNames::with_prefix(&p);
    let caps = Capacities::default();
    let node = stray_node("fwtest-settings-creator");
    let _service = node
        .service_builder(&ServiceName::new(&names.hazard).expect("name"))
        .publish_subscribe::<HazardFlags>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(caps.hazard_buffer)
        .history_size(0)
        .subscriber_max_borrowed_samples(2)
        .max_publishers(4)
        .max_subscribers(caps.max_subscribers)
        .max_nodes(caps.max_nodes)
        .create()
        .expect("hazard service with four publisher slots");
    let mut sidecar = Proc::spawn("sidecar", &dir, &sidecar_args(&p, &[]));
    let status = sidecar.wait_exit(Duration::from_secs(60));
    let log = sidecar.log();
    assert!(status.is_some_and(|s| !s.success()), "the sidecar started on a service with four publisher slots:\n{log}");
    assert!(log.contains("max_publishers = 4") && log.contains(&names.hazard), "the refusal does not name the setting:\n{log}");
    assert!(!log.contains("sidecar ready"), "reported ready before refusing:\n{log}");
}

/// The trust boundary is the Unix user (docs/threat-model.md): while a sidecar serves, every
/// iceoryx2 file it and its peers use is readable and writable by their user only (iceoryx2's
/// permissions without `dev_permissions`). The one exception is iceoryx2's 16-byte global
/// management segment (`*.global_mgmt`, a node counter, world-writable by design).
#[test]
fn the_shared_memory_files_are_private_to_the_user() {
    use std::os::unix::fs::PermissionsExt;
    let dir = common::scratch("sidecar_permissions");
    let p = prefix("perm");
    let names = ServiceNames::with_prefix(&p);
    let ipc = Ipc::open("fwtest-perm", &names, &Capacities::default()).expect("ipc");
    let mut flags = Flags::new(&ipc);
    let _sidecar = Proc::spawn("sidecar", &dir, &sidecar_args(&p, &[]));
    flags.wait_for_sidecar();

    fn walk(path: &Path, out: &mut Vec<(PathBuf, u32)>) {
        let Ok(entries) = std::fs::read_dir(path) else { return };
        for e in entries.flatten() {
            let Ok(meta) = e.metadata() else { continue }; // removed meanwhile by another test
            let name = e.file_name().to_string_lossy().into_owned();
            if meta.is_dir() {
                walk(&e.path(), out);
            } else if name.starts_with("iox2_") {
                out.push((e.path(), meta.permissions().mode() & 0o777));
            }
        }
    }
    let mut files = Vec::new();
    walk(Path::new("/dev/shm"), &mut files);
    walk(Path::new("/tmp/iceoryx2"), &mut files);
    assert!(files.iter().any(|(f, _)| f.to_string_lossy().ends_with(".data")), "no iceoryx2 data segment found: {files:?}");
    let open: Vec<_> =
        files.iter().filter(|(f, mode)| mode & 0o077 != 0 && !f.to_string_lossy().ends_with(".global_mgmt")).collect();
    assert!(open.is_empty(), "iceoryx2 files open to group or others: {open:?}");
}
