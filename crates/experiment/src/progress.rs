//! Progress of long computations, reported to whoever called: the library counts and the
//! caller draws (`xtask` implements [`Progress`] with `indicatif` bars; the Python package
//! and the tests pass [`ProgressBar::hidden`]).

use std::sync::Arc;

/// What a caller is told while a computation runs. Every method has a no-op default, so an
/// implementation overrides only what it shows.
pub trait Progress: Send + Sync {
    /// The amount of work, in the unit of [`Progress::set_position`] and [`Progress::inc`].
    fn set_length(&self, _len: u64) {}
    /// The work done so far (a simulation reports its time in tenths of a second).
    fn set_position(&self, _pos: u64) {}
    /// One more unit of work done.
    fn inc(&self, _delta: u64) {}
    /// A short status text.
    fn set_message(&self, _message: String) {}
    /// What the work is (a suite's or a scenario's name).
    fn set_prefix(&self, _prefix: String) {}
    /// The computation ended, with a closing text.
    fn finish_with_message(&self, _message: String) {}
    /// The computation ended.
    fn finish(&self) {}
    /// The computation ended and its display may go.
    fn finish_and_clear(&self) {}
    /// A message for the user (a warning, a note), printed so that it does not garble the
    /// progress display. The default prints it on stderr.
    fn note(&self, message: &str) {
        eprintln!("{message}");
    }
}

/// A cheap, cloneable handle to a [`Progress`] (or to nothing), with the methods the
/// library's loops call.
#[derive(Clone, Default)]
pub struct ProgressBar(Option<Arc<dyn Progress>>);

impl std::fmt::Debug for ProgressBar {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() {
            "ProgressBar(shown)"
        } else {
            "ProgressBar(hidden)"
        })
    }
}

impl ProgressBar {
    /// Progress reported to `p`.
    pub fn new(p: impl Progress + 'static) -> Self {
        ProgressBar(Some(Arc::new(p)))
    }

    /// Progress reported to no one (notes still go to stderr).
    #[must_use]
    pub fn hidden() -> Self {
        ProgressBar(None)
    }

    /// Progress reported to no one, and the notes kept in the returned [`Notes`] instead of
    /// printed (for a caller that reports them its own way: the Python package raises each as
    /// a warning).
    #[must_use]
    pub fn collecting() -> (Self, Arc<Notes>) {
        let notes = Arc::new(Notes::default());
        (ProgressBar(Some(notes.clone())), notes)
    }

    /// See [`Progress::set_length`].
    pub fn set_length(&self, len: u64) {
        if let Some(p) = &self.0 {
            p.set_length(len);
        }
    }

    /// See [`Progress::set_position`].
    pub fn set_position(&self, pos: u64) {
        if let Some(p) = &self.0 {
            p.set_position(pos);
        }
    }

    /// See [`Progress::inc`].
    pub fn inc(&self, delta: u64) {
        if let Some(p) = &self.0 {
            p.inc(delta);
        }
    }

    /// See [`Progress::set_message`].
    pub fn set_message(&self, message: impl Into<String>) {
        if let Some(p) = &self.0 {
            p.set_message(message.into());
        }
    }

    /// See [`Progress::set_prefix`].
    pub fn set_prefix(&self, prefix: impl Into<String>) {
        if let Some(p) = &self.0 {
            p.set_prefix(prefix.into());
        }
    }

    /// See [`Progress::finish_with_message`].
    pub fn finish_with_message(&self, message: impl Into<String>) {
        if let Some(p) = &self.0 {
            p.finish_with_message(message.into());
        }
    }

    /// See [`Progress::finish`].
    pub fn finish(&self) {
        if let Some(p) = &self.0 {
            p.finish();
        }
    }

    /// See [`Progress::finish_and_clear`].
    pub fn finish_and_clear(&self) {
        if let Some(p) = &self.0 {
            p.finish_and_clear();
        }
    }

    /// See [`Progress::note`]; without a receiver the note goes to stderr.
    pub fn note(&self, message: &str) {
        match &self.0 {
            Some(p) => p.note(message),
            None => eprintln!("{message}"),
        }
    }
}

/// The notes of a computation, kept instead of printed ([`ProgressBar::collecting`]).
#[derive(Debug, Default)]
pub struct Notes(std::sync::Mutex<Vec<String>>);

impl Notes {
    /// The notes so far, in the order they came, each text once (the runs of a sweep repeat
    /// the same note), and the store emptied.
    #[must_use]
    pub fn take(&self) -> Vec<String> {
        let all = match self.0.lock() {
            Ok(mut v) => std::mem::take(&mut *v),
            // A thread that panicked while pushing leaves the notes it had pushed.
            Err(poisoned) => std::mem::take(&mut *poisoned.into_inner()),
        };
        let mut seen = std::collections::HashSet::new();
        all.into_iter().filter(|n| seen.insert(n.clone())).collect()
    }
}

impl Progress for Notes {
    fn note(&self, message: &str) {
        let mut v = match self.0.lock() {
            Ok(v) => v,
            Err(poisoned) => poisoned.into_inner(),
        };
        v.push(message.to_string());
    }
}
