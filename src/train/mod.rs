//! Training: checkpoints shared by every model, and one file per model's loop.
pub mod checkpoint;
pub mod contact;
pub mod manifold;
