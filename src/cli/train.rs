//! `gpu-style train <model>`.
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use gpu_style::backend::cpu::CpuBackend;
use gpu_style::backend::Backend;
use gpu_style::eval::sets::{ContactSet, ManifoldSet};
use gpu_style::models::bundle::{TransferConfig, TransferModels};
use gpu_style::models::generator::GeneratorConfig;
use gpu_style::models::manifold::ManifoldConfig;
use gpu_style::optim::adamw::AdamWConfig;
use gpu_style::optim::LossScale;
use gpu_style::render::losses::LossLog;

use super::data::DataArgs;
use gpu_style::train::contact::{self, Progress, TrainOptions};
use gpu_style::train::manifold;
use gpu_style::train::transfer::{self, LossWeights, TrainingModels, TransferSet};
use indicatif::{ProgressBar, ProgressStyle};

#[derive(Subcommand)]
pub enum TrainModel {
    /// The contact function f_δ: hip velocity → foot contacts.
    Contact(ContactArgs),
    /// The CVAE motion manifold: (hip, z) → motion.
    Manifold(ManifoldArgs),
    /// The style-transfer generator, through the frozen manifold decoder and f_δ.
    Transfer(GeneratorTrainArgs),
    /// The style classifier behind FMD and SA.
    Classifier(ClassifierArgs),
}

#[derive(Args)]
pub struct ClassifierArgs {
    #[command(flatten)]
    data: DataArgs,
    #[arg(long, default_value_t = 64, value_parser = crate::cli::at_least_one)]
    frames: usize,
    #[arg(long, default_value_t = 600, value_parser = crate::cli::at_least_one_u64)]
    steps: u64,
    #[arg(long, default_value_t = 32, value_parser = crate::cli::at_least_one)]
    batch: usize,
    #[arg(long, default_value_t = 1e-3)]
    lr: f32,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[arg(long, default_value = "classifier.safetensors")]
    out: PathBuf,
}

#[derive(Args)]
pub struct GeneratorTrainArgs {
    #[command(flatten)]
    data: DataArgs,
    /// The trained manifold whose frozen decoder the generator drives (its window length is the
    /// generator's). Default: the shipped `models/manifold_bandai.safetensors` with --data, the
    /// shipped `models/manifold_synth.safetensors` for the built-in synthetic set.
    #[arg(long)]
    manifold: Option<PathBuf>,
    /// The trained f_δ of the contact loss (Eq. 3). Default: the shipped
    /// `models/contact_net_bandai_paper.safetensors` with --data,
    /// `models/contact_net_synth.safetensors` for the built-in synthetic set.
    #[arg(long)]
    contact_net: Option<PathBuf>,
    /// small (trainable on lavapipe) or paper (transformer d = 256, 3 layers).
    #[arg(long, value_enum, default_value_t)]
    preset: Preset,
    #[arg(long, default_value_t = 2000, value_parser = crate::cli::at_least_one_u64)]
    steps: u64,
    /// Pairs per step; each step runs 3 × batch windows (the three cases of Eq. 3).
    #[arg(long, default_value_t = 8, value_parser = crate::cli::at_least_one)]
    batch: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Learning rate (the paper's is 1e-4; weight decay is the paper's 1e-4).
    #[arg(long, default_value_t = 1e-4)]
    lr: f32,
    /// Add Table 4's style loss with this weight.
    #[arg(long)]
    style_loss: Option<f32>,
    /// Weight of the contact loss of Eq. 3.
    #[arg(long, default_value_t = 1.0)]
    contact_loss: f32,
    /// Weight of the foot-planting term (not in the paper; off by default): the decoded feet's
    /// mean slip over the floor (cm/frame, FK of the decoded rotations placed by the output
    /// hip), each foot joint weighted by f_δ's contact probability from the output's own hip or
    /// Fv's height weight, whichever is larger, both held fixed.
    #[arg(long, default_value_t = gpu_style::train::transfer::FOOT_PLANTING_WEIGHT)]
    foot_planting_loss: f32,
    /// With --foot-planting-loss: the weight of its gradient through Fv's height weight where
    /// that weight is the larger (a foot in the air that skims the floor is lifted as well as
    /// slowed; 0, the default, holds the weights fixed).
    #[arg(long, default_value_t = 0.0)]
    foot_lift_loss: f32,
    /// Weight of the latent-cycle term (not in the paper; off by default): L1 between the
    /// generator's z and the manifold encoder's reading of the motion z decodes to, so the
    /// generator learns latents whose decoded legs follow the hip (what `transfer
    /// --projection-weight` does at inference).
    #[arg(long, default_value_t = 0.0)]
    latent_cycle_loss: f32,
    /// Table 2's "constrain foot velocity" ablation: no manifold, the transformer outputs the
    /// motion directly, and the contact loss compares contact states from foot velocity
    /// instead of f_δ of the hip (Eq. 3).
    #[arg(long, alias = "constrain-foot-velocity")]
    direct: bool,
    #[arg(long, default_value = "transfer.safetensors")]
    out: PathBuf,
    #[arg(long)]
    resume: Option<PathBuf>,
    #[arg(long, default_value_t = 100)]
    save_every: u64,
}

/// A model size: the small one that trains on lavapipe, or the paper's.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum)]
pub enum Preset {
    #[default]
    Small,
    Paper,
}

#[derive(Args)]
pub struct ManifoldArgs {
    #[command(flatten)]
    data: DataArgs,
    /// small (trainable on lavapipe) or paper (9 layers, d = 256).
    #[arg(long, value_enum, default_value_t)]
    preset: Preset,
    #[arg(long, default_value_t = 60, value_parser = crate::cli::at_least_one)]
    frames: usize,
    #[arg(long, default_value_t = 20, value_parser = crate::cli::at_least_one)]
    epochs: usize,
    #[arg(long, default_value_t = 32, value_parser = crate::cli::at_least_one)]
    batch: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Learning rate (the paper's is 1e-4).
    #[arg(long, default_value_t = 1e-4)]
    lr: f32,
    #[arg(long, value_parser = crate::cli::at_least_one_u64)]
    max_steps: Option<u64>,
    /// The frame-level variant (supplement §2.1): per-frame z^i ∈ R⁸, 8 learned phase keys.
    #[arg(long)]
    frame_level: bool,
    /// Weight of the joint-position term through FK (0 turns it off, and the velocity term with it).
    #[arg(long, default_value_t = 1.0)]
    position_weight: f32,
    /// Weight of the joint-velocity term on the FK positions.
    #[arg(long, default_value_t = 1.0)]
    joint_velocity_weight: f32,
    /// Weight of the foot-contact term: the decoded feet's slip (cm²/frame²) where the
    /// target's feet are planted by Eq. 2 (0 turns it off; it needs the position term).
    #[arg(long, default_value_t = gpu_style::models::manifold::FOOT_CONTACT_WEIGHT)]
    foot_contact_weight: f32,
    /// How the foot-contact term penalises a slip: squared (cm²/frame²) or absolute (cm/frame),
    /// which pulls slips just above Eq. 2's 0.14 cm a frame as hard as large ones.
    #[arg(long, default_value = "squared")]
    foot_contact_penalty: gpu_style::models::manifold::SlipPenalty,
    #[arg(long, default_value = "manifold.safetensors")]
    out: PathBuf,
    #[arg(long)]
    resume: Option<PathBuf>,
}

#[derive(Args)]
pub struct ContactArgs {
    #[command(flatten)]
    data: DataArgs,
    #[arg(long, default_value_t = 30, value_parser = crate::cli::at_least_one)]
    epochs: usize,
    #[arg(long, default_value_t = 64, value_parser = crate::cli::at_least_one)]
    batch: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Learning rate (the paper's is 1e-4).
    #[arg(long, default_value_t = 1e-4)]
    lr: f32,
    /// Stop after this many steps in total.
    #[arg(long, value_parser = crate::cli::at_least_one_u64)]
    max_steps: Option<u64>,
    #[arg(long, default_value = "contact_net.safetensors")]
    out: PathBuf,
    /// Continue from a checkpoint (weights, AdamW moments, step, epoch, normalisation).
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Augmentations, comma-separated: scale (each window's hip XZ velocity times U[0.5, 1.5],
    /// the scale test's range), reverse (every clip also played backwards: backward walks),
    /// noise (Gaussian noise of 0.05 standard deviations on the input); none for the paper's
    /// training.
    #[arg(long, default_value = "scale,reverse,noise")]
    augment: String,
    /// The unit f_δ reads the hip velocity in: leg (leg lengths per second, invariant to body
    /// size and file units) or cm (cm per frame at 30 fps, the paper's).
    #[arg(long, default_value = "leg")]
    hip_units: String,
    /// The channels f_δ reads: travel (velocity in the direction of travel, turn rate and the
    /// facing against it; robust to the trunk's rocking) or hip (h itself, the paper's, which
    /// a generator's training needs).
    #[arg(long, default_value = "travel")]
    input: String,
}

/// The learning-rate check every trainer makes before it reads any data (counts such as
/// --batch and --epochs are checked by clap, [`crate::cli::at_least_one`]).
pub fn check_learning_rate(lr: f32) -> Result<()> {
    anyhow::ensure!(
        lr.is_finite() && lr > 0.0 && lr < 1.0,
        "--lr {lr}: the learning rate must be a finite number above 0 and below 1"
    );
    Ok(())
}

/// The loss scaling a run on `gpu` needs: dynamic with f16 matmuls (their backward rounds the
/// gradients to f16; the weights, moments and sums stay f32), off otherwise.
fn loss_scale_for(gpu: &gpu_style::backend::gpu::GpuBackend) -> LossScale {
    if gpu.kernels().f16_matmul {
        eprintln!(
            "f16 matmuls (GPU_STYLE_F16=matmul): f32 weights and moments, dynamic loss scaling \
             from {}",
            LossScale::INITIAL
        );
        LossScale::dynamic()
    } else {
        LossScale::off()
    }
}

pub fn run(target: &super::Target, model: TrainModel) -> Result<()> {
    match model {
        TrainModel::Manifold(args) => {
            check_learning_rate(args.lr)?;
            let set = args.data.manifold_set(args.seed)?;
            let f = set.joints * 12;
            let mut config = match args.preset {
                Preset::Small => ManifoldConfig::small(f, args.frames),
                Preset::Paper => ManifoldConfig::paper(f, args.frames),
            };
            if args.frame_level {
                config = config.frame_level();
            }
            anyhow::ensure!(
                args.position_weight >= 0.0
                    && args.joint_velocity_weight >= 0.0
                    && args.foot_contact_weight >= 0.0,
                "loss weights must not be negative"
            );
            config.position_weight = args.position_weight;
            config.joint_velocity_weight = args.joint_velocity_weight;
            config.foot_contact_weight = args.foot_contact_weight;
            config.foot_contact_penalty = args.foot_contact_penalty;
            let opts = manifold::TrainOptions {
                epochs: args.epochs,
                batch: args.batch,
                seed: args.seed,
                stride: args.frames / 2,
                // weight decay 1e-2 as in the paper
                optimiser: AdamWConfig::new(args.lr, 1e-2),
                out: args.out.clone(),
                resume: args.resume.clone(),
                max_steps: args.max_steps,
                log_every: 10,
                loss_scale: LossScale::off(),
            };
            eprintln!(
                "data: {} ({} train clips, {} test clips, {} joints)",
                set.source,
                set.train.len(),
                set.test.len(),
                set.joints
            );
            if target.cpu() {
                train_manifold(&CpuBackend::new(), &set, &config, &opts)
            } else {
                let gpu = target.gpu()?;
                let opts = manifold::TrainOptions { loss_scale: loss_scale_for(&gpu), ..opts };
                train_manifold(&gpu, &set, &config, &opts)
            }
        }
        TrainModel::Transfer(args) => {
            check_learning_rate(args.lr)?;
            let weights = args.loss_weights()?;
            let (clips, template, source, credit) = args.data.load(args.seed)?;
            let set = TransferSet::new(clips, template, source, credit)?;
            eprintln!(
                "data: {} ({} train clips, {} test clips, {} joints)",
                set.source,
                set.train.len(),
                set.test.len(),
                set.template.skeleton.len()
            );
            if target.cpu() {
                train_transfer(&CpuBackend::new(), &set, &args, weights, LossScale::off())
            } else {
                let gpu = target.gpu()?;
                let loss_scale = loss_scale_for(&gpu);
                train_transfer(&gpu, &set, &args, weights, loss_scale)
            }
        }
        TrainModel::Classifier(args) => {
            check_learning_rate(args.lr)?;
            let (clips, _, source, credit) = args.data.load(args.seed)?;
            let (train, test): (Vec<_>, Vec<_>) = clips
                .into_iter()
                .partition(|c| c.split == gpu_style::motion::dataset::Split::Train);
            let gpu = target.gpu_only("train classifier")?;
            eprintln!("device: {}", gpu_style::backend::TensorOps::device_name(&gpu));
            let opts = gpu_style::train::classifier::TrainOptions {
                frames: args.frames,
                steps: args.steps,
                batch: args.batch,
                lr: args.lr,
                seed: args.seed,
                out: args.out.clone(),
                loss_scale: loss_scale_for(&gpu),
            };
            let (tr, te) = gpu_style::train::classifier::train(
                &gpu,
                &train,
                &test,
                &source,
                &credit,
                &opts,
                |l| eprintln!("{l}"),
            )?;
            println!(
                "done: window accuracy train {tr:.3}, test {te:.3}; model in {}",
                args.out.display()
            );
            Ok(())
        }
        TrainModel::Contact(args) => {
            check_learning_rate(args.lr)?;
            let set = args.data.contact_set(args.seed)?;
            let mut opts = TrainOptions {
                epochs: args.epochs,
                batch: args.batch,
                seed: args.seed,
                out: args.out.clone(),
                resume: args.resume.clone(),
                max_steps: args.max_steps,
                ..Default::default()
            };
            for a in args.augment.split(',').map(str::trim).filter(|a| !a.is_empty()) {
                match a {
                    "scale" => opts.scale_augment = true,
                    "reverse" => opts.reverse_augment = true,
                    "noise" => opts.input_noise = 0.05,
                    "none" => {}
                    other => anyhow::bail!("--augment '{other}': scale, reverse, noise or none"),
                }
            }
            opts.config.input = match args.input.as_str() {
                "travel" => gpu_style::models::ContactInput::TravelFrame,
                "hip" => gpu_style::models::ContactInput::Hip,
                other => anyhow::bail!("--input '{other}': travel or hip"),
            };
            opts.config.in_channels = opts.config.input.channels();
            opts.config.hip_units = match args.hip_units.as_str() {
                "leg" => gpu_style::models::HipUnits::LegLengthsPerSecond,
                "cm" => gpu_style::models::HipUnits::CmPerFrame,
                other => anyhow::bail!("--hip-units '{other}': leg or cm"),
            };
            // a net read on the host averages its readings over the symmetries it was trained
            // with (every window is trained mirrored; backwards with `reverse`); the paper's
            // f_δ, which the generator reads once on the device, keeps one reading
            let host_read = !opts.config.reads_raw_hip();
            opts.config.mirror_average = host_read;
            opts.config.reverse_average = host_read && opts.reverse_augment;
            opts.optimiser.lr = args.lr;
            eprintln!(
                "data: {} ({} train clips, {} test clips)",
                set.source,
                set.train.len(),
                set.test.len()
            );
            if target.cpu() {
                train_contact(&CpuBackend::new(), &set, &opts)
            } else {
                let gpu = target.gpu()?;
                let opts = TrainOptions { loss_scale: loss_scale_for(&gpu), ..opts };
                train_contact(&gpu, &set, &opts)
            }
        }
    }
}

fn train_contact<B: Backend>(be: &B, set: &ContactSet, opts: &TrainOptions) -> Result<()> {
    eprintln!("device: {}", be.device_name());
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template("{bar:30} {pos}/{len} steps ({per_sec}, {eta} left) {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    // without a terminal the bar draws nothing, so log plain lines instead
    let plain = bar.is_hidden();
    let say = |line: String| if plain { eprintln!("{line}") } else { bar.println(line) };
    let mut last_plain = std::time::Instant::now();
    let mut log = RunLog::new(&opts.out, "f_δ training loss");
    let report = contact::train(be, set, opts, |p| match p {
        Progress::Start { steps_per_epoch, windows, first_step } => {
            bar.set_length((steps_per_epoch * opts.epochs) as u64);
            bar.set_position(first_step);
            say(format!("{windows} windows (with mirrored copies), {steps_per_epoch} steps per epoch"));
        }
        Progress::Step { step, epoch, loss, frames_per_s } => {
            log.push(step, &["contact cross-entropy"], vec![loss]);
            bar.set_position(step);
            bar.set_message(format!("epoch {} loss {loss:.4} {frames_per_s:.0} frames/s", epoch + 1));
            if plain && last_plain.elapsed().as_secs() >= 10 {
                last_plain = std::time::Instant::now();
                eprintln!("step {step} epoch {} loss {loss:.4} {frames_per_s:.0} frames/s", epoch + 1);
            }
        }
        Progress::Epoch { epoch, step, eval } => {
            let [p, r, sp, sr] = eval.table_row();
            say(format!("epoch {epoch} (step {step}): test contact P {p:.3} R {r:.3}, scaled P {sp:.3} R {sr:.3}; saved {}{}", opts.out.display(), log.save()));
        }
        Progress::Calibrated { threshold, train, eval } => {
            let [p, r, sp, sr] = eval.table_row();
            say(format!(
                "decision threshold {threshold} (best F1 on the training clips: P {:.3} R {:.3}); test contact P {p:.3} R {r:.3}, scaled P {sp:.3} R {sr:.3}",
                train.precision(),
                train.recall()
            ));
        }
    })
    .with_context(|| format!("training stopped; the last checkpoint is {}", opts.out.display()))?;
    bar.finish_and_clear();
    let [p, r, sp, sr] = report.eval.table_row();
    let last_loss = if report.last_loss.is_finite() {
        format!("{:.4}", report.last_loss)
    } else {
        "not read".into()
    };
    println!("done: {} steps, last loss {last_loss}; test P {p:.3} R {r:.3}, scaled P {sp:.3} R {sr:.3}; model in {}{}", report.steps, opts.out.display(), log.save());
    Ok(())
}

fn train_manifold<B: Backend>(
    be: &B,
    set: &ManifoldSet,
    config: &ManifoldConfig,
    opts: &manifold::TrainOptions,
) -> Result<()> {
    eprintln!("device: {}", be.device_name());
    let started = std::time::Instant::now();
    let mut log = RunLog::new(&opts.out, "Manifold (CVAE) training losses");
    // the first step seen, so that a resumed run reports its own speed
    let mut first_step: Option<u64> = None;
    let bar = super::progress::Progress::new(0, "steps");
    let (model, steps, norms) = manifold::train(be, set, config, opts, |p| match p {
        manifold::Progress::Start { steps_per_epoch, windows } => {
            let total = (steps_per_epoch * opts.epochs) as u64;
            bar.set_total(opts.max_steps.map_or(total, |m| m.min(total)));
            bar.say(format!("{windows} windows, {steps_per_epoch} steps per epoch"))
        }
        manifold::Progress::Step { step, reconstruction, kl, position, joint_velocity, foot_contact } => {
            log.push(step, &["reconstruction", "KL", "joint position", "joint velocity", "foot contact"], vec![reconstruction, kl, position.unwrap_or(f32::NAN), joint_velocity.unwrap_or(f32::NAN), foot_contact.unwrap_or(f32::NAN)]);
            let mut position = match (position, joint_velocity) {
                (Some(p), Some(v)) => format!(", joint position {p:.4}, joint velocity {v:.4}"),
                _ => String::new(),
            };
            if let Some(c) = foot_contact {
                position += &format!(", foot contact {c:.4} {}", config.foot_contact_penalty.unit());
            }
            let since = step - *first_step.get_or_insert(step.saturating_sub(opts.log_every));
            bar.set_position(step);
            bar.say(format!("step {step}: reconstruction {reconstruction:.4}, KL {kl:.4}{position}, {:.2} s/step", started.elapsed().as_secs_f64() / since.max(1) as f64))
        }
        manifold::Progress::Epoch { epoch, step } => {
            bar.say(format!("epoch {epoch} (step {step}); saved {}{}", opts.out.display(), log.save()))
        }
    })
    .with_context(|| format!("training stopped; the last checkpoint is {}", opts.out.display()))?;
    bar.finish();
    let e = gpu_style::eval::manifold_eval::evaluate(be, &model, &norms, set)?;
    println!("done: {steps} steps; test windows {}: error rotation {:.2} cm, position {:.2} cm, velocity {:.2} cm; model in {}{}", e.windows, e.rotation.position_error_cm, e.position.position_error_cm, e.velocity.position_error_cm, opts.out.display(), log.save());
    Ok(())
}

impl GeneratorTrainArgs {
    /// The loss weights, checked (before any data is read).
    fn loss_weights(&self) -> Result<LossWeights> {
        let weights = [
            self.foot_planting_loss,
            self.foot_lift_loss,
            self.contact_loss,
            self.latent_cycle_loss,
            self.style_loss.unwrap_or(0.0),
        ];
        anyhow::ensure!(
            weights.iter().all(|w| w.is_finite() && *w >= 0.0),
            "loss weights must be finite and not negative"
        );
        anyhow::ensure!(
            self.foot_lift_loss == 0.0 || self.foot_planting_loss > 0.0,
            "--foot-lift-loss weighs a gradient of the foot-planting term: give --foot-planting-loss too"
        );
        Ok(LossWeights {
            style: self.style_loss,
            contact: self.contact_loss,
            foot_planting: self.foot_planting_loss,
            foot_lift: self.foot_lift_loss,
            latent_cycle: self.latent_cycle_loss,
            ..Default::default()
        })
    }
}

fn train_transfer<B: Backend>(
    be: &B,
    set: &TransferSet,
    args: &GeneratorTrainArgs,
    weights: LossWeights,
    loss_scale: LossScale,
) -> Result<()> {
    eprintln!("device: {}", be.device_name());
    // the frozen networks: as given, or the shipped pair for the data (synthetic or not), found
    // from any working folder; the checkpoint records the names as given
    let synthetic = args.data.data.is_none();
    let (manifold_name, contact_net_name) = (
        args.manifold.clone().unwrap_or_else(|| {
            PathBuf::from(if synthetic {
                "models/manifold_synth.safetensors"
            } else {
                "models/manifold_bandai.safetensors"
            })
        }),
        args.contact_net.clone().unwrap_or_else(|| {
            PathBuf::from(if synthetic {
                "models/contact_net_synth.safetensors"
            } else {
                "models/contact_net_bandai_paper.safetensors"
            })
        }),
    );
    let (manifold, contact_net) =
        (gpu_style::shipped::locate(&manifold_name), gpu_style::shipped::locate(&contact_net_name));
    let mmeta = gpu_style::nn::checkpoint::read_meta(&manifold)
        .with_context(|| format!("reading the manifold {}", manifold.display()))?;
    let mc: ManifoldConfig = serde_json::from_value(mmeta.config)
        .with_context(|| format!("{}: bad manifold config", manifold.display()))?;
    let joints = set.template.skeleton.len();
    anyhow::ensure!(mc.features == joints * 12, "{}: the manifold has {} features, the data's skeleton {joints} joints (12 each): train a manifold on this data first", manifold.display(), mc.features);
    let [zt, zd] = mc.latent_shape();
    let mut config = match args.preset {
        Preset::Small => GeneratorConfig::small(joints, mc.frames, zt, zd),
        Preset::Paper => GeneratorConfig::paper(joints, mc.frames, zt, zd),
    };
    config.direct_output = args.direct;
    config.frame_level = mc.frame_level;
    let models =
        TransferModels::build(be, &set.template, &config, &manifold, &contact_net, args.seed)?;
    let models = TrainingModels::new(be, models)?;
    let tc = TransferConfig {
        generator: config,
        joint_names: set.template.skeleton.names.clone(),
        manifold: manifold_name.display().to_string(),
        contact_net: contact_net_name.display().to_string(),
        reference_pose: Some(gpu_style::models::bundle::reference_pose_text(
            &gpu_style::motion::retarget::neutral_pose(&set.train, &set.template)
                .unwrap_or_else(|| set.template.clone()),
            0,
        )?),
        frozen_fingerprints: None,
        training: transfer::training_record(&weights),
    };
    let opts = transfer::TrainOptions {
        steps: args.steps,
        batch: args.batch,
        seed: args.seed,
        stride: mc.frames / 4,
        optimiser: AdamWConfig::new(args.lr, 1e-4),
        weights,
        out: args.out.clone(),
        resume: args.resume.clone(),
        log_every: 10,
        save_every: args.save_every,
        loss_scale,
    };
    let mut log = RunLog::new(&opts.out, "Generator training losses");
    let bar = super::progress::Progress::new(opts.steps as u64, "steps");
    let steps = transfer::train(be, set, &models, &tc, &opts, |p| match p {
        transfer::Progress::Start { windows, params } => {
            bar.say(format!("{windows} windows, generator of {params} parameters"))
        }
        transfer::Progress::Step { step, losses, seconds_per_step } => {
            let shown: Vec<String> = losses.iter().map(|(n, v)| format!("{n} {v:.4}")).collect();
            bar.set_position(step);
            bar.say(format!("step {step}: {}, {seconds_per_step:.2} s/step", shown.join(", ")));
            let names: Vec<&str> = losses.iter().map(|(n, _)| *n).collect();
            log.push(step, &names, losses.iter().map(|(_, v)| *v).collect());
        }
        transfer::Progress::Saved { step } => {
            bar.say(format!("step {step}: saved {}{}", opts.out.display(), log.save()))
        }
    })
    .with_context(|| format!("training stopped; the last checkpoint is {}", opts.out.display()))?;
    bar.finish();
    if log.is_empty() {
        println!("done: {steps} steps (the checkpoint had reached --steps already; nothing trained); generator in {}", opts.out.display());
    } else {
        println!("done: {steps} steps; generator in {}{}", opts.out.display(), log.save());
    }
    Ok(())
}

/// A run's loss log beside its checkpoint (`render::losses`), opened at the first logged step,
/// so that a resumed run keeps the rows logged before it.
struct RunLog {
    path: PathBuf,
    title: &'static str,
    log: Option<LossLog>,
}

impl RunLog {
    fn new(checkpoint: &std::path::Path, title: &'static str) -> RunLog {
        RunLog { path: gpu_style::render::losses::log_beside(checkpoint), title, log: None }
    }

    fn push(&mut self, step: u64, names: &[&str], values: Vec<f32>) {
        self.log.get_or_insert_with(|| LossLog::resume(&self.path, names, step)).push(step, values);
    }

    fn is_empty(&self) -> bool {
        self.log.as_ref().is_none_or(|l| l.rows.is_empty())
    }

    /// Writes the log and its plot; says where, for the progress line ("" when nothing was logged
    /// yet, or the log could not be written: training goes on either way).
    fn save(&self) -> String {
        let Some(log) = self.log.as_ref().filter(|l| !l.rows.is_empty()) else {
            return String::new();
        };
        match log.save(&self.path, self.title) {
            Ok(()) => format!(
                "; losses in {} (plot: {})",
                self.path.display(),
                self.path.with_extension("png").display()
            ),
            Err(e) => format!("; the loss log was not written ({e})"),
        }
    }
}

#[derive(clap::Args)]
pub struct AverageArgs {
    /// Checkpoints of one model (same config, same frozen networks).
    #[arg(required = true, num_args = 2..)]
    checkpoints: Vec<PathBuf>,
    #[arg(short, long)]
    out: PathBuf,
}

pub fn average(args: AverageArgs) -> Result<()> {
    let meta = gpu_style::train::checkpoint::average(&args.checkpoints, &args.out)?;
    println!(
        "{}: the average of {} checkpoints (metadata of step {})",
        args.out.display(),
        args.checkpoints.len(),
        meta.step
    );
    Ok(())
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportDtype {
    F16,
    F32,
}

#[derive(clap::Args)]
pub struct ExportArgs {
    /// A checkpoint of any model.
    input: PathBuf,
    #[arg(short, long)]
    out: PathBuf,
    /// How the weights are stored: f16 (half the bytes) or f32. Every loader reads both.
    #[arg(long, value_enum, default_value = "f16")]
    dtype: ExportDtype,
}

/// `gpu-style export`: an inference copy of a checkpoint (no optimiser moments), in f16 or f32.
pub fn export(args: ExportArgs) -> Result<()> {
    gpu_style::fsio::check_not_input(&args.out, &[&args.input])?;
    let dtype = match args.dtype {
        ExportDtype::F16 => gpu_style::nn::weights::StoredDtype::F16,
        ExportDtype::F32 => gpu_style::nn::weights::StoredDtype::F32,
    };
    let before = std::fs::metadata(&args.input)
        .with_context(|| format!("reading {}", args.input.display()))?
        .len();
    let after = gpu_style::nn::weights::export(&args.input, &args.out, dtype)?;
    println!(
        "{}: {:?} weights, no optimiser state: {} bytes ({:.0}% of {}'s {} bytes); load it anywhere a checkpoint goes, except --resume",
        args.out.display(),
        args.dtype,
        after,
        100.0 * after as f64 / before.max(1) as f64,
        args.input.display(),
        before
    );
    Ok(())
}
