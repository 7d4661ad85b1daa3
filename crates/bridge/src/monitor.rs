//! A remote monitor: one cell's hazard flags, bridge status and liveliness, read over zenoh.
//!
//! Input → output: a zenoh client session to a bridge → one line per event on stdout:
//! each `HazardFlags` (`flags person=1 seq=… level=STOP reasons=pose_stale,heartbeat …`),
//! each status (`status {json}`), and the bridge's liveliness (`bridge alive` /
//! `bridge GONE`). Flags that are not exactly a `HazardFlags` (size, type name) are counted
//! and printed as `refused …`, never shown as flags. Called by `forewarn bridge-monitor`.
//!
//! Flags read here are for people watching a cell, never a control input (docs/bridge.md):
//! they have crossed a network, and a robot's control loop reads them from the local
//! iceoryx2 service of its own sidecar.

use std::io::Write;
use std::time::{Duration, Instant};

use forewarn_sidecar::wire::{HazardFlags, Level, reason, type_names};
use zenoh::Wait;

use crate::bridge::{BridgeError, Keys};

/// Decodes a `HazardFlags` sample: exactly its size and its type name, else `None`.
pub fn decode_flags(payload: &[u8], attachment: Option<&[u8]>) -> Option<HazardFlags> {
    if attachment != Some(type_names::HAZARD_FLAGS.as_bytes()) {
        return None;
    }
    crate::wire_bytes::from_bytes(payload)
}

/// The reason bits' names, comma-separated.
pub fn reason_names(bits: u32) -> String {
    let names: Vec<&str> = (0..reason::NAMES.len()).filter(|b| bits & (1 << b) != 0).map(|b| reason::NAMES[b]).collect();
    if names.is_empty() { "-".into() } else { names.join(",") }
}

/// What the monitor saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MonitorSummary {
    /// Flags shown.
    pub flags: u64,
    /// Samples on `P/hazard` refused (size or type name).
    pub refused: u64,
    /// Status messages.
    pub status: u64,
    /// Times the bridge's liveliness token disappeared.
    pub bridge_gone: u64,
}

/// Prints a remote cell's flags until `duration` has passed (or forever with `None`).
///
/// # Errors
/// [`BridgeError`] when the session or a subscription cannot be opened.
pub fn run(
    config: zenoh::Config,
    prefix: &str,
    duration: Option<Duration>,
    out: &mut dyn Write,
) -> Result<MonitorSummary, BridgeError> {
    let zerr = |e: zenoh::Error| BridgeError::Zenoh(e.to_string());
    let keys = Keys::new(prefix);
    let session = zenoh::open(config).wait().map_err(zerr)?;
    let flags = session.declare_subscriber(&keys.hazard).wait().map_err(zerr)?;
    let status = session.declare_subscriber(&keys.status).wait().map_err(zerr)?;
    let alive = session.liveliness().declare_subscriber(&keys.alive).history(true).wait().map_err(zerr)?;
    let until = duration.map(|d| Instant::now() + d);
    let mut summary = MonitorSummary::default();
    let mut seen_alive = false;
    let _ = writeln!(out, "monitor: {} (flags), {} (status), {} (liveliness)", keys.hazard, keys.status, keys.alive);
    while until.is_none_or(|u| Instant::now() < u) {
        let mut idle = true;
        while let Ok(Some(s)) = alive.try_recv() {
            idle = false;
            match s.kind() {
                zenoh::sample::SampleKind::Put => {
                    seen_alive = true;
                    let _ = writeln!(out, "bridge alive ({})", s.key_expr());
                }
                zenoh::sample::SampleKind::Delete => {
                    summary.bridge_gone += 1;
                    let _ = writeln!(out, "bridge GONE ({}): the cell's flags are not reaching this monitor", s.key_expr());
                }
            }
        }
        while let Ok(Some(s)) = flags.try_recv() {
            idle = false;
            let payload = s.payload().to_bytes();
            let att = s.attachment().map(|a| a.to_bytes());
            match decode_flags(&payload, att.as_deref()) {
                Some(f) => {
                    summary.flags += 1;
                    let _ = writeln!(
                        out,
                        "flags person={} seq={} pose_seq={} level={} reasons={} sep={:.3} sp={:.3} speed={:.2}",
                        f.person,
                        f.seq,
                        f.pose_seq,
                        Level::from_u32(f.level).name(),
                        reason_names(f.reasons),
                        f.min_separation_m,
                        f.protective_distance_m,
                        f.speed_scale
                    );
                }
                None => {
                    summary.refused += 1;
                    let _ = writeln!(
                        out,
                        "refused sample on {}: {} bytes, not a {}",
                        s.key_expr(),
                        payload.len(),
                        type_names::HAZARD_FLAGS
                    );
                }
            }
        }
        while let Ok(Some(s)) = status.try_recv() {
            idle = false;
            summary.status += 1;
            let _ = writeln!(out, "status {}", String::from_utf8_lossy(&s.payload().to_bytes()));
        }
        if idle {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    if !seen_alive {
        let _ = writeln!(out, "bridge never seen alive on {}", keys.alive);
    }
    Ok(summary)
}
