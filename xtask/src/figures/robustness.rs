//! The figure `robustness` of the robustness study (SPEC §11).

use std::path::Path;

use anyhow::Result;
use experiment::robustness::{CONTROLLERS, LEVELS};
use serde_json::Value;

use crate::plot::{palette, write_figure, Band, Figure, Panel, Series, Stroke};

/// `robustness`: per controller, the share of draws that kept the funnel and the median time
/// it was lost, against the error level; per learned controller its regret (cost over its
/// known-model twin's) as the median with the interquartile band, so a second mode shows.
///
/// # Errors
/// Rendering and I/O errors.
pub fn figure(dir: &Path, summary: &Value, draws: usize) -> Result<()> {
    let mut kept_series = Vec::new();
    let mut fv_series = Vec::new();
    let mut regret_series = Vec::new();
    let mut regret_bands = Vec::new();
    for (i, c) in CONTROLLERS.iter().enumerate() {
        let entry = &summary["controllers"][*c];
        if entry.is_null() {
            continue;
        }
        let color = palette::CONTROLLERS[i % palette::CONTROLLERS.len()];
        let pts: Vec<(f64, f64)> = LEVELS
            .iter()
            .zip(entry["kept"].as_array().into_iter().flatten())
            .map(|(l, k)| {
                #[allow(clippy::cast_precision_loss)]
                let f = k.as_f64().unwrap_or(0.0) / draws.max(1) as f64;
                (l * 100.0, f)
            })
            .collect();
        let fv: Vec<(f64, f64)> = LEVELS
            .iter()
            .zip(
                entry["median_first_violation_s"]
                    .as_array()
                    .into_iter()
                    .flatten(),
            )
            .filter_map(|(l, v)| v.as_f64().map(|t| (l * 100.0, t)))
            .collect();
        // Earlier controllers are drawn wider, so that coinciding lines (several at 0 or 1)
        // all stay visible.
        #[allow(clippy::cast_possible_truncation)]
        let width = (2 * (CONTROLLERS.len() - i) + 1) as u32;
        kept_series.push(Series {
            name: (*c).into(),
            color,
            stroke: Stroke::Solid,
            points: pts,
            width,
        });
        fv_series.push(Series {
            name: (*c).into(),
            color,
            stroke: Stroke::Solid,
            points: fv,
            width,
        });
        let quartiles: Vec<(f64, [f64; 3])> = LEVELS
            .iter()
            .zip(entry["regret_quartiles"].as_array().into_iter().flatten())
            .filter_map(|(l, q)| {
                let q: Vec<f64> = q.as_array()?.iter().filter_map(Value::as_f64).collect();
                (q.len() == 3).then(|| (l * 100.0, [q[0], q[1], q[2]]))
            })
            .collect();
        if !quartiles.is_empty() {
            regret_series.push(Series {
                name: format!("{c} (median)"),
                color,
                stroke: Stroke::Solid,
                points: quartiles.iter().map(|(l, q)| (*l, q[1])).collect(),
                width: 2,
            });
            regret_bands.push(Band {
                name: format!("{c} (q1-q3)"),
                color,
                points: quartiles.iter().map(|(l, q)| (*l, q[0], q[2])).collect(),
            });
        }
    }
    let bound = summary["regret_bound"].as_f64().unwrap_or(1.2);
    if !regret_series.is_empty() {
        regret_series.push(Series {
            name: format!("regret {bound}"),
            color: palette::REFERENCE,
            stroke: Stroke::Dashed,
            points: LEVELS.iter().map(|l| (l * 100.0, bound)).collect(),
            width: 1,
        });
    }
    write_figure(
        dir,
        "robustness",
        &Figure {
            title: format!(
                "Funnel keeping under plant error ({draws} draws per level, models nominal)"
            ),
            rows: 3,
            cols: 1,
            panels: vec![
                Panel {
                    title: "share of draws that kept the full-state funnel over 100 s".into(),
                    x_label: "plant parameter error level L [%]".into(),
                    y_label: "kept [-]".into(),
                    series: kept_series,
                    bands: Vec::new(),
                    y_range: Some((-0.05, 1.05)),
                },
                Panel {
                    title: "median time the funnel was lost (draws that lost it)".into(),
                    x_label: "plant parameter error level L [%]".into(),
                    y_label: "t [s]".into(),
                    series: fv_series,
                    bands: Vec::new(),
                    y_range: Some((0.0, 105.0)),
                },
                Panel {
                    title: "regret of the learned controllers: cost / known-model twin's cost (kept draws)".into(),
                    x_label: "plant parameter error level L [%]".into(),
                    y_label: "regret [-]".into(),
                    series: regret_series,
                    bands: regret_bands,
                    y_range: None,
                },
            ],
            size: (1100, 1300),
        },
    )
}
