//! The foot-planting term: how far the decoded feet slide over the floor, differentiable through
//! FK back to the motion features. The generator's training adds it as a loss
//! (`train transfer --foot-planting-loss`), and inference lowers it by refining the
//! generator's latent through the frozen decoder (`transfer::refine_latent`).
use crate::backend::{expect_shape, Backend, TensorMeta, Transpose};
use crate::error::{Error, Result};
use crate::eval::motion_metrics;
use crate::motion::clip::floor_of_lows;
use crate::motion::windows::NormStats;
use crate::nn::kinematics::{FkCache, ForwardKinematics};

/// The foot-planting term's measure: how far each foot joint (ankles and toes) slides over the
/// floor from frame t to t + 1, from FK of the decoded rotations, as the rotation-based
/// reconstruction that Fv and Eq. 2 measure places the feet. In frame t's root frame the world
/// displacement of a joint at root-frame position p is
///   d_t = R_y(ω_t)·p_{t+1} − p_t + (h_x, 0, h_z)_t,
/// h = (root XZ velocity in the root frame, yaw rate ω) the output's hip signal (cm/frame,
/// rad/frame), so d is exactly what the velocity features store for a clip's own motion. Only
/// the horizontal part is kept, as Fv counts it: per foot joint (x, z), 8 slots. On the device,
/// with P the FK positions [N·T, 3J]: F = P·pick (each foot joint's (x, z)), G = P·turn (its
/// (z, −x)), so R_y(ω)·p = cos ω·F + sin ω·G; the hip enters as per-frame constants.
pub struct FootSlip<B: Backend> {
    fk: ForwardKinematics<B>,
    /// [3J, 8]
    pick: B::Tensor,
    /// [3J, 8]
    turn: B::Tensor,
    feet: [usize; 4],
}

/// Below this slip (cm/frame) the foot-planting term's gradient d/|d| is taken as d/floor, so
/// a foot standing still does not get an unbounded pull.
pub const SLIP_GRADIENT_FLOOR_CM: f32 = 1e-3;

/// Where [`FootSlip::planting_by_contact`] reads each foot joint's height from, for Fv's height
/// weight. The default: FK heights above the decoder's floor (y = 0), as training sees them.
#[derive(Clone, Copy, Debug, Default)]
pub struct FootHeights<'a> {
    /// [N, T, 4] cm added to each foot joint's height (per item and frame, in the order of
    /// `feet`): where the output will be written on another rig, the weight is that of the foot
    /// as it will stand there (`transfer::WrittenRig::raised`).
    pub raised: Option<&'a [f32]>,
    /// Heights above each item's own floor: the 5th percentile of its lowest foot joint per
    /// frame (`motion::clip::floor_of_lows`, as a clip's floor is found), held fixed.
    ///
    /// Why: the output is written on its own floor, and Fv is measured there. Read above y = 0,
    /// the lift was met by raising every foot of a window together: raw outputs stood 0.4–0.6 cm
    /// above their own floor, and put back on it, their swings skimmed as before (2 held-out
    /// Bandai walks in the exhausted style: Fv 0.43 and 0.44 on their own floor; read from it,
    /// 0.29 and 0.30, against the contents' 0.21 and 0.25).
    pub own_floor: bool,
}

impl FootHeights<'_> {
    /// Each foot joint's height [N, T, 4] as the weight reads it, from the FK heights [N, T, 4].
    fn read(&self, fk: &[f32], t: usize) -> Vec<f64> {
        let mut y: Vec<f64> = match self.raised {
            Some(r) => fk.iter().zip(r).map(|(&y, &r)| y as f64 + r as f64).collect(),
            None => fk.iter().map(|&y| y as f64).collect(),
        };
        if self.own_floor {
            for item in y.chunks_mut(4 * t) {
                let lows = item.chunks(4).map(|f| f.iter().copied().fold(f64::INFINITY, f64::min));
                let floor = floor_of_lows(lows.collect());
                item.iter_mut().for_each(|v| *v -= floor);
            }
        }
        y
    }
}

/// (item, slot, frame) of every element of a slip [N, 8, T − 1], in memory order.
fn slip_slots(n: usize, t: usize) -> impl Iterator<Item = (usize, usize, usize)> {
    (0..n).flat_map(move |i| (0..8).flat_map(move |slot| (0..t - 1).map(move |f| (i, slot, f))))
}

/// What the slip's backward needs.
pub struct FootSlipCache<B: Backend> {
    fk: FkCache<B>,
    cos: B::Tensor,
    sin: B::Tensor,
    frames: usize,
}

impl<B: Backend> FootSlip<B> {
    /// For features of `skeleton` in the normalisation `norm`; `feet` as
    /// `motion::contact::foot_joints` gives them.
    pub fn new(
        be: &B,
        skeleton: &crate::motion::skeleton::Skeleton,
        norm: &NormStats,
        feet: [usize; 4],
    ) -> Result<Self> {
        let fk = ForwardKinematics::new(be, skeleton, Some(norm))?;
        let j3 = 3 * fk.joints;
        let (mut pick, mut turn) = (vec![0f32; j3 * 8], vec![0f32; j3 * 8]);
        for (k, &j) in feet.iter().enumerate() {
            let (x, z) = (3 * j, 3 * j + 2);
            pick[x * 8 + 2 * k] = 1.0;
            pick[z * 8 + 2 * k + 1] = 1.0;
            turn[z * 8 + 2 * k] = 1.0;
            turn[x * 8 + 2 * k + 1] = -1.0;
        }
        Ok(FootSlip {
            pick: be.from_slice(&pick, &[j3, 8])?,
            turn: be.from_slice(&turn, &[j3, 8])?,
            feet,
            fk,
        })
    }

    /// motion [N, T, F] (normalised) and its hip signal in cm/frame and rad/frame ([N, T, 3],
    /// on the host) → the slip d [N, 8, T − 1] in cm/frame, slots (x, z) of the left ankle, left
    /// toe, right ankle, right toe; and the foot joints' FK heights [N, T, 4] in cm.
    pub fn slip(
        &self,
        be: &B,
        motion: &B::Tensor,
        hip_cm: &[f32],
    ) -> Result<(B::Tensor, Vec<f32>, FootSlipCache<B>)> {
        let (n, t) = (motion.shape()[0], motion.shape()[1]);
        expect_shape("foot slip", "hip", &[hip_cm.len()], &[n * t * 3])?;
        if t < 2 {
            return Err(Error::shape("foot slip", format!("{t} frames: a slip needs two")));
        }
        let (positions, fk) = self.fk.forward(be, motion)?;
        let heights: Vec<f32> = {
            let p = be.to_vec(&positions)?;
            let j = self.fk.joints;
            (0..n * t).flat_map(|r| self.feet.map(|f| p[(r * j + f) * 3 + 1])).collect()
        };
        let flat = be.reshape(&positions, &[n * t, 3 * self.fk.joints])?;
        let by_time = |x: &B::Tensor| -> Result<B::Tensor> {
            be.transpose_last2(&be.reshape(x, &[n, t, 8])?)
        };
        let picked = by_time(&be.matmul(&flat, Transpose::No, &self.pick, Transpose::No, None)?)?;
        let turned = by_time(&be.matmul(&flat, Transpose::No, &self.turn, Transpose::No, None)?)?;
        // per-frame constants from the hip, in the slip's layout [N, 8, T − 1]
        let per_slot = |value: &dyn Fn(&[f32], usize) -> f32| -> Vec<f32> {
            slip_slots(n, t)
                .map(|(i, slot, f)| value(&hip_cm[(i * t + f) * 3..(i * t + f) * 3 + 3], slot))
                .collect()
        };
        let shape = [n, 8, t - 1];
        let cos = be.from_slice(&per_slot(&|h, _| h[2].cos()), &shape)?;
        let sin = be.from_slice(&per_slot(&|h, _| h[2].sin()), &shape)?;
        let root = be.from_slice(&per_slot(&|h, slot| h[slot % 2]), &shape)?;
        let next = be.add(
            &be.mul(&cos, &be.slice_last(&picked, 1, t - 1)?)?,
            &be.mul(&sin, &be.slice_last(&turned, 1, t - 1)?)?,
        )?;
        let d = be.add(&be.add_scaled(&next, &be.slice_last(&picked, 0, t - 1)?, -1.0)?, &root)?;
        Ok((d, heights, FootSlipCache { fk, cos, sin, frames: t }))
    }

    /// dL/dmotion from dL/dd.
    pub fn slip_backward(
        &self,
        be: &B,
        c: &FootSlipCache<B>,
        d_slip: &B::Tensor,
    ) -> Result<B::Tensor> {
        self.slip_and_heights_backward(be, c, d_slip, None)
    }

    /// dL/dmotion from dL/dd and, where given, dL/d(the foot joints' heights) [N, T, 4] on the
    /// host (the second output of [`slip`](Self::slip)).
    fn slip_and_heights_backward(
        &self,
        be: &B,
        c: &FootSlipCache<B>,
        d_slip: &B::Tensor,
        d_heights: Option<&[f32]>,
    ) -> Result<B::Tensor> {
        let t = c.frames;
        let n = d_slip.shape()[0];
        let d_picked = be.add_scaled(
            &be.slice_last_backward(&be.mul(&c.cos, d_slip)?, t, 1)?,
            &be.slice_last_backward(d_slip, t, 0)?,
            -1.0,
        )?;
        let d_turned = be.slice_last_backward(&be.mul(&c.sin, d_slip)?, t, 1)?;
        let flat = |x: &B::Tensor| -> Result<B::Tensor> {
            be.reshape(&be.transpose_last2(x)?, &[n * t, 8])
        };
        let mut d_positions = be.add(
            &be.matmul(&flat(&d_picked)?, Transpose::No, &self.pick, Transpose::Yes, None)?,
            &be.matmul(&flat(&d_turned)?, Transpose::No, &self.turn, Transpose::Yes, None)?,
        )?;
        if let Some(dh) = d_heights {
            let j3 = 3 * self.fk.joints;
            let mut dy = vec![0f32; n * t * j3];
            for (r, row) in dh.chunks(4).enumerate() {
                for (k, &foot) in self.feet.iter().enumerate() {
                    dy[r * j3 + 3 * foot + 1] = row[k];
                }
            }
            d_positions = be.add(&d_positions, &be.from_slice(&dy, &[n * t, j3])?)?;
        }
        self.fk.backward(be, &c.fk, &be.reshape(&d_positions, &[n * t, self.fk.joints, 3])?)
    }

    /// The foot-planting term with given weights W [N, 4, T − 1] per foot joint and frame (held
    /// fixed): Σ W·|d| / Σ W, |d| the joint's horizontal slip in cm/frame (the weighted mean
    /// slip that Fv itself averages). Returns (loss, weight·dL/dmotion).
    ///
    /// Why the slip and not its square: a squared slip is lowered most by slowing the few fast
    /// low feet of toe-off and heel strike, and a generator fine-tuned on it (0.02, 600 steps)
    /// slowed them by letting every planted foot creep instead: Fv of its outputs doubled. The
    /// slip itself pulls a planted foot's small creep as hard as a large one (0.05, 600 steps:
    /// Fv −16%, docs/results.md).
    pub fn planting_with(
        &self,
        be: &B,
        motion: &B::Tensor,
        hip_cm: &[f32],
        w: &[f32],
        weight: f32,
    ) -> Result<(B::Tensor, B::Tensor)> {
        let (d, _, cache) = self.slip(be, motion, hip_cm)?;
        self.planting_of(be, &d, &cache, w, None, weight)
    }

    /// `lift`: where given, (dw/dy [N, 4, T − 1] of each weight against its joint's height at
    /// frame t, the weight of that gradient), so that a weight that depends on the height is
    /// lowered by lifting the foot; Σ W stays fixed.
    fn planting_of(
        &self,
        be: &B,
        d: &B::Tensor,
        cache: &FootSlipCache<B>,
        w: &[f32],
        lift: Option<(&[f32], f32)>,
        weight: f32,
    ) -> Result<(B::Tensor, B::Tensor)> {
        let (n, t1) = (d.shape()[0], d.shape()[2]);
        expect_shape("foot planting", "weights", &[w.len()], &[n * 4 * t1])?;
        // slots 2j and 2j + 1 of d hold joint j's (x, z): per joint and frame, on the host
        let slip = be.to_vec(d)?;
        let mut grad = vec![0f32; slip.len()];
        let t = t1 + 1;
        let mut d_heights = lift.map(|_| vec![0f32; n * t * 4]);
        let (mut loss, mut total) = (0f64, 0f64);
        for i in 0..n {
            for j in 0..4 {
                for f in 0..t1 {
                    let wj = w[(i * 4 + j) * t1 + f];
                    let (x, z) = ((i * 8 + 2 * j) * t1 + f, (i * 8 + 2 * j + 1) * t1 + f);
                    let length = (slip[x] * slip[x] + slip[z] * slip[z]).sqrt();
                    loss += (wj * length) as f64;
                    total += wj as f64;
                    // d|d|/dd = d/|d|, bounded where the foot stands still
                    let g = wj / length.max(SLIP_GRADIENT_FLOOR_CM);
                    grad[x] = g * slip[x];
                    grad[z] = g * slip[z];
                    if let (Some(dh), Some((dw_dy, _))) = (d_heights.as_mut(), lift) {
                        dh[(i * t + f) * 4 + j] = length * dw_dy[(i * 4 + j) * t1 + f];
                    }
                }
            }
        }
        let total = total.max(1e-6);
        for g in &mut grad {
            *g *= weight / total as f32;
        }
        if let (Some(dh), Some((_, lift_weight))) = (d_heights.as_mut(), lift) {
            for g in dh.iter_mut() {
                *g *= lift_weight / total as f32;
            }
        }
        let d_motion = self.slip_and_heights_backward(
            be,
            cache,
            &be.from_slice(&grad, d.shape())?,
            d_heights.as_deref(),
        )?;
        Ok((be.from_slice(&[(loss / total) as f32], &[1])?, d_motion))
    }

    /// The foot-planting term of a step: [`planting_with`](Self::planting_with) where a foot
    /// joint counts by the larger of f_δ's contact probability of its foot from the case's own
    /// hip (`contact` [N, 2, T]) and Fv's height weight clamp(2 − 2^{y/H}, 0, 1) of the joint at
    /// frame t. Both are held fixed, so the term cannot be lowered by moving the contacts;
    /// `hip` is the output hip [N, T, 3] in `hip_norm`. `lift` weighs the gradient through the
    /// height weight where it is the larger (see [`planting_by_contact`](Self::planting_by_contact)).
    #[allow(clippy::too_many_arguments)]
    pub fn planting(
        &self,
        be: &B,
        motion: &B::Tensor,
        hip: &B::Tensor,
        hip_norm: &NormStats,
        contact: &B::Tensor,
        weight: f32,
        lift: f32,
    ) -> Result<(B::Tensor, B::Tensor)> {
        let mut hip_cm = be.to_vec(hip)?;
        for row in hip_cm.chunks_mut(3) {
            hip_norm.denormalise(row);
        }
        self.planting_by_contact(
            be,
            motion,
            &hip_cm,
            &be.to_vec(contact)?,
            FootHeights::default(),
            weight,
            lift,
        )
    }

    /// [`planting`](Self::planting) with the hip in cm/frame and f_δ's contact probabilities
    /// `p` [N, 2, T] on the host. Each foot joint weighs max(p, h(y)), h Fv's height weight
    /// clamp(2 − 2^{y/H}, 0, 1). With `lift` 0 both are held fixed. With `lift` > 0, where h(y)
    /// is the larger (a foot that f_δ has in the air, skimming the floor), the gradient also
    /// runs through h(y), times `lift`: such a foot is lifted as well as slowed, as Fv counts
    /// it. Fv of the slow styles is mostly such feet (docs/results.md). p stays fixed, so a
    /// planted foot cannot escape the term by rising, and Σ W is held fixed, so no foot is
    /// pushed down to count more. `heights` says where each height is read from: the decoder's
    /// floor, or each item's own, and raised for another rig ([`FootHeights`]).
    #[allow(clippy::too_many_arguments)]
    pub fn planting_by_contact(
        &self,
        be: &B,
        motion: &B::Tensor,
        hip_cm: &[f32],
        p: &[f32],
        heights: FootHeights<'_>,
        weight: f32,
        lift: f32,
    ) -> Result<(B::Tensor, B::Tensor)> {
        let (n, t) = (motion.shape()[0], motion.shape()[1]);
        expect_shape("foot planting", "contact", &[p.len()], &[n * 2 * t])?;
        if let Some(r) = heights.raised {
            expect_shape("foot planting", "raised heights", &[r.len()], &[n * t * 4])?;
        }
        let (d, fk_heights, cache) = self.slip(be, motion, hip_cm)?;
        let y = heights.read(&fk_heights, t);
        let (mut w, mut dw_dy) = (Vec::new(), Vec::new());
        for (i, joint, f) in (0..n)
            .flat_map(|i| (0..4).flat_map(move |joint| (0..t - 1).map(move |f| (i, joint, f))))
        {
            let y = y[(i * t + f) * 4 + joint];
            let h = motion_metrics::skating_weight(y);
            let contact = p[(i * 2 + joint / 2) * t + f] as f64;
            w.push(contact.max(h) as f32);
            dw_dy.push(if h > contact {
                motion_metrics::skating_weight_slope(y) as f32
            } else {
                0.0
            });
        }
        let lift = (lift > 0.0).then_some((dw_dy.as_slice(), lift));
        self.planting_of(be, &d, &cache, &w, lift, weight)
    }
}
