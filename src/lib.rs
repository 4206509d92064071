//! gpu-style: fine-grained motion style transfer ("Decoupling Contact for Fine-grained Motion
//! Style Transfer", SIGGRAPH Asia 2024) on any Vulkan GPU, with hand-written WGSL kernels and
//! hand-written backward passes.
pub mod backend;
pub mod batch;
pub mod bench;
pub mod contacts;
pub mod demo;
pub mod error;
pub mod eval;
pub mod fsio;
pub mod models;
pub mod motion;
pub mod nn;
pub mod optim;
pub mod reconstruct;
pub mod render;
pub mod rng;
pub mod shipped;
pub mod train;
pub mod transfer;

pub use error::{Error, Result};
