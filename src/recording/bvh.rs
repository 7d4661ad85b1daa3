//! BVH (not yet built).
use std::path::Path;
use super::{LoadOptions, Recording, RecordingError};
/// Read a BVH file.
pub fn read(path: &Path, _o: &LoadOptions) -> Result<Recording, RecordingError> {
    Err(RecordingError::invalid(path, "BVH reading is not built yet"))
}
