//! The figures `weights` and `convergence` of the known-answer suite (SPEC §8).

use std::path::Path;

use anyhow::Result;
use critic::Replay;
use experiment::known::{reading_name, CaseReport, KnownAnswerCase, READINGS};
use experiment::sig;

use crate::plot::{palette, write_figure, Figure, Panel, Series, Stroke};

/// Writes `weights` (learned weights against W* per case and reading) and `convergence` (the
/// relative weight error over time).
///
/// # Errors
/// Rendering and I/O errors.
pub fn figures(dir: &Path, reports: &[CaseReport]) -> Result<()> {
    // Figures: weights against W* per case and reading; relative error over time.
    let panels: Vec<Panel> = reports
        .iter()
        .map(|CaseReport { case, report: rep }| Panel {
            title: format!(
                "{} ({}), rel. error {}",
                case.name(),
                reading_name(rep.replay),
                sig(rep.rel_error)
            ),
            x_label: "t [s]".into(),
            y_label: "W_i [-]".into(),
            series: (0..rep.w_star.len())
                .flat_map(|i| {
                    let t_end = rep.horizon;
                    [
                        Series {
                            name: format!("w{}", i + 1),
                            color: palette::weight(i),
                            stroke: Stroke::Solid,
                            points: rep.samples.iter().map(|(t, w)| (*t, w[i])).collect(),
                            width: 2,
                        },
                        Series {
                            name: format!("w{}*", i + 1),
                            color: palette::weight(i),
                            stroke: Stroke::Dashed,
                            points: vec![(0.0, rep.w_star[i]), (t_end, rep.w_star[i])],
                            width: 1,
                        },
                    ]
                })
                .collect(),
            bands: vec![],
            y_range: None,
            y_counts: false,
        })
        .collect();
    write_figure(
        dir,
        "weights",
        &Figure {
            title: "known-lqr: learned weights (solid) against W* from the CARE (dashed)".into(),
            rows: KnownAnswerCase::ALL.len(),
            cols: READINGS.len(),
            panels,
            size: (1500, 1300),
        },
    )?;
    let err_series: Vec<Series> = reports
        .iter()
        .enumerate()
        .map(|(k, CaseReport { case, report: rep })| {
            let norm = rep.w_star.iter().map(|x| x * x).sum::<f64>().sqrt();
            Series {
                name: format!("{} {}", case.name(), reading_name(rep.replay)),
                color: palette::CONTROLLERS[(k / 2) % palette::CONTROLLERS.len()],
                stroke: if rep.replay == Replay::Reevaluated {
                    Stroke::Solid
                } else {
                    Stroke::Dashed
                },
                points: rep
                    .samples
                    .iter()
                    .map(|(t, w)| {
                        let e = w
                            .iter()
                            .zip(&rep.w_star)
                            .map(|(a, b)| (a - b) * (a - b))
                            .sum::<f64>()
                            .sqrt()
                            / norm;
                        (*t, if e > 0.0 { e.log10() } else { f64::NAN })
                    })
                    .collect(),
                width: 2,
            }
        })
        .collect();
    write_figure(
        dir,
        "convergence",
        &Figure {
            title: "known-lqr: relative weight error |W(t) − W*| / |W*| (log10)".into(),
            rows: 1,
            cols: 1,
            panels: vec![Panel {
                title: "solid: re-evaluated replay; dashed: frozen replay".into(),
                x_label: "t [s]".into(),
                y_label: "log10 relative error [-]".into(),
                series: err_series,
                bands: vec![],
                y_range: None,
                y_counts: false,
            }],
            size: (1200, 650),
        },
    )?;
    Ok(())
}
