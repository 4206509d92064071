//! Launchers, one per WGSL file: each checks shapes (through the shared checks in
//! `backend/ops/`), fills the kernel's uniform and records the dispatches. Each uniform is a
//! `#[repr(C)]` struct declared with [`uniform!`], field for field the WGSL struct of the same
//! name; `tests/wgsl_validate.rs` checks every one against the WGSL through naga.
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

/// A kernel's uniform: plain 4-byte fields, laid out as the WGSL struct it mirrors.
pub trait Uniform: bytemuck::Pod {
    /// The WGSL file (family) and the struct's name there.
    const FAMILY: &'static str;
    const WGSL_STRUCT: &'static str;
    /// (field, byte offset), in order.
    fn layout() -> Vec<(&'static str, usize)>;
    /// The uniform as the 32-bit words the recorder uploads.
    fn words(&self) -> &[u32] {
        bytemuck::cast_slice(std::slice::from_ref(self))
    }
}

/// Declares a kernel uniform: `uniform!(Name mirrors "family"::"WgslStruct" { field: u32, ... })`.
macro_rules! uniform {
    ($(#[$meta:meta])* $name:ident mirrors $family:literal :: $wgsl:literal { $($(#[$fmeta:meta])* $field:ident : $ty:ty),* $(,)? }) => {
        $(#[$meta])*
        #[repr(C)]
        #[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
        pub struct $name {
            $($(#[$fmeta])* pub $field: $ty),*
        }
        impl $crate::backend::gpu::ops::Uniform for $name {
            const FAMILY: &'static str = $family;
            const WGSL_STRUCT: &'static str = $wgsl;
            fn layout() -> Vec<(&'static str, usize)> {
                vec![$((stringify!($field), std::mem::offset_of!($name, $field))),*]
            }
        }
    };
}
pub(crate) use uniform;

/// One uniform's layout, for the check against its WGSL struct.
#[derive(Clone, Debug)]
pub struct UniformLayout {
    pub rust: &'static str,
    pub family: &'static str,
    pub wgsl_struct: &'static str,
    pub size: usize,
    pub fields: Vec<(&'static str, usize)>,
}

fn layout_of<U: Uniform>() -> UniformLayout {
    layout_as::<U>(U::FAMILY, U::WGSL_STRUCT)
}

/// `U` checked against another WGSL struct that has the same fields.
fn layout_as<U: Uniform>(family: &'static str, wgsl_struct: &'static str) -> UniformLayout {
    UniformLayout {
        rust: std::any::type_name::<U>(),
        family,
        wgsl_struct,
        size: std::mem::size_of::<U>(),
        fields: U::layout(),
    }
}

/// Every launcher's uniform.
pub fn uniform_layouts() -> Vec<UniformLayout> {
    vec![
        layout_of::<activation::ActivationParams>(),
        layout_of::<attention::AttentionParams>(),
        layout_of::<attention::FusedAttentionParams>(),
        layout_of::<conv1d::Conv1dParams>(),
        layout_of::<conv1d::StridedParams>(),
        layout_of::<elementwise::ElementwiseParams>(),
        layout_of::<graph::GraphParams>(),
        layout_of::<instance_norm::InstanceNormParams>(),
        layout_of::<kinematics::KinematicsParams>(),
        layout_of::<layout::LayoutParams>(),
        layout_of::<loss::LossParams>(),
        layout_of::<matmul::MatmulParams>(),
        layout_as::<matmul::MatmulParams>("matmul_tiled", "Params"),
        layout_as::<matmul::MatmulParams>("matmul_f16", "Params"),
        layout_of::<matmul::MatmulVec4Params>(),
        layout_of::<matmul::MatmulTextureParams>(),
        layout_of::<matmul::PackParams>(),
        layout_of::<norm::NormParams>(),
        layout_of::<optim::OptimParams>(),
        layout_of::<random::RandomParams>(),
        layout_of::<reduce::ReduceParams>(),
        layout_of::<temporal::TemporalParams>(),
    ]
}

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
