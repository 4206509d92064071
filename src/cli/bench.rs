//! `gpu-style bench`: kernel throughput, training and inference, start-up, and PyTorch beside
//! them, as a table or JSON. Every ratio compares figures measured in this run.
use std::collections::HashMap;
use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Args;
use gpu_style::backend::cpu::CpuBackend;
use gpu_style::backend::gpu::{GpuBackend, GpuOptions, KernelChoice, KernelTime, MatmulChoice};
use gpu_style::backend::prelude::*;
use gpu_style::bench::{self, KernelFigure};
use gpu_style::models::{ContactNet, ContactNetConfig};
use gpu_style::nn::weights::{self, HostTensor};
use gpu_style::rng::Rng;
use serde::Serialize;

#[derive(Args)]
pub struct BenchArgs {
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Fewer and smaller cases (no 1024³ matmul), shorter timing budgets.
    #[arg(long)]
    quick: bool,
    /// Also print per-kernel GPU time from timestamp queries, summed by kernel.
    #[arg(long)]
    profile: bool,
    /// Python with torch and safetensors for the side-by-side baseline (default: bench/.venv/bin/python).
    #[arg(long)]
    torch_python: Option<PathBuf>,
    /// Skip the PyTorch baseline.
    #[arg(long)]
    no_torch: bool,
    /// Only the model figures (training steps, inference), not kernels, start-up or data.
    #[arg(long)]
    models_only: bool,
    /// Only the library figure: a folder of ten-second clips in one process against one process
    /// per clip (50 clips; 8 with --quick).
    #[arg(long, conflicts_with = "models_only")]
    library_only: bool,
    /// Only the paper manifold preset (d = 256, 9 layers) trained for this many steps of 16
    /// windows (2 with --quick): ms per step and the peak device memory of the buffer pool, with PyTorch's on
    /// --torch-device beside it when the baseline is there (what scripts/gpu-check.sh reports).
    #[arg(long, value_name = "STEPS", conflicts_with_all = ["models_only", "library_only"])]
    paper_manifold: Option<usize>,
    /// Where PyTorch runs the paper manifold: cpu, or cuda (with its peak memory).
    #[arg(long, default_value = "cpu")]
    torch_device: String,
    /// Rounds of the three target figures against PyTorch (f_δ step, manifold step, 1024³
    /// matmul), ours and PyTorch's in turn; the report gives each round and the medians.
    /// 1 with --quick.
    #[arg(long, default_value_t = 3)]
    target_rounds: usize,
}

/// One of the figures with a target against PyTorch, measured in rounds that alternate ours and
/// PyTorch's on the same cores: this machine's speed drifts by tens of percent over minutes,
/// and a single pair of timings moved the f_δ ratio from 2.9× to 5.3× between two runs.
#[derive(Serialize)]
struct TargetFigure {
    what: &'static str,
    unit: &'static str,
    /// medians over the rounds
    ours: f64,
    pytorch: f64,
    /// the median of the rounds' ratios ours / PyTorch's (times: lower is better; throughput:
    /// higher is better)
    ratio: f64,
    target: &'static str,
    /// (ours, PyTorch's) in each round
    rounds: Vec<[f64; 2]>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The target figures in `rounds` rounds, each running the PyTorch baseline and then ours.
fn target_figures(
    args: &BenchArgs,
    gpu: &GpuBackend,
    rounds: usize,
    budget: f64,
) -> std::result::Result<Vec<TargetFigure>, String> {
    let (batch, frames) = (64, 60);
    let size = if args.quick { 512 } else { 1024 };
    use gpu_style::backend::Transpose;
    let square = ("square", size, size, size, Transpose::No, Transpose::No);
    let mut per_round: [Vec<[f64; 2]>; 3] = Default::default();
    for _ in 0..rounds.max(1) {
        let t = run_torch(args, gpu, batch, frames)?;
        let key = |k: &str| t.get(k).and_then(|v| v.as_f64()).ok_or(format!("PyTorch gave no {k}"));
        let torch_matmul = t["matmul_gflops"][size.to_string()]
            .as_f64()
            .ok_or(format!("PyTorch gave no matmul at {size}³"))?;
        let ours = [
            bench::contact_train_step_ms(gpu, batch, frames, budget * 2.0),
            bench::manifold_train_step_ms(gpu, MANIFOLD_BATCH, budget * 2.0),
            bench::matmul_gflops(gpu, &square, budget),
        ];
        let theirs = [key("contact_train_step_ms")?, key("manifold_train_step_ms")?, torch_matmul];
        for (i, (o, t)) in ours.into_iter().zip(theirs).enumerate() {
            per_round[i].push([o.map_err(|e| e.to_string())?, t]);
        }
    }
    let figure = |i: usize, what, unit, target| {
        let r = &per_round[i];
        TargetFigure {
            what,
            unit,
            ours: median(r.iter().map(|x| x[0]).collect()),
            pytorch: median(r.iter().map(|x| x[1]).collect()),
            ratio: median(r.iter().map(|x| x[0] / x[1]).collect()),
            target,
            rounds: r.clone(),
        }
    };
    Ok(vec![
        figure(0, "f_δ training step, batch 64 × 60 frames: ours / PyTorch's time", "ms", "≤ 2"),
        figure(
            1,
            "manifold training step, batch 16 × 64 frames: ours / PyTorch's time",
            "ms",
            "≤ 2.5",
        ),
        figure(
            2,
            if args.quick {
                "matmul 512³: ours / PyTorch's throughput"
            } else {
                "matmul 1024³: ours / PyTorch's throughput"
            },
            "GFLOP/s",
            "≥ 0.5",
        ),
    ])
}

#[derive(Serialize)]
struct ModelFigure {
    model: &'static str,
    what: String,
    gpu_ms: f64,
    cpu_reference_ms: f64,
    pytorch_ms: Option<f64>,
    /// frames per second through the step (batch × frames / time); 0 for latency figures
    gpu_frames_per_s: f64,
    /// our time over PyTorch's: below 1 means faster than PyTorch
    gpu_over_pytorch_time: Option<f64>,
}

/// Process start to a first result, from empty caches and again from the caches that run wrote.
/// On lavapipe most of a cold start is the driver compiling each pipeline's code at its first
/// dispatch; Mesa keeps that code in its own shader cache, so "cold" empties both that cache
/// (`MESA_SHADER_CACHE_DIR`) and our Vulkan pipeline cache (`GPU_STYLE_CACHE_DIR`).
#[derive(Serialize)]
struct StartFigure {
    what: &'static str,
    /// fresh cache directories
    cold_ms: f64,
    /// the caches written by the cold run
    warm_ms: f64,
    cold_over_warm: f64,
}

#[derive(Serialize)]
struct DataFigure {
    dataset: String,
    clips: usize,
    frames: usize,
    megabytes: f64,
    /// BVH parse, units, resampling, FK, features and contacts for every clip, empty cache
    cold_s: f64,
    /// the same from the feature cache
    cached_s: f64,
    cold_over_cached: f64,
}

/// A library run against one process per clip, both whole processes on the same clips with the
/// same (warm) caches: what batching (models loaded once, windows of several clips in one
/// generator pass) buys over a scheduler starting `gpu-style transfer` for each clip.
#[derive(Serialize)]
struct LibraryFigure {
    clips: usize,
    seconds_per_clip: f64,
    /// one `gpu-style transfer --content FOLDER` process
    batched_s: f64,
    batched_clips_per_s: f64,
    /// one `gpu-style transfer --content CLIP` process per clip, one after another
    one_process_per_clip_s: f64,
    one_process_per_clip_clips_per_s: f64,
    batched_over_one_process_per_clip: f64,
}

#[derive(Serialize)]
struct Report {
    adapter: String,
    kernel_variants: KernelChoice,
    kernels: Vec<KernelFigure>,
    models: Vec<ModelFigure>,
    /// the figures with targets against PyTorch, in alternating rounds (absent without it)
    targets: Option<Vec<TargetFigure>>,
    start: Option<Vec<StartFigure>>,
    data: Option<DataFigure>,
    library: Option<LibraryFigure>,
    pytorch: Option<serde_json::Value>,
    pytorch_skipped: Option<String>,
    profile: Vec<KernelTime>,
}

fn figure(
    family: &str,
    shape: String,
    unit: &'static str,
    gpu: f64,
    cpu: Option<f64>,
) -> KernelFigure {
    KernelFigure {
        family: family.into(),
        shape,
        unit,
        gpu,
        cpu_reference: cpu,
        gpu_over_cpu: cpu.map(|c| gpu / c),
    }
}

/// Writes f_δ weights (seed 1), an input and our GPU output, for PyTorch to check and time.
fn export_for_torch(gpu: &GpuBackend, path: &std::path::Path) -> Result<()> {
    let net = ContactNet::new(gpu, ContactNetConfig::paper(), 1)?;
    let hip = Rng::new(12).vec_uniform(2 * 3 * 60, -2.0, 2.0);
    let (y, _) = net.forward(gpu, &gpu.from_slice(&hip, &[2, 3, 60])?)?;
    let extra = [
        HostTensor { name: "input.hip".into(), shape: vec![2, 3, 60], data: hip },
        HostTensor { name: "output.contacts".into(), shape: vec![2, 2, 60], data: gpu.to_vec(&y)? },
    ];
    weights::save(
        gpu,
        &net,
        &extra,
        HashMap::from([("model".to_string(), "contact_net paper, seed 1".to_string())]),
        path,
    )?;
    Ok(())
}

/// The manifold training step's batch, here and in the PyTorch baseline.
const MANIFOLD_BATCH: usize = 16;

/// Writes the [`bench::BenchManifold`]'s weights, its sizes, rig and normalisation, an input
/// batch of 2 and our GPU outputs (μ, logσ², the decode of μ, its FK positions), for PyTorch to
/// check and time.
fn export_manifold_for_torch(gpu: &GpuBackend, path: &std::path::Path, paper: bool) -> Result<()> {
    use gpu_style::motion::contact::foot_joints;
    use gpu_style::nn::kinematics::{rig_table, ForwardKinematics};
    let bench::BenchManifold { model, skeleton, norm } =
        bench::BenchManifold::of_preset(gpu, paper)?;
    let c = &model.config;
    let (b, t, f) = (2, bench::BENCH_MANIFOLD_FRAMES, c.features);
    let motion = Rng::new(21).vec_uniform(b * t * f, -1.0, 1.0);
    let hip = Rng::new(22).vec_uniform(b * t * 3, -1.0, 1.0);
    let (mu, logvar, _) = model.encode(gpu, &gpu.from_slice(&motion, &[b, t, f])?)?;
    let (y, _) = model.decode(gpu, &gpu.from_slice(&hip, &[b, t, 3])?, &mu)?;
    let (positions, _) = ForwardKinematics::new(gpu, &skeleton, Some(&norm))?.forward(gpu, &y)?;
    let host = |name: &str, t: &<GpuBackend as TensorOps>::Tensor| -> Result<HostTensor> {
        Ok(HostTensor { name: name.into(), shape: t.shape().to_vec(), data: gpu.to_vec(t)? })
    };
    let sizes =
        [c.features, c.frames, c.d, c.layers, c.heads, c.ff, c.latent_tokens].map(|x| x as f32);
    let feet = foot_joints(&skeleton).map(|j| j as f32);
    let extra = vec![
        HostTensor { name: "config.sizes".into(), shape: vec![sizes.len()], data: sizes.to_vec() },
        HostTensor {
            name: "config.weights".into(),
            shape: vec![4],
            data: vec![
                c.kl_weight,
                c.position_weight,
                c.joint_velocity_weight,
                c.foot_contact_weight,
            ],
        },
        HostTensor {
            name: "rig.table".into(),
            shape: vec![skeleton.len(), 4],
            data: rig_table(&skeleton),
        },
        HostTensor { name: "rig.feet".into(), shape: vec![feet.len()], data: feet.to_vec() },
        HostTensor { name: "norm.std".into(), shape: vec![f], data: norm.std.clone() },
        HostTensor { name: "norm.mean".into(), shape: vec![f], data: norm.mean.clone() },
        HostTensor { name: "input.motion".into(), shape: vec![b, t, f], data: motion },
        HostTensor { name: "input.hip".into(), shape: vec![b, t, 3], data: hip },
        host("output.mu", &mu)?,
        host("output.logvar", &logvar)?,
        host("output.decoded", &y)?,
        host("output.positions", &positions)?,
    ];
    weights::save(
        gpu,
        &model,
        &extra,
        HashMap::from([(
            "model".to_string(),
            format!("manifold {}, seed 1", if paper { "paper" } else { "small" }),
        )]),
        path,
    )?;
    Ok(())
}

/// The Python with torch and the baseline script, or why the baseline is skipped.
fn torch_baseline(args: &BenchArgs) -> std::result::Result<(PathBuf, PathBuf), String> {
    let python =
        args.torch_python.clone().unwrap_or_else(|| PathBuf::from("bench/.venv/bin/python"));
    let script = PathBuf::from("bench/torch_baseline.py");
    if !python.exists() || !script.exists() {
        return Err(format!(
            "no {} or {} (run bench/setup.sh from the repository root)",
            python.display(),
            script.display()
        ));
    }
    Ok((python, script))
}

/// The baseline's JSON, or its last line of error.
fn torch_json(out: &std::process::Output) -> std::result::Result<serde_json::Value, String> {
    if !out.status.success() {
        return Err(format!(
            "torch_baseline.py failed: {}",
            String::from_utf8_lossy(&out.stderr).lines().last().unwrap_or("")
        ));
    }
    serde_json::from_slice(&out.stdout)
        .map_err(|e| format!("torch_baseline.py printed no JSON: {e}"))
}

fn run_torch(
    args: &BenchArgs,
    gpu: &GpuBackend,
    batch: usize,
    frames: usize,
) -> std::result::Result<serde_json::Value, String> {
    let (python, script) = torch_baseline(args)?;
    let dir = std::env::temp_dir().join(format!("gpu-style-bench-{}", std::process::id()));
    let file = dir.join("contact_net.safetensors");
    export_for_torch(gpu, &file).map_err(|e| e.to_string())?;
    let manifold_file = dir.join("manifold.safetensors");
    export_manifold_for_torch(gpu, &manifold_file, false).map_err(|e| e.to_string())?;
    let budget = if args.quick { "0.5" } else { "1.5" };
    let out = Command::new(&python)
        .arg(&script)
        .args([
            "--weights",
            file.to_str().unwrap_or_default(),
            "--batch",
            &batch.to_string(),
            "--frames",
            &frames.to_string(),
            "--budget",
            budget,
        ])
        .args([
            "--manifold-weights",
            manifold_file.to_str().unwrap_or_default(),
            "--manifold-batch",
            &MANIFOLD_BATCH.to_string(),
        ])
        .output()
        .map_err(|e| format!("running {}: {e}", python.display()))?;
    let _ = std::fs::remove_dir_all(&dir);
    torch_json(&out)
}

/// The paper manifold preset trained for `steps` steps on our GPU backend, and on PyTorch
/// (`--torch-device`) where the baseline is installed.
fn paper_manifold(target: &super::Target, args: &BenchArgs, steps: usize) -> Result<()> {
    anyhow::ensure!(steps >= 2, "--paper-manifold {steps}: give at least 2 steps");
    let gpu = target.gpu()?;
    if !args.json {
        eprintln!("adapter: {}", gpu.device_name());
    }
    // --quick (the CI run of scripts/gpu-check.sh on lavapipe) keeps the code path, not the size
    let batch = if args.quick { 2 } else { MANIFOLD_BATCH };
    let ours = bench::paper_manifold_training(&gpu, batch, steps)?;
    let torch = if args.no_torch {
        Err("--no-torch".to_string())
    } else {
        run_torch_paper_manifold(args, &gpu, batch)
    };
    let ratio = torch
        .as_ref()
        .ok()
        .and_then(|t| t["manifold_train_step_ms"].as_f64())
        .map(|t| ours.ms_per_step / t);
    let report = serde_json::json!({
        "adapter": gpu.device_name(),
        "paper_manifold": ours,
        "pytorch": torch.as_ref().ok(),
        "pytorch_skipped": torch.as_ref().err(),
        "gpu_over_pytorch_time": ratio,
    });
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!(
            "paper manifold on {}: first step {:.0} ms, then {:.1} ms a step ({:.1} windows/s), peak device memory {:.1} MiB",
            gpu.device_name(), ours.first_step_ms, ours.ms_per_step, ours.windows_per_s, ours.peak_device_mib
        );
        match &torch {
            Ok(t) => println!(
                "PyTorch ({}): {} ms a step, peak memory {} MiB",
                args.torch_device, t["manifold_train_step_ms"], t["manifold_peak_mib"]
            ),
            Err(e) => println!("PyTorch skipped: {e}"),
        }
    }
    Ok(())
}

fn run_torch_paper_manifold(
    args: &BenchArgs,
    gpu: &GpuBackend,
    batch: usize,
) -> std::result::Result<serde_json::Value, String> {
    let (python, script) = torch_baseline(args)?;
    let dir = std::env::temp_dir().join(format!("gpu-style-bench-paper-{}", std::process::id()));
    let file = dir.join("manifold_paper.safetensors");
    export_manifold_for_torch(gpu, &file, true).map_err(|e| e.to_string())?;
    let out = Command::new(&python)
        .arg(&script)
        .args(["--manifold-only", "--manifold-weights", file.to_str().unwrap_or_default()])
        .args(["--manifold-batch", &batch.to_string()])
        .args(["--device", &args.torch_device, "--budget", if args.quick { "0.5" } else { "2" }])
        .output()
        .map_err(|e| format!("running {}: {e}", python.display()))?;
    let _ = std::fs::remove_dir_all(&dir);
    torch_json(&out)
}

/// Loads the shared Bandai data (when `../shared` has it) with an empty cache, then from it.
fn data_figure() -> Result<Option<DataFigure>> {
    use gpu_style::motion::dataset::{self, Layout};
    let Some(dir) = dataset::shared_bandai(std::path::Path::new("."))? else { return Ok(None) };
    let entries = dataset::list_clips(&dir, &Layout::BandaiNamco)?;
    let bytes: u64 =
        entries.iter().filter_map(|e| std::fs::metadata(&e.path).ok()).map(|m| m.len()).sum();
    let cache = std::env::temp_dir().join(format!("gpu-style-bench-cache-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&cache);
    let cold = dataset::load(&entries, None, Some(&cache), Default::default())?;
    let warm = dataset::load(&entries, None, Some(&cache), Default::default())?;
    let _ = std::fs::remove_dir_all(&cache);
    Ok(Some(DataFigure {
        dataset: dir.display().to_string(),
        clips: cold.clips.len(),
        frames: cold.clips.iter().map(|c| c.frames).sum(),
        megabytes: bytes as f64 / 1e6,
        cold_s: cold.seconds,
        cached_s: warm.seconds,
        cold_over_cached: cold.seconds / warm.seconds.max(1e-9),
    }))
}

/// What the hidden `first-dispatch` command runs after opening the device.
#[derive(clap::ValueEnum, Clone, Copy, Debug, Default)]
pub enum FirstWork {
    /// f_δ on one 60-frame window, read back
    #[default]
    ContactInference,
    /// f_δ training steps (batch 64 × 60 frames), the first result a training run waits for
    ContactTrainStep,
}

/// Seconds `cmd` takes as a whole process, on `device` where one is named; fails with its stderr.
fn timed(mut cmd: Command, device: Option<&str>, what: &str) -> Result<f64> {
    if let Some(d) = device {
        cmd.env("GPU_STYLE_DEVICE", d);
    }
    let t = Instant::now();
    let out = cmd.output()?;
    anyhow::ensure!(
        out.status.success(),
        "{what} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Ok(t.elapsed().as_secs_f64())
}

/// Times each start-up case twice in a fresh cache directory: cold, then warm. `quick` leaves
/// out the main job, whose cold run compiles every kernel of a transfer.
fn start_times(device: Option<&str>, quick: bool) -> Result<Vec<StartFigure>> {
    let exe = std::env::current_exe()?;
    let scratch = std::env::temp_dir().join(format!("gpu-style-start-{}", std::process::id()));
    let mut cases: Vec<(&'static str, Vec<String>)> = vec![
        (
            "process start to the first f_δ result",
            vec!["first-dispatch".into(), "--work".into(), "contact-inference".into()],
        ),
        (
            "process start to the first f_δ training steps",
            vec!["first-dispatch".into(), "--work".into(), "contact-train-step".into()],
        ),
    ];
    if !quick {
        let out = scratch.join("main_job.bvh").to_string_lossy().into_owned();
        cases.push((
            "the main job (`gpu-style transfer` with no arguments), whole process",
            vec!["transfer".into(), "-o".into(), out],
        ));
    }
    let mut figures = Vec::new();
    for (i, (what, args)) in cases.into_iter().enumerate() {
        let cache = scratch.join(format!("cache{i}"));
        let _ = std::fs::remove_dir_all(&cache);
        let run = || -> Result<f64> {
            let mut cmd = Command::new(&exe);
            cmd.args(&args)
                .env("GPU_STYLE_CACHE_DIR", cache.join("gpu-style"))
                .env("MESA_SHADER_CACHE_DIR", cache.join("mesa"))
                .env_remove("MESA_SHADER_CACHE_DISABLE");
            Ok(timed(cmd, device, what)? * 1e3)
        };
        let cold = run()?;
        let warm = run()?;
        figures.push(StartFigure {
            what,
            cold_ms: cold,
            warm_ms: warm,
            cold_over_warm: cold / warm.max(1e-9),
        });
    }
    let _ = std::fs::remove_dir_all(&scratch);
    Ok(figures)
}

/// Times `clips` synthetic 10-second walks through the shipped generator: one library process
/// over their folder, then one process per clip.
fn library_figure(device: Option<&str>, clips: usize) -> Result<LibraryFigure> {
    use gpu_style::motion::synth::{generate, GaitParams, ALL_STYLES};
    let exe = std::env::current_exe()?;
    let scratch = std::env::temp_dir().join(format!("gpu-style-library-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    let input = scratch.join("clips");
    std::fs::create_dir_all(&input)?;
    let frames = 300;
    for i in 0..clips {
        let style = ALL_STYLES[i % ALL_STYLES.len()];
        generate(style, GaitParams::for_style(style), frames, i as u64 + 1)?
            .bvh
            .write(&input.join(format!("walk{i:03}.bvh")))?;
    }
    let run = |args: &[&std::ffi::OsStr]| -> Result<f64> {
        let mut cmd = Command::new(&exe);
        cmd.arg("transfer").args(args);
        timed(cmd, device, &format!("transfer {args:?}"))
    };
    // a first clip warms the pipeline cache for both
    let first = input.join("walk000.bvh");
    run(&[
        "--content".as_ref(),
        first.as_os_str(),
        "-o".as_ref(),
        scratch.join("warm.bvh").as_os_str(),
    ])?;
    let batched = run(&[
        "--content".as_ref(),
        input.as_os_str(),
        "-o".as_ref(),
        scratch.join("batched").as_os_str(),
    ])?;
    let mut single = 0.0;
    for i in 0..clips {
        let clip = input.join(format!("walk{i:03}.bvh"));
        single += run(&[
            "--content".as_ref(),
            clip.as_os_str(),
            "-o".as_ref(),
            scratch.join(format!("one{i:03}.bvh")).as_os_str(),
        ])?;
    }
    let _ = std::fs::remove_dir_all(&scratch);
    Ok(LibraryFigure {
        clips,
        seconds_per_clip: frames as f64 / 30.0,
        batched_s: batched,
        batched_clips_per_s: clips as f64 / batched,
        one_process_per_clip_s: single,
        one_process_per_clip_clips_per_s: clips as f64 / single,
        batched_over_one_process_per_clip: single / batched,
    })
}

/// The hidden `first-dispatch` command: open the device, run `work`, read it back.
pub fn first_dispatch(target: &super::Target, work: FirstWork) -> Result<()> {
    let gpu = target.gpu()?;
    match work {
        FirstWork::ContactInference => bench::contact_inference_ms(&gpu, 60, 0.0)?,
        FirstWork::ContactTrainStep => bench::contact_train_step_ms(&gpu, 64, 60, 0.0)?,
    };
    gpu.save_pipeline_cache();
    Ok(())
}

pub fn run(target: &super::Target, args: BenchArgs) -> Result<()> {
    let device = target.device.clone();
    if let Some(steps) = args.paper_manifold {
        return paper_manifold(target, &args, steps);
    }
    if args.library_only {
        let l = library_figure(device.as_deref(), if args.quick { 8 } else { 50 })?;
        if args.json {
            println!("{}", serde_json::to_string_pretty(&serde_json::json!({ "library": l }))?);
        } else {
            println!(
                "library: {} clips of {:.0} s: one process {:.1} s ({:.2} clips/s), one process per clip {:.1} s ({:.2} clips/s): {:.2}× faster batched",
                l.clips, l.seconds_per_clip, l.batched_s, l.batched_clips_per_s, l.one_process_per_clip_s, l.one_process_per_clip_clips_per_s, l.batched_over_one_process_per_clip
            );
        }
        return Ok(());
    }
    let gpu = target.gpu()?;
    let cpu = CpuBackend::new();
    let budget = if args.quick { 0.3 } else { 1.0 };
    let cpu_budget = if args.quick { 0.2 } else { 0.5 };
    let say = |s: &str| {
        if !args.json {
            eprintln!("{s}");
        }
    };
    say(&format!("adapter: {}", gpu.device_name()));
    if args.profile {
        gpu.enable_profiling()?;
    }

    let mut kernels = Vec::new();
    let mut kernels_out: Vec<KernelFigure> = Vec::new();
    for c in bench::matmul_cases(args.quick).into_iter().filter(|_| !args.models_only) {
        let (label, m, k, n, ..) = c;
        say(&format!("matmul {label} {m}×{k}×{n}"));
        let g = bench::matmul_gflops(&gpu, &c, budget)?;
        let cpu_fig = if m * n * k <= 512 * 512 * 512 || !args.quick {
            Some(bench::matmul_gflops(&cpu, &c, cpu_budget)?)
        } else {
            None
        };
        kernels.push(figure("matmul", format!("{label} {m}×{k}×{n}"), "GFLOP/s", g, cpu_fig));
    }
    // every matmul variant at two shapes, each on its own backend, in this same run; f16
    // (f16 operands, f32 sums) where the adapter has SHADER_F16
    let with = |choice| KernelChoice { matmul: choice, f16_matmul: false, ..gpu.kernels() };
    for (kernels, name) in [
        (with(MatmulChoice::Scalar), "scalar"),
        (with(MatmulChoice::Vec4), "vec4"),
        (with(MatmulChoice::Texture), "texture"),
        (with(MatmulChoice::Tiled), "tiled"),
        (KernelChoice { f16_matmul: true, ..gpu.kernels() }, "f16"),
    ]
    .into_iter()
    .filter(|_| !args.models_only)
    {
        let variant = GpuBackend::new(&GpuOptions {
            device: device.clone(),
            kernels: Some(kernels),
            ..Default::default()
        })?;
        if kernels.f16_matmul && !variant.kernels().f16_matmul {
            say("matmul variant f16: the adapter has no SHADER_F16; skipped");
            continue;
        }
        for c in
            bench::matmul_cases(true).into_iter().filter(|c| c.1 == 512 || c.0.starts_with("feed"))
        {
            let (label, m, k, n, ..) = c;
            say(&format!("matmul variant {name}: {label}"));
            let g = bench::matmul_gflops(&variant, &c, budget)?;
            kernels_out.push(figure(
                &format!("matmul/{name}"),
                format!("{label} {m}×{k}×{n}"),
                "GFLOP/s",
                g,
                None,
            ));
        }
    }
    for &(cin, k, what) in [(32usize, 5usize, "residual layer"), (3, 11, "first layer")]
        .iter()
        .filter(|_| !args.models_only)
    {
        for backward in [false, true] {
            let shape = format!(
                "f_δ {what}: B64 {cin}→32 T60 K{k}, {}",
                if backward { "forward + backward" } else { "forward" }
            );
            say(&format!("conv1d {shape}"));
            let g = bench::conv_gflops(&gpu, 64, cin, 32, 60, k, backward, budget)?;
            let c = bench::conv_gflops(&cpu, 64, cin, 32, 60, k, backward, cpu_budget)?;
            kernels.push(figure("conv1d", shape, "GFLOP/s", g, Some(c)));
        }
    }
    if !args.models_only {
        // the later families, at the shapes the small models use
        let (b, t, d, heads) = (16, 64, 64, 4);
        let shape = format!("self-attention B{b} T{t} d{d} {heads} heads, forward + backward");
        say(&format!("attention {shape}"));
        kernels.push(figure(
            "attention",
            shape,
            "GFLOP/s",
            bench::attention_gflops(&gpu, b, t, d, heads, budget)?,
            Some(bench::attention_gflops(&cpu, b, t, d, heads, cpu_budget)?),
        ));
        let (rows, d) = (b * t, 64);
        let shape = format!("[{rows}, {d}], forward + backward");
        say(&format!("layer norm {shape}"));
        kernels.push(figure(
            "layer norm",
            shape,
            "GB/s",
            bench::layer_norm_gbps(&gpu, rows, d, budget)?,
            Some(bench::layer_norm_gbps(&cpu, rows, d, cpu_budget)?),
        ));
        let (rows, slices, channels) = (8 * 64, 3, 16);
        let shape = format!(
            "{rows} rows × 19 joints, {slices} slices × {channels} channels, forward + backward"
        );
        say(&format!("graph mix {shape}"));
        kernels.push(figure(
            "graph mix",
            shape,
            "GFLOP/s",
            bench::graph_mix_gflops(&gpu, rows, slices, channels, budget)?,
            Some(bench::graph_mix_gflops(&cpu, rows, slices, channels, cpu_budget)?),
        ));
        let frames = 16 * 64;
        let shape = format!("{frames} frames × 19 joints, forward + backward");
        say(&format!("forward kinematics {shape}"));
        kernels.push(figure(
            "kinematics",
            shape,
            "Mframes/s",
            bench::fk_mframes_per_s(&gpu, frames, budget)?,
            Some(bench::fk_mframes_per_s(&cpu, frames, cpu_budget)?),
        ));
    }
    kernels.extend(kernels_out);
    let n = 1 << 22;
    say("elementwise add");
    if !args.models_only {
        kernels.push(figure(
            "elementwise add",
            format!("{n} elements"),
            "GB/s",
            bench::add_gbps(&gpu, n, budget)?,
            Some(bench::add_gbps(&cpu, n, cpu_budget)?),
        ));
    }

    let (batch, frames) = (64, 60);
    let torch = if args.no_torch {
        Err("--no-torch".to_string())
    } else {
        say("PyTorch baseline");
        run_torch(&args, &gpu, batch, frames)
    };
    let torch_ms =
        |key: &str| torch.as_ref().ok().and_then(|v| v.get(key)).and_then(|v| v.as_f64());

    let mut models = Vec::new();
    say("f_δ training step");
    let g = bench::contact_train_step_ms(&gpu, batch, frames, budget * 2.0)?;
    let c = bench::contact_train_step_ms(&cpu, batch, frames, cpu_budget)?;
    let t = torch_ms("contact_train_step_ms");
    models.push(ModelFigure {
        model: "contact net f_δ",
        what: format!("training step, batch {batch} × {frames} frames, AdamW"),
        gpu_ms: g,
        cpu_reference_ms: c,
        pytorch_ms: t,
        gpu_frames_per_s: (batch * frames) as f64 / (g / 1e3),
        gpu_over_pytorch_time: t.map(|t| g / t),
    });
    for (frames, key, label) in [
        (60, "contact_inference_ms_60", "one 60-frame window"),
        (300, "contact_inference_ms_300", "a 10 s clip (300 frames)"),
    ] {
        say(&format!("f_δ inference, {label}"));
        let g = bench::contact_inference_ms(&gpu, frames, budget)?;
        let c = bench::contact_inference_ms(&cpu, frames, cpu_budget)?;
        let t = torch_ms(key);
        models.push(ModelFigure {
            model: "contact net f_δ",
            what: format!("inference latency, {label}, upload to readback"),
            gpu_ms: g,
            cpu_reference_ms: c,
            pytorch_ms: t,
            gpu_frames_per_s: 0.0,
            gpu_over_pytorch_time: t.map(|t| g / t),
        });
    }
    {
        let batch = MANIFOLD_BATCH;
        say("manifold (CVAE, small preset) training step");
        let g = bench::manifold_train_step_ms(&gpu, batch, budget * 2.0)?;
        let c = bench::manifold_train_step_ms(&cpu, batch, cpu_budget)?;
        say("manifold decode");
        let (gd, cd) = (
            bench::manifold_decode_ms(&gpu, budget)?,
            bench::manifold_decode_ms(&cpu, cpu_budget)?,
        );
        let (td, t) = (torch_ms("manifold_decode_ms_64"), torch_ms("manifold_train_step_ms"));
        models.push(ModelFigure {
            model: "manifold",
            what: "decode of one 64-frame window, upload to readback".into(),
            gpu_ms: gd,
            cpu_reference_ms: cd,
            pytorch_ms: td,
            gpu_frames_per_s: 64.0 / (gd / 1e3),
            gpu_over_pytorch_time: td.map(|t| gd / t),
        });
        models.push(ModelFigure {
            model: "manifold",
            what: format!("training step, batch {batch} × 64 frames, 19 joints, FK and foot-contact terms, AdamW"),
            gpu_ms: g,
            cpu_reference_ms: c,
            pytorch_ms: t,
            gpu_frames_per_s: (batch * 64) as f64 / (g / 1e3),
            gpu_over_pytorch_time: t.map(|t| g / t),
        });
    }
    {
        let pairs = 8;
        say("generator training step");
        let g = bench::transfer_train_step_ms(&gpu, pairs, budget * 2.0)?;
        let c = bench::transfer_train_step_ms(&cpu, pairs, cpu_budget)?;
        models.push(ModelFigure { model: "style-transfer generator", what: format!("training step, {pairs} pairs = {} windows × 64 frames through generator, frozen decoder and f_δ, AdamW", 3 * pairs), gpu_ms: g, cpu_reference_ms: c, pytorch_ms: None, gpu_frames_per_s: (3 * pairs * 64) as f64 / (g / 1e3), gpu_over_pytorch_time: None });
    }
    for (latent, what) in [
        (gpu_style::transfer::LatentOptions::PAPER, "generator + frozen decoder (the paper's latent)"),
        (gpu_style::transfer::LatentOptions::DEFAULT, "generator, latent refinement (transfer's default: 10 decoder passes forward and back) and decoder"),
    ] {
        say(&format!("transfer of a 10 s clip: {what}"));
        let g = bench::transfer_clip_ms(&gpu, budget, latent)?;
        let c = bench::transfer_clip_ms(&cpu, cpu_budget, latent)?;
        models.push(ModelFigure { model: "style transfer", what: format!("a 10 s clip (300 frames, 9 windows of 64): {what}, features in, blended features out"), gpu_ms: g, cpu_reference_ms: c, pytorch_ms: None, gpu_frames_per_s: 300.0 / (g / 1e3), gpu_over_pytorch_time: None });
    }
    let targets = match &torch {
        Ok(_) => {
            let rounds = if args.quick { 1 } else { args.target_rounds };
            say(&format!("the target figures against PyTorch, {rounds} rounds"));
            Some(target_figures(&args, &gpu, rounds, budget).map_err(|e| anyhow::anyhow!(e))?)
        }
        Err(_) => None,
    };
    let (start, data, library) = if args.models_only {
        (None, None, None)
    } else {
        say("process start");
        let start = start_times(device.as_deref(), args.quick).context("measuring start-up")?;
        say("data pipeline");
        let data = data_figure().context("timing the data pipeline")?;
        let clips = if args.quick { 8 } else { 50 };
        say(&format!(
            "a library of {clips} ten-second clips: one process, then one process per clip"
        ));
        (
            Some(start),
            data,
            Some(library_figure(device.as_deref(), clips).context("timing a library run")?),
        )
    };
    let profile = gpu.profile_report();
    let report = Report {
        adapter: gpu.device_name(),
        kernel_variants: gpu.kernels(),
        kernels,
        models,
        targets,
        start,
        data,
        library,
        pytorch_skipped: torch.as_ref().err().cloned(),
        pytorch: torch.ok(),
        profile,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_table(&report);
    }
    Ok(())
}

fn print_table(r: &Report) {
    println!("adapter: {}", r.adapter);
    println!("kernel variants: {:?}\n", r.kernel_variants);
    println!("{:<16} {:<58} {:>10} {:>10} {:>8}", "family", "shape", "GPU", "CPU ref", "GPU/CPU");
    for k in &r.kernels {
        let cpu = k.cpu_reference.map_or("-".into(), |c| format!("{c:.2}"));
        let ratio = k.gpu_over_cpu.map_or("-".into(), |c| format!("{c:.1}×"));
        println!(
            "{:<16} {:<58} {:>6.2} {:<3} {:>10} {:>8}",
            k.family,
            k.shape,
            k.gpu,
            match k.unit {
                "GFLOP/s" => "GF/s",
                other => other,
            },
            cpu,
            ratio
        );
    }
    println!(
        "\n{:<62} {:>10} {:>10} {:>10} {:>12}",
        "model", "GPU ms", "CPU ms", "torch ms", "ours/torch"
    );
    for m in &r.models {
        let t = m.pytorch_ms.map_or("-".into(), |t| format!("{t:.2}"));
        let ratio = m.gpu_over_pytorch_time.map_or("-".into(), |x| format!("{x:.2}× time"));
        println!(
            "{:<62} {:>10.2} {:>10.2} {:>10} {:>12}",
            format!("{}: {}", m.model, m.what),
            m.gpu_ms,
            m.cpu_reference_ms,
            t,
            ratio
        );
    }
    if let Some(start) = &r.start {
        println!(
            "\n{:<72} {:>10} {:>10} {:>10}",
            "start-up (cold: empty driver and pipeline caches)", "cold ms", "warm ms", "cold/warm"
        );
        for s in start {
            println!(
                "{:<72} {:>10.0} {:>10.0} {:>9.1}×",
                s.what, s.cold_ms, s.warm_ms, s.cold_over_warm
            );
        }
    }
    if let Some(d) = &r.data {
        println!("data: {} clips, {} frames, {:.0} MB of BVH: parsed and featurised in {:.2} s, from the cache in {:.2} s", d.clips, d.frames, d.megabytes, d.cold_s, d.cached_s);
    }
    if let Some(l) = &r.library {
        println!(
            "library: {} clips of {:.0} s: one process {:.1} s ({:.2} clips/s), one process per clip {:.1} s ({:.2} clips/s): {:.2}× faster batched",
            l.clips, l.seconds_per_clip, l.batched_s, l.batched_clips_per_s, l.one_process_per_clip_s, l.one_process_per_clip_clips_per_s, l.batched_over_one_process_per_clip
        );
    }
    for t in r.targets.iter().flatten() {
        let rounds: Vec<String> = t.rounds.iter().map(|[o, p]| format!("{o:.1}/{p:.1}")).collect();
        println!(
            "target: {}: {:.2} (target {}), medians {:.1} / {:.1} {}; rounds {}",
            t.what,
            t.ratio,
            t.target,
            t.ours,
            t.pytorch,
            t.unit,
            rounds.join(", ")
        );
    }
    match (&r.pytorch, &r.pytorch_skipped) {
        (Some(p), _) => println!(
            "PyTorch {}: f_δ forward max |diff| vs ours {:.2e}; manifold max |diff| {}; matmul GFLOP/s {}",
            p["torch"],
            p["forward_max_abs_diff"].as_f64().unwrap_or(f64::NAN),
            p["manifold_forward_max_abs_diff"],
            p["matmul_gflops"]
        ),
        (None, Some(why)) => println!("PyTorch baseline skipped: {why}"),
        _ => {}
    }
    if !r.profile.is_empty() {
        println!("\nGPU time by kernel (timestamp queries):");
        for k in r.profile.iter().take(20) {
            println!("  {:>10.2} ms  {:>7} dispatches  {}", k.total_ms, k.dispatches, k.kernel);
        }
    }
}
