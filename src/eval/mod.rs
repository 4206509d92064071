//! The paper's metrics.
pub mod clusters;
pub mod contact_eval;
pub mod contact_labels;
pub mod contact_pr;
pub mod fmd;
pub mod manifold_eval;
pub mod motion_metrics;
pub mod output_report;
pub mod sets;
pub mod transfer_eval;
pub mod transfer_table;
