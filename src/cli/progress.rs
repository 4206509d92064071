//! Progress for the commands that take long: a bar with the rate and the time left on a
//! terminal, and a plain line every few seconds when the output goes to a file or a pipe.
use std::sync::Mutex;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressStyle};

/// How often the plain lines come, without a terminal.
const PLAIN_EVERY: Duration = Duration::from_secs(5);

pub struct Progress {
    bar: ProgressBar,
    what: String,
    started: Instant,
    last_line: Mutex<Instant>,
}

impl Progress {
    /// `total` items of `unit` (for instance "clips", "steps", "pairs").
    pub fn new(total: u64, unit: &str) -> Progress {
        let bar = ProgressBar::new(total);
        let template =
            format!("{{bar:30}} {{pos}}/{{len}} {unit} ({{per_sec}}, {{eta}} left) {{msg}}");
        bar.set_style(
            ProgressStyle::with_template(&template)
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        Progress {
            bar,
            what: unit.to_string(),
            started: Instant::now(),
            last_line: Mutex::new(Instant::now()),
        }
    }

    /// Whether there is no terminal to draw on (plain lines instead).
    pub fn plain(&self) -> bool {
        self.bar.is_hidden()
    }

    pub fn set_total(&self, total: u64) {
        self.bar.set_length(total);
    }

    pub fn set_position(&self, done: u64) {
        self.bar.set_position(done);
    }

    /// `n` more items done; without a terminal, a line now and then. Safe to call from several
    /// threads.
    pub fn inc(&self, n: u64) {
        self.bar.inc(n);
        let Ok(mut last_line) = self.last_line.lock() else { return };
        if self.plain() && last_line.elapsed() >= PLAIN_EVERY {
            *last_line = Instant::now();
            let (done, total) = (self.bar.position(), self.bar.length().unwrap_or(0));
            let rate = done as f64 / self.started.elapsed().as_secs_f64().max(1e-9);
            let left = if rate > 0.0 { (total.saturating_sub(done)) as f64 / rate } else { 0.0 };
            eprintln!("{done}/{total} {} ({rate:.2}/s, {left:.0} s left)", self.what);
        }
    }

    /// A line above the bar (or plainly).
    pub fn say(&self, line: String) {
        if self.plain() {
            eprintln!("{line}");
        } else {
            self.bar.println(line);
        }
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
