//! A generation handed out window by window, and how far along it is.

use super::request::refuse;
use super::{GenerateError, Generator, Request, Windows};
use mofusion_core::diffusion::Trace;
use mofusion_core::Rng;

/// A generation under way, window by window (see [`Generator::stream`]).
pub struct Stream<'g, 'm, 'a> {
    pub(super) generator: &'g mut Generator<'m>,
    pub(super) req: Request<'a>,
    pub(super) state: StreamState,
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
    pub(super) rng: Rng,
    pub(super) next: usize,
    pub(super) emitted: usize,
    pub(super) windows: Windows,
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
pub(super) struct Reporter<F: FnMut(usize)>(pub(super) F);

impl<F: FnMut(usize)> Trace for Reporter<F> {
    fn step(&mut self, index: usize, _t: Option<u32>, _x: &[f32]) {
        (self.0)(index);
    }
}
