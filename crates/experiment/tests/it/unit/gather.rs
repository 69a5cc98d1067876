use experiment::gather::*;
use experiment::sweep::{self};
use serde_json::Value;
use std::path::{Path, PathBuf};

use experiment::progress::ProgressBar;

/// An emitted batch of `pp` with 3 Monte Carlo runs in a fresh folder.
fn emitted(tag: &str) -> PathBuf {
    let root = std::env::temp_dir().join(format!("gather-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let emit = root.join("emit");
    let args = sweep::Args {
        scenario: "pp".into(),
        vary: vec!["controller.law.k_c=5,10,15".into()],
        monte_carlo: Some(1),
        seed: 1,
        horizon: Some(0.05),
        set: Vec::new(),
        out: None,
        emit: Some(emit.clone()),
    };
    sweep::sweep(&args, &ProgressBar::hidden(), &ProgressBar::hidden()).expect("emits");
    emit
}

fn gather_err(dir: &Path) -> String {
    let args = Args {
        dir: dir.to_path_buf(),
        results: None,
        out: Some(dir.parent().expect("a parent").join("out")),
    };
    match gather(&args) {
        Ok(_) => panic!("gathered a tampered batch"),
        Err(e) => format!("{e:#}"),
    }
}

/// `runs.csv` is checked row by row against the files it lists: swapped file names, an
/// edited seed, an edited drawn value or varied value are refused, naming the row and the
/// field, before anything is written.
#[test]
fn a_tampered_runs_csv_is_refused_naming_row_and_field() {
    let emit = emitted("tampered");
    let csv = std::fs::read_to_string(emit.join("runs.csv")).expect("written");
    assert!(read_manifest(&emit).is_ok());
    let lines: Vec<String> = csv.lines().map(str::to_string).collect();
    let field = |line: &str, i: usize| split_csv(line)[i].clone();
    let with_field = |line: &str, i: usize, v: &str| {
        let mut f = split_csv(line);
        f[i] = v.to_string();
        f.join(",")
    };
    let write = |ls: &[String]| {
        std::fs::write(emit.join("runs.csv"), ls.join("\n") + "\n").expect("write");
    };
    // Rows 2 and 3 with their file names swapped.
    let mut t = lines.clone();
    let (f2, f3) = (field(&lines[2], 2), field(&lines[3], 2));
    t[2] = with_field(&lines[2], 2, &f3);
    t[3] = with_field(&lines[3], 2, &f2);
    write(&t);
    let m = gather_err(&emit);
    assert!(
        m.contains("runs.csv:3 (run 2") && m.contains("field `file`"),
        "{m}"
    );
    // An edited seed.
    let mut t = lines.clone();
    t[1] = with_field(&lines[1], 1, "12345");
    write(&t);
    let m = gather_err(&emit);
    assert!(
        m.contains("runs.csv:2 (run 1") && m.contains("field `seed`"),
        "{m}"
    );
    // An edited drawn value (p1 is the first drawn column, after run, seed, file, k_c).
    let mut t = lines.clone();
    t[1] = with_field(&lines[1], 4, "0.5");
    write(&t);
    let m = gather_err(&emit);
    assert!(
        m.contains("runs.csv:2 (run 1") && m.contains("field `p1`"),
        "{m}"
    );
    // An edited varied value.
    let mut t = lines.clone();
    t[2] = with_field(&lines[2], 3, "7");
    write(&t);
    let m = gather_err(&emit);
    assert!(
        m.contains("runs.csv:3 (run 2") && m.contains("field `controller.law.k_c`"),
        "{m}"
    );
    assert!(
        !emit.parent().expect("parent").join("out").exists(),
        "nothing written"
    );
    let _ = std::fs::remove_dir_all(emit.parent().expect("parent"));
}

/// `runs.csv` that is a FIFO, or larger than the limit, is refused at once; `results` as
/// a file is not "every run missing".
#[cfg(unix)]
#[test]
fn special_or_huge_batch_files_are_refused() {
    let emit = emitted("special");
    let csv = emit.join("runs.csv");
    let text = std::fs::read_to_string(&csv).expect("written");
    std::fs::write(emit.join("results"), "not a folder").expect("write");
    let m = gather_err(&emit);
    assert!(m.contains("is a file, not a folder"), "{m}");
    std::fs::remove_file(emit.join("results")).expect("remove");
    std::fs::remove_file(&csv).expect("remove");
    let made = std::process::Command::new("mkfifo")
        .arg(&csv)
        .status()
        .expect("mkfifo runs");
    assert!(made.success());
    let m = gather_err(&emit);
    assert!(m.contains("FIFO"), "{m}");
    std::fs::remove_file(&csv).expect("remove");
    let f = std::fs::File::create(&csv).expect("create");
    f.set_len(experiment::limits::MAX_BATCH_FILE_BYTES + 1)
        .expect("sparse");
    let m = gather_err(&emit);
    assert!(m.contains("the limit is 64.0 MiB"), "{m}");
    std::fs::write(&csv, text).expect("restore");
    let _ = std::fs::remove_dir_all(emit.parent().expect("parent"));
}

const FIXTURE: &str = include_str!(concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/data/metrics/pp-robust.json"
));

/// A finished run's `metrics.json` (a reproduction's `pp-robust`) reads into its record,
/// and its sweep row carries the record's numbers.
#[test]
fn a_result_reads_into_its_sweep_row() {
    let dir = std::env::temp_dir().join(format!("gather-read-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("folder");
    let path = dir.join("metrics.json");
    std::fs::write(&path, FIXTURE).expect("write");
    let m = read_result(&path).expect("reads");
    let r = result_from_record(3, 7, Vec::new(), Vec::new(), &m);
    assert_eq!((r.run, r.seed, r.status), (3, 7, m.metrics.status));
    assert_eq!(r.t_end_s.to_bits(), m.metrics.t_end_s.to_bits());
    assert_eq!(r.wall_time_s.to_bits(), m.wall_time_s.to_bits());
    assert_eq!(
        r.comparison_cost_integral,
        m.metrics.comparison_cost_integral
    );
    assert_eq!(r.settling_1e_2_s, m.metrics.settling_time_s.below_1e_2);
    let largest = m
        .metrics
        .max_funnel_ratio
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(r.max_funnel_ratio, Some(largest));
    let i = r.max_funnel_index.expect("an index") - 1;
    assert_eq!(m.metrics.max_funnel_ratio[i].to_bits(), largest.to_bits());
    // The JSON route (Python's `row`) gives the same row.
    let v: Value = serde_json::from_str(FIXTURE).expect("json");
    let again = result_from_metrics(3, 7, Vec::new(), Vec::new(), &v).expect("reads");
    assert_eq!(sweep::csv(&[again]), sweep::csv(&[r]));
    let _ = std::fs::remove_dir_all(&dir);
}

/// A `metrics.json` without a key of the contract (top level or nested) is refused with
/// the file and the key named, never read as a default.
#[test]
fn a_result_missing_a_key_is_refused_naming_file_and_key() {
    let dir = std::env::temp_dir().join(format!("gather-missing-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("folder");
    let path = dir.join("metrics.json");
    for (at, key) in [
        ("", "status"),
        ("", "t_end_s"),
        ("", "wall_time_s"),
        ("", "first_violation_time_s"),
        ("/settling_time_s", "1e-2"),
    ] {
        let mut v: Value = serde_json::from_str(FIXTURE).expect("json");
        v.pointer_mut(at)
            .and_then(Value::as_object_mut)
            .expect("an object")
            .remove(key);
        std::fs::write(&path, serde_json::to_string(&v).expect("text")).expect("write");
        let e = format!("{:#}", read_result(&path).expect_err(key));
        assert!(
            e.contains(&path.display().to_string()) && e.contains(&format!("`{key}`")),
            "{key}: {e}"
        );
        let e = format!(
            "{:#}",
            result_from_metrics(1, 1, Vec::new(), Vec::new(), &v).expect_err(key)
        );
        assert!(e.contains(&format!("`{key}`")), "{key}: {e}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn csv_fields_unquote_as_sweep_quotes_them() {
    assert_eq!(split_csv("1,2,a"), ["1", "2", "a"]);
    assert_eq!(split_csv("1,\"x,y\",\"q\"\"t\""), ["1", "x,y", "q\"t"]);
    assert_eq!(split_csv("a,,"), ["a", "", ""]);
}
