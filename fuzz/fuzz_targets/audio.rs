//! Audio decoding (every container the probe knows) and the log-mel of what decodes.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Ok(a) = mofusion_runtime::io::audio::decode(data.to_vec(), None) {
        let _ = mofusion_runtime::io::audio::log_mel(&a, mofusion_core::audio::MelConfig::MOFUSION);
    }
});
