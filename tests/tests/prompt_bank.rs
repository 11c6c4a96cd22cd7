//! Text on the device: a text-encoder file with its tokenizer encodes a prompt; the prompt
//! bank stores those features in a model file, and generation takes a prompt by name.

use mofusion_core::text::TextArch;
use mofusion_export::checkpoint;
use mofusion_export::convert::WeightType;
use mofusion_export::prompt_bank::{add_prompt_bank, read_prompts};
use mofusion_export::text_encoder::convert_text;
use mofusion_runtime::model::text_encoder::{TextError, TextModel};
use mofusion_runtime::{Condition, Generator, GeneratorOptions, Model, Request, Threaded};
use mofusion_tests::{reference_dir, RawFile};
use safetensors::tensor::Dtype;
use std::path::Path;

fn text_dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("data/text")
}

/// The tiny random BERT (vocabulary 1000) with the first 1000 lines of MiniLM's vocab.txt.
fn tiny_encoder() -> TextModel {
    let vocab: String = std::fs::read_to_string(text_dir().join("minilm-vocab.txt"))
        .unwrap()
        .split_inclusive('\n')
        .take(1000)
        .collect();
    let ck = checkpoint::read(&text_dir().join("tiny-bert.safetensors"), None).unwrap();
    let done = convert_text(&ck, TextArch::Bert, 4, Some(1e-12), WeightType::F32, Some(&vocab)).unwrap();
    TextModel::from_bytes(&done.bytes).unwrap()
}

/// The committed tiny text model with its context projection resized to 64-wide features.
fn tiny_text_model_64() -> Vec<u8> {
    let mut raw = RawFile::read(&reference_dir().join("tiny-text.safetensors"));
    let mut cfg = raw.config();
    cfg["conditioning"]["input_dim"] = 64.into();
    raw.set_config(&cfg);
    let w: Vec<u8> = (0..16 * 64).flat_map(|i| (((i % 17) as f32 - 8.0) / 40.0).to_le_bytes()).collect();
    raw.tensors.insert("context_embed.0.weight".into(), (Dtype::F32, vec![16, 64], w));
    raw.to_bytes()
}

#[test]
fn prompts_are_encoded_stored_and_used_by_name() {
    let enc = tiny_encoder();
    let prompts = read_prompts("walk happily\n\na person waves\n".as_bytes()).unwrap();
    let (bytes, cut) = add_prompt_bank(&tiny_text_model_64(), &enc, &prompts).unwrap();
    assert_eq!(cut, vec![false, false]);
    let model = Model::from_bytes(&bytes).unwrap();
    assert_eq!(model.config.file.prompts, prompts);
    // the bank holds exactly what the encoder gives on the device
    let (features, tokens) = model.prompt("walk happily").unwrap();
    let (direct, n, _) = enc.encode_text(Threaded::global(), "walk happily").unwrap();
    assert_eq!((features, tokens), (&direct[..], n));
    let mut g = Generator::new(&model, Threaded::global(), GeneratorOptions::default()).unwrap();
    let mut req = Request::new(40);
    req.method = mofusion_core::Method::Ddim { steps: 5, eta: 0.0, spacing: mofusion_core::Spacing::Trailing };
    req.guidance = 2.0;
    req.condition = Condition::Text { features, tokens, mask: None };
    let m = g.generate(&req).unwrap();
    assert!(m.positions.iter().all(|v| v.is_finite()));
    assert_eq!(
        model.prompt("run").unwrap_err().to_string(),
        "unknown prompt `run`; the prompt bank holds: walk happily, a person waves"
    );
}

#[test]
fn bad_text_is_refused() {
    assert!(read_prompts(&[0x66, 0xff, 0x0a]).unwrap_err().starts_with("the prompt file is not UTF-8 text"));
    assert_eq!(read_prompts(b"\n  \n").unwrap_err(), "the prompt file holds no prompt");
    assert_eq!(read_prompts(b"jump\njump\n").unwrap_err(), "prompt `jump` is listed twice");
    let enc = tiny_encoder();
    assert_eq!(enc.encode_text(Threaded::global(), "").unwrap_err(), TextError::Empty);
    assert_eq!(enc.encode_text(Threaded::global(), " \t\u{200b} ").unwrap_err(), TextError::Empty);
    let bank = Model::load(reference_dir().join("tiny-text.safetensors")).unwrap();
    let e = bank.prompt("walk").unwrap_err();
    assert!(e.known.is_empty());
    assert_eq!(e.to_string(), "unknown prompt `walk`: this model file has no prompt bank");
    // a long text is cut at the encoder's limit (64 positions here) and says so
    let long = "dance ".repeat(100);
    let (_, n, cut) = enc.encode_text(Threaded::global(), &long).unwrap();
    assert_eq!((n, cut), (64, true));
}
