//! Figures are drawn by the caller: the library says which figure of what data goes into which
//! folder, and a [`Figures`] implementation installed once by the program (as a logger is
//! installed with `log::set_logger`) draws it. `xtask` installs its plotters renderer; without
//! one (the Python package, the tests) no figure is drawn and every other file is written as
//! usual.

use std::path::Path;
use std::sync::OnceLock;

use crate::known::CaseReport;
use anyhow::Result;
use serde_json::Value;
use sim::TraceRow;

use crate::runs::{RunResult, Vary};

/// The figures of the library's outputs, each written into a staging folder `dir` (as `.svg`
/// and `.png`). Every method's default draws nothing.
pub trait Figures: Send + Sync {
    /// `weights`, `states`, `errors` and `buffer` of one suite or scenario run (`alpha`: the
    /// metrics funnel's bounds for the error bands).
    ///
    /// # Errors
    /// Rendering and I/O errors.
    fn suite_figures(
        &self,
        _dir: &Path,
        _suite: &str,
        _trace: &[TraceRow],
        _alpha: &[f64],
        _has_buffer: bool,
    ) -> Result<()> {
        Ok(())
    }

    /// `identification`: an identified model's estimates over time (SPEC §11).
    ///
    /// # Errors
    /// Rendering and I/O errors.
    fn identification(
        &self,
        _dir: &Path,
        _summary: &control::IdentificationSummary,
        _rows: &[control::IdentificationRow],
    ) -> Result<()> {
        Ok(())
    }

    /// The figures of a sweep; returns the stems written (listed in `summary.json`).
    ///
    /// # Errors
    /// Rendering and I/O errors.
    fn sweep(&self, _dir: &Path, _results: &[RunResult], _varies: &[Vary]) -> Result<Vec<String>> {
        Ok(Vec::new())
    }

    /// `robustness`: the study's summary (`summary.json`) with `draws` per level.
    ///
    /// # Errors
    /// Rendering and I/O errors.
    fn robustness(&self, _dir: &Path, _summary: &Value, _draws: usize) -> Result<()> {
        Ok(())
    }

    /// `weights` and `convergence` of the known-answer suite.
    ///
    /// # Errors
    /// Rendering and I/O errors.
    fn known(&self, _dir: &Path, _reports: &[CaseReport]) -> Result<()> {
        Ok(())
    }
}

/// Draws nothing.
struct NoFigures;

impl Figures for NoFigures {}

static RENDERER: OnceLock<Box<dyn Figures>> = OnceLock::new();

/// Installs the program's renderer; returns `false` (and changes nothing) when one was
/// installed already.
pub fn install(renderer: Box<dyn Figures>) -> bool {
    RENDERER.set(renderer).is_ok()
}

/// The installed renderer, or one that draws nothing.
pub fn renderer() -> &'static dyn Figures {
    RENDERER.get().map_or(&NoFigures, |r| r.as_ref())
}
