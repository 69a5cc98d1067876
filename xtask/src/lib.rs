//! `cargo xtask`: the command line over the [`experiment`] library (scenario files, sweeps,
//! the reproduction suites), with what only a command line has: argument parsing (clap),
//! progress bars (indicatif), the figures (plotters, [`figures::Plotters`]), the report's
//! rendering (`REPORT.md`) and the signal handler that removes unfinished output. `main.rs`
//! only parses arguments and maps results to exit codes.
//!
//! Exit codes (SPEC §14): `run` and `sweep` exit 0 when every run completed, 3 when the runs
//! were carried out but at least one ended otherwise (barrier crossed, diverged, infeasible, step
//! too large; the files are written), 1 on an error (nothing written), 2 on a usage error;
//! `reproduce` exits 0 when every suite ran, whatever its outcome; with `--check`, 4 when a
//! pinned result of `xtask/reproduce-expected.toml` changed; every command exits 5 when its new
//! result is installed but the old folder could not be removed (the leftover is named).

pub mod command;
pub mod figures;
#[doc(hidden)]
pub mod plot;
#[doc(hidden)]
pub mod report;

use anyhow::{Context, Result};
pub use experiment::{usage, Finished, UsageError};

/// The exit code of an error: 2 for a usage error anywhere in its chain, else 1.
pub fn error_code(e: &anyhow::Error) -> u8 {
    if e.chain().any(|c| c.downcast_ref::<UsageError>().is_some()) {
        2
    } else {
        1
    }
}

/// What became of stdout: a write that failed is remembered (the first error), and later
/// writes are skipped.
static STDOUT_ERROR: std::sync::Mutex<Option<std::io::Error>> = std::sync::Mutex::new(None);

/// Writes `text` to stdout. A closed or full stdout does not panic and does not stop the
/// command: its first error is kept for [`stdout_error`], and later writes are skipped.
pub fn say(text: &str) {
    use std::io::Write as _;
    let Ok(mut err) = STDOUT_ERROR.lock() else {
        return;
    };
    if err.is_some() {
        return;
    }
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        *err = Some(e);
    }
}

/// [`say`] with a line break.
pub fn say_line(text: &str) {
    say(&format!("{text}\n"));
}

/// The first error of a write to stdout, if any (after a final flush).
pub fn stdout_error() -> Option<std::io::Error> {
    use std::io::Write as _;
    let mut err = STDOUT_ERROR.lock().ok()?;
    if err.is_none() {
        if let Err(e) = std::io::stdout().lock().flush() {
            *err = Some(e);
        }
    }
    err.take()
}

/// Writes a line to stderr, ignoring a failure (nothing is left to tell it to).
pub fn warn(text: &str) {
    use std::io::Write as _;
    let _ = writeln!(std::io::stderr().lock(), "{text}");
}

/// The exit code of a command that returned `code`, after what happened to its output: the
/// leftovers of [`experiment::output::leftovers`] ([`experiment::output::EXIT_LEFTOVER`], each
/// named on stderr) and stdout ([`stdout_error`]: a closed pipe keeps `code`, any other error
/// gives 1 with a message).
pub fn final_code(code: u8) -> u8 {
    let mut code = code;
    for (old, why) in experiment::output::leftovers() {
        warn(&format!(
            "Error: the new result is installed, but the old one could not be removed ({why}): it is left at {}; remove it by hand (the next run into the same folder tries again)",
            old.display()
        ));
        code = experiment::output::EXIT_LEFTOVER;
    }
    match stdout_error() {
        None => code,
        Some(e) if e.kind() == std::io::ErrorKind::BrokenPipe => code,
        Some(e) => {
            warn(&format!(
                "Error: writing the summary to stdout: {e} (the files are written)"
            ));
            1
        }
    }
}

/// The test hook of the install step: with `XTASK_TEST_SIGNAL_AT=POINT[:SIGNAL]` (`POINT` one
/// of `before-commit`, `before-swap`, `after-swap`; `SIGNAL` `INT` or `TERM`, default `TERM`),
/// the first top-level commit sends the signal to its own process at that point and waits
/// until the handler has it, so that a test hits the exact step instead of a timing window.
#[cfg(unix)]
fn install_commit_hook() {
    use experiment::output::{set_commit_hook, signals_seen, CommitPoint};
    use std::sync::atomic::{AtomicBool, Ordering};
    static FIRED: AtomicBool = AtomicBool::new(false);
    fn parse() -> Option<(CommitPoint, i32)> {
        let v = std::env::var("XTASK_TEST_SIGNAL_AT").ok()?;
        let (point, sig) = v.split_once(':').unwrap_or((v.as_str(), "TERM"));
        let point = match point {
            "before-commit" => CommitPoint::BeforeCommit,
            "before-swap" => CommitPoint::BeforeSwap,
            "after-swap" => CommitPoint::AfterSwap,
            _ => return None,
        };
        let sig = match sig {
            "INT" => signal_hook::consts::SIGINT,
            _ => signal_hook::consts::SIGTERM,
        };
        Some((point, sig))
    }
    fn hook(at: CommitPoint, _target: &std::path::Path, nested: bool) {
        let Some((point, sig)) = parse() else { return };
        if nested || at != point || FIRED.swap(true, Ordering::SeqCst) {
            return;
        }
        let (arrived, decided) = signals_seen();
        if signal_hook::low_level::raise(sig).is_err() {
            return;
        }
        let start = std::time::Instant::now();
        while start.elapsed() < std::time::Duration::from_secs(20) {
            let (a, d) = signals_seen();
            // Before the commit the handler removes the output and exits the process; inside
            // the critical section it waits for it; after the swap it decides at once.
            let done = match point {
                CommitPoint::BeforeCommit => false,
                CommitPoint::BeforeSwap => a > arrived,
                CommitPoint::AfterSwap => d > decided,
            };
            if done {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }
    if parse().is_some() {
        set_commit_hook(hook);
    }
}

/// Installs a SIGINT / SIGTERM handler that removes this process's staging folders and lock
/// files and exits with `128 + signal`, unless the command's result is already installed: then
/// the command finishes (its cleanup and its own exit code). The handler only wakes a thread
/// (`signal-hook`'s self-pipe), so the cleanup runs as ordinary code, not in a signal context.
///
/// # Errors
/// When the handler cannot be registered or the thread cannot be started.
#[cfg(unix)]
pub fn install_signal_cleanup() -> Result<()> {
    use experiment::output::{on_signal, AfterSignal};
    use signal_hook::consts::{SIGINT, SIGTERM};
    let mut signals = signal_hook::iterator::Signals::new([SIGINT, SIGTERM])
        .context("registering the SIGINT/SIGTERM cleanup")?;
    std::thread::Builder::new()
        .name("signal-cleanup".into())
        .spawn(move || {
            for sig in signals.forever() {
                match on_signal() {
                    AfterSignal::Exit => {
                        warn(&format!(
                            "\ninterrupted (signal {sig}): removed this run's unfinished output; the previous output is unchanged"
                        ));
                        std::process::exit(128 + sig);
                    }
                    AfterSignal::Finish => warn(&format!(
                        "\nsignal {sig} after the new result was installed: finishing"
                    )),
                }
            }
        })
        .context("starting the signal-cleanup thread")?;
    install_commit_hook();
    Ok(())
}

/// On other platforms the default signal behaviour stands (the next run into the same folder
/// removes what an interrupted one left).
#[cfg(not(unix))]
pub fn install_signal_cleanup() -> Result<()> {
    Ok(())
}
