//! One file per subcommand.
pub mod analyze;
pub mod contacts;
pub mod bench;
pub mod demo;
pub mod devices;
pub mod eval;
pub mod inspect;
pub mod preview;
pub mod retarget;
pub mod synth;
pub mod train;
pub mod transfer;
