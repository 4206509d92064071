use anyhow::Result;
use clap::{Parser, Subcommand};

mod cli;

#[derive(Parser)]
#[command(
    name = "gpu-style",
    version,
    about = "Fine-grained motion style transfer on any Vulkan GPU"
)]
struct Cli {
    /// Adapter to use: an index or part of a name from `gpu-style devices` (default:
    /// $GPU_STYLE_DEVICE, else the fastest adapter).
    #[arg(long, global = true)]
    device: Option<String>,
    /// gpu (any Vulkan adapter) or cpu (the plain-Rust reference, for training, transfer and the
    /// demo).
    #[arg(long, global = true, value_enum, default_value_t)]
    backend: cli::BackendKind,
    /// Shorthand for --backend cpu.
    #[arg(long, global = true, hide = true)]
    cpu: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Stylise a BVH clip: style, contact timing and trajectory each from its own clip (the
    /// main job; with no arguments, the shipped example clips).
    Transfer(cli::transfer::TransferArgs),
    /// Foot contacts of BVH clips: f_δ's probability and decision and the Eq. 2 label, per foot
    /// and frame, on each clip's own frame rate (--json for the timelines).
    Contacts(cli::contacts::ContactsArgs),
    /// Encode and decode a clip through a trained manifold, to see what it keeps.
    Reconstruct(cli::transfer::ReconstructArgs),
    /// Move a clip onto another skeleton through the role map (bone directions from the clip,
    /// twist from a reference pose on the other skeleton, feet planted through its contacts).
    Retarget(cli::retarget::RetargetArgs),
    /// Set the pose that a generator retargets clips on other skeletons from.
    SetReference(cli::retarget::SetReferenceArgs),
    /// Average checkpoints of one model weight by weight (several checkpoints of a run, or
    /// fine-tunes from one base).
    Average(cli::train::AverageArgs),
    /// An inference copy of a checkpoint: weights in f16 (or f32), without the optimiser state.
    Export(cli::train::ExportArgs),
    /// Draw clips side by side as an animated GIF (or a PNG contact sheet with --png).
    Preview(cli::preview::PreviewArgs),
    /// Plots of clips.
    #[command(subcommand)]
    Plot(cli::preview::PlotKind),
    /// One self-contained HTML page that plays clips side by side in 3D, with their contact
    /// timelines.
    View(cli::preview::ViewArgs),
    /// List every Vulkan adapter with its type, driver and key limits.
    Devices,
    /// Train and evaluate the contact net on the built-in synthetic gait set.
    Demo(cli::demo::DemoArgs),
    /// Print what the pipeline makes of a BVH file: frames, fps, roles, units, floor, contacts.
    Inspect(cli::inspect::InspectArgs),
    /// Generate stylised locomotion on the built-in skeleton, with exact contacts.
    Synth(cli::synth::SynthArgs),
    /// Train a network of the paper.
    #[command(subcommand)]
    Train(cli::train::TrainModel),
    /// Evaluate a trained network with the paper's metrics.
    #[command(subcommand)]
    Eval(cli::eval::EvalModel),
    /// Analyses of the paper's claims.
    #[command(subcommand)]
    Analyze(cli::analyze::Analysis),
    /// Manifests of library runs (`transfer --shard`).
    #[command(subcommand)]
    Manifest(cli::library::ManifestCommand),
    /// Print the folder of the shared Bandai Namco clips (CC BY-NC 4.0), unpacked once from
    /// `$GPU_STYLE_SHARED_DIR` (default `../shared`) into `target/data/`; fails where there is
    /// no archive. For scripts that run on the real data.
    SharedData,
    /// Measure kernels, training and inference against the CPU reference and PyTorch.
    Bench(cli::bench::BenchArgs),
    /// Open the device and run f_δ, inference or training steps (used by `bench` to time process start).
    #[command(hide = true)]
    FirstDispatch {
        #[arg(long, value_enum, default_value_t)]
        work: cli::bench::FirstWork,
    },
}

fn main() {
    // Rust ignores SIGPIPE, so printing into a closed pipe (`gpu-style ... | head -1`) would
    // panic; a command-line tool should just stop, as others do.
    #[cfg(unix)]
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::parse();
    let target = cli::Target {
        backend: if cli.cpu { cli::BackendKind::Cpu } else { cli.backend },
        device: cli.device.clone(),
    };
    let result: Result<()> = match cli.command {
        Command::Devices => cli::devices::run(),
        Command::Demo(args) => cli::demo::run(&target, args),
        Command::Transfer(args) => cli::transfer::run(&target, args),
        Command::Contacts(args) => cli::contacts::run(&target, args),
        Command::Reconstruct(args) => cli::transfer::reconstruct(&target, args),
        Command::Retarget(args) => cli::retarget::retarget(args),
        Command::SetReference(args) => cli::retarget::set_reference(args),
        Command::Average(args) => cli::train::average(args),
        Command::Export(args) => cli::train::export(args),
        Command::Preview(args) => cli::preview::run(args),
        Command::Plot(kind) => cli::preview::plot(kind),
        Command::View(args) => cli::preview::view(args),
        Command::Manifest(cmd) => cli::library::manifest(cmd),
        Command::SharedData => cli::inspect::shared_data(),
        Command::Bench(args) => cli::bench::run(&target, args),
        Command::Inspect(args) => cli::inspect::run(args),
        Command::Synth(args) => cli::synth::run(args),
        Command::Train(model) => cli::train::run(&target, model),
        Command::Eval(model) => cli::eval::run(&target, model),
        Command::Analyze(a) => cli::analyze::run(a),
        Command::FirstDispatch { work } => cli::bench::first_dispatch(&target, work),
    };
    if let Err(e) = result {
        eprintln!("gpu-style: {e:#}");
        std::process::exit(1);
    }
}
