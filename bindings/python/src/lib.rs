//! The `mofusion` Python package's native module (`mofusion._mofusion`): the runtime's models,
//! generation, streams, evaluation, motion files and robots, with NumPy arrays in and out and
//! the GIL released while the runtime works. `python/mofusion/` is the package around it.

mod engine;
mod errors;
mod model;
mod motion;
mod request;
mod robot;
mod stream;
mod text;

use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The figures ``mofusion eval --json`` reports for one motion (its ``motions[i]`` entry):
/// bone-length std (mm), left/right asymmetry (mm), foot slide per contact step (cm; mean,
/// worst, steps), below floor (cm), jitter (m/s³; all, root, limbs), speed (m/s), lean (°),
/// hand and foot lift (m). A figure the skeleton cannot give is None.
///
/// Raises:
///     InputError: the motion has fewer than 4 frames.
#[pyfunction]
#[pyo3(name = "eval")]
fn eval_motion<'py>(py: Python<'py>, motion: PyRef<'py, motion::Motion>) -> PyResult<Bound<'py, PyDict>> {
    motion::figures(py, &motion)
}

/// Write ``motion`` as a BVH file: rotations solved from the positions on the model's rest
/// skeleton, with position channels on every joint (``rigid=False``: the file gives the
/// positions back exactly) or rotations only (``rigid=True``). Returns the warnings.
///
/// Raises:
///     OutputError: ``path`` does not end in ``.bvh`` or cannot be written.
#[pyfunction]
#[pyo3(signature = (motion, path, *, rigid = false))]
fn write_bvh(
    py: Python<'_>,
    motion: PyRef<'_, motion::Motion>,
    path: std::path::PathBuf,
    rigid: bool,
) -> PyResult<Vec<String>> {
    if !path.extension().is_some_and(|e| e.eq_ignore_ascii_case("bvh")) {
        return Err(errors::error(errors::Kind::Output, format!("{}: a BVH file must end in .bvh", path.display())));
    }
    motion::write(py, &motion, &path, rigid)
}

#[pymodule]
fn _mofusion(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<model::Model>()?;
    m.add_class::<motion::Motion>()?;
    m.add_class::<stream::Stream>()?;
    m.add_class::<text::TextEncoder>()?;
    m.add_class::<robot::Trajectory>()?;
    m.add_function(wrap_pyfunction!(eval_motion, m)?)?;
    m.add_function(wrap_pyfunction!(write_bvh, m)?)?;
    m.add_function(wrap_pyfunction!(robot::retarget, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
