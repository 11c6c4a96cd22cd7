//! `prompt-bank`: store the text-encoder features of a list of prompts in a model file, so a
//! device with no text encoder can still be told `--prompt "walk happily"`.

use mofusion_runtime::model::prompt_tensor;
use mofusion_runtime::model::text_encoder::TextModel;
use mofusion_runtime::{Model, Threaded};
use safetensors::tensor::TensorView;
use safetensors::SafeTensors;
use std::collections::HashMap;

/// Prompts of a text file: one a line, blank lines skipped; refused when the file is not UTF-8,
/// holds no prompt, or names one twice.
pub fn read_prompts(bytes: &[u8]) -> Result<Vec<String>, String> {
    let text = std::str::from_utf8(bytes).map_err(|e| format!("the prompt file is not UTF-8 text ({e})"))?;
    let mut prompts: Vec<String> = Vec::new();
    let mut seen = std::collections::HashSet::new();
    for line in text.lines().map(str::trim).filter(|l| !l.is_empty()) {
        if !seen.insert(line) {
            return Err(format!("prompt `{line}` is listed twice"));
        }
        prompts.push(line.to_string());
    }
    if prompts.is_empty() {
        return Err("the prompt file holds no prompt".into());
    }
    Ok(prompts)
}

/// The model file `model` with a prompt bank of `prompts` encoded by `text` (any bank it had
/// is replaced). Returns the new file's bytes and, per prompt, whether it was truncated.
pub fn add_prompt_bank(model: &[u8], text: &TextModel, prompts: &[String]) -> Result<(Vec<u8>, Vec<bool>), String> {
    let parsed = Model::from_bytes(model).map_err(|e| e.to_string())?;
    let mut config = parsed.config.clone();
    if parsed.core_config().conditioning.kind != mofusion_core::Conditioning::Text {
        return Err("the model is not conditioned on text".into());
    }
    let width = text.core_config().width;
    if config.core.conditioning.input_dim != width {
        return Err(format!(
            "the model takes text features of width {}, the encoder gives {width}",
            config.core.conditioning.input_dim
        ));
    }
    let mut features = Vec::new();
    let mut truncated = Vec::new();
    for p in prompts {
        let (f, n, cut) = text.encode_text(Threaded::global(), p).map_err(|e| format!("prompt `{p}`: {e}"))?;
        features.push((f, n));
        truncated.push(cut);
    }
    let st = SafeTensors::deserialize(model).map_err(|e| e.to_string())?;
    let mut views: Vec<(String, TensorView)> =
        st.tensors().into_iter().filter(|(n, _)| !n.starts_with("prompt_bank.")).collect();
    let bytes: Vec<Vec<u8>> = features.iter().map(|(f, _)| f.iter().flat_map(|x| x.to_le_bytes()).collect()).collect();
    for (i, ((_, n), b)) in features.iter().zip(&bytes).enumerate() {
        let view = TensorView::new(safetensors::Dtype::F32, vec![*n, width], b).map_err(|e| e.to_string())?;
        views.push((prompt_tensor(i), view));
    }
    config.file.prompts = prompts.to_vec();
    let metadata = HashMap::from([("config".to_string(), config.to_json())]);
    let out = safetensors::serialize(views, Some(metadata)).map_err(|e| e.to_string())?;
    Model::from_bytes(&out).map_err(|e| format!("the written model does not load: {e}"))?;
    Ok((out, truncated))
}
