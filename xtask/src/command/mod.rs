//! The subcommands: each parses its options (clap), draws its progress (indicatif) and calls
//! the library ([`experiment`]).

pub mod embedded_export;
pub mod gather;
pub mod reproduce;
pub mod run;
pub mod sweep;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// An indicatif bar as the library's [`experiment::progress::Progress`]. A bar made with
/// [`Bar::on_length`] stays hidden until the library says how long the work is.
pub struct Bar {
    pb: ProgressBar,
    show_on_length: bool,
}

impl Bar {
    /// A bar of `len` steps drawn with `template`, shown at once.
    pub fn new(pb: ProgressBar, template: &str) -> Self {
        pb.set_style(style(template));
        Bar {
            pb,
            show_on_length: false,
        }
    }

    /// A bar drawn with `template` once its length is set.
    pub fn on_length(template: &str) -> Self {
        let pb = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::hidden());
        pb.set_style(style(template));
        Bar {
            pb,
            show_on_length: true,
        }
    }

    /// The bar as the library's progress handle.
    pub fn handle(self) -> experiment::progress::ProgressBar {
        experiment::progress::ProgressBar::new(self)
    }
}

fn style(template: &str) -> ProgressStyle {
    ProgressStyle::with_template(template)
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ")
}

impl experiment::progress::Progress for Bar {
    fn set_length(&self, len: u64) {
        self.pb.set_length(len);
        if self.show_on_length {
            self.pb.set_draw_target(ProgressDrawTarget::stderr());
        }
    }
    fn set_position(&self, pos: u64) {
        self.pb.set_position(pos);
    }
    fn inc(&self, delta: u64) {
        self.pb.inc(delta);
    }
    fn set_message(&self, message: String) {
        self.pb.set_message(message);
    }
    fn set_prefix(&self, prefix: String) {
        self.pb.set_prefix(prefix);
    }
    fn finish_with_message(&self, message: String) {
        self.pb.finish_with_message(message);
    }
    fn finish(&self) {
        self.pb.finish();
    }
    fn finish_and_clear(&self) {
        self.pb.finish_and_clear();
    }
    fn note(&self, message: &str) {
        self.pb.suspend(|| eprintln!("{message}"));
    }
}

/// The template of a simulation's bar (its position: simulated time in tenths of a second).
pub const SIMULATION: &str = "{prefix:>12} [{bar:30}] t = {msg} s  ({elapsed})";
