//! Progress: a bar on a terminal, a line every 20 episodes elsewhere (CleanRL's log line).

use std::io::IsTerminal;

/// Whether a bar is drawn (asked for, and stderr is a terminal).
pub fn progress_visible(progress: bool) -> bool {
    progress && std::io::stderr().is_terminal()
}

/// A bar at `pos` of `total` steps (hidden unless [`progress_visible`]).
pub fn progress_bar(total: u64, pos: u64, progress: bool) -> indicatif::ProgressBar {
    if !progress_visible(progress) {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} steps {per_sec} {msg}").expect("template"));
    bar.set_position(pos);
    bar
}
