//! Text-encoder files: safetensors with the encoder's config in `__metadata__["config"]`,
//! tensors named as `mofusion_core::text::encoder` documents (`mofusion-export text-encoder`
//! writes them from a BERT or CLIP checkpoint).

use crate::error::LoadError;
use crate::model::config::{join_json, split_parse};
use crate::model::tensors::{TensorEntry, TensorStore};
use mofusion_core::text::bpe::CLIP_MERGES;
use mofusion_core::text::{Bpe, Merges, TextArch, TextEncoder, TextEncoderConfig, Vocab, WordPiece};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

pub const TEXT_ARCHITECTURE: &str = "mofusion-text-encoder";

/// A text-encoder file's config: its format fields and the core's [`TextEncoderConfig`].
#[derive(Clone, Debug, PartialEq)]
pub struct TextModelConfig {
    pub file: TextFileFields,
    pub core: TextEncoderConfig,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct TextFileFields {
    pub format_version: u32,
    pub architecture: String,
    #[serde(default)]
    pub name: String,
}

impl TextModelConfig {
    pub fn new(core: TextEncoderConfig) -> TextModelConfig {
        let file = TextFileFields { format_version: 1, architecture: TEXT_ARCHITECTURE.into(), name: String::new() };
        TextModelConfig { file, core }
    }

    pub fn from_json(json: &str) -> Result<TextModelConfig, LoadError> {
        let bad = |path: &str, reason: String| LoadError::ConfigJson { path: path.into(), reason };
        let value = serde_json::from_str(json).map_err(|e| bad("(top level)", e.to_string()))?;
        let (file, core): (TextFileFields, TextEncoderConfig) =
            split_parse(value, &["format_version", "architecture", "name"])?;
        if file.architecture != TEXT_ARCHITECTURE {
            return Err(bad("architecture", format!("`{}` is not `{TEXT_ARCHITECTURE}`", file.architecture)));
        }
        if file.format_version != 1 {
            return Err(bad(
                "format_version",
                format!("{} is not supported (this runtime reads 1)", file.format_version),
            ));
        }
        core.validate()?;
        Ok(TextModelConfig { file, core })
    }

    pub fn to_json(&self) -> String {
        join_json(&self.core, &self.file)
    }
}

/// Why a text could not be turned into features.
#[derive(Debug, Clone, PartialEq)]
pub enum TextError {
    /// The text-encoder file carries no tokenizer.
    NoTokenizer,
    /// The text has no words once tokenised.
    Empty,
    /// The stored tokenizer data is broken, or the text cannot be tokenised.
    Tokenizer(mofusion_core::Error),
    /// The encoder refused the tokens.
    Encoder(mofusion_core::Error),
}

impl std::fmt::Display for TextError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TextError::NoTokenizer => write!(f, "this text-encoder file has no tokenizer (convert it with --vocab)"),
            TextError::Empty => write!(f, "the text is empty (no words to encode)"),
            TextError::Tokenizer(e) => write!(f, "tokenizer: {e}"),
            TextError::Encoder(e) => write!(f, "text encoder: {e}"),
        }
    }
}

impl std::error::Error for TextError {}

#[derive(Debug)]
pub struct TextModel {
    pub config: TextModelConfig,
    store: TensorStore,
}

impl TextModel {
    pub fn load(path: impl AsRef<Path>) -> Result<TextModel, LoadError> {
        let path = path.as_ref();
        let bytes = crate::read::read_capped(path, crate::read::MAX_MODEL_BYTES)
            .map_err(|source| LoadError::Io { path: path.to_path_buf(), source })?;
        TextModel::from_bytes(&bytes)
    }

    pub fn from_bytes(bytes: &[u8]) -> Result<TextModel, LoadError> {
        let store = TensorStore::from_bytes(bytes)?;
        let json = store.metadata.get("config").ok_or(LoadError::NoConfig)?;
        let config = TextModelConfig::from_json(json)?;
        let mut src = store.source();
        TextEncoder::load(config.core, &mut src)?;
        if let Some(extra) = store.first_unused(&src.used) {
            return Err(LoadError::UnexpectedTensor { name: extra.to_string() });
        }
        // a WordPiece vocabulary is indexed at 8 bytes a line on every call: no more lines than
        // the embedding has rows (a token past them could not be embedded anyway)
        if let (TextArch::Bert, Some(vocab)) = (config.core.arch, store.metadata.get("tokenizer")) {
            let (lines, rows) = (Vocab::size(vocab), config.core.vocab);
            if lines > rows {
                return Err(LoadError::Format {
                    reason: format!("the tokenizer's vocabulary has {lines} entries, the encoder embeds {rows}"),
                });
            }
        }
        Ok(TextModel { config, store })
    }

    /// The tokeniser's data stored with the encoder (`vocab.txt` for BERT, the BPE merges for
    /// CLIP), if the file has it.
    pub fn tokenizer_text(&self) -> Option<&str> {
        self.store.metadata.get("tokenizer").map(String::as_str)
    }

    /// Token ids of `text`: `[CLS] … [SEP]` (BERT, at most `max_positions`) or
    /// `<start_of_text> … <end_of_text>` (CLIP, at most `max_positions`); and whether the text
    /// was cut at the encoder's limit.
    pub fn tokenize(&self, text: &str) -> Result<(Vec<u32>, bool), TextError> {
        let data = self.tokenizer_text().ok_or(TextError::NoTokenizer)?;
        let mut ids = vec![0u32; self.config.core.max_positions];
        let (len, truncated) = match self.config.core.arch {
            TextArch::Bert => {
                let mut index = vec![0u64; Vocab::size(data)];
                let wp = WordPiece::new(Vocab::new(data, &mut index).map_err(TextError::Tokenizer)?);
                let e = wp.encode(text, &mut ids).map_err(TextError::Tokenizer)?;
                (e.len, e.truncated)
            }
            TextArch::Clip => {
                let (mut a, mut b) = (vec![0u64; CLIP_MERGES], vec![0u64; CLIP_MERGES]);
                let bpe = Bpe::new(Merges::new(data, &mut a, &mut b).map_err(TextError::Tokenizer)?);
                let e = bpe.encode(text, &mut ids).map_err(TextError::Tokenizer)?;
                (e.len, e.truncated)
            }
        };
        if len <= 2 {
            return Err(TextError::Empty);
        }
        ids.truncate(len);
        Ok((ids, truncated))
    }

    /// Token features `[tokens, width]` of `text` and the token count, on `cx`.
    pub fn encode_text(
        &self,
        cx: &dyn mofusion_core::Compute,
        text: &str,
    ) -> Result<(Vec<f32>, usize, bool), TextError> {
        let (ids, truncated) = self.tokenize(text)?;
        let enc = self.encoder()?;
        let mut ws = vec![0.0f32; self.config.core.workspace(ids.len())];
        let mut out = vec![0.0f32; ids.len() * self.config.core.width];
        enc.forward(cx, &ids, ids.len(), &mut ws, &mut out).map_err(TextError::Encoder)?;
        Ok((out, ids.len(), truncated))
    }

    /// (The file was validated at load, so only a core error can come back.)
    pub fn encoder(&self) -> Result<TextEncoder<'_>, TextError> {
        TextEncoder::load(self.config.core, &mut self.store.source()).map_err(TextError::Encoder)
    }

    pub fn core_config(&self) -> &TextEncoderConfig {
        &self.config.core
    }

    pub fn tensors(&self) -> &BTreeMap<String, TensorEntry> {
        &self.store.tensors
    }
}
