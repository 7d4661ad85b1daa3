//! The forewarn CSV recording parser on arbitrary bytes: an error or a recording, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = forewarn::recording::csv::parse(data, std::path::Path::new("fuzz.csv"));
});
