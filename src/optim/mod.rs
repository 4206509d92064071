//! Optimisers over a model's [`ParamSet`](crate::nn::ParamSet), and loss scaling.
pub mod adamw;
pub mod loss_scale;
pub use adamw::AdamW;
pub use loss_scale::LossScale;
