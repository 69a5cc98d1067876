//! The figures of a suite (`weights`, `states`, `errors`, `buffer`) and the comparison figures
//! (`compare/e1 … e4`), built from trace rows.

use std::path::Path;

use anyhow::Result;
use sim::TraceRow;

use crate::plot::{palette, write_figure, Band, Figure, Panel, Series, Stroke};

mod identification;
mod known;
mod robustness;
pub mod sweep;

const T_LABEL: &str = "t [s]";

/// Seconds shown in the `states` figure.
const STATE_WINDOW: f64 = 20.0;

fn series(
    name: &str,
    color: plotters::style::RGBColor,
    stroke: Stroke,
    pts: Vec<(f64, f64)>,
) -> Series {
    Series {
        name: name.to_string(),
        color,
        stroke,
        points: pts,
        width: 2,
    }
}

fn funnel_band(trace: &[TraceRow], alpha: &[f64], i: usize) -> Band {
    Band {
        name: format!("±α{} ρ{}(t)", i + 1, i + 1),
        color: palette::FUNNEL,
        points: trace
            .iter()
            // A run without a funnel for component i (no alpha or rho for it) has no band.
            .filter_map(|r| {
                let b = alpha.get(i)? * r.rho.get(i)?;
                Some((r.t, -b, b))
            })
            .collect(),
    }
}

/// Units of state component `i` of an `n`-state plant: the manipulator's for `n = 4`
/// (`[q; q̇]` in rad, rad/s), those of the plant's own state otherwise.
fn state_unit(i: usize, n: usize) -> &'static str {
    match (n, i < 2) {
        (4, true) => "rad",
        (4, false) => "rad/s",
        _ => "units of x",
    }
}

/// The name of state component `i` of an `n`-state plant.
fn state_name(i: usize, n: usize) -> String {
    if n == 4 {
        ["q1", "q2", "dq1/dt", "dq2/dt"][i.min(3)].to_string()
    } else {
        format!("x{}", i + 1)
    }
}

/// `(rows, cols, size)` of a grid of `n` state panels: one column for a single panel; for an
/// even `n ≥ 4` two rows of `n / 2` (the positions above their rates for a `[q; q̇]` plant,
/// the attitude's angles above its body rates); else two columns. 450 pixels a row, 700 a
/// column.
fn grid(n: usize) -> (usize, usize, (u32, u32)) {
    let cols = match n {
        0 | 1 => 1,
        n if n >= 4 && n.is_multiple_of(2) => n / 2,
        _ => 2,
    };
    let rows = n.div_ceil(cols).max(1);
    let width = if cols == 1 {
        900
    } else {
        700 * u32::try_from(cols).unwrap_or(2)
    };
    (rows, cols, (width, 450 * u32::try_from(rows).unwrap_or(4)))
}

/// Removes `stem.svg` and `stem.png` left in `dir` by an earlier run, so a figure that does not
/// apply to this run (no weights, no buffer) is not mistaken for one of its results.
fn remove_stale(dir: &Path, stem: &str) -> Result<()> {
    for ext in ["svg", "png"] {
        let p = dir.join(format!("{stem}.{ext}"));
        if p.exists() {
            std::fs::remove_file(&p)?;
        }
    }
    Ok(())
}

/// Writes `weights`, `states`, `errors` and `buffer` for one suite. A loop without parameters
/// gets no `weights` figure and a loop without an experience buffer no `buffer` figure.
pub fn suite_figures(
    dir: &Path,
    suite: &str,
    trace: &[TraceRow],
    alpha: &[f64],
    has_buffer: bool,
) -> Result<()> {
    let n = trace.first().map_or(0, |r| r.x.len());
    let nw = trace.first().map_or(0, |r| r.w.len());
    let (rows, cols, size) = grid(n);
    if nw == 0 {
        remove_stale(dir, "weights")?;
    }
    if !has_buffer {
        remove_stale(dir, "buffer")?;
    }
    // weights: W(t), and the learned change W(t) − W(0), which W0 would otherwise hide.
    let w0: Vec<f64> = trace.first().map(|r| r.w.clone()).unwrap_or_default();
    let weight_panel = |title: String, y_label: &str, offset: bool| Panel {
        title,
        x_label: T_LABEL.into(),
        y_label: y_label.into(),
        series: (0..nw)
            .map(|i| {
                let base = if offset { w0[i] } else { 0.0 };
                series(
                    &format!("w{}", i + 1),
                    palette::weight(i),
                    if i < 12 {
                        Stroke::Solid
                    } else {
                        Stroke::Dashed
                    },
                    trace.iter().map(|r| (r.t, r.w[i] - base)).collect(),
                )
            })
            .collect(),
        bands: vec![],
        y_range: None,
        y_counts: false,
    };
    let weights = weight_panel(format!("critic weights Ŵ(t), {suite}"), "W_i [-]", false);
    let change = weight_panel(
        "learned change Ŵ(t) − Ŵ(0)".into(),
        "W_i(t) − W_i(0) [-]",
        true,
    );
    if nw > 0 {
        write_figure(
            dir,
            "weights",
            &Figure {
                title: format!("{suite}: critic weights"),
                rows: 2,
                cols: 1,
                panels: vec![weights, change],
                // Room for a legend line per weight in each panel (a 4-link arm has 36).
                size: (
                    1200,
                    1000.max(2 * (14 * u32::try_from(nw).unwrap_or(0) + 140)),
                ),
            },
        )?;
    }
    // states: the first STATE_WINDOW seconds, where the transient is; the rest is periodic.
    let window: Vec<&TraceRow> = trace
        .iter()
        .filter(|r| r.t <= STATE_WINDOW + 1e-9)
        .collect();
    let states: Vec<Panel> = (0..n)
        .map(|i| Panel {
            title: format!("{} and its reference", state_name(i, n)),
            x_label: T_LABEL.into(),
            y_label: format!("{} [{}]", state_name(i, n), state_unit(i, n)),
            series: vec![
                series(
                    &state_name(i, n),
                    palette::MEASURED,
                    Stroke::Solid,
                    window.iter().map(|r| (r.t, r.x[i])).collect(),
                ),
                series(
                    &format!("{} reference", state_name(i, n)),
                    palette::REFERENCE,
                    Stroke::Dashed,
                    window.iter().map(|r| (r.t, r.xr[i])).collect(),
                ),
            ],
            bands: vec![],
            y_range: None,
            y_counts: false,
        })
        .collect();
    write_figure(
        dir,
        "states",
        &Figure {
            title: format!("{suite}: states against references (first {STATE_WINDOW} s)"),
            rows,
            cols,
            panels: states,
            size,
        },
    )?;
    // errors
    let errors: Vec<Panel> = (0..n)
        .map(|i| Panel {
            title: format!("tracking error e{}", i + 1),
            x_label: T_LABEL.into(),
            y_label: format!("e{} [{}]", i + 1, state_unit(i, n)),
            series: vec![series(
                &format!("e{}", i + 1),
                palette::MEASURED,
                Stroke::Solid,
                trace.iter().map(|r| (r.t, r.e[i])).collect(),
            )],
            bands: vec![funnel_band(trace, alpha, i)],
            y_range: None,
            y_counts: false,
        })
        .collect();
    write_figure(
        dir,
        "errors",
        &Figure {
            title: format!("{suite}: tracking errors and the prescribed funnel"),
            rows,
            cols,
            panels: errors,
            size,
        },
    )?;
    if !has_buffer {
        return Ok(());
    }
    // buffer: the axis holds the stored count too (the buffer may hold more points than N).
    let most = trace
        .iter()
        .map(|r| r.buffer_stored.max(r.buffer_rank))
        .chain(std::iter::once(nw))
        .max()
        .unwrap_or(nw)
        .max(1);
    let rank = Panel {
        title: "experience buffer: stored points and numerical rank of B".into(),
        x_label: T_LABEL.into(),
        y_label: "count [-]".into(),
        series: vec![
            series(
                "stored",
                palette::SECOND,
                Stroke::Dashed,
                trace
                    .iter()
                    .map(|r| (r.t, r.buffer_stored as f64))
                    .collect(),
            ),
            series(
                "rank B",
                palette::MEASURED,
                Stroke::Solid,
                trace.iter().map(|r| (r.t, r.buffer_rank as f64)).collect(),
            ),
            series(
                "required (N)",
                palette::FUNNEL,
                Stroke::Dashed,
                trace.iter().map(|r| (r.t, nw as f64)).collect(),
            ),
        ],
        bands: vec![],
        y_range: Some((0.0, (most as f64) * 1.15 + 1.0)),
        y_counts: true,
    };
    let sigma = Panel {
        title: "smallest singular value of B, log10 (round-off level while rank B < N, SPEC [R6])"
            .into(),
        x_label: T_LABEL.into(),
        y_label: "log10 σ_min(B) [-]".into(),
        // One pixel wide: σ_min at round-off jumps by decades from row to row, and plotters'
        // bitmap backend draws the miter joins of a wider line through such sharp turns as
        // spikes far outside the panel (plotters-rs/plotters#549; the SVG was right).
        series: vec![Series {
            width: 1,
            ..series(
                "log10 σ_min",
                palette::MEASURED,
                Stroke::Solid,
                trace
                    .iter()
                    .map(|r| {
                        (
                            r.t,
                            if r.sigma_min > 0.0 {
                                r.sigma_min.log10()
                            } else {
                                f64::NAN
                            },
                        )
                    })
                    .collect(),
            )
        }],
        bands: vec![],
        y_range: None,
        y_counts: false,
    };
    write_figure(
        dir,
        "buffer",
        &Figure {
            title: format!("{suite}: experience buffer"),
            rows: 2,
            cols: 1,
            panels: vec![rank, sigma],
            size: (1200, 900),
        },
    )?;
    Ok(())
}

/// One controller's error trace for the comparison figures.
pub struct Compared<'a> {
    /// Legend name.
    pub name: String,
    /// Its trace (drawn up to its end, which is its failure time when it failed).
    pub trace: &'a [TraceRow],
}

/// Writes `compare/e1 … e4`: every given controller's `e_i` with the funnel `±alpha_i rho_i`.
pub fn compare_figures(
    dir: &Path,
    prefix: &str,
    compared: &[Compared<'_>],
    alpha: &[f64],
    title: &str,
) -> Result<()> {
    let Some(longest) = compared.iter().max_by_key(|c| c.trace.len()) else {
        return Ok(());
    };
    let n = longest.trace.first().map_or(0, |r| r.e.len());
    for i in 0..n {
        // The funnel is the same for every run: draw it from the longest trace.
        let band = funnel_band(longest.trace, alpha, i);
        let bound_max = band.points.iter().map(|p| p.2).fold(0.0_f64, f64::max);
        // The transient, the first 10 % of the run (where the controllers differ; over the
        // whole run their curves are squeezed into the first tenth of the axis), its y axis
        // fitted to the errors there.
        let t_end = longest.trace.last().map_or(0.0, |r| r.t);
        let t_zoom = 0.1 * t_end;
        let early = |v: &[(f64, f64)]| -> Vec<(f64, f64)> {
            v.iter().copied().filter(|p| p.0 <= t_zoom).collect()
        };
        let early_band = crate::plot::Band {
            points: band
                .points
                .iter()
                .copied()
                .filter(|p| p.0 <= t_zoom)
                .collect(),
            ..band.clone()
        };
        let early_max = compared
            .iter()
            .flat_map(|c| c.trace.iter().filter(|r| r.t <= t_zoom))
            .map(|r| r.e[i].abs())
            .filter(|v| v.is_finite())
            .fold(0.0_f64, f64::max)
            .min(1.5 * bound_max);
        let early_max = if early_max > 0.0 {
            early_max
        } else {
            bound_max
        };
        let panel = Panel {
            title: format!("e{}: {title}", i + 1),
            x_label: T_LABEL.into(),
            y_label: format!("e{} [{}]", i + 1, state_unit(i, n)),
            series: compared
                .iter()
                .enumerate()
                .map(|(k, c)| {
                    // Earlier curves wider, so a curve drawn on top of an identical one
                    // leaves it visible at both edges.
                    let mut s = series(
                        &c.name,
                        palette::CONTROLLERS[k % palette::CONTROLLERS.len()],
                        Stroke::Solid,
                        c.trace.iter().map(|r| (r.t, r.e[i])).collect(),
                    );
                    s.width = (compared.len() - k + 1).clamp(2, 5) as u32;
                    s
                })
                .collect(),
            bands: vec![band],
            // A diverging literal run must not squash the others: clip to 1.5× the funnel.
            y_range: Some((-1.5 * bound_max, 1.5 * bound_max)),
            y_counts: false,
        };
        let zoom = Panel {
            title: format!("e{}: the first {t_zoom:.0} s", i + 1),
            series: panel
                .series
                .iter()
                .map(|s| {
                    let mut z = s.clone();
                    z.points = early(&s.points);
                    z
                })
                .collect(),
            bands: vec![early_band],
            y_range: Some((-1.2 * early_max, 1.2 * early_max)),
            y_counts: false,
            ..panel.clone()
        };
        write_figure(
            dir,
            &format!("{prefix}e{}", i + 1),
            &Figure {
                title: format!("Comparison of the tracking error e{}", i + 1),
                rows: 2,
                cols: 1,
                panels: vec![panel, zoom],
                size: (1200, 1000),
            },
        )?;
    }
    Ok(())
}

/// The figures of every library output, drawn with plotters: what `xtask` installs with
/// [`experiment::figures::install`].
pub struct Plotters;

impl experiment::figures::Figures for Plotters {
    fn suite_figures(
        &self,
        dir: &Path,
        suite: &str,
        trace: &[TraceRow],
        alpha: &[f64],
        has_buffer: bool,
    ) -> Result<()> {
        suite_figures(dir, suite, trace, alpha, has_buffer)
    }

    fn identification(
        &self,
        dir: &Path,
        summary: &control::IdentificationSummary,
        rows: &[control::IdentificationRow],
    ) -> Result<()> {
        identification::figure(dir, summary, rows)
    }

    fn sweep(
        &self,
        dir: &Path,
        results: &[experiment::sweep::RunResult],
        varies: &[experiment::sweep::Vary],
    ) -> Result<Vec<String>> {
        sweep::figures(dir, results, varies)
    }

    fn robustness(&self, dir: &Path, summary: &serde_json::Value, draws: usize) -> Result<()> {
        robustness::figure(dir, summary, draws)
    }

    fn known(&self, dir: &Path, reports: &[experiment::known::CaseReport]) -> Result<()> {
        known::figures(dir, reports)
    }
}

/// Installs [`Plotters`] as the library's renderer (once; later calls change nothing).
pub fn install() {
    experiment::figures::install(Box::new(Plotters));
}
