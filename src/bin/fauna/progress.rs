//! Progress of long work (import, bake, export, soak) on stderr, drawn only
//! when stderr is a terminal and `--quiet` is not given, so stdout (and
//! `--json`'s one object) never carries it. `FAUNA_PROGRESS=always` draws
//! plain lines to stderr even when it is not a terminal (what the tests
//! read).

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressFinish, ProgressStyle, TermLike};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Set by `--quiet`.
static QUIET: AtomicBool = AtomicBool::new(false);

/// No progress from here on (`--quiet`).
pub fn set_quiet(quiet: bool) {
    QUIET.store(quiet, Ordering::Relaxed);
}

/// Where progress goes: nowhere when quiet, stderr when it is a terminal
/// (indicatif hides itself otherwise), or plain lines when forced.
fn target() -> ProgressDrawTarget {
    if QUIET.load(Ordering::Relaxed) {
        ProgressDrawTarget::hidden()
    } else if std::env::var("FAUNA_PROGRESS").is_ok_and(|v| v == "always") {
        ProgressDrawTarget::term_like(Box::new(Lines))
    } else {
        ProgressDrawTarget::stderr()
    }
}

/// A bar over `total` steps of `what`.
pub fn bar(total: u64, what: &str) -> ProgressBar {
    // Cleared however it ends (an error returns past the last `finish`).
    let bar =
        ProgressBar::with_draw_target(Some(total), target()).with_finish(ProgressFinish::AndClear);
    bar.set_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar.set_message(what.to_string());
    bar
}

/// A spinner for work of unknown length (one library call): its message
/// says the stage, the clock how long it has taken.
pub fn spinner(what: &str) -> ProgressBar {
    let s = ProgressBar::with_draw_target(None, target()).with_finish(ProgressFinish::AndClear);
    s.set_style(
        ProgressStyle::with_template("{spinner} {msg} {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_spinner()),
    );
    s.set_message(what.to_string());
    s.enable_steady_tick(Duration::from_millis(120));
    s
}

/// Every redraw as a plain line on stderr (no cursor movement).
#[derive(Debug)]
struct Lines;

impl TermLike for Lines {
    fn width(&self) -> u16 {
        100
    }
    fn move_cursor_up(&self, _: usize) -> std::io::Result<()> {
        Ok(())
    }
    fn move_cursor_down(&self, _: usize) -> std::io::Result<()> {
        Ok(())
    }
    fn move_cursor_right(&self, _: usize) -> std::io::Result<()> {
        Ok(())
    }
    fn move_cursor_left(&self, _: usize) -> std::io::Result<()> {
        Ok(())
    }
    fn write_line(&self, s: &str) -> std::io::Result<()> {
        use std::io::Write as _;
        writeln!(std::io::stderr(), "{s}")
    }
    fn write_str(&self, s: &str) -> std::io::Result<()> {
        use std::io::Write as _;
        if s.trim().is_empty() {
            return Ok(());
        }
        writeln!(std::io::stderr(), "{s}")
    }
    fn clear_line(&self) -> std::io::Result<()> {
        Ok(())
    }
    fn flush(&self) -> std::io::Result<()> {
        use std::io::Write as _;
        std::io::stderr().flush()
    }
}
