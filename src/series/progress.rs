//! What a series shows on stderr while it runs: one spinner line with the packing in progress
//! (indicatif), or with `--log-iterations` one line per finished iteration, and the lines of
//! each packing's start and end printed above the spinner. Nothing here touches a file.

use indicatif::{ProgressBar, ProgressStyle};

use super::Options;
use crate::engine::IterationView;

/// The stderr display of one [`super::Plan::run`], shared by the packings that run side by
/// side (indicatif's bar is thread-safe).
pub(super) struct Progress {
    bar: ProgressBar,
    /// one line per finished iteration (and no spinner)
    log_iterations: bool,
    /// no lines at all
    silent: bool,
}

impl Progress {
    pub(super) fn new(options: &Options) -> Progress {
        Progress {
            bar: spinner(options.quiet || options.log_iterations),
            log_iterations: options.log_iterations && !options.quiet,
            silent: options.silent,
        }
    }

    /// A line above the spinner (which is redrawn below it).
    pub(super) fn line(&self, text: &str) {
        if !self.silent {
            self.bar.suspend(|| tell!("{text}"));
        }
    }

    /// A finished iteration of the packing `label` (empty for a single packing) of `seed`.
    pub(super) fn iteration(&self, label: &str, seed: u64, view: &IterationView) {
        let d = &view.record.data;
        if self.log_iterations {
            tell!(
                "{label}seed {seed}: iteration {} done: shapes {} voxels {} density {:.5}",
                view.iteration,
                d.fig_num,
                d.voxel_num,
                d.density
            );
        }
        self.bar.set_message(format!(
            "{label}iteration {} done: shapes {} voxels {} density {:.5}",
            view.iteration, d.fig_num, d.voxel_num, d.density
        ));
        self.bar.tick();
    }

    /// Removes the spinner (before the series' last lines or its error).
    pub(super) fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

fn spinner(hidden: bool) -> ProgressBar {
    if hidden {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new_spinner();
    bar.set_style(
        ProgressStyle::with_template("{spinner} {elapsed_precise} {msg}").expect("valid template"),
    );
    // the spinner and the clock move on their own, also during an iteration that takes minutes
    // (fibrinogen's late ones): the line shows the run is alive between iteration ends
    bar.enable_steady_tick(std::time::Duration::from_millis(250));
    bar
}
