//! The model-file loader on arbitrary bytes (every check before `Model::validate` and after).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = forewarn::model_file::header_of(data);
    let _ = forewarn::model_file::from_bytes(data);
});
