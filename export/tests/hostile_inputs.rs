//! The hardening issue's cases through the `mofusion-export` binary, each a clean refusal
//! (exit 1 or 2, one line naming the problem) in at most 1 GB and 5 s, leaving no file.

#[path = "../../tests/support/measured.rs"]
mod measured;

use measured::{assert_refused, run, Outcome};
use safetensors::tensor::TensorView;
use safetensors::Dtype;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

fn export(args: &[&str]) -> Outcome {
    run(Command::new(env!("CARGO_BIN_EXE_mofusion-export")).args(args), Duration::from_secs(20))
}

fn data(rel: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data").join(rel).to_str().unwrap().to_string()
}

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("mofusion-export-hostile-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A 2 KB checkpoint of stride-0 views over 4-element storages (`broadcast.pt`,
/// `export/python/make_fixtures.py`) that would materialise as 6 GB: it once allocated 7.7 GB
/// and aborted in `inspect` and `convert`.
#[test]
fn broadcast_views_are_refused_by_inspect_and_convert() {
    let pt = data("checkpoints/broadcast.pt");
    let o = export(&["inspect", &pt]);
    assert_refused("inspect", &o, "broadcast or overlapping view", None);
    let dir = temp_dir("views");
    let out = dir.join("m.safetensors");
    let cfg = data("checkpoints/tiny-audio.config.json");
    let o = export(&["convert", &pt, "--config", &cfg, "-o", out.to_str().unwrap()]);
    assert_refused("convert", &o, "broadcast or overlapping view", Some(&out));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A reference whose tensor claims 2⁴⁰ × 0 elements, or whose timestep is not a whole number
/// in range: refused with the reason (once: a 2.2 PB allocation, or a bare FAIL).
#[test]
fn verify_refuses_references_its_file_cannot_justify() {
    let dir = temp_dir("verify");
    let model = data("reference/tiny-audio.safetensors");
    let t = 500f32.to_le_bytes();
    let nan = f32::NAN.to_le_bytes();
    for (tag, x_shape, t_bytes, says) in [
        ("huge", vec![1usize << 40, 0], &t, "input.x_t has shape [1099511627776, 0]"),
        ("nan-t", vec![32, 63], &nan, "input.t is NaN"),
    ] {
        // the committed reference with its input replaced
        let base = std::fs::read(data("checkpoints/verify-f32.safetensors")).unwrap();
        let st = safetensors::SafeTensors::deserialize(&base).unwrap();
        let x = vec![0u8; x_shape.iter().product::<usize>() * 4];
        let mut views: Vec<(String, TensorView)> =
            st.tensors().into_iter().filter(|(n, _)| n != "input.x_t" && n != "input.t").collect();
        views.push(("input.x_t".to_string(), TensorView::new(Dtype::F32, x_shape.clone(), &x).unwrap()));
        views.push(("input.t".to_string(), TensorView::new(Dtype::F32, vec![1], t_bytes).unwrap()));
        let path = dir.join(format!("{tag}.safetensors"));
        std::fs::write(&path, safetensors::serialize(views, None).unwrap()).unwrap();
        let o = export(&["verify", &model, "--reference", path.to_str().unwrap()]);
        assert_refused(tag, &o, says, None);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A gzip tokenizer that inflates to 2 GB (2 MB on disk; the 10 MB one reached
/// 4.1 GB resident) is refused while it inflates, past the 16 MB cap.
#[test]
fn a_gzip_bomb_vocabulary_is_refused_while_it_inflates() {
    use std::io::Write;
    let dir = temp_dir("gzip");
    let bomb = dir.join("vocab.txt.gz");
    let mut gz = flate2::write::GzEncoder::new(std::fs::File::create(&bomb).unwrap(), flate2::Compression::best());
    let zeros = vec![b'a'; 1 << 20];
    for _ in 0..2048 {
        gz.write_all(&zeros).unwrap();
    }
    gz.finish().unwrap();
    let out = dir.join("enc.safetensors");
    let bert = data("text/tiny-bert.safetensors");
    let args = ["text-encoder", &bert, "--arch", "bert", "--heads", "4", "--vocab", bomb.to_str().unwrap(), "-o"];
    let o = export(&[&args[..], &[out.to_str().unwrap()]].concat());
    assert_refused("gzip bomb", &o, "inflates to more than 16777216 bytes", Some(&out));
    std::fs::remove_dir_all(&dir).unwrap();
}
