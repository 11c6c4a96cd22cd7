"""What the network predicts (`diffusion.prediction`) and the conversions between them, for
x_t = sqrt(abar) x0 + sqrt(1 - abar) eps and v = sqrt(abar) eps - sqrt(1 - abar) x0
(`core/src/diffusion/prediction.rs` is the same in Rust)."""
PREDICTIONS = ("epsilon", "sample", "v")


def x0_and_eps(prediction, out, x_t, abar):
    """The network output `out` at x_t -> (x0_hat, eps_hat). `abar` a scalar or a tensor that
    broadcasts against x_t."""
    a, s = abar.sqrt(), (1 - abar).sqrt()
    if prediction == "epsilon":
        return (x_t - s * out) / a, out
    if prediction == "sample":
        return out, (x_t - a * out) / s
    if prediction == "v":
        return a * x_t - s * out, s * x_t + a * out
    raise ValueError(f"prediction {prediction!r} is not one of {PREDICTIONS}")


def target(prediction, x0, eps, abar):
    """The training target of the network for x0 and the noise eps."""
    if prediction == "epsilon":
        return eps
    if prediction == "sample":
        return x0
    if prediction == "v":
        return abar.sqrt() * eps - (1 - abar).sqrt() * x0
    raise ValueError(f"prediction {prediction!r} is not one of {PREDICTIONS}")
