//! What a stylised output does against its sources, measured on the BVH files alone (no model):
//! the figures issue-style checks of a transfer read. Every clip is read as a user's file is
//! (`features::prepare`: cm, 30 fps, floor at 0) and labelled with the default physical rule
//! (`motion::contact`).
//!
//! Per clip ([`MotionStats`]): stance per foot, steps per second (contact onsets of both feet),
//! Fv (`motion_metrics`) and its parts while planted and in the air, the foot bone's pitch
//! (ankle → toe) averaged over the frames where that foot is down, the mean hips height, and
//! the hips' horizontal path.
//!
//! Between an output and a source ([`Follow`]), frame by frame or with the source time-warped
//! onto the output's frames (frame f reads the source's frame f·(n_source − 1)/(n_output − 1),
//! nearest): the mean hips XZ distance (cm), the mean facing difference (degrees), the
//! difference of mean hips heights (cm), of stance fractions, and the contact timeline's state
//! changes matched with the supplement's §3.2 rule (`contact_pr`, the source's as the truth).
use serde::Serialize;

use crate::eval::contact_pr::{contact_pr, PrCounts};
use crate::eval::motion_metrics::{foot_skating, foot_skating_parts};
use crate::motion::clip::{Clip, Pose};
use crate::motion::contact::{foot_contacts, stance_stats};
use crate::motion::features::{facing_yaw, prepare, PIPELINE_FPS};
use crate::motion::skeleton::Role;

/// One clip, prepared, with its global poses and contact labels.
pub struct Measured {
    pub clip: Clip,
    pub poses: Vec<Pose>,
    pub contacts: Vec<[bool; 2]>,
}

impl Measured {
    pub fn of(clip: Clip) -> Measured {
        let (clip, poses, ..) = prepare(clip);
        let contacts = foot_contacts(&clip.skeleton, &poses);
        Measured { clip, poses, contacts }
    }

    fn hips(&self) -> Vec<glam::DVec3> {
        let h = self.clip.skeleton.role(Role::Hips);
        self.poses.iter().map(|p| p.positions[h]).collect()
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct MotionStats {
    pub frames: usize,
    /// per foot (left, right): the share of frames in contact
    pub stance: [f64; 2],
    /// contact onsets of both feet per second
    pub steps_per_s: f64,
    /// foot skating, cm per frame at 30 fps
    pub fv: f64,
    /// Fv's part from frames where the foot is planted, and from frames where it is in the
    /// air but within Fv's 2.5 cm of the floor; they add up to `fv`
    pub fv_planted: f64,
    pub fv_in_air: f64,
    /// per foot: the mean ankle → toe pitch (degrees, negative: toe below the ankle) over the
    /// frames where that foot is down; None where it never is
    pub planted_foot_pitch_deg: [Option<f64>; 2],
    /// per foot: the toe joint's mean height over the frames where that foot is down (cm
    /// above the floor estimate); None where it never is
    pub planted_toe_height_cm: [Option<f64>; 2],
    pub mean_hips_height_cm: f64,
}

pub fn motion_stats(m: &Measured) -> MotionStats {
    let s = &m.clip.skeleton;
    let stats = stance_stats(&m.contacts);
    let seconds = m.poses.len() as f64 / PIPELINE_FPS;
    let pitch = [(Role::LeftAnkle, Role::LeftToe), (Role::RightAnkle, Role::RightToe)]
        .map(|(a, t)| (s.role(a), s.role(t)));
    let planted_foot_pitch_deg = [0, 1].map(|k| {
        let (a, t) = pitch[k];
        let v: Vec<f64> = m
            .poses
            .iter()
            .zip(&m.contacts)
            .filter(|(_, c)| c[k])
            .map(|(p, _)| {
                let d = p.positions[t] - p.positions[a];
                d.y.atan2((d.x * d.x + d.z * d.z).sqrt()).to_degrees()
            })
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    });
    let planted_toe_height_cm = [0, 1].map(|k| {
        let t = pitch[k].1;
        let v: Vec<f64> = m
            .poses
            .iter()
            .zip(&m.contacts)
            .filter(|(_, c)| c[k])
            .map(|(p, _)| p.positions[t].y)
            .collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    });
    let hips = m.hips();
    let [fv_planted, fv_in_air] = foot_skating_parts(s, &m.poses, &m.contacts);
    MotionStats {
        planted_toe_height_cm,
        frames: m.poses.len(),
        stance: [stats[0].0, stats[1].0],
        steps_per_s: (stats[0].1 + stats[1].1) as f64 / seconds.max(1e-9),
        fv: foot_skating(s, &m.poses).fv(),
        fv_planted,
        fv_in_air,
        planted_foot_pitch_deg,
        mean_hips_height_cm: hips.iter().map(|h| h.y).sum::<f64>() / hips.len().max(1) as f64,
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct Follow {
    pub hips_xz_error_cm: f64,
    pub facing_error_deg: f64,
    /// output's mean hips height minus the source's (cm)
    pub hips_height_difference_cm: f64,
    /// per foot: output stance minus the source's
    pub stance_difference: [f64; 2],
    /// the output's contact state changes against the source's (the truth)
    pub contact_changes: PrCounts,
}

/// Source frame for each output frame, the source stretched or squeezed to the output's length.
fn warp(n_out: usize, n_src: usize) -> Vec<usize> {
    (0..n_out)
        .map(|f| {
            if n_out < 2 {
                0
            } else {
                ((f as f64 * (n_src - 1) as f64 / (n_out - 1) as f64).round() as usize)
                    .min(n_src - 1)
            }
        })
        .collect()
}

/// How an output's frames line up with a source's.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Alignment {
    /// frame by frame, over the frames both have (how transfer reads a trajectory clip)
    FrameByFrame,
    /// the source stretched or squeezed to the output's length (a contact timeline)
    TimeWarped,
}

pub fn follow(out: &Measured, source: &Measured, alignment: Alignment) -> Follow {
    let idx = match alignment {
        Alignment::TimeWarped => warp(out.poses.len(), source.poses.len()),
        Alignment::FrameByFrame => (0..out.poses.len().min(source.poses.len())).collect(),
    };
    let (ho, hs) = (out.hips(), source.hips());
    let (yo, ys) = (
        facing_yaw(&out.clip.skeleton, &out.poses),
        facing_yaw(&source.clip.skeleton, &source.poses),
    );
    let n = idx.len().max(1) as f64;
    let ho = &ho[..idx.len()];
    let xz = idx
        .iter()
        .enumerate()
        .map(|(f, &g)| ((ho[f].x - hs[g].x).powi(2) + (ho[f].z - hs[g].z).powi(2)).sqrt())
        .sum::<f64>()
        / n;
    let wrap = |x: f64| {
        (x + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
    };
    let facing = idx.iter().enumerate().map(|(f, &g)| wrap(yo[f] - ys[g]).abs()).sum::<f64>() / n;
    let height =
        ho.iter().map(|h| h.y).sum::<f64>() / n - idx.iter().map(|&g| hs[g].y).sum::<f64>() / n;
    let warped: Vec<[bool; 2]> = idx.iter().map(|&g| source.contacts[g]).collect();
    let own = &out.contacts[..idx.len()];
    let stance = |c: &[[bool; 2]], k: usize| {
        c.iter().filter(|x| x[k]).count() as f64 / c.len().max(1) as f64
    };
    Follow {
        hips_xz_error_cm: xz,
        facing_error_deg: facing.to_degrees(),
        hips_height_difference_cm: height,
        stance_difference: [0, 1].map(|k| stance(own, k) - stance(&warped, k)),
        contact_changes: contact_pr(own, &warped),
    }
}
