//! FMD and SA (Table 5's style metrics, after RSMT): the Fréchet distance between Gaussians fitted
//! to the style classifier's per-frame features of outputs and of real clips of the target
//! style, per style, averaged with weights by each style's output count; and style accuracy,
//! the fraction of outputs the classifier labels with the target style. Unitless (feature
//! units squared for FMD).
//!
//! d² = |μ₁ − μ₂|² + Tr(Σ₁ + Σ₂ − 2(Σ₁Σ₂)^½). The trace of (Σ₁Σ₂)^½ is taken as Tr((Σ₁^½ Σ₂
//! Σ₁^½)^½), whose argument is symmetric positive semi-definite, through Jacobi eigenvalue
//! decompositions with negative eigenvalues (round-off of near-singular covariances) clamped to
//! zero; so it is stable where a general matrix square root is not.

/// Mean and covariance (biased, 1/n) of rows.
pub struct Gaussian {
    pub mean: Vec<f64>,
    pub cov: Vec<f64>,
    pub dim: usize,
}

impl Gaussian {
    pub fn fit(rows: &[Vec<f64>]) -> Gaussian {
        let dim = rows.first().map(|r| r.len()).unwrap_or(0);
        let n = rows.len().max(1) as f64;
        let mut mean = vec![0f64; dim];
        for r in rows {
            for (m, x) in mean.iter_mut().zip(r) {
                *m += x / n;
            }
        }
        let mut cov = vec![0f64; dim * dim];
        for r in rows {
            for i in 0..dim {
                for j in 0..dim {
                    cov[i * dim + j] += (r[i] - mean[i]) * (r[j] - mean[j]) / n;
                }
            }
        }
        Gaussian { mean, cov, dim }
    }
}

/// Eigenvalues and eigenvectors (columns of v) of a symmetric matrix, by cyclic Jacobi.
pub fn symmetric_eigen(a: &[f64], n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut a = a.to_vec();
    let mut v = vec![0f64; n * n];
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    for _sweep in 0..100 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i * n + j].powi(2))
            .sum();
        if off < 1e-22 {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = a[p * n + q];
                if apq.abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q * n + q] - a[p * n + p]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let (c, s) = (1.0 / (t * t + 1.0).sqrt(), t / (t * t + 1.0).sqrt());
                for k in 0..n {
                    let (akp, akq) = (a[k * n + p], a[k * n + q]);
                    a[k * n + p] = c * akp - s * akq;
                    a[k * n + q] = s * akp + c * akq;
                }
                for k in 0..n {
                    let (apk, aqk) = (a[p * n + k], a[q * n + k]);
                    a[p * n + k] = c * apk - s * aqk;
                    a[q * n + k] = s * apk + c * aqk;
                }
                for k in 0..n {
                    let (vkp, vkq) = (v[k * n + p], v[k * n + q]);
                    v[k * n + p] = c * vkp - s * vkq;
                    v[k * n + q] = s * vkp + c * vkq;
                }
            }
        }
    }
    ((0..n).map(|i| a[i * n + i]).collect(), v)
}

/// The PSD square root of a symmetric matrix (negative eigenvalues clamped to 0).
pub fn sqrt_psd(a: &[f64], n: usize) -> Vec<f64> {
    let (w, v) = symmetric_eigen(a, n);
    let mut out = vec![0f64; n * n];
    for k in 0..n {
        let s = w[k].max(0.0).sqrt();
        for i in 0..n {
            for j in 0..n {
                out[i * n + j] += v[i * n + k] * s * v[j * n + k];
            }
        }
    }
    out
}

fn matmul(a: &[f64], b: &[f64], n: usize) -> Vec<f64> {
    let mut c = vec![0f64; n * n];
    for i in 0..n {
        for k in 0..n {
            let x = a[i * n + k];
            for j in 0..n {
                c[i * n + j] += x * b[k * n + j];
            }
        }
    }
    c
}

/// The squared Fréchet distance between two Gaussians of the same dimension.
pub fn frechet(a: &Gaussian, b: &Gaussian) -> f64 {
    let n = a.dim;
    let mean: f64 = a.mean.iter().zip(&b.mean).map(|(x, y)| (x - y).powi(2)).sum();
    let ra = sqrt_psd(&a.cov, n);
    let m = matmul(&matmul(&ra, &b.cov, n), &ra, n);
    // symmetrise against round-off before the eigen-decomposition
    let m: Vec<f64> = (0..n * n).map(|e| 0.5 * (m[e] + m[(e % n) * n + e / n])).collect();
    let (w, _) = symmetric_eigen(&m, n);
    let tr_sqrt: f64 = w.iter().map(|x| x.max(0.0).sqrt()).sum();
    let tr = |c: &[f64]| (0..n).map(|i| c[i * n + i]).sum::<f64>();
    (mean + tr(&a.cov) + tr(&b.cov) - 2.0 * tr_sqrt).max(0.0)
}

/// FMD over styles: `outputs[s]` and `real[s]` are per-frame feature rows of style s; styles
/// with no outputs or no real rows are skipped. Weighted by the output count of each style.
pub fn fmd(outputs: &[Vec<Vec<f64>>], real: &[Vec<Vec<f64>>]) -> f64 {
    let (mut sum, mut weight) = (0.0, 0.0);
    for (o, r) in outputs.iter().zip(real) {
        if o.is_empty() || r.is_empty() {
            continue;
        }
        sum += o.len() as f64 * frechet(&Gaussian::fit(o), &Gaussian::fit(r));
        weight += o.len() as f64;
    }
    if weight == 0.0 {
        f64::NAN
    } else {
        sum / weight
    }
}

/// Style accuracy: the fraction of (predicted, target) pairs that agree.
pub fn style_accuracy(pairs: &[(usize, usize)]) -> f64 {
    if pairs.is_empty() {
        return f64::NAN;
    }
    pairs.iter().filter(|(p, t)| p == t).count() as f64 / pairs.len() as f64
}

/// Style confusion: `counts[target][predicted]` over (predicted, target) pairs of `n` styles,
/// so each target style's own accuracy can be read (its row's diagonal over the row's sum).
pub fn style_confusion(pairs: &[(usize, usize)], n: usize) -> Vec<Vec<usize>> {
    let mut counts = vec![vec![0; n]; n];
    for &(p, t) in pairs {
        if p < n && t < n {
            counts[t][p] += 1;
        }
    }
    counts
}
