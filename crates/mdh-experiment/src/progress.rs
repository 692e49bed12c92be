//! The progress bar of a run (runs done, ETA) on stderr, as a run observer.

use crate::error::ExperimentError;
use crate::record::RunRecord;
use mdh_sim::{RunObserver, Unit};

/// A progress bar; draws nothing when quiet or when stderr is not a terminal.
#[derive(Debug)]
pub(crate) struct Progress(indicatif::ProgressBar);

impl Progress {
    /// A bar for `total` runs, `done` of which are already finished (resume).
    pub fn new(total: usize, done: usize, quiet: bool) -> Self {
        use std::io::IsTerminal;
        let bar = if quiet || !std::io::stderr().is_terminal() {
            indicatif::ProgressBar::hidden()
        } else {
            indicatif::ProgressBar::new(total as u64)
        };
        if let Ok(style) = indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} runs  {elapsed_precise} elapsed, ETA {eta_precise}  {msg}",
        ) {
            bar.set_style(style);
        }
        bar.set_position(done as u64);
        Self(bar)
    }

    /// Removes the bar.
    pub fn finish(&self) {
        self.0.finish_and_clear();
    }
}

impl RunObserver<RunRecord, ExperimentError> for Progress {
    fn on_run(&mut self, _: Unit, r: &RunRecord) -> Result<(), ExperimentError> {
        self.0.set_message(r.label.clone());
        self.0.inc(1);
        Ok(())
    }
}
