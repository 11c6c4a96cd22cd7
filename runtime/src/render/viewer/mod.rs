//! `mofusion render -o motion.html`: a self-contained viewer (`viewer.html`, no network) with
//! the motion embedded as JSON: play/pause (space), scrub, speed, orbit by dragging; the left
//! side blue, the right red, a floor grid every 0.5 m and the root's trail. The page's state is
//! on `<body>` (`data-frame`, `data-errors`: uncaught errors) for headless checks; the URL
//! hash takes `t=SECONDS`, `paused`, `azimuth=`, `elevation=`.

use crate::render::gif::side;

const TEMPLATE: &str = include_str!("viewer.html");

/// The page for positions `[frames, joints, 3]` (metres, y up) at `fps`.
pub fn html(positions: &[f32], joints: usize, parents: &[i64], names: &[String], fps: f64) -> String {
    let sides: Vec<u8> = names.iter().map(|n| side(n)).collect();
    // 1: left, 2: right, 0: centre (the page's colour code)
    let sides: Vec<u8> = sides
        .iter()
        .map(|&s| {
            if s == side("x_L") {
                1
            } else if s == side("x_R") {
                2
            } else {
                0
            }
        })
        .collect();
    let rounded: Vec<f64> = positions.iter().map(|&v| (v as f64 * 1e4).round() / 1e4).collect();
    let motion = serde_json::json!({
        "fps": fps, "frames": positions.len() / (3 * joints), "joints": joints,
        "parents": parents, "names": names, "sides": sides, "positions": rounded,
    });
    TEMPLATE.replacen("/*MOTION*/null", &motion.to_string(), 1)
}
