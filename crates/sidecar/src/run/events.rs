//! Why it stopped: one JSON line per level change of a person (`forewarn run --events FILE`).
//!
//! Input → output: every `HazardFlags` the run loop publishes → a [`LevelChange`] record when
//! the person's level differs from the last one published for that person (or the person is
//! new) → one JSON line in a size-rotated file. The keys and their meaning: docs/events.md.
//!
//! # Two sides, one queue
//! The per-frame side ([`LevelChanges::observe`], called by the loop's publish step through
//! [`crate::run::Observer`]) compares the level with a fixed table of people and, on a change,
//! copies one plain record into a preallocated single-producer single-consumer queue
//! ([`heapless::spsc`], wait-free): no allocation, no lock, no system call. A record that does
//! not fit (the writer has fallen [`EVENT_QUEUE`] − 1 records behind) is counted
//! ([`LevelChanges::dropped`]) and the count is written with the next record that fits
//! (`dropped_before`), so a gap is never silent. The writer side ([`EventWriter`]) runs on its
//! own thread: it names the bits (reasons, joints, limbs, robot links), formats the line with
//! `serde_json` into a reused buffer (no allocation per line once it has grown) and appends
//! it to a [`RotatingFile`].
//!
//! # Cost and allocation
//! Per published `HazardFlags`: a scan of at most [`MAX_PEOPLE`] + 1 table entries and, on a
//! level change, one copy of a ≈ 200-byte record and a `SystemTime::now()` (vDSO). The writer
//! formats into a reused buffer (bit names written straight from the masks), so it allocates
//! nothing per line either once warm; it is off the per-frame path in any case.

use std::fs::{File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::time::SystemTime;

use heapless::spsc::{Consumer, Producer, Queue};
use serde::Serialize;

use crate::hazard::STOP_REASONS;
use crate::pipeline::MAX_PEOPLE;
use crate::skeleton::{BONE_NAMES, JOINT_NAMES};
use crate::speed_law::SpeedLaw;
use crate::wire::{HazardFlags, Level, reason};

/// Slots of the record queue (it holds one fewer).
pub const EVENT_QUEUE: usize = 256;

/// The record queue between the loop and the writer thread.
pub type EventQueue = Queue<LevelChange, EVENT_QUEUE>;

/// One level change as the loop published it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LevelChange {
    /// Wall clock when the change was published.
    pub utc: SystemTime,
    /// The level before (`None`: the first flags of this person since the sidecar started or
    /// since the person's entry was reused).
    pub from: Option<Level>,
    /// The flags that carried the new level (`publish_ns` is the sidecar's clock).
    pub flags: HazardFlags,
    /// Records that did not fit the queue since the previous record that did.
    pub dropped_before: u64,
}

/// A person's last published level.
#[derive(Debug, Clone, Copy)]
struct Seen {
    person: u32,
    level: Level,
    last_ns: u64,
}

/// The per-frame side: level-change detection and the queue's producer.
pub struct LevelChanges<'q> {
    tx: Producer<'q, LevelChange>,
    people: heapless::Vec<Seen, { MAX_PEOPLE + 1 }>,
    /// Records that did not fit since the last one that did.
    gap: u64,
    dropped: u64,
    queued: u64,
}

impl<'q> LevelChanges<'q> {
    /// The producer side of `queue` (split with [`Queue::split`]).
    pub fn new(tx: Producer<'q, LevelChange>) -> Self {
        LevelChanges { tx, people: heapless::Vec::new(), gap: 0, dropped: 0, queued: 0 }
    }

    /// Looks at one published `HazardFlags`; queues a record when the person's level changed.
    /// Returns whether it did. No allocation, no lock.
    pub fn observe(&mut self, flags: &HazardFlags) -> bool {
        let to = flags.level();
        let from = self.remember(flags.person, to, flags.publish_ns);
        if from == Some(to) {
            return false;
        }
        let record = LevelChange { utc: SystemTime::now(), from, flags: *flags, dropped_before: self.gap };
        match self.tx.enqueue(record) {
            Ok(()) => {
                self.gap = 0;
                self.queued += 1;
                true
            }
            Err(_) => {
                self.gap += 1;
                self.dropped += 1;
                false
            }
        }
    }

    /// Stores `level` as the person's last and returns the one before. A full table gives the
    /// entry of the person seen longest ago to the new one.
    fn remember(&mut self, person: u32, level: Level, now_ns: u64) -> Option<Level> {
        if let Some(s) = self.people.iter_mut().find(|s| s.person == person) {
            let before = s.level;
            s.level = level;
            s.last_ns = now_ns;
            return Some(before);
        }
        let seen = Seen { person, level, last_ns: now_ns };
        if let Err(seen) = self.people.push(seen)
            && let Some(oldest) = self.people.iter_mut().min_by_key(|s| s.last_ns)
        {
            *oldest = seen;
        }
        None
    }

    /// Records that did not fit the queue, in all (`dropped_before` of the lines counts those
    /// since the line before).
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Records queued, in all.
    pub fn queued(&self) -> u64 {
        self.queued
    }
}

/// What the writer needs to name the bits and the rule.
#[derive(Debug, Clone, PartialEq)]
pub struct EventNames {
    /// The robot's link names, in link order (bit i of `links`).
    pub links: Vec<String>,
    /// `[hazard] speed_law`.
    pub speed_law: SpeedLaw,
}

/// One line of the events file (docs/events.md).
#[derive(Debug, Serialize)]
pub struct EventLine<'a> {
    /// The sidecar's clock (CLOCK_MONOTONIC) when the flags were published, ns.
    pub t_ns: u64,
    /// Wall clock, RFC 3339 UTC, µs.
    pub utc: Utc,
    /// Person (`4294967295`: nobody tracked).
    pub person: u32,
    /// Level before, `null` for a person's first flags.
    pub from: Option<&'static str>,
    /// Level now.
    pub to: &'static str,
    /// Reason names, bit order.
    pub reasons: Bits<'static, &'static str>,
    /// Joints involved.
    pub joints: Bits<'static, &'static str>,
    /// Limbs (bones) involved.
    pub limbs: Bits<'static, &'static str>,
    /// Robot links involved.
    pub links: Bits<'a, String>,
    /// Current minimum separation, m.
    pub separation_m: f32,
    /// Protective separation distance S_p, m (`null`: not evaluated, e.g. no robot state).
    pub protective_distance_m: Option<f32>,
    /// Earliest predicted time to contact, s (`null`: none within the horizon).
    pub time_to_contact_s: Option<f32>,
    /// Which rule set the level ([`rule`]).
    pub rule: &'static str,
    /// Speed scale sent with the level.
    pub speed_scale: f32,
    /// `seq` of the flags message.
    pub seq: u64,
    /// `seq` of the pose frame answered.
    pub pose_seq: u64,
    /// The change came with a heartbeat (no new frame: a watchdog or a re-check).
    pub heartbeat: bool,
    /// Records lost before this one because the writer fell behind.
    pub dropped_before: u64,
}

fn finite(v: f32) -> Option<f32> {
    v.is_finite().then_some(v)
}

/// The names of the bits set in `mask` (bit i names `names[i]`), written as a JSON array
/// straight from the mask (no list is built).
#[derive(Debug, Clone, Copy)]
pub struct Bits<'a, T> {
    /// The bits.
    pub mask: u32,
    /// Their names.
    pub names: &'a [T],
}

impl<T: AsRef<str>> Serialize for Bits<'_, T> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let set = self.names.iter().enumerate().filter(|(i, _)| *i < 32 && self.mask & (1 << i) != 0);
        s.collect_seq(set.map(|(_, n)| n.as_ref()))
    }
}

/// A wall-clock time written as RFC 3339 UTC with µs (no string is built).
#[derive(Debug, Clone, Copy)]
pub struct Utc(pub SystemTime);

impl Serialize for Utc {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(&humantime::format_rfc3339_micros(self.0))
    }
}

/// The rule behind a level, from its reason bits and the configured laws (docs/events.md):
/// `fail_safe` (a stale or invalid input, capacity, a geometry failure, a stream resumed cold,
/// an unknown bit),
/// `predicted_contact`, `ssm_continuous` / `ssm_ramp` (the separation against S_p, by the
/// configured law; `+predicted` when S_h came from the forecast), `anticipate`,
/// `hysteresis_hold`, `degraded_forecast`, or `clear`.
pub fn rule(flags: &HazardFlags, names: &EventNames) -> &'static str {
    let r = flags.reasons;
    let unknown = r & !crate::hazard::KNOWN_REASONS != 0;
    let ssm = reason::SEPARATION_BELOW_PROTECTIVE | reason::MARGIN_SMALL;
    let predicted = r & reason::PREDICTED_SEPARATION != 0;
    match () {
        _ if unknown || r & (STOP_REASONS | reason::RESUMED_COLD) != 0 => "fail_safe",
        _ if r & reason::PREDICTED_CONTACT != 0 => "predicted_contact",
        _ if r & ssm != 0 => match (names.speed_law, predicted) {
            (SpeedLaw::Continuous, false) => "ssm_continuous",
            (SpeedLaw::Continuous, true) => "ssm_continuous+predicted",
            (SpeedLaw::Ramp, false) => "ssm_ramp",
            (SpeedLaw::Ramp, true) => "ssm_ramp+predicted",
        },
        _ if r & reason::ANTICIPATED != 0 => "anticipate",
        _ if r & reason::HYSTERESIS_HOLD != 0 => "hysteresis_hold",
        _ if r & crate::hazard::DEGRADED_REASONS != 0 && flags.level() != Level::Clear => "degraded_forecast",
        _ if flags.level() == Level::Clear => "clear",
        _ => match names.speed_law {
            SpeedLaw::Continuous => "ssm_continuous",
            SpeedLaw::Ramp => "ssm_ramp",
        },
    }
}

impl LevelChange {
    /// The record as its line's fields.
    pub fn line<'a>(&self, names: &'a EventNames) -> EventLine<'a> {
        let f = &self.flags;
        EventLine {
            t_ns: f.publish_ns,
            utc: Utc(self.utc),
            person: f.person,
            from: self.from.map(Level::name),
            to: f.level().name(),
            reasons: Bits { mask: f.reasons, names: &reason::NAMES },
            joints: Bits { mask: f.joints, names: &JOINT_NAMES },
            limbs: Bits { mask: f.limbs, names: &BONE_NAMES },
            links: Bits { mask: f.links, names: &names.links },
            separation_m: f.min_separation_m,
            protective_distance_m: finite(f.protective_distance_m),
            time_to_contact_s: finite(f.time_to_contact_s),
            rule: rule(f, names),
            speed_scale: f.speed_scale,
            seq: f.seq,
            pose_seq: f.pose_seq,
            heartbeat: f.reasons & reason::HEARTBEAT != 0,
            dropped_before: self.dropped_before,
        }
    }
}

/// An append-only file that moves itself aside when it would grow past a size:
/// `FILE` → `FILE.1` → … → `FILE.<keep>` (the oldest is removed), lines never split.
///
/// Written here rather than taken from `file-rotate` (0.8): that crate writes nothing, without
/// an error, when the file cannot be opened, and panics when its directory cannot be created;
/// an events file must fail loudly instead.
#[derive(Debug)]
pub struct RotatingFile {
    path: PathBuf,
    file: File,
    size: u64,
    max_bytes: u64,
    keep: u32,
}

impl RotatingFile {
    /// Opens `path` for appending (created if absent). `max_bytes` ≥ 1, `keep` ≥ 1 older files.
    ///
    /// # Errors
    /// The file cannot be opened, or the limits are zero.
    pub fn open(path: &Path, max_bytes: u64, keep: u32) -> io::Result<RotatingFile> {
        if max_bytes == 0 || keep == 0 {
            return Err(io::Error::new(io::ErrorKind::InvalidInput, "rotation needs max_bytes >= 1 and keep >= 1"));
        }
        let file = OpenOptions::new().create(true).append(true).open(path)?;
        let size = file.metadata()?.len();
        Ok(RotatingFile { path: path.to_path_buf(), file, size, max_bytes, keep })
    }

    fn aside(&self, n: u32) -> PathBuf {
        let mut p = self.path.clone().into_os_string();
        p.push(format!(".{n}"));
        PathBuf::from(p)
    }

    fn rotate(&mut self) -> io::Result<()> {
        self.file.flush()?;
        for n in (1..self.keep).rev() {
            let from = self.aside(n);
            if from.exists() {
                std::fs::rename(&from, self.aside(n + 1))?;
            }
        }
        std::fs::rename(&self.path, self.aside(1))?;
        self.file = OpenOptions::new().create(true).append(true).open(&self.path)?;
        self.size = 0;
        Ok(())
    }

    /// Appends one whole line (`line` ends with `\n`), rotating first if it would not fit.
    ///
    /// # Errors
    /// Writing or rotating failed.
    pub fn write_line(&mut self, line: &[u8]) -> io::Result<()> {
        if self.size > 0 && self.size + line.len() as u64 > self.max_bytes {
            self.rotate()?;
        }
        self.file.write_all(line)?;
        self.size += line.len() as u64;
        Ok(())
    }

    /// Flushes to the OS.
    ///
    /// # Errors
    /// As `File::flush`.
    pub fn flush(&mut self) -> io::Result<()> {
        self.file.flush()
    }
}

/// The writer side: takes records off the queue and appends their lines.
pub struct EventWriter<'q> {
    rx: Consumer<'q, LevelChange>,
    out: RotatingFile,
    names: EventNames,
    written: u64,
    /// The line being written, reused (its capacity grows to the longest line once).
    line: Vec<u8>,
}

impl<'q> EventWriter<'q> {
    /// The consumer side of the queue, the file and the names.
    pub fn new(rx: Consumer<'q, LevelChange>, out: RotatingFile, names: EventNames) -> Self {
        EventWriter { rx, out, names, written: 0, line: Vec::with_capacity(1024) }
    }

    /// Writes every queued record; returns how many.
    ///
    /// # Errors
    /// Writing failed (the record is lost; the caller logs it).
    pub fn write_pending(&mut self) -> io::Result<usize> {
        let mut n = 0;
        while let Some(rec) = self.rx.dequeue() {
            self.line.clear();
            serde_json::to_writer(&mut self.line, &rec.line(&self.names)).map_err(io::Error::other)?;
            self.line.push(b'\n');
            self.out.write_line(&self.line)?;
            n += 1;
        }
        if n > 0 {
            self.out.flush()?;
        }
        self.written += n as u64;
        Ok(n)
    }

    /// Lines written, in all.
    pub fn written(&self) -> u64 {
        self.written
    }

    /// Writes until `stop` is set, then what is left; polls every `period`. Write errors are
    /// logged (once per run of failures) and counted in the returned total of lost records.
    pub fn run(&mut self, stop: &std::sync::atomic::AtomicBool, period: std::time::Duration) -> u64 {
        let mut lost = 0u64;
        let mut failing = false;
        loop {
            let done = stop.load(std::sync::atomic::Ordering::Acquire);
            match self.write_pending() {
                Ok(_) => failing = false,
                Err(e) => {
                    lost += 1;
                    if !failing {
                        tracing::error!(error = %e, "events file: a level change could not be written");
                    }
                    failing = true;
                }
            }
            if done {
                return lost;
            }
            std::thread::sleep(period);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names() -> EventNames {
        EventNames { links: vec!["base".into(), "upper_arm".into(), "forearm".into()], speed_law: SpeedLaw::Continuous }
    }

    fn flags(person: u32, level: Level, reasons: u32) -> HazardFlags {
        HazardFlags { person, level: level as u32, reasons, ..Default::default() }
    }

    #[test]
    fn a_line_per_level_change_and_none_for_the_same_level() {
        let mut q = EventQueue::new();
        let (tx, mut rx) = q.split();
        let mut ch = LevelChanges::new(tx);
        assert!(ch.observe(&flags(1, Level::Clear, 0)), "a new person is a change from nothing");
        assert!(!ch.observe(&flags(1, Level::Clear, 0)));
        assert!(ch.observe(&flags(2, Level::Stop, reason::POSE_STALE)), "another person");
        let mut stop = flags(1, Level::Stop, reason::SEPARATION_BELOW_PROTECTIVE);
        stop.links = 0b110;
        stop.joints = 1 << 6;
        stop.limbs = 1 << 5;
        stop.min_separation_m = 0.4;
        stop.protective_distance_m = 0.9;
        assert!(ch.observe(&stop));
        assert!(!ch.observe(&stop));
        let n = names();
        let recs: Vec<LevelChange> = std::iter::from_fn(|| rx.dequeue()).collect();
        assert_eq!(recs.len(), 3);
        assert_eq!((recs[0].from, recs[2].from), (None, Some(Level::Clear)));
        let line = serde_json::to_value(recs[2].line(&n)).expect("json");
        assert_eq!(line["from"], "CLEAR");
        assert_eq!(line["to"], "STOP");
        assert_eq!(line["reasons"], serde_json::json!(["separation_below_protective"]));
        assert_eq!(line["links"], serde_json::json!(["upper_arm", "forearm"]));
        assert_eq!(line["joints"], serde_json::json!(["l_hand"]));
        assert_eq!(line["limbs"], serde_json::json!(["l_elbow-l_hand"]));
        assert_eq!(line["rule"], "ssm_continuous");
        assert_eq!(line["time_to_contact_s"], serde_json::Value::Null, "no contact within the horizon");
        assert!((line["protective_distance_m"].as_f64().unwrap() - 0.9).abs() < 1e-6);
        assert!(line["utc"].as_str().unwrap().ends_with('Z'));
        let stale = serde_json::to_value(recs[1].line(&n)).expect("json");
        assert_eq!((stale["rule"].as_str(), stale["from"].is_null()), (Some("fail_safe"), true));
    }

    #[test]
    fn a_stream_resumed_cold_is_a_fail_safe_stop_not_a_degraded_forecast() {
        let n = names();
        let cold = flags(3, Level::Stop, reason::RESUMED_COLD | reason::WARMING_UP | reason::MARGIN_SMALL);
        assert_eq!(rule(&cold, &n), "fail_safe");
        let warming = flags(3, Level::Slow, reason::WARMING_UP);
        assert_eq!(rule(&warming, &n), "degraded_forecast");
    }

    #[test]
    fn records_that_do_not_fit_are_counted_and_reported_with_the_next() {
        let mut q = EventQueue::new();
        let (tx, mut rx) = q.split();
        let mut ch = LevelChanges::new(tx);
        let mut queued = 0;
        for k in 0..(EVENT_QUEUE as u32 + 10) {
            let level = if k % 2 == 0 { Level::Stop } else { Level::Clear };
            queued += u64::from(ch.observe(&flags(7, level, 0)));
        }
        assert_eq!(queued, ch.queued());
        assert_eq!(ch.dropped(), u64::from(EVENT_QUEUE as u32 + 10) - queued);
        assert!(ch.dropped() > 0);
        while rx.dequeue().is_some() {}
        assert!(ch.observe(&flags(7, Level::Slow, 0)));
        let rec = rx.dequeue().expect("the next record");
        assert_eq!(rec.dropped_before, ch.dropped(), "the gap is written with the next line");
    }

    #[test]
    fn the_people_table_reuses_the_entry_seen_longest_ago() {
        let mut q = EventQueue::new();
        let (tx, _rx) = q.split();
        let mut ch = LevelChanges::new(tx);
        for p in 0..=(MAX_PEOPLE as u32) {
            let mut f = flags(p, Level::Clear, 0);
            f.publish_ns = 10 + u64::from(p);
            ch.observe(&f);
        }
        let mut f = flags(1000, Level::Clear, 0);
        f.publish_ns = 1000;
        assert!(ch.observe(&f), "a new person when the table is full");
        let mut again = flags(1, Level::Clear, 0);
        again.publish_ns = 1001;
        assert!(!ch.observe(&again), "person 1 kept its entry");
        let mut first = flags(0, Level::Clear, 0);
        first.publish_ns = 1002;
        assert!(ch.observe(&first), "person 0, seen longest ago, lost its entry: new again");
    }

    #[test]
    fn the_file_rotates_at_its_size_and_keeps_whole_lines() {
        let dir = std::env::temp_dir().join(format!("forewarn-events-rotate-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("ev.jsonl");
        let mut f = RotatingFile::open(&path, 25, 2).expect("open");
        for k in 0..7 {
            f.write_line(format!("line {k} 0123456789\n").as_bytes()).expect("write");
        }
        f.flush().expect("flush");
        let read = |p: PathBuf| std::fs::read_to_string(p).expect("read");
        assert_eq!(read(path.clone()), "line 6 0123456789\n");
        assert_eq!(read(dir.join("ev.jsonl.1")), "line 5 0123456789\n");
        assert_eq!(read(dir.join("ev.jsonl.2")), "line 4 0123456789\n");
        assert!(!dir.join("ev.jsonl.3").exists(), "only `keep` older files");
        assert!(RotatingFile::open(&dir.join("no/such/dir/ev.jsonl"), 100, 1).is_err(), "an unwritable path is an error");
        assert!(RotatingFile::open(&path, 0, 1).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
