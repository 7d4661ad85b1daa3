//! The wire types as bytes, both ways: what goes on the network is exactly the `#[repr(C)]`
//! bytes of docs/wire.md (the same a C or Python peer writes into iceoryx2).
//!
//! The only `unsafe` of the crate. Sound because every wire type is `#[repr(C)]` of integers and
//! `f32`s with no implicit padding (explicit reserved fields; pinned by the layout tests of
//! `forewarn_sidecar::wire` and `tests/it/c_header.rs`), so every byte of a value is initialised
//! and every bit pattern of the right length is a value.
#![allow(unsafe_code)]

use forewarn_sidecar::wire::{HazardFlags, PoseFrame, Prediction};

mod sealed {
    pub trait Sealed {}
    impl Sealed for forewarn_sidecar::wire::PoseFrame {}
    impl Sealed for forewarn_sidecar::wire::HazardFlags {}
    impl Sealed for forewarn_sidecar::wire::Prediction {}
}

/// A wire payload: plain data, no padding, any bit pattern valid.
pub trait Wire: sealed::Sealed + Copy {}
impl Wire for PoseFrame {}
impl Wire for HazardFlags {}
impl Wire for Prediction {}

/// The bytes of a wire value.
pub fn bytes_of<T: Wire>(value: &T) -> &[u8] {
    // SAFETY: module doc — a padding-free repr(C) value is `size_of::<T>()` initialised bytes;
    // the slice borrows `value`.
    unsafe { core::slice::from_raw_parts((value as *const T).cast::<u8>(), core::mem::size_of::<T>()) }
}

/// The value of exactly `size_of::<T>()` bytes, else `None`.
pub fn from_bytes<T: Wire>(bytes: &[u8]) -> Option<T> {
    if bytes.len() != core::mem::size_of::<T>() {
        return None;
    }
    // SAFETY: module doc — any bit pattern of this length is a `T`; the read is unaligned.
    Some(unsafe { core::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_exact_sizes() {
        let f = PoseFrame { seq: 7, stamp_ns: 9, person: 3, valid: 0x3ff, ..PoseFrame::default() };
        let b = bytes_of(&f);
        assert_eq!(b.len(), 144);
        assert_eq!(&b[..8], &7u64.to_le_bytes());
        assert_eq!(from_bytes::<PoseFrame>(b), Some(f));
        assert_eq!(from_bytes::<PoseFrame>(&b[1..]), None);
        assert_eq!(from_bytes::<HazardFlags>(b), None);
        let h = HazardFlags { seq: 1, level: 2, ..HazardFlags::default() };
        assert_eq!(from_bytes::<HazardFlags>(bytes_of(&h)), Some(h));
        assert_eq!(bytes_of(&h).len(), 112);
    }
}
