//! The model-file loader (the core's safetensors and config reader, then every check).
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = mofusion_runtime::Model::from_bytes(data);
});
