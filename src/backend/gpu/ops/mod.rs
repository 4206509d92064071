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

/// (entry point, the count it iterates over) for an elementwise kernel with a vec4 twin: four
/// floats per step where n is a multiple of 4 (lavapipe loads per lane, so a vec4 costs about
/// what a float does), else the scalar entry.
pub(crate) fn vec4_entry(scalar: &'static str, vec4: &'static str, n: usize) -> (&'static str, usize) {
    if n.is_multiple_of(4) {
        (vec4, n / 4)
    } else {
        (scalar, n)
    }
}
