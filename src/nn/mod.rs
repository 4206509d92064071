//! Layers over any [`Backend`](crate::backend::Backend), after llm.c: each layer's forward returns
//! its output and a cache of the activations its backward needs, named plainly; backward adds
//! into the parameters' grads and returns dL/dinput.
pub mod activation;
pub mod attention;
pub mod checkpoint;
pub mod conv1d;
pub mod gcn;
pub mod kinematics;
pub mod linear;
pub mod norm;
pub mod param;
pub mod positional;
pub mod transformer;
pub mod weights;

pub use activation::ActivationLayer;
pub use conv1d::Conv1d;
pub use linear::Linear;
pub use param::{Param, ParamSet};
