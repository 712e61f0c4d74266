#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Err(defect) = semmap::fuzz::run("saved_map", data) {
        panic!("{defect}");
    }
});
