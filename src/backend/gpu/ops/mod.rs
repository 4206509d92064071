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
pub(crate) fn vec4_entry(
    scalar: &'static str,
    vec4: &'static str,
    n: usize,
) -> (&'static str, usize) {
    if n.is_multiple_of(4) {
        (vec4, n / 4)
    } else {
        (scalar, n)
    }
}

/// (entry point, elements of a row per invocation step) for a kernel that walks rows of `width`
/// elements and has a vec4 twin: the twin where the width is a multiple of 4 (so every row
/// starts on a vec4), else the scalar entry. Used by graph mixing (channels), softmax (keys)
/// and layer norm (features).
pub(crate) fn vec4_rows_entry(
    scalar: &'static str,
    vec4: &'static str,
    width: usize,
) -> (&'static str, usize) {
    if width.is_multiple_of(4) {
        (vec4, 4)
    } else {
        (scalar, 1)
    }
}
