use std::path::{Path, PathBuf};

use experiment::progress::ProgressBar;
use experiment::sweep::{sweep, Args, Summary};

/// A sweep with hidden progress and the plotters renderer installed.
fn run_sweep(args: &Args) -> anyhow::Result<(Summary, PathBuf)> {
    xtask::figures::install();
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
