//! `cargo xtask run SCENARIO --export-embedded FILE`: the scenario's controller settings,
//! its initial weights and the run's final weights as the flat list of `prescribed-embedded`
//! (docs/EMBEDDED.md): one number per line, or a C header when FILE ends in `.h`.

use std::path::Path;

use anyhow::{anyhow, Context, Result};
use embedded::host::{flat, flat_header, flat_text, settings_from, MAX_EXPORT_FEATURES};
use embedded::Settings;
use experiment::record::RunRecord;
use experiment::scenario::{PolicySpec, ReferenceSpec, Scenario};

/// The embedded settings of `scenario` with final weights `w_final` (`None`: `W0`, for the
/// check before the run).
///
/// # Errors
/// A scenario the embedded controller cannot run (not the paper's reference, a wrapper or a
/// policy other than the critic's, what [`settings_from`] refuses).
pub fn settings(
    scenario: &Scenario,
    w_final: Option<&[f64]>,
) -> Result<Settings<MAX_EXPORT_FEATURES>> {
    let f = scenario.file();
    if !matches!(f.reference, ReferenceSpec::Paper {}) {
        return Err(anyhow!(
            "--export-embedded: the embedded controller has the paper's reference only ([reference] kind = \"paper\")"
        ));
    }
    if f.identification.is_some() || f.guard.is_some_and(|g| g.gain > 0.0) {
        return Err(anyhow!(
            "--export-embedded: [identification] and [guard] are not part of the embedded controller"
        ));
    }
    if !matches!(f.policy, PolicySpec::Learned {} | PolicySpec::Fixed {}) {
        return Err(anyhow!(
            "--export-embedded: only the critic's policy (learned or fixed) is exported"
        ));
    }
    let ctrl = scenario
        .controller()
        .context("--export-embedded: building the controller")?;
    let p = ctrl.problem().plant().params();
    let plant = [p.p1, p.p2, p.p3, p.fd1, p.fd2, p.fs1, p.fs2];
    let basis = ctrl.critic().basis();
    let n = ctrl.initial_weights().len();
    let exps: Vec<[u32; 8]> = (0..n)
        .map(|k| {
            basis
                .exponents(k)
                .copied()
                .ok_or_else(|| anyhow!("basis feature {k} missing"))
        })
        .collect::<Result<_>>()?;
    let scales: Vec<f64> = (0..n)
        .map(|k| {
            basis
                .scale(k)
                .ok_or_else(|| anyhow!("basis feature {k} missing"))
        })
        .collect::<Result<_>>()?;
    let w0 = ctrl.initial_weights().as_slice();
    let w_final = w_final.unwrap_or(w0);
    Ok(settings_from(
        &plant,
        scenario.settings(),
        &exps,
        &scales,
        w0,
        w_final,
    )?)
}

/// Writes the list of `settings` to `path` atomically (text, or a C header for `.h`).
///
/// # Errors
/// I/O.
pub fn write(settings: &Settings<MAX_EXPORT_FEATURES>, source: &str, path: &Path) -> Result<()> {
    let list = flat(settings);
    let text = if path.extension().is_some_and(|e| e == "h") {
        flat_header(&list, "PP_SETTINGS", source)
    } else {
        flat_text(&list)
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    sim::write_bytes_atomic(path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Writes the export of a finished run: the settings of `scenario` with the final weights of
/// its record (`final_weights`).
///
/// # Errors
/// A final weight that is not finite (a run that diverged), as [`settings`] and [`write()`].
pub fn export_run(scenario: &Scenario, record: &RunRecord, path: &Path) -> Result<()> {
    let w_final = &record.metrics.final_weights;
    if let Some(i) = w_final.iter().position(|w| !w.is_finite()) {
        anyhow::bail!(
            "--export-embedded: the run's final weight w{} is {} (not finite)",
            i + 1,
            w_final[i]
        );
    }
    let s = settings(scenario, Some(w_final))?;
    write(&s, scenario.source(), path)
}
