//! `mofusion retarget` and `generate --robot` as a user runs them: the trajectory's columns,
//! and each bad input refused by name.

use std::path::PathBuf;
use std::process::Command;

fn mofusion(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_mofusion")).args(args).output().unwrap();
    (out.status.success(), String::from_utf8(out.stdout).unwrap(), String::from_utf8(out.stderr).unwrap())
}

const MODEL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/bandai-text-int8.safetensors");

fn dir() -> PathBuf {
    let d = std::env::temp_dir().join(format!("mofusion-retarget-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn generate_to_a_robot_and_retarget_a_motion_give_the_same_trajectory() {
    let d = dir();
    let (walk, direct, after) = (d.join("walk.npy"), d.join("direct.csv"), d.join("after.csv"));
    let common = ["generate", MODEL, "--prompt", "a person walks happily", "--seconds", "2", "--seed", "3", "-q"];
    let (ok, _, err) = mofusion(&[&common[..], &["--robot", "g1", "-o", direct.to_str().unwrap()]].concat());
    assert!(ok, "{err}");
    let (ok, _, err) = mofusion(&[&common[..], &["-o", walk.to_str().unwrap()]].concat());
    assert!(ok, "{err}");
    let (ok, out, err) = mofusion(&[
        "retarget",
        walk.to_str().unwrap(),
        "--robot",
        "g1",
        "-o",
        after.to_str().unwrap(),
        "--model",
        MODEL,
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("99 frames at 50 Hz of g1_29dof_rev_1_0 (29 joints)"), "{out}");
    let text = std::fs::read_to_string(&after).unwrap();
    assert_eq!(text, std::fs::read_to_string(&direct).unwrap());
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    assert_eq!(header.len(), 1 + 7 + 29 + 2);
    assert_eq!(
        &header[..9],
        ["time_s", "root_x", "root_y", "root_z", "root_qw", "root_qx", "root_qy", "root_qz", "left_hip_pitch_joint"]
    );
    assert_eq!(header[38], "contact_right_ankle_roll_link");
    assert_eq!(text.lines().count(), 1 + 99);
    // MuJoCo's qpos: no time, no contacts
    let qpos = d.join("qpos.npy");
    let (ok, _, err) = mofusion(&[
        "retarget",
        walk.to_str().unwrap(),
        "--robot",
        "h1",
        "--qpos",
        "-o",
        qpos.to_str().unwrap(),
        "--model",
        MODEL,
    ]);
    assert!(ok, "{err}");
    let (shape, _) = mofusion::io::npy::read(&qpos).unwrap();
    assert_eq!(shape, [99, 7 + 19]);
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn bad_robots_mappings_and_outputs_are_refused_by_name() {
    let d = dir().join("bad");
    std::fs::create_dir_all(&d).unwrap();
    let walk = d.join("walk.npy");
    let (ok, _, err) = mofusion(&[
        "generate",
        MODEL,
        "--prompt",
        "a person walks happily",
        "--seconds",
        "1",
        "-q",
        "-o",
        walk.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let w = walk.to_str().unwrap();
    let out = d.join("t.csv");
    let o = out.to_str().unwrap();
    let urdf = d.join("r.urdf");
    std::fs::write(&urdf, r#"<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 0"/><limit lower="-1" upper="1" velocity="1"/></joint></robot>"#).unwrap();
    let map = d.join("m.json");
    std::fs::write(&map, r#"{"robot": "g1_29dof_rev_1_0", "targets": [{"body": "no_such_link", "joint": "Hips"}], "feet": [], "leg": [["UpperLeg_L", "pelvis"], ["Foot_L", "pelvis"]]}"#).unwrap();
    let cases: [(&[&str], &str); 6] = [
        (&["--robot", "nowhere.urdf"], "cannot read nowhere.urdf"),
        (&["--robot", urdf.to_str().unwrap()], "joint `j`: its axis is zero"),
        (
            &["--robot", "g1", "--map", map.to_str().unwrap()],
            "mapping: robot `g1_29dof_rev_1_0` has no body `no_such_link`",
        ),
        (&["--robot", "g1", "--rate", "0"], "--rate 0 must be in 1..=1000 Hz"),
        (&["--robot", "/dev/zero"], "not a regular file"),
        (&["--robot", "h1", "--map", "/work/none.json"], "cannot read /work/none.json"),
    ];
    for (args, expect) in cases {
        let (ok, _, err) = mofusion(&[&["retarget", w, "-o", o, "--model", MODEL][..], args].concat());
        assert!(!ok && err.contains(expect), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?} left a file");
    }
    let (ok, _, err) =
        mofusion(&["retarget", w, "--robot", "g1", "-o", d.join("t.bvh").to_str().unwrap(), "--model", MODEL]);
    assert!(!ok && err.contains("a trajectory is written as .csv, .npy or .json"), "{err}");
    let (ok, _, err) = mofusion(&[
        "generate",
        MODEL,
        "--prompt",
        "a person walks happily",
        "--seconds",
        "1",
        "--robot",
        "g1",
        "--samples",
        "2",
        "-o",
        o,
    ]);
    assert!(!ok && err.contains("--robot g1: one motion"), "{err}");
    std::fs::remove_dir_all(&d).unwrap();
}
