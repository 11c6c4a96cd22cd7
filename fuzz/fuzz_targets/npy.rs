//! The `.npy` reader.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = mofusion_runtime::io::npy::decode(data);
});
