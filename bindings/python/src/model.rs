//! `mofusion.Model`: a loaded model file, and whole motions from it.

use crate::engine::Engine;
use crate::errors::{error, Kind, OrRaise};
use crate::motion::Motion;
use crate::request::{job, Args, Job};
use crate::stream::Stream;
use crate::text::TextEncoder;
use mofusion::{Generator, GeneratorOptions};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use std::sync::Arc;

/// A MoFusion model file, loaded and validated: its configuration, prompt bank and skeleton.
#[pyclass(module = "mofusion", frozen)]
pub struct Model {
    pub model: Arc<mofusion::Model>,
    pub engine: Engine,
}

/// Memory for this request, not for the model's longest window (as `mofusion generate`): a
/// motion shorter than the window is one window of its own padded length, the same bits.
pub fn options(model: &mofusion::Model, job: &Job) -> GeneratorOptions {
    let multiple = model.core_config().frame_multiple();
    let window = (job.frames < model.config.file.window_frames).then(|| job.frames.div_ceil(multiple) * multiple);
    GeneratorOptions { guidance: job.guidance != 1.0, window_frames: window, ..Default::default() }
}

/// Generate the whole motion of `job` (bones made rigid, then feet locked, if asked), and the seconds the runtime's
/// `Generator::generate` took.
pub fn run(model: &mofusion::Model, engine: &Engine, job: &Job) -> Result<(mofusion::Motion, f64), (Kind, String)> {
    let req = job.request(model).map_err(|e| (Kind::Prompt, e.to_string()))?;
    let backend = engine.backend(model);
    let mut g = Generator::new(model, &backend, options(model, job)).map_err(|e| (Kind::Request, e.to_string()))?;
    let start = std::time::Instant::now();
    let mut m = g.generate(&req).map_err(|e| (Kind::Request, e.to_string()))?;
    let seconds = start.elapsed().as_secs_f64();
    if job.rigid {
        mofusion::generate::rigid_bones(&mut m, &model.config.file.skeleton).map_err(|e| (Kind::Request, e))?;
    }
    if job.foot_lock {
        mofusion::generate::lock_feet(&mut m, &model.config.file.skeleton)
            .map_err(|e| (Kind::Request, format!("foot lock: {e}")))?;
    }
    Ok((m, seconds))
}

#[pymethods]
impl Model {
    /// Load and validate a model file (`.safetensors` from `mofusion-export convert`).
    ///
    /// Args:
    ///     path: the model file.
    ///     threads: threads of this model's generations (default: one per core, shared by
    ///         every model of the process).
    ///
    /// Raises:
    ///     ModelError: the file cannot be read or is not a valid model (the message says why).
    #[staticmethod]
    #[pyo3(signature = (path, *, threads = None))]
    fn load(py: Python<'_>, path: std::path::PathBuf, threads: Option<usize>) -> PyResult<Model> {
        let engine = Engine::new(threads)?;
        let model = py
            .detach(|| mofusion::Model::load(&path))
            .map_err(|e| error(Kind::Model, format!("{}: {e}", path.display())))?;
        Ok(Model { model: Arc::new(model), engine })
    }

    /// A model from the bytes of a model file (copied).
    ///
    /// Args:
    ///     data: the file's bytes.
    ///     threads: as for :meth:`Model.load`.
    ///
    /// Raises:
    ///     ModelError: the bytes are not a valid model.
    #[staticmethod]
    #[pyo3(signature = (data, *, threads = None))]
    fn from_bytes(py: Python<'_>, data: &Bound<'_, PyBytes>, threads: Option<usize>) -> PyResult<Model> {
        let engine = Engine::new(threads)?;
        let bytes = data.as_bytes();
        let model = py.detach(|| mofusion::Model::from_bytes(bytes)).or_raise(Kind::Model)?;
        Ok(Model { model: Arc::new(model), engine })
    }

    /// The file's information: name, architecture, conditioning, fps, joints, channels,
    /// window frames, parameters, file bytes and the recommended sampler.
    #[getter]
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let m = &self.model;
        let (f, c) = (&m.config.file, m.core_config());
        let d = PyDict::new(py);
        d.set_item("name", &f.name)?;
        d.set_item("architecture", &f.architecture)?;
        d.set_item("format_version", f.format_version)?;
        d.set_item("conditioning", format!("{:?}", c.conditioning.kind).to_lowercase())?;
        d.set_item("fps", c.fps)?;
        d.set_item("joints", c.joints())?;
        d.set_item("channels", c.channels)?;
        d.set_item("window_frames", f.window_frames)?;
        d.set_item("parameters", m.parameters())?;
        d.set_item("file_bytes", m.file_bytes())?;
        let s = m.config.sampler();
        let sampler = PyDict::new(py);
        sampler.set_item("steps", s.steps)?;
        sampler.set_item("eta", s.eta)?;
        sampler.set_item("guidance", s.guidance)?;
        d.set_item("sampler", sampler)?;
        Ok(d)
    }

    /// The prompt bank: the prompts `generate(prompt=…)` takes without a text encoder.
    #[getter]
    fn prompts(&self) -> Vec<String> {
        self.model.config.file.prompts.clone()
    }

    /// The skeleton: joint `names`, `parents` (−1 for the root), `mirror` (each joint's
    /// left/right counterpart) and rest `offsets` from the parent (metres; empty if the file
    /// has none).
    #[getter]
    fn skeleton<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = &self.model.config.file.skeleton;
        let d = PyDict::new(py);
        d.set_item("names", &s.names)?;
        d.set_item("parents", &s.parents)?;
        d.set_item("mirror", &s.mirror)?;
        d.set_item("offsets", s.offsets.iter().map(|o| o.to_vec()).collect::<Vec<_>>())?;
        Ok(d)
    }

    /// Frames per second of the model's motion.
    #[getter]
    fn fps(&self) -> f64 {
        self.model.core_config().fps
    }

    /// Joints of the model's skeleton.
    #[getter]
    fn joints(&self) -> usize {
        self.model.core_config().joints()
    }

    /// Generate one motion. The GIL is released while the model runs.
    ///
    /// The condition is one of ``prompt``, ``text`` (with ``text_encoder``), ``condition`` or
    /// ``music``; a text model given none samples the unconditional model (the null condition).
    /// The length is ``seconds`` or ``frames`` (for music, by default the music's length).
    ///
    /// Args:
    ///     prompt: a prompt of the model's bank (:attr:`Model.prompts`), for a text model.
    ///     text: free text, encoded on the CPU by ``text_encoder``, for a text model.
    ///     text_encoder: a :class:`TextEncoder` for ``text``.
    ///     condition: precomputed features, float32 ``[tokens, features]``: text-encoder token
    ///         features for a text model, log-mel frames for an audio model.
    ///     music: for an audio model, a music file (WAV, FLAC, MP3, Ogg/Vorbis) or mono samples
    ///         ``[n]`` in -1..1 with ``sample_rate``; made into log-mel frames here.
    ///     sample_rate: Hz of ``music`` given as samples.
    ///     seconds: length in seconds at the model's fps (rounded to the nearest frame).
    ///     frames: length in frames.
    ///     steps: DDIM steps (default: the model file's recommended sampler, else 20).
    ///     eta: DDIM η, 0 deterministic to 1 DDPM-like (default: the model's, else 0).
    ///     spacing: DDIM timestep spacing, ``"trailing"``, ``"leading"`` or ``"linspace"``.
    ///     ddpm: ancestral DDPM over all the model's diffusion steps instead of DDIM.
    ///     seed: seeds the portable RNG; the same seed and request give the same bits on every
    ///         CPU, thread count and binding (CLI, C, Python).
    ///     guidance: classifier-free guidance weight w, 1 for none (default: the model's).
    ///     known: known joint positions, float32 ``[frames, joints, 3]`` in metres, y up
    ///         (forecasting, in-betweening, editing); entries the mask leaves out are ignored.
    ///     mask: bool ``[frames, joints]``, True where ``known`` is held (hold the root,
    ///         joint 0, wherever other joints are held).
    ///     foot_lock: hold each planted foot still by IK on the leg (as ``mofusion generate
    ///         --foot-lock``).
    ///     rigid: give every bone the skeleton's rest length in metres, keeping its direction
    ///         (as ``mofusion generate --rigid``; before the foot lock).
    ///
    /// Returns:
    ///     Motion: positions ``[frames, joints, 3]`` float32 in metres, y up, at the model's fps.
    ///
    /// Raises:
    ///     RequestError: the request is refused (the message names the argument).
    ///     PromptError: ``prompt`` is not in the bank (the message lists the bank).
    ///     InputError: ``music`` cannot be read or decoded.
    #[pyo3(signature = (*, prompt=None, text=None, text_encoder=None, condition=None, music=None,
        sample_rate=None, seconds=None, frames=None, steps=None, eta=None, spacing="trailing".to_string(),
        ddpm=false, seed=0, guidance=None, known=None, mask=None, foot_lock=false, rigid=false))]
    #[allow(clippy::too_many_arguments)]
    fn generate(
        &self,
        py: Python<'_>,
        prompt: Option<String>,
        text: Option<String>,
        text_encoder: Option<PyRef<'_, TextEncoder>>,
        condition: Option<Bound<'_, PyAny>>,
        music: Option<Bound<'_, PyAny>>,
        sample_rate: Option<u32>,
        seconds: Option<f64>,
        frames: Option<usize>,
        steps: Option<u32>,
        eta: Option<f32>,
        spacing: String,
        ddpm: bool,
        seed: u64,
        guidance: Option<f32>,
        known: Option<Bound<'_, PyAny>>,
        mask: Option<Bound<'_, PyAny>>,
        foot_lock: bool,
        rigid: bool,
    ) -> PyResult<Motion> {
        let args = Args {
            prompt,
            text,
            text_encoder,
            condition,
            music,
            sample_rate,
            seconds,
            frames,
            steps,
            eta,
            spacing,
            ddpm,
            seed,
            guidance,
            known,
            mask,
            foot_lock,
            rigid,
        };
        let job = job(py, &self.model, args)?;
        let (model, engine) = (&self.model, &self.engine);
        let (m, seconds) = py.detach(|| run(model, engine, &job)).map_err(|(k, e)| error(k, e))?;
        let mut motion = Motion::from_runtime(py, m, self.model.clone())?;
        motion.generate_seconds = Some(seconds);
        Ok(motion)
    }

    /// Generate a motion as a stream of chunks, each final as soon as it comes; the prompt
    /// can change mid-way (:meth:`Stream.change`) and the motion goes on without a jump.
    ///
    /// Takes the arguments of :meth:`Model.generate` (but ``foot_lock`` and ``rigid``), and:
    ///
    /// Args:
    ///     window_frames: frames of one denoising window (default: the model's); a chunk holds
    ///         ``window_frames - overlap_frames`` frames (the first, half the overlap more).
    ///     overlap_frames: frames consecutive windows share (default: a quarter of the window).
    ///
    /// Returns:
    ///     Stream: an iterator of ``(start_frame, positions [n, joints, 3])``.
    #[pyo3(signature = (*, prompt=None, text=None, text_encoder=None, condition=None, music=None,
        sample_rate=None, seconds=None, frames=None, steps=None, eta=None, spacing="trailing".to_string(),
        ddpm=false, seed=0, guidance=None, known=None, mask=None, window_frames=None, overlap_frames=None))]
    #[allow(clippy::too_many_arguments)]
    fn stream(
        &self,
        py: Python<'_>,
        prompt: Option<String>,
        text: Option<String>,
        text_encoder: Option<PyRef<'_, TextEncoder>>,
        condition: Option<Bound<'_, PyAny>>,
        music: Option<Bound<'_, PyAny>>,
        sample_rate: Option<u32>,
        seconds: Option<f64>,
        frames: Option<usize>,
        steps: Option<u32>,
        eta: Option<f32>,
        spacing: String,
        ddpm: bool,
        seed: u64,
        guidance: Option<f32>,
        known: Option<Bound<'_, PyAny>>,
        mask: Option<Bound<'_, PyAny>>,
        window_frames: Option<usize>,
        overlap_frames: Option<usize>,
    ) -> PyResult<Stream> {
        let args = Args {
            prompt,
            text,
            text_encoder,
            condition,
            music,
            sample_rate,
            seconds,
            frames,
            steps,
            eta,
            spacing,
            ddpm,
            seed,
            guidance,
            known,
            mask,
            foot_lock: false,
            rigid: false,
        };
        let job = job(py, &self.model, args)?;
        let options = GeneratorOptions {
            guidance: self.model.core_config().conditioning.kind != mofusion_core::Conditioning::None,
            window_frames,
            overlap_frames,
            max_frames: None,
        };
        Stream::start(py, self.model.clone(), self.engine.clone(), job, options)
    }

    /// A motion of this model's skeleton from positions (to evaluate, write or retarget one
    /// that was not generated, e.g. a real clip, or one a batch worker sent back).
    ///
    /// Args:
    ///     positions: float32 ``[frames, joints, 3]``, metres, y up, at the model's fps.
    ///     contacts: float32 ``[frames, contact joints]``, the model's contact values of the
    ///         joints the model predicts contact for (default: none).
    ///
    /// Raises:
    ///     InputError: an array's shape does not fit the model.
    #[pyo3(signature = (positions, contacts = None))]
    fn motion(
        &self,
        py: Python<'_>,
        positions: &Bound<'_, PyAny>,
        contacts: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Motion> {
        let (shape, values) = crate::request::floats(py, "positions", positions)?;
        let cfg = self.model.core_config();
        let joints = cfg.joints();
        if shape.len() != 3 || shape[1] != joints || shape[2] != 3 || shape[0] == 0 {
            return Err(error(Kind::Input, format!("positions: shape {shape:?}, expected [frames, {joints}, 3]")));
        }
        let frames = shape[0];
        let (contact_joints, contacts) = match contacts {
            None => (vec![], vec![]),
            Some(c) => {
                let k: Vec<usize> = cfg.representation.contacts.iter().copied().collect();
                let (cshape, c) = crate::request::floats(py, "contacts", c)?;
                if cshape != [frames, k.len()] {
                    return Err(error(
                        Kind::Input,
                        format!("contacts: shape {cshape:?}, expected [{frames}, {}]", k.len()),
                    ));
                }
                (if k.is_empty() { vec![] } else { k }, c)
            }
        };
        let m = mofusion::Motion { fps: cfg.fps, frames, joints, positions: values, contact_joints, contacts };
        Motion::from_runtime(py, m, self.model.clone())
    }

    fn __repr__(&self) -> String {
        let c = self.model.core_config();
        format!(
            "<mofusion.Model {} ({:?}, {} joints at {} fps, {} parameters)>",
            self.model.config.file.name,
            c.conditioning.kind,
            c.joints(),
            c.fps,
            self.model.parameters()
        )
    }
}
