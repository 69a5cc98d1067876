//! Output safety of the command line (SPEC §14) against the faults of a hostile campaign:
//! nothing removed that xtask did not write, nothing written through a link or outside the
//! chosen folder, no panic on odd paths or a closed stdout, and an install that a signal
//! cannot split. `XTASK_BIN` runs these tests against another build (to watch them fail on
//! one without the fixes).

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

fn xtask() -> Command {
    Command::new(
        std::env::var_os("XTASK_BIN").unwrap_or_else(|| env!("CARGO_BIN_EXE_xtask").into()),
    )
}

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("xtask-safety-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch folder");
    d
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|r| {
            r.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// A short run of `pp` without figures.
const SHORT: [&str; 4] = ["--set", "run.horizon=0.05", "--set", "output.figures=false"];

fn out_of(cmd: &mut Command) -> Output {
    cmd.output().expect("the binary runs")
}

fn run_pp(out: &Path, extra: &[&str]) -> Output {
    out_of(
        xtask()
            .args(["run", "pp"])
            .args(SHORT)
            .args(extra)
            .arg("--out")
            .arg(out),
    )
}

fn emit(dir: &Path, draws: &str) -> Output {
    out_of(
        xtask()
            .args([
                "sweep",
                "pp",
                "--horizon",
                "0.05",
                "--set",
                "output.figures=false",
            ])
            .args(["--monte-carlo", draws, "--emit"])
            .arg(dir),
    )
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// D1a: the runs of an emitted batch live in `E/results`; a new `--emit` into `E` keeps them.
#[test]
fn a_second_emit_keeps_the_results_of_the_first() {
    let root = scratch("emit-results");
    let e = root.join("E");
    assert_eq!(emit(&e, "2").status.code(), Some(0));
    for f in ["pp-0001.toml", "pp-0002.toml"] {
        let o = out_of(
            xtask()
                .arg("run")
                .arg(e.join(f))
                .arg("--out")
                .arg(e.join("results")),
        );
        assert_eq!(o.status.code(), Some(0), "{o:?}");
    }
    let o = emit(&e, "3");
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    assert_eq!(names(&e.join("results")), vec!["pp-0001", "pp-0002"]);
    assert!(e.join("results/pp-0002/metrics.json").is_file());
    assert!(e.join("pp-0003.toml").is_file());
    let _ = std::fs::remove_dir_all(&root);
}

/// D1b: `gather E --out E` and `sweep --out E` would replace the batch they read or belong to.
#[test]
fn gather_and_sweep_may_not_replace_an_emitted_batch() {
    let root = scratch("gather-out");
    let e = root.join("E");
    assert_eq!(emit(&e, "2").status.code(), Some(0));
    let o = out_of(
        xtask()
            .arg("run")
            .arg(e.join("pp-0001.toml"))
            .arg("--out")
            .arg(e.join("results")),
    );
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    let before = names(&e);
    for out in [
        e.clone(),
        root.clone(),
        e.join("results"),
        e.join("results/pp-0001"),
    ] {
        let o = out_of(xtask().arg("gather").arg(&e).arg("--out").arg(&out));
        assert_eq!(o.status.code(), Some(1), "--out {}: {o:?}", out.display());
        assert!(stderr(&o).contains("choose"), "{}", stderr(&o));
        assert_eq!(names(&e), before);
        assert!(e.join("results/pp-0001/metrics.json").is_file());
    }
    let o = out_of(
        xtask()
            .args([
                "sweep",
                "pp",
                "--horizon",
                "0.05",
                "--vary",
                "run.x0.1=0.4,0.5",
                "--out",
            ])
            .arg(&e),
    );
    assert_eq!(o.status.code(), Some(1), "{o:?}");
    assert!(
        stderr(&o).contains("written by `xtask sweep --emit`"),
        "{}",
        stderr(&o)
    );
    assert_eq!(names(&e), before);
    // The default output folder, E/sweep, is fine.
    let o = out_of(xtask().arg("gather").arg(&e));
    assert_eq!(o.status.code(), Some(3), "{o:?}"); // run 2 is missing
    assert!(e.join("sweep/sweep.csv").is_file());
    let _ = std::fs::remove_dir_all(&root);
}

/// D1c: a user's files in a run folder stay; a run never replaces a sweep's folder.
#[test]
fn user_files_stay_and_other_kinds_of_output_are_refused() {
    let root = scratch("user-files");
    assert_eq!(run_pp(&root, &[]).status.code(), Some(0));
    std::fs::write(root.join("pp/notes.txt"), "notes").expect("user file");
    std::fs::create_dir(root.join("pp/analysis")).expect("user folder");
    std::fs::write(root.join("pp/analysis/a.py"), "x").expect("user file");
    let o = run_pp(&root, &[]);
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    assert_eq!(read(&root.join("pp/notes.txt")), "notes");
    assert_eq!(read(&root.join("pp/analysis/a.py")), "x");
    assert_eq!(names(&root), vec!["pp"]);
    // A sweep folder named like the scenario.
    let w = root.join("W");
    let o = out_of(
        xtask()
            .args([
                "sweep",
                "pp",
                "--horizon",
                "0.05",
                "--vary",
                "run.x0.1=0.4,0.5",
                "--out",
            ])
            .arg(w.join("sw")),
    );
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    let o = run_pp(&w, &["--set", "name=\"sw\""]);
    assert_eq!(o.status.code(), Some(1), "{o:?}");
    assert!(
        stderr(&o).contains("written by `xtask sweep`"),
        "{}",
        stderr(&o)
    );
    assert!(w.join("sw/sweep.csv").is_file());
    let _ = std::fs::remove_dir_all(&root);
}

/// D3: a lock file that is a link is never followed (nor truncated).
#[cfg(unix)]
#[test]
fn a_linked_lock_file_is_refused_and_its_target_untouched() {
    let root = scratch("lock-link");
    let victim = root.join("important");
    std::fs::write(&victim, "precious").expect("victim");
    let d = root.join("D");
    std::fs::create_dir(&d).expect("folder");
    std::os::unix::fs::symlink(&victim, d.join(".pp.lock")).expect("link");
    let o = run_pp(&d, &[]);
    assert_eq!(o.status.code(), Some(1), "{o:?}");
    assert_eq!(read(&victim), "precious");
    assert!(!d.join("pp").exists());
    // The reproduction's lock, beside DIR (and the one an earlier version kept inside it).
    let r = root.join("R");
    std::fs::create_dir(&r).expect("folder");
    std::os::unix::fs::symlink(&victim, r.join(".xtask.lock")).expect("link");
    std::os::unix::fs::symlink(&victim, root.join(".R.lock")).expect("link");
    let o = out_of(
        xtask()
            .args(["reproduce", "--suite", "known-lqr", "--out"])
            .arg(&r),
    );
    assert_eq!(o.status.code(), Some(1), "{o:?}");
    assert_eq!(read(&victim), "precious");
    let _ = std::fs::remove_dir_all(&root);
}

/// D4: `reproduce --out D` never overwrites a REPORT.md that it did not write.
#[test]
fn reproduce_never_overwrites_a_users_report() {
    let root = scratch("report");
    let d = root.join("D");
    std::fs::create_dir(&d).expect("folder");
    std::fs::write(d.join("REPORT.md"), "mine").expect("user report");
    std::fs::write(d.join("thesis.tex"), "x").expect("user file");
    let o = out_of(
        xtask()
            .args(["reproduce", "--suite", "known-lqr", "--out"])
            .arg(&d),
    );
    assert_eq!(o.status.code(), Some(1), "{o:?}");
    assert_eq!(read(&d.join("REPORT.md")), "mine");
    assert_eq!(names(&d), vec!["REPORT.md", "thesis.tex"]);
    assert_eq!(names(&root), vec!["D"]);
    // Into a folder of its own, a user's file beside the report stays.
    let r = root.join("R");
    let o = out_of(
        xtask()
            .args(["reproduce", "--suite", "known-lqr", "--out"])
            .arg(&r),
    );
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    std::fs::write(r.join("thesis.tex"), "x").expect("user file");
    let o = out_of(
        xtask()
            .args(["reproduce", "--suite", "known-lqr", "--out"])
            .arg(&r),
    );
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    assert_eq!(read(&r.join("thesis.tex")), "x");
    assert!(read(&r.join("REPORT.md")).starts_with("# Reproduction report"));
    let _ = std::fs::remove_dir_all(&root);
}

/// D5: the cleanup of a killed run's temporaries leaves folders that only look like them, and
/// names that start with `.` (or are too long) are refused before anything runs.
#[test]
fn the_cleanup_removes_only_its_own_temporaries_and_names_may_not_start_with_a_dot() {
    let root = scratch("temporaries");
    for (d, f) in [
        (".pp.staging-abc", "notes.txt"),
        (".pp.old-1", "thesis.tex"),
    ] {
        std::fs::create_dir(root.join(d)).expect("user folder");
        std::fs::write(root.join(d).join(f), "mine").expect("user file");
    }
    assert_eq!(run_pp(&root, &[]).status.code(), Some(0));
    assert_eq!(read(&root.join(".pp.staging-abc/notes.txt")), "mine");
    assert_eq!(read(&root.join(".pp.old-1/thesis.tex")), "mine");
    for name in [".pp.staging-1", ".pp.lock", ".hidden"] {
        let o = run_pp(&root, &["--set", &format!("name=\"{name}\"")]);
        assert_eq!(o.status.code(), Some(1), "{name}: {o:?}");
        assert!(stderr(&o).contains("starts with `.`"), "{}", stderr(&o));
    }
    let long = "p".repeat(300);
    let o = run_pp(&root, &["--set", &format!("name=\"{long}\"")]);
    assert_eq!(o.status.code(), Some(1), "{o:?}");
    assert!(
        stderr(&o).contains("300 characters") && stderr(&o).contains("limit is 200"),
        "{}",
        stderr(&o)
    );
    assert_eq!(names(&root), vec![".pp.old-1", ".pp.staging-abc", "pp"]);
    let _ = std::fs::remove_dir_all(&root);
}

/// D6: a non-UTF-8 output path is a path like any other: no panic, no lock left, no lossy name.
#[cfg(target_os = "linux")]
#[test]
fn a_non_utf8_output_path_works() {
    use std::os::unix::ffi::OsStrExt;
    let root = scratch("non-utf8");
    let bad = root.join(std::ffi::OsStr::from_bytes(b"bad\xff"));
    let o = run_pp(&bad, &[]);
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    assert!(bad.join("pp/metrics.json").is_file());
    let o = out_of(
        xtask()
            .args([
                "sweep",
                "pp",
                "--horizon",
                "0.05",
                "--vary",
                "run.x0.1=0.4,0.5",
                "--out",
            ])
            .arg(bad.join("sw")),
    );
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    let e = bad.join("E");
    assert_eq!(emit(&e, "1").status.code(), Some(0));
    // The scenario argument is a string (clap refuses a non-UTF-8 one with exit 2): run the
    // emitted file from inside the folder.
    let o = out_of(
        xtask()
            .current_dir(&e)
            .args(["run", "./pp-0001.toml", "--out", "results"]),
    );
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    let o = out_of(xtask().arg("gather").arg(&e));
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    let o = out_of(
        xtask()
            .args(["reproduce", "--suite", "known-lqr", "--out"])
            .arg(bad.join("R")),
    );
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    assert_eq!(names(&bad), vec!["E", "R", "pp", "sw"]);
    assert_eq!(
        names(&root),
        vec![String::from_utf8_lossy(b"bad\xff").into_owned()]
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// D7: a closed stdout ends the command quietly with its outcome's code; a full one is an error
/// with a message, never a panic.
#[cfg(target_os = "linux")]
#[test]
fn a_closed_or_full_stdout_does_not_panic() {
    let root = scratch("stdout");
    let mut child = xtask()
        .args([
            "sweep",
            "pp",
            "--horizon",
            "0.05",
            "--vary",
            "run.x0.1=0.4,0.5",
            "--out",
        ])
        .arg(root.join("sw"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starts");
    drop(child.stdout.take()); // the reader is gone before anything is printed
    let o = child.wait_with_output().expect("ends");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
    assert!(root.join("sw/sweep.csv").is_file());
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .expect("/dev/full");
    let o = out_of(
        xtask()
            .args(["run", "pp"])
            .args(SHORT)
            .arg("--out")
            .arg(&root)
            .stdout(full),
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("stdout") && !stderr(&o).contains("panicked"),
        "{}",
        stderr(&o)
    );
    assert!(root.join("pp/metrics.json").is_file());
    let _ = std::fs::remove_dir_all(&root);
}

/// Runs `xtask ARGS` with the install-step test hook signalling it at `point`.
fn signalled(args: &[&std::ffi::OsStr], point: &str) -> Output {
    out_of(xtask().args(args).env("XTASK_TEST_SIGNAL_AT", point))
}

/// D2, D8: a signal before the install leaves the old result whole (exit 143); a signal at or
/// after it leaves the new result whole and the command ends as it would have (exit 0), with no
/// `.NAME.old-*` or staging folder left.
#[cfg(unix)]
#[test]
fn a_signal_at_the_install_never_splits_a_run() {
    let root = scratch("signal-run");
    assert_eq!(run_pp(&root, &[]).status.code(), Some(0));
    let old = read(&root.join("pp/metrics.json"));
    let args = |x0: &str| -> Vec<std::ffi::OsString> {
        let mut v: Vec<std::ffi::OsString> = ["run", "pp"].iter().map(Into::into).collect();
        v.extend(SHORT.iter().map(Into::into));
        v.extend([
            "--set".into(),
            format!("run.x0.1={x0}").into(),
            "--out".into(),
            root.clone().into(),
        ]);
        v
    };
    let refs = |v: &[std::ffi::OsString]| -> Vec<std::ffi::OsString> { v.to_vec() };
    let call = |x0: &str, point: &str| {
        let a = refs(&args(x0));
        let r: Vec<&std::ffi::OsStr> = a.iter().map(std::ffi::OsString::as_os_str).collect();
        signalled(&r, point)
    };
    let o = call("0.41", "before-commit:TERM");
    assert_eq!(o.status.code(), Some(143), "{o:?}");
    assert_eq!(read(&root.join("pp/metrics.json")), old);
    assert_eq!(names(&root), vec!["pp"]);
    for (x0, point) in [("0.42", "before-swap:INT"), ("0.43", "after-swap:TERM")] {
        let o = call(x0, point);
        assert_eq!(o.status.code(), Some(0), "{point}: {o:?}");
        let m = read(&root.join("pp/metrics.json"));
        assert!(m.contains(x0), "{point}: the new result is installed");
        assert_eq!(names(&root), vec!["pp"], "{point}: nothing left beside it");
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// D2, D8 for `reproduce`: its suites, compare/ and REPORT.md are installed together or not at
/// all.
#[cfg(unix)]
#[test]
fn a_signal_at_the_install_never_splits_a_reproduction() {
    let root = scratch("signal-reproduce");
    let r = root.join("R");
    let base = || {
        let mut c = xtask();
        c.args([
            "reproduce",
            "--suite",
            "known-lqr",
            "--suite",
            "baseline-feedforward",
            "--dt",
            "0.01",
            "--out",
        ])
        .arg(&r);
        c
    };
    let o = out_of(&mut base());
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    let report = read(&r.join("REPORT.md"));
    let metrics = read(&r.join("baseline-feedforward/metrics.json"));
    let o = out_of(base().env("XTASK_TEST_SIGNAL_AT", "before-commit:INT"));
    assert_eq!(o.status.code(), Some(130), "{o:?}");
    assert_eq!(read(&r.join("REPORT.md")), report);
    assert_eq!(read(&r.join("baseline-feedforward/metrics.json")), metrics);
    assert_eq!(names(&root), vec!["R"]);
    let child = base()
        .env("XTASK_TEST_SIGNAL_AT", "after-swap:TERM")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starts");
    let pid = child.id();
    let o = child.wait_with_output().expect("ends");
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    // The marker names the process that wrote the folder: the signalled one.
    let marker = read(&r.join(".xtask-output"));
    assert!(marker.contains(&format!("\"pid\": {pid}")), "{marker}");
    for f in [
        "known-lqr/metrics.json",
        "baseline-feedforward/metrics.json",
        "baseline-feedforward/trace.csv",
    ] {
        assert!(r.join(f).is_file(), "{f}");
    }
    assert_eq!(names(&root), vec!["R"]);
    let _ = std::fs::remove_dir_all(&root);
}

/// D9: when the old folder cannot be removed after the new one is installed, the exit code
/// (5) and the message say so, and name the leftover. (Permissions do not stop root: run as
/// root, this test has nothing to check; the library's side is tested by
/// `an_old_folder_that_cannot_be_removed_is_recorded` in any case.)
#[cfg(unix)]
#[test]
fn an_old_folder_that_cannot_be_removed_is_reported_as_a_leftover() {
    use std::os::unix::fs::PermissionsExt;
    let root = scratch("leftover");
    assert_eq!(run_pp(&root, &[]).status.code(), Some(0));
    let pp = root.join("pp");
    std::fs::set_permissions(&pp, std::fs::Permissions::from_mode(0o555)).expect("chmod");
    if std::fs::write(pp.join("probe"), "").is_ok() {
        // Running as root: permissions do not stop the removal; nothing to test here.
        let _ = std::fs::remove_file(pp.join("probe"));
        std::fs::set_permissions(&pp, std::fs::Permissions::from_mode(0o755)).expect("chmod");
        let _ = std::fs::remove_dir_all(&root);
        return;
    }
    let o = run_pp(&root, &["--set", "run.x0.1=0.44"]);
    assert_eq!(o.status.code(), Some(5), "{o:?}");
    let err = stderr(&o);
    assert!(
        err.contains("the new result is installed") && err.contains(".pp.old-"),
        "{err}"
    );
    assert!(read(&root.join("pp/metrics.json")).contains("0.44"));
    for e in names(&root) {
        let _ = std::fs::set_permissions(root.join(&e), std::fs::Permissions::from_mode(0o755));
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// D16: a scenario file's `[output] dir` names a folder below its own, unless the command line
/// allows more; the chosen root is said on stdout.
#[test]
fn a_scenario_files_output_dir_is_confined_to_its_folder() {
    let root = scratch("output-dir");
    let study = root.join("study");
    std::fs::create_dir(&study).expect("folder");
    let pp = read(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/pp.toml"));
    let file = study.join("s.toml");
    let cwd = root.join("cwd");
    std::fs::create_dir(&cwd).expect("folder");
    for bad in ["/", "../../x", "~/xt", "", "/tmp/xtask-safety-abs"] {
        std::fs::write(&file, format!("{pp}\n[output]\ndir = {bad:?}\n")).expect("file");
        let o = out_of(xtask().current_dir(&cwd).arg("run").arg(&file).args(SHORT));
        assert_eq!(o.status.code(), Some(1), "{bad:?}: {o:?}");
        assert!(stderr(&o).contains("[output] dir"), "{}", stderr(&o));
        assert!(names(&cwd).is_empty(), "{bad:?}: {:?}", names(&cwd));
    }
    assert!(!Path::new("/tmp/xtask-safety-abs").exists());
    std::fs::write(&file, format!("{pp}\n[output]\ndir = \"results\"\n")).expect("file");
    let o = out_of(xtask().current_dir(&cwd).arg("run").arg(&file).args(SHORT));
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    assert!(study.join("results/pp/metrics.json").is_file());
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(
        said.contains(&study.join("results").display().to_string()),
        "{said}"
    );
    std::fs::write(&file, format!("{pp}\n[output]\ndir = \"../elsewhere\"\n")).expect("file");
    let o = out_of(
        xtask()
            .current_dir(&cwd)
            .arg("run")
            .arg(&file)
            .args(SHORT)
            .arg("--allow-output-dir-anywhere"),
    );
    assert_eq!(o.status.code(), Some(0), "{o:?}");
    assert!(root.join("elsewhere/pp/metrics.json").is_file());
    let _ = std::fs::remove_dir_all(&root);
}
