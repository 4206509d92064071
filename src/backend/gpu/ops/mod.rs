//! Launchers, one per WGSL file: each checks shapes (through the shared checks in
//! `backend/ops/`), fills the kernel's uniform and records the dispatches.
pub mod activation;
pub mod attention;
pub mod conv1d;
pub mod elementwise;
pub mod graph;
pub mod instance_norm;
pub mod kinematics;
pub mod layout;
pub mod loss;
pub mod matmul;
pub mod norm;
pub mod optim;
pub mod random;
pub mod reduce;
pub mod temporal;
