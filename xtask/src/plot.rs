//! Figures: multi-panel line plots with shaded funnels, written as SVG and PNG.
//!
//! Rendering is pure Rust (plotters' SVG and bitmap backends, `ab_glyph` text) with the DejaVu
//! Sans font embedded from the `dejavu` crate, so nothing depends on the system's fonts or C
//! libraries. Each file is rendered in memory and written to a temporary name in its directory
//! and renamed, so a crash never leaves half a figure. Legends are drawn in a column beside
//! each panel, never over data.

use std::path::Path;
use std::sync::Once;

use anyhow::{Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::FontStyle;

/// Font family name registered with plotters.
const FONT: &str = "sans-serif";

static FONT_ONCE: Once = Once::new();

fn register_font() {
    FONT_ONCE.call_once(|| {
        // The bytes are a valid TrueType font shipped by the `dejavu` crate; a failure here
        // would only mean text is not drawn, never a crash.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular());
        let _ = plotters::style::register_font(FONT, FontStyle::Bold, dejavu::sans::bold());
    });
}

/// How a series is stroked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stroke {
    /// Solid line.
    Solid,
    /// Dashed line (references).
    Dashed,
    /// Solid line with a filled circle at every point (values measured at a few levels, so
    /// the reader sees where they were measured and coinciding lines stay apart).
    Marked,
    /// A hollow circle at every point, no line (a separate measurement, like the robustness
    /// study's noise row).
    Points,
}

/// One named curve.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend text.
    pub name: String,
    /// Colour.
    pub color: RGBColor,
    /// Stroke.
    pub stroke: Stroke,
    /// Points `(t, value)`; non-finite values are skipped.
    pub points: Vec<(f64, f64)>,
    /// Line width in pixels.
    pub width: u32,
}

/// A shaded band `lower(t) <= y <= upper(t)` (the funnel).
#[derive(Debug, Clone)]
pub struct Band {
    /// Legend text.
    pub name: String,
    /// Colour (drawn translucent).
    pub color: RGBColor,
    /// `(t, lower, upper)`.
    pub points: Vec<(f64, f64, f64)>,
}

/// One chart.
#[derive(Debug, Clone)]
pub struct Panel {
    /// Panel title.
    pub title: String,
    /// x-axis label with unit.
    pub x_label: String,
    /// y-axis label with unit.
    pub y_label: String,
    /// Curves.
    pub series: Vec<Series>,
    /// Optional shaded bands, drawn under the curves.
    pub bands: Vec<Band>,
    /// Optional fixed y range; otherwise fitted to the data (and bands).
    pub y_range: Option<(f64, f64)>,
    /// The y values are counts (runs per bin): ticks are labelled at whole numbers only.
    pub y_counts: bool,
}

/// A figure: panels on a grid.
#[derive(Debug, Clone)]
pub struct Figure {
    /// Title on top of the figure.
    pub title: String,
    /// Grid rows.
    pub rows: usize,
    /// Grid columns.
    pub cols: usize,
    /// Panels in row-major order.
    pub panels: Vec<Panel>,
    /// Pixel size of the PNG (the SVG uses the same user units).
    pub size: (u32, u32),
}

/// The palette: one colour per signal, the same in every figure.
pub mod palette {
    use plotters::style::RGBColor;
    /// The learned PP controller / the measured signal.
    pub const MEASURED: RGBColor = RGBColor(31, 119, 180);
    /// The reference.
    pub const REFERENCE: RGBColor = RGBColor(20, 20, 20);
    /// The funnel.
    pub const FUNNEL: RGBColor = RGBColor(214, 39, 40);
    /// Secondary signal.
    pub const SECOND: RGBColor = RGBColor(44, 160, 44);
    /// Controller palette for comparisons, in a fixed order: 13 colours, one per controller
    /// of the comparison (no two of its lines share a colour), none the funnel's red.
    pub const CONTROLLERS: [RGBColor; 13] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
        RGBColor(0, 0, 0),
        RGBColor(0, 0, 128),
        RGBColor(0, 100, 0),
        RGBColor(255, 187, 120),
    ];

    /// A colour per weight index `i` (0-based), distinct for 23 weights.
    pub fn weight(i: usize) -> RGBColor {
        const W: [RGBColor; 12] = [
            RGBColor(31, 119, 180),
            RGBColor(255, 127, 14),
            RGBColor(44, 160, 44),
            RGBColor(214, 39, 40),
            RGBColor(148, 103, 189),
            RGBColor(140, 86, 75),
            RGBColor(227, 119, 194),
            RGBColor(127, 127, 127),
            RGBColor(188, 189, 34),
            RGBColor(23, 190, 207),
            RGBColor(0, 0, 128),
            RGBColor(128, 0, 0),
        ];
        W[i % W.len()]
    }
}

fn finite_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo.is_finite() && hi.is_finite() {
        Some((lo, hi))
    } else {
        None
    }
}

/// The largest axis magnitude drawn; data beyond it is clipped to the edge. plotters loops
/// forever on an infinite range and misbehaves on spans near `f64::MAX` (a funnel bound of
/// `alpha = 1e308`), so every range is brought inside `±AXIS_LIMIT` first.
pub const AXIS_LIMIT: f64 = 1e100;

/// A drawable axis range from any `(lo, hi)`: finite, inside `±AXIS_LIMIT`, increasing and
/// not narrower than round-off of its values (a flat range is widened around its value); a
/// NaN end gives the default `(-1, 1)`.
#[must_use]
pub fn bounded(lo: f64, hi: f64) -> (f64, f64) {
    if lo.is_nan() || hi.is_nan() {
        return (-1.0, 1.0);
    }
    let (lo, hi) = (
        lo.min(hi).clamp(-AXIS_LIMIT, AXIS_LIMIT),
        hi.max(lo).clamp(-AXIS_LIMIT, AXIS_LIMIT),
    );
    if hi - lo <= 1e-9 * lo.abs().max(hi.abs()) || hi - lo < 1e-200 {
        let d = 0.5 * (1e-200_f64).max(lo.abs().max(hi.abs()).min(1.0));
        let d = d.max(1e-9 * lo.abs());
        return (lo - d, hi + d);
    }
    (lo, hi)
}

/// A tick label: up to 6 decimals with trailing zeros trimmed inside `[1e-4, 1e6)`, else
/// scientific. plotters' own float printer overflows an integer on labels far beyond `i64`.
#[must_use]
pub fn axis_label(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 || (1e-4..1e6).contains(&a) {
        let s = format!("{v:.6}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" {
            "0".into()
        } else {
            s.into()
        }
    } else {
        format!("{v:.2e}")
    }
}

/// How a y axis prints its ticks: relative to `offset` (0 unless the range is narrow against
/// its distance from zero) with `decimals` chosen from the range, so that ticks a tenth of the
/// range apart print differently.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct YAxis {
    /// Subtracted from every value before it is drawn (named in the axis label).
    pub offset: f64,
    /// Decimals of a tick label in fixed notation (`None`: [`axis_label`]'s default).
    pub decimals: Option<usize>,
    /// The drawn span: a tick within `1e-9` of it from zero is labelled `0` (a tick computed
    /// as `-1.11e-16` is zero).
    pub span: f64,
}

impl YAxis {
    /// The axis for the range `[lo, hi]` (as drawn, after padding).
    #[must_use]
    pub fn of(lo: f64, hi: f64) -> Self {
        let span = hi - lo;
        let mag = lo.abs().max(hi.abs());
        if !(span.is_finite() && mag.is_finite()) || span <= 0.0 {
            return Self {
                offset: 0.0,
                decimals: None,
                span: 0.0,
            };
        }
        // Ticks are about a tenth of the span apart: enough decimals for that step.
        let decimals = |step: f64| (-step.log10()).ceil().max(0.0) as usize + 1;
        let step = span / 10.0;
        if mag > 1e3 * span {
            // The offset rounded to the tick step's decade, so that it prints shortly.
            let quantum = 10f64.powi(step.log10().floor() as i32 + 1);
            let offset = (0.5 * (lo + hi) / quantum).round() * quantum;
            return Self {
                offset,
                decimals: Some(decimals(step).min(15)),
                span,
            };
        }
        let d = decimals(step);
        // axis_label's 6 decimals suffice unless the step is finer (and the values are in
        // its fixed-notation range).
        Self {
            offset: 0.0,
            decimals: (d > 6 && (1e-4..1e6).contains(&mag)).then_some(d.min(15)),
            span,
        }
    }

    /// The axis description: `label`, and the offset when there is one.
    #[must_use]
    pub fn describe(&self, label: &str) -> String {
        if self.offset == 0.0 {
            label.to_string()
        } else {
            format!("{label} - {}", offset_text(self.offset))
        }
    }

    /// The tick label of `v` (a value already relative to the offset).
    #[must_use]
    pub fn label(&self, v: f64) -> String {
        let v = if v.abs() <= 1e-9 * self.span { 0.0 } else { v };
        match self.decimals {
            None => axis_label(v),
            Some(d) if d <= 9 => {
                let s = format!("{v:.d$}");
                let s = s.trim_end_matches('0').trim_end_matches('.');
                if s == "-0" || s.is_empty() {
                    "0".into()
                } else {
                    s.into()
                }
            }
            Some(_) if v == 0.0 => "0".into(),
            Some(_) => format!("{v:.2e}"),
        }
    }
}

/// The offset of a [`YAxis`] in the fewest digits that name it exactly.
fn offset_text(v: f64) -> String {
    let s = format!("{v}");
    if s.len() <= 14 {
        s
    } else {
        format!("{v:.10e}")
    }
}

fn padded(lo: f64, hi: f64) -> (f64, f64) {
    let (lo, hi) = bounded(lo, hi);
    let span = hi - lo;
    if span <= 1e-12 * (1.0 + lo.abs().max(hi.abs())) {
        let d = 0.5 * (1.0 + lo.abs());
        bounded(lo - d, hi + d)
    } else {
        bounded(lo - 0.05 * span, hi + 0.05 * span)
    }
}

impl Panel {
    fn x_range(&self) -> (f64, f64) {
        let xs = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.0))
            .chain(self.bands.iter().flat_map(|b| b.points.iter().map(|p| p.0)));
        match finite_range(xs) {
            Some((a, b)) if b > a => bounded(a, b),
            Some((a, _)) => bounded(a, a + 1.0),
            None => (0.0, 1.0),
        }
    }

    fn y_range(&self) -> (f64, f64) {
        if let Some((lo, hi)) = self.y_range {
            return bounded(lo, hi);
        }
        let ys = self
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1))
            .chain(
                self.bands
                    .iter()
                    .flat_map(|b| b.points.iter().flat_map(|p| [p.1, p.2])),
            );
        match finite_range(ys) {
            Some((a, b)) => padded(a, b),
            None => (-1.0, 1.0),
        }
    }
}

/// The label of a tick on a count axis: the whole number it is at, or nothing between two
/// (a tick at 0.5 runs names no count).
#[doc(hidden)]
pub fn count_label(v: f64) -> String {
    let r = v.round();
    if (v - r).abs() <= 1e-9 * r.abs().max(1.0) {
        format!("{:.0}", r + 0.0) // + 0.0: -0 prints as 0
    } else {
        String::new()
    }
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, panel: &Panel) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (w, _h) = area.dim_in_pixel();
    let legend_w = (w as f64 * 0.2).clamp(90.0, 190.0) as u32;
    let (chart_area, legend_area) = area.split_horizontally(w.saturating_sub(legend_w));
    let (x0, x1) = panel.x_range();
    let (y0, y1) = panel.y_range();
    // A narrow range far from zero (an estimate that has converged to 0.196002) is drawn
    // relative to an offset named in the axis label, with as many decimals as the ticks need,
    // so that neighbouring tick labels differ.
    let axis = YAxis::of(y0, y1);
    let y_desc = axis.describe(&panel.y_label);
    let (y0, y1) = (y0 - axis.offset, y1 - axis.offset);
    let mut chart = ChartBuilder::on(&chart_area)
        .caption(&panel.title, (FONT, 17))
        .margin(8)
        .margin_right(24)
        .x_label_area_size(38)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| anyhow::anyhow!("building chart `{}`: {e}", panel.title))?;
    chart
        .configure_mesh()
        .x_desc(&panel.x_label)
        .y_desc(&y_desc)
        .x_label_formatter(&|v| axis_label(*v))
        .y_label_formatter(&|v| {
            if panel.y_counts {
                count_label(*v)
            } else {
                axis.label(*v)
            }
        })
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 13))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| anyhow::anyhow!("mesh of `{}`: {e}", panel.title))?;
    // Every point is brought inside the axes: plotters maps a point far outside them to a
    // pixel offset that overflows an i32.
    let clip = |v: f64| (v - axis.offset).clamp(y0, y1);
    let clip_x = |v: f64| v.clamp(x0, x1);
    for band in &panel.bands {
        let fill = band.color.mix(0.12).filled();
        // Upper band edge down to the lower one, as one polygon per contiguous run.
        let pts: Vec<(f64, f64, f64)> = band
            .points
            .iter()
            .copied()
            .filter(|p| p.0.is_finite() && p.1.is_finite() && p.2.is_finite())
            .collect();
        if pts.len() >= 2 {
            let mut poly: Vec<(f64, f64)> = pts.iter().map(|p| (clip_x(p.0), clip(p.2))).collect();
            poly.extend(pts.iter().rev().map(|p| (clip_x(p.0), clip(p.1))));
            chart
                .draw_series(std::iter::once(Polygon::new(poly, fill)))
                .map_err(|e| anyhow::anyhow!("band of `{}`: {e}", panel.title))?;
            let edge = ShapeStyle::from(&band.color.mix(0.8)).stroke_width(1);
            for upper in [true, false] {
                let line = pts
                    .iter()
                    .map(|p| (clip_x(p.0), clip(if upper { p.2 } else { p.1 })));
                chart
                    .draw_series(DashedLineSeries::new(line, 6, 4, edge))
                    .map_err(|e| anyhow::anyhow!("band edge of `{}`: {e}", panel.title))?;
            }
        }
    }
    for s in &panel.series {
        let style = ShapeStyle::from(&s.color).stroke_width(s.width);
        // Split at non-finite values so a gap is a gap, not a line to nowhere.
        let mut run: Vec<(f64, f64)> = Vec::new();
        let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
        for &(x, y) in &s.points {
            if x.is_finite() && y.is_finite() {
                run.push((clip_x(x), clip(y)));
            } else if !run.is_empty() {
                runs.push(std::mem::take(&mut run));
            }
        }
        if !run.is_empty() {
            runs.push(run);
        }
        let radius = s.width + 2;
        for r in runs {
            match s.stroke {
                Stroke::Solid => chart.draw_series(LineSeries::new(r, style)).map(|_| ()),
                Stroke::Dashed => chart
                    .draw_series(DashedLineSeries::new(r, 8, 5, style))
                    .map(|_| ()),
                Stroke::Marked => chart
                    .draw_series(LineSeries::new(r.iter().copied(), style))
                    .map(|_| ())
                    .and_then(|()| {
                        let dots = r.iter().map(|p| Circle::new(*p, radius, s.color.filled()));
                        chart.draw_series(dots).map(|_| ())
                    }),
                Stroke::Points => chart
                    .draw_series(r.iter().map(|p| {
                        Circle::new(*p, radius + 1, ShapeStyle::from(&s.color).stroke_width(2))
                    }))
                    .map(|_| ()),
            }
            .map_err(|e| anyhow::anyhow!("series `{}` of `{}`: {e}", s.name, panel.title))?;
        }
    }
    // Legend column beside the chart.
    let mut y = 40i32;
    let entries: Vec<(String, RGBColor, Option<Stroke>)> = panel
        .bands
        .iter()
        .map(|b| (b.name.clone(), b.color, None))
        .chain(
            panel
                .series
                .iter()
                .map(|s| (s.name.clone(), s.color, Some(s.stroke))),
        )
        .collect();
    let step = if entries.len() > 14 { 14 } else { 18 };
    for (name, color, stroke) in entries {
        match stroke {
            None => legend_area.draw(&PathElement::new(
                vec![(4, y), (24, y)],
                ShapeStyle::from(&color.mix(0.5)).stroke_width(8),
            )),
            Some(Stroke::Solid) => legend_area.draw(&PathElement::new(
                vec![(4, y), (24, y)],
                ShapeStyle::from(&color).stroke_width(3),
            )),
            Some(Stroke::Marked) => legend_area
                .draw(&PathElement::new(
                    vec![(4, y), (24, y)],
                    ShapeStyle::from(&color).stroke_width(2),
                ))
                .and_then(|()| legend_area.draw(&Circle::new((14, y), 4, color.filled()))),
            Some(Stroke::Points) => legend_area.draw(&Circle::new(
                (14, y),
                5,
                ShapeStyle::from(&color).stroke_width(2),
            )),
            Some(Stroke::Dashed) => legend_area
                .draw(&PathElement::new(
                    vec![(4, y), (10, y)],
                    ShapeStyle::from(&color).stroke_width(3),
                ))
                .and_then(|()| {
                    legend_area.draw(&PathElement::new(
                        vec![(15, y), (24, y)],
                        ShapeStyle::from(&color).stroke_width(3),
                    ))
                }),
        }
        .map_err(|e| anyhow::anyhow!("legend: {e}"))?;
        legend_area
            .draw(&Text::new(
                name,
                (28, y - 7),
                (FONT, if step == 14 { 11 } else { 13 }),
            ))
            .map_err(|e| anyhow::anyhow!("legend: {e}"))?;
        y += step;
    }
    Ok(())
}

fn draw_figure<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, fig: &Figure) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)
        .map_err(|e| anyhow::anyhow!("fill: {e}"))?;
    let root = root
        .titled(&fig.title, (FONT, 22))
        .map_err(|e| anyhow::anyhow!("title: {e}"))?;
    let areas = root.split_evenly((fig.rows.max(1), fig.cols.max(1)));
    for (area, panel) in areas.iter().zip(&fig.panels) {
        draw_panel(area, panel)?;
    }
    root.present()
        .map_err(|e| anyhow::anyhow!("present: {e}"))?;
    Ok(())
}

/// Renders a figure with both backends and writes `stem.svg` and `stem.png` in `dir`, each
/// atomically through [`sim::write_bytes_atomic`]: both are drawn in memory first (the PNG
/// encoded with `image`), so a full disk is an I/O error naming the file and no temporary
/// file is left.
fn render(
    dir: &Path,
    stem: &str,
    size: (u32, u32),
    svg: impl FnOnce(DrawingArea<SVGBackend<'_>, Shift>) -> Result<()>,
    png: impl FnOnce(DrawingArea<BitMapBackend<'_>, Shift>) -> Result<()>,
) -> Result<()> {
    register_font();
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut text = String::new();
    svg(SVGBackend::with_string(&mut text, size).into_drawing_area())
        .with_context(|| format!("drawing {stem}.svg"))?;
    sim::write_bytes_atomic(dir.join(format!("{stem}.svg")), text.as_bytes())
        .with_context(|| format!("writing {stem}.svg"))?;
    let (w, h) = size;
    let mut rgb = vec![0u8; w as usize * h as usize * 3];
    png(BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area())
        .with_context(|| format!("drawing {stem}.png"))?;
    let image = image::RgbImage::from_raw(w, h, rgb)
        .with_context(|| format!("{stem}.png: the pixel buffer does not match {w}x{h}"))?;
    let mut bytes = std::io::Cursor::new(Vec::new());
    image
        .write_to(&mut bytes, image::ImageOutputFormat::Png)
        .with_context(|| format!("encoding {stem}.png"))?;
    sim::write_bytes_atomic(dir.join(format!("{stem}.png")), bytes.get_ref())
        .with_context(|| format!("writing {stem}.png"))?;
    Ok(())
}

/// Write `stem.svg` and `stem.png` in `dir`, each atomically.
pub fn write_figure(dir: &Path, stem: &str, fig: &Figure) -> Result<()> {
    render(
        dir,
        stem,
        fig.size,
        |root| draw_figure(root, fig),
        |root| draw_figure(root, fig),
    )
}

/// One bar chart: a value per labelled category (`None` = not comparable, drawn as a gap
/// marked n/a).
#[derive(Debug, Clone)]
pub struct BarPanel {
    /// Panel title.
    pub title: String,
    /// y-axis label with unit.
    pub y_label: String,
    /// `(label, value, colour)` per bar.
    pub bars: Vec<(String, Option<f64>, RGBColor)>,
    /// A horizontal reference line across the panel, `(label, value)` (the optimum `J*` of
    /// the cost panel); `None`: no line.
    pub line: Option<(String, f64)>,
    /// The top of the y axis when the bars reach higher (a zoom: a taller bar is drawn to
    /// the top, its label gives its value); `None`: fitted to the tallest bar.
    pub y_max: Option<f64>,
}

/// The top of a bar panel's y axis: 15 % above the tallest finite bar or the reference line,
/// or above `y_max` when that is lower (a zoom).
#[doc(hidden)]
pub fn bar_top(panel: &BarPanel) -> f64 {
    let top = panel
        .bars
        .iter()
        .filter_map(|b| b.1)
        .filter(|v| v.is_finite())
        .fold(0.0_f64, f64::max);
    let top = panel
        .line
        .as_ref()
        .map(|(_, v)| *v)
        .filter(|v| v.is_finite())
        .map_or(top, |v| top.max(v));
    let top = match panel.y_max.filter(|m| m.is_finite() && *m > 0.0) {
        Some(m) if m < top => m,
        _ => top,
    };
    bounded(0.0, if top > 0.0 { top * 1.15 } else { 1.0 }).1
}

fn draw_bars<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, panel: &BarPanel) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let n = panel.bars.len().max(1);
    let top = bar_top(panel);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 17))
        .margin(10)
        .margin_right(24)
        .x_label_area_size(30)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..n as f64, 0.0..top)
        .map_err(|e| anyhow::anyhow!("bar chart `{}`: {e}", panel.title))?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .disable_x_axis()
        .y_desc(&panel.y_label)
        .y_label_formatter(&|v| axis_label(*v))
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 13))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| anyhow::anyhow!("bar mesh: {e}"))?;
    for (k, (label, value, color)) in panel.bars.iter().enumerate() {
        let x0 = k as f64 + 0.15;
        let x1 = k as f64 + 0.85;
        let (text, h) = match value {
            Some(v) if v.is_finite() => (crate::report::sig(*v), v.clamp(0.0, top)),
            _ => ("n/a".to_string(), 0.0),
        };
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(x0, 0.0), (x1, h)],
                color.mix(0.85).filled(),
            )))
            .map_err(|e| anyhow::anyhow!("bar: {e}"))?;
        chart
            .draw_series(std::iter::once(Text::new(
                text,
                (x0, h + 0.02 * top),
                (FONT, 12),
            )))
            .map_err(|e| anyhow::anyhow!("bar value: {e}"))?;
        chart
            .draw_series(std::iter::once(Text::new(
                label.clone(),
                (x0, -0.0),
                (FONT, 11).into_font().color(&BLACK),
            )))
            .map_err(|e| anyhow::anyhow!("bar label: {e}"))?;
    }
    if let Some((label, v)) = panel.line.as_ref().filter(|(_, v)| v.is_finite()) {
        let style = ShapeStyle::from(&BLACK).stroke_width(2);
        chart
            .draw_series(DashedLineSeries::new(
                [(0.0, *v), (n as f64, *v)],
                8,
                5,
                style,
            ))
            .map_err(|e| anyhow::anyhow!("bar reference line: {e}"))?;
        chart
            .draw_series(std::iter::once(Text::new(
                format!("{label} = {}", crate::report::sig(*v)),
                // At the right end, right-aligned: the bars' value labels start at their
                // left edge, so a label at the left end would cover the first bar's.
                (n as f64 * 0.995, *v + 0.03 * top),
                (FONT, 12)
                    .into_font()
                    .color(&BLACK)
                    .pos(Pos::new(HPos::Right, VPos::Bottom)),
            )))
            .map_err(|e| anyhow::anyhow!("bar reference label: {e}"))?;
    }
    Ok(())
}

/// Write bar charts (one panel per row) as `stem.svg` and `stem.png` in `dir`, atomically.
pub fn write_bars(
    dir: &Path,
    stem: &str,
    title: &str,
    panels: &[BarPanel],
    size: (u32, u32),
) -> Result<()> {
    fn draw<DB: DrawingBackend>(
        root: DrawingArea<DB, Shift>,
        title: &str,
        panels: &[BarPanel],
    ) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)
            .map_err(|e| anyhow::anyhow!("fill: {e}"))?;
        let root = root
            .titled(title, (FONT, 22))
            .map_err(|e| anyhow::anyhow!("title: {e}"))?;
        let areas = root.split_evenly((panels.len().max(1), 1));
        for (area, p) in areas.iter().zip(panels) {
            draw_bars(area, p)?;
        }
        root.present()
            .map_err(|e| anyhow::anyhow!("present: {e}"))?;
        Ok(())
    }
    render(
        dir,
        stem,
        size,
        |root| draw(root, title, panels),
        |root| draw(root, title, panels),
    )
}
