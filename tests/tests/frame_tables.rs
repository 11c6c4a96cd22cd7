//! A plan with the frame-time tables (`Plan::with_frame_tables`: written once by
//! `Workspace::new`) gives a denoiser call the bits of a plan without them (each block
//! computing its encoding), for self-attention (`tiny-none`: queries and keys) and
//! cross-attention (audio, text: queries), at the plan's frames and at fewer.

use mofusion_core::plan::Workspace;
use mofusion_core::{NoProbe, Plan, Scalar};
use mofusion_tests::TinyCase;

#[test]
fn frame_tables_give_the_computed_encodings_bits() {
    for kind in ["none", "audio", "text"] {
        let case = TinyCase::load(kind);
        let (v, frames, tokens, context) = (&case.vectors, case.frames, case.tokens, case.context());
        let cfg = case.model.core_config();
        let unet = case.model.unet().unwrap();
        let computed = Plan::new(cfg, frames, tokens).unwrap();
        let tabled = computed.clone().with_frame_tables().unwrap();
        assert!(tabled.floats > computed.floats, "tiny-{kind}: {} ≤ {}", tabled.floats, computed.floats);
        let run = |plan: Plan, n: usize| {
            let mut buf = vec![f32::NAN; plan.floats];
            let mut ws = Workspace::new(plan, &mut buf).unwrap();
            unet.set_context(&Scalar, &mut ws, context, &mut NoProbe).unwrap();
            let mut eps = vec![0.0f32; n * cfg.channels];
            let x = &v.get("input.x_t")[..n * cfg.channels];
            unet.denoise(&Scalar, &mut ws, x, n, 500, &mut eps, &mut NoProbe).unwrap();
            eps
        };
        for n in [frames, 64] {
            let (a, b) = (run(computed.clone(), n), run(tabled.clone(), n));
            assert!(a.iter().all(|e| e.is_finite()), "tiny-{kind}, {n} frames");
            let differ = a.iter().zip(&b).filter(|(x, y)| x.to_bits() != y.to_bits()).count();
            assert_eq!(differ, 0, "tiny-{kind}, {n} frames: {differ} of {} values differ", a.len());
        }
    }
}

#[test]
fn a_plan_whose_floats_do_not_cover_its_tables_is_refused() {
    let case = TinyCase::load("none");
    let mut plan = Plan::new(case.model.core_config(), case.frames, 0).unwrap().with_frame_tables().unwrap();
    plan.floats = 10;
    let mut buf = vec![0.0f32; 10];
    let err = Workspace::new(plan, &mut buf).err().expect("a plan smaller than its tables");
    assert!(matches!(err, mofusion_core::Error::BufferLength { what: "workspace plan", found: 10, .. }), "{err:?}");
}
