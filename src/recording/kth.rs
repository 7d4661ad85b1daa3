//! KTH handover folders (not yet built).
use std::path::Path;
use super::{Recording, RecordingError};
/// Read a KTH folder.
pub fn read_folder(path: &Path, _rate: Option<f64>) -> Result<Recording, RecordingError> {
    Err(RecordingError::invalid(path, "KTH reading is not built yet"))
}
