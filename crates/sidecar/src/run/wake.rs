//! The run loop's wake stage: how it waits for the next pose frame ([`Wake`]).
//!
//! Input → output: the pose [`Receiver`], the time the next frame is due (from the
//! [`FrameClock`]) and the time the loop must be back (its next tick) → one [`Woke`] saying
//! whether frames are there and how they were found. Strategies here: [`EventWake`] (the
//! blocking wait on the pose event, `run.wake = "event"`) and [`SpinWake`] (the event wait, then
//! naps, then a short spin before a due frame, `run.wake = "spin-before-frame"`); the latency
//! tools add their own (busy polling) through the same trait. Why the spin and the naps: the
//! module doc of [`crate::run`], "How it waits".
//!
//! # Allocation
//! None: a wait is a `Listener::timed_wait`, `has_samples` polls, `nanosleep`s and spins.

use std::time::Duration;

use crate::clock::monotonic_ns;
use crate::config::{WakeMode, WakeSettings};
use crate::ipc::Receiver;
use crate::wire::PoseFrame;

/// With `spin-before-frame`: the last stretch before the wake-up is slept in naps of
/// [`NAP_NS`] instead of the event wait, whose timeout is too coarse (module doc of
/// [`crate::run`]).
pub const NAP_WINDOW_NS: u64 = 5_000_000;
/// One nap: a frame that comes early waits at most this long (plus the timer's slack).
pub const NAP_NS: u64 = 100_000;

/// What one wait found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Woke {
    /// Nothing yet (a timeout, a nap, a spin that found nothing): the loop checks its tick and
    /// waits again.
    Idle,
    /// Frames are queued; their wake-ups are consumed already (or deliberately left alone).
    Notified,
    /// Frames are queued, found by polling: the loop answers them, then consumes their
    /// wake-ups, then answers whatever arrived meanwhile (a frame whose wake-up that consumed).
    Polled,
    /// Waiting or polling failed (counted as a receive error).
    Failed(&'static str),
}

/// A wake strategy: one wait of the run loop.
pub trait Wake {
    /// Waits at most until `until_ns` (the loop's next tick; `now_ns` is the time now) for a
    /// pose frame. `due_ns` is when the next frame is expected ([`FrameClock::next_due`]);
    /// `before_frame(due)` is called once when the strategy wakes before that frame (the
    /// pipeline rehearses then). Must not allocate.
    fn wait(
        &mut self,
        pose: &Receiver<PoseFrame>,
        due_ns: Option<u64>,
        now_ns: u64,
        until_ns: u64,
        before_frame: &mut dyn FnMut(u64),
    ) -> Woke;

    /// Spins before a due frame that found it and that did not (0, 0 without spinning).
    fn spin_counts(&self) -> (u64, u64) {
        (0, 0)
    }
}

/// The blocking wait on the pose event until a frame is notified or `until_ns` has come
/// (`run.wake = "event"`). The wait consumes the notifications.
#[derive(Debug, Clone, Copy, Default)]
pub struct EventWake;

impl Wake for EventWake {
    fn wait(&mut self, pose: &Receiver<PoseFrame>, _due: Option<u64>, now: u64, until: u64, _: &mut dyn FnMut(u64)) -> Woke {
        match pose.listener().timed_wait(|_| {}, Duration::from_nanos(until.saturating_sub(now))) {
            Ok(0) => Woke::Idle,
            Ok(_) => Woke::Notified,
            // also a signal interrupting the wait: the tick checks for termination
            Err(_) => Woke::Failed("pose wake-up wait failed"),
        }
    }
}

/// `run.wake = "spin-before-frame"`: the event wait until [`NAP_WINDOW_NS`] before the wake-up
/// (`lead` before the due frame), naps of [`NAP_NS`] until the wake-up, then a spin of at most
/// `spin` on the pose queue; one spin per due frame. Without a steady stream (no due time), the
/// event wait alone.
#[derive(Debug, Clone, Copy, Default)]
pub struct SpinWake {
    lead_ns: u64,
    spin_ns: u64,
    rehearse: bool,
    /// The due time the last spin was for.
    spun_for: u64,
    hits: u64,
    misses: u64,
}

impl SpinWake {
    /// From the checked `[run]` settings (its `lead`, `spin` and `rehearse`).
    pub fn new(s: &WakeSettings) -> SpinWake {
        let ns = |d: Duration| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX);
        SpinWake { lead_ns: ns(s.lead), spin_ns: ns(s.spin), rehearse: s.rehearse, ..SpinWake::default() }
    }

    /// Polls the pose queue until a frame is there or `end_ns`.
    fn spin(pose: &Receiver<PoseFrame>, end_ns: u64) -> Result<bool, &'static str> {
        loop {
            match pose.has_samples() {
                Ok(true) => return Ok(true),
                Ok(false) => {}
                Err(_) => return Err("pose queue poll failed"),
            }
            if monotonic_ns() >= end_ns {
                return Ok(false);
            }
            std::hint::spin_loop();
        }
    }

    /// At the wake-up of the frame due at `due`: rehearse, then spin.
    fn spin_for(&mut self, pose: &Receiver<PoseFrame>, due: u64, now: u64, until: u64, before: &mut dyn FnMut(u64)) -> Woke {
        self.spun_for = due;
        if self.rehearse {
            // bring the second copies up to date, starting no replay after the frame is due
            before(due);
        }
        match Self::spin(pose, now.saturating_add(self.spin_ns).min(until)) {
            Ok(true) => {
                self.hits += 1;
                Woke::Polled
            }
            Ok(false) => {
                // late, or the stream stopped: the next wait is the event wait
                self.misses += 1;
                Woke::Idle
            }
            Err(e) => Woke::Failed(e),
        }
    }

    /// Close to the wake-up: a look at the queue, else one nap.
    fn nap(pose: &Receiver<PoseFrame>, now: u64, wake_at: u64) -> Woke {
        match pose.has_samples() {
            Ok(true) => Woke::Polled,
            Ok(false) => {
                std::thread::sleep(Duration::from_nanos(NAP_NS.min(wake_at - now)));
                Woke::Idle
            }
            Err(_) => Woke::Failed("pose queue poll failed"),
        }
    }
}

impl Wake for SpinWake {
    fn wait(&mut self, pose: &Receiver<PoseFrame>, due: Option<u64>, now: u64, until: u64, before: &mut dyn FnMut(u64)) -> Woke {
        let mut until = until;
        if let Some(due) = due.filter(|d| *d != self.spun_for) {
            let wake_at = due.saturating_sub(self.lead_ns);
            if now >= wake_at {
                return self.spin_for(pose, due, now, until, before);
            }
            if now.saturating_add(NAP_WINDOW_NS) >= wake_at {
                return Self::nap(pose, now, wake_at);
            }
            // far from it: the event wait, ending a nap window before the wake-up
            until = until.min(wake_at - NAP_WINDOW_NS);
        }
        EventWake.wait(pose, None, now, until, before)
    }

    fn spin_counts(&self) -> (u64, u64) {
        (self.hits, self.misses)
    }
}

/// The configured strategy of `forewarn run` (`run.wake`).
#[derive(Debug, Clone, Copy)]
pub enum ConfiguredWake {
    /// `event`.
    Event(EventWake),
    /// `spin-before-frame`.
    Spin(SpinWake),
}

impl ConfiguredWake {
    /// The strategy `s.mode` names.
    pub fn new(s: &WakeSettings) -> ConfiguredWake {
        match s.mode {
            WakeMode::Event => ConfiguredWake::Event(EventWake),
            WakeMode::SpinBeforeFrame => ConfiguredWake::Spin(SpinWake::new(s)),
        }
    }
}

impl Wake for ConfiguredWake {
    fn wait(&mut self, p: &Receiver<PoseFrame>, due: Option<u64>, now: u64, until: u64, b: &mut dyn FnMut(u64)) -> Woke {
        match self {
            ConfiguredWake::Event(w) => w.wait(p, due, now, until, b),
            ConfiguredWake::Spin(w) => w.wait(p, due, now, until, b),
        }
    }

    fn spin_counts(&self) -> (u64, u64) {
        match self {
            ConfiguredWake::Event(w) => w.spin_counts(),
            ConfiguredWake::Spin(w) => w.spin_counts(),
        }
    }
}

/// When the next pose frame is due: the smoothed interval between frame bursts, as the loop
/// noticed them (its own clock; the frames' stamps are not trusted for this).
///
/// # Allocation
/// None.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameClock {
    /// Smoothed interval between bursts, ns (0 until two bursts were seen).
    period_ns: u64,
    /// When the last burst's first frame was noticed, ns (0: none yet).
    last_ns: u64,
    /// The last interval, ns.
    last_interval_ns: u64,
}

impl FrameClock {
    /// Shortest period the spin is used for: a faster stream keeps the CPU awake by itself.
    pub const MIN_PERIOD_NS: u64 = 2_000_000;
    /// Longest period the spin is used for.
    pub const MAX_PERIOD_NS: u64 = 1_000_000_000;

    /// A frame was noticed at `t_ns` (the first of a drain).
    pub fn on_frame(&mut self, t_ns: u64) {
        if self.last_ns == 0 {
            self.last_ns = t_ns;
            return;
        }
        let dt = t_ns.saturating_sub(self.last_ns);
        if dt < Self::MIN_PERIOD_NS / 4 || (self.period_ns != 0 && dt < self.period_ns / 4) {
            return; // the same burst (another person's frame of the same instant)
        }
        let previous = self.last_interval_ns;
        self.last_ns = t_ns;
        self.last_interval_ns = dt;
        let dt = dt.min(Self::MAX_PERIOD_NS.saturating_mul(4));
        // Two intervals in a row that agree with each other but not with the smoothed period
        // (a new rate): start again from them; otherwise smooth.
        let agree = previous.abs_diff(dt) <= dt / 8;
        self.period_ns = if self.period_ns == 0 || (agree && self.period_ns.abs_diff(dt) > dt / 4) {
            dt
        } else {
            (7 * self.period_ns + dt) / 8
        };
    }

    /// The smoothed period, ns (0: not known yet).
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// When the next burst is due, while the stream is steady (see the module doc of
    /// [`crate::run`]).
    pub fn next_due(&self) -> Option<u64> {
        let p = self.period_ns;
        let steady = (Self::MIN_PERIOD_NS..=Self::MAX_PERIOD_NS).contains(&p) && self.last_interval_ns.abs_diff(p) <= p / 4;
        steady.then(|| self.last_ns.saturating_add(p))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_frame_clock_predicts_a_steady_stream_and_nothing_else() {
        const MS: u64 = 1_000_000;
        let mut c = FrameClock::default();
        assert_eq!(c.next_due(), None);
        // 60 Hz, two people 40 µs apart: one burst per period.
        let p = 16_667_000u64;
        for k in 1..=20u64 {
            c.on_frame(k * p);
            c.on_frame(k * p + 40_000);
        }
        assert!(c.period_ns().abs_diff(p) < 100_000, "period {}", c.period_ns());
        let due = c.next_due().expect("steady");
        assert!(due.abs_diff(21 * p) < 100_000);
        // A missed frame (2 periods) is not steady: no prediction until the rhythm is back.
        c.on_frame(22 * p);
        assert_eq!(c.next_due(), None);
        c.on_frame(23 * p);
        assert!(c.next_due().is_some());
        // A new rate (30 Hz): two agreeing intervals re-seed the period.
        for k in 1..=3u64 {
            c.on_frame(23 * p + 2 * k * p);
        }
        assert!(c.period_ns().abs_diff(2 * p) < 100_000, "period {}", c.period_ns());
        assert!(c.next_due().is_some_and(|d| d.abs_diff(31 * p) < 100_000));
        // 1 kHz keeps the CPU awake by itself: no spin.
        let mut fast = FrameClock::default();
        for k in 1..=100u64 {
            fast.on_frame(k * MS);
        }
        assert_eq!(fast.next_due(), None);
        // A huge gap never overflows.
        let mut g = FrameClock::default();
        g.on_frame(1);
        g.on_frame(u64::MAX);
        g.on_frame(u64::MAX);
        assert_eq!(g.next_due(), None);
    }
}
