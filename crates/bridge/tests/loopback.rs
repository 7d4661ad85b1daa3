//! The bridge over loopback, in one process: the real sidecar loop (`forewarn_sidecar::run::serve`
//! with the bundled model) on private iceoryx2 services, the bridge on a free TCP port, and
//! zenoh client sessions as the remote tracker and monitors. What a plant would check before it
//! trusts the bridge: N frames in, N answers back in order; forged samples refused and counted;
//! a remote put on the flags' key reaching nobody; the clock offset learned; the bridge gone →
//! the sidecar's own `pose_stale` STOP; mutual TLS refusing a peer without the cell's certificate.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use forewarn_bridge::bridge::{Bridge, BridgeOptions, Status};
use forewarn_bridge::gate::GateSettings;
use forewarn_bridge::monitor::decode_flags;
use forewarn_bridge::session::{SessionOptions, client};
use forewarn_bridge::wire_bytes::bytes_of;
use forewarn_sidecar::clock::monotonic_ns;
use forewarn_sidecar::config::RawConfig;
use forewarn_sidecar::ipc::{Capacities, Ipc, ServiceNames};
use forewarn_sidecar::pipeline::PipelineBuilder;
use forewarn_sidecar::wire::{ALL_JOINTS_VALID, HazardFlags, Level, PoseFrame, reason, type_names};
use zenoh::Wait;
use zenoh::sample::SourceInfo;

/// Long enough for a loaded 2-core machine; the tests wait for events, never assert durations.
const PATIENCE: Duration = Duration::from_secs(20);

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").expect("bind").local_addr().expect("addr").port()
}

struct Sidecar {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Drop for Sidecar {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The sidecar's loop with the bundled model and robot on `prefix`'s services.
fn sidecar(prefix: &str) -> Sidecar {
    let mut raw = RawConfig::default();
    raw.services.pose = format!("{prefix}/pose");
    raw.services.robot = format!("{prefix}/robot");
    raw.services.hazard = format!("{prefix}/hazard");
    raw.services.prediction = format!("{prefix}/prediction");
    let settings = raw.validate().expect("config");
    let stop = Arc::new(AtomicBool::new(false));
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let thread = {
        let stop = Arc::clone(&stop);
        std::thread::spawn(move || {
            let model = forewarn_sidecar::run::load_model(&settings.model_path).expect("model");
            let mut pipeline = PipelineBuilder::new(&model).settings(&settings).build().expect("pipeline");
            let ipc =
                Ipc::open_sidecar("forewarn-bridge-test-sidecar", &settings.services.names, &settings.capacities).expect("ipc");
            ready_tx.send(()).expect("ready");
            forewarn_sidecar::run::serve(&ipc, &mut pipeline, &settings, Some(&stop)).expect("serve");
        })
    };
    ready_rx.recv_timeout(PATIENCE).expect("sidecar up");
    Sidecar { stop, thread: Some(thread) }
}

struct Running {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Status>>,
    endpoint: String,
}

impl Running {
    fn stop(mut self) -> Status {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().expect("thread").join().expect("bridge thread")
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn options(prefix: &str, listen: String, config_file: Option<std::path::PathBuf>, overrides: Vec<String>) -> BridgeOptions {
    BridgeOptions {
        prefix: prefix.to_string(),
        session: SessionOptions { config_file, listen: vec![listen], overrides, ..SessionOptions::default() },
        gate: GateSettings::default(),
        capacities: Capacities::default(),
        status_period: Duration::from_millis(200),
        mirror_prediction: true,
    }
}

fn bridge(o: BridgeOptions) -> Running {
    let endpoint = o.session.listen[0].clone();
    let b = Bridge::open(o).expect("bridge open");
    let stop = b.stop_flag();
    let thread = std::thread::spawn(move || b.run().expect("bridge run"));
    Running { stop, thread: Some(thread), endpoint }
}

fn connect(endpoint: &str, overrides: &[String]) -> zenoh::Session {
    let config = client(&[endpoint.to_string()], overrides).expect("client config");
    let deadline = Instant::now() + PATIENCE;
    loop {
        match zenoh::open(config.clone()).wait() {
            Ok(s) => return s,
            Err(e) if Instant::now() > deadline => panic!("cannot connect to {endpoint}: {e}"),
            Err(_) => std::thread::sleep(Duration::from_millis(50)),
        }
    }
}

fn frame(seq: u64, person: u32, stamp_ns: u64) -> PoseFrame {
    let mut f = PoseFrame { seq, stamp_ns, person, valid: ALL_JOINTS_VALID, ..PoseFrame::default() };
    // a standing person at the bench's near edge (README, "The bundled cell")
    let standing = [
        [0.0, -0.30, 1.00],
        [0.0, -0.30, 1.25],
        [0.0, -0.30, 1.50],
        [0.0, -0.28, 1.70],
        [-0.20, -0.30, 1.45],
        [-0.25, -0.20, 1.20],
        [-0.25, -0.05, 1.05],
        [0.20, -0.30, 1.45],
        [0.25, -0.20, 1.20],
        [0.25, -0.05, 1.05],
    ];
    f.joints = standing;
    f.joints[9][0] += 0.01 * (seq as f32 * 0.05).sin();
    f
}

/// Waits until `subscriber` says the bridge's pose subscription reached the tracker's session
/// (a put before that is dropped by zenoh: nobody subscribed yet).
fn wait_matched(publisher: &zenoh::pubsub::Publisher<'_>) {
    let deadline = Instant::now() + PATIENCE;
    while !publisher.matching_status().wait().expect("matching").matching() {
        assert!(Instant::now() < deadline, "the bridge's pose subscriber never matched");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn latest_status(
    sub: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    until: impl Fn(&Status) -> bool,
) -> Status {
    let deadline = Instant::now() + PATIENCE;
    loop {
        if let Ok(Some(s)) = sub.recv_timeout(Duration::from_millis(100)) {
            let st: Status = serde_json::from_slice(&s.payload().to_bytes()).expect("status JSON");
            if until(&st) {
                return st;
            }
        }
        assert!(Instant::now() < deadline, "no bridge status with the expected counts");
    }
}

#[test]
fn frames_in_answers_out_forgeries_refused_and_remote_flags_reach_nobody() {
    let prefix = format!("fw-bridge-test-a-{}", std::process::id());
    let _sidecar = sidecar(&prefix);
    let running = bridge(options(&prefix, format!("tcp/127.0.0.1:{}", free_port()), None, vec![]));

    let tracker = connect(&running.endpoint, &[]);
    let other = connect(&running.endpoint, &[]);
    // a third session forges: a session's own subscribers see its own puts without the network
    let forger = connect(&running.endpoint, &[]);
    let answers = tracker.declare_subscriber(format!("{prefix}/hazard")).wait().expect("sub");
    let others = other.declare_subscriber(format!("{prefix}/hazard")).wait().expect("sub");
    let status = other.declare_subscriber(format!("{prefix}/bridge/status")).wait().expect("sub");
    let alive = other.liveliness().declare_subscriber(format!("{prefix}/bridge/alive")).history(true).wait().expect("liveliness");
    let token = alive.recv_timeout(PATIENCE).expect("liveliness").expect("the bridge's liveliness token");
    assert_eq!(token.kind(), zenoh::sample::SampleKind::Put);

    let publisher = tracker.declare_publisher(format!("{prefix}/pose")).wait().expect("pub");
    wait_matched(&publisher);
    let mut sn = 0u32;
    let mut put = |bytes: &[u8], type_name: Option<&str>, source: bool| {
        sn += 1;
        let mut b = publisher.put(bytes.to_vec());
        if let Some(t) = type_name {
            b = b.attachment(t);
        }
        if source {
            b = b.source_info(SourceInfo::new(publisher.id(), sn));
        }
        b.wait().expect("put");
    };

    // forgeries first: none of them may reach the sidecar
    let good = frame(1, 1, monotonic_ns());
    put(&bytes_of(&good)[..100], Some(type_names::POSE_FRAME), true);
    put(&[bytes_of(&good), &[0u8; 8]].concat(), Some(type_names::POSE_FRAME), true);
    put(bytes_of(&good), Some("forewarn::PoseFrame.v0"), true);
    put(bytes_of(&good), None, true);
    put(bytes_of(&good), Some(type_names::POSE_FRAME), false);
    // a remote session puts a CLEAR on the flags' key
    let forged = HazardFlags { seq: 0xF0F0_F0F0, person: 1, level: Level::Clear as u32, ..HazardFlags::default() };
    forger.put(format!("{prefix}/hazard"), bytes_of(&forged).to_vec()).attachment(type_names::HAZARD_FLAGS).wait().expect("put");

    let n = 120u64;
    for seq in 1..=n {
        put(bytes_of(&frame(seq, 1, monotonic_ns())), Some(type_names::POSE_FRAME), true);
        std::thread::sleep(Duration::from_millis(8));
    }
    let mut order = Vec::new();
    let deadline = Instant::now() + PATIENCE;
    while (order.len() as u64) < n && Instant::now() < deadline {
        if let Ok(Some(s)) = answers.recv_timeout(Duration::from_millis(100)) {
            let f =
                decode_flags(&s.payload().to_bytes(), s.attachment().map(|a| a.to_bytes()).as_deref()).expect("a HazardFlags");
            assert_ne!(f.seq, 0xF0F0_F0F0, "the forged flags came back");
            if f.person == 1 && f.reasons & reason::HEARTBEAT == 0 {
                order.push(f.pose_seq);
            }
        }
    }
    assert_eq!(order, (1..=n).collect::<Vec<_>>(), "one answer per frame, in order, none lost");

    let mut seen = 0;
    while let Ok(Some(s)) = others.try_recv() {
        let f = decode_flags(&s.payload().to_bytes(), s.attachment().map(|a| a.to_bytes()).as_deref()).expect("a HazardFlags");
        assert_ne!(f.seq, 0xF0F0_F0F0, "a remote put on the flags' key reached another remote subscriber");
        seen += 1;
    }
    assert!(seen as u64 >= n, "the second client sees the sidecar's flags ({seen})");

    // a status published once every frame was forwarded may predate the last answers' mirror:
    // wait for one that counts both (it never comes if fewer than n flags went out)
    let st = latest_status(&status, |s| s.forwarded >= n && s.flags_out >= n);
    assert_eq!(st.forwarded, n);
    assert_eq!(st.refused["size"], 2);
    assert_eq!(st.refused["type_name"], 2);
    assert_eq!(st.refused["no_source"], 1);
    assert_eq!(st.received, n + 5);
    let end = running.stop();
    assert_eq!(end.forwarded, n);
}

#[test]
fn an_injected_clock_offset_is_learned_within_a_millisecond() {
    let prefix = format!("fw-bridge-test-b-{}", std::process::id());
    let _sidecar = sidecar(&prefix);
    let running = bridge(options(&prefix, format!("tcp/127.0.0.1:{}", free_port()), None, vec![]));
    let tracker = connect(&running.endpoint, &[]);
    let status = tracker.declare_subscriber(format!("{prefix}/bridge/status")).wait().expect("sub");
    let publisher = tracker.declare_publisher(format!("{prefix}/pose")).wait().expect("pub");
    wait_matched(&publisher);
    // the tracker's clock is 3.7 s ahead of ours: its stamps = our time + 3.7 s
    let injected: i64 = 3_700_000_000;
    for seq in 1..=60u32 {
        let f = frame(u64::from(seq), 2, (monotonic_ns() as i64 + injected) as u64);
        publisher
            .put(bytes_of(&f).to_vec())
            .attachment(type_names::POSE_FRAME)
            .source_info(SourceInfo::new(publisher.id(), seq))
            .wait()
            .expect("put");
        std::thread::sleep(Duration::from_micros(16_667));
    }
    let st = latest_status(&status, |s| s.forwarded >= 60);
    let estimate = st.offsets_ns[&2];
    let err_ns = estimate + injected;
    eprintln!(
        "injected offset {} ns, estimate {} ns, error {} µs (the smallest one-way delay)",
        -injected,
        estimate,
        err_ns / 1000
    );
    assert!((0..=1_000_000).contains(&err_ns), "offset error {err_ns} ns");
    assert_eq!(st.refused.values().sum::<u64>(), 0);
}

#[test]
fn a_stopped_bridge_is_silence_and_the_sidecar_says_pose_stale_stop() {
    let prefix = format!("fw-bridge-test-c-{}", std::process::id());
    let _sidecar = sidecar(&prefix);
    let running = bridge(options(&prefix, format!("tcp/127.0.0.1:{}", free_port()), None, vec![]));
    let local =
        Ipc::open("forewarn-bridge-test-robot", &ServiceNames::with_prefix(&prefix), &Capacities::default()).expect("ipc");
    let flags = local.hazard_receiver().expect("flags");
    let tracker = connect(&running.endpoint, &[]);
    let monitor = connect(&running.endpoint, &[]);
    let alive =
        monitor.liveliness().declare_subscriber(format!("{prefix}/bridge/alive")).history(true).wait().expect("liveliness");
    let publisher = tracker.declare_publisher(format!("{prefix}/pose")).wait().expect("pub");
    wait_matched(&publisher);
    let mut last = 0;
    let mut seq = 0u64;
    let deadline = Instant::now() + PATIENCE;
    while last < 30 {
        seq += 1;
        let f = frame(seq, 3, monotonic_ns());
        publisher
            .put(bytes_of(&f).to_vec())
            .attachment(type_names::POSE_FRAME)
            .source_info(SourceInfo::new(publisher.id(), seq as u32))
            .wait()
            .expect("put");
        std::thread::sleep(Duration::from_millis(16));
        while let Ok(Some(a)) = flags.receive() {
            if a.person == 3 && a.reasons & reason::HEARTBEAT == 0 {
                last = a.pose_seq;
            }
        }
        assert!(Instant::now() < deadline, "no answers through the bridge");
    }
    let status = running.stop();
    let forwarded_last = status.forwarded;
    // the tracker keeps sending into the void; the sidecar hears nothing and says so
    let mut stale = None;
    let deadline = Instant::now() + PATIENCE;
    while stale.is_none() {
        seq += 1;
        let f = frame(seq, 3, monotonic_ns());
        let _ = publisher
            .put(bytes_of(&f).to_vec())
            .attachment(type_names::POSE_FRAME)
            .source_info(SourceInfo::new(publisher.id(), seq as u32))
            .wait();
        std::thread::sleep(Duration::from_millis(16));
        while let Ok(Some(a)) = flags.receive() {
            if a.person == 3 && a.reasons & reason::POSE_STALE != 0 {
                stale = Some(a);
            }
        }
        assert!(Instant::now() < deadline, "no pose_stale STOP after the bridge stopped");
    }
    let stale = stale.expect("stale");
    assert_eq!(stale.level(), Level::Stop);
    assert_eq!(stale.pose_seq, forwarded_last, "the STOP answers the last frame the bridge forwarded");
    // and the monitor saw the bridge's token come and go
    let mut kinds = Vec::new();
    let deadline = Instant::now() + PATIENCE;
    while !kinds.contains(&zenoh::sample::SampleKind::Delete) && Instant::now() < deadline {
        if let Ok(Some(s)) = alive.recv_timeout(Duration::from_millis(100)) {
            kinds.push(s.kind());
        }
    }
    assert_eq!(kinds, [zenoh::sample::SampleKind::Put, zenoh::sample::SampleKind::Delete]);
}

/// Throwaway certificates: a CA, the bridge's (localhost), a tracker's and a monitor's (signed
/// by the CA), and an outsider's (self-signed).
fn certificates(dir: &std::path::Path) {
    use rcgen::{BasicConstraints, CertificateParams, CertifiedIssuer, DistinguishedName, DnType, IsCa, KeyPair};
    let mut ca = CertificateParams::new(Vec::<String>::new()).expect("params");
    ca.distinguished_name = DistinguishedName::new();
    ca.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca.distinguished_name.push(DnType::CommonName, "forewarn test cell CA");
    let ca = CertifiedIssuer::self_signed(ca, KeyPair::generate().expect("key")).expect("ca");
    std::fs::write(dir.join("ca.pem"), ca.pem()).expect("write");
    for (name, cn, signed) in [
        ("bridge", "forewarn-bridge", true),
        ("tracker", "forewarn-tracker", true),
        ("monitor", "forewarn-monitor", true),
        ("outsider", "forewarn-tracker", false),
    ] {
        let key = KeyPair::generate().expect("key");
        let mut p = CertificateParams::new(vec!["localhost".to_string()]).expect("params");
        // the common name is the ACL's subject: the only one (rcgen starts with a placeholder)
        p.distinguished_name = DistinguishedName::new();
        p.distinguished_name.push(DnType::CommonName, cn);
        let cert = if signed { p.signed_by(&key, &ca).expect("sign") } else { p.self_signed(&key).expect("self-sign") };
        std::fs::write(dir.join(format!("{name}.pem")), cert.pem()).expect("write");
        std::fs::write(dir.join(format!("{name}-key.pem")), key.serialize_pem()).expect("write");
    }
}

fn tls_client(dir: &std::path::Path, who: &str) -> Vec<String> {
    let p = |f: &str| format!("{:?}", dir.join(f).display().to_string());
    vec![
        format!("transport/link/tls/root_ca_certificate:{}", p("ca.pem")),
        format!("transport/link/tls/connect_certificate:{}", p(&format!("{who}.pem"))),
        format!("transport/link/tls/connect_private_key:{}", p(&format!("{who}-key.pem"))),
        "transport/link/tls/enable_mtls:true".to_string(),
        "connect/timeout_ms:2000".to_string(),
        "connect/exit_on_failure:true".to_string(),
    ]
}

#[test]
fn mutual_tls_admits_the_cells_certificates_only_and_monitors_send_no_pose() {
    let prefix = format!("fw-bridge-test-d-{}", std::process::id());
    let dir = std::env::temp_dir().join(format!("forewarn-bridge-tls-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    certificates(&dir);
    let p = |f: &str| format!("{:?}", dir.join(f).display().to_string());
    let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/zenoh-bridge-tls.json5");
    let overrides = vec![
        format!("transport/link/tls/root_ca_certificate:{}", p("ca.pem")),
        format!("transport/link/tls/listen_certificate:{}", p("bridge.pem")),
        format!("transport/link/tls/listen_private_key:{}", p("bridge-key.pem")),
    ];
    let _sidecar = sidecar(&prefix);
    let endpoint = format!("tls/localhost:{}", free_port());
    let running = bridge(options(&prefix, endpoint.clone(), Some(shipped), overrides));

    let tracker = connect(&endpoint, &tls_client(&dir, "tracker"));
    let monitor = connect(&endpoint, &tls_client(&dir, "monitor"));
    let outsider = zenoh::open(client(std::slice::from_ref(&endpoint), &tls_client(&dir, "outsider")).expect("config")).wait();
    assert!(outsider.is_err(), "a certificate the cell's CA did not sign is refused");
    let no_cert = {
        let mut o = tls_client(&dir, "tracker");
        o.retain(|s| !s.contains("connect_certificate") && !s.contains("connect_private_key"));
        zenoh::open(client(std::slice::from_ref(&endpoint), &o).expect("config")).wait()
    };
    assert!(no_cert.is_err(), "a peer without a certificate is refused");

    let answers = monitor.declare_subscriber(format!("{prefix}/hazard")).wait().expect("sub");
    let status = monitor.declare_subscriber(format!("{prefix}/bridge/status")).wait().expect("sub");
    let from_monitor = monitor.declare_publisher(format!("{prefix}/pose")).wait().expect("pub");
    let publisher = tracker.declare_publisher(format!("{prefix}/pose")).wait().expect("pub");
    wait_matched(&publisher);
    // the monitor's certificate may not send pose frames: its puts never reach the bridge
    for seq in 1..=10u32 {
        let f = frame(u64::from(seq), 9, monotonic_ns());
        from_monitor
            .put(bytes_of(&f).to_vec())
            .attachment(type_names::POSE_FRAME)
            .source_info(SourceInfo::new(from_monitor.id(), seq))
            .wait()
            .expect("put");
    }
    let n = 30u64;
    for seq in 1..=n {
        let f = frame(seq, 4, monotonic_ns());
        publisher
            .put(bytes_of(&f).to_vec())
            .attachment(type_names::POSE_FRAME)
            .source_info(SourceInfo::new(publisher.id(), seq as u32))
            .wait()
            .expect("put");
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut got = 0;
    let deadline = Instant::now() + PATIENCE;
    while got < n && Instant::now() < deadline {
        if let Ok(Some(s)) = answers.recv_timeout(Duration::from_millis(100)) {
            let f = decode_flags(&s.payload().to_bytes(), s.attachment().map(|a| a.to_bytes()).as_deref()).expect("flags");
            assert_ne!(f.person, 9, "a monitor's pose frame was answered");
            if f.person == 4 && f.reasons & reason::HEARTBEAT == 0 {
                got += 1;
            }
        }
    }
    assert_eq!(got, n, "the tracker's frames answered over TLS, to the monitor");
    let st = latest_status(&status, |s| s.forwarded >= n);
    assert_eq!((st.received, st.forwarded), (n, n), "the monitor's frames never reached the bridge");
    drop(running);
    let _ = std::fs::remove_dir_all(&dir);
}
