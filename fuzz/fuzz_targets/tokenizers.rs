//! Both tokenizers (MiniLM's WordPiece, CLIP's BPE) on any text.
#![no_main]
use mofusion_core::text::bpe::CLIP_MERGES;
use mofusion_core::text::{Bpe, Merges, Vocab, WordPiece};
use std::sync::OnceLock;

static VOCAB: &str = include_str!("../../tests/data/text/minilm-vocab.txt");
static MERGES: &str = include_str!("../../tests/data/text/clip-merges.txt");

struct Tables {
    index: Vec<u64>,
    by_pair: Vec<u64>,
    by_token: Vec<u64>,
}

fn tables() -> &'static Tables {
    static T: OnceLock<Tables> = OnceLock::new();
    T.get_or_init(|| {
        let mut t =
            Tables { index: vec![0; Vocab::size(VOCAB)], by_pair: vec![0; CLIP_MERGES], by_token: vec![0; CLIP_MERGES] };
        Vocab::new(VOCAB, &mut t.index).unwrap();
        Merges::new(MERGES, &mut t.by_pair, &mut t.by_token).unwrap();
        t
    })
}

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let t = tables();
    let (mut index, mut by_pair, mut by_token) = (t.index.clone(), t.by_pair.clone(), t.by_token.clone());
    let wp = WordPiece::new(Vocab::new(VOCAB, &mut index).unwrap());
    let bpe = Bpe::new(Merges::new(MERGES, &mut by_pair, &mut by_token).unwrap());
    let text = String::from_utf8_lossy(data);
    let mut ids = [0u32; 77];
    let _ = wp.encode(&text, &mut ids);
    let _ = bpe.encode(&text, &mut ids);
});
