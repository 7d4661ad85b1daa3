//! Byte-level line reading shared by the text readers: files are read as bytes and decoded as
//! Latin-1 (every byte is one char, so no input fails to decode), lines split on `\n` with a
//! trailing `\r` trimmed. Line numbers are 1-based.

use std::path::Path;

use super::RecordingError;

/// Decode bytes as Latin-1.
pub(crate) fn latin1(bytes: &[u8]) -> String {
    bytes.iter().map(|&b| b as char).collect()
}

/// Lines with 1-based numbers, `\r` trimmed.
pub(crate) fn numbered_lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    text.split('\n').enumerate().map(|(i, l)| (i + 1, l.strip_suffix('\r').unwrap_or(l)))
}

/// Parse a finite f64 or give a parse error naming what was expected.
pub(crate) fn parse_f64(path: &Path, line: usize, what: &str, tok: &str) -> Result<f64, RecordingError> {
    match tok.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(RecordingError::parse(path, line, format!("a finite number for {what}"), tok)),
    }
}
