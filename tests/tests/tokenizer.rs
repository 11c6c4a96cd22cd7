//! WordPiece against Hugging Face `tokenizers` with all-MiniLM-L6-v2's tokenizer.json
//! (`export/python/dump_tokens.py`): 60 sentences with accents, punctuation, numbers,
//! unknown words, scripts, control characters and a 600-word input truncated at 512 ids.

use mofusion_core::text::{Vocab, WordPiece};
use std::path::Path;

#[test]
fn wordpiece_matches_the_minilm_tokenizer_on_60_sentences() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/text");
    let vocab_text = std::fs::read_to_string(dir.join("minilm-vocab.txt")).unwrap();
    let mut index = vec![0u64; Vocab::size(&vocab_text)];
    let wp = WordPiece::new(Vocab::new(&vocab_text, &mut index).unwrap());
    let cases: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("wordpiece.json")).unwrap()).unwrap();
    let cases = cases["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 60);
    let mut ids = vec![0u32; 512];
    let mut failures = Vec::new();
    for case in cases {
        let text = case["text"].as_str().unwrap();
        let want: Vec<u32> = case["ids"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as u32).collect();
        let e = wp.encode(text, &mut ids).unwrap();
        if ids[..e.len] != want[..] {
            failures.push(format!("{text:?}:\n  ours   {:?}\n  theirs {want:?}", &ids[..e.len]));
        }
        assert_eq!(e.truncated, want.len() == 512 && text.len() > 2000, "{text:?}");
    }
    assert!(failures.is_empty(), "{} of {} differ:\n{}", failures.len(), cases.len(), failures.join("\n"));
}

#[test]
fn clip_bpe_matches_open_clip_on_69_sentences() {
    use mofusion_core::text::bpe::CLIP_MERGES;
    use mofusion_core::text::{Bpe, Merges};
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/text");
    let merges = std::fs::read_to_string(dir.join("clip-merges.txt")).unwrap();
    let (mut by_pair, mut by_token) = (vec![0u64; CLIP_MERGES], vec![0u64; CLIP_MERGES]);
    let bpe = Bpe::new(Merges::new(&merges, &mut by_pair, &mut by_token).unwrap());
    let cases: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("clip-bpe.json")).unwrap()).unwrap();
    let cases = cases["cases"].as_array().unwrap();
    // every case `dump_clip_tokens.py` wrote: an emptied file must not pass
    assert_eq!(cases.len(), 69);
    let mut ids = vec![0u32; 77];
    let mut failures = Vec::new();
    for case in cases {
        let text = case["text"].as_str().unwrap();
        let want: Vec<u32> = case["ids"].as_array().unwrap().iter().map(|v| v.as_u64().unwrap() as u32).collect();
        match bpe.encode(text, &mut ids) {
            Ok(e) if ids[..e.len] == want[..] => {}
            Ok(e) => failures.push(format!("{text:?}:\n  ours   {:?}\n  theirs {want:?}", &ids[..e.len])),
            Err(e) => failures.push(format!("{text:?}: {e}")),
        }
    }
    assert!(failures.is_empty(), "{} of {} differ:\n{}", failures.len(), cases.len(), failures.join("\n"));
}
