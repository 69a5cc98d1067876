//! The figure `robustness` of the robustness study (SPEC §11).

use std::path::Path;

use anyhow::Result;
use experiment::robustness::{CONTROLLERS, LEVELS, NOISE_ROW};
use serde_json::Value;

use crate::plot::{palette, write_figure, Band, Figure, Panel, Series, Stroke};

/// `robustness`: per controller, the share of draws that kept the funnel and the median time
/// it was lost, against the error level; per learned controller its regret (cost over its
/// known-model twin's) as the median with the interquartile band, so a second mode shows, and the
/// median of its true-problem regret (`true_regret`, dashed); no regret panel when no learned
/// controller was run.
///
/// Every measured level is a marker; the controllers are set side by side around each level
/// (a small horizontal offset each), so that several at 0 or at 1 stay visible; the noise row
/// (its level, with measurement noise) is a hollow circle at its level.
///
/// # Errors
/// Rendering and I/O errors.
pub fn figure(dir: &Path, summary: &Value, draws: usize) -> Result<()> {
    let mut kept_series = Vec::new();
    let mut fv_series = Vec::new();
    let mut regret_series = Vec::new();
    let mut regret_bands = Vec::new();
    let present: Vec<usize> = (0..CONTROLLERS.len())
        .filter(|i| !summary["controllers"][CONTROLLERS[*i]].is_null())
        .collect();
    #[allow(clippy::cast_precision_loss)]
    let share = |k: &Value| k.as_f64().map(|k| k / draws.max(1) as f64);
    for (j, &i) in present.iter().enumerate() {
        let c = &CONTROLLERS[i];
        let entry = &summary["controllers"][*c];
        let color = palette::CONTROLLERS[i % palette::CONTROLLERS.len()];
        // Side by side around each level: 0.7 percentage points apart.
        #[allow(clippy::cast_precision_loss)]
        let dx = 0.7 * (j as f64 - 0.5 * (present.len() as f64 - 1.0));
        let at = |l: f64| l * 100.0 + dx;
        // A study without its noise row (`--robustness-level`) draws no hollow marker for it.
        let noise_run = summary["noise_row_run"].as_bool() != Some(false);
        let noise = &entry["noise_row"];
        let noise_at = at(NOISE_ROW.0);
        let pts: Vec<(f64, f64)> = LEVELS
            .iter()
            .zip(entry["kept"].as_array().into_iter().flatten())
            .filter_map(|(l, k)| share(k).map(|f| (at(*l), f)))
            .collect();
        let fv: Vec<(f64, f64)> = LEVELS
            .iter()
            .zip(
                entry["median_first_violation_s"]
                    .as_array()
                    .into_iter()
                    .flatten(),
            )
            .filter_map(|(l, v)| v.as_f64().map(|t| (at(*l), t)))
            .collect();
        let marked = |name: String, points| Series {
            name,
            color,
            stroke: Stroke::Marked,
            points,
            width: 2,
        };
        let hollow = |name: String, points| Series {
            name,
            color,
            stroke: Stroke::Points,
            points,
            width: 2,
        };
        let noise_name = format!("{c}, noise {:.0e}", NOISE_ROW.1);
        kept_series.push(marked((*c).into(), pts));
        let hollow = |name: String, points: Vec<(f64, f64)>| {
            noise_run.then(|| hollow(name, points)).into_iter()
        };
        kept_series.extend(hollow(
            noise_name.clone(),
            share(&noise["kept"])
                .map(|f| (noise_at, f))
                .into_iter()
                .collect(),
        ));
        fv_series.push(marked((*c).into(), fv));
        fv_series.extend(hollow(
            noise_name.clone(),
            noise["median_first_violation_s"]
                .as_f64()
                .map(|t| (noise_at, t))
                .into_iter()
                .collect(),
        ));
        let quartiles: Vec<(f64, [f64; 3])> = LEVELS
            .iter()
            .zip(entry["regret_quartiles"].as_array().into_iter().flatten())
            .filter_map(|(l, q)| {
                let q: Vec<f64> = q.as_array()?.iter().filter_map(Value::as_f64).collect();
                (q.len() == 3).then(|| (at(*l), [q[0], q[1], q[2]]))
            })
            .collect();
        let true_medians: Vec<(f64, f64)> = LEVELS
            .iter()
            .zip(
                entry["true_regret_quartiles"]
                    .as_array()
                    .into_iter()
                    .flatten(),
            )
            .filter_map(|(l, q)| q.get(1).and_then(Value::as_f64).map(|m| (at(*l), m)))
            .collect();
        if !true_medians.is_empty() {
            regret_series.push(Series {
                name: format!("{c} (true, median)"),
                color,
                stroke: Stroke::Dashed,
                points: true_medians,
                width: 2,
            });
        }
        if !quartiles.is_empty() {
            regret_series.push(marked(
                format!("{c} (median)"),
                quartiles.iter().map(|(l, q)| (*l, q[1])).collect(),
            ));
            regret_series.extend(hollow(
                format!("{noise_name} (median)"),
                noise["regret_quartiles"]
                    .get(1)
                    .and_then(Value::as_f64)
                    .map(|r| (noise_at, r))
                    .into_iter()
                    .collect(),
            ));
            regret_bands.push(Band {
                name: format!("{c} (q1-q3)"),
                color,
                points: quartiles.iter().map(|(l, q)| (*l, q[0], q[2])).collect(),
            });
        }
    }
    let bound = summary["regret_bound"].as_f64().unwrap_or(1.2);
    // The regret bound's line spans the levels that ran (`levels_run`; all of them in an
    // older summary) and the noise row's level when it ran, so that a study of some rows
    // keeps the other panels' range and a noise-only study still shows the bound.
    let mut levels_run: Vec<f64> = summary["levels_run"].as_array().map_or_else(
        || LEVELS.to_vec(),
        |a| a.iter().filter_map(Value::as_f64).collect(),
    );
    if summary["noise_row_run"].as_bool() != Some(false) {
        levels_run.push(NOISE_ROW.0);
    }
    levels_run.sort_by(f64::total_cmp);
    levels_run.dedup();
    if !regret_series.is_empty() {
        regret_series.push(Series {
            name: format!("regret {bound}"),
            color: palette::REFERENCE,
            stroke: Stroke::Dashed,
            points: levels_run.iter().map(|l| (l * 100.0, bound)).collect(),
            width: 1,
        });
    }
    let mut panels = vec![
        Panel {
            title: "share of draws that kept the full-state funnel over 100 s".into(),
            x_label: "plant parameter error level L [%]".into(),
            y_label: "kept [-]".into(),
            series: kept_series,
            bands: Vec::new(),
            y_range: Some((-0.05, 1.05)),
            y_counts: false,
        },
        Panel {
            title: "median time the funnel was lost (draws that lost it)".into(),
            x_label: "plant parameter error level L [%]".into(),
            y_label: "t [s]".into(),
            series: fv_series,
            bands: Vec::new(),
            y_range: Some((0.0, 105.0)),
            y_counts: false,
        },
    ];
    // The regret panel only when a learned controller was run: an empty panel reads as a
    // regret that was measured and is missing.
    if !regret_series.is_empty() {
        panels.push(Panel {
            title: "regret (kept draws): cost / known-model twin's; dashed: true-problem regret"
                .into(),
            x_label: "plant parameter error level L [%]".into(),
            y_label: "regret [-]".into(),
            series: regret_series,
            bands: regret_bands,
            y_range: None,
            y_counts: false,
        });
    }
    let rows = panels.len();
    write_figure(
        dir,
        "robustness",
        &Figure {
            title: format!(
                "Funnel keeping under plant error ({draws} draws per level, models nominal; hollow: ±{:.0} % with noise {:.0e})",
                100.0 * NOISE_ROW.0,
                NOISE_ROW.1
            ),
            rows,
            cols: 1,
            panels,
            size: (1100, if rows == 3 { 1300 } else { 900 }),
        },
    )
}
