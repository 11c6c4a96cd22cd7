//! `mofusion.retarget`: a motion → a robot's joint trajectory at its control rate, as
//! `mofusion retarget` makes it.

use crate::errors::{error, Kind};
use crate::motion::Motion;
use mofusion::robot::{planted, retarget as solve, Mapping, RetargetOptions, Robot};
use numpy::{PyArray1, PyArray2};
use pyo3::prelude::*;

/// A robot's trajectory: per control frame the root pose and the joint angles, within every
/// joint's position and velocity limits.
#[pyclass(module = "mofusion", frozen)]
pub struct Trajectory {
    t: mofusion::robot::Trajectory,
}

#[pymethods]
impl Trajectory {
    /// The robot's name.
    #[getter]
    fn robot(&self) -> &str {
        &self.t.robot
    }

    /// Control frames per second.
    #[getter]
    fn rate(&self) -> f64 {
        self.t.rate
    }

    /// The human → robot scale used.
    #[getter]
    fn scale(&self) -> f64 {
        self.t.scale
    }

    /// Control frames.
    #[getter]
    fn frames(&self) -> usize {
        self.t.frames
    }

    /// The moving joints, in the order of :attr:`q`'s columns (the robot file's order).
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        self.t.joint_names.clone()
    }

    /// Joint positions, float64 ``[frames, joints]``, rad (m for a prismatic joint).
    #[getter]
    fn q<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let a = ndarray::Array2::from_shape_vec((self.t.frames, self.t.joint_names.len()), self.t.q.clone())
            .map_err(|e| error(Kind::Robot, e.to_string()))?;
        Ok(PyArray2::from_owned_array(py, a))
    }

    /// The root (pelvis) pose, float64 ``[frames, 7]``: ``x y z`` (m, z up) and the unit
    /// quaternion ``qw qx qy qz``.
    #[getter]
    fn root<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let values: Vec<f64> = self.t.root.iter().flatten().copied().collect();
        let a = ndarray::Array2::from_shape_vec((self.t.frames, 7), values)
            .map_err(|e| error(Kind::Robot, e.to_string()))?;
        Ok(PyArray2::from_owned_array(py, a))
    }

    /// The mapped feet's bodies, in the order of :attr:`planted`'s columns.
    #[getter]
    fn feet(&self) -> Vec<String> {
        self.t.feet.clone()
    }

    /// Per frame and foot, whether it is planted: bool ``[frames, feet]``.
    #[getter]
    fn planted<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<bool>>> {
        let a = ndarray::Array2::from_shape_vec((self.t.frames, self.t.feet.len()), self.t.planted.clone())
            .map_err(|e| error(Kind::Robot, e.to_string()))?;
        Ok(PyArray2::from_owned_array(py, a))
    }

    /// Per frame, the IK targets' root-mean-square miss, m.
    #[getter]
    fn rms<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_vec(py, self.t.rms.clone())
    }

    /// The column names of :meth:`table` (and of the ``.csv`` / ``.npy`` files).
    #[pyo3(signature = (*, qpos = false))]
    fn columns(&self, qpos: bool) -> Vec<String> {
        self.t.columns(qpos)
    }

    /// The trajectory as one table, float64 ``[frames, columns]``: ``time_s``, the root, the
    /// joints, the feet's contacts; with ``qpos=True`` MuJoCo's ``qpos`` (root and joints).
    #[pyo3(signature = (*, qpos = false))]
    fn table<'py>(&self, py: Python<'py>, qpos: bool) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let n = self.t.columns(qpos).len();
        let values: Vec<f64> = (0..self.t.frames).flat_map(|f| self.t.row(f, qpos)).collect();
        let a = ndarray::Array2::from_shape_vec((self.t.frames, n), values)
            .map_err(|e| error(Kind::Robot, e.to_string()))?;
        Ok(PyArray2::from_owned_array(py, a))
    }

    /// Write the trajectory by the extension of ``path``: ``.csv``, ``.npy`` or ``.json``,
    /// as ``mofusion retarget -o`` writes it. Atomic.
    ///
    /// Raises:
    ///     OutputError: the extension is not one of these or the file cannot be written.
    #[pyo3(signature = (path, *, qpos = false))]
    fn write(&self, py: Python<'_>, path: std::path::PathBuf, qpos: bool) -> PyResult<()> {
        let t = &self.t;
        py.detach(|| t.write(&path, qpos)).map_err(|e| error(Kind::Output, e))
    }

    fn __repr__(&self) -> String {
        format!(
            "<mofusion.Trajectory {} frames at {} Hz of {} ({} joints)>",
            self.t.frames,
            self.t.rate,
            self.t.robot,
            self.t.joint_names.len()
        )
    }
}

/// Retarget ``motion`` to a robot: per control frame the root pose and joint angles that put
/// its links where the human's are (scaled to its size), within every joint's position and
/// velocity limits, planted feet on the floor (``docs/ROBOTS.md``).
///
/// Args:
///     motion: a :class:`Motion`.
///     robot: ``"g1"`` or ``"h1"`` (Unitree's, built in), or the path of a URDF or MJCF file.
///     map: a mapping file (JSON) of the model's joints to the robot's bodies (built in for
///         g1 and h1).
///     rate: the robot's control rate, frames per second (1 to 1000).
///     foot_lock: first hold each planted foot of the motion still (as ``mofusion retarget``
///         does unless ``--no-foot-lock``).
///
/// Returns:
///     Trajectory
///
/// Raises:
///     InputError: the robot or mapping file cannot be read.
///     RobotError: the mapping does not fit the robot or the model's skeleton, or the rate is
///         out of range.
#[pyfunction]
#[pyo3(signature = (motion, robot, *, map = None, rate = 50.0, foot_lock = true))]
pub fn retarget(
    py: Python<'_>,
    motion: PyRef<'_, Motion>,
    robot: &str,
    map: Option<std::path::PathBuf>,
    rate: f64,
    foot_lock: bool,
) -> PyResult<Trajectory> {
    let mut m = motion.to_runtime(py)?;
    let model = motion.model.clone();
    let robot_name = robot.to_string();
    let t = py.detach(move || -> Result<mofusion::robot::Trajectory, (Kind, String)> {
        let robot = Robot::open(&robot_name).map_err(|e| (Kind::Input, e.to_string()))?;
        let mapping = match &map {
            Some(p) => Mapping::read(p).map_err(|e| (Kind::Input, e.to_string()))?,
            None => Mapping::built_in(&robot).ok_or_else(|| {
                (
                    Kind::Robot,
                    format!("robot `{}` has no built-in mapping: give one with map= (docs/ROBOTS.md)", robot.name),
                )
            })?,
        };
        let skeleton = &model.config.file.skeleton;
        if foot_lock {
            mofusion::generate::lock_feet(&mut m, skeleton).map_err(|e| (Kind::Robot, format!("foot lock: {e}")))?;
        }
        let planted = planted(&m, skeleton);
        solve(&robot, &mapping, skeleton, &m.positions, m.fps, &planted, &RetargetOptions { rate })
            .map_err(|e| (Kind::Robot, e.to_string()))
    });
    Ok(Trajectory { t: t.map_err(|(k, e)| error(k, e))? })
}
