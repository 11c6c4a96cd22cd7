//! A robot as the retargeter sees it: its kinematic tree, its moving joints and their
//! limits, read from a URDF or an MJCF file (or built in), and the error of a file that cannot
//! be used.

use mofusion_core::robot::Body;
use std::fmt;

/// The most links (and joints) a robot file may declare.
pub const MAX_LINKS: usize = 1024;
/// The largest robot or mapping file read (G1's URDF is 34 KB).
pub const MAX_FILE_BYTES: u64 = 16 << 20;

/// A robot's kinematic tree: bodies in topological order (body 0 the base) and its moving
/// joints in the file's order (the order of `q`, MuJoCo's and ROS's).
#[derive(Clone, Debug)]
pub struct Robot {
    pub name: String,
    pub bodies: Vec<Body>,
    pub body_names: Vec<String>,
    pub joints: Vec<Joint>,
}

/// A moving joint: its body and its limits (rad or m; rad/s or m/s).
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    pub name: String,
    pub body: usize,
    pub lower: f64,
    pub upper: f64,
    pub velocity: f64,
}

impl Robot {
    /// The body named `name`.
    pub fn body(&self, name: &str) -> Option<usize> {
        self.body_names.iter().position(|b| b == name)
    }
}

/// A robot file, a mapping file or a retargeting request that cannot be used, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotError(pub String);

impl RobotError {
    pub fn new(reason: String) -> RobotError {
        RobotError(reason)
    }
}

impl fmt::Display for RobotError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.0)
    }
}

impl std::error::Error for RobotError {}

/// The most XML nodes a robot file may hold (G1's URDF has about 4,000).
pub const MAX_XML_NODES: u32 = 1 << 20;

/// A robot file's XML tree: no DTD (no entity expansion), at most [`MAX_XML_NODES`] nodes.
pub fn xml(text: &str) -> Result<roxmltree::Document<'_>, RobotError> {
    let options = roxmltree::ParsingOptions { allow_dtd: false, nodes_limit: MAX_XML_NODES };
    roxmltree::Document::parse_with_options(text, options).map_err(|e| RobotError::new(format!("not XML: {e}")))
}

/// The document's top element, which must be `<tag>`.
pub fn top<'a, 'i>(doc: &'a roxmltree::Document<'i>, tag: &str) -> Result<roxmltree::Node<'a, 'i>, RobotError> {
    let root = doc.root_element();
    if root.tag_name().name() != tag {
        return Err(RobotError::new(format!("the top element is <{}>, not <{tag}>", root.tag_name().name())));
    }
    Ok(root)
}
