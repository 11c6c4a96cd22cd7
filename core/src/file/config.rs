//! The core [`Config`] from a model file's config JSON, with no allocation: every field by
//! name, the file's own fields ([`FILE_KEYS`]: the runtime's business) passed over, any other
//! unknown field refused. The same values, bit for bit, as the runtime's serde reading
//! (numbers go through `core`'s correctly rounded parser; a test compares the two).

use super::json::{JsonError, Value};
use crate::audio::mel::{LogFloor, PadMode, Slaney, Window};
use crate::audio::MelConfig;
use crate::config::{
    BetaSchedule, Conditioning, ConditioningConfig, Config, DiffusionConfig, Prediction, Representation,
    RepresentationKind, TextConfig, MAX_CONTACTS, MAX_LEVELS,
};
use crate::error::Error;

/// The config's fields that are the file's, not the architecture's.
pub const FILE_KEYS: [&str; 7] =
    ["format_version", "architecture", "name", "joints", "window_frames", "skeleton", "prompts"];

fn missing<T>(field: &'static str) -> Result<T, Error> {
    Err(Error::Config { field, reason: "missing", value: 0.0 })
}

fn wrong<T>(field: &'static str, reason: &'static str) -> Result<T, Error> {
    Err(Error::Config { field, reason, value: 0.0 })
}

/// The members of object `v` named in `fields` (as (name, path) pairs), `f` called for each;
/// an unknown member is refused unless `pass` lists it.
fn each<'a>(
    v: Value<'a>,
    what: &'static str,
    fields: &[(&str, &'static str)],
    pass: &[&str],
    mut f: impl FnMut(&'static str, Value<'a>) -> Result<(), Error>,
) -> Result<(), Error> {
    if !v.is_object() {
        return wrong(what, "must be a JSON object");
    }
    v.members(|k, x| match fields.iter().find(|(n, _)| k.is(n)) {
        Some((_, path)) => f(path, x),
        None if pass.iter().any(|p| k.is(p)) => Ok(()),
        None => wrong(what, "has an unknown field (see docs/MODEL.md for the fields)"),
    })
}

fn num(path: &'static str, v: Value) -> Result<f64, Error> {
    v.f64().or(wrong(path, "must be a number"))
}

fn int(path: &'static str, v: Value) -> Result<usize, Error> {
    v.usize().or(wrong(path, "must be a non-negative integer"))
}

fn boolean(path: &'static str, v: Value) -> Result<bool, Error> {
    v.bool().or(wrong(path, "must be true or false"))
}

/// Which of `names` string `v` is.
fn one_of(path: &'static str, v: Value, names: &[&str]) -> Result<usize, Error> {
    let s = v.str().or(wrong(path, "must be a string"))?;
    names.iter().position(|n| s.is(n)).map_or(wrong(path, "is not one of the values this runtime implements"), Ok)
}

/// Set-once slots: each field read at most once, every one required unless defaulted.
struct Slot<T>(Option<T>);

impl<T> Slot<T> {
    fn take(self, path: &'static str) -> Result<T, Error> {
        self.0.map_or(missing(path), Ok)
    }
}

fn conditioning(v: Value) -> Result<ConditioningConfig, Error> {
    let (mut kind, mut input, mut context, mut tps) = (Slot(None), Slot(None), Slot(None), Slot(None));
    let fields = [
        ("kind", "conditioning.kind"),
        ("input_dim", "conditioning.input_dim"),
        ("context_dim", "conditioning.context_dim"),
        ("tokens_per_second", "conditioning.tokens_per_second"),
    ];
    each(v, "conditioning", &fields, &[], |p, x| {
        match p {
            "conditioning.kind" => {
                kind.0 = Some(
                    [Conditioning::None, Conditioning::Audio, Conditioning::Text]
                        [one_of(p, x, &["none", "audio", "text"])?],
                )
            }
            "conditioning.input_dim" => input.0 = Some(int(p, x)?),
            "conditioning.context_dim" => context.0 = Some(int(p, x)?),
            _ => tps.0 = Some(num(p, x)?),
        }
        Ok(())
    })?;
    Ok(ConditioningConfig {
        kind: kind.take("conditioning.kind")?,
        input_dim: input.take("conditioning.input_dim")?,
        context_dim: context.take("conditioning.context_dim")?,
        tokens_per_second: tps.take("conditioning.tokens_per_second")?,
    })
}

/// Joint indices of a JSON array, at most `N`.
fn indices<const N: usize>(path: &'static str, v: Value) -> Result<heapless::Vec<usize, N>, Error> {
    let mut out = heapless::Vec::new();
    v.items(|x| {
        let j = int(path, x)?;
        out.push(j).or(wrong(path, "has more entries than this runtime supports"))
    })
    .map_err(|e: Error| match e {
        Error::File { .. } => Error::Config { field: path, reason: "must be an array of joint indices", value: 0.0 },
        e => e,
    })?;
    Ok(out)
}

fn representation(v: Value) -> Result<Representation, Error> {
    let mut r = Representation::default();
    let mut kind = Slot(None);
    let fields =
        [("kind", "representation.kind"), ("hips", "representation.hips"), ("contacts", "representation.contacts")];
    each(v, "representation", &fields, &[], |p, x| {
        match p {
            "representation.kind" => {
                kind.0 = Some(
                    [RepresentationKind::RootPositions, RepresentationKind::RootVelocity]
                        [one_of(p, x, &["root-positions", "root-velocity"])?],
                )
            }
            "representation.hips" => {
                let h = indices::<2>(p, x)?;
                if h.len() != 2 {
                    return wrong(p, "must be [left, right]");
                }
                r.hips = Some([h[0], h[1]]);
            }
            _ => r.contacts = indices::<MAX_CONTACTS>(p, x)?,
        }
        Ok(())
    })?;
    r.kind = kind.take("representation.kind")?;
    Ok(r)
}

fn diffusion(v: Value) -> Result<DiffusionConfig, Error> {
    let (mut steps, mut b0, mut b1, mut sched, mut pred, mut drop) =
        (Slot(None), Slot(None), Slot(None), Slot(None), Slot(None), Slot(None));
    let fields = [
        ("steps", "diffusion.steps"),
        ("beta_start", "diffusion.beta_start"),
        ("beta_end", "diffusion.beta_end"),
        ("schedule", "diffusion.schedule"),
        ("prediction", "diffusion.prediction"),
        ("cond_dropout", "diffusion.cond_dropout"),
    ];
    each(v, "diffusion", &fields, &[], |p, x| {
        match p {
            "diffusion.steps" => {
                let s = int(p, x)?;
                steps.0 = Some(u32::try_from(s).or(wrong(p, "is too large"))?)
            }
            "diffusion.beta_start" => b0.0 = Some(num(p, x)?),
            "diffusion.beta_end" => b1.0 = Some(num(p, x)?),
            "diffusion.schedule" => {
                one_of(p, x, &["linear"])?;
                sched.0 = Some(BetaSchedule::Linear)
            }
            "diffusion.prediction" => {
                pred.0 = Some(
                    [Prediction::Epsilon, Prediction::Sample, Prediction::V]
                        [one_of(p, x, &["epsilon", "sample", "v"])?],
                )
            }
            _ => drop.0 = Some(num(p, x)?),
        }
        Ok(())
    })?;
    Ok(DiffusionConfig {
        steps: steps.take("diffusion.steps")?,
        beta_start: b0.take("diffusion.beta_start")?,
        beta_end: b1.take("diffusion.beta_end")?,
        schedule: sched.take("diffusion.schedule")?,
        prediction: pred.take("diffusion.prediction")?,
        cond_dropout: drop.take("diffusion.cond_dropout")?,
    })
}

fn text(v: Value) -> Result<TextConfig, Error> {
    let (mut encoder, mut max_tokens) = (Slot(None), Slot(None));
    each(v, "text", &[("encoder", "text.encoder"), ("max_tokens", "text.max_tokens")], &[], |p, x| {
        if p == "text.encoder" {
            let s = x.str().or(wrong(p, "must be a string"))?;
            let mut name = heapless::String::<64>::new();
            for c in s.chars() {
                name.push(c.or(wrong(p, "is not a valid string"))?).or(wrong(p, "is longer than 64 bytes"))?;
            }
            encoder.0 = Some(name);
        } else {
            max_tokens.0 = Some(int(p, x)?);
        }
        Ok(())
    })?;
    Ok(TextConfig { encoder: encoder.take("text.encoder")?, max_tokens: max_tokens.take("text.max_tokens")? })
}

/// `ln(max(x, FLOOR))` → FLOOR.
fn log_floor(p: &'static str, v: Value) -> Result<LogFloor, Error> {
    let s = v.str().or(wrong(p, "must be a string"))?;
    let mut buf = [0u8; 64];
    let n = s.unescape_into(&mut buf).or(wrong(p, "is too long"))?;
    let text = core::str::from_utf8(&buf[..n]).or(wrong(p, "is not UTF-8"))?;
    text.strip_prefix("ln(max(x,")
        .and_then(|r| r.strip_suffix("))"))
        .and_then(|r| r.trim().parse::<f64>().ok())
        .filter(|f| *f > 0.0 && f.is_finite())
        .map(LogFloor)
        .map_or(wrong(p, "must be `ln(max(x, FLOOR))` with a positive number FLOOR"), Ok)
}

fn audio(v: Value) -> Result<MelConfig, Error> {
    let mut m = MelConfig::MOFUSION;
    let mut seen = [false; 13];
    let fields = [
        ("sample_rate", "audio.sample_rate"),
        ("n_mels", "audio.n_mels"),
        ("n_fft", "audio.n_fft"),
        ("hop", "audio.hop"),
        ("fmin", "audio.fmin"),
        ("fmax", "audio.fmax"),
        ("window", "audio.window"),
        ("center", "audio.center"),
        ("pad_mode", "audio.pad_mode"),
        ("power", "audio.power"),
        ("mel_scale", "audio.mel_scale"),
        ("mel_norm", "audio.mel_norm"),
        ("log", "audio.log"),
    ];
    each(v, "audio", &fields, &[], |p, x| {
        let i = fields.iter().position(|(_, q)| *q == p).unwrap_or(0);
        seen[i] = true;
        match i {
            0 => m.sample_rate = u32::try_from(int(p, x)?).or(wrong(p, "is too large"))?,
            1 => m.n_mels = int(p, x)?,
            2 => m.n_fft = int(p, x)?,
            3 => m.hop = int(p, x)?,
            4 => m.fmin = num(p, x)?,
            5 => m.fmax = num(p, x)?,
            6 => m.window = [Window::Hann][one_of(p, x, &["hann"])?],
            7 => m.center = boolean(p, x)?,
            8 => m.pad_mode = [PadMode::Constant][one_of(p, x, &["constant"])?],
            9 => m.power = num(p, x)?,
            10 => m.mel_scale = [Slaney::Slaney][one_of(p, x, &["slaney"])?],
            11 => m.mel_norm = [Slaney::Slaney][one_of(p, x, &["slaney"])?],
            _ => m.log = log_floor(p, x)?,
        }
        Ok(())
    })?;
    match seen.iter().position(|s| !s) {
        Some(i) => missing(fields[i].1),
        None => Ok(m),
    }
}

/// The core config of a model file's config JSON (`json`: the unescaped text), validated.
pub fn from_json(json: &[u8]) -> Result<Config, Error> {
    let v = Value::parse(json).map_err(|e: JsonError| Error::Config {
        field: "(top level)",
        reason: e.reason,
        value: e.at as f64,
    })?;
    let mut c = Config::tiny(Conditioning::None);
    let mut seen = [false; 16];
    let fields = [
        ("channels", "channels"),
        ("dim", "dim"),
        ("mults", "mults"),
        ("kernel", "kernel"),
        ("groups", "groups"),
        ("heads", "heads"),
        ("level0_skip", "level0_skip"),
        ("ffn_mult", "ffn_mult"),
        ("norm_eps", "norm_eps"),
        ("time_embed_base", "time_embed_base"),
        ("fps", "fps"),
        ("conditioning", "conditioning"),
        ("audio", "audio"),
        ("text", "text"),
        ("diffusion", "diffusion"),
        ("representation", "representation"),
    ];
    c.level0_skip = false;
    seen[6] = true; // level0_skip defaults to false
    seen[15] = true; // representation defaults to root-positions
    each(v, "(top level)", &fields, &FILE_KEYS, |p, x| {
        let i = fields.iter().position(|(_, q)| *q == p).unwrap_or(0);
        seen[i] = true;
        match i {
            0 => c.channels = int(p, x)?,
            1 => c.dim = int(p, x)?,
            2 => {
                c.mults.clear();
                x.items(|m| {
                    let m = int("mults", m)?;
                    c.mults.push(m).or(Err(Error::Config {
                        field: "mults",
                        reason: "has more levels than this build plans for",
                        value: MAX_LEVELS as f64,
                    }))
                })
                .map_err(|e: Error| match e {
                    Error::File { .. } => Error::Config { field: "mults", reason: "must be an array", value: 0.0 },
                    e => e,
                })?
            }
            3 => c.kernel = int(p, x)?,
            4 => c.groups = int(p, x)?,
            5 => c.heads = int(p, x)?,
            6 => c.level0_skip = boolean(p, x)?,
            7 => c.ffn_mult = int(p, x)?,
            8 => c.norm_eps = num(p, x)?,
            9 => c.time_embed_base = num(p, x)?,
            10 => c.fps = num(p, x)?,
            11 => c.conditioning = conditioning(x)?,
            12 => c.audio = audio(x)?,
            13 => c.text = text(x)?,
            14 => c.diffusion = diffusion(x)?,
            _ => c.representation = representation(x)?,
        }
        Ok(())
    })?;
    if let Some(i) = seen.iter().position(|s| !s) {
        return missing(fields[i].1);
    }
    c.validate()?;
    Ok(c)
}

/// The index of prompt `name` in the config's prompt bank (`prompts`), if it is there: entry
/// i is the tensor `prompt_bank.{i}`.
pub fn prompt_index(json: &[u8], name: &str) -> Result<Option<usize>, Error> {
    let v = Value::parse(json)?;
    let Some(prompts) = v.get("prompts")? else { return Ok(None) };
    let (mut i, mut found) = (0, None);
    prompts.items(|p| {
        if found.is_none() && p.str()?.is(name) {
            found = Some(i);
        }
        i += 1;
        Ok::<(), Error>(())
    })?;
    Ok(found)
}
