//! Both tokenizers (MiniLM's WordPiece, CLIP's BPE) on any text; the tables are built once.
#![no_main]
use mofusion_core::text::bpe::CLIP_MERGES;
use mofusion_core::text::{Bpe, Merges, Vocab, WordPiece};
use std::sync::OnceLock;

static VOCAB: &str = include_str!("../../tests/data/text/minilm-vocab.txt");
static MERGES: &str = include_str!("../../tests/data/text/clip-merges.txt");

fn tokenizers() -> &'static (WordPiece<'static>, Bpe<'static>) {
    static T: OnceLock<(WordPiece<'static>, Bpe<'static>)> = OnceLock::new();
    T.get_or_init(|| {
        let index: &'static mut [u64] = Box::leak(vec![0u64; Vocab::size(VOCAB)].into_boxed_slice());
        let by_pair: &'static mut [u64] = Box::leak(vec![0u64; CLIP_MERGES].into_boxed_slice());
        let by_token: &'static mut [u64] = Box::leak(vec![0u64; CLIP_MERGES].into_boxed_slice());
        let wp = WordPiece::new(Vocab::new(VOCAB, index).unwrap());
        let bpe = Bpe::new(Merges::new(MERGES, by_pair, by_token).unwrap());
        (wp, bpe)
    })
}

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let (wp, bpe) = tokenizers();
    let text = String::from_utf8_lossy(data);
    let mut ids = [0u32; 77];
    let _ = wp.encode(&text, &mut ids);
    let _ = bpe.encode(&text, &mut ids);
});
