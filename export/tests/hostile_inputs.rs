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

/// Tokenizer files that are gzip streams, each refused with its reason: one that inflates to
/// 2 GB (2 MB on disk; the 10 MB one reached 4.1 GB resident) and one of 16 MB + 1,
/// both while they inflate past the 16 MB cap; a stream cut in half; a corrupt checksum; and
/// one that inflates to bytes that are not text.
#[test]
fn gzip_vocabularies_are_refused_with_their_reason() {
    use std::io::Write;
    let dir = temp_dir("gzip");
    let gzip = |name: &str, chunks: usize, chunk: &[u8]| {
        let path = dir.join(name);
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
        for _ in 0..chunks {
            gz.write_all(chunk).unwrap();
        }
        let bytes = gz.finish().unwrap();
        std::fs::write(&path, &bytes).unwrap();
        (path, bytes)
    };
    let (bomb, _) = gzip("bomb.gz", 2048, &[b'a'; 1 << 20]);
    let (over, _) = gzip("over.gz", 1, &vec![b'a'; (16 << 20) + 1]);
    let (_, good) = gzip("good.gz", 1, b"[PAD]\n[UNK]\nwalk\n");
    let cut = dir.join("cut.gz");
    std::fs::write(&cut, &good[..good.len() / 2]).unwrap();
    let crc = dir.join("crc.gz");
    let mut bad = good.clone();
    let n = bad.len();
    bad[n - 8] ^= 0xff;
    std::fs::write(&crc, &bad).unwrap();
    let (binary, _) = gzip("binary.gz", 1, &[0xff, 0xfe, 0x00, 0x80]);
    let out = dir.join("enc.safetensors");
    let bert = data("text/tiny-bert.safetensors");
    for (path, says) in [
        (&bomb, "inflates to more than 16777216 bytes"),
        (&over, "inflates to more than 16777216 bytes"),
        (&cut, "not a readable gzip file"),
        (&crc, "not a readable gzip file"),
        (&binary, "not UTF-8 text"),
    ] {
        let args = ["text-encoder", &bert, "--arch", "bert", "--heads", "4", "--vocab", path.to_str().unwrap(), "-o"];
        let o = export(&[&args[..], &[out.to_str().unwrap()]].concat());
        assert_refused(&path.display().to_string(), &o, says, Some(&out));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Every file the tool reads is read by its length: a device, a pipe or a folder is refused
/// before a byte is read, as a checkpoint, a model, a reference, a config or a vocabulary.
#[test]
fn devices_pipes_and_folders_are_refused_wherever_a_file_is_read() {
    let dir = temp_dir("devices");
    let fifo = dir.join("fifo");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let folder = dir.join("folder");
    std::fs::create_dir_all(&folder).unwrap();
    let out = dir.join("m.safetensors");
    let o = out.to_str().unwrap();
    let (model, cfg, bert) = (
        data("reference/tiny-audio.safetensors"),
        data("checkpoints/tiny-audio.config.json"),
        data("text/tiny-bert.safetensors"),
    );
    let pt = data("checkpoints/plain.pt");
    for src in ["/dev/zero", "/dev/urandom", "/dev/null", fifo.to_str().unwrap(), folder.to_str().unwrap()] {
        for args in [
            vec!["inspect", src],
            vec!["convert", src, "--config", &cfg, "-o", o],
            vec!["convert", &pt, "--config", src, "-o", o],
            vec!["quantise", src, "--dtype", "int8", "-o", o],
            vec!["verify", &model, "--reference", src],
            vec!["text-encoder", &bert, "--arch", "bert", "--heads", "4", "--vocab", src, "-o", o],
        ] {
            // verify takes a folder of references, and says it holds none
            let folder_of_references = args[0] == "verify" && src == folder.to_str().unwrap();
            let says = if folder_of_references { "no .safetensors reference files" } else { "not a regular file" };
            assert_refused(&args.join(" "), &export(&args), says, Some(&out));
        }
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
