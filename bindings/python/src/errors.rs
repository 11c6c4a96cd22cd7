//! The runtime's refusals as typed Python exceptions (`mofusion.errors`), carrying its message.

use pyo3::prelude::*;

/// Which exception of `mofusion/errors.py` a refusal raises.
#[derive(Clone, Copy, Debug)]
pub enum Kind {
    /// A model or text-encoder file that cannot be read or is not valid.
    Model,
    /// A prompt the model file's bank does not hold.
    Prompt,
    /// A request the generator refuses (length, sampler, guidance, condition, known parts).
    Request,
    /// An input that cannot be read: music, a motion, a robot description or mapping.
    Input,
    /// An output that cannot be written.
    Output,
    /// Retargeting refused the motion or the robot.
    Robot,
}

impl Kind {
    fn class(self) -> &'static str {
        match self {
            Kind::Model => "ModelError",
            Kind::Prompt => "PromptError",
            Kind::Request => "RequestError",
            Kind::Input => "InputError",
            Kind::Output => "OutputError",
            Kind::Robot => "RobotError",
        }
    }
}

/// The exception of `kind` with `message`.
pub fn error(kind: Kind, message: impl Into<String>) -> PyErr {
    let message = message.into();
    Python::attach(|py| {
        let made = py
            .import("mofusion.errors")
            .and_then(|m| m.getattr(kind.class()))
            .and_then(|class| class.call1((message.clone(),)));
        match made {
            Ok(value) => PyErr::from_value(value),
            // the package is broken (errors.py missing): say so with the message itself
            Err(e) => pyo3::exceptions::PyRuntimeError::new_err(format!("{message} (and mofusion.errors: {e})")),
        }
    })
}

/// `Result<T, E: Display>` → the exception of `kind`.
pub trait OrRaise<T> {
    fn or_raise(self, kind: Kind) -> PyResult<T>;
}

impl<T, E: std::fmt::Display> OrRaise<T> for Result<T, E> {
    fn or_raise(self, kind: Kind) -> PyResult<T> {
        self.map_err(|e| error(kind, e.to_string()))
    }
}
