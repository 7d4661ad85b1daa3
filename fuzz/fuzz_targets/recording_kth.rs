//! The KTH handover segment parser on arbitrary bytes.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = forewarn::recording::kth::parse_segment(data, std::path::Path::new("fuzz.csv"));
});
