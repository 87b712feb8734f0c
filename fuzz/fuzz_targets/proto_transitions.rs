//! Fuzz target: `roam_tests::decoders::proto_transitions` on libFuzzer's bytes (must never panic).
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = roam_tests::decoders::proto_transitions(data);
});
