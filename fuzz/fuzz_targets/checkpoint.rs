//! The checkpoint reader whole: zip records, the pickle machine, then each tensor's view
//! arithmetic (sizes, strides, offsets against its storage) and materialisation.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = mofusion_export::checkpoint::parse(data, false, None);
});
