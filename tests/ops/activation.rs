//! ReLU, LeakyReLU, GELU, HardSigmoid, forward and backward, and added to a residual skip, GPU
//! against CPU.
use crate::common::*;
use gpu_style::backend::{Activation, Backend};

fn activation_case<B: Backend>(be: &B, act: Activation) -> Vec<Vec<f32>> {
    let mut xs = random(20, 257, -5.0, 5.0);
    xs.extend([-3.5, -3.0, -2.999, 0.0, 1e-4, -1e-4, 2.999, 3.0, 3.5, 8.0, -8.0]);
    let n = xs.len();
    let x = be.from_slice(&xs, &[n]).unwrap();
    let dy = t(be, 21, &[n]);
    let y = be.activation(act, &x).unwrap();
    let dx = be.activation_backward(act, &x, &dy).unwrap();
    // skip + act(x): a length of whole vec4s (the fused pass) and one that is not (the fallback)
    assert!(n.is_multiple_of(4));
    let skip = t(be, 22, &[n]);
    let added = be.add_activation(act, &skip, &x).unwrap();
    let (x_odd, skip_odd) = (t(be, 23, &[n - 1]), t(be, 24, &[n - 1]));
    let added_odd = be.add_activation(act, &skip_odd, &x_odd).unwrap();
    vec![read(be, &y), read(be, &dx), read(be, &added), read(be, &added_odd)]
}

#[test]
fn activations_forward_and_backward() {
    for act in
        [Activation::Relu, Activation::LeakyRelu(0.2), Activation::Gelu, Activation::HardSigmoid]
    {
        compare(
            &format!("{act:?}"),
            activation_case(gpu(), act),
            activation_case(&cpu(), act),
            RTOL,
            ATOL,
        );
    }
}
