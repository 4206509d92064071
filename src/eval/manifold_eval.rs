//! The manifold's reconstruction figures (Table 3): each held-out window encoded, decoded with
//! its own hip signal, and turned back into joint rotations by each of the three
//! reconstructions; the mean distance of global joint positions (cm) from the same
//! reconstruction of the source window, and the contact precision-recall of the reconstructed
//! feet against the source's labels.
use glam::{DQuat, DVec3};
use serde::Serialize;

use crate::backend::Backend;
use crate::error::Result;
use crate::eval::contact_pr::{
    contact_pr, smooth_predictor_ceiling, PrCounts, WITHOUT_SINGLE_FRAME_PHASES,
};
use crate::eval::motion_metrics::{foot_skating, Skating};
use crate::eval::sets::{manifold_windows, ManifoldSet};
use crate::models::manifold::Manifold;
use crate::motion::clip::Pose;
use crate::motion::contact::foot_contacts;
use crate::motion::features::{self, Features, Reconstruction, RootStart};
use crate::motion::windows::{window_starts, NormStats};

/// One reconstruction method's figures.
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct MethodEval {
    /// mean distance of global joint positions from the source window's, cm
    pub position_error_cm: f64,
    pub contacts: PrCounts,
    /// foot skating of the reconstruction (see `eval::motion_metrics`)
    pub skating: Skating,
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct ManifoldEval {
    pub windows: usize,
    pub rotation: MethodEval,
    pub position: MethodEval,
    pub velocity: MethodEval,
    /// foot skating of the source windows themselves
    pub dataset_skating: Skating,
    /// The recall a reconstruction smooth at one frame could reach at best: the source
    /// windows' own contacts without their 1-frame phases
    /// ([`crate::eval::contact_pr::smooth_predictor_ceiling`]).
    pub contact_recall_ceiling: f64,
}

fn poses(positions: Vec<Vec<DVec3>>) -> Vec<Pose> {
    positions
        .into_iter()
        .map(|p| Pose { rotations: vec![DQuat::IDENTITY; p.len()], positions: p })
        .collect()
}

/// Reconstruction error and contact precision-recall over non-overlapping test windows.
pub fn evaluate<B: Backend>(
    be: &B,
    model: &Manifold<B>,
    norms: &(NormStats, NormStats),
    set: &ManifoldSet,
) -> Result<ManifoldEval> {
    set.check_width(model.config.features, "evaluated")?;
    let (t, f) = (model.config.frames, model.config.features);
    let start = RootStart { position: [0.0; 3], yaw: 0.0 };
    let mut e = ManifoldEval::default();
    let mut sums = [0f64; 3];
    let mut counts = 0f64;
    let mut truths = Vec::new();
    for c in &set.test {
        let (_, all_motion, all_hip) = manifold_windows(std::slice::from_ref(c), f, t, t, norms);
        for (w, s) in window_starts(c.frames, t, t).into_iter().enumerate() {
            let (motion, hip) =
                (&all_motion[w * t * f..(w + 1) * t * f], &all_hip[w * t * 3..(w + 1) * t * 3]);
            let (mu, _, _) = model.encode(be, &be.from_slice(motion, &[1, t, f])?)?;
            let (y, _) = model.decode(be, &be.from_slice(hip, &[1, t, 3])?, &mu)?;
            let mut pred = be.to_vec(&y)?;
            for row in pred.chunks_mut(f) {
                norms.0.denormalise(row);
            }
            let raw_hip = c.hip[s * 3..(s + t) * 3].to_vec();
            let source = Features {
                frames: t,
                joints: set.joints,
                motion: c.motion[s * f..(s + t) * f].to_vec(),
                hip: raw_hip.clone(),
                start,
            };
            let predicted =
                Features { frames: t, joints: set.joints, motion: pred, hip: raw_hip, start };
            let truth_contacts: Vec<[bool; 2]> = c.contacts[s * 2..(s + t) * 2]
                .chunks(2)
                .map(|x| [x[0] > 0.5, x[1] > 0.5])
                .collect();
            for (k, method) in
                [Reconstruction::Rotation, Reconstruction::Position, Reconstruction::Velocity]
                    .into_iter()
                    .enumerate()
            {
                let a = features::positions(&features::decode(&source, &set.template, method));
                let b = features::positions(&features::decode(&predicted, &set.template, method));
                let dist: f64 = a
                    .iter()
                    .zip(&b)
                    .flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (*p - *q).length()))
                    .sum::<f64>()
                    / (t * set.joints) as f64;
                sums[k] += dist;
                let skel = &set.template.skeleton;
                if k == 0 {
                    e.dataset_skating.add(foot_skating(skel, &poses(a)));
                }
                let b = poses(b);
                let pr = contact_pr(&foot_contacts(skel, &b), &truth_contacts);
                let m = match k {
                    0 => &mut e.rotation,
                    1 => &mut e.position,
                    _ => &mut e.velocity,
                };
                m.contacts.add(pr);
                m.skating.add(foot_skating(skel, &b));
            }
            truths.push(truth_contacts);
            counts += 1.0;
        }
    }
    e.contact_recall_ceiling =
        smooth_predictor_ceiling(&truths, WITHOUT_SINGLE_FRAME_PHASES).recall();
    e.windows = counts as usize;
    let n = counts.max(1.0);
    e.rotation.position_error_cm = sums[0] / n;
    e.position.position_error_cm = sums[1] / n;
    e.velocity.position_error_cm = sums[2] / n;
    Ok(e)
}
