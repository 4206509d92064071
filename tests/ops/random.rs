//! Dropout and reparameterisation: GPU against CPU (the same streams), the streams' statistics,
//! and the CPU backward against finite differences.
use crate::common::*;
use gpu_style::backend::ops::random::{normal, uniform};
use gpu_style::backend::prelude::*;

fn random_case<B: Backend>(be: &B, n: usize) -> Vec<Vec<f32>> {
    let x = tr(be, 20, &[n], -1.0, 1.0);
    let lv = tr(be, 21, &[n], -2.0, 1.0);
    let dz = tr(be, 22, &[n], -1.0, 1.0);
    let (dmu, dlv) = be.reparameterize_backward(&lv, &dz, 77).unwrap();
    vec![
        read(be, &be.dropout(&x, 0.3, 1234).unwrap()),
        read(be, &be.reparameterize(&x, &lv, 77).unwrap()),
        read(be, &dmu),
        read(be, &dlv),
    ]
}

#[test]
fn random_streams_gpu_match_cpu() {
    for n in [1, 7, 257, 5003] {
        // the same random streams on both backends (normals through log/cos: 1e-5 relative)
        compare(&format!("random n{n}"), random_case(gpu(), n), random_case(&cpu(), n), 1e-4, 1e-5);
        compare(
            &format!("random n{n} looping grid"),
            random_case(gpu_simple_kernels(), n),
            random_case(&cpu(), n),
            1e-4,
            1e-5,
        );
    }
}

#[test]
fn random_streams_have_the_right_statistics() {
    let n = 20_000u32;
    let u: Vec<f32> = (0..n).map(|i| uniform(9, i)).collect();
    let mean_u = u.iter().sum::<f32>() / n as f32;
    assert!((mean_u - 0.5).abs() < 0.01, "{mean_u}");
    let z: Vec<f32> = (0..n).map(|i| normal(9, i)).collect();
    let mean = z.iter().sum::<f32>() / n as f32;
    let var = z.iter().map(|x| (x - mean) * (x - mean)).sum::<f32>() / n as f32;
    assert!(mean.abs() < 0.03 && (var - 1.0).abs() < 0.05, "mean {mean} var {var}");
    let kept = cpu()
        .to_vec(
            &cpu()
                .dropout(&cpu().from_slice(&vec![1.0; n as usize], &[n as usize]).unwrap(), 0.3, 5)
                .unwrap(),
        )
        .unwrap();
    let frac = kept.iter().filter(|&&x| x > 0.0).count() as f32 / n as f32;
    assert!((frac - 0.7).abs() < 0.02, "{frac}");
    assert!(kept.iter().all(|&x| x == 0.0 || (x - 1.0 / 0.7).abs() < 1e-6));
    assert_ne!(uniform(1, 5), uniform(2, 5), "seeds give different streams");
}

#[test]
fn reparameterize_and_dropout_backward_match_finite_differences() {
    let be = cpu();
    let n = 9;
    let t0 = random(50, n, -1.0, 1.0);
    let p0 = random(51, n, -1.0, 1.0);
    let rz = random(53, n, -1.0, 1.0);
    let (dmu, dlv) = be.reparameterize_backward(&c(&t0, &[n]), &c(&rz, &[n]), 3).unwrap();
    check(
        "reparameterize dmu",
        &p0,
        &rz,
        |m| be.to_vec(&be.reparameterize(&c(m, &[n]), &c(&t0, &[n]), 3).unwrap()).unwrap(),
        &be.to_vec(&dmu).unwrap(),
    );
    check(
        "reparameterize dlogvar",
        &t0,
        &rz,
        |lv| be.to_vec(&be.reparameterize(&c(&p0, &[n]), &c(lv, &[n]), 3).unwrap()).unwrap(),
        &be.to_vec(&dlv).unwrap(),
    );
    let dd = be.dropout(&c(&rz, &[n]), 0.4, 8).unwrap();
    check(
        "dropout",
        &p0,
        &rz,
        |x| be.to_vec(&be.dropout(&c(x, &[n]), 0.4, 8).unwrap()).unwrap(),
        &be.to_vec(&dd).unwrap(),
    );
    assert!(
        gpu().dropout(&gpu().zeros(&[3, 4]).unwrap(), 1.0, 0).is_err(),
        "dropout with p = 1 is refused"
    );
}
