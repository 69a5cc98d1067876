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

#[cfg(test)]
mod tests {
    use std::path::{Path, PathBuf};

    use experiment::progress::ProgressBar;
    use experiment::sweep::{sweep, Args, Summary};

    /// A sweep with hidden progress and the plotters renderer installed.
    fn run_sweep(args: &Args) -> anyhow::Result<(Summary, PathBuf)> {
        crate::figures::install();
        sweep(args, &ProgressBar::hidden(), &ProgressBar::hidden())
    }

    #[test]
    fn a_small_sweep_writes_its_figures() {
        let dir = std::env::temp_dir().join(format!("xtask-sweep-fig-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let args = Args {
            scenario: "pp".into(),
            vary: vec!["controller.law.k_c=5:10:2".into()],
            monte_carlo: None,
            seed: 1,
            horizon: Some(0.2),
            set: Vec::new(),
            out: Some(dir.clone()),
            emit: None,
        };
        let (s, _) = run_sweep(&args).expect("runs");
        assert_eq!(s.runs, 2);
        assert!(dir.join("max_funnel_ratio.svg").exists());
        assert!(dir.join("funnel_keeping.png").exists());
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// No `NaN` or `inf` in any file a sweep writes, whatever a run did.
    fn assert_no_nonfinite(dir: &Path) {
        for e in std::fs::read_dir(dir).expect("written").flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            // The marker holds names (the folder's own, here `…-nan-…`), not numbers.
            if name.ends_with(".png") || name == experiment::output::MARKER {
                continue;
            }
            let text = std::fs::read_to_string(e.path()).expect("text");
            let bad = text
                .split(|c: char| !c.is_ascii_alphanumeric())
                .find(|w| matches!(w.to_ascii_lowercase().as_str(), "nan" | "inf" | "infinity"));
            assert!(bad.is_none(), "{name} contains {bad:?}:\n{text}");
        }
    }

    /// Issue 14 item 12: a draw with a huge x0 wrote `t_end_s = NaN` to sweep.csv and
    /// "median -inf", "NaN s" to SUMMARY.md, and SUMMARY.md listed a figure never written.
    #[test]
    fn runs_that_end_at_their_start_write_no_nan_and_no_missing_figure() {
        let dir = std::env::temp_dir().join(format!("xtask-sweep-nan-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let args = Args {
            scenario: "pp".into(),
            vary: vec!["run.x0.3=1e300,1e10".into()],
            monte_carlo: None,
            seed: 1,
            horizon: Some(0.02),
            set: Vec::new(),
            out: Some(dir.clone()),
            emit: None,
        };
        let (s, _) = run_sweep(&args).expect("runs");
        assert_eq!(s.kept_funnel, 0);
        // No run has a sample: no histogram; the keeping rate (0 at both values) is drawn.
        assert_eq!(s.figures, vec!["funnel_keeping"]);
        assert!(!dir.join("max_funnel_ratio.svg").exists());
        assert_no_nonfinite(&dir);
        let md = std::fs::read_to_string(dir.join("SUMMARY.md")).expect("written");
        assert!(md.contains("figures: `funnel_keeping`."), "{md}");
        assert!(md.contains("run.x0.3 = 1e300"), "{md}");
        let csv = std::fs::read_to_string(dir.join("sweep.csv")).expect("written");
        assert!(
            csv.lines().skip(1).all(|l| l.contains(",0,")),
            "t_end_s = 0: {csv}"
        );
        // With one run that completes, both figures are written and listed.
        let args = Args {
            vary: vec!["run.x0.3=1e300,0".into()],
            ..args
        };
        let (s, _) = run_sweep(&args).expect("runs");
        assert_eq!(s.figures, vec!["max_funnel_ratio", "funnel_keeping"]);
        assert_no_nonfinite(&dir);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
