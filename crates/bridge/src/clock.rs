//! The source's clock, learned passively: the offset between a tracker's stamps and this host's
//! `CLOCK_MONOTONIC`, from the stream alone.
//!
//! Input → output: per received frame, (receive time here, the source's stamp) → the offset
//! estimate and the frame's stamp in the local clock. Called by [`crate::gate`] for every pose
//! frame of a pinned source.
//!
//! # The estimate
//! Every frame gives `raw = receive − stamp` = the clocks' offset + that frame's one-way delay.
//! The delay is never negative, so the smallest `raw` over a window is the offset plus the
//! window's *smallest* delay: the estimate is that minimum over the last
//! [`OffsetSettings::window`] (a ring of [`BUCKETS`] buckets, each the minimum of its slice of
//! the window; no allocation). A frame restamped with it, `stamp + offset`, is never later than
//! its receive time, and `receive − restamped` is the delay above the window's fastest frame.
//! The smallest delay itself cannot be seen passively; on loopback it is tens of microseconds,
//! on a switched LAN a few hundred (docs/bridge.md, "Clock").
//!
//! # Jumps
//! A `raw` below the estimate by more than [`OffsetSettings::jump`] means the source's clock
//! stepped forward (or the estimate was wrong): the estimator starts over from that frame and
//! reports [`Observation::Jump`]; the caller treats the person as untrusted for a while. A
//! clock stepped backward makes every later frame look old: they are refused as too old by the
//! caller until the window has forgotten the old offset (at most one window), and then the
//! estimate is the new offset.

/// Buckets of the sliding minimum.
pub const BUCKETS: usize = 8;

/// How the offset is learned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OffsetSettings {
    /// Window of the minimum, ns.
    pub window_ns: u64,
    /// A `raw` this far below the estimate is a clock jump, ns.
    pub jump_ns: u64,
}

impl Default for OffsetSettings {
    fn default() -> Self {
        Self { window_ns: 2_000_000_000, jump_ns: 100_000_000 }
    }
}

/// What one frame told the estimator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Observation {
    /// The frame fits the estimate; `stamp_ns` is its stamp in the local clock, `delay_ns`
    /// its delay above the window's fastest frame.
    Fits {
        /// The stamp in local `CLOCK_MONOTONIC` ns.
        stamp_ns: u64,
        /// Receive time − restamped stamp (≥ 0).
        delay_ns: u64,
    },
    /// The source's clock jumped forward by about `by_ns`; the estimate starts over.
    Jump {
        /// How far below the old estimate the frame was.
        by_ns: u64,
    },
}

/// The passive offset estimator of one source.
#[derive(Debug, Clone)]
pub struct OffsetEstimator {
    settings: OffsetSettings,
    /// Minimum `raw` per bucket (`i64::MAX` = empty).
    min: [i64; BUCKETS],
    /// Index of the bucket that receives frames now, and when it began.
    current: usize,
    current_start_ns: u64,
    started: bool,
    frames: u64,
}

impl OffsetEstimator {
    /// An estimator with no frame yet.
    pub fn new(settings: OffsetSettings) -> Self {
        Self { settings, min: [i64::MAX; BUCKETS], current: 0, current_start_ns: 0, started: false, frames: 0 }
    }

    /// Forgets every frame.
    pub fn reset(&mut self) {
        *self = Self::new(self.settings);
    }

    /// The current offset (local − source, ns), `None` before the first frame.
    pub fn offset_ns(&self) -> Option<i64> {
        let m = self.min.iter().copied().min().unwrap_or(i64::MAX);
        (m != i64::MAX).then_some(m)
    }

    /// Frames since the last start.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    fn bucket_ns(&self) -> u64 {
        (self.settings.window_ns / BUCKETS as u64).max(1)
    }

    /// Moves the ring forward to `recv_ns`, emptying the buckets that left the window.
    fn advance(&mut self, recv_ns: u64) {
        if !self.started {
            self.started = true;
            self.current_start_ns = recv_ns;
            return;
        }
        let width = self.bucket_ns();
        let mut steps = recv_ns.saturating_sub(self.current_start_ns) / width;
        if steps == 0 {
            return;
        }
        self.current_start_ns = self.current_start_ns.saturating_add(steps.saturating_mul(width));
        steps = steps.min(BUCKETS as u64);
        for _ in 0..steps {
            self.current = (self.current + 1) % BUCKETS;
            self.min[self.current] = i64::MAX;
        }
    }

    /// One frame: received at `recv_ns` (local), stamped `stamp_ns` by the source.
    pub fn observe(&mut self, recv_ns: u64, stamp_ns: u64) -> Observation {
        let raw = (recv_ns as i128 - stamp_ns as i128).clamp(i64::MIN as i128 + 1, i64::MAX as i128 - 1) as i64;
        self.advance(recv_ns);
        if let Some(offset) = self.offset_ns()
            && raw < offset.saturating_sub(self.settings.jump_ns.min(i64::MAX as u64) as i64)
        {
            let by_ns = offset.saturating_sub(raw).unsigned_abs();
            self.reset();
            self.advance(recv_ns);
            self.min[self.current] = raw;
            self.frames = 1;
            return Observation::Jump { by_ns };
        }
        if raw < self.min[self.current] {
            self.min[self.current] = raw;
        }
        self.frames += 1;
        let offset = self.offset_ns().unwrap_or(raw);
        let stamp = (stamp_ns as i128 + offset as i128).clamp(0, u64::MAX as i128) as u64;
        Observation::Fits { stamp_ns: stamp, delay_ns: recv_ns.saturating_sub(stamp) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    const MS: u64 = 1_000_000;

    #[test]
    fn learns_an_injected_offset_within_a_millisecond_after_one_second() {
        // The source's clock is 3.7 s behind ours (so raw = +3.7 s + delay); delays 0.3–8 ms,
        // a tenth of the frames slow (20–40 ms), 60 Hz for one second.
        for injected in [3_700 * MS as i64, -12_345_678_901, 0] {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
            let mut est = OffsetEstimator::new(OffsetSettings::default());
            let t0 = 50_000 * MS;
            for i in 0..60u64 {
                let recv = t0 + i * 16_666_667;
                let delay =
                    if rng.random_bool(0.1) { rng.random_range(20 * MS..40 * MS) } else { rng.random_range(MS * 3 / 10..8 * MS) };
                let stamp = (recv as i64 - injected - delay as i64) as u64;
                assert!(matches!(est.observe(recv, stamp), Observation::Fits { .. }));
            }
            let err = est.offset_ns().unwrap() - injected;
            assert!((0..=MS as i64).contains(&err), "offset error {err} ns for injected {injected}");
        }
    }

    #[test]
    fn restamped_frames_are_never_later_than_their_receipt() {
        let mut est = OffsetEstimator::new(OffsetSettings::default());
        for (recv, stamp) in [(1_000 * MS, 10 * MS), (1_016 * MS, 24 * MS), (1_033 * MS, 42 * MS)] {
            let Observation::Fits { stamp_ns, delay_ns } = est.observe(recv, stamp) else { panic!("jump") };
            assert!(stamp_ns <= recv);
            assert_eq!(recv - stamp_ns, delay_ns);
        }
        // raw: 990, 992, 991 ms → the minimum 990 ms
        assert_eq!(est.offset_ns(), Some(990 * MS as i64));
    }

    #[test]
    fn a_clock_stepped_forward_is_a_jump_and_the_estimate_starts_over() {
        let mut est = OffsetEstimator::new(OffsetSettings::default());
        for i in 0..30u64 {
            est.observe(1_000 * MS + i * 16 * MS, 500 * MS + i * 16 * MS);
        }
        // the source steps 1 s ahead
        let obs = est.observe(1_500 * MS, 2_000 * MS);
        assert_eq!(obs, Observation::Jump { by_ns: 1_000 * MS });
        assert_eq!(est.offset_ns(), Some(-500 * MS as i64));
        assert_eq!(est.frames(), 1);
    }

    #[test]
    fn a_clock_stepped_back_is_forgotten_after_one_window() {
        let s = OffsetSettings::default();
        let mut est = OffsetEstimator::new(s);
        for i in 0..30u64 {
            est.observe(1_000 * MS + i * 16 * MS, 500 * MS + i * 16 * MS);
        }
        // the source steps 1 s back: raw grows by 1 s, the old minimum holds for a window
        let t = 1_500 * MS;
        let Observation::Fits { delay_ns, .. } = est.observe(t, 0) else { panic!() };
        assert!(delay_ns >= 999 * MS);
        let mut last = 0;
        for i in 1..=200u64 {
            let recv = t + i * 16 * MS;
            if let Observation::Fits { delay_ns, .. } = est.observe(recv, i * 16 * MS) {
                last = delay_ns;
            }
        }
        assert!(last < MS, "after one window the new offset is learned, delay {last}");
    }

    #[test]
    fn extreme_stamps_do_not_overflow() {
        let mut est = OffsetEstimator::new(OffsetSettings::default());
        for (recv, stamp) in [(0, u64::MAX), (u64::MAX, 0), (5, 5), (u64::MAX, u64::MAX)] {
            let _ = est.observe(recv, stamp);
        }
    }
}
