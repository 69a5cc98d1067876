//! The figures of a sweep (and of `gather`): `max_funnel_ratio` (histogram) and
//! `funnel_keeping` (share of runs that keep the funnel against the first varied key).

use std::path::Path;

use anyhow::Result;
use experiment::sweep::{value_text, RunResult, Vary};

use crate::plot::{palette, write_figure, Figure, Panel, Series, Stroke};

/// Draws the sweep's figures into `dir`; returns the stems written (each as `.svg` and `.png`).
pub fn figures(dir: &Path, results: &[RunResult], varies: &[Vary]) -> Result<Vec<String>> {
    let mut written = Vec::new();
    // Histogram of the max funnel ratio as a step series.
    let ratios: Vec<f64> = results
        .iter()
        .filter_map(|r| r.max_funnel_ratio)
        .filter(|v| v.is_finite())
        .collect();
    if !ratios.is_empty() {
        let hi = ratios.iter().copied().fold(1.0_f64, f64::max);
        let bins = 20usize;
        #[allow(clippy::cast_precision_loss)]
        let width = hi / bins as f64;
        let mut counts = vec![0usize; bins];
        for v in &ratios {
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let b = ((v / width).floor() as usize).min(bins - 1);
            counts[b] += 1;
        }
        let mut pts = vec![(0.0, 0.0)];
        for (b, c) in counts.iter().enumerate() {
            #[allow(clippy::cast_precision_loss)]
            let (x0, x1, y) = (b as f64 * width, (b + 1) as f64 * width, *c as f64);
            pts.push((x0, y));
            pts.push((x1, y));
        }
        pts.push((hi, 0.0));
        let limit = vec![
            (1.0, 0.0),
            (1.0, counts.iter().copied().max().unwrap_or(1) as f64),
        ];
        write_figure(
            dir,
            "max_funnel_ratio",
            &Figure {
                title: "Histogram of the max funnel ratio max_t |e_i| / (alpha_i rho_i(t))".into(),
                rows: 1,
                cols: 1,
                panels: vec![Panel {
                    title: format!(
                        "{} runs, {} kept the funnel (a learner stops at a crossing, so a run that crossed sits just below 1)",
                        ratios.len(),
                        results.iter().filter(|r| r.keeps_funnel()).count()
                    ),
                    x_label: "max funnel ratio [-]".into(),
                    y_label: "runs [-]".into(),
                    series: vec![
                        Series {
                            name: "runs per bin".into(),
                            color: palette::MEASURED,
                            stroke: Stroke::Solid,
                            points: pts,
                            width: 2,
                        },
                        Series {
                            name: "funnel bound (ratio 1)".into(),
                            color: palette::FUNNEL,
                            stroke: Stroke::Dashed,
                            points: limit,
                            width: 2,
                        },
                    ],
                    bands: Vec::new(),
                    y_range: None,
                    y_counts: true,
                }],
                size: (1000, 600),
            },
        )?;
        written.push("max_funnel_ratio".to_string());
    }
    // Funnel-keeping rate against the first varied key (numeric values only).
    if let Some(v) = varies.first() {
        let mut pts: Vec<(f64, f64)> = Vec::new();
        for value in &v.values {
            let text = value_text(value);
            let Ok(x) = text.parse::<f64>() else { continue };
            let group: Vec<&RunResult> = results
                .iter()
                .filter(|r| r.varied.first().is_some_and(|(_, s)| *s == text))
                .collect();
            if group.is_empty() {
                continue;
            }
            #[allow(clippy::cast_precision_loss)]
            let rate =
                group.iter().filter(|r| r.keeps_funnel()).count() as f64 / group.len() as f64;
            pts.push((x, rate));
        }
        if !pts.is_empty() {
            write_figure(
                dir,
                "funnel_keeping",
                &Figure {
                    title: format!("Share of runs that keep the funnel against {}", v.key),
                    rows: 1,
                    cols: 1,
                    panels: vec![Panel {
                        title: format!("{} runs", results.len()),
                        x_label: format!("{} [unit of the key]", v.key),
                        y_label: "funnel-keeping rate [-]".into(),
                        series: vec![Series {
                            name: "kept the funnel".into(),
                            color: palette::MEASURED,
                            stroke: Stroke::Solid,
                            points: pts,
                            width: 2,
                        }],
                        bands: Vec::new(),
                        y_range: Some((-0.05, 1.05)),
                        y_counts: false,
                    }],
                    size: (1000, 600),
                },
            )?;
            written.push("funnel_keeping".to_string());
        }
    }
    Ok(written)
}
