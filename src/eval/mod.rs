//! The paper's metrics.
pub mod clusters;
pub mod contact_eval;
pub mod contact_labels;
pub mod contact_pr;
pub mod fmd;
pub mod motion_metrics;
pub mod output_report;
pub mod transfer_table;
