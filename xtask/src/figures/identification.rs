//! The figure `identification` of a run with online identification (SPEC §11).

use std::path::Path;

use anyhow::Result;

use crate::plot::{palette, write_figure, Figure, Panel, Series, Stroke};

/// `identification`: the relative error and `λ_min` over time, then one panel per parameter
/// (estimate against the true value).
///
/// # Errors
/// Rendering and I/O errors.
pub fn figure(
    dir: &Path,
    summary: &control::IdentificationSummary,
    rows: &[control::IdentificationRow],
) -> Result<()> {
    // The estimate converges within seconds: the first 10 s (or the horizon) show it.
    let t_show = rows.last().map_or(1.0, |r| r.t).min(10.0);
    let rows: Vec<&control::IdentificationRow> =
        rows.iter().filter(|r| r.t <= t_show + 1e-9).collect();
    let floor = 1e-12;
    let rel: Vec<(f64, f64)> = rows
        .iter()
        .filter_map(|r| r.rel_error.map(|e| (r.t, e.max(floor).log10())))
        .collect();
    let eig: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| (r.t, r.stack_min_eig.max(floor).log10()))
        .collect();
    let t_end = t_show;
    let line = |name: &str, color, stroke, points| Series {
        name: name.into(),
        color,
        stroke,
        points,
        width: 2,
    };
    let mut panels = vec![
        Panel {
            title: format!(
                "max relative error; below 1 % from {}",
                summary
                    .time_to_1pct_s
                    .map_or("never".to_string(), |t| format!("{t:.2} s"))
            ),
            x_label: "t [s]".into(),
            y_label: "log10 relative error [-]".into(),
            series: vec![
                line("relative error", palette::MEASURED, Stroke::Solid, rel),
                line(
                    "1 %",
                    palette::FUNNEL,
                    Stroke::Dashed,
                    vec![(0.0, -2.0), (t_end, -2.0)],
                ),
            ],
            bands: Vec::new(),
            y_range: None,
            y_counts: false,
        },
        Panel {
            title: format!(
                "stack lambda_min ({} windows at the end)",
                summary.stack_stored
            ),
            x_label: "t [s]".into(),
            y_label: "log10 lambda_min [-]".into(),
            series: vec![line("lambda_min", palette::SECOND, Stroke::Solid, eig)],
            bands: Vec::new(),
            y_range: None,
            y_counts: false,
        },
    ];
    for (i, name) in summary.names.iter().enumerate() {
        let est: Vec<(f64, f64)> = rows.iter().map(|r| (r.t, r.theta[i])).collect();
        let mut series = vec![line("estimate", palette::MEASURED, Stroke::Solid, est)];
        if let Some(tt) = &summary.theta_true {
            series.push(line(
                "true",
                palette::REFERENCE,
                Stroke::Dashed,
                vec![(0.0, tt[i]), (t_end, tt[i])],
            ));
        }
        panels.push(Panel {
            title: format!("{name}: prior {:.4}", summary.theta_initial[i]),
            x_label: "t [s]".into(),
            y_label: format!("{name} [SI]"),
            series,
            bands: Vec::new(),
            y_range: None,
            y_counts: false,
        });
    }
    // Every parameter gets its panel (the paper's arm has 7, a 3-link arm 12): three
    // columns, as many rows as it takes.
    let rows = panels.len().div_ceil(3).max(1);
    write_figure(
        dir,
        "identification",
        &Figure {
            title: format!(
                "Online identification (integral concurrent learning, SPEC §11), first {t_show:.0} s"
            ),
            rows,
            cols: 3,
            panels,
            size: (1500, 70 + 345 * u32::try_from(rows).unwrap_or(3)),
        },
    )?;
    Ok(())
}
