//! Layer taps: the denoiser reports each module's output so tests can compare it with the
//! PyTorch reference layer by layer. The default [`NoProbe`] costs nothing.

/// Receives `(module name, output)` after each probed module, outputs as `[frames, width]`
/// (`[dim]` for `time_mlp`, `[tokens, context_dim]` for `context_embed`). Names are the
/// PyTorch module paths (`downs.0.1`, `mid_attn`, `final_conv.1`, …).
pub trait Probe {
    fn layer(&mut self, name: &str, output: &[f32]);
}

/// A probe that ignores everything.
pub struct NoProbe;

impl Probe for NoProbe {
    #[inline]
    fn layer(&mut self, _name: &str, _output: &[f32]) {}
}
