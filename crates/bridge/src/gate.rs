//! The network's door to the local pose service: every sample from `P/pose` is checked here,
//! and only a frame that passes every check reaches the sidecar.
//!
//! Input → output: (payload bytes, attachment, zenoh source id, receive time) → a
//! [`PoseFrame`] restamped into the local `CLOCK_MONOTONIC`, or a [`Refusal`] (counted by the
//! caller, logged, never written to the sidecar). Pure logic: no zenoh, no iceoryx2, so every
//! rule is tested on its own; called by [`crate::bridge`] for every sample.
//!
//! # Rules, in order
//! 1. The attachment is the payload's type name, `forewarn::PoseFrame.v1` ([`Refusal::TypeName`]).
//! 2. The payload is exactly `size_of::<PoseFrame>()` bytes ([`Refusal::Size`]).
//! 3. The sample names its source (zenoh's `SourceInfo`: session id + entity id of the
//!    publisher) ([`Refusal::NoSource`]).
//! 4. **Pinning**: a person's first frame pins its source. A frame for that person from any other
//!    source is refused ([`Refusal::SecondSource`]) while the pinned source is live (a frame
//!    within [`GateSettings::source_hold`]); after that the new source takes the person over —
//!    a **source change**: the person is untrusted for [`GateSettings::quarantine`], its frames
//!    refused ([`Refusal::Untrusted`]), so the local pose service is silent and the sidecar
//!    answers `STOP` + `pose_stale`, and the stream that follows starts after a gap longer than
//!    the predictor fills, so the predictor warms up again from the new source's frames alone
//!    and the sidecar, seeing the person's stream resume after a pose-stale gap, answers `STOP` +
//!    `resumed_cold` until it is warm (docs/sidecar.md, "A stream that resumes").
//!    A new person when [`GateSettings::max_people`] are pinned: [`Refusal::Capacity`].
//! 5. **Clock**: the source's stamp goes through the source's [`OffsetEstimator`]; a clock jump
//!    ([`Refusal::ClockJump`]) makes the person untrusted like a source change; a frame whose
//!    delay exceeds [`GateSettings::max_age`] is refused ([`Refusal::TooOld`]).
//! 6. **Order, newest wins**: a `seq` not above the last one forwarded for the person
//!    ([`Refusal::Stale`]).
//!
//! # Cost and allocation
//! The person table is a `Vec` of at most `max_people` entries made at construction; no
//! allocation per frame.

use core::time::Duration;

use forewarn_sidecar::wire::{PoseFrame, type_names};

use crate::clock::{Observation, OffsetEstimator, OffsetSettings};
#[cfg(test)]
use crate::wire_bytes::bytes_of;
use crate::wire_bytes::from_bytes;

/// A zenoh source: the publisher's session id and entity id.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SourceId {
    /// The publishing session's zenoh id (16 bytes, little-endian as zenoh prints it).
    pub zid: u128,
    /// The publisher's entity id within that session.
    pub eid: u32,
}

impl core::fmt::Display for SourceId {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:x}/{}", self.zid, self.eid)
    }
}

/// Why a sample did not reach the sidecar.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// The attachment is missing or not the payload's type name.
    TypeName,
    /// The payload's size is not the type's.
    Size,
    /// The sample does not name its source.
    NoSource,
    /// Another source is pinned for this person and still live.
    SecondSource,
    /// The person's source changed or its clock jumped recently: untrusted until quarantine ends.
    Untrusted,
    /// The source's clock jumped (the person becomes untrusted).
    ClockJump,
    /// Older than the maximum age after restamping.
    TooOld,
    /// `seq` not above the last one forwarded for this person.
    Stale,
    /// Every person slot is pinned.
    Capacity,
}

impl Refusal {
    /// Every refusal, in counter order.
    pub const ALL: [Refusal; 9] = [
        Refusal::TypeName,
        Refusal::Size,
        Refusal::NoSource,
        Refusal::SecondSource,
        Refusal::Untrusted,
        Refusal::ClockJump,
        Refusal::TooOld,
        Refusal::Stale,
        Refusal::Capacity,
    ];

    /// Counter name (status JSON, logs).
    pub fn name(self) -> &'static str {
        match self {
            Refusal::TypeName => "type_name",
            Refusal::Size => "size",
            Refusal::NoSource => "no_source",
            Refusal::SecondSource => "second_source",
            Refusal::Untrusted => "untrusted",
            Refusal::ClockJump => "clock_jump",
            Refusal::TooOld => "too_old",
            Refusal::Stale => "stale",
            Refusal::Capacity => "capacity",
        }
    }

    /// Index into counter arrays.
    pub fn index(self) -> usize {
        Refusal::ALL.iter().position(|r| *r == self).unwrap_or(0)
    }
}

/// The gate's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GateSettings {
    /// People pinned at once.
    pub max_people: usize,
    /// A pinned source is live while its newest frame is younger than this.
    pub source_hold: Duration,
    /// How long a person stays untrusted after a source change or a clock jump. Longer than
    /// the sidecar's pose watchdog (its `pose_stale` STOP) and its gap fill (`max_fill_s`,
    /// so the predictor starts over).
    pub quarantine: Duration,
    /// The sidecar's maximum frame age (`predictor.max_age_s`).
    pub max_age: Duration,
    /// The clock estimator's settings.
    pub clock: OffsetSettings,
}

impl Default for GateSettings {
    fn default() -> Self {
        Self {
            max_people: 4,
            source_hold: Duration::from_millis(500),
            quarantine: Duration::from_millis(1000),
            max_age: Duration::from_millis(100),
            clock: OffsetSettings::default(),
        }
    }
}

/// What a forwarded frame carried besides itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Admitted {
    /// The frame, `stamp_ns` in the local clock.
    pub frame: PoseFrame,
    /// Its delay above the source's fastest frame, ns.
    pub delay_ns: u64,
    /// The source's offset estimate, ns (local − source).
    pub offset_ns: i64,
}

/// Something the caller should log once (not per frame).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event {
    /// A person was pinned to its first source.
    Pinned {
        /// Person id.
        person: u32,
        /// The source.
        source: SourceId,
    },
    /// A person's source changed: untrusted for the quarantine.
    SourceChanged {
        /// Person id.
        person: u32,
        /// The old source.
        from: SourceId,
        /// The new source.
        to: SourceId,
    },
    /// A source's clock jumped forward.
    ClockJumped {
        /// Person id.
        person: u32,
        /// How far, ns.
        by_ns: u64,
    },
}

#[derive(Debug, Clone)]
struct Person {
    id: u32,
    source: SourceId,
    last_recv_ns: u64,
    untrusted_until_ns: u64,
    last_seq: Option<u64>,
    clock: OffsetEstimator,
}

/// The gate: person → pinned source, clock and order.
#[derive(Debug)]
pub struct Gate {
    settings: GateSettings,
    people: Vec<Person>,
}

fn ns(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

impl Gate {
    /// A gate with no person pinned.
    pub fn new(settings: GateSettings) -> Self {
        Self { settings, people: Vec::with_capacity(settings.max_people) }
    }

    /// The settings.
    pub fn settings(&self) -> &GateSettings {
        &self.settings
    }

    /// The offset estimate of the source pinned for `person`.
    pub fn offset_ns(&self, person: u32) -> Option<i64> {
        self.people.iter().find(|p| p.id == person).and_then(|p| p.clock.offset_ns())
    }

    /// The offset estimate of every pinned person's source, ns.
    pub fn offsets(&self) -> impl Iterator<Item = (u32, i64)> + '_ {
        self.people.iter().filter_map(|p| Some((p.id, p.clock.offset_ns()?)))
    }

    /// Checks one sample (module doc, "Rules"); `event` receives what is worth a log line.
    pub fn admit(
        &mut self,
        payload: &[u8],
        type_name: Option<&[u8]>,
        source: Option<SourceId>,
        recv_ns: u64,
        mut event: impl FnMut(Event),
    ) -> Result<Admitted, Refusal> {
        if type_name != Some(type_names::POSE_FRAME.as_bytes()) {
            return Err(Refusal::TypeName);
        }
        let frame: PoseFrame = from_bytes(payload).ok_or(Refusal::Size)?;
        let source = source.ok_or(Refusal::NoSource)?;
        let s = self.settings;
        let idx = match self.people.iter().position(|p| p.id == frame.person) {
            Some(i) => i,
            None => {
                // a slot whose source has been silent for longer than the hold is reused
                let free = self.people.iter().position(|p| recv_ns.saturating_sub(p.last_recv_ns) > ns(s.source_hold) * 20);
                let person = Person {
                    id: frame.person,
                    source,
                    last_recv_ns: recv_ns,
                    untrusted_until_ns: 0,
                    last_seq: None,
                    clock: OffsetEstimator::new(s.clock),
                };
                match free {
                    Some(i) => self.people[i] = person,
                    None if self.people.len() < s.max_people => self.people.push(person),
                    None => return Err(Refusal::Capacity),
                }
                event(Event::Pinned { person: frame.person, source });
                free.unwrap_or(self.people.len() - 1)
            }
        };
        let p = &mut self.people[idx];
        if p.source != source {
            if recv_ns.saturating_sub(p.last_recv_ns) <= ns(s.source_hold) {
                return Err(Refusal::SecondSource);
            }
            event(Event::SourceChanged { person: p.id, from: p.source, to: source });
            p.source = source;
            p.clock.reset();
            p.last_seq = None;
            p.untrusted_until_ns = recv_ns.saturating_add(ns(s.quarantine));
        }
        p.last_recv_ns = recv_ns;
        let obs = p.clock.observe(recv_ns, frame.stamp_ns);
        if recv_ns < p.untrusted_until_ns {
            return Err(Refusal::Untrusted);
        }
        let (stamp_ns, delay_ns) = match obs {
            Observation::Fits { stamp_ns, delay_ns } => (stamp_ns, delay_ns),
            Observation::Jump { by_ns } => {
                event(Event::ClockJumped { person: p.id, by_ns });
                p.last_seq = None;
                p.untrusted_until_ns = recv_ns.saturating_add(ns(s.quarantine));
                return Err(Refusal::ClockJump);
            }
        };
        if delay_ns > ns(s.max_age) {
            return Err(Refusal::TooOld);
        }
        if p.last_seq.is_some_and(|last| frame.seq <= last) {
            return Err(Refusal::Stale);
        }
        p.last_seq = Some(frame.seq);
        let mut out = frame;
        out.stamp_ns = stamp_ns;
        Ok(Admitted { frame: out, delay_ns, offset_ns: p.clock.offset_ns().unwrap_or(0) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use forewarn_sidecar::wire::ALL_JOINTS_VALID;

    const MS: u64 = 1_000_000;
    const A: SourceId = SourceId { zid: 0xa, eid: 1 };
    const B: SourceId = SourceId { zid: 0xb, eid: 1 };
    const TN: Option<&[u8]> = Some(type_names::POSE_FRAME.as_bytes());

    fn frame(seq: u64, stamp_ns: u64, person: u32) -> PoseFrame {
        PoseFrame { seq, stamp_ns, person, valid: ALL_JOINTS_VALID, ..PoseFrame::default() }
    }

    fn admit(g: &mut Gate, f: &PoseFrame, src: SourceId, recv: u64) -> Result<Admitted, Refusal> {
        g.admit(bytes_of(f), TN, Some(src), recv, |_| {})
    }

    #[test]
    fn wrong_type_name_size_or_no_source_are_refused() {
        let mut g = Gate::new(GateSettings::default());
        let f = frame(1, 10, 1);
        assert_eq!(g.admit(bytes_of(&f), None, Some(A), 10, |_| {}), Err(Refusal::TypeName));
        assert_eq!(g.admit(bytes_of(&f), Some(b"forewarn::PoseFrame.v2"), Some(A), 10, |_| {}), Err(Refusal::TypeName));
        assert_eq!(g.admit(&bytes_of(&f)[..143], TN, Some(A), 10, |_| {}), Err(Refusal::Size));
        let mut long = bytes_of(&f).to_vec();
        long.push(0);
        assert_eq!(g.admit(&long, TN, Some(A), 10, |_| {}), Err(Refusal::Size));
        assert_eq!(g.admit(bytes_of(&f), TN, None, 10, |_| {}), Err(Refusal::NoSource));
        assert!(admit(&mut g, &f, A, 10).is_ok());
    }

    #[test]
    fn frames_pass_in_order_restamped_and_a_repeat_or_older_seq_is_refused() {
        let mut g = Gate::new(GateSettings::default());
        let off = 5_000 * MS; // the source's clock is 5 s behind
        let a = admit(&mut g, &frame(1, 1_000 * MS, 1), A, 1_000 * MS + off).unwrap();
        assert_eq!(a.frame.stamp_ns, 1_000 * MS + off);
        let b = admit(&mut g, &frame(2, 1_016 * MS, 1), A, 1_016 * MS + off + 2 * MS).unwrap();
        assert_eq!((b.frame.stamp_ns, b.delay_ns), (1_016 * MS + off, 2 * MS));
        assert_eq!(admit(&mut g, &frame(2, 1_033 * MS, 1), A, 1_033 * MS + off), Err(Refusal::Stale));
        assert_eq!(admit(&mut g, &frame(1, 1_034 * MS, 1), A, 1_034 * MS + off), Err(Refusal::Stale));
        assert!(admit(&mut g, &frame(3, 1_050 * MS, 1), A, 1_050 * MS + off).is_ok());
    }

    #[test]
    fn a_second_live_source_is_refused_and_a_change_quarantines_the_person() {
        let s = GateSettings::default();
        let mut g = Gate::new(s);
        let mut events = Vec::new();
        let mut t = 1_000 * MS;
        for seq in 1..=10 {
            g.admit(bytes_of(&frame(seq, t, 7)), TN, Some(A), t, |e| events.push(e)).unwrap();
            t += 16 * MS;
        }
        // B while A is live: refused, and A keeps going
        assert_eq!(admit(&mut g, &frame(100, t, 7), B, t), Err(Refusal::SecondSource));
        assert!(admit(&mut g, &frame(11, t, 7), A, t + MS).is_ok());
        // A falls silent beyond the hold: B takes over, untrusted for the quarantine
        t += ns(s.source_hold) + 16 * MS;
        let change = t;
        let mut refused = 0;
        let mut seq = 1;
        while t < change + ns(s.quarantine) {
            assert_eq!(g.admit(bytes_of(&frame(seq, t, 7)), TN, Some(B), t, |e| events.push(e)), Err(Refusal::Untrusted));
            refused += 1;
            seq += 1;
            t += 16 * MS;
        }
        assert!(refused > 50);
        assert!(admit(&mut g, &frame(seq, t, 7), B, t).is_ok());
        // now A is the second source
        assert_eq!(admit(&mut g, &frame(12, t, 7), A, t + MS), Err(Refusal::SecondSource));
        assert!(matches!(events[0], Event::Pinned { person: 7, source: A }));
        assert!(matches!(events[1], Event::SourceChanged { person: 7, from: A, to: B }));
        assert_eq!(events.len(), 2);
    }

    #[test]
    fn people_are_pinned_separately_and_capacity_is_refused() {
        let mut g = Gate::new(GateSettings { max_people: 2, ..GateSettings::default() });
        assert!(admit(&mut g, &frame(1, 10, 1), A, 10).is_ok());
        assert!(admit(&mut g, &frame(1, 10, 2), B, 10).is_ok());
        assert_eq!(admit(&mut g, &frame(1, 10, 3), A, 11), Err(Refusal::Capacity));
        assert!(admit(&mut g, &frame(2, 20, 1), A, 20).is_ok());
    }

    #[test]
    fn a_clock_jump_quarantines_and_a_late_frame_is_too_old() {
        let s = GateSettings::default();
        let mut g = Gate::new(s);
        let mut t = 1_000 * MS;
        for seq in 1..=30 {
            admit(&mut g, &frame(seq, t, 1), A, t).unwrap();
            t += 16 * MS;
        }
        // a frame 150 ms late (max age 100 ms)
        assert_eq!(admit(&mut g, &frame(31, t - 150 * MS, 1), A, t), Err(Refusal::TooOld));
        // the source's clock steps 10 s ahead
        assert_eq!(admit(&mut g, &frame(32, t + 10_000 * MS, 1), A, t), Err(Refusal::ClockJump));
        t += 16 * MS;
        assert_eq!(admit(&mut g, &frame(33, t + 10_000 * MS, 1), A, t), Err(Refusal::Untrusted));
        t += ns(s.quarantine);
        let a = admit(&mut g, &frame(34, t + 10_000 * MS, 1), A, t).unwrap();
        assert_eq!(a.frame.stamp_ns, t);
    }
}
