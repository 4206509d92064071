//! One file per op family: the trait, its parameter types and its shape checks.
pub mod activation;
pub mod attention;
pub mod conv1d;
pub mod elementwise;
pub mod graph;
pub mod kinematics;
pub mod layout;
pub mod loss;
pub mod matmul;
pub mod norm;
pub mod optim;
pub mod random;
pub mod reduce;
pub mod temporal;
