//! The `root-velocity` motion channels against their reference
//! (`python export/python/dump_representation.py --out tests/data/representation/walk.safetensors`):
//! decoding integrates the root as `mofusion_ref/representation.py decode` does, and encoding
//! known positions gives the reference's channels wherever they follow from the positions.

use mofusion_core::config::{Representation, RepresentationKind};
use mofusion_core::motion::{decode, encode};
use mofusion_core::{Conditioning, Config};
use mofusion_tests::{nmse, representation_dir, Vectors, MOTION_CHANNELS_VS_REFERENCE};

fn walk() -> (Config, Vectors) {
    let v = Vectors::read(&representation_dir().join("walk.safetensors")).unwrap();
    let rep: serde_json::Value = serde_json::from_str(&v.meta::<String>("representation").unwrap()).unwrap();
    let mut contacts = heapless::Vec::new();
    for j in rep["contacts"].as_array().unwrap() {
        contacts.push(j.as_u64().unwrap() as usize).unwrap();
    }
    let hips = rep["hips"].as_array().unwrap();
    let mut cfg = Config::tiny(Conditioning::None);
    cfg.representation = Representation {
        kind: RepresentationKind::RootVelocity,
        hips: Some([hips[0].as_u64().unwrap() as usize, hips[1].as_u64().unwrap() as usize]),
        contacts,
    };
    cfg.channels = v.shape("channels")[1];
    cfg.validate().unwrap();
    (cfg, v)
}

#[test]
fn decoding_integrates_the_root_as_the_reference_does() {
    let (cfg, v) = walk();
    assert_eq!((cfg.joints(), cfg.contacts().len(), cfg.channels), (21, 4, 68));
    let frames = v.shape("channels")[0];
    let mut p = vec![0.0f32; frames * 63];
    let mut contacts = vec![0.0f32; frames * 4];
    decode(&cfg, v.get("channels"), v.get("mean"), v.get("std"), &mut p, &mut contacts).unwrap();
    let e = nmse(&p, v.get("decoded"));
    assert!(e <= MOTION_CHANNELS_VS_REFERENCE.nmse, "positions NMSE {e:e} ({})", MOTION_CHANNELS_VS_REFERENCE.name);
    let e = nmse(&contacts, v.get("contacts"));
    assert!(e <= MOTION_CHANNELS_VS_REFERENCE.nmse, "contacts NMSE {e:e}");
    // the walk covers ground, so a root that were not integrated would be metres off
    let last = &p[(frames - 1) * 63..];
    assert!(last[0].hypot(last[2]) > 2.0, "the decoded walk ends at {:?}", &last[..3]);
}

#[test]
fn encoding_known_positions_gives_the_reference_channels_they_determine() {
    let (cfg, v) = walk();
    let frames = v.shape("channels")[0];
    let c = cfg.channels;
    let mut x = vec![0.0f32; frames * c];
    let mut mask = vec![false; frames * c];
    encode(&cfg, v.get("positions"), &vec![true; frames * 21], v.get("mean"), v.get("std"), &mut x, &mut mask).unwrap();
    // every channel of every frame but the contacts, and the last frame's step (no next frame)
    let want_known = |f: usize, ch: usize| ch < 64 && (f + 1 < frames || ch >= 3);
    for f in 0..frames {
        for ch in 0..c {
            assert_eq!(mask[f * c + ch], want_known(f, ch), "mask at frame {f}, channel {ch}");
        }
    }
    let (got, want): (Vec<f32>, Vec<f32>) =
        (0..frames * c).filter(|&i| mask[i]).map(|i| (x[i], v.get("channels")[i])).unzip();
    let e = nmse(&got, &want);
    assert!(e <= MOTION_CHANNELS_VS_REFERENCE.nmse, "channels NMSE {e:e}");
}
