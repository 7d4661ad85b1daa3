//! Counters for scraping: `forewarn run --metrics ADDR` serves them in the Prometheus text
//! format (version 0.0.4) at `http://ADDR/metrics`.
//!
//! Input → output: every `HazardFlags` the run loop publishes and the loop's counters on each
//! tick → [`Metrics`], plain atomics → the text a scraper reads ([`Metrics::render`]), served
//! by [`serve`] on a thread of its own (a `std::net::TcpListener`, one request per connection,
//! `GET /metrics` only). The metric names and what they count: docs/events.md.
//!
//! # Cost and allocation
//! The loop's side ([`Metrics::record`], [`Metrics::tick`]) stores into atomics (`Relaxed`): no
//! allocation, no lock, no system call; the histograms are fixed buckets. The server thread
//! allocates the response text per scrape, off the per-frame path. A scrape reads values of
//! different moments (a person's level and separation may come from two frames): it is a view,
//! not a record (the events file is the record).

use std::fmt::Write as _;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering::Relaxed};
use std::time::Duration;

use crate::pipeline::{MAX_PEOPLE, PipelineCounters};
use crate::run::RunCounters;
use crate::wire::{HazardFlags, reason};

/// Upper bounds of the latency histograms' buckets, seconds (`+Inf` follows).
pub const LATENCY_BUCKETS_S: [f64; 12] = [50e-6, 100e-6, 200e-6, 500e-6, 1e-3, 2e-3, 5e-3, 10e-3, 20e-3, 50e-3, 100e-3, 1.0];

/// A histogram of durations with fixed buckets ([`LATENCY_BUCKETS_S`]).
#[derive(Debug, Default)]
pub struct Histogram {
    buckets: [AtomicU64; LATENCY_BUCKETS_S.len()],
    count: AtomicU64,
    sum_ns: AtomicU64,
}

impl Histogram {
    /// Adds one duration.
    pub fn observe_ns(&self, ns: u64) {
        let s = ns as f64 * 1e-9;
        if let Some(i) = LATENCY_BUCKETS_S.iter().position(|b| s <= *b) {
            self.buckets[i].fetch_add(1, Relaxed);
        }
        self.count.fetch_add(1, Relaxed);
        self.sum_ns.fetch_add(ns, Relaxed);
    }

    /// Observations so far.
    pub fn count(&self) -> u64 {
        self.count.load(Relaxed)
    }

    fn render(&self, out: &mut String, name: &str, help: &str) {
        let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} histogram");
        let mut cumulative = 0;
        for (b, n) in LATENCY_BUCKETS_S.iter().zip(&self.buckets) {
            cumulative += n.load(Relaxed);
            let _ = writeln!(out, "{name}_bucket{{le=\"{b}\"}} {cumulative}");
        }
        let count = self.count.load(Relaxed);
        let _ = writeln!(out, "{name}_bucket{{le=\"+Inf\"}} {count}");
        let _ = writeln!(out, "{name}_sum {}", self.sum_ns.load(Relaxed) as f64 * 1e-9);
        let _ = writeln!(out, "{name}_count {count}");
    }
}

/// One person's latest flags, as gauges.
#[derive(Debug, Default)]
struct PersonGauges {
    /// Person id + 1 (0: the entry is free).
    id: AtomicU64,
    level: AtomicU32,
    separation_bits: AtomicU32,
    protective_bits: AtomicU32,
    speed_scale_bits: AtomicU32,
    reasons: AtomicU32,
    last_ns: AtomicU64,
}

/// The run loop's counters (copied on each tick).
#[derive(Debug, Default)]
struct Counters {
    pose_frames: AtomicU64,
    robot_states: AtomicU64,
    heartbeats: AtomicU64,
    send_errors: AtomicU64,
    receive_errors: AtomicU64,
    robot_stale_frames: AtomicU64,
    spin_hits: AtomicU64,
    spin_misses: AtomicU64,
    overruns: AtomicU64,
    capacity_refusals: AtomicU64,
    people: AtomicU64,
    events_queued: AtomicU64,
    events_dropped: AtomicU64,
}

/// Everything a scrape shows. Shared between the loop (writes) and the server (reads).
#[derive(Debug)]
pub struct Metrics {
    /// Flags published per level (answers and heartbeats), index = level.
    flags: [AtomicU64; 3],
    /// Reasons seen on published flags, per bit.
    reasons: [AtomicU64; reason::NAMES.len()],
    /// Pose stamp → flags published, answers only.
    latency: Histogram,
    /// The sidecar's compute per answer (`HazardFlags::compute_ns`).
    compute: Histogram,
    people: [PersonGauges; MAX_PEOPLE + 1],
    counters: Counters,
}

impl Default for Metrics {
    fn default() -> Self {
        Metrics {
            flags: Default::default(),
            reasons: Default::default(),
            latency: Histogram::default(),
            compute: Histogram::default(),
            people: std::array::from_fn(|_| PersonGauges::default()),
            counters: Counters::default(),
        }
    }
}

impl Metrics {
    /// All zero.
    pub fn new() -> Metrics {
        Metrics::default()
    }

    /// One published `HazardFlags` (the loop's publish step). No allocation, no lock.
    pub fn record(&self, f: &HazardFlags) {
        let level = (f.level as usize).min(2);
        self.flags[level].fetch_add(1, Relaxed);
        for (i, n) in self.reasons.iter().enumerate() {
            if f.reasons & (1 << i) != 0 {
                n.fetch_add(1, Relaxed);
            }
        }
        if f.reasons & reason::HEARTBEAT == 0 {
            self.latency.observe_ns(f.publish_ns.saturating_sub(f.pose_stamp_ns));
            self.compute.observe_ns(f.compute_ns);
        }
        let p = self.entry(f.person, f.publish_ns);
        p.level.store(f.level, Relaxed);
        p.separation_bits.store(f.min_separation_m.to_bits(), Relaxed);
        p.protective_bits.store(f.protective_distance_m.to_bits(), Relaxed);
        p.speed_scale_bits.store(f.speed_scale.to_bits(), Relaxed);
        p.reasons.store(f.reasons, Relaxed);
        p.last_ns.store(f.publish_ns, Relaxed);
    }

    /// The person's entry: theirs, a free one, or the one updated longest ago.
    fn entry(&self, person: u32, now_ns: u64) -> &PersonGauges {
        let id = u64::from(person) + 1;
        if let Some(p) = self.people.iter().find(|p| p.id.load(Relaxed) == id) {
            return p;
        }
        let free = self.people.iter().find(|p| p.id.load(Relaxed) == 0);
        let p = free.unwrap_or_else(|| {
            let oldest = self.people.iter().min_by_key(|p| p.last_ns.load(Relaxed));
            oldest.unwrap_or(&self.people[0])
        });
        p.id.store(id, Relaxed);
        p.last_ns.store(now_ns, Relaxed);
        p
    }

    /// The loop's tick: its counters, the pipeline's and the events queue's.
    pub fn tick(&self, c: &RunCounters, pipeline: Option<(&PipelineCounters, usize)>, events: (u64, u64)) {
        let m = &self.counters;
        let set = |a: &AtomicU64, v: u64| a.store(v, Relaxed);
        set(&m.pose_frames, c.pose_frames);
        set(&m.robot_states, c.robot_states);
        set(&m.heartbeats, c.heartbeats);
        set(&m.send_errors, c.send_errors);
        set(&m.receive_errors, c.receive_errors);
        set(&m.robot_stale_frames, c.robot_stale_frames);
        set(&m.spin_hits, c.spin_hits);
        set(&m.spin_misses, c.spin_misses);
        if let Some((pc, people)) = pipeline {
            set(&m.overruns, pc.overruns);
            set(&m.capacity_refusals, pc.capacity_refusals);
            set(&m.people, people as u64);
        }
        set(&m.events_queued, events.0);
        set(&m.events_dropped, events.1);
    }

    /// The Prometheus text exposition of everything.
    pub fn render(&self) -> String {
        let mut out = String::with_capacity(8192);
        self.render_counters(&mut out);
        let _ = writeln!(out, "# HELP forewarn_flags_total HazardFlags published (answers and heartbeats), by level.");
        let _ = writeln!(out, "# TYPE forewarn_flags_total counter");
        for (name, n) in ["CLEAR", "SLOW", "STOP"].iter().zip(&self.flags) {
            let _ = writeln!(out, "forewarn_flags_total{{level=\"{name}\"}} {}", n.load(Relaxed));
        }
        let _ = writeln!(out, "# HELP forewarn_reasons_total HazardFlags published with each reason bit.");
        let _ = writeln!(out, "# TYPE forewarn_reasons_total counter");
        for (name, n) in reason::NAMES.iter().zip(&self.reasons) {
            let _ = writeln!(out, "forewarn_reasons_total{{reason=\"{name}\"}} {}", n.load(Relaxed));
        }
        self.latency.render(&mut out, "forewarn_latency_seconds", "Pose frame stamp to its HazardFlags published.");
        self.compute.render(&mut out, "forewarn_compute_seconds", "The sidecar's compute per answered frame.");
        self.render_people(&mut out);
        out
    }

    fn render_counters(&self, out: &mut String) {
        let m = &self.counters;
        let rows: [(&str, &str, &str, &AtomicU64); 13] = [
            ("forewarn_pose_frames_total", "counter", "Pose frames received.", &m.pose_frames),
            ("forewarn_robot_states_total", "counter", "Robot states received.", &m.robot_states),
            ("forewarn_heartbeats_total", "counter", "Heartbeats published.", &m.heartbeats),
            ("forewarn_send_errors_total", "counter", "Failed sends.", &m.send_errors),
            ("forewarn_receive_errors_total", "counter", "Failed receives.", &m.receive_errors),
            ("forewarn_robot_stale_frames_total", "counter", "Frames answered without fresh robot state.", &m.robot_stale_frames),
            ("forewarn_spin_hits_total", "counter", "Spins before a due frame that found it.", &m.spin_hits),
            ("forewarn_spin_misses_total", "counter", "Spins that ended without a frame.", &m.spin_misses),
            ("forewarn_overruns_total", "counter", "Frames over the compute budget.", &m.overruns),
            ("forewarn_capacity_refusals_total", "counter", "Frames refused for lack of a person slot.", &m.capacity_refusals),
            ("forewarn_people", "gauge", "People tracked.", &m.people),
            ("forewarn_events_queued_total", "counter", "Level changes queued for the events file.", &m.events_queued),
            ("forewarn_events_dropped_total", "counter", "Level changes that did not fit the events queue.", &m.events_dropped),
        ];
        for (name, kind, help, v) in rows {
            let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} {kind}\n{name} {}", v.load(Relaxed));
        }
    }

    fn render_people(&self, out: &mut String) {
        type Gauge = (&'static str, &'static str, fn(&PersonGauges) -> f64);
        let gauges: [Gauge; 4] = [
            ("forewarn_person_level", "The person's level (0 CLEAR, 1 SLOW, 2 STOP).", |p| f64::from(p.level.load(Relaxed))),
            ("forewarn_person_separation_meters", "Current minimum separation.", |p| {
                f64::from(f32::from_bits(p.separation_bits.load(Relaxed)))
            }),
            ("forewarn_person_protective_distance_meters", "Protective separation distance S_p.", |p| {
                f64::from(f32::from_bits(p.protective_bits.load(Relaxed)))
            }),
            ("forewarn_person_speed_scale", "Speed scale sent.", |p| f64::from(f32::from_bits(p.speed_scale_bits.load(Relaxed)))),
        ];
        for (name, help, value) in gauges {
            let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} gauge");
            for p in self.people.iter().filter(|p| p.id.load(Relaxed) != 0) {
                let person = p.id.load(Relaxed) - 1;
                let _ = writeln!(out, "{name}{{person=\"{person}\"}} {}", prom_float(value(p)));
            }
        }
    }
}

/// A float as Prometheus writes it (`+Inf`, `-Inf`, `NaN`).
fn prom_float(v: f64) -> String {
    if v.is_nan() {
        "NaN".into()
    } else if v.is_infinite() {
        if v > 0.0 { "+Inf".into() } else { "-Inf".into() }
    } else {
        v.to_string()
    }
}

/// `ADDR` of `--metrics`: `PORT` (loopback, 127.0.0.1) or `HOST:PORT`.
///
/// # Errors
/// A message naming the value when it is neither.
pub fn parse_addr(s: &str) -> Result<SocketAddr, String> {
    if let Ok(port) = s.parse::<u16>() {
        return Ok(SocketAddr::from(([127, 0, 0, 1], port)));
    }
    s.parse::<SocketAddr>().map_err(|e| format!("`{s}`: expected PORT (loopback) or HOST:PORT such as 127.0.0.1:9464 ({e})"))
}

/// Serves `metrics` on `listener` until `stop` is set: one request per connection, `GET
/// /metrics` (and `GET /`) answered with the text format, anything else 404 or 405. Polls
/// for connections every 50 ms; a client gets 2 s to send its request.
pub fn serve(listener: &TcpListener, metrics: &Metrics, stop: &AtomicBool) {
    if listener.set_nonblocking(true).is_err() {
        tracing::error!("metrics: cannot make the listener non-blocking; not serving");
        return;
    }
    while !stop.load(Relaxed) {
        match listener.accept() {
            Ok((stream, _)) => {
                if let Err(e) = answer(stream, metrics) {
                    tracing::debug!(error = %e, "metrics: a request failed");
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => std::thread::sleep(Duration::from_millis(50)),
            Err(e) => {
                tracing::warn!(error = %e, "metrics: accept failed");
                std::thread::sleep(Duration::from_millis(50));
            }
        }
    }
}

fn answer(mut stream: TcpStream, metrics: &Metrics) -> std::io::Result<()> {
    stream.set_nonblocking(false)?;
    stream.set_read_timeout(Some(Duration::from_secs(2)))?;
    let mut buf = [0u8; 2048];
    let mut n = 0;
    // the request line and headers, up to the blank line (or a full buffer)
    while n < buf.len() && !buf[..n].windows(4).any(|w| w == b"\r\n\r\n") {
        let k = stream.read(&mut buf[n..])?;
        if k == 0 {
            break;
        }
        n += k;
    }
    let head = String::from_utf8_lossy(&buf[..n]);
    let mut parts = head.split_whitespace();
    let (method, path) = (parts.next().unwrap_or(""), parts.next().unwrap_or(""));
    let (status, body) = match (method, path) {
        ("GET", "/metrics" | "/") => ("200 OK", metrics.render()),
        ("GET", _) => ("404 Not Found", "not found: the metrics are at /metrics\n".to_string()),
        _ => ("405 Method Not Allowed", "only GET\n".to_string()),
    };
    let header = format!(
        "HTTP/1.1 {status}\r\nContent-Type: text/plain; version=0.0.4; charset=utf-8\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    stream.write_all(header.as_bytes())?;
    stream.write_all(body.as_bytes())?;
    stream.flush()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::Level;

    #[test]
    fn the_text_format_has_the_counters_the_people_and_the_histograms() {
        let m = Metrics::new();
        let mut f = HazardFlags {
            person: 3,
            level: Level::Stop as u32,
            reasons: reason::SEPARATION_BELOW_PROTECTIVE,
            ..Default::default()
        };
        f.pose_stamp_ns = 1_000_000;
        f.publish_ns = 1_300_000; // 300 µs
        f.compute_ns = 80_000;
        f.min_separation_m = 0.5;
        f.protective_distance_m = f32::INFINITY;
        m.record(&f);
        let hb = HazardFlags {
            person: 4,
            level: Level::Stop as u32,
            reasons: reason::HEARTBEAT,
            publish_ns: 2_000_000,
            ..Default::default()
        };
        m.record(&hb);
        m.tick(&RunCounters { pose_frames: 1, heartbeats: 1, ..Default::default() }, None, (2, 1));
        let text = m.render();
        for line in [
            "forewarn_pose_frames_total 1",
            "forewarn_flags_total{level=\"STOP\"} 2",
            "forewarn_reasons_total{reason=\"separation_below_protective\"} 1",
            "forewarn_latency_seconds_bucket{le=\"0.0002\"} 0",
            "forewarn_latency_seconds_bucket{le=\"0.0005\"} 1",
            "forewarn_latency_seconds_count 1",
            "forewarn_person_level{person=\"3\"} 2",
            "forewarn_person_protective_distance_meters{person=\"3\"} +Inf",
            "forewarn_events_dropped_total 1",
        ] {
            assert!(text.lines().any(|l| l == line), "missing `{line}` in\n{text}");
        }
        // every sample line belongs to a family declared with # TYPE before it
        let mut declared = std::collections::HashSet::new();
        for l in text.lines() {
            if let Some(rest) = l.strip_prefix("# TYPE ") {
                declared.insert(rest.split(' ').next().unwrap().to_string());
            } else if !l.starts_with('#') {
                let name = l.split(['{', ' ']).next().unwrap();
                let family = ["_bucket", "_sum", "_count"].iter().fold(name, |n, s| n.strip_suffix(s).unwrap_or(n));
                assert!(declared.contains(name) || declared.contains(family), "undeclared {name}");
            }
        }
    }

    #[test]
    fn an_address_is_a_port_on_loopback_or_host_and_port() {
        assert_eq!(parse_addr("9464").unwrap(), "127.0.0.1:9464".parse().unwrap());
        assert_eq!(parse_addr("0.0.0.0:9000").unwrap(), "0.0.0.0:9000".parse().unwrap());
        assert!(parse_addr("localhost").unwrap_err().contains("localhost"));
    }

    #[test]
    fn the_server_answers_a_scrape_and_stops() {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
        let addr = listener.local_addr().expect("addr");
        let m = Metrics::new();
        m.record(&HazardFlags { person: 1, level: 0, ..Default::default() });
        let stop = AtomicBool::new(false);
        std::thread::scope(|s| {
            s.spawn(|| serve(&listener, &m, &stop));
            let get = |path: &str| {
                let mut c = TcpStream::connect(addr).expect("connect");
                write!(c, "GET {path} HTTP/1.1\r\nHost: x\r\n\r\n").expect("send");
                let mut r = String::new();
                c.read_to_string(&mut r).expect("read");
                r
            };
            let r = get("/metrics");
            assert!(r.starts_with("HTTP/1.1 200 OK"), "{r}");
            assert!(r.contains("forewarn_flags_total{level=\"CLEAR\"} 1"), "{r}");
            assert!(get("/nope").starts_with("HTTP/1.1 404"));
            stop.store(true, Relaxed);
        });
    }
}
