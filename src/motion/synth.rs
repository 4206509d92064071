//! A built-in synthetic gait set: hip signals and foot contacts generated from a phase model, so
//! that the contact net can be trained and evaluated with no files at all.
//!
//! Each window has a cadence f (steps per second), a speed s and a starting phase φ0. With gait
//! phase φ(t) = φ0 + 2π·f·t/30 (30 fps), the hip signal is
//!   forward velocity  s·(1 + 0.2·cos 2φ)   (the double-frequency bob of each step)
//!   lateral velocity  0.3·s·sin φ          (the sway towards the standing foot)
//!   turning velocity  a small constant turn rate plus noise
//! and the left foot is down while sin φ > −d, the right while sin(φ + π) > −d, where the duty
//! threshold d is 0.3 for walks (double support) and −0.3 for runs (flight phases).
use crate::rng::Rng;

pub const FPS: f32 = 30.0;

/// A batch in the network's layout: hip [B, 3, T] and contacts [B, 2, T], channel-major.
pub struct GaitBatch {
    pub batch: usize,
    pub frames: usize,
    pub hip: Vec<f32>,
    pub contacts: Vec<f32>,
}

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
            hip[base + frames + t] = speed * (1.0 + 0.2 * (2.0 * phase).cos()) + 0.02 * rng.normal();
            hip[base + 2 * frames + t] = turn + 0.01 * rng.normal();
            let cbase = b * 2 * frames;
            contacts[cbase + t] = (phase.sin() > -duty) as u8 as f32;
            contacts[cbase + frames + t] = ((phase + std::f32::consts::PI).sin() > -duty) as u8 as f32;
        }
    }
    GaitBatch { batch, frames, hip, contacts }
}
