//! The supplement's §3.1 analysis: walking clips cut into 20-frame pieces, each piece's hip
//! velocity min-max normalised (per dimension, within the piece), clustered by K-means (k = 6).
//! If hip velocity determines contact timing, pieces in one cluster share contact patterns.
//! The score compares the mean Hamming distance between the 2×20 contact patterns of pieces in
//! different clusters with that of pieces in the same cluster (a ratio above 1: more alike
//! within), beside the same ratio for a random assignment of the same cluster sizes.
use serde::Serialize;

use crate::eval::contact_pr::ContactClip;
use crate::rng::Rng;

pub const PIECE_FRAMES: usize = 20;

pub struct Piece {
    pub clip: String,
    pub start: usize,
    /// PIECE_FRAMES × 3, min-max normalised
    pub hip: Vec<f32>,
    pub contacts: Vec<[bool; 2]>,
}

pub fn pieces(clips: &[ContactClip]) -> Vec<Piece> {
    let mut out = Vec::new();
    for c in clips {
        for s in (0..c.frames().saturating_sub(PIECE_FRAMES - 1)).step_by(PIECE_FRAMES) {
            let mut hip = c.hip[s * 3..(s + PIECE_FRAMES) * 3].to_vec();
            for d in 0..3 {
                let vals: Vec<f32> = (0..PIECE_FRAMES).map(|t| hip[t * 3 + d]).collect();
                let (lo, hi) = vals
                    .iter()
                    .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
                for t in 0..PIECE_FRAMES {
                    hip[t * 3 + d] = if hi > lo { (hip[t * 3 + d] - lo) / (hi - lo) } else { 0.5 };
                }
            }
            out.push(Piece {
                clip: c.name.clone(),
                start: s,
                hip,
                contacts: c.contacts[s..s + PIECE_FRAMES].to_vec(),
            });
        }
    }
    out
}

fn dist2(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// K-means with k-means++ seeding; returns each piece's cluster.
pub fn kmeans(points: &[&[f32]], k: usize, seed: u64, iterations: usize) -> Vec<usize> {
    let mut rng = Rng::new(seed);
    let n = points.len();
    if n == 0 {
        return Vec::new();
    }
    let mut centres: Vec<Vec<f32>> = vec![points[rng.below(n)].to_vec()];
    while centres.len() < k.min(n) {
        let d: Vec<f32> = points
            .iter()
            .map(|p| centres.iter().map(|c| dist2(p, c)).fold(f32::INFINITY, f32::min))
            .collect();
        let total: f32 = d.iter().sum();
        let mut r = rng.uniform() * total;
        let mut pick = n - 1;
        for (i, di) in d.iter().enumerate() {
            r -= di;
            if r <= 0.0 {
                pick = i;
                break;
            }
        }
        centres.push(points[pick].to_vec());
    }
    let mut assign = vec![0; n];
    for _ in 0..iterations {
        let mut changed = false;
        for (i, p) in points.iter().enumerate() {
            let best = (0..centres.len())
                .min_by(|&a, &b| dist2(p, &centres[a]).total_cmp(&dist2(p, &centres[b])))
                .unwrap_or(0);
            changed |= best != assign[i];
            assign[i] = best;
        }
        for (c, centre) in centres.iter_mut().enumerate() {
            let members: Vec<&&[f32]> =
                points.iter().zip(&assign).filter(|(_, &a)| a == c).map(|(p, _)| p).collect();
            if members.is_empty() {
                continue;
            }
            for (d, v) in centre.iter_mut().enumerate() {
                *v = members.iter().map(|m| m[d]).sum::<f32>() / members.len() as f32;
            }
        }
        if !changed {
            break;
        }
    }
    assign
}

fn hamming(a: &[[bool; 2]], b: &[[bool; 2]]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x[0] != y[0]) as u32 + (x[1] != y[1]) as u32).sum::<u32>() as f64
}

#[derive(Clone, Debug, Serialize)]
pub struct ClusterScore {
    pub pieces: usize,
    pub cluster_sizes: Vec<usize>,
    pub mean_hamming_within: f64,
    pub mean_hamming_across: f64,
    /// across / within: above 1 when contact patterns are more alike within clusters
    pub ratio: f64,
    /// the same ratio for a random assignment with the same cluster sizes
    pub random_ratio: f64,
}

pub fn score(pieces: &[Piece], assign: &[usize], k: usize, seed: u64) -> ClusterScore {
    let ratio_of = |assign: &[usize]| {
        let (mut w, mut nw, mut a, mut na) = (0.0, 0.0, 0.0, 0.0);
        // a fixed subsample of pairs keeps this quadratic sum quick on large sets
        let step = (pieces.len() / 600).max(1);
        for i in (0..pieces.len()).step_by(step) {
            for j in (i + 1..pieces.len()).step_by(step) {
                let h = hamming(&pieces[i].contacts, &pieces[j].contacts);
                if assign[i] == assign[j] {
                    w += h;
                    nw += 1.0;
                } else {
                    a += h;
                    na += 1.0;
                }
            }
        }
        let (w, a) = (w / f64::max(nw, 1.0), a / f64::max(na, 1.0));
        (w, a, a / w.max(1e-9))
    };
    let (within, across, ratio) = ratio_of(assign);
    let mut shuffled = assign.to_vec();
    Rng::new(seed ^ 0x5EED).shuffle(&mut shuffled);
    let (_, _, random_ratio) = ratio_of(&shuffled);
    let mut sizes = vec![0; k];
    for &a in assign {
        sizes[a] += 1;
    }
    ClusterScore {
        pieces: pieces.len(),
        cluster_sizes: sizes,
        mean_hamming_within: within,
        mean_hamming_across: across,
        ratio,
        random_ratio,
    }
}

/// Fig. 1-style picture: one column per cluster, `per_cluster` member pieces per column; each
/// piece is two rows of 20 cells, left foot above right, dark where the foot is down.
pub fn render(
    pieces: &[Piece],
    assign: &[usize],
    k: usize,
    per_cluster: usize,
    path: &std::path::Path,
) -> crate::Result<()> {
    let (cell, gap, pad) = (8u32, 6u32, 16u32);
    let piece_h = 2 * cell + gap;
    let col_w = PIECE_FRAMES as u32 * cell + pad;
    let (w, h) = (k as u32 * col_w + pad, per_cluster as u32 * piece_h + 2 * pad);
    let mut img = image::RgbImage::from_pixel(w, h, image::Rgb([255, 255, 255]));
    for c in 0..k {
        let members: Vec<&Piece> = pieces
            .iter()
            .zip(assign)
            .filter(|(_, &a)| a == c)
            .map(|(p, _)| p)
            .take(per_cluster)
            .collect();
        for (m, piece) in members.iter().enumerate() {
            for (t, contact) in piece.contacts.iter().enumerate() {
                for foot in 0..2 {
                    let colour = match (foot, contact[foot]) {
                        (0, true) => image::Rgb([200, 60, 40]),
                        (1, true) => image::Rgb([40, 90, 200]),
                        _ => image::Rgb([232, 232, 232]),
                    };
                    let x0 = pad + c as u32 * col_w + t as u32 * cell;
                    let y0 = pad + m as u32 * piece_h + foot as u32 * cell;
                    for y in y0..y0 + cell - 1 {
                        for x in x0..x0 + cell - 1 {
                            img.put_pixel(x, y, colour);
                        }
                    }
                }
            }
        }
    }
    crate::fsio::write_png(&img, path)
}
