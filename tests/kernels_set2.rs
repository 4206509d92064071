//! Kernel set 2 (layer norm, L1, SmoothL1, KL, dropout, reparameterisation, concat/slice,
//! broadcast add): GPU against the CPU reference on awkward shapes, and the CPU backward against
//! central finite differences (f32 forward, f64 accumulation, h = 1e-2; tolerance 2e-3 + 1e-2·|g|).
mod common;
use common::{assert_close, cpu, fd_check, gpu, gpu_simple_kernels, random};
use gpu_style::backend::cpu::CpuBackend;
use gpu_style::backend::ops::random::{normal, uniform};
use gpu_style::backend::prelude::*;

fn t<B: Backend>(be: &B, seed: u64, shape: &[usize], lo: f32, hi: f32) -> B::Tensor {
    be.from_slice(&random(seed, shape.iter().product(), lo, hi), shape).unwrap()
}

fn v<B: Backend>(be: &B, x: &B::Tensor) -> Vec<f32> {
    be.to_vec(x).unwrap()
}

fn layer_norm_case<B: Backend>(be: &B, rows: usize, d: usize) -> Vec<Vec<f32>> {
    let x = t(be, 1, &[rows, d], -2.0, 2.0);
    let g = t(be, 2, &[d], 0.5, 1.5);
    let b = t(be, 3, &[d], -0.5, 0.5);
    let (y, mean, rstd) = be.layer_norm(&x, &g, &b, 1e-5).unwrap();
    let dy = t(be, 4, &[rows, d], -1.0, 1.0);
    let (dg, db) = (t(be, 5, &[d], -1.0, 1.0), t(be, 6, &[d], -1.0, 1.0));
    let dx = be.layer_norm_backward(&x, &g, &mean, &rstd, &dy, &dg, &db).unwrap();
    [y, mean, rstd, dx, dg, db].iter().map(|x| v(be, x)).collect()
}

fn loss_case<B: Backend>(be: &B, n: usize) -> Vec<Vec<f32>> {
    let p = t(be, 10, &[n], -3.0, 3.0);
    let q = t(be, 11, &[n], -3.0, 3.0);
    let (kd, kl) = be.kl_normal_backward(&p, &q, 0.3).unwrap();
    vec![
        v(be, &be.l1(&p, &q).unwrap()),
        v(be, &be.l1_backward(&p, &q, 0.7).unwrap()),
        v(be, &be.smooth_l1(&p, &q).unwrap()),
        v(be, &be.smooth_l1_backward(&p, &q, 0.7).unwrap()),
        v(be, &be.kl_normal(&p, &q).unwrap()),
        v(be, &kd),
        v(be, &kl),
    ]
}

fn random_case<B: Backend>(be: &B, n: usize) -> Vec<Vec<f32>> {
    let x = t(be, 20, &[n], -1.0, 1.0);
    let lv = t(be, 21, &[n], -2.0, 1.0);
    let dz = t(be, 22, &[n], -1.0, 1.0);
    let (dmu, dlv) = be.reparameterize_backward(&lv, &dz, 77).unwrap();
    vec![
        v(be, &be.dropout(&x, 0.3, 1234).unwrap()),
        v(be, &be.reparameterize(&x, &lv, 77).unwrap()),
        v(be, &dmu),
        v(be, &dlv),
    ]
}

fn layout_case<B: Backend>(be: &B, rows: usize, da: usize, db: usize) -> Vec<Vec<f32>> {
    let a = t(be, 30, &[rows, da], -1.0, 1.0);
    let b = t(be, 31, &[rows, db], -1.0, 1.0);
    let c = be.concat_last(&a, &b).unwrap();
    let back_a = be.slice_last(&c, 0, da).unwrap();
    let back_b = be.slice_last(&c, da, db).unwrap();
    let padded = be.slice_last_backward(&back_b, da + db, da).unwrap();
    let pe = t(be, 32, &[1, da], -1.0, 1.0);
    let x = t(be, 33, &[rows, 1, da], -1.0, 1.0);
    let pe = be.reshape(&pe, &[1, da]).unwrap();
    let y = be.add_broadcast(&x, &pe).unwrap();
    [c, back_a, back_b, padded, y].iter().map(|x| v(be, x)).collect()
}

fn compare(name: &str, g: Vec<Vec<f32>>, c: Vec<Vec<f32>>, rtol: f32, atol: f32) {
    for (i, (a, b)) in g.iter().zip(&c).enumerate() {
        assert_close(&format!("{name} output {i}"), a, b, rtol, atol);
    }
}

#[test]
fn set2_gpu_matches_cpu() {
    // d a multiple of 4 takes the four-column kernels (3×256, 65×12)
    for (rows, d) in [(1, 1), (7, 33), (257, 7), (3, 256), (65, 12)] {
        compare(
            &format!("layer_norm {rows}x{d}"),
            layer_norm_case(gpu(), rows, d),
            layer_norm_case(&cpu(), rows, d),
            1e-4,
            1e-4,
        );
    }
    for n in [1, 7, 257, 5003] {
        compare(&format!("losses n{n}"), loss_case(gpu(), n), loss_case(&cpu(), n), 1e-4, 1e-5);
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
    for (rows, da, db) in [(1, 1, 1), (7, 33, 5), (33, 4, 257)] {
        compare(
            &format!("layout {rows} {da}+{db}"),
            layout_case(gpu(), rows, da, db),
            layout_case(&cpu(), rows, da, db),
            0.0,
            0.0,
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

// ---- finite differences on the CPU reference ----

const H: f32 = 1e-2;

fn check(name: &str, x0: &[f32], r: &[f32], f: impl Fn(&[f32]) -> Vec<f32>, analytic: &[f32]) {
    fd_check(name, H, x0, r, f, analytic)
}

fn c(data: &[f32], shape: &[usize]) -> <CpuBackend as TensorOps>::Tensor {
    cpu().from_slice(data, shape).unwrap()
}

#[test]
fn set2_backward_matches_finite_differences() {
    let be = cpu();
    let (rows, d) = (3, 5);
    let x0 = random(40, rows * d, -2.0, 2.0);
    let g0 = random(41, d, 0.5, 1.5);
    let b0 = random(42, d, -0.5, 0.5);
    let r = random(43, rows * d, -1.0, 1.0);
    let ln = |x: &[f32], g: &[f32], b: &[f32]| {
        be.to_vec(&be.layer_norm(&c(x, &[rows, d]), &c(g, &[d]), &c(b, &[d]), 1e-5).unwrap().0)
            .unwrap()
    };
    let (_, mean, rstd) =
        be.layer_norm(&c(&x0, &[rows, d]), &c(&g0, &[d]), &c(&b0, &[d]), 1e-5).unwrap();
    let (dg, db) = (be.zeros(&[d]).unwrap(), be.zeros(&[d]).unwrap());
    let dx = be
        .layer_norm_backward(
            &c(&x0, &[rows, d]),
            &c(&g0, &[d]),
            &mean,
            &rstd,
            &c(&r, &[rows, d]),
            &dg,
            &db,
        )
        .unwrap();
    check("layer_norm dx", &x0, &r, |x| ln(x, &g0, &b0), &be.to_vec(&dx).unwrap());
    check("layer_norm dgamma", &g0, &r, |g| ln(&x0, g, &b0), &be.to_vec(&dg).unwrap());
    check("layer_norm dbeta", &b0, &r, |b| ln(&x0, &g0, b), &be.to_vec(&db).unwrap());

    let n = 9;
    // keep |p − t| away from 0 (L1's kink) and from 1 (SmoothL1's seam)
    let t0 = random(50, n, -1.0, 1.0);
    let p0: Vec<f32> = t0
        .iter()
        .zip(random(51, n, 0.2, 0.8))
        .zip(random(52, n, 0.0, 1.0))
        .map(|((t, d), s)| if s > 0.5 { t + d } else { t - d - 1.0 })
        .collect();
    let one = [1.3f32];
    let l1 = be.l1_backward(&c(&p0, &[n]), &c(&t0, &[n]), 1.3).unwrap();
    check(
        "l1",
        &p0,
        &one,
        |p| be.to_vec(&be.l1(&c(p, &[n]), &c(&t0, &[n])).unwrap()).unwrap(),
        &be.to_vec(&l1).unwrap(),
    );
    let sl1 = be.smooth_l1_backward(&c(&p0, &[n]), &c(&t0, &[n]), 1.3).unwrap();
    check(
        "smooth_l1",
        &p0,
        &one,
        |p| be.to_vec(&be.smooth_l1(&c(p, &[n]), &c(&t0, &[n])).unwrap()).unwrap(),
        &be.to_vec(&sl1).unwrap(),
    );
    let (kmu, klv) = be.kl_normal_backward(&c(&p0, &[n]), &c(&t0, &[n]), 1.3).unwrap();
    check(
        "kl dmu",
        &p0,
        &one,
        |p| be.to_vec(&be.kl_normal(&c(p, &[n]), &c(&t0, &[n])).unwrap()).unwrap(),
        &be.to_vec(&kmu).unwrap(),
    );
    check(
        "kl dlogvar",
        &t0,
        &one,
        |q| be.to_vec(&be.kl_normal(&c(&p0, &[n]), &c(q, &[n])).unwrap()).unwrap(),
        &be.to_vec(&klv).unwrap(),
    );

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

    // concat's backward is the two slices; slice's backward the padded gradient
    let (a0, b0c) = (random(60, 6, -1.0, 1.0), random(61, 4, -1.0, 1.0));
    let rc = random(62, 10, -1.0, 1.0);
    let dc = c(&rc, &[2, 5]);
    let da = be.slice_last(&dc, 0, 3).unwrap();
    check(
        "concat da",
        &a0,
        &rc,
        |a| be.to_vec(&be.concat_last(&c(a, &[2, 3]), &c(&b0c, &[2, 2])).unwrap()).unwrap(),
        &be.to_vec(&da).unwrap(),
    );
    let rs = random(63, 4, -1.0, 1.0);
    let ds = be.slice_last_backward(&c(&rs, &[2, 2]), 5, 1).unwrap();
    check(
        "slice",
        &rc,
        &rs,
        |x| be.to_vec(&be.slice_last(&c(x, &[2, 5]), 1, 2).unwrap()).unwrap(),
        &be.to_vec(&ds).unwrap(),
    );
}

#[test]
fn set2_shape_errors_name_the_op() {
    let g = gpu();
    let x = g.zeros(&[3, 4]).unwrap();
    let msg = g
        .layer_norm(&x, &g.zeros(&[5]).unwrap(), &g.zeros(&[4]).unwrap(), 1e-5)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("layer_norm") && msg.contains("[3, 4]"), "{msg}");
    assert!(g
        .concat_last(&x, &g.zeros(&[2, 4]).unwrap())
        .unwrap_err()
        .to_string()
        .contains("concat_last"));
    assert!(g.slice_last(&x, 3, 2).unwrap_err().to_string().contains("slice_last"));
    assert!(g.dropout(&x, 1.0, 0).is_err());
}
