//! `text-encoder`: a BERT (Hugging Face `BertModel`, e.g. all-MiniLM-L6-v2) or CLIP text tower
//! (open_clip) checkpoint → a text-encoder file, tensors renamed onto
//! `mofusion_core::text::encoder`'s names and the sizes read off the shapes.

use crate::checkpoint::Checkpoint;
use crate::convert::{encode, serialize, ConvertError, Converted, WeightType};
use crate::spec::Spec;
use mofusion_core::tensor::SpecRecorder;
use mofusion_core::text::{TextArch, TextEncoder, TextEncoderConfig};
use mofusion_runtime::model::text_encoder::{TextModel, TextModelConfig};
use std::collections::BTreeMap;

type Tensors = BTreeMap<String, (Vec<usize>, Vec<f32>)>;

fn get<'a>(t: &'a Tensors, name: &str) -> Result<&'a (Vec<usize>, Vec<f32>), ConvertError> {
    t.get(name).ok_or_else(|| ConvertError::MissingTensor(name.to_string()))
}

/// Layers of the checkpoint: one past the largest index of a `PREFIX{i}.` key; a key whose
/// index is beyond the deepest encoder built is named (such an index once wrapped to 0 layers).
fn layers_of(t: &Tensors, prefix: &str) -> Result<usize, ConvertError> {
    let max = mofusion_core::text::encoder::MAX_TEXT_LAYERS;
    let mut layers = 0;
    for k in t.keys() {
        let Some(i) = k.strip_prefix(prefix).and_then(|r| r.split('.').next()).and_then(|i| i.parse::<u128>().ok())
        else {
            continue;
        };
        if i >= max as u128 {
            return Err(ConvertError::Layers(format!(
                "tensor `{k}`: layer {i}, beyond the {max} layers a text encoder may have"
            )));
        }
        layers = layers.max(i as usize + 1);
    }
    Ok(layers)
}

/// The `[rows, cols]` of 2-D tensor `name` (an embedding or a weight), or an error naming it
/// (1-D or scalar embeddings once indexed out of bounds).
fn dims2(t: &Tensors, name: &str) -> Result<[usize; 2], ConvertError> {
    let (shape, _) = get(t, name)?;
    match shape.as_slice() {
        &[r, c] if r > 0 && c > 0 => Ok([r, c]),
        _ => Err(ConvertError::Shape {
            name: name.into(),
            shape: shape.clone(),
            expected: "[rows, columns], both > 0".into(),
        }),
    }
}

/// The sizes read off the shapes (`token` is the token embedding's `[vocab, width]`); the
/// heads are set by the caller.
fn config_of(
    arch: TextArch,
    token: [usize; 2],
    positions: usize,
    layers: usize,
    ffn: usize,
    types: usize,
    eps: f64,
) -> TextEncoderConfig {
    TextEncoderConfig {
        arch,
        vocab: token[0],
        width: token[1],
        layers,
        heads: 0,
        ffn,
        max_positions: positions,
        types,
        eps,
    }
}

/// Hugging Face BERT names → ours.
fn bert(t: &Tensors) -> Result<(Tensors, TextEncoderConfig), ConvertError> {
    let mut out = Tensors::new();
    let mut put = |to: String, from: &str| -> Result<(), ConvertError> {
        out.insert(to, get(t, from)?.clone());
        Ok(())
    };
    put("text.token_embedding.weight".into(), "embeddings.word_embeddings.weight")?;
    put("text.position_embedding.weight".into(), "embeddings.position_embeddings.weight")?;
    put("text.type_embedding.weight".into(), "embeddings.token_type_embeddings.weight")?;
    for p in ["weight", "bias"] {
        put(format!("text.embed_norm.{p}"), &format!("embeddings.LayerNorm.{p}"))?;
    }
    let layers = layers_of(t, "encoder.layer.")?;
    for i in 0..layers {
        let from = |s: &str| format!("encoder.layer.{i}.{s}");
        for p in ["weight", "bias"] {
            for (ours, theirs) in [
                ("attn.q", "attention.self.query"),
                ("attn.k", "attention.self.key"),
                ("attn.v", "attention.self.value"),
                ("attn.o", "attention.output.dense"),
                ("norm1", "attention.output.LayerNorm"),
                ("ff.0", "intermediate.dense"),
                ("ff.2", "output.dense"),
                ("norm2", "output.LayerNorm"),
            ] {
                put(format!("text.layers.{i}.{ours}.{p}"), &from(&format!("{theirs}.{p}")))?;
            }
        }
    }
    let (vs, ps, ts) = (
        dims2(t, "embeddings.word_embeddings.weight")?,
        dims2(t, "embeddings.position_embeddings.weight")?,
        dims2(t, "embeddings.token_type_embeddings.weight")?,
    );
    let ffn = dims2(t, "encoder.layer.0.intermediate.dense.weight")?[0];
    Ok((out, config_of(TextArch::Bert, vs, ps[0], layers, ffn, ts[0], 1e-12)))
}

/// open_clip text-tower names → ours; the packed `in_proj` is split into q, k, v.
fn clip(t: &Tensors) -> Result<(Tensors, TextEncoderConfig), ConvertError> {
    let mut out = Tensors::new();
    out.insert("text.token_embedding.weight".into(), get(t, "token_embedding.weight")?.clone());
    out.insert("text.position_embedding.weight".into(), get(t, "positional_embedding")?.clone());
    for p in ["weight", "bias"] {
        out.insert(format!("text.final_norm.{p}"), get(t, &format!("ln_final.{p}"))?.clone());
    }
    let d = dims2(t, "token_embedding.weight")?[1];
    let layers = layers_of(t, "transformer.resblocks.")?;
    for i in 0..layers {
        let from = |s: &str| format!("transformer.resblocks.{i}.{s}");
        let (ws, w) = get(t, &from("attn.in_proj_weight"))?;
        let (bs, b) = get(t, &from("attn.in_proj_bias"))?;
        if bs.as_slice() != [3 * d] {
            return Err(ConvertError::Shape {
                name: from("attn.in_proj_bias"),
                shape: bs.clone(),
                expected: format!("[{}]", 3 * d),
            });
        }
        if ws.as_slice() != [3 * d, d] {
            return Err(ConvertError::Shape {
                name: from("attn.in_proj_weight"),
                shape: ws.clone(),
                expected: format!("[{}, {d}]", 3 * d),
            });
        }
        for (j, part) in ["q", "k", "v"].iter().enumerate() {
            out.insert(
                format!("text.layers.{i}.attn.{part}.weight"),
                (vec![d, d], w[j * d * d..(j + 1) * d * d].to_vec()),
            );
            out.insert(format!("text.layers.{i}.attn.{part}.bias"), (vec![d], b[j * d..(j + 1) * d].to_vec()));
        }
        for p in ["weight", "bias"] {
            for (ours, theirs) in [
                ("attn.o", "attn.out_proj"),
                ("norm1", "ln_1"),
                ("ff.0", "mlp.c_fc"),
                ("ff.2", "mlp.c_proj"),
                ("norm2", "ln_2"),
            ] {
                out.insert(format!("text.layers.{i}.{ours}.{p}"), get(t, &from(&format!("{theirs}.{p}")))?.clone());
            }
        }
    }
    let (vs, ps) = (dims2(t, "token_embedding.weight")?, dims2(t, "positional_embedding")?);
    let ffn = dims2(t, "transformer.resblocks.0.mlp.c_fc.weight")?[0];
    Ok((out, config_of(TextArch::Clip, vs, ps[0], layers, ffn, 0, 1e-5)))
}

/// The largest tokenizer text, read or inflated (CLIP's merges are 1.3 MB, MiniLM's
/// vocabulary 0.2 MB): SECURITY.md's limit for text files.
pub const MAX_TOKENIZER_BYTES: u64 = 16 << 20;

/// Read a tokenizer file (`vocab.txt`, or CLIP's merges, gzipped or not) as text, at most
/// [`MAX_TOKENIZER_BYTES`] on disk and inflated (checked while inflating: a 10 MB gzip can
/// hold 10 GB).
pub fn read_tokenizer(path: &std::path::Path) -> Result<String, ConvertError> {
    let io = |reason: String| ConvertError::Io { path: path.to_path_buf(), reason };
    let bytes =
        mofusion_runtime::read::read_capped(path, MAX_TOKENIZER_BYTES).map_err(|e| io(format!("cannot read: {e}")))?;
    tokenizer_text(&bytes).map_err(io)
}

/// A tokenizer file's bytes as text: inflated first when they are a gzip stream, at most
/// [`MAX_TOKENIZER_BYTES`] inflated (checked while inflating); the error says why not.
pub fn tokenizer_text(bytes: &[u8]) -> Result<String, String> {
    use std::io::Read;
    let inflated;
    let text = if bytes.starts_with(&[0x1f, 0x8b]) {
        let mut out = Vec::new();
        flate2::read::GzDecoder::new(bytes)
            .take(MAX_TOKENIZER_BYTES + 1)
            .read_to_end(&mut out)
            .map_err(|e| format!("not a readable gzip file: {e}"))?;
        if out.len() as u64 > MAX_TOKENIZER_BYTES {
            return Err(format!("inflates to more than {MAX_TOKENIZER_BYTES} bytes: not a tokenizer file"));
        }
        inflated = out;
        &inflated[..]
    } else {
        bytes
    };
    String::from_utf8(text.to_vec()).map_err(|_| "not UTF-8 text".into())
}

/// Convert a text-encoder checkpoint; `heads` cannot be read off the shapes. `tokenizer` is
/// the text of its `vocab.txt` (BERT) or BPE merges (CLIP), stored with the weights.
pub fn convert_text(
    ck: &Checkpoint,
    arch: TextArch,
    heads: usize,
    eps: Option<f64>,
    weight_type: WeightType,
    tokenizer: Option<&str>,
) -> Result<Converted, ConvertError> {
    let mut floats = Tensors::new();
    for (name, t) in &ck.tensors {
        if let Some(v) = &t.values {
            floats.insert(name.clone(), (t.shape.clone(), v.clone()));
        }
    }
    let (tensors, mut config) = match arch {
        TextArch::Bert => bert(&floats)?,
        TextArch::Clip => clip(&floats)?,
    };
    config.heads = heads;
    if let Some(e) = eps {
        config.eps = e;
    }
    config.validate().map_err(|e| ConvertError::Config(e.into()))?;
    let core = config;
    let mut specs = Vec::new();
    let mut rec = SpecRecorder {
        visit: |name: &str, shape: &[usize], role| {
            specs.push(Spec { name: name.to_string(), shape: shape.to_vec(), role })
        },
    };
    TextEncoder::load(core, &mut rec).map_err(|e| ConvertError::Config(e.into()))?;
    let misshaped: Vec<_> = specs
        .iter()
        .filter(|s| tensors[&s.name].0 != s.shape)
        .map(|s| (s.name.clone(), s.shape.clone(), tensors[&s.name].0.clone()))
        .collect();
    if !misshaped.is_empty() {
        return Err(ConvertError::Mismatch { missing: vec![], unexpected: vec![], misshaped, not_float: vec![] });
    }
    let out = encode(&specs, &tensors, &crate::quantise::Quantisation::plain(weight_type));
    let json = TextModelConfig::new(config).to_json();
    let extra: Vec<(&str, String)> = tokenizer
        .map(|t| {
            // CLIP's merges file holds far more lines than the vocabulary uses
            let t = if arch == TextArch::Clip {
                t.split_inclusive('\n').take(mofusion_core::text::bpe::CLIP_MERGES + 1).collect()
            } else {
                t.to_string()
            };
            vec![("tokenizer", t)]
        })
        .unwrap_or_default();
    let bytes = serialize(&out, json, &extra)?;
    let model = TextModel::from_bytes(&bytes).map_err(ConvertError::Config)?;
    if tokenizer.is_some() {
        // the tokenizer must load and give ids inside the vocabulary
        // the runtime's message already names the tokenizer: said once
        let (ids, _) = model
            .tokenize("a person walks")
            .map_err(|e| ConvertError::Tokenizer(e.to_string().trim_start_matches("tokenizer: ").to_string()))?;
        if ids.iter().any(|&i| i as usize >= config.vocab) {
            return Err(ConvertError::Tokenizer("it gives ids beyond the encoder's vocabulary".into()));
        }
    }
    Ok(Converted { bytes, tensors: out.len(), weight_type })
}

#[cfg(test)]
mod tests {
    /// A layer key whose index does not fit (`usize::MAX`: it once wrapped the layer count to
    /// 0, reported as `text.layers = 0`) is named with its tensor.
    #[test]
    fn a_layer_index_beyond_the_deepest_encoder_is_named() {
        let mut t = super::Tensors::new();
        for key in ["transformer.resblocks.0.ln_1.weight", "transformer.resblocks.18446744073709551615.ln_1.weight"] {
            t.insert(key.into(), (vec![1], vec![0.0]));
        }
        let e = super::layers_of(&t, "transformer.resblocks.").unwrap_err().to_string();
        assert_eq!(
            e,
            "tensor `transformer.resblocks.18446744073709551615.ln_1.weight`: layer 18446744073709551615, beyond the 24 \
             layers a text encoder may have"
        );
        t.remove("transformer.resblocks.18446744073709551615.ln_1.weight");
        t.insert("transformer.resblocks.11.ln_1.weight".into(), (vec![1], vec![0.0]));
        assert_eq!(super::layers_of(&t, "transformer.resblocks.").unwrap(), 12);
    }

    /// A gzip that inflates past the cap (the 10 MB that inflates to 10 GB) is refused
    /// while inflating, holding at most the cap; one under it is read.
    #[test]
    fn a_gzip_bomb_is_refused_while_it_inflates() {
        use std::io::Write;
        let dir = std::env::temp_dir().join(format!("mofusion-gz-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for (name, size, ok) in
            [("small", 1 << 20, true), ("bomb", (MAX_TOKENIZER_BYTES + 1) as usize, false), ("huge", 64 << 20, false)]
        {
            let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
            let line = b"the\n".repeat(1 << 16);
            let mut left = size;
            while left > 0 {
                let n = left.min(line.len());
                gz.write_all(&line[..n]).unwrap();
                left -= n;
            }
            let path = dir.join(format!("{name}.gz"));
            std::fs::write(&path, gz.finish().unwrap()).unwrap();
            let r = read_tokenizer(&path);
            assert_eq!(r.is_ok(), ok, "{name}: {:?}", r.as_ref().err().map(|e| e.to_string()));
            if !ok {
                assert!(r.unwrap_err().to_string().contains("inflates to more than 16777216 bytes"));
            }
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
    use super::*;

    fn t(entries: &[(&str, Vec<usize>)]) -> Tensors {
        entries
            .iter()
            .map(|(n, s)| (n.to_string(), (s.clone(), vec![0.0; s.iter().product::<usize>().max(1)])))
            .collect()
    }

    /// 1-D or scalar embeddings and a short packed bias are errors naming the tensor (they
    /// once indexed out of bounds).
    #[test]
    fn malformed_shapes_are_errors_not_panics() {
        for shape in [vec![8], vec![]] {
            let e = clip(&t(&[
                ("token_embedding.weight", shape.clone()),
                ("positional_embedding", vec![4, 8]),
                ("ln_final.weight", vec![8]),
                ("ln_final.bias", vec![8]),
            ]))
            .expect_err("refused");
            assert!(e.to_string().contains("token_embedding.weight"), "{shape:?}: {e}");
            let e = bert(&t(&[
                ("embeddings.word_embeddings.weight", vec![10, 8]),
                ("embeddings.position_embeddings.weight", shape.clone()),
                ("embeddings.token_type_embeddings.weight", vec![2, 8]),
                ("embeddings.LayerNorm.weight", vec![8]),
                ("embeddings.LayerNorm.bias", vec![8]),
            ]))
            .expect_err("refused");
            assert!(e.to_string().contains("embeddings.position_embeddings.weight"), "{shape:?}: {e}");
        }
        let mut tensors = t(&[
            ("token_embedding.weight", vec![10, 4]),
            ("positional_embedding", vec![6, 4]),
            ("ln_final.weight", vec![4]),
            ("ln_final.bias", vec![4]),
            ("transformer.resblocks.0.attn.in_proj_weight", vec![12, 4]),
            ("transformer.resblocks.0.attn.in_proj_bias", vec![5]),
        ]);
        let e = clip(&tensors).expect_err("refused");
        assert!(e.to_string().contains("in_proj_bias"), "{e}");
        tensors.insert("transformer.resblocks.0.attn.in_proj_bias".into(), (vec![12], vec![0.0; 12]));
        // the next problem is a missing tensor, reported as such
        let e = clip(&tensors).expect_err("refused");
        assert!(matches!(e, ConvertError::MissingTensor(_)), "{e}");
    }
}
