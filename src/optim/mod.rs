//! Optimisers over a model's [`ParamSet`](crate::nn::ParamSet).
pub mod adamw;
pub use adamw::AdamW;
