//! Every parser of outside bytes against mutants of valid inputs (bit flips, truncations,
//! overwritten length fields, duplicated and inserted runs): each must return (Ok or a typed
//! error) without a panic, a hang or an abort. Deterministic (a fixed xorshift seed), so a
//! failure reproduces; a crashing input is written to `target/mutation-crashes/` to be kept as
//! a regression input. `MOFUSION_MUTANTS` sets the mutants per seed (default 200).

use mofusion_core::text::bpe::CLIP_MERGES;
use mofusion_core::text::{Bpe, Merges, Vocab, WordPiece};
use mofusion_runtime::io::{audio, bvh, npy};
use mofusion_runtime::Model;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// One to four mutations of `seed`.
fn mutate(seed: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut b = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        if b.is_empty() {
            b.push(rng.next() as u8);
            continue;
        }
        let at = rng.below(b.len());
        match rng.below(7) {
            0 => b[at] ^= 1 << rng.below(8),
            1 => b[at] = [0x00, 0xff, 0x80, 0x7f, b'{', b'"', b'\n'][rng.below(7)],
            2 => b.truncate(at),
            3 => {
                // a length field made huge or zero
                let v: u64 = [u64::MAX, 1 << 40, 1 << 31, 0, 0x8000_0000_0000][rng.below(5)];
                let end = (at + 8).min(b.len());
                let bytes = v.to_le_bytes();
                b[at..end].copy_from_slice(&bytes[..end - at]);
            }
            4 => {
                let len = rng.below(64).min(b.len() - at);
                let run: Vec<u8> = b[at..at + len].to_vec();
                for _ in 0..1 + rng.below(8) {
                    b.splice(at..at, run.iter().copied());
                }
            }
            5 => {
                let junk: Vec<u8> = (0..1 + rng.below(16)).map(|_| rng.next() as u8).collect();
                b.splice(at..at, junk);
            }
            _ => {
                let len = rng.below(32).min(b.len() - at);
                b.drain(at..at + len);
            }
        }
    }
    b
}

fn data(rel: &str) -> Vec<u8> {
    std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

fn mutants() -> usize {
    std::env::var("MOFUSION_MUTANTS").ok().and_then(|v| v.parse().ok()).unwrap_or(200)
}

/// Run `parse` on `mutants()` mutants of `seed`; returns how many it accepted.
fn campaign(name: &str, seed: &[u8], parse: &dyn Fn(&[u8])) -> usize {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15 ^ name.len() as u64 ^ seed.len() as u64);
    let crashes = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/mutation-crashes");
    let mut slowest = Duration::ZERO;
    let n = mutants();
    let mut failures = Vec::new();
    for i in 0..n {
        let m = mutate(seed, &mut rng);
        let t0 = Instant::now();
        let r = catch_unwind(AssertUnwindSafe(|| parse(&m)));
        slowest = slowest.max(t0.elapsed());
        if r.is_err() || t0.elapsed() > Duration::from_secs(5) {
            std::fs::create_dir_all(&crashes).unwrap();
            let path = crashes.join(format!("{name}-{i}.bin"));
            std::fs::write(&path, &m).unwrap();
            failures.push(format!(
                "{name} mutant {i}: {} (saved to {})",
                if r.is_err() { "panic" } else { "over 5 s" },
                path.display()
            ));
        }
    }
    println!("{name}: {n} mutants, slowest {:.1} ms", slowest.as_secs_f64() * 1e3);
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    n
}

#[test]
fn model_files() {
    campaign("model", &data("data/reference/tiny-text.safetensors"), &|b| {
        let _ = Model::from_bytes(b);
    });
}

#[test]
fn checkpoints_and_pickles() {
    let zip_bytes = data("data/checkpoints/plain.pt");
    let dir = std::env::temp_dir().join(format!("mofusion-mutants-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("m.pt");
    campaign("checkpoint", &zip_bytes, &|b| {
        std::fs::write(&path, b).unwrap();
        let _ = mofusion_export::checkpoint::read(&path, None);
    });
    // the pickle inside, mutated directly (the zip's checksums would stop most mutants)
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(&zip_bytes)).unwrap();
    let name = (0..zip.len())
        .filter_map(|i| zip.name_for_index(i).and_then(|n| n.ok()).map(|n| n.to_string()))
        .find(|n| n.ends_with("data.pkl"))
        .unwrap();
    let mut pkl = Vec::new();
    std::io::Read::read_to_end(&mut zip.by_name(&name).unwrap(), &mut pkl).unwrap();
    campaign("pickle", &pkl, &|b| {
        let _ = mofusion_export::pickle::load(b);
    });
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bvh_and_npy() {
    campaign("bvh", &data("data/bvh/orders.bvh"), &|b| {
        let _ = bvh::parse(&String::from_utf8_lossy(b));
    });
    campaign("npy", &data("data/bvh/orders-positions.npy"), &|b| {
        let _ = npy::decode(b);
    });
}

#[test]
fn audio_files() {
    for (file, ext) in [
        ("click.wav", "wav"),
        ("click-adpcm.wav", "wav"),
        ("tone-44k.mp3", "mp3"),
        ("tone-44k.ogg", "ogg"),
        ("tone-44k.flac", "flac"),
    ] {
        campaign(file, &data(&format!("data/audio-files/{file}")), &|b| {
            if let Ok(a) = audio::decode(b.to_vec(), Some(ext)) {
                let _ = audio::log_mel(&a, mofusion_core::audio::MelConfig::MOFUSION);
            }
        });
    }
}

#[test]
fn tokenizers() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/text");
    let vocab_text = std::fs::read_to_string(dir.join("minilm-vocab.txt")).unwrap();
    let mut index = vec![0u64; Vocab::size(&vocab_text)];
    let wp = WordPiece::new(Vocab::new(&vocab_text, &mut index).unwrap());
    let merges = std::fs::read_to_string(dir.join("clip-merges.txt")).unwrap();
    let (mut by_pair, mut by_token) = (vec![0u64; CLIP_MERGES], vec![0u64; CLIP_MERGES]);
    let bpe = Bpe::new(Merges::new(&merges, &mut by_pair, &mut by_token).unwrap());
    let seed = "dance to rock & roll, café style — ＦＵＬＬ &amp; ﬁnal 12345 it's \u{1F600} naïve";
    campaign("tokenizers", seed.as_bytes(), &|b| {
        let text = String::from_utf8_lossy(b);
        let mut ids = vec![0u32; 77];
        let _ = wp.encode(&text, &mut ids);
        let _ = bpe.encode(&text, &mut ids);
    });
}

#[test]
fn text_encoder_files_and_rename_rules() {
    use mofusion_export::convert::{parse_rules, rename, WeightType};
    // a text-encoder file: the tiny BERT with a vocabulary of its embedding's size
    let ck = mofusion_export::checkpoint::read(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("data/text/tiny-bert.safetensors"),
        None,
    )
    .unwrap();
    let rows = ck.tensors["embeddings.word_embeddings.weight"].shape[0];
    let vocab: Vec<String> = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", "a", "person", "walk", "##s"]
        .iter()
        .map(|s| s.to_string())
        .chain((9..rows).map(|i| format!("t{i}")))
        .collect();
    let file = mofusion_export::text_encoder::convert_text(
        &ck,
        mofusion_core::text::TextArch::Bert,
        4,
        Some(1e-12),
        WeightType::F32,
        Some(&vocab.join("\n")),
    )
    .unwrap();
    campaign("text-encoder", &file.bytes, &|b| {
        if let Ok(m) = mofusion_runtime::model::text_encoder::TextModel::from_bytes(b) {
            let _ = m.encode_text(&mofusion_core::Scalar, "a person walks");
        }
    });
    campaign("rename-rules", b"# from the training repo\nnet.unet. -> \nmid.attn -> mid_attn\n. -> ..\n", &|b| {
        if let Ok(rules) = std::str::from_utf8(b).map_err(|_| ()).and_then(|t| parse_rules(t).map_err(|_| ())) {
            let _ = rename("net.unet.mid.attn.to_q.weight", &rules);
        }
    });
}
