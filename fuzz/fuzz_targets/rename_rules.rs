//! The checkpoint rename-rule reader, and the rules applied to the names of a conversion.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(rules) = mofusion_export::convert::parse_rules(text) {
            for name in ["time_mlp.1.weight", "downs.0.0.blocks.0.block.weight", "a"] {
                let _ = mofusion_export::convert::rename(name, &rules);
            }
        }
    }
});
