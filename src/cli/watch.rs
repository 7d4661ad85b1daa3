//! `forewarn watch`: a live terminal view of a running sidecar's hazard flags.
//!
//! Input → output: the sidecar's `hazard` service (one more subscriber; the service overwrites
//! the oldest flags for a reader that falls behind, so a stalled view never stalls the sidecar)
//! → per person: level, reasons, separation against S_p as a bar, speed scale, answers per
//! second, latency p50/p99 (pose stamp → flags published, both on this host's monotonic clock,
//! over the last [`LATENCY_WINDOW`] answers) and the last STOP with its reasons. Redrawn every
//! `--refresh-ms`; `q`, Esc or Ctrl-C ends it. Without a terminal (or with `--plain`) it
//! prints the same table as plain text once per refresh.
//!
//! The view reads the same service as the robot: no flags for longer than a heartbeat period or
//! two shows as `NO FLAGS`, which a robot must treat as STOP.

use std::collections::{BTreeMap, VecDeque};
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use forewarn::clock::monotonic_ns;
use forewarn::config::Overrides;
use forewarn::ipc::Ipc;
use forewarn::pipeline::NO_PERSON;
use forewarn::wire::{HazardFlags, Level, reason};

/// Answers kept per person for the latency percentiles.
pub const LATENCY_WINDOW: usize = 600;
/// Width of the separation bar, characters.
const BAR: usize = 30;

/// Arguments.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// The sidecar's TOML configuration (its service names and queue sizes); without it, the
    /// defaults. `builtin:config` is the built-in one.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// As `forewarn run --service-prefix`.
    #[arg(long, value_name = "PREFIX")]
    pub service_prefix: Option<String>,
    /// As `forewarn run --hazard-service`.
    #[arg(long, value_name = "NAME")]
    pub hazard_service: Option<String>,
    /// Redraw period, ms.
    #[arg(long, value_name = "MS", default_value_t = 200, value_parser = clap::value_parser!(u64).range(20..=10_000))]
    pub refresh_ms: u64,
    /// End after this many seconds (default: until `q`, Esc or Ctrl-C).
    #[arg(long, value_name = "S")]
    pub duration_s: Option<f64>,
    /// Plain text, one table per refresh, no terminal control (the default without a terminal).
    #[arg(long)]
    pub plain: bool,
}

/// What the view knows about one person.
#[derive(Debug, Clone)]
struct Person {
    last: HazardFlags,
    /// Publish times of recent answers (frames, not heartbeats), for answers per second.
    answers: VecDeque<u64>,
    /// Pose stamp → publish of recent answers, ns.
    latency: VecDeque<u64>,
    /// The last STOP: when (publish ns) and its reasons.
    last_stop: Option<(u64, u32)>,
}

/// Everything shown.
#[derive(Debug, Default)]
struct View {
    service: String,
    people: BTreeMap<u32, Person>,
    last_flags_ns: u64,
    last_seq: u64,
    received: u64,
}

impl View {
    fn add(&mut self, f: &HazardFlags) {
        self.last_flags_ns = f.publish_ns;
        self.last_seq = f.seq;
        self.received += 1;
        if f.person != NO_PERSON {
            // somebody is tracked: the nobody row is over
            self.people.remove(&NO_PERSON);
        }
        let p = self.people.entry(f.person).or_insert_with(|| Person {
            last: *f,
            answers: VecDeque::new(),
            latency: VecDeque::with_capacity(LATENCY_WINDOW),
            last_stop: None,
        });
        p.last = *f;
        if f.reasons & reason::HEARTBEAT == 0 {
            p.answers.push_back(f.publish_ns);
            if p.latency.len() == LATENCY_WINDOW {
                p.latency.pop_front();
            }
            p.latency.push_back(f.publish_ns.saturating_sub(f.pose_stamp_ns));
        }
        if f.level() == Level::Stop {
            p.last_stop = Some((f.publish_ns, f.reasons));
        }
    }

    /// Drops answer times older than a second (answers per second) and people silent for
    /// `forget_ns`.
    fn expire(&mut self, now_ns: u64, forget_ns: u64) {
        for p in self.people.values_mut() {
            while p.answers.front().is_some_and(|t| now_ns.saturating_sub(*t) > 1_000_000_000) {
                p.answers.pop_front();
            }
        }
        self.people.retain(|_, p| now_ns.saturating_sub(p.last.publish_ns) <= forget_ns);
    }
}

fn reason_names(bits: u32) -> String {
    let names: Vec<&str> =
        reason::NAMES.iter().enumerate().filter(|(i, _)| bits & (1 << i) != 0 && *i != 16).map(|(_, n)| *n).collect();
    if names.is_empty() { "-".into() } else { names.join(",") }
}

fn percentile(sorted: &[u64], q: f64) -> Option<u64> {
    if sorted.is_empty() {
        return None;
    }
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted.get(i).copied()
}

/// `[####|.....]`: the separation filled, S_p marked with `|`, the bar spanning 0 … 2·S_p (or
/// the separation, if larger).
fn bar(sep: f32, sp: f32) -> String {
    if !sp.is_finite() || sp <= 0.0 || !sep.is_finite() {
        return format!("[{:^BAR$}]", "S_p n/a");
    }
    let span = (2.0 * sp).max(sep).max(1e-3);
    let cell = |v: f32| ((v / span * BAR as f32).round() as usize).min(BAR);
    let (fill, mark) = (cell(sep.max(0.0)), cell(sp).min(BAR - 1));
    let s: String = (0..BAR)
        .map(|i| {
            if i == mark {
                '|'
            } else if i < fill {
                '#'
            } else {
                '.'
            }
        })
        .collect();
    format!("[{s}]")
}

fn ms(ns: Option<u64>) -> String {
    ns.map_or("-".into(), |v| format!("{:.2}", v as f64 * 1e-6))
}

/// The table, one string per line.
fn render(v: &View, now_ns: u64, stale_ns: u64) -> Vec<String> {
    let mut out = Vec::new();
    let utc = humantime::format_rfc3339_seconds(std::time::SystemTime::now());
    out.push(format!("forewarn watch  {}  service {}  flags received {}  last seq {}", utc, v.service, v.received, v.last_seq));
    let silent = now_ns.saturating_sub(v.last_flags_ns);
    if v.received == 0 || silent > stale_ns {
        out.push(format!(
            "NO FLAGS for {} — a robot must treat this as STOP (is `forewarn run` running on these services?)",
            if v.received == 0 { "ever".to_string() } else { format!("{:.1} s", silent as f64 * 1e-9) }
        ));
    }
    out.push(format!(
        "{:<8} {:<5} {:>5} {:>6} {:>6} {:<width$} {:>6} {:>7} {:>7}  REASONS",
        "PERSON",
        "LEVEL",
        "SPEED",
        "SEP m",
        "S_p m",
        "SEPARATION vs S_p",
        "FPS",
        "p50 ms",
        "p99 ms",
        width = BAR + 2
    ));
    for (id, p) in &v.people {
        let f = &p.last;
        let mut lat: Vec<u64> = p.latency.iter().copied().collect();
        lat.sort_unstable();
        let who = if *id == NO_PERSON { "nobody".to_string() } else { id.to_string() };
        let sp = if f.protective_distance_m.is_finite() { format!("{:.2}", f.protective_distance_m) } else { "inf".into() };
        out.push(format!(
            "{:<8} {:<5} {:>5.2} {:>6.2} {:>6} {} {:>6.1} {:>7} {:>7}  {}",
            who,
            f.level().name(),
            f.speed_scale,
            f.min_separation_m,
            sp,
            bar(f.min_separation_m, f.protective_distance_m),
            p.answers.len() as f64,
            ms(percentile(&lat, 0.5)),
            ms(percentile(&lat, 0.99)),
            reason_names(f.reasons)
        ));
        if let Some((t, r)) = p.last_stop {
            out.push(format!("{:<8} last STOP {:.1} s ago: {}", "", now_ns.saturating_sub(t) as f64 * 1e-9, reason_names(r)));
        }
    }
    out.push(String::new());
    out.push("q / Esc / Ctrl-C: quit".into());
    out
}

/// Restores the terminal however the view ends.
struct Screen;

impl Screen {
    fn enter() -> anyhow::Result<Screen> {
        crossterm::terminal::enable_raw_mode().context("terminal raw mode")?;
        crossterm::execute!(std::io::stdout(), crossterm::terminal::EnterAlternateScreen, crossterm::cursor::Hide)?;
        Ok(Screen)
    }

    fn draw(&self, lines: &[String]) -> anyhow::Result<()> {
        use crossterm::{cursor, queue, terminal};
        let mut o = std::io::stdout().lock();
        queue!(o, cursor::MoveTo(0, 0), terminal::Clear(terminal::ClearType::All))?;
        for l in lines {
            write!(o, "{l}\r\n")?;
        }
        o.flush()?;
        Ok(())
    }

    /// Waits up to `d` for a key; true for a quit key.
    fn quit_key(&self, d: Duration) -> anyhow::Result<bool> {
        use crossterm::event::{self, Event, KeyCode, KeyModifiers};
        if event::poll(d)?
            && let Event::Key(k) = event::read()?
        {
            return Ok(matches!(k.code, KeyCode::Char('q') | KeyCode::Esc)
                || (k.code == KeyCode::Char('c') && k.modifiers.contains(KeyModifiers::CONTROL)));
        }
        Ok(false)
    }
}

impl Drop for Screen {
    fn drop(&mut self) {
        let _ = crossterm::execute!(std::io::stdout(), crossterm::cursor::Show, crossterm::terminal::LeaveAlternateScreen);
        let _ = crossterm::terminal::disable_raw_mode();
    }
}

/// Entry point.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut raw = super::raw_config(args.config.as_deref())?;
    raw.apply(&Overrides {
        service_prefix: args.service_prefix.clone(),
        hazard_service: args.hazard_service.clone(),
        ..Default::default()
    });
    let settings = raw.validate()?;
    let ipc = Ipc::open(&format!("forewarn-watch-{}", std::process::id()), &settings.services.names, &settings.capacities)?;
    let rx = ipc.hazard_receiver()?;
    let mut view = View { service: settings.services.names.hazard.clone(), ..View::default() };
    let stale_ns = 2 * u64::try_from(settings.watchdog.heartbeat_period.as_nanos()).unwrap_or(u64::MAX);
    let forget_ns = u64::try_from(settings.watchdog.person_forget.as_nanos()).unwrap_or(u64::MAX);
    let refresh = Duration::from_millis(args.refresh_ms);
    let end = args.duration_s.map(|s| Instant::now() + Duration::from_secs_f64(s.clamp(0.0, 1e7)));
    let screen = if args.plain || !std::io::stdout().is_terminal() { None } else { Some(Screen::enter()?) };
    loop {
        while let Some(f) = rx.receive().context("reading hazard flags")? {
            view.add(&f);
        }
        let now = monotonic_ns();
        view.expire(now, forget_ns);
        let lines = render(&view, now, stale_ns);
        let quit = match &screen {
            Some(s) => {
                s.draw(&lines)?;
                s.quit_key(refresh)?
            }
            None => {
                println!("{}\n", lines.join("\n"));
                std::thread::sleep(refresh);
                ipc.termination_requested(Duration::ZERO)
            }
        };
        if quit || end.is_some_and(|e| Instant::now() >= e) {
            return Ok(());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn answer(person: u32, level: Level, reasons: u32, t_ms: u64) -> HazardFlags {
        HazardFlags {
            person,
            level: level as u32,
            reasons,
            publish_ns: t_ms * 1_000_000,
            pose_stamp_ns: t_ms * 1_000_000 - 400_000,
            min_separation_m: 0.3,
            protective_distance_m: 0.6,
            ..Default::default()
        }
    }

    #[test]
    fn the_table_shows_level_reasons_bar_rate_latency_and_the_last_stop() {
        let mut v = View { service: "t/hazard".into(), ..View::default() };
        v.add(&answer(NO_PERSON, Level::Stop, reason::POSE_STALE | reason::HEARTBEAT, 1));
        for k in 0..30 {
            v.add(&answer(1, Level::Clear, 0, 100 + k * 16));
        }
        v.add(&answer(1, Level::Stop, reason::SEPARATION_BELOW_PROTECTIVE, 600));
        v.expire(600 * 1_000_000, u64::MAX);
        let lines = render(&v, 600 * 1_000_000, 100_000_000);
        let text = lines.join("\n");
        assert!(!text.contains("nobody"), "the nobody row ends when somebody is tracked:\n{text}");
        let row = lines.iter().find(|l| l.starts_with("1 ")).expect("person row");
        assert!(row.contains("STOP") && row.contains("separation_below_protective"), "{row}");
        assert!(row.contains("[########.......|..............]"), "separation 0.3 of S_p 0.6 on a 0..1.2 bar: {row}");
        assert!(row.contains(" 31.0 "), "31 answers within the last second: {row}");
        assert!(row.contains("0.40"), "latency 0.4 ms: {row}");
        assert!(text.contains("last STOP 0.0 s ago: separation_below_protective"), "{text}");
        assert!(!text.contains("NO FLAGS"));
        let later = render(&v, 900 * 1_000_000, 100_000_000).join("\n");
        assert!(later.contains("NO FLAGS for 0.3 s"), "{later}");
    }

    #[test]
    fn the_bar_marks_s_p_and_says_when_there_is_none() {
        assert_eq!(bar(0.0, 1.0), format!("[{}|{}]", ".".repeat(15), ".".repeat(14)));
        assert!(bar(3.0, 1.0).starts_with("[##########|####"));
        assert!(bar(0.5, f32::INFINITY).contains("S_p n/a"));
        assert_eq!(reason_names(reason::HEARTBEAT), "-", "the heartbeat bit is not a reason");
    }
}
