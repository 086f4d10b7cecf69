//! Fuzz target `light_programs`: the logic lives in fuzz/src/lib.rs (shared with tests/hardening.rs).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    citra_fuzz::light_programs_target(data);
});
