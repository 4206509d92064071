//! Temporal windows and normalisation statistics.
use serde::{Deserialize, Serialize};

/// Start frames of windows of `len` frames every `stride` frames (the last window ends at or
/// before the clip's end; a clip shorter than `len` gives none).
pub fn window_starts(frames: usize, len: usize, stride: usize) -> Vec<usize> {
    if frames < len || len == 0 {
        return Vec::new();
    }
    (0..=frames - len).step_by(stride.max(1)).collect()
}

/// Window starts covering all of `frames` (at least `len`): every `len / 2`, the last one
/// ending at the clip's end, for models run over clips longer than their window.
pub fn cover(frames: usize, len: usize) -> Vec<usize> {
    let mut starts: Vec<usize> = (0..=frames - len).step_by((len / 2).max(1)).collect();
    if *starts.last().unwrap() != frames - len {
        starts.push(frames - len);
    }
    starts
}

/// Rows `start .. start + n` of `data` ([frames, width]), wrapping past the end: how a source
/// shorter than the clip it is read beside is looped.
pub fn looped_rows(data: &[f32], width: usize, start: usize, n: usize) -> Vec<f32> {
    let frames = data.len() / width;
    (start..start + n)
        .flat_map(|i| data[(i % frames) * width..(i % frames + 1) * width].iter().copied())
        .collect()
}

/// Frame `k`'s weight in a window of `len` frames when [`blend_windows`] blends it with its
/// neighbours: triangular, highest mid-window, so seams do not show.
pub fn blend_weight(k: usize, len: usize) -> f64 {
    (k.min(len - 1 - k) + 1) as f64
}

/// The total [`blend_weight`] on each of `frames` frames from windows of `len` at `starts`.
pub fn blend_totals(starts: &[usize], frames: usize, len: usize) -> Vec<f64> {
    let mut total = vec![0f64; frames];
    for &s in starts {
        for k in 0..len {
            total[s + k] += blend_weight(k, len);
        }
    }
    total
}

/// Blends per-window outputs `values` ([windows, len, width], window i starting at
/// `starts[i]`) into one sequence [frames, width], each frame a weighted mean of the windows
/// that hold it, with [`blend_weight`]'s triangular weights.
pub fn blend_windows(
    starts: &[usize],
    frames: usize,
    len: usize,
    width: usize,
    values: &[f32],
) -> Vec<f32> {
    let (mut acc, mut weight) = (vec![0f64; frames * width], vec![0f64; frames]);
    for (i, &s) in starts.iter().enumerate() {
        for k in 0..len {
            let w = blend_weight(k, len);
            let row = &values[(i * len + k) * width..(i * len + k + 1) * width];
            for (a, v) in acc[(s + k) * width..(s + k + 1) * width].iter_mut().zip(row) {
                *a += w * *v as f64;
            }
            weight[s + k] += w;
        }
    }
    acc.iter().enumerate().map(|(e, v)| (v / weight[e / width]) as f32).collect()
}

/// Mean and standard deviation per feature dimension; for motion features each std is averaged
/// over its 3-dim group (x, y, z of a position, a velocity, or one column of a 6D rotation), as
/// Holden et al. do, so that normalisation does not distort directions. The hip signal, whose
/// three dimensions have different units, uses groups of 1. Saved with every model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NormStats {
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
}

/// Stds below this are raised to it, so constant dimensions do not blow up.
pub const MIN_STD: f64 = 1e-4;

impl NormStats {
    /// From rows of `dim` values (f64 accumulation).
    pub fn compute<'a>(
        rows: impl IntoIterator<Item = &'a [f32]>,
        dim: usize,
        group: usize,
    ) -> NormStats {
        let mut sum = vec![0f64; dim];
        let mut sq = vec![0f64; dim];
        let mut n = 0f64;
        for r in rows {
            for (k, &x) in r.iter().take(dim).enumerate() {
                sum[k] += x as f64;
                sq[k] += x as f64 * x as f64;
            }
            n += 1.0;
        }
        let n = n.max(1.0);
        let mean: Vec<f64> = sum.iter().map(|s| s / n).collect();
        let var: Vec<f64> = sq.iter().zip(&mean).map(|(s, m)| (s / n - m * m).max(0.0)).collect();
        let mut std = vec![0f32; dim];
        for g in (0..dim).step_by(group.max(1)) {
            let end = (g + group.max(1)).min(dim);
            let avg = (g..end).map(|k| var[k].sqrt()).sum::<f64>() / (end - g) as f64;
            for s in &mut std[g..end] {
                *s = avg.max(MIN_STD) as f32;
            }
        }
        NormStats { mean: mean.iter().map(|&m| m as f32).collect(), std }
    }

    pub fn normalise(&self, row: &mut [f32]) {
        for (k, x) in row.iter_mut().enumerate() {
            *x = (*x - self.mean[k]) / self.std[k];
        }
    }

    pub fn denormalise(&self, row: &mut [f32]) {
        for (k, x) in row.iter_mut().enumerate() {
            *x = *x * self.std[k] + self.mean[k];
        }
    }
}
