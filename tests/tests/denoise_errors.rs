//! Bad calls into the denoiser get a typed error, never a panic and never a partial result
//! presented as done.

use mofusion_core::plan::Workspace;
use mofusion_core::{Context, Error, NoProbe, Plan, Scalar};
use mofusion_runtime::Model;
use mofusion_tests::reference_dir;

fn model(kind: &str) -> Model {
    Model::load(reference_dir().join(format!("tiny-{kind}.safetensors"))).unwrap()
}

#[test]
fn frame_counts_outside_the_plan_or_not_a_multiple_of_8_are_refused() {
    let m = model("none");
    let unet = m.unet().unwrap();
    let cfg = m.core_config();
    let plan = Plan::new(cfg, 64, 0).unwrap();
    let mut buf = vec![0.0; plan.floats];
    let mut ws = Workspace::new(plan, &mut buf).unwrap();
    for (frames, want) in [
        (0, Error::Frames { frames: 0, multiple: 8 }),
        (12, Error::Frames { frames: 12, multiple: 8 }),
        (72, Error::ExceedsPlan { what: "frames", requested: 72, planned: 64 }),
    ] {
        let x = vec![0.0; frames * 63];
        let mut eps = vec![0.0; frames * 63];
        let got = unet.denoise(&Scalar, &mut ws, &x, frames, 10, &mut eps, &mut NoProbe).unwrap_err();
        assert_eq!(got, want);
    }
    assert_eq!(
        got_err_message(Error::Frames { frames: 12, multiple: 8 }),
        "12 frames: the denoiser takes a positive multiple of 8 (the sampler pads and crops)"
    );
}

fn got_err_message(e: Error) -> String {
    e.to_string()
}

#[test]
fn wrong_lengths_nan_and_timesteps_are_refused() {
    let m = model("none");
    let unet = m.unet().unwrap();
    let plan = Plan::new(m.core_config(), 16, 0).unwrap();
    let mut buf = vec![0.0; plan.floats];
    let mut ws = Workspace::new(plan, &mut buf).unwrap();
    let mut eps = vec![0.0; 16 * 63];
    let short = vec![0.0; 16 * 63 - 1];
    assert_eq!(
        unet.denoise(&Scalar, &mut ws, &short, 16, 10, &mut eps, &mut NoProbe),
        Err(Error::BufferLength { what: "x_t", expected: 1008, found: 1007 })
    );
    let mut x = vec![0.0; 16 * 63];
    x[77] = f32::NAN;
    assert_eq!(
        unet.denoise(&Scalar, &mut ws, &x, 16, 10, &mut eps, &mut NoProbe),
        Err(Error::NonFinite { what: "x_t", index: 77 })
    );
    x[77] = 0.0;
    assert_eq!(
        unet.denoise(&Scalar, &mut ws, &x, 16, 1000, &mut eps, &mut NoProbe),
        Err(Error::Timestep { t: 1000, steps: 1000 })
    );
    let mut small_eps = vec![0.0; 10];
    assert!(matches!(
        unet.denoise(&Scalar, &mut ws, &x, 16, 10, &mut small_eps, &mut NoProbe),
        Err(Error::BufferLength { what: "denoiser output", .. })
    ));
}

#[test]
fn context_misuse_is_refused() {
    let audio = model("audio");
    let unet = audio.unet().unwrap();
    let plan = Plan::new(audio.core_config(), 16, 20).unwrap();
    let mut buf = vec![0.0; plan.floats];
    let mut ws = Workspace::new(plan, &mut buf).unwrap();
    let x = vec![0.0; 16 * 63];
    let mut eps = vec![0.0; 16 * 63];
    // denoise before set_context
    assert!(matches!(unet.denoise(&Scalar, &mut ws, &x, 16, 5, &mut eps, &mut NoProbe), Err(Error::Context { .. })));
    // a conditioned model without context
    assert!(matches!(unet.set_context(&Scalar, &mut ws, None, &mut NoProbe), Err(Error::Context { .. })));
    let feats = vec![0.0; 21 * 80];
    let too_many = Context { features: &feats, tokens: 21, mask: None };
    assert_eq!(
        unet.set_context(&Scalar, &mut ws, Some(too_many), &mut NoProbe),
        Err(Error::ExceedsPlan { what: "context tokens", requested: 21, planned: 20 })
    );
    let empty = Context { features: &[], tokens: 0, mask: None };
    assert_eq!(
        unet.set_context(&Scalar, &mut ws, Some(empty), &mut NoProbe),
        Err(Error::Context { reason: "the context has no tokens" })
    );
    let mut nan = vec![0.0; 4 * 80];
    nan[5] = f32::INFINITY;
    assert_eq!(
        unet.set_context(&Scalar, &mut ws, Some(Context { features: &nan, tokens: 4, mask: None }), &mut NoProbe),
        Err(Error::NonFinite { what: "context features", index: 5 })
    );
    let ok = vec![0.0; 4 * 80];
    let all_padding = [false; 4];
    assert_eq!(
        unet.set_context(
            &Scalar,
            &mut ws,
            Some(Context { features: &ok, tokens: 4, mask: Some(&all_padding) }),
            &mut NoProbe
        ),
        Err(Error::Context { reason: "every context token is masked as padding" })
    );
    assert_eq!(
        unet.set_context(&Scalar, &mut ws, Some(Context { features: &ok[..100], tokens: 4, mask: None }), &mut NoProbe),
        Err(Error::BufferLength { what: "context features", expected: 320, found: 100 })
    );
    // a model without conditioning refuses a context
    let none = model("none");
    let unet_none = none.unet().unwrap();
    let plan = Plan::new(none.core_config(), 16, 0).unwrap();
    let mut buf = vec![0.0; plan.floats];
    let mut ws = Workspace::new(plan, &mut buf).unwrap();
    assert!(matches!(
        unet_none.set_context(&Scalar, &mut ws, Some(Context { features: &ok, tokens: 4, mask: None }), &mut NoProbe),
        Err(Error::Context { .. })
    ));
}

#[test]
fn workspace_must_fit_the_plan_and_the_model() {
    let audio = model("audio");
    let plan = Plan::new(audio.core_config(), 16, 4).unwrap();
    let mut small = vec![0.0; plan.floats - 1];
    assert!(matches!(
        Workspace::new(plan.clone(), &mut small),
        Err(Error::BufferLength { what: "workspace buffer", .. })
    ));
    // a workspace planned for the audio model, used with the text model
    let text = model("text");
    let mut buf = vec![0.0; plan.floats];
    let mut ws = Workspace::new(plan, &mut buf).unwrap();
    let x = vec![0.0; 16 * 63];
    let mut eps = vec![0.0; 16 * 63];
    assert_eq!(
        text.unet().unwrap().denoise(&Scalar, &mut ws, &x, 16, 1, &mut eps, &mut NoProbe),
        Err(Error::Context { reason: "the workspace was planned for another model config" })
    );
    // planning for fewer frames than one U-Net window is an error, not an empty plan
    assert_eq!(Plan::new(audio.core_config(), 7, 4), Err(Error::Frames { frames: 7, multiple: 8 }));
}

#[test]
fn plan_grows_with_frames_and_tokens() {
    let audio = model("audio");
    let cfg = audio.core_config();
    let a = Plan::new(cfg, 64, 67).unwrap().floats;
    let b = Plan::new(cfg, 304, 67).unwrap().floats;
    let c = Plan::new(cfg, 304, 317).unwrap().floats;
    assert!(a < b && b < c, "{a} {b} {c}");
}

/// The plan is exact: at its own maximum request the denoiser writes the last float of the
/// workspace, so a smaller plan would not do. Checked with a sentinel bit pattern.
#[test]
fn plan_is_used_to_its_last_float() {
    use mofusion_tests::Vectors;
    for kind in ["none", "audio", "text"] {
        let m = model(kind);
        let v = Vectors::read(&reference_dir().join(format!("tiny-{kind}-304.safetensors"))).unwrap();
        let (frames, tokens) = (v.shape("input.x_t")[0], v.shape("input.context")[0]);
        let plan = Plan::new(m.core_config(), frames, tokens).unwrap();
        let sentinel = f32::from_bits(0x7fc0_1234);
        let mut buf = vec![sentinel; plan.floats];
        let mut ws = Workspace::new(plan, &mut buf).unwrap();
        let mask: Vec<bool> = v.get("input.mask").iter().map(|&x| x != 0.0).collect();
        let ctx = (tokens > 0).then(|| Context { features: v.get("input.context"), tokens, mask: Some(&mask) });
        let unet = m.unet().unwrap();
        unet.set_context(&Scalar, &mut ws, ctx, &mut NoProbe).unwrap();
        let mut eps = vec![0.0; frames * 63];
        unet.denoise(&Scalar, &mut ws, v.get("input.x_t"), frames, 3, &mut eps, &mut NoProbe).unwrap();
        drop(ws);
        let untouched_tail = buf.iter().rev().take_while(|x| x.to_bits() == sentinel.to_bits()).count();
        assert_eq!(untouched_tail, 0, "tiny-{kind}: the last {untouched_tail} floats of the plan were never used");
    }
}
