//! `mofusion.Motion`: joint positions as NumPy arrays (the runtime's buffers, not copies), and
//! what can be done with one: write it, evaluate it.

use crate::errors::{error, Kind};
use numpy::{PyArray2, PyArray3, PyArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Arc;

/// A motion of a model's skeleton: absolute joint positions in metres, y up.
#[pyclass(module = "mofusion", frozen)]
pub struct Motion {
    /// float32 ``[frames, joints, 3]``
    #[pyo3(get)]
    positions: Py<PyArray3<f32>>,
    /// float32 ``[frames, contact joints]``: the model's predicted floor contact of each of
    /// :attr:`contact_joints` (above 0.5: planted); ``[frames, 0]`` for a model without them.
    #[pyo3(get)]
    contacts: Py<PyArray2<f32>>,
    /// The joints whose contact the model predicts.
    #[pyo3(get)]
    contact_joints: Vec<usize>,
    /// Frames per second.
    #[pyo3(get)]
    fps: f64,
    /// Seconds the runtime's generator took to make it (None for a motion made from arrays):
    /// the rest of `Model.generate`'s wall time is the Python call's own.
    #[pyo3(get)]
    pub generate_seconds: Option<f64>,
    pub model: Arc<mofusion::Model>,
}

impl Motion {
    /// Hand the runtime's motion to NumPy: its buffers become the arrays' (no copy).
    pub fn from_runtime(py: Python<'_>, m: mofusion::Motion, model: Arc<mofusion::Model>) -> PyResult<Motion> {
        let k = m.contact_joints.len();
        let positions = ndarray::Array3::from_shape_vec((m.frames, m.joints, 3), m.positions)
            .map_err(|e| error(Kind::Request, e.to_string()))?;
        let contacts = ndarray::Array2::from_shape_vec((m.frames, k), m.contacts)
            .map_err(|e| error(Kind::Request, e.to_string()))?;
        Ok(Motion {
            positions: PyArray3::from_owned_array(py, positions).unbind(),
            contacts: PyArray2::from_owned_array(py, contacts).unbind(),
            contact_joints: m.contact_joints,
            fps: m.fps,
            generate_seconds: None,
            model,
        })
    }

    /// The runtime's motion (a copy of the arrays as they are now).
    pub fn to_runtime(&self, py: Python<'_>) -> PyResult<mofusion::Motion> {
        let p = self.positions.bind(py).readonly();
        let c = self.contacts.bind(py).readonly();
        let shape = p.as_array().shape().to_vec();
        let positions = p.as_array().iter().copied().collect();
        let contacts = c.as_array().iter().copied().collect();
        Ok(mofusion::Motion {
            fps: self.fps,
            frames: shape[0],
            joints: shape[1],
            positions,
            contact_joints: self.contact_joints.clone(),
            contacts,
        })
    }
}

/// Write `m` to `path` by its extension, as `mofusion generate -o` does.
pub fn write(py: Python<'_>, m: &Motion, path: &std::path::Path, rigid: bool) -> PyResult<Vec<String>> {
    mofusion::io::motion::check_output(path).map_err(|e| error(Kind::Output, e))?;
    let motion = m.to_runtime(py)?;
    let skeleton = &m.model.config.file.skeleton;
    let options = mofusion::io::motion::BvhOptions { translations: !rigid };
    py.detach(|| mofusion::io::motion::write(path, &motion, skeleton, options)).map_err(|e| error(Kind::Output, e))
}

/// The per-motion figures of `mofusion eval` (the same names and values as its JSON).
pub fn figures<'py>(py: Python<'py>, m: &Motion) -> PyResult<Bound<'py, PyDict>> {
    let motion = m.to_runtime(py)?;
    if motion.frames < 4 {
        return Err(error(Kind::Input, format!("{} frames; the metrics need at least 4", motion.frames)));
    }
    let sk = &m.model.config.file.skeleton;
    let rig = mofusion::eval::Rig::new(&sk.parents, &sk.mirror, &sk.names).with_rest(&sk.offsets);
    let k = py.detach(|| mofusion::eval::kinematics(&motion.positions, motion.joints, motion.fps, &rig, None));
    let d = PyDict::new(py);
    for (name, v) in k.figures() {
        if name == "contact_steps" {
            d.set_item(name, v as u64)?;
        } else if v.is_finite() {
            d.set_item(name, v)?;
        } else {
            d.set_item(name, py.None())?;
        }
    }
    Ok(d)
}

#[pymethods]
impl Motion {
    /// Frames of the motion.
    #[getter]
    fn frames(&self, py: Python<'_>) -> usize {
        self.positions.bind(py).dims()[0]
    }

    /// Joints of the motion.
    #[getter]
    fn joints(&self, py: Python<'_>) -> usize {
        self.positions.bind(py).dims()[1]
    }

    /// The skeleton's joint names, in the order of :attr:`positions`' second axis.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.model.config.file.skeleton.names.clone()
    }

    /// Length in seconds.
    #[getter]
    fn seconds(&self, py: Python<'_>) -> f64 {
        self.frames(py) as f64 / self.fps
    }

    /// Write the motion by the extension of ``path``: ``.npy`` (float32 ``[frames, joints,
    /// 3]``, with ``NAME.contacts.npy`` beside it for a model with contacts), ``.json``,
    /// ``.csv`` or ``.bvh``. Atomic: the file is whole or not there.
    ///
    /// Args:
    ///     path: the output file.
    ///     rigid: for ``.bvh``, rotations only on the rest skeleton (else position channels
    ///         on every joint give the positions back exactly).
    ///
    /// Returns:
    ///     list[str]: warnings (e.g. how far the rest bones are from the motion's).
    ///
    /// Raises:
    ///     OutputError: the path's folder does not exist, the extension is not one of these,
    ///         or the file cannot be written.
    #[pyo3(signature = (path, *, rigid = false))]
    fn write(&self, py: Python<'_>, path: std::path::PathBuf, rigid: bool) -> PyResult<Vec<String>> {
        write(py, self, &path, rigid)
    }

    fn __len__(&self, py: Python<'_>) -> usize {
        self.frames(py)
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        format!("<mofusion.Motion {} frames × {} joints at {} fps>", self.frames(py), self.joints(py), self.fps)
    }
}
