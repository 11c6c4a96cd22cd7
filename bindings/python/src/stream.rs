//! `mofusion.Stream`: a motion chunk by chunk. The generator lives on a thread of its own
//! (it borrows the model and the request's values, which a Python object cannot lend); each
//! `next()` asks it for one window, so a `change()` takes effect exactly at the next chunk.

use crate::engine::Engine;
use crate::errors::{error, Kind};
use crate::request::{job, Args, Job};
use crate::text::TextEncoder;
use mofusion::{Generator, GeneratorOptions};
use numpy::PyArray3;
use pyo3::prelude::*;
use std::sync::mpsc::{channel, Receiver, Sender};
use std::sync::{Arc, Mutex, OnceLock};

enum Command {
    Next,
    Change(Box<Job>),
}

enum Reply {
    Started,
    Chunk(usize, Vec<f32>),
    End,
    Changed,
    Failed(Kind, String),
}

/// Every job a stream has had: a request borrows its job's values for as long as the stream
/// runs, and an append-only list of shared links lets a change add one while the earlier
/// ones stay borrowed.
struct Link {
    job: Job,
    next: OnceLock<Box<Link>>,
}

fn worker(
    model: Arc<mofusion::Model>,
    engine: Engine,
    first: Job,
    options: GeneratorOptions,
    commands: Receiver<Command>,
    replies: Sender<Reply>,
) {
    let refused = |e: &dyn std::fmt::Display| Reply::Failed(Kind::Request, e.to_string());
    let head = Link { job: first, next: OnceLock::new() };
    let joints = model.core_config().joints();
    let backend = engine.backend(&model);
    let mut g = match Generator::new(&model, &backend, options) {
        Ok(g) => g,
        Err(e) => return drop(replies.send(refused(&e))),
    };
    let mut chunk = vec![0.0f32; g.max_chunk_frames() * joints * 3];
    let mut stream = match head.job.request(&model).map_err(|e| Reply::Failed(Kind::Prompt, e.to_string())) {
        Ok(req) => match g.stream(req) {
            Ok(s) => s,
            Err(e) => return drop(replies.send(refused(&e))),
        },
        Err(r) => return drop(replies.send(r)),
    };
    if replies.send(Reply::Started).is_err() {
        return;
    }
    let mut last = &head;
    // ends when the Python object (the commands' sender) is gone
    for command in commands {
        let reply = match command {
            Command::Next => match stream.next_chunk(&mut chunk) {
                Ok(Some(range)) => Reply::Chunk(range.start, chunk[..range.len() * joints * 3].to_vec()),
                Ok(None) => Reply::End,
                Err(e) => refused(&e),
            },
            Command::Change(job) => {
                let _ = last.next.set(Box::new(Link { job: *job, next: OnceLock::new() }));
                last = last.next.get().expect("just set");
                match last.job.request(&model) {
                    Ok(req) => match stream.change(req) {
                        Ok(()) => Reply::Changed,
                        Err(e) => refused(&e),
                    },
                    Err(e) => Reply::Failed(Kind::Prompt, e.to_string()),
                }
            }
        };
        if replies.send(reply).is_err() {
            return;
        }
    }
}

/// A motion being generated window by window: iterate it for ``(start_frame, positions)``
/// chunks, float32 ``[n, joints, 3]`` each, final as they come (the same bits as
/// :meth:`Model.generate` of the same request).
#[pyclass(module = "mofusion", frozen)]
pub struct Stream {
    commands: Mutex<Option<Sender<Command>>>,
    replies: Mutex<Receiver<Reply>>,
    model: Arc<mofusion::Model>,
    frames: usize,
}

impl Stream {
    pub fn start(
        py: Python<'_>,
        model: Arc<mofusion::Model>,
        engine: Engine,
        job: Job,
        options: GeneratorOptions,
    ) -> PyResult<Stream> {
        let (commands, their_commands) = channel();
        let (their_replies, replies) = channel();
        let frames = job.frames;
        let m = model.clone();
        std::thread::Builder::new()
            .name("mofusion-stream".into())
            .spawn(move || worker(m, engine, job, options, their_commands, their_replies))
            .map_err(|e| error(Kind::Request, format!("cannot start the stream's thread: {e}")))?;
        let s = Stream { commands: Mutex::new(Some(commands)), replies: Mutex::new(replies), model, frames };
        match s.ask(py, None)? {
            Reply::Started => Ok(s),
            _ => Err(error(Kind::Request, "the stream's thread answered out of turn")),
        }
    }

    /// Send `command` (none: only wait) and wait for the answer, the GIL released.
    fn ask(&self, py: Python<'_>, command: Option<Command>) -> PyResult<Reply> {
        let gone = || error(Kind::Request, "the stream has ended");
        if let Some(c) = command {
            let commands = self.commands.lock().map_err(|_| gone())?;
            commands.as_ref().ok_or_else(gone)?.send(c).map_err(|_| gone())?;
        }
        let replies = &self.replies;
        // locked with the GIL released: another Python thread may be waiting on it
        let reply = py.detach(|| replies.lock().map_err(|_| ()).and_then(|r| r.recv().map_err(|_| ())));
        match reply {
            Ok(Reply::Failed(kind, message)) => Err(error(kind, message)),
            Ok(r) => Ok(r),
            Err(()) => Err(gone()),
        }
    }
}

#[pymethods]
impl Stream {
    /// Frames of the whole motion.
    #[getter]
    fn frames(&self) -> usize {
        self.frames
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__<'py>(&self, py: Python<'py>) -> PyResult<Option<(usize, Bound<'py, PyArray3<f32>>)>> {
        match self.ask(py, Some(Command::Next))? {
            Reply::Chunk(start, values) => {
                let joints = self.model.core_config().joints();
                let n = values.len() / (joints * 3);
                let a = ndarray::Array3::from_shape_vec((n, joints, 3), values)
                    .map_err(|e| error(Kind::Request, e.to_string()))?;
                Ok(Some((start, PyArray3::from_owned_array(py, a))))
            }
            Reply::End => {
                // the thread is done: let it go
                if let Ok(mut c) = self.commands.lock() {
                    c.take();
                }
                Ok(None)
            }
            _ => Err(error(Kind::Request, "the stream's thread answered out of turn")),
        }
    }

    /// From the next chunk on, generate with a new condition, sampler or guidance: the next
    /// window holds the frames already generated, so the motion goes on from where it is (its
    /// length, seed and known parts stay the first request's). A refused change raises and
    /// leaves the stream as it was.
    ///
    /// Args:
    ///     prompt, text, text_encoder, condition: the new condition, as for
    ///         :meth:`Model.generate`.
    ///     steps, eta, guidance: the new sampler and guidance (default: the model's).
    #[pyo3(signature = (*, prompt=None, text=None, text_encoder=None, condition=None, steps=None, eta=None,
        guidance=None))]
    #[allow(clippy::too_many_arguments)]
    fn change(
        &self,
        py: Python<'_>,
        prompt: Option<String>,
        text: Option<String>,
        text_encoder: Option<PyRef<'_, TextEncoder>>,
        condition: Option<Bound<'_, PyAny>>,
        steps: Option<u32>,
        eta: Option<f32>,
        guidance: Option<f32>,
    ) -> PyResult<()> {
        let args = Args {
            prompt,
            text,
            text_encoder,
            condition,
            music: None,
            sample_rate: None,
            seconds: None,
            frames: Some(self.frames),
            steps,
            eta,
            spacing: "trailing".into(),
            ddpm: false,
            seed: 0,
            guidance,
            known: None,
            mask: None,
            foot_lock: false,
            rigid: false,
        };
        let job = job(py, &self.model, args)?;
        match self.ask(py, Some(Command::Change(Box::new(job))))? {
            Reply::Changed => Ok(()),
            _ => Err(error(Kind::Request, "the stream's thread answered out of turn")),
        }
    }
}
