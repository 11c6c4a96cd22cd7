//! The text-encoder file loader (safetensors + config + its tokenizer data), then tokenising
//! and encoding a sentence with whatever loaded.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Ok(m) = mofusion_runtime::model::text_encoder::TextModel::from_bytes(data) {
        let _ = m.encode_text(&mofusion_core::Scalar, "a person walks & waves, café style");
    }
});
