//! Explicit little-endian encoding of the wire structs for the Unix-domain-socket baseline.
//!
//! Input → output: [`PoseFrame`] / [`HazardFlags`] ↔ fixed-size byte arrays whose layout is the
//! `repr(C)` layout of the struct on a little-endian host (the same bytes a C peer would
//! `write(2)`), written field by field so the crate needs no `unsafe`. Called by the socket
//! roles of [`super`]. Cost: a few dozen byte copies per message.
//!
//! # Allocation
//! None: encoders write into caller-owned arrays, decoders return values.

use crate::skeleton::NUM_JOINTS;
use crate::wire::{HazardFlags, PoseFrame};

/// Encoded size of a [`PoseFrame`] (equals `size_of::<PoseFrame>()`).
pub const POSE_BYTES: usize = 24 + NUM_JOINTS * 12;
/// Encoded size of a [`HazardFlags`] (equals `size_of::<HazardFlags>()`).
pub const FLAGS_BYTES: usize = 112;

/// A datagram that does not hold a well-formed message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("datagram of {got} bytes where a {what} needs {want}")]
pub struct CodecError {
    /// Message kind expected.
    pub what: &'static str,
    /// Bytes received.
    pub got: usize,
    /// Bytes needed.
    pub want: usize,
}

struct W<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl W<'_> {
    fn put(&mut self, b: &[u8]) {
        if let Some(dst) = self.buf.get_mut(self.at..self.at + b.len()) {
            dst.copy_from_slice(b);
        }
        self.at += b.len();
    }
    fn u64(&mut self, v: u64) {
        self.put(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.put(&v.to_le_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.put(&v.to_le_bytes());
    }
}

struct R<'a> {
    buf: &'a [u8],
    at: usize,
}

impl R<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        if let Some(src) = self.buf.get(self.at..self.at + N) {
            out.copy_from_slice(src);
        }
        self.at += N;
        out
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.take())
    }
}

/// Writes `f` into `out` in its `repr(C)` little-endian layout.
pub fn encode_pose(f: &PoseFrame, out: &mut [u8; POSE_BYTES]) {
    let mut w = W { buf: out, at: 0 };
    w.u64(f.seq);
    w.u64(f.stamp_ns);
    w.u32(f.person);
    w.u32(f.valid);
    for j in &f.joints {
        for v in j {
            w.f32(*v);
        }
    }
}

/// Reads a [`PoseFrame`] from exactly [`POSE_BYTES`] bytes.
///
/// # Errors
/// [`CodecError`] when `bytes` has another length.
pub fn decode_pose(bytes: &[u8]) -> Result<PoseFrame, CodecError> {
    if bytes.len() != POSE_BYTES {
        return Err(CodecError { what: "PoseFrame", got: bytes.len(), want: POSE_BYTES });
    }
    let mut r = R { buf: bytes, at: 0 };
    let mut f = PoseFrame { seq: r.u64(), stamp_ns: r.u64(), person: r.u32(), valid: r.u32(), ..PoseFrame::default() };
    for j in f.joints.iter_mut() {
        for v in j.iter_mut() {
            *v = r.f32();
        }
    }
    Ok(f)
}

/// Writes `f` into `out` in its `repr(C)` little-endian layout.
pub fn encode_flags(f: &HazardFlags, out: &mut [u8; FLAGS_BYTES]) {
    let mut w = W { buf: out, at: 0 };
    for v in [f.seq, f.pose_seq, f.pose_stamp_ns, f.publish_ns, f.compute_ns, f.robot_seq] {
        w.u64(v);
    }
    for v in [f.person, f.level, f.reasons, f.joints, f.limbs, f.links, f.phase_index, f.model_index] {
        w.u32(v);
    }
    for v in [f.min_separation_m, f.protective_distance_m, f.time_to_contact_s, f.speed_scale, f.match_cost, f.phase] {
        w.f32(v);
    }
    w.u32(f._reserved[0]);
    w.u32(f._reserved[1]);
}

/// Reads a [`HazardFlags`] from exactly [`FLAGS_BYTES`] bytes.
///
/// # Errors
/// [`CodecError`] when `bytes` has another length.
pub fn decode_flags(bytes: &[u8]) -> Result<HazardFlags, CodecError> {
    if bytes.len() != FLAGS_BYTES {
        return Err(CodecError { what: "HazardFlags", got: bytes.len(), want: FLAGS_BYTES });
    }
    let mut r = R { buf: bytes, at: 0 };
    Ok(HazardFlags {
        seq: r.u64(),
        pose_seq: r.u64(),
        pose_stamp_ns: r.u64(),
        publish_ns: r.u64(),
        compute_ns: r.u64(),
        robot_seq: r.u64(),
        person: r.u32(),
        level: r.u32(),
        reasons: r.u32(),
        joints: r.u32(),
        limbs: r.u32(),
        links: r.u32(),
        phase_index: r.u32(),
        model_index: r.u32(),
        min_separation_m: r.f32(),
        protective_distance_m: r.f32(),
        time_to_contact_s: r.f32(),
        speed_scale: r.f32(),
        match_cost: r.f32(),
        phase: r.f32(),
        _reserved: [r.u32(), r.u32()],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn encoded_sizes_equal_the_repr_c_sizes() {
        assert_eq!(POSE_BYTES, core::mem::size_of::<PoseFrame>());
        assert_eq!(FLAGS_BYTES, core::mem::size_of::<HazardFlags>());
    }

    #[test]
    fn pose_round_trips_and_is_little_endian_at_the_field_offsets() {
        let mut f = PoseFrame { seq: 0x0102_0304_0506_0708, stamp_ns: 99, person: 7, valid: 0x3ff, ..Default::default() };
        for (j, p) in f.joints.iter_mut().enumerate() {
            *p = [j as f32, -(j as f32) * 0.5, f32::NAN];
        }
        let mut b = [0u8; POSE_BYTES];
        encode_pose(&f, &mut b);
        assert_eq!(b[0], 0x08);
        assert_eq!(&b[16..20], &7u32.to_le_bytes());
        assert_eq!(&b[24 + 12..24 + 16], &1.0f32.to_le_bytes());
        let g = decode_pose(&b).unwrap();
        assert_eq!((g.seq, g.stamp_ns, g.person, g.valid), (f.seq, f.stamp_ns, f.person, f.valid));
        for j in 0..NUM_JOINTS {
            assert_eq!(g.joints[j][0], f.joints[j][0]);
            assert_eq!(g.joints[j][1], f.joints[j][1]);
            assert!(g.joints[j][2].is_nan());
        }
    }

    #[test]
    fn flags_round_trip_field_by_field() {
        let f = HazardFlags {
            seq: 1,
            pose_seq: 2,
            pose_stamp_ns: 3,
            publish_ns: 4,
            compute_ns: 5,
            robot_seq: 6,
            person: 7,
            level: 2,
            reasons: 0x1_0004,
            joints: 9,
            limbs: 10,
            links: 11,
            phase_index: 12,
            model_index: 13,
            min_separation_m: 0.25,
            protective_distance_m: 0.5,
            time_to_contact_s: f32::INFINITY,
            speed_scale: 0.125,
            match_cost: 1.5,
            phase: 0.75,
            _reserved: [17, 18],
        };
        let mut b = [0u8; FLAGS_BYTES];
        encode_flags(&f, &mut b);
        assert_eq!(&b[48..52], &7u32.to_le_bytes());
        assert_eq!(&b[104..108], &17u32.to_le_bytes());
        assert_eq!(decode_flags(&b).unwrap(), f);
    }

    #[test]
    fn wrong_lengths_are_named_errors() {
        let e = decode_pose(&[0u8; 10]).unwrap_err();
        assert_eq!((e.what, e.got, e.want), ("PoseFrame", 10, POSE_BYTES));
        assert!(decode_flags(&[0u8; FLAGS_BYTES + 1]).is_err());
        assert!(e.to_string().contains("PoseFrame"));
    }
}
