//! The paper's metrics.
pub mod clusters;
pub mod contact_pr;
