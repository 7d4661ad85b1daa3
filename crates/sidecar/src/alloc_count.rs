//! The heap-allocation counter: the system allocator behind counters, for the programs that
//! report or assert allocations per frame. One type, installed only where something counts:
//! the `forewarn` binary (`forewarn run` logs its whole process's allocations per frame,
//! `forewarn latency` reports them, `--restart N` reads them from `forewarn run`'s log) and the
//! allocation tests (`tests/no_alloc.rs`, the one test binary that holds them all) each declare
//!
//! ```ignore
//! #[global_allocator]
//! static GLOBAL: forewarn::alloc_count::CountingAlloc = forewarn::alloc_count::CountingAlloc;
//! ```
//!
//! The library itself installs nothing, so the benches and the other test binaries run on the
//! plain system allocator. Without the counter installed every figure here stays 0
//! ([`installed`] says which).
//!
//! Input → output: every allocation, reallocation and deallocation of the process → two sets of
//! [`Counts`]: the whole process ([`process`], relaxed atomics) and the calling thread
//! ([`thread`], a thread-local: a test that counts its own thread is not disturbed by the
//! harness's other threads).
//!
//! # Cost
//! Per allocation: one relaxed atomic add per process counter and one thread-local update, on
//! top of the system allocator. Reading the counters costs a few loads.
#![allow(unsafe_code)]

use core::sync::atomic::{AtomicU64, Ordering};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// Allocation counts since the process (or the thread) started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Allocations, zeroed allocations and reallocations.
    pub allocations: u64,
    /// Deallocations.
    pub deallocations: u64,
    /// Bytes asked for by the allocations and reallocations (a reallocation counts its new size).
    pub bytes: u64,
}

impl Counts {
    /// `self − earlier`, field by field (saturating): what happened between two readings.
    pub fn since(&self, earlier: &Counts) -> Counts {
        Counts {
            allocations: self.allocations.saturating_sub(earlier.allocations),
            deallocations: self.deallocations.saturating_sub(earlier.deallocations),
            bytes: self.bytes.saturating_sub(earlier.bytes),
        }
    }
}

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
static DEALLOCATIONS: AtomicU64 = AtomicU64::new(0);
static BYTES: AtomicU64 = AtomicU64::new(0);

thread_local! {
    // Const-initialised and without destructors, so that the allocator may touch them at any
    // time, also while a thread shuts down (`try_with` then simply skips the count).
    static T_ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    static T_DEALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    static T_BYTES: Cell<u64> = const { Cell::new(0) };
}

fn bump(c: &'static std::thread::LocalKey<Cell<u64>>, by: u64) {
    let _ = c.try_with(|v| v.set(v.get().wrapping_add(by)));
}

fn count_alloc(size: usize) {
    let size = size as u64;
    ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    BYTES.fetch_add(size, Ordering::Relaxed);
    bump(&T_ALLOCATIONS, 1);
    bump(&T_BYTES, size);
}

/// The system allocator, counting. Install it with `#[global_allocator]` in a binary or test
/// that reads [`process`] or [`thread`].
#[derive(Debug, Clone, Copy, Default)]
pub struct CountingAlloc;

// SAFETY: every call is forwarded unchanged to the system allocator, with the caller's
// arguments; the counting touches only atomics and const-initialised thread-locals, which
// never allocate.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_alloc(layout.size());
        // SAFETY: the caller's contract for `GlobalAlloc::alloc` is passed on unchanged.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count_alloc(layout.size());
        // SAFETY: as for `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count_alloc(new_size);
        // SAFETY: `ptr` was allocated by this allocator, i.e. by `System`, with `layout`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        DEALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        bump(&T_DEALLOCATIONS, 1);
        // SAFETY: `ptr` was allocated by this allocator, i.e. by `System`, with `layout`.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// The whole process's counts so far.
pub fn process() -> Counts {
    Counts {
        allocations: ALLOCATIONS.load(Ordering::Relaxed),
        deallocations: DEALLOCATIONS.load(Ordering::Relaxed),
        bytes: BYTES.load(Ordering::Relaxed),
    }
}

/// The calling thread's counts so far.
pub fn thread() -> Counts {
    Counts {
        allocations: T_ALLOCATIONS.try_with(Cell::get).unwrap_or(0),
        deallocations: T_DEALLOCATIONS.try_with(Cell::get).unwrap_or(0),
        bytes: T_BYTES.try_with(Cell::get).unwrap_or(0),
    }
}

/// True when [`CountingAlloc`] is this process's global allocator (it has counted something:
/// every Rust program allocates before it can ask).
pub fn installed() -> bool {
    ALLOCATIONS.load(Ordering::Relaxed) > 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn since_subtracts_field_by_field_and_saturates() {
        let a = Counts { allocations: 5, deallocations: 3, bytes: 100 };
        let b = Counts { allocations: 7, deallocations: 3, bytes: 164 };
        assert_eq!(b.since(&a), Counts { allocations: 2, deallocations: 0, bytes: 64 });
        assert_eq!(a.since(&b), Counts::default());
    }

    #[test]
    fn the_library_test_binary_runs_without_the_counter() {
        // Nothing in the library installs it; only the binaries that count do.
        assert!(!installed());
        let _v = std::hint::black_box(Vec::<u8>::with_capacity(64));
        assert_eq!(process(), Counts::default());
    }
}
