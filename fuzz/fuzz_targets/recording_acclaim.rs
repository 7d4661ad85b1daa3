//! The Acclaim ASF and AMC parsers on arbitrary bytes. The input is split at the first NUL:
//! the part before is an ASF skeleton, the part after an AMC motion for it (when the skeleton
//! parsed; otherwise the bundled-test skeleton is not available and only the ASF is tried).
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let (asf, amc) = match data.iter().position(|&b| b == 0) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &[][..]),
    };
    if let Ok(skel) = forewarn::recording::asf::parse_asf(asf, Path::new("fuzz.asf")) {
        let _ = forewarn::recording::asf::to_recording(amc, Path::new("fuzz.amc"), &skel, None);
    }
});
