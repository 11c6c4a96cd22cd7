//! Tokenizer files as read from disk: a gzip stream inflated under the 16 MB cap, then UTF-8.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = mofusion_export::text_encoder::tokenizer_text(data);
});
