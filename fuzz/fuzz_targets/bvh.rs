//! The BVH reader.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = mofusion_runtime::io::bvh::parse(&String::from_utf8_lossy(data));
});
