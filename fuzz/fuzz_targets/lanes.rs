//! Fuzz target `lanes`: the logic lives in fuzz/src/lib.rs (shared with tests/hardening.rs).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    citra_fuzz::lanes_target(data);
});
