//! `forewarn latency`: end-to-end latency over real shared memory, against the transport floor
//! measured in the same run, with a Unix-socket baseline, allocation counts and a soak mode.
//!
//! The command spawns this same binary three times per mode (hidden `--role` arguments): the
//! pose publisher, the sidecar and the flags subscriber, each its own process; see
//! [`forewarn::latency`] for what they exchange and docs/latency.md for how to read the figures.
//!
//! The allocation figures come from the binary's counting allocator ([`forewarn::alloc_count`],
//! installed in `src/main.rs`).

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, ChildStdout, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use forewarn::latency::report::{self, ModeReport, RssSample};
use forewarn::latency::{self, ComputeKind, RunSpec, Transport, Wake};

/// Allocations (reallocations included) and bytes allocated by this process so far.
fn alloc_counts() -> (u64, u64) {
    let c = forewarn::alloc_count::process();
    (c.allocations, c.bytes)
}

/// Which modes to measure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Pacing {
    /// At the rate (`--rate`).
    Paced,
    /// Closed loop: next frame when the previous answer is back.
    FlatOut,
}

/// `--transport`: the tool's transports, and the zenoh bridge with the feature `bridge`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TransportArg {
    /// iceoryx2 publish-subscribe over shared memory.
    Iceoryx2,
    /// Unix-domain datagram sockets.
    UnixSocket,
    /// Through the zenoh bridge over loopback, against iceoryx2 in the same run.
    #[cfg(feature = "bridge")]
    Zenoh,
}

impl TransportArg {
    /// The three-process tool's transport (`None` for the bridge).
    fn plain(self) -> Option<Transport> {
        match self {
            TransportArg::Iceoryx2 => Some(Transport::Iceoryx2),
            TransportArg::UnixSocket => Some(Transport::UnixSocket),
            #[cfg(feature = "bridge")]
            TransportArg::Zenoh => None,
        }
    }
}

/// Role of a spawned helper process (internal).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Role {
    /// Pose publisher.
    Publisher,
    /// Sidecar (validate → compute → flags).
    Sidecar,
    /// Flags subscriber (measures).
    Subscriber,
}

/// Arguments of `forewarn latency`.
#[derive(clap::Args, Debug)]
#[command(
    about = "Measure end-to-end latency (pose stamp → hazard flags received) over real shared memory",
    long_about = "Starts a pose publisher, the sidecar and a flags subscriber as separate processes and \
measures, per frame, pose stamp → flags received and the sidecar's own compute time. In the same run it \
measures the transport floor (the same processes ping-ponging the same payloads with no compute) and \
reports end-to-end ÷ floor. Modes: iceoryx2 and a Unix-domain-socket baseline; event wake-up and busy \
polling; paced at --rate and flat out.\n\nExamples:\n  forewarn latency\n  forewarn latency --transport iceoryx2 \
--wake event --pacing paced --duration 600 --json soak.json\n  forewarn latency --load 1 --json out/latency.json --picture out/latency.png"
)]
pub struct Args {
    /// Transports to measure (repeatable). `zenoh` (feature `bridge`): pose → flags through
    /// `forewarn bridge` over loopback against the iceoryx2 path, same run (docs/latency.md).
    #[arg(long, value_enum, num_args = 1.., default_values = ["iceoryx2", "unix-socket"])]
    pub transport: Vec<TransportArg>,
    /// Wake-ups to measure (repeatable).
    #[arg(long, value_enum, num_args = 1.., default_values = ["event", "busy"])]
    pub wake: Vec<Wake>,
    /// Pacings to measure (repeatable).
    #[arg(long, value_enum, num_args = 1.., default_values = ["paced", "flat-out"])]
    pub pacing: Vec<Pacing>,
    /// Frame rate of the paced modes, Hz (the synthetic task's recording rate).
    #[arg(long, default_value_t = 60.0)]
    pub rate: f64,
    /// End-to-end frames per paced mode (as many floor frames are interleaved).
    #[arg(long, default_value_t = 1200)]
    pub frames: u64,
    /// End-to-end frames per flat-out mode.
    #[arg(long, default_value_t = 20000)]
    pub flat_frames: u64,
    /// Leading frames per stream left out of the statistics.
    #[arg(long, default_value_t = 60)]
    pub warmup: u64,
    /// Soak: run each paced mode for this many seconds instead of --frames (RSS is sampled).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Per-frame compute of the sidecar: the real pipeline of `forewarn run` (predictor +
    /// hazard engine) or frame validation only.
    #[arg(long, value_enum, default_value = "pipeline")]
    pub compute: ComputeKind,
    /// Model file of the pipeline compute.
    #[arg(long, default_value = "models/synthetic-default.fwm", value_name = "FILE")]
    pub model: PathBuf,
    /// Robot file of the pipeline compute.
    #[arg(long, default_value = forewarn::robot::DEFAULT_ROBOT_FILE, value_name = "FILE")]
    pub robot: PathBuf,
    /// Pin the helper processes to CPUs (sidecar alone on the last allowed CPU, publisher and
    /// subscriber on the first) when at least two are allowed.
    #[arg(long)]
    pub pin: bool,
    /// Product scenario instead of the modes: drive `forewarn run` itself over its services
    /// (latency, allocations per frame of its whole process), then SIGKILL and restart it this
    /// many times and report the recovery time (kill → first answer of the new process).
    #[arg(long, value_name = "N")]
    pub restart: Option<usize>,
    /// With `--restart`: the wake strategy of `forewarn run` (`run.wake`; default: its config
    /// default, `spin-before-frame`).
    #[arg(long, value_enum, value_name = "MODE")]
    pub sidecar_wake: Option<forewarn::config::WakeMode>,
    /// With `--restart`: `run.wake_lead_us` of `forewarn run`.
    #[arg(long, value_name = "US")]
    pub sidecar_wake_lead_us: Option<u64>,
    /// With `--restart`: `run.rehearse` of `forewarn run` (`true` or `false`).
    #[arg(long, value_name = "BOOL")]
    pub sidecar_rehearse: Option<bool>,
    /// With `--restart`: `run.spin_us` of `forewarn run`.
    #[arg(long, value_name = "US")]
    pub sidecar_spin_us: Option<u64>,
    /// With `--restart`: `forewarn run --events FILE` (the level-change file on; each restart
    /// appends to it).
    #[arg(long, value_name = "FILE")]
    pub sidecar_events: Option<std::path::PathBuf>,
    /// With `--restart`: `forewarn run --metrics ADDR` (the metrics listener on; give port 0,
    /// e.g. `127.0.0.1:0`, so that a restart never finds the port taken).
    #[arg(long, value_name = "ADDR")]
    pub sidecar_metrics: Option<String>,
    /// With `--restart`: skip the transport-floor run that follows the product run.
    #[arg(long)]
    pub no_floor: bool,
    /// Background CPU load: this many busy threads in the parent process during the run.
    #[arg(long, default_value_t = 0)]
    pub load: usize,
    /// Hold a PM QoS CPU wake-up latency request of this many µs during the run (system-wide:
    /// every role, the floor and, with `--restart`, `forewarn run` see it; 0 = idle CPUs poll
    /// instead of halting). Needs write access to /dev/cpu_dma_latency.
    #[arg(long, value_name = "US")]
    pub cpu_latency_us: Option<u32>,
    /// Write the per-mode figures as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write the latency-by-percentile picture (PNG).
    #[arg(long, default_value = "out/latency.png")]
    pub picture: PathBuf,
    /// Internal: run as one of the helper processes.
    #[arg(long, value_enum, hide = true)]
    pub role: Option<Role>,
    /// Internal: the helper's run spec (JSON).
    #[arg(long, hide = true)]
    pub spec: Option<String>,
}

/// Entry point.
pub fn run(args: Args) -> anyhow::Result<()> {
    if let Some(role) = args.role {
        return run_role(role, &args);
    }
    if !(args.rate.is_finite() && args.rate > 0.0 && args.rate <= 10_000.0) {
        bail!("--rate {} is out of range (0, 10000] Hz", args.rate);
    }
    if args.frames <= args.warmup || args.flat_frames <= args.warmup {
        bail!("--frames ({}) and --flat-frames ({}) must exceed --warmup ({})", args.frames, args.flat_frames, args.warmup);
    }
    #[cfg(feature = "bridge")]
    if args.transport.contains(&TransportArg::Zenoh) {
        return zenoh_latency(args.rate, args.frames, args.warmup, args.json.as_deref());
    }
    // Held for the whole run (system-wide: the helpers and `forewarn run` see it too).
    let _cpu_latency = args.cpu_latency_us.map(forewarn::pmqos::CpuLatencyRequest::hold).transpose()?;
    if let Some(n) = args.restart {
        return run_product(&args, n);
    }
    if args.compute == ComputeKind::Pipeline {
        // Fail here, with the file named, rather than in a helper process.
        latency::PipelineCompute::from_files(&args.model, &args.robot).context("building the pipeline compute")?;
    }
    let paths = (args.model.clone(), args.robot.clone());
    let stop_load = Arc::new(AtomicBool::new(false));
    let load: Vec<_> = (0..args.load)
        .map(|_| {
            let stop = stop_load.clone();
            std::thread::spawn(move || {
                let mut x = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                }
            })
        })
        .collect();
    let mut rows = Vec::new();
    let result = (|| -> anyhow::Result<()> {
        for &pacing in &args.pacing {
            for transport in args.transport.iter().filter_map(|t| t.plain()) {
                for &wake in &args.wake {
                    if transport == Transport::UnixSocket && wake == Wake::Hybrid {
                        eprintln!("skipping uds/hybrid (hybrid wake-up is implemented for iceoryx2 only)");
                        continue;
                    }
                    let rate_hz = match pacing {
                        Pacing::Paced => Some(args.rate),
                        Pacing::FlatOut => None,
                    };
                    let frames = match (pacing, args.duration) {
                        (Pacing::Paced, Some(d)) => (d * args.rate).ceil() as u64,
                        (Pacing::Paced, None) => args.frames,
                        (Pacing::FlatOut, _) => args.flat_frames,
                    };
                    let spec = RunSpec {
                        transport,
                        wake,
                        rate_hz,
                        frames: frames.max(args.warmup + 1),
                        warmup: args.warmup,
                        channel: channel_for(transport, rows.len())?,
                        compute: args.compute,
                        pin: args.pin,
                    };
                    eprintln!("measuring {} ({} frames) …", spec.label(), spec.frames);
                    let row = measure(&spec, args.load, &paths)?;
                    eprint!("{}", report::table(std::slice::from_ref(&row)));
                    rows.push(row);
                }
            }
        }
        Ok(())
    })();
    stop_load.store(true, Ordering::Relaxed);
    for t in load {
        let _ = t.join();
    }
    result?;
    println!("forewarn latency — {} (load threads: {}{})", machine(), args.load, cpu_latency_note(args.cpu_latency_us));
    print!("{}", report::table(&rows));
    println!(
        "(µs; flr = transport floor in the same run; ×p50 = end-to-end p50 ÷ floor p50; cmp = sidecar compute; alloc/f = heap allocations per message in the whole sidecar process)"
    );
    for r in &rows {
        if let Some(m) = &r.memory {
            println!(
                "{}: sidecar RSS {:.0} → {:.0} KiB (max {}), slope {:+.1} KiB/min over {} samples: {}",
                r.mode,
                m.early_kib,
                m.late_kib,
                m.max_kib,
                m.slope_kib_per_min,
                m.samples,
                if m.flat { "flat" } else { "GROWING" }
            );
        }
    }
    if let Some(dir) = args.picture.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    report::picture(&rows, &args.picture).with_context(|| format!("writing {}", args.picture.display()))?;
    println!("picture: {}", args.picture.display());
    if let Some(path) = &args.json {
        let mut out: Vec<ModeReport> = rows.clone();
        for r in &mut out {
            r.e2e_hist.clear();
            r.floor_hist.clear();
        }
        let doc = serde_json::json!({
            "machine": machine(),
            "load_threads": args.load,
            "cpu_latency_us": args.cpu_latency_us,
            "modes": out
        });
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        std::fs::write(path, serde_json::to_string_pretty(&doc)?).with_context(|| format!("writing {}", path.display()))?;
        println!("json: {}", path.display());
    }
    let lost: u64 = rows.iter().map(|r| r.lost + r.floor_lost).sum();
    if lost > 0 {
        bail!("{lost} frames were lost");
    }
    Ok(())
}

/// The header's note on a PM QoS request held during the run.
fn cpu_latency_note(us: Option<u32>) -> String {
    us.map(|us| format!("; PM QoS CPU wake-up latency ≤ {us} µs held")).unwrap_or_default()
}

/// The first three fields of `/proc/loadavg` (`?` where it cannot be read).
fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|l| l.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".into())
}

fn machine() -> String {
    let cores = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0);
    format!("{cores}-core {}", std::env::consts::ARCH)
}

fn channel_for(t: Transport, i: usize) -> anyhow::Result<String> {
    let tag = format!("forewarn-latency-{}-{}", std::process::id(), i);
    Ok(match t {
        Transport::Iceoryx2 => tag,
        Transport::UnixSocket => {
            let d = std::env::temp_dir().join(tag);
            std::fs::create_dir_all(&d).with_context(|| format!("creating {}", d.display()))?;
            d.to_string_lossy().into_owned()
        }
    })
}

struct Helper {
    child: Child,
    out: BufReader<ChildStdout>,
    role: Role,
}

impl Helper {
    fn spawn(role: Role, spec: &RunSpec, paths: &(PathBuf, PathBuf)) -> anyhow::Result<Helper> {
        let exe = std::env::current_exe().context("locating the forewarn binary")?;
        let mut child = Command::new(exe)
            .arg("latency")
            .arg("--role")
            .arg(match role {
                Role::Publisher => "publisher",
                Role::Sidecar => "sidecar",
                Role::Subscriber => "subscriber",
            })
            .arg("--spec")
            .arg(serde_json::to_string(spec)?)
            .arg("--model")
            .arg(&paths.0)
            .arg("--robot")
            .arg(&paths.1)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .context("spawning a latency helper process")?;
        let out = BufReader::new(child.stdout.take().context("helper stdout")?);
        let mut h = Helper { child, out, role };
        let line = h.line()?;
        if line.trim() != "READY" {
            bail!("{:?} helper did not come up: {line:?}", h.role);
        }
        Ok(h)
    }
    fn line(&mut self) -> anyhow::Result<String> {
        let mut s = String::new();
        self.out.read_line(&mut s)?;
        Ok(s)
    }
    /// Reads the helper's `RESULT` line (on a thread, so a large result cannot fill the pipe
    /// while we wait for the exit) and then its exit status; kills it after `timeout`.
    fn result<T: serde::de::DeserializeOwned>(self, timeout: Duration) -> anyhow::Result<T> {
        let Helper { mut child, mut out, role } = self;
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut s = String::new();
            let r = out.read_line(&mut s).map(|_| s);
            let _ = tx.send(r);
        });
        let line = match rx.recv_timeout(timeout) {
            Ok(r) => r?,
            Err(_) => {
                let _ = child.kill();
                let _ = child.wait();
                bail!("{role:?} helper did not finish within {timeout:?}");
            }
        };
        let status = child.wait()?;
        let json = line.strip_prefix("RESULT ").with_context(|| format!("{role:?} helper ({status}) printed no result"))?;
        Ok(serde_json::from_str(json.trim())?)
    }
}

fn measure(spec: &RunSpec, load: usize, paths: &(PathBuf, PathBuf)) -> anyhow::Result<ModeReport> {
    let t0 = Instant::now();
    let sub = Helper::spawn(Role::Subscriber, spec, paths)?;
    let sidecar = Helper::spawn(Role::Sidecar, spec, paths)?;
    let sidecar_pid = sidecar.child.id();
    let mut publ = Helper::spawn(Role::Publisher, spec, paths)?;
    let mut rss = Vec::new();
    let mut next_sample = Instant::now();
    let expected = match spec.rate_hz {
        Some(r) => Duration::from_secs_f64(spec.frames as f64 / r + 30.0),
        None => Duration::from_secs(600),
    };
    let pb = indicatif::ProgressBar::new(expected.as_secs());
    pb.set_style(
        indicatif::ProgressStyle::with_template("  {elapsed_precise} {wide_bar} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    loop {
        if publ.child.try_wait()?.is_some() {
            break;
        }
        if t0.elapsed() > expected {
            let _ = publ.child.kill();
            bail!("publisher for {} did not finish within {:?}", spec.label(), expected);
        }
        if Instant::now() >= next_sample {
            if let Some(kib) = report::rss_kib(sidecar_pid) {
                rss.push(RssSample { t_s: t0.elapsed().as_secs_f64(), rss_kib: kib });
                pb.set_message(format!("sidecar RSS {kib} KiB"));
            }
            pb.set_position(t0.elapsed().as_secs());
            next_sample += Duration::from_secs(1);
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    pb.finish_and_clear();
    let p: latency::PubResult = publ.result(Duration::from_secs(5))?;
    let s: latency::SidecarResult = sidecar.result(Duration::from_secs(10))?;
    let r: latency::SubResult = sub.result(Duration::from_secs(10))?;
    if spec.transport == Transport::UnixSocket {
        let _ = std::fs::remove_dir_all(&spec.channel);
    }
    Ok(ModeReport::new(spec, &p, &s, &r, load, t0.elapsed().as_secs_f64(), rss))
}

fn run_role(role: Role, args: &Args) -> anyhow::Result<()> {
    let spec: RunSpec = serde_json::from_str(args.spec.as_deref().context("--role needs --spec")?).context("parsing --spec")?;
    let line = match role {
        Role::Publisher => serde_json::to_string(&latency::run_publisher(&spec)?)?,
        Role::Sidecar => {
            let mut compute: Box<dyn latency::FrameCompute> = match spec.compute {
                ComputeKind::Pipeline => Box::new(latency::PipelineCompute::from_files(&args.model, &args.robot)?),
            };
            serde_json::to_string(&latency::run_sidecar(&spec, compute.as_mut(), &alloc_counts)?)?
        }
        Role::Subscriber => serde_json::to_string(&latency::run_subscriber(&spec, Duration::from_secs(5))?)?,
    };
    println!("RESULT {line}");
    Ok(())
}

/// `--restart N`: the product sidecar (`forewarn run`) driven, measured, killed and restarted.
fn run_product(args: &Args, restarts: usize) -> anyhow::Result<()> {
    use forewarn::latency::product::{self, ProductSpec};
    if args.frames <= args.warmup {
        bail!("--frames ({}) must exceed --warmup ({})", args.frames, args.warmup);
    }
    let exe = std::env::current_exe().context("locating the forewarn binary")?;
    let prefix = format!("forewarn-latency-run-{}", std::process::id());
    let dir = std::env::temp_dir().join(&prefix);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let log_path = |i: usize| dir.join(format!("sidecar-{i}.log"));
    let spec = ProductSpec {
        prefix: prefix.clone(),
        rate_hz: args.rate,
        frames: args.frames,
        warmup: args.warmup,
        restarts,
        settle_frames: (args.rate as u64).max(10),
        robot: args.robot.clone(),
        model: args.model.clone(),
    };
    let wake = args.sidecar_wake.map(|w| match w {
        forewarn::config::WakeMode::Event => "event",
        forewarn::config::WakeMode::SpinBeforeFrame => "spin-before-frame",
    });
    let mut start = |i: usize| -> Result<Child, latency::LatencyError> {
        let err = std::fs::File::create(log_path(i)).map_err(|e| latency::LatencyError::Transfer(format!("sidecar log: {e}")))?;
        Command::new(&exe)
            .arg("run")
            .arg("--model")
            .arg(&args.model)
            .arg("--robot-model")
            .arg(&args.robot)
            .args(["--service-prefix", &prefix, "--stats-interval-s", "5"])
            .args(wake.iter().flat_map(|w| ["--wake", w]))
            .args(args.sidecar_wake_lead_us.iter().flat_map(|v| ["--wake-lead-us".to_string(), v.to_string()]))
            .args(args.sidecar_spin_us.iter().flat_map(|v| ["--spin-us".to_string(), v.to_string()]))
            .args(args.sidecar_rehearse.iter().flat_map(|v| ["--rehearse".to_string(), v.to_string()]))
            .args(args.sidecar_events.iter().flat_map(|v| [std::ffi::OsString::from("--events"), v.clone().into_os_string()]))
            .args(args.sidecar_metrics.iter().flat_map(|v| ["--metrics".to_string(), v.clone()]))
            .env("FOREWARN_LOG", "info")
            .env("NO_COLOR", "1")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(err)
            .spawn()
            .map_err(|e| latency::LatencyError::Transfer(format!("starting forewarn run: {e}")))
    };
    let log = |i: usize| std::fs::read_to_string(log_path(i)).unwrap_or_default();
    eprintln!("driving `forewarn run` ({} frames at {} Hz, then {restarts} kill-and-restart cycles) …", args.frames, args.rate);
    let load_before = loadavg();
    let r = product::run(&spec, &mut start, &log)?;
    let us = |ns: u64| ns as f64 / 1000.0;
    // The transport floor of the same run: the latency helpers ping-ponging the same payloads
    // over iceoryx2 with event wake-ups and no compute, paced at the same rate.
    let floor = if args.no_floor {
        None
    } else {
        eprintln!("measuring the transport floor (iceoryx2/event/paced, {} frames) …", args.frames);
        let fspec = RunSpec {
            transport: Transport::Iceoryx2,
            wake: Wake::Event,
            rate_hz: Some(args.rate),
            frames: args.frames,
            warmup: args.warmup,
            channel: channel_for(Transport::Iceoryx2, 0)?,
            compute: ComputeKind::Pipeline,
            pin: false,
        };
        Some(measure(&fspec, 0, &(args.model.clone(), args.robot.clone()))?)
    };
    let load_after = loadavg();
    println!(
        "forewarn latency --restart — {} (`forewarn run` as the sidecar, this process publishing poses and robot state{})",
        machine(),
        cpu_latency_note(args.cpu_latency_us)
    );
    println!(
        "forewarn-run/event/{:.0}Hz: e2e p50 {:.1} p90 {:.1} p99 {:.1} p99.9 {:.1} max {:.1} µs; compute p50 {:.1} p99.9 {:.1} µs; \
         {} frames measured, {} sent, {} lost, {} answered twice; allocations/frame (whole process) {}",
        args.rate,
        us(r.e2e.p50_ns),
        us(r.e2e.p90_ns),
        us(r.e2e.p99_ns),
        us(r.e2e.p999_ns),
        us(r.e2e.max_ns),
        us(r.compute.p50_ns),
        us(r.compute.p999_ns),
        r.e2e.count,
        r.sent,
        r.lost,
        r.duplicates,
        r.allocations_per_frame
            .map_or("n/a (no counter line)".to_string(), |a| format!("{a:.2} over {} frames", r.allocation_frames)),
    );
    let cold = us(r.compute.p50_ns) / us(r.warm_compute.p50_ns).max(1e-3);
    println!(
        "cold frame: compute p50 {:.1} µs in the running sidecar, warm_compute_p50_us {:.1} (same pipeline, bursts of frames back to back in this process during the run) → ×{cold:.2}; sidecar CPU {} (wake: {}, spins hit/missed {}, answered rehearsed {}); load average {load_before} → {load_after}",
        us(r.compute.p50_ns),
        us(r.warm_compute.p50_ns),
        r.sidecar_cpu_fraction.map_or("n/a".to_string(), |c| format!("{:.1} % of a core", 100.0 * c)),
        match (args.sidecar_wake_lead_us, args.sidecar_spin_us) {
            (None, None) => wake.unwrap_or("config default").to_string(),
            (l, sp) => format!(
                "{}, lead {} µs, spin {} µs",
                wake.unwrap_or("config default"),
                l.map_or("default".into(), |v| v.to_string()),
                sp.map_or("default".into(), |v| v.to_string())
            ),
        },
        r.spins.map_or("n/a".to_string(), |(h, m)| format!("{h}/{m}")),
        r.rehearsed_answers.map_or("n/a".to_string(), |n| n.to_string()),
    );
    if let Some(f) = &floor {
        let ratio = us(r.e2e.p50_ns) / f.floor_p50_us.max(1e-3);
        println!(
            "transport floor (iceoryx2/event/{:.0}Hz, same run): p50 {:.1} p99 {:.1} µs → e2e p50 ÷ floor p50 = ×{ratio:.2}",
            args.rate, f.floor_p50_us, f.floor_p99_us
        );
        let met = |ok: bool| if ok { "met" } else { "NOT met" };
        println!(
            "targets: compute p50 ≤ 1.5× warm: {}; e2e p50 ≤ 2× floor: {}; e2e p99 ≤ 1 ms: {}; 0 lost: {}; CPU ≤ 10 % of a core: {}",
            met(cold <= 1.5),
            met(ratio <= 2.0),
            met(r.e2e.p99_ns <= 1_000_000),
            met(r.lost == 0),
            met(r.sidecar_cpu_fraction.is_some_and(|c| c <= 0.10)),
        );
    }
    for (i, s) in r.restarts.iter().enumerate() {
        println!(
            "restart {}: SIGKILL → first flags {:.0} ms, → first answer {:.0} ms ({} frames unanswered meanwhile)",
            i + 1,
            s.kill_to_first_flags_ms,
            s.kill_to_first_answer_ms,
            s.unanswered_frames
        );
    }
    if !r.restarts.is_empty() {
        let a: Vec<f64> = r.restarts.iter().map(|s| s.kill_to_first_answer_ms).collect();
        let worst = a.iter().copied().fold(f64::NAN, f64::max);
        println!(
            "recovery (SIGKILL → first answer of the new process): median {:.0} ms, max {:.0} ms over {} restarts (target ≤ 1000 ms)",
            product::median(&a),
            worst,
            a.len()
        );
    }
    if let Some(path) = &args.json {
        let doc = serde_json::json!({
            "machine": machine(),
            "scenario": "forewarn-run",
            "rate_hz": args.rate,
            "cpu_latency_us": args.cpu_latency_us,
            "sidecar_wake": wake,
            "load_average_before": load_before,
            "load_average_after": load_after,
            "warm_compute_p50_us": us(r.warm_compute.p50_ns),
            "floor_p50_us": floor.as_ref().map(|f| f.floor_p50_us),
            "floor_p99_us": floor.as_ref().map(|f| f.floor_p99_us),
            "result": r
        });
        if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(d)?;
        }
        std::fs::write(path, serde_json::to_string_pretty(&doc)?).with_context(|| format!("writing {}", path.display()))?;
        println!("json: {}", path.display());
    }
    let _ = std::fs::remove_dir_all(&dir);
    if r.lost > 0 || r.duplicates > 0 {
        bail!("{} frames lost and {} answered twice", r.lost, r.duplicates);
    }
    Ok(())
}

/// `forewarn latency --transport zenoh`: pose → flags through the bridge over loopback against
/// the iceoryx2 path, same run ([`forewarn_bridge::latency`]).
#[cfg(feature = "bridge")]
fn zenoh_latency(rate_hz: f64, frames: u64, warmup: u64, json: Option<&std::path::Path>) -> anyhow::Result<()> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .context("finding a free loopback port")?;
    let spec = forewarn_bridge::latency::LatencySpec { frames: frames.saturating_sub(warmup).max(1), warmup, rate_hz, port };
    eprintln!(
        "measuring iceoryx2 direct and through the zenoh bridge (tcp/127.0.0.1:{port}), {frames} frames each at {rate_hz} Hz …"
    );
    let r = forewarn_bridge::latency::measure(&spec).context("forewarn latency --transport zenoh")?;
    println!("path                          frames  lost   p50 µs   p99 µs  p99.9 µs   max µs");
    for (name, p) in [("iceoryx2 direct", r.iceoryx2), ("zenoh bridge (loopback TCP)", r.zenoh)] {
        println!("{name:<28} {:>7} {:>5} {:>8.1} {:>8.1} {:>9.1} {:>8.1}", p.n, p.lost, p.p50_us, p.p99_us, p.p999_us, p.max_us);
    }
    println!(
        "bridge (zenoh) − direct: p50 {:+.1} µs, p99 {:+.1} µs; the bridge's own delay figure (above the fastest frame): p50 {:.1} µs, p99 {:.1} µs",
        r.zenoh.p50_us - r.iceoryx2.p50_us,
        r.zenoh.p99_us - r.iceoryx2.p99_us,
        r.bridge_delay.p50_us,
        r.bridge_delay.p99_us
    );
    if let Some(path) = json {
        std::fs::write(path, serde_json::to_string_pretty(&r)?).with_context(|| format!("writing {}", path.display()))?;
        println!("json: {}", path.display());
    }
    Ok(())
}
