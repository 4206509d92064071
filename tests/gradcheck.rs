//! Every CPU backward against central finite differences. The forward runs in f32; the scalar
//! L = Σ r·y (r a fixed random projection) is accumulated in f64, and
//! dL/dx_j ≈ (L(x + h·e_j) − L(x − h·e_j)) / 2h with h = 1e-2 (1e-3 for the whole net, whose
//! many ReLUs a larger step would push across their kinks). Tolerance: |fd − analytic| ≤
//! 2e-3 + 1e-2·|analytic|, which f32 forwards at this h meet with margin. Inputs keep away from
//! the kinks of ReLU and HardSigmoid so the derivative is defined.
mod common;
use common::{fd_check, random};
use gpu_style::backend::cpu::CpuBackend;
use gpu_style::backend::prelude::*;
use gpu_style::backend::{Activation, Conv1dSpec, InputGrad, Padding, Transpose};
use gpu_style::models::{ContactNet, ContactNetConfig};
use gpu_style::nn::{Linear, ParamSet};
use gpu_style::rng::Rng;

const H: f32 = 1e-2;
const H_NET: f32 = 1e-3;

/// Checks `analytic` = dL/dx for L(x) = Σ r·forward(x).
#[track_caller]
fn check(
    name: &str,
    x0: &[f32],
    r: &[f32],
    forward: impl Fn(&[f32]) -> Vec<f32>,
    analytic: &[f32],
) {
    fd_check(name, H, x0, r, forward, analytic)
}

fn be() -> CpuBackend {
    CpuBackend::new()
}

fn tensor(data: &[f32], shape: &[usize]) -> <CpuBackend as TensorOps>::Tensor {
    be().from_slice(data, shape).unwrap()
}

fn v(t: &<CpuBackend as TensorOps>::Tensor) -> Vec<f32> {
    be().to_vec(t).unwrap()
}

#[test]
fn matmul_backward_via_linear() {
    let b = be();
    let mut rng = Rng::new(1);
    let lin = Linear::new(&b, "lin", 5, 3, &mut rng).unwrap();
    let x0 = random(2, 2 * 7 * 5, -1.0, 1.0);
    let r = random(3, 2 * 7 * 3, -1.0, 1.0);
    let (_, cache) = lin.forward(&b, &tensor(&x0, &[2, 7, 5])).unwrap();
    let dx = lin.backward(&b, &cache, &tensor(&r, &[2, 7, 3])).unwrap();
    let w0 = v(&lin.weight.value);
    let b0 = v(&lin.bias.value);
    let run = |x: &[f32], w: &[f32], bias: &[f32]| {
        let y = b
            .matmul(
                &tensor(x, &[14, 5]),
                Transpose::No,
                &tensor(w, &[3, 5]),
                Transpose::Yes,
                Some(&tensor(bias, &[3])),
            )
            .unwrap();
        v(&y)
    };
    check("linear dx", &x0, &r, |x| run(x, &w0, &b0), &v(&dx));
    check("linear dW", &w0, &r, |w| run(&x0, w, &b0), &v(&lin.weight.grad));
    check("linear db", &b0, &r, |bias| run(&x0, &w0, bias), &v(&lin.bias.grad));
    // frozen: the same input gradient, and the parameters' gradients left as they were
    let (dw, db) = (v(&lin.weight.grad), v(&lin.bias.grad));
    lin.freeze(true);
    let frozen_dx = lin.backward(&b, &cache, &tensor(&r, &[2, 7, 3])).unwrap();
    assert_eq!(v(&frozen_dx), v(&dx));
    assert_eq!((v(&lin.weight.grad), v(&lin.bias.grad)), (dw.clone(), db.clone()));
    lin.freeze(false);
    lin.backward(&b, &cache, &tensor(&r, &[2, 7, 3])).unwrap();
    let doubled: Vec<f32> = dw.iter().map(|g| 2.0 * g).collect();
    common::assert_close("linear dW after unfreezing", &v(&lin.weight.grad), &doubled, 1e-6, 1e-6);
}

#[test]
fn matmul_transposed_operands() {
    // C = Aᵀ·Bᵀ; dA and dB from the transposes the layers use
    let b = be();
    let (m, k, n) = (3, 4, 5);
    let a0 = random(4, k * m, -1.0, 1.0); // stored [k, m]
    let b0 = random(5, n * k, -1.0, 1.0); // stored [n, k]
    let r = random(6, m * n, -1.0, 1.0);
    let run = |a: &[f32], bb: &[f32]| {
        v(&b.matmul(
            &tensor(a, &[k, m]),
            Transpose::Yes,
            &tensor(bb, &[n, k]),
            Transpose::Yes,
            None,
        )
        .unwrap())
    };
    let dc = tensor(&r, &[m, n]);
    // dA (stored [k, m]) = (dC·B)ᵀ = Bᵀ·dCᵀ → op(Bstored=[n,k])ᵀ·op(dC)ᵀ
    let da = b.zeros(&[k, m]).unwrap();
    b.matmul_accumulate(&tensor(&b0, &[n, k]), Transpose::Yes, &dc, Transpose::Yes, &da).unwrap();
    // dB (stored [n, k]) = (Aᵀ... ) = dCᵀ·Aᵀ
    let db = b.zeros(&[n, k]).unwrap();
    b.matmul_accumulate(&dc, Transpose::Yes, &tensor(&a0, &[k, m]), Transpose::Yes, &db).unwrap();
    check("matmul TT dA", &a0, &r, |a| run(a, &b0), &v(&da));
    check("matmul TT dB", &b0, &r, |bb| run(&a0, bb), &v(&db));
}

#[test]
fn conv1d_backward() {
    let b = be();
    for (padding, dilation, k, time) in [
        (Padding::Zero, 1, 3, 7),
        (Padding::Reflect, 1, 5, 7),
        (Padding::Reflect, 2, 3, 9),
        (Padding::Zero, 3, 5, 8),
    ] {
        let spec = Conv1dSpec { dilation, ..Conv1dSpec::new(padding) };
        let (bs, cin, cout) = (2, 3, 2);
        let x0 = random(10, bs * cin * time, -1.0, 1.0);
        let w0 = random(11, cout * cin * k, -1.0, 1.0);
        let b0 = random(12, cout, -1.0, 1.0);
        let r = random(13, bs * cout * time, -1.0, 1.0);
        let run = |x: &[f32], w: &[f32], bias: &[f32]| {
            v(&b.conv1d(
                &tensor(x, &[bs, cin, time]),
                &tensor(w, &[cout, cin, k]),
                Some(&tensor(bias, &[cout])),
                spec,
            )
            .unwrap())
        };
        let dw = b.zeros(&[cout, cin, k]).unwrap();
        let db = b.zeros(&[cout]).unwrap();
        let dx = b
            .conv1d_backward(
                &tensor(&x0, &[bs, cin, time]),
                None,
                &tensor(&w0, &[cout, cin, k]),
                &tensor(&r, &[bs, cout, time]),
                spec,
                Some(&dw),
                Some(&db),
                InputGrad::New,
            )
            .unwrap()
            .unwrap();
        let name = format!("conv1d {spec:?} k{k}");
        check(&format!("{name} dx"), &x0, &r, |x| run(x, &w0, &b0), &v(&dx));
        check(&format!("{name} dw"), &w0, &r, |w| run(&x0, w, &b0), &v(&dw));
        check(&format!("{name} db"), &b0, &r, |bias| run(&x0, &w0, bias), &v(&db));
    }
}

#[test]
fn activation_backward() {
    let b = be();
    // keep |x| ≥ 0.1 from the kinks at 0 and ±3
    let x0: Vec<f32> = random(20, 64, -5.0, 5.0)
        .into_iter()
        .map(|x| if x.abs() < 0.1 || (x.abs() - 3.0).abs() < 0.1 { x + 0.25 } else { x })
        .collect();
    let r = random(21, 64, -1.0, 1.0);
    for act in
        [Activation::Relu, Activation::LeakyRelu(0.2), Activation::Gelu, Activation::HardSigmoid]
    {
        let dx = b.activation_backward(act, &tensor(&x0, &[64]), &tensor(&r, &[64])).unwrap();
        check(
            &format!("{act:?}"),
            &x0,
            &r,
            |x| v(&b.activation(act, &tensor(x, &[64])).unwrap()),
            &v(&dx),
        );
    }
}

#[test]
fn elementwise_backward() {
    let b = be();
    let a0 = random(30, 9, -1.0, 1.0);
    let c0 = random(31, 9, -1.0, 1.0);
    let r = random(32, 9, -1.0, 1.0);
    let (da, dc) = b.add_scaled_backward(&tensor(&r, &[9]), 0.1).unwrap();
    check(
        "add_scaled da",
        &a0,
        &r,
        |a| v(&b.add_scaled(&tensor(a, &[9]), &tensor(&c0, &[9]), 0.1).unwrap()),
        &v(&da),
    );
    check(
        "add_scaled db",
        &c0,
        &r,
        |c| v(&b.add_scaled(&tensor(&a0, &[9]), &tensor(c, &[9]), 0.1).unwrap()),
        &v(&dc),
    );
    let (ma, mc) =
        b.mul_backward(&tensor(&a0, &[9]), &tensor(&c0, &[9]), &tensor(&r, &[9])).unwrap();
    check("mul da", &a0, &r, |a| v(&b.mul(&tensor(a, &[9]), &tensor(&c0, &[9])).unwrap()), &v(&ma));
    check("mul db", &c0, &r, |c| v(&b.mul(&tensor(&a0, &[9]), &tensor(c, &[9])).unwrap()), &v(&mc));
    let ds = b.scale(&tensor(&r, &[9]), -2.5).unwrap();
    check("scale", &a0, &r, |a| v(&b.scale(&tensor(a, &[9]), -2.5).unwrap()), &v(&ds));
}

#[test]
fn reduction_backward() {
    let b = be();
    let x0 = random(40, 11, -1.0, 1.0);
    let r = [0.7f32];
    let ds = b.broadcast_scalar(&tensor(&r, &[1]), &[11], 1.0).unwrap();
    check("sum", &x0, &r, |x| v(&b.sum(&tensor(x, &[11])).unwrap()), &v(&ds));
    let dm = b.broadcast_scalar(&tensor(&r, &[1]), &[11], 1.0 / 11.0).unwrap();
    check("mean", &x0, &r, |x| v(&b.mean(&tensor(x, &[11])).unwrap()), &v(&dm));
}

#[test]
fn loss_backward() {
    let b = be();
    let p0 = random(50, 13, 0.1, 0.9);
    let soft = random(51, 13, -1.0, 1.0);
    let labels: Vec<f32> =
        random(52, 13, 0.0, 1.0).iter().map(|x| (*x > 0.5) as u8 as f32).collect();
    let r = [1.3f32];
    let g = b.mse_backward(&tensor(&p0, &[13]), &tensor(&soft, &[13]), 1.3).unwrap();
    check("mse", &p0, &r, |p| v(&b.mse(&tensor(p, &[13]), &tensor(&soft, &[13])).unwrap()), &v(&g));
    let g = b.bce_backward(&tensor(&p0, &[13]), &tensor(&labels, &[13]), 1.3).unwrap();
    check(
        "bce",
        &p0,
        &r,
        |p| v(&b.bce(&tensor(p, &[13]), &tensor(&labels, &[13])).unwrap()),
        &v(&g),
    );
}

#[test]
fn whole_contact_net_backward() {
    // The model's backward (layers in reverse, residual adds) against finite differences of
    // its forward, for the input and for the first layer's weights.
    let b = be();
    let mut cfg = ContactNetConfig::tiny();
    cfg.hidden = 4;
    let net = ContactNet::new(&b, cfg, 3).unwrap();
    let (bs, time) = (2, 9);
    let x0 = random(60, bs * 3 * time, -1.0, 1.0);
    let r = random(61, bs * 2 * time, -1.0, 1.0);
    let (_, cache) = net.forward(&b, &tensor(&x0, &[bs, 3, time])).unwrap();
    net.zero_grads(&b).unwrap();
    let dx = net.backward(&b, &cache, &tensor(&r, &[bs, 2, time])).unwrap();
    fd_check(
        "contact net dx",
        H_NET,
        &x0,
        &r,
        |x| v(&net.forward(&b, &tensor(x, &[bs, 3, time])).unwrap().0),
        &v(&dx),
    );
    let first_w = net.params()[0];
    let w0 = v(&first_w.value);
    let grad = v(&first_w.grad);
    fd_check(
        "contact net d first.weight",
        H_NET,
        &w0,
        &r,
        |w| {
            b.write(&first_w.value, w).unwrap();
            let y = v(&net.forward(&b, &tensor(&x0, &[bs, 3, time])).unwrap().0);
            b.write(&first_w.value, &w0).unwrap();
            y
        },
        &grad,
    );
}
