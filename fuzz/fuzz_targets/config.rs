//! The TOML config loader and validator on arbitrary text.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(raw) = forewarn::config::RawConfig::from_toml_str(text, "fuzz.toml") {
            let _ = raw.validate();
        }
    }
});
