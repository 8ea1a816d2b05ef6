//! The progress bar on long work, silent with --quiet or --json and when stderr is not a
//! terminal (indicatif hides itself there).

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

pub fn episodes_bar(total: usize, quiet: bool, verb: &str) -> ProgressBar {
    if quiet {
        return ProgressBar::with_draw_target(Some(total as u64), ProgressDrawTarget::hidden());
    }
    let bar = ProgressBar::new(total as u64);
    let template = format!("{verb} {{bar:40}} {{pos}}/{{len}} episodes  {{elapsed_precise}} (eta {{eta}})");
    if let Ok(style) = ProgressStyle::with_template(&template) {
        bar.set_style(style);
    }
    bar
}

/// A bar over training steps.
pub fn steps_bar(total: usize, quiet: bool, verb: &str) -> ProgressBar {
    if quiet {
        return ProgressBar::with_draw_target(Some(total as u64), ProgressDrawTarget::hidden());
    }
    let bar = ProgressBar::new(total as u64);
    let template = format!("{verb} {{bar:40}} {{pos}}/{{len}} steps {{msg}}  {{elapsed_precise}} (eta {{eta}})");
    if let Ok(style) = ProgressStyle::with_template(&template) {
        bar.set_style(style);
    }
    bar
}
