//! Foot skating and trajectory metrics (Table 5's Fv, XZ and Angle columns).
//!
//! Fv, foot skating, after RSMT (Tang et al. 2023; see `../shared/design/peers.md`): for the
//! ankle and toe joints of both feet, Σ_t |Δp_t|·w_t / #{(t, joint) with w_t > 0}, where |Δp_t|
//! is the joint's horizontal (XZ) displacement from frame t to t + 1 in cm, h_t its height in
//! cm above the floor, and w_t = clamp(2 − 2^{h_t / H}, 0, 1) with H = 2.5 cm, so a foot on
//! the floor counts fully and one above 2.5 cm not at all. Units: cm per frame at 30 fps.
//!
//! Trajectory: both hip signals are integrated from the same start (origin, yaw 0); XZ error
//! is the mean distance of the root positions (cm), Angle error the mean absolute difference
//! of the facing angles (radians, wrapped to [−π, π]).
use crate::motion::clip::Pose;
use crate::motion::features::{integrate_root, RootStart};
use crate::motion::skeleton::{Role, Skeleton};

/// Height, in cm, above which a foot no longer counts towards Fv.
pub const SKATING_HEIGHT_CM: f64 = 2.5;

/// Fv summed and counted, so that clips add up.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Skating {
    pub weighted_slide_cm: f64,
    pub counted: usize,
}

impl Skating {
    pub fn add(&mut self, o: Skating) {
        self.weighted_slide_cm += o.weighted_slide_cm;
        self.counted += o.counted;
    }
    pub fn fv(&self) -> f64 {
        if self.counted == 0 {
            0.0
        } else {
            self.weighted_slide_cm / self.counted as f64
        }
    }
}

/// Fv's weight of a foot joint at `height_cm` above the floor: 1 on the floor, falling to 0 at
/// [`SKATING_HEIGHT_CM`].
pub fn skating_weight(height_cm: f64) -> f64 {
    (2.0 - 2f64.powf(height_cm / SKATING_HEIGHT_CM)).clamp(0.0, 1.0)
}

/// d/dy of [`skating_weight`]: −ln 2 / H · 2^{y/H} on the floor band 0 < y < H, 0 outside it
/// (the clamp). The generator's foot lift follows it (`models::foot_slip::FootSlip`).
pub fn skating_weight_slope(height_cm: f64) -> f64 {
    if height_cm > 0.0 && height_cm < SKATING_HEIGHT_CM {
        -std::f64::consts::LN_2 / SKATING_HEIGHT_CM * 2f64.powf(height_cm / SKATING_HEIGHT_CM)
    } else {
        0.0
    }
}

/// Every term Fv counts, of one clip's global poses (cm, floor at 0): (frame t, foot 0 left or
/// 1 right, the joint's weighted horizontal slide from t to t + 1), for the ankle and toe of
/// each foot wherever the weight is above 0.
fn skating_terms<'a>(
    s: &Skeleton,
    poses: &'a [Pose],
) -> impl Iterator<Item = (usize, usize, f64)> + 'a {
    let joints =
        [Role::LeftAnkle, Role::LeftToe, Role::RightAnkle, Role::RightToe].map(|r| s.role(r));
    (0..poses.len().saturating_sub(1)).flat_map(move |t| {
        joints.into_iter().enumerate().filter_map(move |(k, j)| {
            let (a, b) = (poses[t].positions[j], poses[t + 1].positions[j]);
            let w = skating_weight(a.y);
            (w > 0.0).then(|| (t, k / 2, ((b.x - a.x).powi(2) + (b.z - a.z).powi(2)).sqrt() * w))
        })
    })
}

/// Fv terms of one clip's global poses (cm, floor at 0).
pub fn foot_skating(s: &Skeleton, poses: &[Pose]) -> Skating {
    let mut out = Skating::default();
    for (_, _, slide) in skating_terms(s, poses) {
        out.weighted_slide_cm += slide;
        out.counted += 1;
    }
    out
}

/// Fv in two parts that add up to it: the terms of frames where the foot is planted by
/// `contacts` (per frame, left and right), and those where it is in the air but low enough
/// to count (a foot that skims the floor in its swing, as a shuffle does).
pub fn foot_skating_parts(s: &Skeleton, poses: &[Pose], contacts: &[[bool; 2]]) -> [f64; 2] {
    let (mut parts, mut counted) = ([0f64; 2], 0usize);
    for (t, foot, slide) in skating_terms(s, poses) {
        let planted = contacts.get(t).is_some_and(|c| c[foot]);
        parts[if planted { 0 } else { 1 }] += slide;
        counted += 1;
    }
    parts.map(|p| if counted == 0 { 0.0 } else { p / counted as f64 })
}

/// (mean XZ distance in cm, mean |angle difference| in radians) between two hip signals of the
/// same length.
pub fn trajectory_error(hip: &[f32], reference: &[f32]) -> (f64, f64) {
    let frames = hip.len().min(reference.len()) / 3;
    if frames == 0 {
        return (0.0, 0.0);
    }
    let start = RootStart { position: [0.0; 3], yaw: 0.0 };
    let (pa, ya) = integrate_root(hip, frames, start);
    let (pb, yb) = integrate_root(reference, frames, start);
    let xz = pa
        .iter()
        .zip(&pb)
        .map(|(a, b)| ((a.x - b.x).powi(2) + (a.z - b.z).powi(2)).sqrt())
        .sum::<f64>()
        / frames as f64;
    let wrap = |x: f64| {
        (x + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
    };
    let angle = ya.iter().zip(&yb).map(|(a, b)| wrap(a - b).abs()).sum::<f64>() / frames as f64;
    (xz, angle)
}
