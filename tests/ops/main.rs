//! Every op family in one test binary, one module each (the README's op index): GPU against the
//! CPU reference on awkward shapes (1, 7, 33, 257 and others that are no multiple of any tile or
//! workgroup size), and the CPU backward against central finite differences (f32 forward, f64
//! accumulation, h = 1e-2; tolerance 2e-3 + 1e-2·|g|).
#[path = "../common/mod.rs"]
mod common;

mod activation;
mod adapter;
mod attention;
mod conv1d;
mod elementwise;
mod graph;
mod kinematics;
mod layout;
mod loss;
mod matmul;
mod norm;
mod optim;
mod random;
mod reduce;
mod temporal;
