//! A Linux PM QoS CPU wake-up latency request (`/dev/cpu_dma_latency`), held while a
//! [`CpuLatencyRequest`] lives.
//!
//! Between two 60 Hz frames the sidecar's core idles; on a virtual machine the idle vCPU halts,
//! and waking it costs the frame both the wake-up itself and a slower first pass through the
//! pipeline (`docs/latency.md`, "2026-12-14, later": 17 µs back to back, ≈ 60 µs after a
//! halt). Writing a latency bound to `/dev/cpu_dma_latency` and keeping the file open tells the
//! kernel's cpuidle governor not to enter idle states slower to leave than that bound; at 0 µs
//! the idle CPUs poll instead of halting. The effect is system-wide and costs power (and, on a
//! VM, the host's CPU time): it is for a dedicated robot-cell computer, and off unless asked
//! for (`cpu_latency_us` in the sidecar's config, `--cpu-latency-us` of `forewarn run` and
//! `forewarn latency`). Closing the file (dropping the request) restores the default.
//!
//! Input → output: a bound in µs → an open request. Called once at start. Needs write access
//! to the device (root, or a udev rule); without it the start fails with
//! [`PmQosError::Open`], naming the device and the cause.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The kernel's CPU latency QoS device.
pub const CPU_LATENCY_DEVICE: &str = "/dev/cpu_dma_latency";

/// Largest bound accepted, µs (the kernel takes up to 2·10⁹; beyond a second there is no point).
pub const MAX_CPU_LATENCY_US: u32 = 1_000_000;

/// A request could not be made.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PmQosError {
    /// The device could not be opened for writing.
    #[error(
        "cannot request a CPU wake-up latency of {us} µs: opening {path} for writing failed: {source} \
         (it needs root or a udev rule granting write access; leave `cpu_latency_us` unset to run without it)"
    )]
    Open {
        /// The device.
        path: PathBuf,
        /// The bound asked for, µs.
        us: u32,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Writing the bound failed.
    #[error("cannot request a CPU wake-up latency of {us} µs: writing to {path} failed: {source}")]
    Write {
        /// The device.
        path: PathBuf,
        /// The bound asked for, µs.
        us: u32,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The bound is out of range.
    #[error("CPU wake-up latency {us} µs is out of range (0..={MAX_CPU_LATENCY_US})")]
    Range {
        /// The bound asked for, µs.
        us: u32,
    },
}

/// An open PM QoS CPU latency request; the bound holds until it is dropped.
#[derive(Debug)]
pub struct CpuLatencyRequest {
    _file: File,
    us: u32,
    path: PathBuf,
}

impl CpuLatencyRequest {
    /// Requests a wake-up latency of at most `us` µs through [`CPU_LATENCY_DEVICE`].
    ///
    /// # Errors
    /// See [`CpuLatencyRequest::hold_at`].
    pub fn hold(us: u32) -> Result<Self, PmQosError> {
        Self::hold_at(Path::new(CPU_LATENCY_DEVICE), us)
    }

    /// Requests a wake-up latency of at most `us` µs through the device at `path` (the value as
    /// a native-endian 32-bit integer, as the kernel reads it).
    ///
    /// # Errors
    /// [`PmQosError::Range`] above [`MAX_CPU_LATENCY_US`], [`PmQosError::Open`] without write
    /// access, [`PmQosError::Write`] if the device refuses the value.
    pub fn hold_at(path: &Path, us: u32) -> Result<Self, PmQosError> {
        if us > MAX_CPU_LATENCY_US {
            return Err(PmQosError::Range { us });
        }
        let mut file = OpenOptions::new().write(true).open(path).map_err(|source| PmQosError::Open {
            path: path.to_path_buf(),
            us,
            source,
        })?;
        let v = us as i32;
        file.write_all(&v.to_ne_bytes()).map_err(|source| PmQosError::Write { path: path.to_path_buf(), us, source })?;
        Ok(Self { _file: file, us, path: path.to_path_buf() })
    }

    /// The bound held, µs.
    pub fn micros(&self) -> u32 {
        self.us
    }

    /// The device it was made through.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("forewarn-pmqos-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn the_bound_is_written_as_the_kernel_reads_it() {
        let dir = scratch("write");
        let path = dir.join("cpu_dma_latency");
        std::fs::write(&path, b"").unwrap();
        let r = CpuLatencyRequest::hold_at(&path, 20).unwrap();
        assert_eq!((r.micros(), r.path()), (20, path.as_path()));
        assert_eq!(std::fs::read(&path).unwrap(), 20i32.to_ne_bytes());
        drop(r);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn refusals_name_the_device_the_bound_and_what_to_do() {
        let dir = scratch("refuse");
        let missing = dir.join("no-such-device");
        let e = CpuLatencyRequest::hold_at(&missing, 0).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, PmQosError::Open { us: 0, .. }), "{e:?}");
        assert!(msg.contains("no-such-device") && msg.contains("0 µs") && msg.contains("cpu_latency_us"), "{msg}");
        let e = CpuLatencyRequest::hold_at(&missing, MAX_CPU_LATENCY_US + 1).unwrap_err();
        assert!(matches!(e, PmQosError::Range { .. }), "{e:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
