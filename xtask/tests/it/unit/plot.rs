use anyhow::Result;
use std::path::Path;
use xtask::plot::*;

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
        y_counts: false,
    }
}

/// A zoom cuts the axis at `y_max` when a bar is taller, and leaves it fitted otherwise.
#[test]
fn a_bar_zoom_cuts_the_axis_only_below_the_tallest_bar() {
    let panel = |y_max: Option<f64>| BarPanel {
        title: "t".into(),
        y_label: "v".into(),
        bars: vec![
            ("a".into(), Some(0.87), palette::MEASURED),
            ("b".into(), Some(21.5), palette::SECOND),
            ("c".into(), None, palette::SECOND),
        ],
        line: Some(("J*".into(), 0.868)),
        y_max,
    };
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12 * b;
    assert!(close(bar_top(&panel(None)), 21.5 * 1.15));
    assert!(close(bar_top(&panel(Some(2.0))), 2.0 * 1.15));
    assert!(close(bar_top(&panel(Some(50.0))), 21.5 * 1.15));
    // Nonsense zooms are ignored.
    assert!(close(bar_top(&panel(Some(f64::NAN))), 21.5 * 1.15));
    assert!(close(bar_top(&panel(Some(-1.0))), 21.5 * 1.15));
}

#[test]
fn axis_labels_are_short_and_never_overflow() {
    assert_eq!(axis_label(0.0), "0");
    assert_eq!(axis_label(-0.0), "0");
    assert_eq!(axis_label(0.25), "0.25");
    assert_eq!(axis_label(20.0), "20");
    assert_eq!(axis_label(-1.5), "-1.5");
    assert_eq!(axis_label(1e100), "1.00e100");
    assert_eq!(axis_label(-3e-7), "-3.00e-7");
}

/// Count axes (runs per bin, stored points) name whole numbers only.
#[test]
fn count_ticks_are_labelled_at_whole_numbers_only() {
    assert_eq!(count_label(0.0), "0");
    assert_eq!(count_label(-0.0), "0");
    assert_eq!(count_label(3.0), "3");
    assert_eq!(count_label(2.999_999_999_999), "3");
    assert_eq!(count_label(0.5), "");
    assert_eq!(count_label(0.1), "");
    assert_eq!(count_label(1e6 + 0.25), "");
}

/// Ten tick steps over ranges narrow against their distance from zero (an identified
/// parameter that converged to 0.196002), ordinary, tiny and huge: neighbouring tick
/// labels differ, and offset + label gives the tick back to within half a step.
#[test]
fn tick_labels_of_any_range_differ_and_name_their_value() {
    for (lo, hi) in [
        (0.196_001_9, 0.196_002_1),
        (0.196_002 - 3e-12, 0.196_002 + 3e-12),
        (-1.5, 2.5),
        (1e-3, 1.000_01e-3),
        (1e-9, 5e-9),
        (7.0e7, 7.000_001e7),
        (0.0, 105.0),
    ] {
        let axis = YAxis::of(lo, hi);
        let step = (hi - lo) / 10.0;
        let labels: Vec<String> = (0..=10)
            .map(|k| axis.label(lo + f64::from(k) * step - axis.offset))
            .collect();
        for w in labels.windows(2) {
            assert_ne!(
                w[0], w[1],
                "[{lo}, {hi}]: {labels:?} (offset {})",
                axis.offset
            );
        }
        for (k, l) in labels.iter().enumerate() {
            let v: f64 = l.parse().unwrap_or(f64::NAN);
            let tick = lo + f64::from(u32::try_from(k).unwrap_or(0)) * step;
            assert!(
                (axis.offset + v - tick).abs() <= 0.5 * step,
                "[{lo}, {hi}] tick {tick}: label {l} + offset {}",
                axis.offset
            );
        }
        assert_eq!(axis.offset != 0.0, axis.describe("p1") != "p1");
    }
    assert!(YAxis::of(-1.0, 1.0).offset == 0.0);
    // A tick at zero computed with round-off prints as zero.
    assert_eq!(YAxis::of(-0.5, 0.5).label(-1.11e-16), "0");
    assert!(YAxis::of(0.196_001_9, 0.196_002_1).offset != 0.0);
}

/// Runs `f` on a thread and fails when it does not return within `secs` (a hang).
fn within<T: Send + 'static>(secs: u64, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    rx.recv_timeout(std::time::Duration::from_secs(secs))
        .unwrap_or_else(|_| panic!("did not finish within {secs} s"))
}

/// Issue 14 item 5: a funnel bound near 1e308 sent the plotter into an endless loop (the
/// padded axis range overflowed to infinity).
#[test]
fn huge_or_infinite_ranges_do_not_hang_the_plotter() {
    let dir = std::env::temp_dir().join(format!("xtask-plot-huge-{}", std::process::id()));
    for (band, fixed) in [
        (1e308, None),
        (1.7e308, None),
        (1.0, Some((f64::NEG_INFINITY, f64::INFINITY))),
        (1.0, Some((f64::NAN, 1.0))),
        (1.0, Some((2.0, 2.0))),
        (1e-300, None),
    ] {
        let mut p = sine_panel();
        for q in &mut p.bands[0].points {
            q.1 = -band;
            q.2 = band;
        }
        // A huge x value too (a swept x0 of 1e300 on the funnel-keeping figure).
        p.series[0].points.push((1e300, 0.0));
        p.y_range = fixed;
        let fig = Figure {
            title: "huge".into(),
            rows: 1,
            cols: 1,
            panels: vec![p],
            size: (400, 300),
        };
        let d = dir.clone();
        within(60, move || write_figure(&d, "huge", &fig))
            .unwrap_or_else(|e| panic!("band {band:e}, range {fixed:?}: {e:#}"));
    }
    let bars = BarPanel {
        title: "huge bars".into(),
        y_label: "v".into(),
        bars: vec![
            ("a".into(), Some(1.7e308), palette::MEASURED),
            ("b".into(), Some(f64::INFINITY), palette::SECOND),
        ],
        line: Some(("J*".into(), 1e308)),
        y_max: Some(1.0),
    };
    let d = dir.clone();
    within(60, move || write_bars(&d, "bars", "t", &[bars], (400, 300))).expect("bars");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 14 item 15: a PNG that cannot be written was reported as
/// `BackendError(DrawingError(ImageError(IoError(…))))`; now the file and the OS message.
#[test]
fn a_figure_that_cannot_be_written_says_which_file_and_why() {
    let dir = std::env::temp_dir().join(format!("xtask-plot-blocked-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    // Folders where the PNG (and the old temporary name) would go.
    std::fs::create_dir_all(dir.join(".fig.tmp.png")).expect("obstacle");
    std::fs::create_dir_all(dir.join("fig.png/full")).expect("obstacle");
    let fig = Figure {
        title: "t".into(),
        rows: 1,
        cols: 1,
        panels: vec![sine_panel()],
        size: (300, 200),
    };
    let e = write_figure(&dir, "fig", &fig).expect_err("cannot be written");
    let msg = format!("{e:#}");
    assert!(msg.contains("fig.png"), "{msg}");
    assert!(
        !msg.contains("Error("),
        "debug output in the message: {msg}"
    );
    let _ = std::fs::remove_dir_all(&dir);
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
    assert!(std::fs::read_dir(&dir)?
        .all(|e| e.is_ok_and(|e| !e.file_name().to_string_lossy().contains(".tmp"))));
    Ok(())
}
