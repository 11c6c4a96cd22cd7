//! [`Bvh`] → BVH text (values to 1 µm and 1 µ°).

use super::Bvh;
use std::fmt::Write;

fn xyz(v: [f64; 3]) -> String {
    format!("{:.6} {:.6} {:.6}", v[0], v[1], v[2])
}

pub fn to_text(b: &Bvh) -> String {
    let mut s = String::from("HIERARCHY\n");
    let j_n = b.names.len();
    // joints are in depth-first order: close a joint's braces when the next is not its child
    let depth = |j: usize| {
        let (mut d, mut q) = (0, b.parents[j]);
        while q >= 0 {
            d += 1;
            q = b.parents[q as usize];
        }
        d
    };
    for j in 0..j_n {
        let d = depth(j);
        let pad = "  ".repeat(d);
        let kind = if b.parents[j] < 0 { "ROOT" } else { "JOINT" };
        let names: Vec<String> = b.channels[j].iter().map(|c| c.name()).collect();
        let _ = writeln!(s, "{pad}{kind} {}\n{pad}{{\n{pad}  OFFSET {}", b.names[j], xyz(b.offsets[j]));
        let _ = writeln!(s, "{pad}  CHANNELS {} {}", names.len(), names.join(" "));
        if let Some(e) = b.end_sites[j] {
            let _ = writeln!(s, "{pad}  End Site\n{pad}  {{\n{pad}    OFFSET {}\n{pad}  }}", xyz(e));
        }
        let next = if j + 1 < j_n { depth(j + 1) } else { 0 };
        for k in (next..=d).rev() {
            let _ = writeln!(s, "{}}}", "  ".repeat(k));
        }
    }
    let _ = writeln!(s, "MOTION\nFrames: {}\nFrame Time: {:.8}", b.frames, b.frame_time);
    let width = b.width();
    for row in b.motion.chunks_exact(width.max(1)).take(b.frames) {
        let line: Vec<String> = row.iter().map(|v| format!("{v:.6}")).collect();
        let _ = writeln!(s, "{}", line.join(" "));
    }
    s
}
