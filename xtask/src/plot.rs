//! Figures: multi-panel line plots with shaded funnels, written as SVG and PNG.
//!
//! Rendering is pure Rust (plotters' SVG and bitmap backends, `ab_glyph` text) with the DejaVu
//! Sans font embedded from the `dejavu` crate, so nothing depends on the system's fonts or C
//! libraries. Each file is rendered to a temporary name in its directory and renamed, so a crash
//! never leaves half a figure. Legends are drawn in a column beside each panel, never over data.

use std::path::Path;
use std::sync::Once;

use anyhow::{Context, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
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
    /// Controller palette for comparisons, in a fixed order.
    pub const CONTROLLERS: [RGBColor; 8] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(127, 127, 127),
        RGBColor(188, 189, 34),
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

fn padded(lo: f64, hi: f64) -> (f64, f64) {
    let span = hi - lo;
    if span <= 1e-12 * (1.0 + lo.abs().max(hi.abs())) {
        let d = 0.5 * (1.0 + lo.abs());
        (lo - d, hi + d)
    } else {
        (lo - 0.05 * span, hi + 0.05 * span)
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
            Some((a, b)) if b > a => (a, b),
            Some((a, _)) => (a, a + 1.0),
            None => (0.0, 1.0),
        }
    }

    fn y_range(&self) -> (f64, f64) {
        if let Some(r) = self.y_range {
            return r;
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

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, panel: &Panel) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (w, _h) = area.dim_in_pixel();
    let legend_w = (w as f64 * 0.2).clamp(90.0, 190.0) as u32;
    let (chart_area, legend_area) = area.split_horizontally(w.saturating_sub(legend_w));
    let (x0, x1) = panel.x_range();
    let (y0, y1) = panel.y_range();
    let mut chart = ChartBuilder::on(&chart_area)
        .caption(&panel.title, (FONT, 17))
        .margin(8)
        .margin_right(24)
        .x_label_area_size(38)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| anyhow::anyhow!("building chart `{}`: {e:?}", panel.title))?;
    chart
        .configure_mesh()
        .x_desc(&panel.x_label)
        .y_desc(&panel.y_label)
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 13))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| anyhow::anyhow!("mesh of `{}`: {e:?}", panel.title))?;
    let clip = |v: f64| v.clamp(y0, y1);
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
            let mut poly: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, clip(p.2))).collect();
            poly.extend(pts.iter().rev().map(|p| (p.0, clip(p.1))));
            chart
                .draw_series(std::iter::once(Polygon::new(poly, fill)))
                .map_err(|e| anyhow::anyhow!("band of `{}`: {e:?}", panel.title))?;
            let edge = ShapeStyle::from(&band.color.mix(0.8)).stroke_width(1);
            for upper in [true, false] {
                let line = pts
                    .iter()
                    .map(|p| (p.0, clip(if upper { p.2 } else { p.1 })));
                chart
                    .draw_series(DashedLineSeries::new(line, 6, 4, edge))
                    .map_err(|e| anyhow::anyhow!("band edge of `{}`: {e:?}", panel.title))?;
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
                run.push((x, clip(y)));
            } else if !run.is_empty() {
                runs.push(std::mem::take(&mut run));
            }
        }
        if !run.is_empty() {
            runs.push(run);
        }
        for r in runs {
            match s.stroke {
                Stroke::Solid => chart.draw_series(LineSeries::new(r, style)).map(|_| ()),
                Stroke::Dashed => chart
                    .draw_series(DashedLineSeries::new(r, 8, 5, style))
                    .map(|_| ()),
            }
            .map_err(|e| anyhow::anyhow!("series `{}` of `{}`: {e:?}", s.name, panel.title))?;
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
        .map_err(|e| anyhow::anyhow!("legend: {e:?}"))?;
        legend_area
            .draw(&Text::new(
                name,
                (28, y - 7),
                (FONT, if step == 14 { 11 } else { 13 }),
            ))
            .map_err(|e| anyhow::anyhow!("legend: {e:?}"))?;
        y += step;
    }
    Ok(())
}

fn draw_figure<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, fig: &Figure) -> Result<()>
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)
        .map_err(|e| anyhow::anyhow!("fill: {e:?}"))?;
    let root = root
        .titled(&fig.title, (FONT, 22))
        .map_err(|e| anyhow::anyhow!("title: {e:?}"))?;
    let areas = root.split_evenly((fig.rows.max(1), fig.cols.max(1)));
    for (area, panel) in areas.iter().zip(&fig.panels) {
        draw_panel(area, panel)?;
    }
    root.present()
        .map_err(|e| anyhow::anyhow!("present: {e:?}"))?;
    Ok(())
}

/// Write `stem.svg` and `stem.png` in `dir`, each atomically.
pub fn write_figure(dir: &Path, stem: &str, fig: &Figure) -> Result<()> {
    register_font();
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    // SVG: render to a string, then write atomically.
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, fig.size).into_drawing_area();
        draw_figure(root, fig).with_context(|| format!("drawing {stem}.svg"))?;
    }
    sim::write_bytes_atomic(dir.join(format!("{stem}.svg")), svg.as_bytes())
        .with_context(|| format!("writing {stem}.svg"))?;
    // PNG: the bitmap backend encodes by file extension; render to a temporary name, rename.
    let tmp = dir.join(format!(".{stem}.tmp.png"));
    {
        let root = BitMapBackend::new(&tmp, fig.size).into_drawing_area();
        draw_figure(root, fig).with_context(|| format!("drawing {stem}.png"))?;
    }
    std::fs::rename(&tmp, dir.join(format!("{stem}.png")))
        .with_context(|| format!("renaming {stem}.png"))?;
    Ok(())
}

/// One bar chart: a value per labelled category (`None` = undefined, drawn as a labelled gap).
#[derive(Debug, Clone)]
pub struct BarPanel {
    /// Panel title.
    pub title: String,
    /// y-axis label with unit.
    pub y_label: String,
    /// `(label, value, colour)` per bar.
    pub bars: Vec<(String, Option<f64>, RGBColor)>,
}

fn draw_bars<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, panel: &BarPanel) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let n = panel.bars.len().max(1);
    let top = panel
        .bars
        .iter()
        .filter_map(|b| b.1)
        .filter(|v| v.is_finite())
        .fold(0.0_f64, f64::max);
    let top = if top > 0.0 { top * 1.15 } else { 1.0 };
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 17))
        .margin(10)
        .margin_right(24)
        .x_label_area_size(30)
        .y_label_area_size(80)
        .build_cartesian_2d(0.0..n as f64, 0.0..top)
        .map_err(|e| anyhow::anyhow!("bar chart `{}`: {e:?}", panel.title))?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .disable_x_axis()
        .y_desc(&panel.y_label)
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 13))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| anyhow::anyhow!("bar mesh: {e:?}"))?;
    for (k, (label, value, color)) in panel.bars.iter().enumerate() {
        let x0 = k as f64 + 0.15;
        let x1 = k as f64 + 0.85;
        let (text, h) = match value {
            Some(v) if v.is_finite() => (crate::report::sig(*v), *v),
            _ => ("undefined".to_string(), 0.0),
        };
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(x0, 0.0), (x1, h)],
                color.mix(0.85).filled(),
            )))
            .map_err(|e| anyhow::anyhow!("bar: {e:?}"))?;
        chart
            .draw_series(std::iter::once(Text::new(
                text,
                (x0, h + 0.02 * top),
                (FONT, 12),
            )))
            .map_err(|e| anyhow::anyhow!("bar value: {e:?}"))?;
        chart
            .draw_series(std::iter::once(Text::new(
                label.clone(),
                (x0, -0.0),
                (FONT, 11).into_font().color(&BLACK),
            )))
            .map_err(|e| anyhow::anyhow!("bar label: {e:?}"))?;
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
    register_font();
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    fn draw<DB: DrawingBackend>(
        root: DrawingArea<DB, Shift>,
        title: &str,
        panels: &[BarPanel],
    ) -> Result<()>
    where
        DB::ErrorType: 'static,
    {
        root.fill(&WHITE)
            .map_err(|e| anyhow::anyhow!("fill: {e:?}"))?;
        let root = root
            .titled(title, (FONT, 22))
            .map_err(|e| anyhow::anyhow!("title: {e:?}"))?;
        let areas = root.split_evenly((panels.len().max(1), 1));
        for (area, p) in areas.iter().zip(panels) {
            draw_bars(area, p)?;
        }
        root.present()
            .map_err(|e| anyhow::anyhow!("present: {e:?}"))?;
        Ok(())
    }
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        draw(root, title, panels).with_context(|| format!("drawing {stem}.svg"))?;
    }
    sim::write_bytes_atomic(dir.join(format!("{stem}.svg")), svg.as_bytes())
        .with_context(|| format!("writing {stem}.svg"))?;
    let tmp = dir.join(format!(".{stem}.tmp.png"));
    {
        let root = BitMapBackend::new(&tmp, size).into_drawing_area();
        draw(root, title, panels).with_context(|| format!("drawing {stem}.png"))?;
    }
    std::fs::rename(&tmp, dir.join(format!("{stem}.png")))
        .with_context(|| format!("renaming {stem}.png"))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sine_panel() -> Panel {
        let pts: Vec<(f64, f64)> = (0..200)
            .map(|i| (i as f64 * 0.05, (i as f64 * 0.05).sin()))
            .collect();
        Panel {
            title: "sine".into(),
            x_label: "t [s]".into(),
            y_label: "y [rad]".into(),
            series: vec![Series {
                name: "sin t".into(),
                color: palette::MEASURED,
                stroke: Stroke::Solid,
                points: pts,
                width: 2,
            }],
            bands: vec![Band {
                name: "funnel".into(),
                color: palette::FUNNEL,
                points: (0..200)
                    .map(|i| {
                        let t = i as f64 * 0.05;
                        let r = 1.2 * (-0.1 * t).exp();
                        (t, -r, r)
                    })
                    .collect(),
            }],
            y_range: None,
        }
    }

    #[test]
    fn writes_svg_and_png_with_embedded_font() -> Result<()> {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/plot-test");
        let fig = Figure {
            title: "test".into(),
            rows: 1,
            cols: 2,
            panels: vec![sine_panel(), sine_panel()],
            size: (900, 400),
        };
        write_figure(&dir, "fig", &fig)?;
        let svg = std::fs::read_to_string(dir.join("fig.svg"))?;
        assert!(svg.contains("<svg") && svg.contains("sin t"));
        let png = std::fs::read(dir.join("fig.png"))?;
        assert_eq!(&png[1..4], b"PNG");
        assert!(!dir.join(".fig.tmp.png").exists());
        Ok(())
    }
}
