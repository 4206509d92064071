//! Built-in synthetic data, so that everything runs with no files at all.
//!
//! 1. [`generate`]: stylised locomotion on the project's own 19-joint skeleton ([`SKELETON_BVH`],
//!    cm, Y up, facing +Z), with foot contacts known exactly. A gait phase drives planted foot
//!    targets (a stance foot does not move; a swing foot travels to the next plant on a lifted
//!    arc), the hips follow a trajectory with speed, turning and vertical bob, the legs reach
//!    their targets by two-bone IK with knees towards the heading, and the spine, head and arms
//!    add lean and swing. Six styles differ in speed, cadence, duty factor, foot lift, crouch,
//!    bob, lean, arm swing and (limping) left-right asymmetry.
//! 2. [`gait_batch`]: hip signals and contacts from a phase model alone, the quick built-in set
//!    of the contact-net demo.
use glam::{DMat3, DQuat, DVec3};

use super::bvh::Bvh;
use crate::error::Result;
use crate::rng::Rng;

pub const FPS: f32 = 30.0;

/// The project's own skeleton: CMU/Mixamo-style names, T-pose rest, bones along world axes.
pub const SKELETON_BVH: &str = "HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT LeftUpLeg
\t{
\t\tOFFSET 9 -3 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tJOINT LeftLeg
\t\t{
\t\t\tOFFSET 0 -44 0
\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\tJOINT LeftFoot
\t\t\t{
\t\t\t\tOFFSET 0 -42 0
\t\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\t\tJOINT LeftToeBase
\t\t\t\t{
\t\t\t\t\tOFFSET 0 -6 13
\t\t\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\t\t\tEnd Site
\t\t\t\t\t{
\t\t\t\t\t\tOFFSET 0 0 5
\t\t\t\t\t}
\t\t\t\t}
\t\t\t}
\t\t}
\t}
\tJOINT RightUpLeg
\t{
\t\tOFFSET -9 -3 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tJOINT RightLeg
\t\t{
\t\t\tOFFSET 0 -44 0
\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\tJOINT RightFoot
\t\t\t{
\t\t\t\tOFFSET 0 -42 0
\t\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\t\tJOINT RightToeBase
\t\t\t\t{
\t\t\t\t\tOFFSET 0 -6 13
\t\t\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\t\t\tEnd Site
\t\t\t\t\t{
\t\t\t\t\t\tOFFSET 0 0 5
\t\t\t\t\t}
\t\t\t\t}
\t\t\t}
\t\t}
\t}
\tJOINT Spine
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\tJOINT Chest
\t\t{
\t\t\tOFFSET 0 15 0
\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\tJOINT Neck
\t\t\t{
\t\t\t\tOFFSET 0 20 0
\t\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\t\tJOINT Head
\t\t\t\t{
\t\t\t\t\tOFFSET 0 10 0
\t\t\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\t\t\tEnd Site
\t\t\t\t\t{
\t\t\t\t\t\tOFFSET 0 15 0
\t\t\t\t\t}
\t\t\t\t}
\t\t\t}
\t\t\tJOINT LeftArm
\t\t\t{
\t\t\t\tOFFSET 17 17 0
\t\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\t\tJOINT LeftForeArm
\t\t\t\t{
\t\t\t\t\tOFFSET 28 0 0
\t\t\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\t\t\tJOINT LeftHand
\t\t\t\t\t{
\t\t\t\t\t\tOFFSET 25 0 0
\t\t\t\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\t\t\t\tEnd Site
\t\t\t\t\t\t{
\t\t\t\t\t\t\tOFFSET 8 0 0
\t\t\t\t\t\t}
\t\t\t\t\t}
\t\t\t\t}
\t\t\t}
\t\t\tJOINT RightArm
\t\t\t{
\t\t\t\tOFFSET -17 17 0
\t\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\t\tJOINT RightForeArm
\t\t\t\t{
\t\t\t\t\tOFFSET -28 0 0
\t\t\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\t\t\tJOINT RightHand
\t\t\t\t\t{
\t\t\t\t\t\tOFFSET -25 0 0
\t\t\t\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation
\t\t\t\t\t\tEnd Site
\t\t\t\t\t\t{
\t\t\t\t\t\t\tOFFSET -8 0 0
\t\t\t\t\t\t}
\t\t\t\t\t}
\t\t\t\t}
\t\t\t}
\t\t}
\t}
}
MOTION
Frames: 0
Frame Time: 0.0333333333333333
";

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SynthStyle {
    Neutral,
    Proud,
    Crouched,
    Old,
    Bouncy,
    Limping,
}

pub const ALL_STYLES: [SynthStyle; 6] = [
    SynthStyle::Neutral,
    SynthStyle::Proud,
    SynthStyle::Crouched,
    SynthStyle::Old,
    SynthStyle::Bouncy,
    SynthStyle::Limping,
];

impl SynthStyle {
    pub fn name(self) -> String {
        serde_json::to_value(self)
            .ok()
            .and_then(|v| v.as_str().map(String::from))
            .unwrap_or_default()
    }
    pub fn parse(s: &str) -> Option<SynthStyle> {
        ALL_STYLES.into_iter().find(|st| st.name() == s.to_lowercase())
    }
}

/// What shapes a gait. Speeds in cm/s, lengths in cm, angles in radians.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct GaitParams {
    pub speed: f64,
    /// gait cycles (two steps) per second
    pub cadence: f64,
    /// fraction of a cycle each foot is down (left, right)
    pub duty: [f64; 2],
    pub foot_lift: f64,
    pub crouch: f64,
    pub bob: f64,
    pub lean: f64,
    pub arm_swing: f64,
    /// heading change, rad/s
    pub turn_rate: f64,
    /// extra downward drop of the hips while the right foot is down (a favoured leg)
    pub limp_drop: f64,
}

impl GaitParams {
    pub fn for_style(style: SynthStyle) -> Self {
        let base = GaitParams {
            speed: 130.0,
            cadence: 0.9,
            duty: [0.6, 0.6],
            foot_lift: 8.0,
            crouch: 0.0,
            bob: 2.0,
            lean: 0.05,
            arm_swing: 0.35,
            turn_rate: 0.0,
            limp_drop: 0.0,
        };
        match style {
            SynthStyle::Neutral => base,
            SynthStyle::Proud => GaitParams {
                speed: 125.0,
                cadence: 0.85,
                foot_lift: 10.0,
                crouch: -1.5,
                lean: -0.18,
                arm_swing: 0.5,
                ..base
            },
            SynthStyle::Crouched => GaitParams {
                speed: 90.0,
                duty: [0.65, 0.65],
                foot_lift: 7.0,
                crouch: 18.0,
                bob: 1.5,
                lean: 0.45,
                arm_swing: 0.2,
                ..base
            },
            SynthStyle::Old => GaitParams {
                speed: 55.0,
                cadence: 0.8,
                duty: [0.72, 0.72],
                foot_lift: 2.5,
                crouch: 6.0,
                bob: 0.8,
                lean: 0.3,
                arm_swing: 0.1,
                ..base
            },
            SynthStyle::Bouncy => GaitParams {
                speed: 120.0,
                cadence: 1.1,
                duty: [0.52, 0.52],
                foot_lift: 14.0,
                bob: 6.0,
                lean: 0.0,
                arm_swing: 0.6,
                ..base
            },
            SynthStyle::Limping => GaitParams {
                speed: 70.0,
                cadence: 0.75,
                duty: [0.72, 0.52],
                foot_lift: 6.0,
                crouch: 3.0,
                bob: 1.0,
                lean: 0.12,
                arm_swing: 0.25,
                limp_drop: 4.0,
                ..base
            },
        }
    }
}

/// A generated clip with its exact contacts (left, right) per frame.
pub struct SynthClip {
    pub bvh: Bvh,
    pub contacts: Vec<[bool; 2]>,
    pub style: SynthStyle,
    pub params: GaitParams,
}

const LATERAL: [f64; 2] = [9.0, -9.0];
/// Phase offsets of the left and right foot within a cycle.
const PHASE: [f64; 2] = [0.0, 0.5];
const ANKLE_HEIGHT: f64 = 6.0;
const THIGH: f64 = 44.0;
const SHIN: f64 = 42.0;
const STAND_HIPS: f64 = 3.0 + THIGH + SHIN + ANKLE_HEIGHT;

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// A rotation whose −Y column is `down` and whose Z column is as close to `fwd` as possible:
/// a bone that rests pointing down (legs), with its knee towards `fwd`.
fn bone_frame_down(down: DVec3, fwd: DVec3) -> DQuat {
    let y = -down.normalize();
    let z = (fwd - y * fwd.dot(y)).normalize_or(DVec3::Z);
    DQuat::from_mat3(&DMat3::from_cols(y.cross(z), y, z)).normalize()
}

struct Trajectory {
    p: GaitParams,
    phase0: f64,
}

impl Trajectory {
    fn heading(&self, t: f64) -> f64 {
        self.p.turn_rate * t
    }
    /// Root position on the floor at time t (integrated in closed form for a constant turn).
    fn root(&self, t: f64) -> DVec3 {
        let w = self.p.turn_rate;
        if w.abs() < 1e-9 {
            return DVec3::new(0.0, 0.0, self.p.speed * t);
        }
        let r = self.p.speed / w;
        DVec3::new(r * (1.0 - (w * t).cos()), 0.0, r * (w * t).sin())
    }
    fn cycle(&self, t: f64, foot: usize) -> f64 {
        t * self.p.cadence + self.phase0 + 1.0 - PHASE[foot]
    }
    /// Where foot `foot` is planted during stance number n.
    fn plant(&self, n: f64, foot: usize) -> (DVec3, f64) {
        let t_mid =
            (n - self.phase0 - 1.0 + PHASE[foot] + self.p.duty[foot] / 2.0) / self.p.cadence;
        let yaw = self.heading(t_mid);
        (self.root(t_mid) + DQuat::from_rotation_y(yaw) * DVec3::new(LATERAL[foot], 0.0, 0.0), yaw)
    }
    /// Ankle target, foot yaw, swing progress (0 in stance) and contact at time t.
    fn foot(&self, t: f64, foot: usize) -> (DVec3, f64, f64, bool) {
        let u = self.cycle(t, foot);
        let n = u.floor();
        let frac = u - n;
        let duty = self.p.duty[foot];
        if frac < duty {
            let (pos, yaw) = self.plant(n, foot);
            return (pos + DVec3::Y * ANKLE_HEIGHT, yaw, 0.0, true);
        }
        let s = (frac - duty) / (1.0 - duty);
        let (a, ya) = self.plant(n, foot);
        let (b, yb) = self.plant(n + 1.0, foot);
        let k = smoothstep(s);
        let pos = a.lerp(b, k)
            + DVec3::Y * (ANKLE_HEIGHT + self.p.foot_lift * (std::f64::consts::PI * s).sin());
        (pos, ya + (yb - ya) * k, s, false)
    }
}

/// Generates `frames` frames at 30 fps of `style` with `params`, starting at a random phase.
pub fn generate(
    style: SynthStyle,
    params: GaitParams,
    frames: usize,
    seed: u64,
) -> Result<SynthClip> {
    let template = Bvh::parse("<built-in skeleton>", SKELETON_BVH)?;
    let joints = &template.joints;
    let idx = |name: &str| {
        joints.iter().position(|j| j.name == name).expect("joint of the built-in skeleton")
    };
    let legs = [
        ["LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase"],
        ["RightUpLeg", "RightLeg", "RightFoot", "RightToeBase"],
    ]
    .map(|l| l.map(idx));
    let arms = [["LeftArm", "LeftForeArm", "LeftHand"], ["RightArm", "RightForeArm", "RightHand"]]
        .map(|a| a.map(idx));
    let (hips, spine, chest, neck, head) =
        (idx("Hips"), idx("Spine"), idx("Chest"), idx("Neck"), idx("Head"));
    let mut rng = Rng::new(seed);
    let traj = Trajectory { p: params, phase0: rng.uniform() as f64 };
    // Long strides lower the pelvis, as in people: the hips sit low enough that a planted ankle
    // stays within reach at both ends of its stance.
    let half_stance = params.speed / params.cadence * params.duty[0].max(params.duty[1]) / 2.0;
    let reach = (THIGH + SHIN) * 0.999;
    let vertical = (reach * reach - half_stance * half_stance - 4.0).max(0.0).sqrt() - 1.0;
    let hips_height = (STAND_HIPS - 4.0 - params.crouch).min(vertical + 3.0 + ANKLE_HEIGHT);
    let toe_pitch = (params.foot_lift / 20.0).min(0.5);
    let mut values = Vec::with_capacity(frames);
    let mut contacts = Vec::with_capacity(frames);
    for f in 0..frames {
        let t = f as f64 / FPS as f64;
        let yaw = traj.heading(t);
        let heading = DQuat::from_rotation_y(yaw);
        let fwd = heading * DVec3::Z;
        let u = traj.cycle(t, 0);
        let feet = [traj.foot(t, 0), traj.foot(t, 1)];
        // hips: lowest at double support (twice a cycle), plus a favoured-leg drop when limping
        let bob = -params.bob * 0.5 * (1.0 + (4.0 * std::f64::consts::PI * u).cos());
        let limp = if feet[1].3 && !feet[0].3 { -params.limp_drop } else { 0.0 };
        let sway = 1.5 * (2.0 * std::f64::consts::PI * u).sin();
        let root = traj.root(t);
        let hips_pos =
            root + heading * DVec3::new(sway, 0.0, 0.0) + DVec3::Y * (hips_height + bob + limp);
        let pelvis_twist = 0.08 * (2.0 * std::f64::consts::PI * u).sin();
        let g_hips = heading * DQuat::from_rotation_y(pelvis_twist);
        let mut g = vec![DQuat::IDENTITY; joints.len()];
        let mut local = vec![DQuat::IDENTITY; joints.len()];
        g[hips] = g_hips;
        local[hips] = g_hips;
        for (k, leg) in legs.iter().enumerate() {
            let hip_pos = hips_pos + g_hips * joints[leg[0]].offset;
            let (ankle, foot_yaw, swing, _) = feet[k];
            let to = ankle - hip_pos;
            let d = to.length().clamp(1.0, (THIGH + SHIN) * 0.9995);
            let dir = to.normalize();
            let cos_a =
                ((THIGH * THIGH + d * d - SHIN * SHIN) / (2.0 * THIGH * d)).clamp(-1.0, 1.0);
            let perp = (fwd - dir * fwd.dot(dir)).normalize_or(fwd);
            let knee = hip_pos + (dir * cos_a + perp * (1.0 - cos_a * cos_a).sqrt()) * THIGH;
            let ankle_pos = hip_pos + dir * d;
            g[leg[0]] = bone_frame_down(knee - hip_pos, fwd);
            g[leg[1]] = bone_frame_down(ankle_pos - knee, fwd);
            // the foot lies flat while planted and points its toes down through the swing
            g[leg[2]] = DQuat::from_rotation_y(foot_yaw)
                * DQuat::from_rotation_x(toe_pitch * (std::f64::consts::PI * swing).sin());
            g[leg[3]] = g[leg[2]];
            local[leg[0]] = g_hips.inverse() * g[leg[0]];
            local[leg[1]] = g[leg[0]].inverse() * g[leg[1]];
            local[leg[2]] = g[leg[1]].inverse() * g[leg[2]];
        }
        let twist = DQuat::from_rotation_y(-1.5 * pelvis_twist);
        local[spine] = DQuat::from_rotation_x(params.lean * 0.5);
        local[chest] = DQuat::from_rotation_x(params.lean * 0.5) * twist;
        local[neck] = DQuat::from_rotation_x(-params.lean * 0.6);
        local[head] = DQuat::from_rotation_x(-params.lean * 0.3);
        for (k, arm) in arms.iter().enumerate() {
            let side = if k == 0 { 1.0 } else { -1.0 };
            // arms hang (T-pose bone along ±X turned down) and swing against the same-side leg
            let swing = params.arm_swing * (2.0 * std::f64::consts::PI * (u - PHASE[k])).cos();
            local[arm[0]] = DQuat::from_rotation_x(-swing) * DQuat::from_rotation_z(-side * 1.35);
            local[arm[1]] = DQuat::from_rotation_y(side * (0.25 + 0.2 * swing.max(0.0)));
        }
        let mut trans: Vec<DVec3> = joints.iter().map(|j| j.offset).collect();
        trans[hips] = hips_pos;
        values.push(Bvh::encode_frame(joints, &local, &trans));
        contacts.push([feet[0].3, feet[1].3]);
    }
    Ok(SynthClip {
        bvh: Bvh { joints: template.joints.clone(), frame_time: 1.0 / FPS as f64, values },
        contacts,
        style,
        params,
    })
}

/// A batch in the network's layout: hip [B, 3, T] and contacts [B, 2, T], channel-major.
pub struct GaitBatch {
    pub batch: usize,
    pub frames: usize,
    pub hip: Vec<f32>,
    pub contacts: Vec<f32>,
}

/// The phase-model batch of the contact-net demo. With gait phase φ(t) = φ0 + 2π·f·t/30, the
/// hip signal is forward velocity s·(1 + 0.2·cos 2φ), lateral velocity 0.3·s·sin φ and a small
/// turn rate; the left foot is down while sin φ > −d and the right while sin(φ + π) > −d, with
/// d = 0.3 for walks and −0.3 for runs.
pub fn gait_batch(rng: &mut Rng, batch: usize, frames: usize) -> GaitBatch {
    let mut hip = vec![0.0; batch * 3 * frames];
    let mut contacts = vec![0.0; batch * 2 * frames];
    for b in 0..batch {
        let running = rng.uniform() < 0.3;
        let cadence = if running { rng.range(1.3, 1.7) } else { rng.range(0.7, 1.1) };
        let speed = if running { rng.range(1.5, 2.5) } else { rng.range(0.5, 1.2) };
        let duty = if running { -0.3 } else { 0.3 };
        let phase0 = rng.range(0.0, std::f32::consts::TAU);
        let turn = rng.range(-0.05, 0.05);
        for t in 0..frames {
            let phase = phase0 + std::f32::consts::TAU * cadence * t as f32 / FPS;
            let base = b * 3 * frames;
            hip[base + t] = 0.3 * speed * phase.sin() + 0.02 * rng.normal();
            hip[base + frames + t] =
                speed * (1.0 + 0.2 * (2.0 * phase).cos()) + 0.02 * rng.normal();
            hip[base + 2 * frames + t] = turn + 0.01 * rng.normal();
            let cbase = b * 2 * frames;
            contacts[cbase + t] = (phase.sin() > -duty) as u8 as f32;
            contacts[cbase + frames + t] =
                ((phase + std::f32::consts::PI).sin() > -duty) as u8 as f32;
        }
    }
    GaitBatch { batch, frames, hip, contacts }
}

/// Two frames of a neutral walk of the built-in skeleton, prepared (cm, 30 fps, floor at 0): the skeleton
/// every synthetic-data model is built on.
pub fn template_clip() -> crate::error::Result<crate::motion::clip::Clip> {
    let style = SynthStyle::Neutral;
    let c = generate(style, GaitParams::for_style(style), 2, 0)?;
    Ok(crate::motion::features::prepare(crate::motion::clip::Clip::from_bvh(
        &c.bvh, None, "synth",
    )?)
    .0)
}
