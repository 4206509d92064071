use anyhow::Result;
use clap::Args;
use gpu_style::backend::cpu::CpuBackend;
use gpu_style::backend::Backend;
use gpu_style::demo::{self, DemoOptions, DemoReport};
use gpu_style::models::ContactNetConfig;

#[derive(Args)]
pub struct DemoArgs {
    #[arg(long, default_value_t = 300, value_parser = crate::cli::at_least_one)]
    steps: usize,
    #[arg(long, default_value_t = 32, value_parser = crate::cli::at_least_one)]
    batch: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Use the small test network instead of the paper's f_δ.
    #[arg(long)]
    tiny: bool,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

fn train<B: Backend>(be: &B, opts: &DemoOptions, json: bool) -> Result<DemoReport> {
    if !json {
        println!("device: {}", be.device_name());
        println!("training the contact net f_δ (kernels {:?}) on the synthetic gait set, {} steps of batch {}", opts.config.kernels, opts.steps, opts.batch);
    }
    Ok(demo::run(be, opts, |step, loss| {
        if !json {
            println!("step {step:>5}  loss {loss:.4}");
        }
    })?)
}

pub fn run(target: &super::Target, args: DemoArgs) -> Result<()> {
    let mut opts = DemoOptions {
        steps: args.steps,
        batch: args.batch,
        seed: args.seed,
        ..DemoOptions::default()
    };
    if args.tiny {
        opts.config = ContactNetConfig::tiny();
    }
    let report = if target.cpu() {
        train(&CpuBackend::new(), &opts, args.json)?
    } else {
        train(&target.gpu()?, &opts, args.json)?
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("held-out contact accuracy: {:.3}", report.test_accuracy);
        println!("training throughput: {:.0} frames/s", report.train_frames_per_s);
    }
    Ok(())
}
