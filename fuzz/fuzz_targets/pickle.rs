//! The checkpoint reader's pickle machine.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = mofusion_export::pickle::load(data);
});
