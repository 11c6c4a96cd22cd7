//! The generation API: a request (seed, length, sampler, guidance, condition, known parts)
//! in, a motion in metres out. Any length: padded to the U-Net's multiple and cropped, or cut
//! into overlapping windows whose overlap the mask holds to the previous window's frames.

mod backend;
mod feet;
mod request;
mod rigid;
mod windows;

pub use backend::Backend;
pub use feet::{lock_feet, BLEND_FRAMES};
pub use request::{Condition, GenerateError, KnownMotion, Motion, Request};
pub use rigid::rigid_bones;
pub use windows::{windows, Window, Windows};

use crate::model::Model;
use mofusion_core::config::RepresentationKind;
use mofusion_core::diffusion::{sample, Known, Sampling, Trace};
use mofusion_core::motion::{decode, encode, Heading};
use mofusion_core::plan::Workspace;
use mofusion_core::{Compute, Conditioning, Config, Context, NoProbe, Plan, Rng, UNet};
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

    /// Run window `st.next` of the request `st` was begun for.
    pub(crate) fn run_window(
        &mut self,
        st: &mut StreamState,
        req: &Request,
        progress: &mut dyn FnMut(Progress),
    ) -> Result<(), GenerateError> {
        let cfg = self.model.core_config();
        let (c, joints, k) = (cfg.channels, cfg.joints(), cfg.contacts().len());
        let pc = 3 * joints;
        let (mean, std) = (self.model.stats_mean(), self.model.stats_std());
        let cx = &*self.cx;
        let plan = self.plan.clone();
        let mut ws = Workspace::new(plan, &mut self.buf)?;
        let steps = match req.method {
            mofusion_core::Method::Ddim { steps, .. } => steps as usize,
            mofusion_core::Method::Ddpm => cfg.diffusion.steps as usize,
        };
        let wi = st.next;
        let w = st.windows.get(wi);
        // known parts of this window in metres: the request's, then the held overlap
        self.window_pos.clear();
        self.window_pos.resize(w.padded * pc, 0.0);
        self.window_joints.clear();
        self.window_joints.resize(w.padded * joints, false);
        let range = w.start * pc..(w.start + w.len) * pc;
        self.window_pos[..w.len * pc].copy_from_slice(&self.motion_pos[range.clone()]);
        self.window_joints[..w.len * joints]
            .copy_from_slice(&self.motion_joints[w.start * joints..(w.start + w.len) * joints]);
        // the overlap with the previous window: its first half is held by the mask (and kept
        // as the previous window made it), its second half generated anew and cross-faded from
        // the previous window's frames
        let hold = w.held.div_ceil(2);
        if hold > 0 {
            self.window_pos[..hold * pc].copy_from_slice(&self.output[w.start * pc..(w.start + hold) * pc]);
            self.window_joints[..hold * joints].fill(true);
        }
        // where the window's known frames stand in the world
        let mut anchor = anchor_of_window(&self.window_pos, &self.window_joints, self.hips, joints, w.len);
        let velocity = cfg.representation.kind == RepresentationKind::RootVelocity;
        if let (false, Some((_, h))) = (velocity, &mut anchor) {
            // root positions with unknown hips: the window is only translated
            if h.angle.is_nan() {
                h.angle = 0.0;
            }
        }
        if let (false, Some((_, h))) = (velocity, &anchor) {
            // root positions: the model knows windows that start at the origin facing +z, so
            // the known frames move there and the result back
            h.to_local(&mut self.window_pos[..w.len * pc]);
        }
        self.window_x0.clear();
        self.window_x0.resize(w.padded * c, 0.0);
        self.window_mask.clear();
        self.window_mask.resize(w.padded * c, false);
        encode(cfg, &self.window_pos, &self.window_joints, mean, std, &mut self.window_x0, &mut self.window_mask)?;
        let any_known = self.window_mask.iter().any(|&m| m);
        set_condition(&self.unet, cx, &mut ws, req, &w, cfg)?;
        let known = any_known.then(|| Known { x0: &self.window_x0, mask: &self.window_mask });
        let s = Sampling { method: req.method, guidance: req.guidance, known };
        self.x.clear();
        self.x.resize(w.padded * c, 0.0);
        let windows = st.windows.count();
        let mut trace = Reporter(|step| progress(Progress { window: wi, windows, step, steps }));
        sample(&self.unet, cx, &mut ws, w.padded, &s, &mut st.rng, &mut self.x, &mut trace)?;
        self.window_contacts.clear();
        self.window_contacts.resize(w.len * k, 0.0);
        let new = &mut self.window_pos[..w.len * pc];
        decode(cfg, &self.x[..w.len * c], mean, std, new, &mut self.window_contacts)?;
        // a finite x₀ far outside the data decodes to a motion no caller should be handed
        mofusion_core::error::check_bounded("generated motion (metres)", new, MAX_POSITION_M)?;
        match (velocity, &anchor) {
            (false, Some((_, h))) => h.to_world(new),
            // root velocity: the window was integrated from the origin facing +z; move it so
            // that its anchor frame stands where the known one does
            (true, Some((f, h))) => {
                let frame = &new[f * pc..(f + 1) * pc];
                let own = match self.hips {
                    Some((l, r)) => Heading::of(frame, l, r),
                    None => Heading { x: frame[0] as f64, z: frame[2] as f64, angle: 0.0 },
                };
                let to = if h.angle.is_nan() { Heading { angle: own.angle, ..*h } } else { *h };
                own.to_local(new);
                to.to_world(new);
            }
            (_, None) => {}
        }
        let blend = w.held - hold;
        for (f, (o, n)) in self.output[range].chunks_exact_mut(pc).zip(new.chunks_exact(pc)).enumerate() {
            if f < hold {
                // held: already handed out by a stream, kept as it was
                continue;
            }
            if f < w.held {
                // a raised cosine: no jump in velocity where the fade starts or ends
                let t = (f - hold + 1) as f64 / (blend + 1) as f64;
                let a = (0.5 - 0.5 * (core::f64::consts::PI * t).cos()) as f32;
                o.iter_mut().zip(n).for_each(|(o, n)| *o += a * (n - *o));
            } else {
                o.copy_from_slice(n);
            }
        }
        let first = hold.min(w.len);
        self.contacts[(w.start + first) * k..(w.start + w.len) * k].copy_from_slice(&self.window_contacts[first * k..]);
        st.next += 1;
        Ok(())
    }

    fn check_condition(&self, req: &Request, frames: usize) -> Result<(), GenerateError> {
        let cfg = self.model.core_config();
        match (cfg.conditioning.kind, req.condition) {
            (Conditioning::None, Condition::None) => Ok(()),
            (Conditioning::Audio, Condition::Audio { mel, tokens }) => {
                let need = cfg.tokens_covering(frames);
                if mel.len() != tokens * cfg.conditioning.input_dim {
                    return refuse(
                        "condition",
                        format!("{} mel values for {tokens} frames of {} bands", mel.len(), cfg.conditioning.input_dim),
                    );
                }
                if tokens < need {
                    return refuse(
                        "condition",
                        // the rate is named: a model reading more frames a second than the
                        // music has is told apart from music that is too short
                        format!(
                            "{tokens} mel frames of music cover {:.2} s at the model's {} frames a second; \
                             {frames} frames of motion ({:.2} s) need {need}",
                            tokens as f64 / cfg.conditioning.tokens_per_second,
                            cfg.conditioning.tokens_per_second,
                            frames as f64 / cfg.fps
                        ),
                    );
                }
                Ok(())
            }
            (Conditioning::Text, Condition::Text { .. }) => Ok(()),
            (kind, _) => refuse("condition", format!("this model takes a condition of kind `{}`", kind.as_str())),
        }
    }

    /// The request's known parts in metres (unknown entries zero), for the whole motion; a
    /// refused request changes nothing (a stream under way keeps its own).
    fn prepare_known(&mut self, req: &Request, frames: usize, joints: usize) -> Result<(), GenerateError> {
        if let Some(k) = req.known {
            check_known(&k, frames, joints)?;
        }
        let c = 3 * joints;
        self.motion_pos.clear();
        self.motion_pos.resize(frames * c, 0.0);
        self.motion_joints.clear();
        self.motion_joints.resize(frames * joints, false);
        let Some(k) = req.known else { return Ok(()) };
        self.motion_joints.copy_from_slice(k.mask);
        // unknown entries may hold anything: keep the known ones only
        for ((p, &v), i) in self.motion_pos.iter_mut().zip(k.positions).zip(0..) {
            *p = if k.mask[i / 3] { v } else { 0.0 };
        }
        Ok(())
    }
}

/// Whether `k` fits a motion of `frames` × `joints` and holds only finite, bounded positions
/// where its mask is set.
fn check_known(k: &KnownMotion, frames: usize, joints: usize) -> Result<(), GenerateError> {
    let c = 3 * joints;
    if k.mask.len() != frames * joints {
        return refuse(
            "known.mask",
            format!("{} values; the motion [{frames} frames, {joints} joints] needs {}", k.mask.len(), frames * joints),
        );
    }
    if k.positions.len() != frames * c {
        return refuse(
            "known.positions",
            format!("{} values; the motion [{frames}, {joints}, 3] needs {}", k.positions.len(), frames * c),
        );
    }
    for (i, &m) in k.mask.iter().enumerate() {
        if m && k.positions[3 * i..3 * i + 3].iter().any(|v| !v.is_finite()) {
            return refuse(
                "known.positions",
                format!("NaN or infinity at frame {}, joint {}, which the mask marks known", i / joints, i % joints),
            );
        }
        if m && k.positions[3 * i..3 * i + 3].iter().any(|v| v.abs() > MAX_POSITION_M) {
            return refuse(
                "known.positions",
                format!(
                    "a coordinate beyond ±{MAX_POSITION_M:e} m at frame {}, joint {}: not a motion",
                    i / joints,
                    i % joints
                ),
            );
        }
    }
    Ok(())
}

/// The window's first frame whose root is known (`pos` metres, `known` `[frames, J]`) and
/// its heading there: position and facing when both hips are known too, else position alone
/// (the angle NaN for "unknown"); `None` when nothing is known (the model's own frame).
fn anchor_of_window(
    pos: &[f32],
    known: &[bool],
    hips: Option<(usize, usize)>,
    joints: usize,
    len: usize,
) -> Option<(usize, Heading)> {
    let f = (0..len).find(|&f| known[f * joints])?;
    let frame = &pos[f * 3 * joints..(f + 1) * 3 * joints];
    match hips {
        Some((l, r)) if known[f * joints + l] && known[f * joints + r] => Some((f, Heading::of(frame, l, r))),
        _ => Some((f, Heading { x: frame[0] as f64, z: frame[2] as f64, angle: f64::NAN })),
    }
}

/// Prepare the context slots for one window: the audio frames of its time span, or the text.
fn set_condition(
    unet: &UNet,
    cx: &dyn Compute,
    ws: &mut Workspace,
    req: &Request,
    w: &Window,
    cfg: &Config,
) -> Result<(), GenerateError> {
    let guided = req.guidance != 1.0;
    match req.condition {
        Condition::None => unet.set_context(cx, ws, None, &mut NoProbe)?,
        Condition::Audio { mel, tokens } => {
            let bands = cfg.conditioning.input_dim;
            let t0 = cfg.token_at(w.start).min(tokens - 1);
            let t1 = cfg.tokens_covering(w.start + w.padded).clamp(t0 + 1, tokens);
            let ctx = Context { features: &mel[t0 * bands..t1 * bands], tokens: t1 - t0, mask: None };
            unet.set_context(cx, ws, Some(ctx), &mut NoProbe)?;
            if guided {
                unet.set_null_context(cx, ws, t1 - t0, None)?;
            }
        }
        Condition::Text { features, tokens, mask } => {
            unet.set_context(cx, ws, Some(Context { features, tokens, mask }), &mut NoProbe)?;
            if guided {
                unet.set_null_context(cx, ws, tokens, mask)?;
            }
        }
    }
    Ok(())
}

/// A generation under way, window by window (see [`Generator::stream`]).
pub struct Stream<'g, 'm, 'a> {
    generator: &'g mut Generator<'m>,
    req: Request<'a>,
    state: StreamState,
}

impl<'a> Stream<'_, '_, 'a> {
    /// From the next window on, generate with `req`'s condition, sampler and guidance: the
    /// next window holds the frames already generated through the overlap mask, so the motion
    /// goes on from where it is (its length, seed and known parts stay the first request's).
    /// A refused change leaves the stream as it was.
    pub fn change(&mut self, req: Request<'a>) -> Result<(), GenerateError> {
        self.generator.check_change(&self.req, &req)?;
        self.req = Request { frames: self.req.frames, seed: self.req.seed, known: self.req.known, ..req };
        Ok(())
    }

    /// Run the next window and write the frames that became final into `out` (`[frames,
    /// joints, 3]`, at least [`Generator::max_chunk_frames`] frames long); returns their range
    /// in the whole motion, `None` once every frame has been handed out.
    pub fn next_chunk(&mut self, out: &mut [f32]) -> Result<Option<core::ops::Range<usize>>, GenerateError> {
        self.generator.next_chunk(&mut self.state, &self.req, out, &mut |_| {})
    }
}

/// Where a generation is: its RNG, the next window to run, the frames handed out so far.
#[derive(Clone, Debug)]
pub(crate) struct StreamState {
    rng: Rng,
    next: usize,
    emitted: usize,
    windows: Windows,
}

impl Generator<'_> {
    /// Run the next window of `st` (begun for `req`) and copy the frames that became final
    /// into `out`; `None` once every frame has been handed out.
    pub(crate) fn next_chunk(
        &mut self,
        st: &mut StreamState,
        req: &Request,
        out: &mut [f32],
        progress: &mut dyn FnMut(Progress),
    ) -> Result<Option<core::ops::Range<usize>>, GenerateError> {
        if st.next >= st.windows.count() {
            return Ok(None);
        }
        // output frames are [joints, 3] whatever the model's channels are
        let c = 3 * self.model.core_config().joints();
        let end = st.windows.final_after(st.next);
        let need = (end - st.emitted) * c;
        if out.len() < need {
            return refuse(
                "out",
                format!("{} values; this chunk of {} frames needs {need}", out.len(), end - st.emitted),
            );
        }
        self.run_window(st, req, progress)?;
        out[..need].copy_from_slice(&self.output[st.emitted * c..end * c]);
        let range = st.emitted..end;
        st.emitted = end;
        Ok(Some(range))
    }
}

/// Where a generation is: after `step` of `steps` denoising steps of window `window` (from 0)
/// of `windows`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Progress {
    pub window: usize,
    pub windows: usize,
    pub step: usize,
    pub steps: usize,
}

impl Progress {
    /// The fraction done, 0..=1.
    pub fn fraction(&self) -> f64 {
        (self.window * self.steps + self.step) as f64 / (self.windows * self.steps).max(1) as f64
    }
}

/// The sampler's trace as a progress callback (step 0 is the start).
struct Reporter<F: FnMut(usize)>(F);

impl<F: FnMut(usize)> Trace for Reporter<F> {
    fn step(&mut self, index: usize, _t: Option<u32>, _x: &[f32]) {
        (self.0)(index);
    }
}
