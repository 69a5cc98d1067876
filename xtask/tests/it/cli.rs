//! The command line as a batch engine sees it (SPEC §14): exit codes, locked and staged output
//! folders, cleanup on SIGINT (issue 14 items 1-4 and 13).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn xtask() -> Command {
    Command::new(env!("CARGO_BIN_EXE_xtask"))
}

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("xtask-cli-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch folder");
    d
}

fn run(args: &[&str], out: &Path) -> Output {
    xtask()
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .expect("the binary runs")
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

const SHORT: [&str; 4] = ["--set", "run.horizon=0.05", "--set", "output.figures=false"];

#[test]
fn exit_codes_tell_completed_from_ended_otherwise_from_errors() {
    let out = scratch("codes");
    let ok = run(&[&["run", "pp"][..], &SHORT].concat(), &out);
    assert_eq!(ok.status.code(), Some(0), "{ok:?}");
    // x0 outside the funnel: infeasible at step 0; the files are written, exit 3.
    let bad_start = run(
        &[&["run", "pp", "--set", "run.x0.1=5"][..], &SHORT].concat(),
        &out,
    );
    assert_eq!(bad_start.status.code(), Some(3), "{bad_start:?}");
    let m = std::fs::read_to_string(out.join("pp/metrics.json")).expect("written");
    assert!(m.contains("\"status\": \"infeasible\""), "{m}");
    // Item 4: the trace of a run that ended at step 0 has the contract's header.
    let trace = std::fs::read_to_string(out.join("pp/trace.csv")).expect("written");
    assert!(
        trace.starts_with("t,x1,x2,x3,x4,xr1,")
            && trace
                .trim_end()
                .ends_with("w23,buffer_stored,buffer_rank,sigma_min"),
        "{trace}"
    );
    // A bad value: an error, nothing written, exit 1.
    let before = names(&out.join("pp"));
    let invalid = run(
        &[&["run", "pp", "--set", "controller.law.k_c=-1"][..], &SHORT].concat(),
        &out,
    );
    assert_eq!(invalid.status.code(), Some(1), "{invalid:?}");
    assert_eq!(names(&out.join("pp")), before);
    // Usage errors: exit 2.
    for args in [
        &["run", "pp", "--set", "controller.law.k_c"][..],
        &["run", "pp", "--no-such-flag"][..],
        &["sweep", "pp", "--vary", "controller.law.k_c=1:2:x"][..],
        &["sweep", "pp", "--monte-carlo", "0"][..],
    ] {
        let o = run(args, &out);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {o:?}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_sweep_with_a_run_that_did_not_complete_exits_3() {
    let out = scratch("sweep-codes");
    let o = run(
        &[
            "sweep",
            "pp",
            "--vary",
            "run.x0.1=0.4,5",
            "--horizon",
            "0.05",
        ],
        &out.join("s"),
    );
    assert_eq!(o.status.code(), Some(3), "{o:?}");
    let csv = std::fs::read_to_string(out.join("s/sweep.csv")).expect("written");
    assert!(
        csv.contains(",completed,") && csv.contains(",infeasible,"),
        "{csv}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_folder_in_use_is_refused_and_left_alone() {
    let out = scratch("busy");
    // Hold the lock of out/pp as a running xtask would.
    let lock = std::fs::File::create(out.join(".pp.lock")).expect("lock file");
    lock.try_lock().expect("free");
    let o = run(&[&["run", "pp"][..], &SHORT].concat(), &out);
    assert_eq!(o.status.code(), Some(1), "{o:?}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("in use by another run"), "{err}");
    assert_eq!(names(&out), vec![".pp.lock".to_string()]);
    drop(lock);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn set_figures_false_leaves_no_figure_of_an_earlier_run() {
    let out = scratch("stale");
    let with = run(&["run", "pp", "--set", "run.horizon=0.05"], &out);
    assert_eq!(with.status.code(), Some(0), "{with:?}");
    assert!(out.join("pp/weights.svg").exists());
    let without = run(&[&["run", "pp"][..], &SHORT].concat(), &out);
    assert_eq!(without.status.code(), Some(0), "{without:?}");
    assert_eq!(
        names(&out.join("pp")),
        vec![".xtask-output", "metrics.json", "trace.csv"]
    );
    assert_eq!(names(&out), vec!["pp".to_string()]);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn an_emit_into_a_used_folder_keeps_no_run_of_the_earlier_one() {
    let out = scratch("emit");
    let emit = out.join("runs");
    let e4 = xtask()
        .args(["sweep", "pp", "--monte-carlo", "4", "--seed", "1", "--emit"])
        .arg(&emit)
        .output()
        .expect("runs");
    assert_eq!(e4.status.code(), Some(0), "{e4:?}");
    let e2 = xtask()
        .args(["sweep", "pp", "--monte-carlo", "2", "--seed", "2", "--emit"])
        .arg(&emit)
        .output()
        .expect("runs");
    assert_eq!(e2.status.code(), Some(0), "{e2:?}");
    assert_eq!(
        names(&emit),
        vec![".xtask-output", "pp-0001.toml", "pp-0002.toml", "runs.csv"]
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[cfg(unix)]
#[test]
fn sigint_removes_the_unfinished_output_and_keeps_the_old() {
    let out = scratch("sigint");
    std::fs::create_dir_all(out.join("pp")).expect("old folder");
    std::fs::write(out.join("pp/metrics.json"), "old").expect("old file");
    let mut child = xtask()
        .args(["run", "pp", "--set", "run.horizon=1000", "--out"])
        .arg(&out)
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("starts");
    let staging = out.join(format!(".pp.staging-{}", child.id()));
    let started = std::time::Instant::now();
    while !staging.exists() {
        assert!(
            started.elapsed().as_secs() < 60,
            "no staging folder appeared"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(kill.success());
    let status = child.wait().expect("ends");
    assert_eq!(status.code(), Some(130), "{status:?}");
    assert_eq!(
        names(&out),
        vec!["pp".to_string()],
        "staging and lock removed"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("pp/metrics.json")).expect("old"),
        "old"
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// Runs xtask with `args` and fails the test (killing it) when it takes longer than `secs`.
fn run_within(args: &[&str], secs: u64) -> std::process::ExitStatus {
    let mut child = xtask()
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("starts");
    let started = std::time::Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("waitable") {
            return status;
        }
        if started.elapsed().as_secs() >= secs {
            let _ = child.kill();
            let _ = child.wait();
            panic!("`xtask {}` did not finish within {secs} s", args.join(" "));
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

/// Issue 14 item 5: `alpha.1 = 1e308` hung the plotter after the data files were written. It
/// is now refused before anything is written (item 11); the largest bound accepted draws.
#[test]
fn a_huge_funnel_bound_does_not_hang_the_figures() {
    let out = scratch("huge");
    let o = out.display().to_string();
    for (alpha, code) in [("1e308", 1), ("1e149", 0)] {
        let set = format!("controller.cost.alpha.1={alpha}");
        let status = run_within(
            &[
                "run",
                "pp",
                "--set",
                &set,
                "--set",
                "run.horizon=0.05",
                "--out",
                &o,
            ],
            120,
        );
        assert_eq!(status.code(), Some(code), "{alpha}: {status:?}");
    }
    assert!(out.join("pp/errors.png").exists());
    let _ = std::fs::remove_dir_all(&out);
}

/// Issue 14 item 6: sizes a user can type aborted the process (exit 134, no message).
#[test]
fn every_size_a_user_can_type_is_bounded_with_a_message() {
    let out = scratch("sizes");
    let deep = vec!["a"; 20_000].join(".");
    let deep_set = format!("{deep}=1");
    for (args, code, says) in [
        (
            vec!["run", "pp", "--set", "controller.buffer.capacity=1e12"],
            1,
            "the limit is 10000",
        ),
        (vec!["run", "pp", "--set", &deep_set], 2, "the limit is 512"),
        (
            vec![
                "run",
                "pp",
                "--set",
                "run.horizon=1e9",
                "--set",
                "run.dt=0.1",
                "--set",
                "run.trace_period=0.1",
            ],
            1,
            "run.horizon",
        ),
        (
            vec!["sweep", "pp", "--vary", "controller.law.k_c=1:2:1000000000"],
            2,
            "1..=100000",
        ),
        (
            vec!["sweep", "pp", "--monte-carlo", "1000000000"],
            2,
            "the limit is 100000",
        ),
        (
            vec![
                "sweep",
                "pp",
                "--vary",
                "controller.law.k_c=1:2:1000",
                "--vary",
                "controller.law.k_e=1:2:1000",
            ],
            2,
            "the limit is 100000",
        ),
    ] {
        let o = run(&args, &out);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(code), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
    assert!(names(&out).is_empty(), "{:?}", names(&out));
    let _ = std::fs::remove_dir_all(&out);
}

/// Issue 14 item 14: `xtask run pp --out .` left a folder `pp` that shadowed the embedded
/// scenario in the next `xtask run pp`.
#[test]
fn a_folder_named_like_an_embedded_scenario_does_not_shadow_it() {
    let here = scratch("shadow");
    std::fs::create_dir_all(here.join("pp")).expect("a folder pp");
    std::fs::write(here.join("otcp"), "not toml").expect("a file otcp");
    for name in ["pp", "otcp"] {
        let o = xtask()
            .current_dir(&here)
            .args([
                "run",
                name,
                "--set",
                "run.horizon=0.02",
                "--set",
                "output.figures=false",
                "--out",
                "out",
            ])
            .output()
            .expect("runs");
        assert_eq!(o.status.code(), Some(0), "{name}: {o:?}");
    }
    // The file is still reachable as a path.
    let o = xtask()
        .current_dir(&here)
        .args(["run", "./otcp", "--out", "out"])
        .output()
        .expect("runs");
    assert_eq!(o.status.code(), Some(1), "{o:?}");
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("./otcp:1:"),
        "{o:?}"
    );
    let _ = std::fs::remove_dir_all(&here);
}

/// The last time of a trace.csv.
fn last_time(trace: &str) -> f64 {
    trace
        .lines()
        .rev()
        .find_map(|l| l.split(',').next()?.parse::<f64>().ok())
        .expect("a data row")
}

#[test]
fn two_runs_into_one_folder_at_once_never_mix_their_files() {
    // Issue 14 item 1: two runs into the same --out at once mixed metrics.json of one with
    // trace.csv or figures of the other in 4 of 30 tries. Two real processes, started together,
    // horizons 0.05 s and 0.08 s so that every file says whose it is; figures on, because
    // writing them is the slow part where the runs overlapped.
    let out = scratch("race");
    let solo = |h: &str| {
        let dir = scratch(&format!("solo-{h}"));
        let o = run(&["run", "pp", "--set", &format!("run.horizon={h}")], &dir);
        assert_eq!(o.status.code(), Some(0), "{o:?}");
        dir.join("pp")
    };
    let (solo_a, solo_b) = (solo("0.05"), solo("0.08"));
    let mut refused = 0;
    for round in 0..8 {
        let spawn = |h: &str| {
            xtask()
                .args(["run", "pp", "--set", &format!("run.horizon={h}"), "--out"])
                .arg(&out)
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .expect("spawn")
        };
        let (a, b) = (spawn("0.05"), spawn("0.08"));
        let (a, b) = (
            a.wait_with_output().expect("a"),
            b.wait_with_output().expect("b"),
        );
        let mut winners = Vec::new();
        for (o, h) in [(&a, 0.05), (&b, 0.08)] {
            match o.status.code() {
                Some(0) => winners.push(h),
                Some(1) => {
                    let err = String::from_utf8_lossy(&o.stderr);
                    assert!(
                        err.contains("in use by another run"),
                        "round {round}: {err}"
                    );
                    refused += 1;
                }
                c => panic!("round {round}: exit {c:?}: {o:?}"),
            }
        }
        assert!(!winners.is_empty(), "round {round}: neither run wrote");
        // Whatever ran last is what the folder holds, whole: metrics, trace and figures agree.
        let m: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(out.join("pp/metrics.json")).expect("metrics"),
        )
        .expect("json");
        let t_end = m["t_end_s"].as_f64().expect("t_end_s");
        assert!(
            winners.iter().any(|h| (t_end - h).abs() < 1e-9),
            "round {round}: {t_end}"
        );
        let trace = std::fs::read_to_string(out.join("pp/trace.csv")).expect("trace");
        assert!(
            (last_time(&trace) - t_end).abs() < 1e-9,
            "round {round}: trace ends at {} but metrics at {t_end}",
            last_time(&trace)
        );
        // Every other file is byte for byte the one a run of that horizon writes alone.
        let whose = if (t_end - 0.05).abs() < 1e-9 {
            &solo_a
        } else {
            &solo_b
        };
        let files = names(&out.join("pp"));
        assert_eq!(files, names(whose), "round {round}");
        for f in files
            .iter()
            .filter(|f| *f != "metrics.json" && !f.starts_with('.'))
        {
            assert!(
                std::fs::read(out.join("pp").join(f)).expect("file")
                    == std::fs::read(whose.join(f)).expect("solo file"),
                "round {round}: {f} is not the file of the run whose metrics.json is there"
            );
        }
        // No staging or temporary file outlives the runs.
        assert!(
            names(&out).iter().all(|n| n == "pp" || n == ".pp.lock"),
            "round {round}: {:?}",
            names(&out)
        );
    }
    // The runs did overlap (else this test would not test the race): at least once the
    // second found the folder in use. Before the lock, none was ever refused.
    assert!(refused >= 1, "the two runs never overlapped in 8 rounds");
    for d in [out.clone(), solo_a.join(".."), solo_b.join("..")] {
        let _ = std::fs::remove_dir_all(d);
    }
}

/// Malformed options and options that contradict each other are usage errors (exit 2), with
/// nothing written; so is a thread count that rayon would start (`RAYON_NUM_THREADS=100000`).
#[test]
fn malformed_and_contradicting_options_exit_2() {
    let out = scratch("usage2");
    let target = out.join("sweeps");
    let target = target.to_str().expect("utf-8");
    for args in [
        &["sweep", "pp", "--vary", "controller.law.k_c=1:2"][..],
        &["sweep", "pp", "--vary", "controller.law.k_c=1:2:3:4"][..],
        &["sweep", "pp", "--vary", "controller.law.k_c="][..],
        &["sweep", "pp", "--vary", "controller.law.k_c=1,,2"][..],
        &["sweep", "pp", "--horizon", "0"][..],
        &["sweep", "pp", "--horizon", "nan"][..],
        &["sweep", "pp", "--vary", "run.horizon=1,2", "--horizon", "2"][..],
        &[
            "sweep",
            "pp",
            "--vary",
            "controller.law.k_c=1,2",
            "--set",
            "controller.law.k_c=3",
        ][..],
        &["sweep", "pp", "--vary", "name=a,b"][..],
        &["sweep", "pp", "--vary", "monte_carlo.p1=0.1,0.2"][..],
        &["sweep", "pp", "--emit", target][..],
        &[
            "reproduce",
            "--suite",
            "known-lqr",
            "--robustness-controller",
            "nope",
        ][..],
    ] {
        let o = run(args, &out);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {o:?}");
    }
    let o = xtask()
        .args(["run", "pp", "--out"])
        .arg(&out)
        .env("RAYON_NUM_THREADS", "100000")
        .output()
        .expect("runs");
    assert_eq!(o.status.code(), Some(2), "{o:?}");
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("RAYON_NUM_THREADS=100000"),
        "{o:?}"
    );
    assert_eq!(names(&out), Vec::<String>::new(), "nothing written");
    let _ = std::fs::remove_dir_all(&out);
}

/// Files that never end or never open are refused at once: `run /dev/zero` (read until out
/// of memory), a FIFO scenario or `runs.csv` with no writer (blocked forever).
#[cfg(unix)]
#[test]
fn special_files_are_refused_at_once() {
    let out = scratch("special");
    let fifo = out.join("fifo.toml");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .expect("mkfifo")
        .success());
    let fifo = fifo.to_str().expect("utf-8");
    assert_eq!(run_within(&["run", "/dev/zero"], 20).code(), Some(1));
    assert_eq!(run_within(&["run", fifo], 20).code(), Some(1));
    let emit = out.join("emit");
    std::fs::create_dir_all(&emit).expect("folder");
    assert!(Command::new("mkfifo")
        .arg(emit.join("runs.csv"))
        .status()
        .expect("mkfifo")
        .success());
    assert_eq!(
        run_within(&["gather", emit.to_str().expect("utf-8")], 20).code(),
        Some(1)
    );
    let _ = std::fs::remove_dir_all(&out);
}
