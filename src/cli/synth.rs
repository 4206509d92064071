//! `gpu-style synth`: the built-in stylised locomotion generator.
use std::path::PathBuf;

use anyhow::{bail, Result};
use clap::Args;
use gpu_style::motion::synth::{generate, GaitParams, SynthStyle, ALL_STYLES};

#[derive(Args)]
pub struct SynthArgs {
    /// Style: neutral, proud, crouched, old, bouncy, limping; or "all" to write one clip of each
    /// into the folder given by -o.
    #[arg(long, default_value = "neutral")]
    style: String,
    #[arg(long, default_value_t = 150, value_parser = crate::cli::at_least_one)]
    frames: usize,
    /// Walking speed in cm/s (default: the style's).
    #[arg(long)]
    speed: Option<f64>,
    /// Gait cycles per second (default: the style's); stride = speed / cadence.
    #[arg(long)]
    cadence: Option<f64>,
    /// Turning rate in degrees per second.
    #[arg(long, default_value_t = 0.0)]
    turn: f64,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output BVH file, or folder with --style all.
    #[arg(short, long)]
    out: PathBuf,
    /// Also write the exact contacts as JSON next to each clip.
    #[arg(long)]
    contacts: bool,
}

pub fn run(args: SynthArgs) -> Result<()> {
    let styles: Vec<SynthStyle> = if args.style == "all" {
        ALL_STYLES.to_vec()
    } else {
        match SynthStyle::parse(&args.style) {
            Some(s) => vec![s],
            None => bail!(
                "unknown style '{}'; styles are {}",
                args.style,
                ALL_STYLES.map(|s| s.name()).join(", ")
            ),
        }
    };
    if args.frames == 0 || args.frames > 1_000_000 {
        bail!("--frames must be between 1 and 1000000");
    }
    if !(args.turn.is_finite() && args.turn.abs() <= 720.0) {
        bail!("--turn {}: give a turning rate between -720 and 720 degrees per second", args.turn);
    }
    for style in styles {
        let mut p = GaitParams::for_style(style);
        p.speed = args.speed.unwrap_or(p.speed);
        p.cadence = args.cadence.unwrap_or(p.cadence);
        p.turn_rate = args.turn.to_radians();
        if !(p.cadence > 0.0 && p.cadence < 5.0 && p.speed >= 0.0 && p.speed < 1000.0) {
            bail!("speed {} cm/s and cadence {} cycles/s are not a walk", p.speed, p.cadence);
        }
        let clip = generate(style, p, args.frames, args.seed)?;
        let path = if args.style == "all" {
            std::fs::create_dir_all(&args.out)?;
            args.out.join(format!("synth_{}.bvh", style.name()))
        } else {
            args.out.clone()
        };
        clip.bvh.write(&path)?;
        if args.contacts {
            let c: Vec<[u8; 2]> = clip.contacts.iter().map(|c| [c[0] as u8, c[1] as u8]).collect();
            gpu_style::fsio::write_atomic(
                &path.with_extension("contacts.json"),
                serde_json::to_string(&c)?.as_bytes(),
            )?;
        }
        println!("wrote {} ({} frames, {})", path.display(), args.frames, style.name());
    }
    Ok(())
}
