//! One file per subcommand.
pub mod analyze;
pub mod bench;
pub mod contacts;
pub mod demo;
pub mod devices;
pub mod eval;
pub mod inspect;
pub mod library;
pub mod preview;
pub mod progress;
pub mod retarget;
pub mod synth;
pub mod train;
pub mod transfer;

/// clap's parser for counts that must be at least 1 (batch sizes, epochs, steps, frames, …).
pub fn at_least_one(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        Ok(_) => Err("must be at least 1".into()),
        Err(_) => Err(format!("'{s}' is not a whole number")),
    }
}

/// [`at_least_one`] for u64 options.
pub fn at_least_one_u64(s: &str) -> Result<u64, String> {
    at_least_one(s).map(|n| n as u64)
}
