//! The generation API: a request (seed, length, sampler, guidance, condition, known parts)
//! in, a motion in metres out. Any length: padded to the U-Net's multiple and cropped, or cut
//! into overlapping windows whose overlap the mask holds to the previous window's frames.

mod backend;
mod checks;
mod feet;
mod request;
mod rigid;
mod run;
mod stream;
mod windows;

pub use backend::{packs_for, Backend};
pub use feet::{lock_feet, BLEND_FRAMES};
pub use request::{Condition, GenerateError, KnownMotion, Motion, Request};
pub use rigid::rigid_bones;
pub(crate) use stream::StreamState;
pub use stream::{Progress, Stream};
pub use windows::{windows, Window, Windows};

use crate::model::Model;
use mofusion_core::{Compute, Conditioning, Plan, Rng, UNet};
use request::refuse;

/// The largest joint coordinate a generated motion may have, metres: beyond it the sampler
/// has left the data, and the motion is refused rather than written.
pub const MAX_POSITION_M: f32 = 1e5;

#[derive(Clone, Copy, Debug)]
pub struct GeneratorOptions {
    /// Frames per window (default: the model's `window_frames`).
    pub window_frames: Option<usize>,
    /// Frames the window overlap holds (default: a quarter of the window).
    pub overlap_frames: Option<usize>,
    /// The longest request accepted (default: 10 minutes).
    pub max_frames: Option<usize>,
    /// Reserve the memory of classifier-free guidance (default: true for conditioned models).
    pub guidance: bool,
}

impl Default for GeneratorOptions {
    fn default() -> Self {
        GeneratorOptions { window_frames: None, overlap_frames: None, max_frames: None, guidance: true }
    }
}

/// Generates motions from one model on one backend, reusing its workspace and buffers
/// across calls.
pub struct Generator<'m> {
    model: &'m Model,
    cx: Box<dyn Compute + 'm>,
    unet: UNet<'m>,
    /// The workspace's plan and memory, sized for the longest window asked for so far (no
    /// longer than `window`): a short request on a long-window model plans its own frames.
    plan: Plan,
    buf: Vec<f32>,
    guided: bool,
    window: usize,
    overlap: usize,
    max_frames: usize,
    // reused per call: a window's channels `[frames, C]`, positions `[frames, J, 3]`,
    // joint mask `[frames, J]` and contacts `[frames, K]`; the whole motion's likewise
    x: Vec<f32>,
    window_pos: Vec<f32>,
    window_joints: Vec<bool>,
    window_x0: Vec<f32>,
    window_mask: Vec<bool>,
    window_contacts: Vec<f32>,
    motion_pos: Vec<f32>,
    motion_joints: Vec<bool>,
    output: Vec<f32>,
    contacts: Vec<f32>,
    /// The hip joints a window's facing is measured from (the representation's, or the first
    /// left/right pair among the root's children), if the skeleton has one.
    hips: Option<(usize, usize)>,
}

impl<'m> Generator<'m> {
    /// A generator of `model` on the backend `cx` (`Threaded::global()`, `&Scalar`, …), with
    /// the model's weights packed for it when it reads packed weights.
    pub fn new(
        model: &'m Model,
        cx: &'m dyn Backend,
        options: GeneratorOptions,
    ) -> Result<Generator<'m>, GenerateError> {
        let cfg = model.core_config();
        let m = cfg.frame_multiple();
        let window = options.window_frames.unwrap_or(model.config.file.window_frames) / m * m;
        if window == 0 {
            return refuse("window_frames", format!("must be at least {m} frames"));
        }
        let overlap = options.overlap_frames.unwrap_or(window / 4);
        if overlap >= window {
            return refuse("overlap_frames", format!("{overlap} must be shorter than the window ({window})"));
        }
        let max_frames = options.max_frames.unwrap_or((600.0 * cfg.fps) as usize);
        let guided = options.guidance && cfg.conditioning.kind != Conditioning::None;
        // the smallest window now; `plan_for` grows it to each request's
        let plan = Plan::generation(cfg, m, guided)?;
        let unet = model.unet()?;
        let sk = &model.config.file.skeleton;
        let hips = match cfg.representation.hips {
            Some([l, r]) => Some((l, r)),
            None => (1..sk.parents.len()).find(|&j| sk.parents[j] == 0 && sk.mirror[j] > j).map(|j| (j, sk.mirror[j])),
        };
        Ok(Generator {
            model,
            cx: cx.for_model(model),
            unet,
            buf: vec![0.0; plan.floats],
            plan,
            guided,
            window,
            overlap,
            max_frames,
            x: Vec::new(),
            window_pos: Vec::new(),
            window_joints: Vec::new(),
            window_x0: Vec::new(),
            window_mask: Vec::new(),
            window_contacts: Vec::new(),
            motion_pos: Vec::new(),
            motion_joints: Vec::new(),
            output: Vec::new(),
            contacts: Vec::new(),
            hips,
        })
    }

    /// The workspace this generator has planned so far, in bytes (for the longest request it
    /// has begun or reserved, up to one window).
    pub fn workspace_bytes(&self) -> usize {
        self.plan.bytes()
    }

    /// Grows the workspace to the window a request of `frames` frames runs: its frames padded
    /// to the U-Net's multiple, at most the generator's window.
    fn plan_for(&mut self, frames: usize) -> Result<(), GenerateError> {
        let cfg = self.model.core_config();
        let need = frames.div_ceil(cfg.frame_multiple()).saturating_mul(cfg.frame_multiple()).min(self.window);
        if need > self.plan.max_frames {
            let plan = Plan::generation(cfg, need, self.guided)?;
            self.buf.resize(plan.floats, 0.0);
            self.plan = plan;
        }
        Ok(())
    }

    /// Bytes held: the workspace and the motion buffers' reserved room.
    pub fn memory_bytes(&self) -> usize {
        let floats = [
            &self.buf,
            &self.x,
            &self.window_pos,
            &self.window_x0,
            &self.window_contacts,
            &self.motion_pos,
            &self.output,
            &self.contacts,
        ];
        4 * floats.iter().map(|v| v.capacity()).sum::<usize>()
            + self.window_mask.capacity()
            + self.window_joints.capacity()
            + self.motion_joints.capacity()
    }

    pub fn window_frames(&self) -> usize {
        self.window
    }

    pub fn overlap_frames(&self) -> usize {
        self.overlap
    }

    pub fn generate(&mut self, req: &Request) -> Result<Motion, GenerateError> {
        self.generate_with(req, &mut |_| {})
    }

    /// [`Generator::generate`], calling `progress` after every denoising step of every window.
    pub fn generate_with(
        &mut self,
        req: &Request,
        progress: &mut dyn FnMut(Progress),
    ) -> Result<Motion, GenerateError> {
        let cfg = self.model.core_config();
        let pc = 3 * cfg.joints();
        let mut positions = vec![0.0f32; req.frames.saturating_mul(pc).min(self.max_frames * pc)];
        self.generate_into(req, &mut positions, progress)?;
        Ok(Motion {
            fps: cfg.fps,
            frames: req.frames,
            joints: cfg.joints(),
            positions,
            contact_joints: cfg.contacts().to_vec(),
            contacts: self.contacts.clone(),
        })
    }

    /// [`Generator::generate_with`] into `out` (`[frames, joints, 3]`, metres, exactly that
    /// long). Allocates nothing once [`Generator::reserve`] has made room for the request.
    pub fn generate_into(
        &mut self,
        req: &Request,
        out: &mut [f32],
        progress: &mut dyn FnMut(Progress),
    ) -> Result<(), GenerateError> {
        let mut st = self.begin(req)?;
        let j = self.model.core_config().joints();
        if out.len() != req.frames * 3 * j {
            return refuse(
                "out",
                format!("{} values; {} frames of {j} joints need {}", out.len(), req.frames, req.frames * 3 * j),
            );
        }
        while st.next < st.windows.count() {
            self.run_window(&mut st, req, progress)?;
        }
        out.copy_from_slice(&self.output);
        Ok(())
    }

    /// Room for requests of up to `frames` frames, so that later calls allocate nothing.
    pub fn reserve(&mut self, frames: usize) {
        // a plan that cannot be made is reported by the request that needs it
        let _ = self.plan_for(frames.min(self.max_frames));
        let cfg = self.model.core_config();
        let (c, j, k, w) = (cfg.channels, cfg.joints(), cfg.contacts().len(), self.window);
        let grow = |v: &mut Vec<f32>, n: usize| v.reserve(n.saturating_sub(v.len()));
        grow(&mut self.x, w * c);
        grow(&mut self.window_x0, w * c);
        grow(&mut self.window_pos, w * 3 * j);
        grow(&mut self.window_contacts, w * k);
        grow(&mut self.motion_pos, frames * 3 * j);
        grow(&mut self.output, frames * 3 * j);
        grow(&mut self.contacts, frames * k);
        self.window_mask.reserve((w * c).saturating_sub(self.window_mask.len()));
        self.window_joints.reserve((w * j).saturating_sub(self.window_joints.len()));
        self.motion_joints.reserve((frames * j).saturating_sub(self.motion_joints.len()));
    }

    /// The contact channels of the last motion generated, `[frames, K]` for the contact
    /// joints of `Config::contacts` (1 planted, 0 not: the model's value, unrounded); empty
    /// for a model without them.
    pub fn contacts(&self) -> &[f32] {
        &self.contacts
    }

    /// The most frames one chunk of a [`Stream`] can hold (the window).
    pub fn max_chunk_frames(&self) -> usize {
        self.window
    }

    /// Start generating `req` window by window: each [`Stream::next_chunk`] runs one window
    /// and hands out the frames that became final, each chunk continuing the last through
    /// the overlap mask (the same frames, bit for bit, as [`Generator::generate`]).
    pub fn stream<'g, 'a>(&'g mut self, req: Request<'a>) -> Result<Stream<'g, 'm, 'a>, GenerateError> {
        let state = self.begin(&req)?;
        Ok(Stream { generator: self, req, state })
    }

    /// Check `req` and prepare its known parts and the output.
    pub(crate) fn begin(&mut self, req: &Request) -> Result<StreamState, GenerateError> {
        let cfg = self.model.core_config();
        let (pc, joints) = (3 * cfg.joints(), cfg.joints());
        let frames = req.frames;
        if frames == 0 {
            return refuse("frames", "a motion needs at least one frame");
        }
        if frames > self.max_frames {
            return refuse(
                "frames",
                format!("{frames} frames requested, the generator allows at most {}", self.max_frames),
            );
        }
        self.check_sampling(req, frames)?;
        self.plan_for(frames)?;
        self.prepare_known(req, frames, joints)?;
        // the motion in metres, absolute, filled window by window
        self.output.clear();
        self.output.resize(frames * pc, 0.0);
        self.contacts.clear();
        self.contacts.resize(frames * cfg.contacts().len(), 0.0);
        let windows = Windows { frames, window: self.window, overlap: self.overlap, multiple: cfg.frame_multiple() };
        Ok(StreamState { rng: Rng::new(req.seed), next: 0, emitted: 0, windows })
    }

    /// Everything of `req` the sampler will read, checked now rather than at its first window:
    /// steps, η, guidance (and room for it), the condition.
    fn check_sampling(&self, req: &Request, frames: usize) -> Result<(), GenerateError> {
        if req.guidance != 1.0 && self.plan.slots < 2 {
            return refuse("guidance", "this generator was made without guidance (or the model has no conditioning)");
        }
        mofusion_core::diffusion::check_method(self.model.core_config(), req.method, req.guidance)?;
        self.check_condition(req, frames)
    }

    /// Whether a stream begun for `old` can go on with `new`'s condition and sampler from its
    /// next window (the length, seed and known parts stay `old`'s: those frames are under way).
    pub(crate) fn check_change(&self, old: &Request, new: &Request) -> Result<(), GenerateError> {
        self.check_sampling(new, old.frames)
    }
}
