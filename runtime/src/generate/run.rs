//! One window of a generation: its known frames (the request's and the held overlap), the
//! sampler, then the new frames placed in the world and cross-faded into the motion.

use super::stream::{Progress, Reporter, StreamState};
use super::{Condition, GenerateError, Generator, Request, Window, MAX_POSITION_M};
use mofusion_core::config::RepresentationKind;
use mofusion_core::diffusion::{sample, Known, Sampling};
use mofusion_core::motion::{decode, encode, Heading};
use mofusion_core::plan::Workspace;
use mofusion_core::{Compute, Config, Context, NoProbe, UNet};

impl Generator<'_> {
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
        let steps = match req.method {
            mofusion_core::Method::Ddim { steps, .. } => steps as usize,
            mofusion_core::Method::Ddpm => cfg.diffusion.steps as usize,
        };
        let wi = st.next;
        let w = st.windows.get(wi);
        let hold = self.known_of_window(&w, pc, joints);
        let velocity = cfg.representation.kind == RepresentationKind::RootVelocity;
        let anchor = self.anchor_known(&w, joints, velocity);
        self.window_x0.clear();
        self.window_x0.resize(w.padded * c, 0.0);
        self.window_mask.clear();
        self.window_mask.resize(w.padded * c, false);
        encode(cfg, &self.window_pos, &self.window_joints, mean, std, &mut self.window_x0, &mut self.window_mask)?;
        let any_known = self.window_mask.iter().any(|&m| m);
        let cx = &*self.cx;
        let plan = self.plan.clone();
        let mut ws = Workspace::new(plan, &mut self.buf)?;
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
        place(new, pc, self.hips, velocity, anchor);
        self.fade_in(&w, hold, pc);
        let first = hold.min(w.len);
        self.contacts[(w.start + first) * k..(w.start + w.len) * k].copy_from_slice(&self.window_contacts[first * k..]);
        st.next += 1;
        Ok(())
    }

    /// The window's known parts in metres, the request's and then the held overlap with the
    /// previous window; returns the frames held.
    fn known_of_window(&mut self, w: &Window, pc: usize, joints: usize) -> usize {
        self.window_pos.clear();
        self.window_pos.resize(w.padded * pc, 0.0);
        self.window_joints.clear();
        self.window_joints.resize(w.padded * joints, false);
        self.window_pos[..w.len * pc].copy_from_slice(&self.motion_pos[w.start * pc..(w.start + w.len) * pc]);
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
        hold
    }

    /// Where the window's known frames stand in the world; with root positions, the known
    /// frames moved to the origin facing +z, where the model knows windows to start.
    fn anchor_known(&mut self, w: &Window, joints: usize, velocity: bool) -> Option<(usize, Heading)> {
        let mut anchor = anchor_of_window(&self.window_pos, &self.window_joints, self.hips, joints, w.len);
        if let (false, Some((_, h))) = (velocity, &mut anchor) {
            // root positions with unknown hips: the window is only translated
            if h.angle.is_nan() {
                h.angle = 0.0;
            }
            h.to_local(&mut self.window_pos[..w.len * 3 * joints]);
        }
        anchor
    }

    /// The window's new frames (in `window_pos`) into the motion: the held ones kept as they
    /// were handed out, the rest of the overlap cross-faded, the others copied.
    fn fade_in(&mut self, w: &Window, hold: usize, pc: usize) {
        let new = &self.window_pos[..w.len * pc];
        let blend = w.held - hold;
        let out = &mut self.output[w.start * pc..(w.start + w.len) * pc];
        for (f, (o, n)) in out.chunks_exact_mut(pc).zip(new.chunks_exact(pc)).enumerate() {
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
    }
}

/// The decoded window `new` moved to where its anchor stands: with root positions back from
/// the model's frame; with root velocity (integrated from the origin facing +z) so that its
/// anchor frame stands where the known one does.
fn place(new: &mut [f32], pc: usize, hips: Option<(usize, usize)>, velocity: bool, anchor: Option<(usize, Heading)>) {
    match (velocity, &anchor) {
        (false, Some((_, h))) => h.to_world(new),
        (true, Some((f, h))) => {
            let frame = &new[f * pc..(f + 1) * pc];
            let own = match hips {
                Some((l, r)) => Heading::of(frame, l, r),
                None => Heading { x: frame[0] as f64, z: frame[2] as f64, angle: 0.0 },
            };
            let to = if h.angle.is_nan() { Heading { angle: own.angle, ..*h } } else { *h };
            own.to_local(new);
            to.to_world(new);
        }
        (_, None) => {}
    }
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
