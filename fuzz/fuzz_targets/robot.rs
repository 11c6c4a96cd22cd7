//! Robot descriptions (URDF) and, for a robot that reads, a mapping file against it.
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    // a URDF, or "URDF\0MAPPING": the mapping bound to the robot and the shipped model's skeleton
    let (urdf, map) = text.split_once('\0').unwrap_or((text, ""));
    if let Ok(robot) = mofusion_runtime::robot::urdf::parse(urdf) {
        if let Ok(m) = mofusion_runtime::robot::Mapping::parse(map) {
            let skeleton = mofusion_runtime::model::config::Skeleton {
                names: ["Hips", "UpperLeg_L", "LowerLeg_L", "Foot_L"].map(String::from).to_vec(),
                parents: vec![-1, 0, 1, 2],
                mirror: vec![0, 1, 2, 3],
                offsets: vec![[0.0, 0.9, 0.0], [0.1, 0.0, 0.0], [0.0, -0.4, 0.0], [0.0, -0.4, 0.0]],
            };
            let _ = m.bind(&robot, &skeleton);
        }
    }
});
