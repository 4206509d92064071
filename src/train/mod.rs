//! Training: what every model's loop shares (checkpoints, the divergence stop), and one file
//! per model's loop.
pub mod checkpoint;
pub mod classifier;
pub mod contact;
pub mod manifold;
pub mod transfer;

use crate::backend::Backend;
use crate::error::{Error, Result};
use crate::nn::ParamSet;

/// Reads back the named losses and the global gradient norm, and stops training when any is not
/// finite. The loss alone is no sentinel: clamped losses (BCE), saturating outputs (HardSigmoid)
/// and ReLU's max(NaN, 0) = 0 can keep a diverged net's loss finite; the gradient norm (the
/// clip kernel with an infinite bound, which rescales nothing) cannot. Returns the losses.
pub fn read_losses_or_stop<B: Backend>(
    be: &B,
    model: &impl ParamSet<B>,
    what: &str,
    losses: &[(&str, &B::Tensor)],
    step: u64,
    checkpoint: &std::path::Path,
) -> Result<Vec<f32>> {
    let grads: Vec<&B::Tensor> = model.params().iter().map(|p| &p.grad).collect();
    let norm = be.to_vec(&be.clip_grad_norm(&grads, f32::INFINITY)?)?[0];
    let values =
        losses.iter().map(|(_, t)| be.to_vec(t).map(|v| v[0])).collect::<Result<Vec<f32>>>()?;
    if !norm.is_finite() || values.iter().any(|v| !v.is_finite()) {
        let shown: Vec<String> =
            losses.iter().zip(&values).map(|((n, _), v)| format!("{n} {v}")).collect();
        // checkpoint::save never writes non-finite weights, so a file there is a good one
        let kept = if checkpoint.is_file() {
            format!("the last good checkpoint, {}, is intact", checkpoint.display())
        } else {
            format!("no checkpoint was written to {} yet", checkpoint.display())
        };
        return Err(Error::NonFinite(format!("{what} training diverged at step {step} ({}, gradient norm {norm}); stopped: {kept}. Try a lower --lr", shown.join(", "))));
    }
    Ok(values)
}
