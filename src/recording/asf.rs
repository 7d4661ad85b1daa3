//! Acclaim ASF/AMC (not yet built).
use std::path::Path;
use super::{Recording, RecordingError};
/// Load an AMC clip.
pub fn load_amc(path: &Path, _asf: Option<&Path>, _rate: Option<f64>) -> Result<Recording, RecordingError> {
    Err(RecordingError::invalid(path, "AMC reading is not built yet"))
}
