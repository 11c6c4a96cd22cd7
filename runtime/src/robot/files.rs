//! Where a robot comes from: a URDF or MJCF file, or one built into the binary.

use super::description::{Robot, RobotError, MAX_FILE_BYTES};
use super::{mjcf, urdf};
use std::path::Path;

/// The robots built into the binary: (short name, URDF text). Unitree's descriptions, BSD
/// 3-Clause (`robots/*/LICENSE`).
pub const BUILT_IN: [(&str, &str); 2] = [
    ("g1", include_str!("../../../robots/unitree_g1/g1_29dof_rev_1_0.urdf")),
    ("h1", include_str!("../../../robots/unitree_h1/h1.urdf")),
];

impl Robot {
    /// A built-in robot by short name (`g1`, `h1`), a URDF file, or an MJCF file (`.xml`).
    pub fn open(name_or_path: &str) -> Result<Robot, RobotError> {
        match BUILT_IN.iter().find(|(n, _)| *n == name_or_path) {
            Some((n, text)) => urdf::parse(text).map_err(|e| RobotError::new(format!("built-in robot {n}: {}", e.0))),
            None => Robot::read(Path::new(name_or_path)),
        }
    }

    /// Read a URDF file, or an MJCF one (`.xml` with `<mujoco>`): at most [`MAX_FILE_BYTES`], a
    /// regular file.
    pub fn read(path: &Path) -> Result<Robot, RobotError> {
        let bytes = crate::read::read_capped(path, MAX_FILE_BYTES)
            .map_err(|e| RobotError::new(format!("cannot read {}: {e}", path.display())))?;
        let text =
            String::from_utf8(bytes).map_err(|_| RobotError::new(format!("{}: not UTF-8 text", path.display())))?;
        let mjcf = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("xml")) && text.contains("<mujoco");
        let parsed = if mjcf { mjcf::parse(&text) } else { urdf::parse(&text) };
        parsed.map_err(|e| RobotError::new(format!("{}: {}", path.display(), e.0)))
    }
}
