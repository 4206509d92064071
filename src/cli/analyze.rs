//! `gpu-style analyze contact-clusters`: the supplement's §3.1 analysis.
use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, Subcommand};
use gpu_style::eval::clusters;

use super::train::DataArgs;

#[derive(Subcommand)]
pub enum Analysis {
    /// K-means on 20-frame hip-velocity pieces of walking clips; contact patterns per cluster.
    ContactClusters(ClusterArgs),
}

#[derive(Args)]
pub struct ClusterArgs {
    #[command(flatten)]
    data: DataArgs,
    #[arg(long, default_value_t = 6)]
    k: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The picture (PNG).
    #[arg(short, long, default_value = "contact_clusters.png")]
    out: PathBuf,
    #[arg(long)]
    json: bool,
}

pub fn run(a: Analysis) -> Result<()> {
    let Analysis::ContactClusters(args) = a;
    let mut data = args.data.clone();
    if data.data.is_none() {
        data.data = gpu_style::motion::dataset::shared_bandai(std::path::Path::new("."))?;
    }
    let set = data.contact_set(args.seed)?;
    // walking clips only (Bandai: walk, walk-turn-left, walk-turn-right; synthetic: all)
    let walks: Vec<_> = set.train.iter().chain(&set.test).filter(|c| c.name.contains("walk") || c.name.starts_with("synth_")).cloned().collect();
    anyhow::ensure!(!walks.is_empty(), "no walking clips in {}", set.source);
    let pieces = clusters::pieces(&walks);
    anyhow::ensure!(pieces.len() >= args.k, "only {} pieces of 20 frames", pieces.len());
    let points: Vec<&[f32]> = pieces.iter().map(|p| p.hip.as_slice()).collect();
    let assign = clusters::kmeans(&points, args.k, args.seed, 100);
    let score = clusters::score(&pieces, &assign, args.k, args.seed);
    clusters::render(&pieces, &assign, args.k, 6, &args.out)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&score)?);
    } else {
        println!("{} pieces of 20 frames from {} walking clips of {}; cluster sizes {:?}", score.pieces, walks.len(), set.source, score.cluster_sizes);
        println!(
            "contact patterns differ by {:.2} of 40 cells within a cluster and {:.2} across clusters: ratio {:.2} (random clusters of the same sizes: {:.2})",
            score.mean_hamming_within, score.mean_hamming_across, score.ratio, score.random_ratio
        );
        println!("wrote {}", args.out.display());
    }
    Ok(())
}
