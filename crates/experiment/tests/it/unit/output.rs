//! Staged output folders: whole or absent, locked, no leftovers, and nothing removed that xtask
//! did not write.

use experiment::output::*;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("xtask-output-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch folder");
    d
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .expect("readable")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn a_committed_folder_replaces_the_old_one_whole() {
    let root = scratch("commit");
    let target = root.join("pp");
    std::fs::create_dir_all(&target).expect("old folder");
    for f in ["metrics.json", "weights.svg", "buffer.png"] {
        std::fs::write(target.join(f), "old").expect("old file");
    }
    let staged = Staged::begin(&target, Kind::Run).expect("stageable");
    std::fs::write(staged.path().join("metrics.json"), "new").expect("new file");
    // Until the commit the target is the old folder, untouched.
    assert_eq!(
        std::fs::read_to_string(target.join("metrics.json")).expect("old"),
        "old"
    );
    staged.commit().expect("committed");
    assert_eq!(
        names(&target),
        vec![MARKER.to_string(), "metrics.json".into()]
    );
    assert_eq!(
        std::fs::read_to_string(target.join("metrics.json")).expect("new"),
        "new"
    );
    // Nothing beside it: no staging folder, no old folder, no lock file.
    assert_eq!(names(&root), vec!["pp".to_string()]);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn an_abandoned_run_leaves_the_old_folder_and_nothing_else() {
    let root = scratch("drop");
    let target = root.join("pp");
    std::fs::create_dir_all(&target).expect("old folder");
    std::fs::write(target.join("metrics.json"), "old").expect("old file");
    {
        let staged = Staged::begin(&target, Kind::Run).expect("stageable");
        std::fs::write(staged.path().join(".weights.svg.tmp.1"), "half").expect("partial");
    } // dropped: an error or a panic of the run
    assert_eq!(names(&target), vec!["metrics.json".to_string()]);
    assert_eq!(names(&root), vec!["pp".to_string()]);
    let _ = std::fs::remove_dir_all(&root);
}

/// `--out` naming a regular file (or a path below one) is refused with what it is, not with
/// `create_dir_all`'s "File exists (os error 17)".
#[test]
fn an_output_root_that_is_a_file_is_named_as_one() {
    let root = scratch("file-root");
    let file = root.join("results.txt");
    std::fs::write(&file, "mine").expect("a user's file");
    for target in [file.join("pp"), file.join("deeper").join("pp")] {
        let e = Staged::begin(&target, Kind::Run).expect_err("below a file");
        let msg = format!("{e:#}");
        assert!(
            msg.contains("is a file, not a folder") && !msg.contains("os error 17"),
            "{msg}"
        );
    }
    assert_eq!(std::fs::read_to_string(&file).expect("kept"), "mine");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_folder_in_use_is_refused() {
    let root = scratch("busy");
    let target = root.join("pp");
    let first = Staged::begin(&target, Kind::Run).expect("stageable");
    let e = Staged::begin(&target, Kind::Run).expect_err("the folder is in use");
    let msg = format!("{e:#}");
    assert!(
        msg.contains("in use by another run")
            && msg.contains(&format!("pid {}", std::process::id())),
        "{msg}"
    );
    drop(first);
    Staged::begin(&target, Kind::Run)
        .expect("free again")
        .commit()
        .expect("committed");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn leftovers_of_killed_runs_are_removed() {
    let root = scratch("leftovers");
    let target = root.join("sweep");
    for d in [".sweep.staging-999999", ".sweep.old-42"] {
        std::fs::create_dir_all(root.join(d)).expect("leftover");
        std::fs::write(root.join(d).join(".weights.svg.tmp.7"), "x").expect("leftover file");
    }
    // A lock file left by a killed run is not locked: it does not block.
    std::fs::write(root.join(".sweep.lock"), "pid 999999: killed").expect("stale lock");
    Staged::begin(&target, Kind::Run)
        .expect("stageable")
        .commit()
        .expect("committed");
    assert_eq!(names(&root), vec!["sweep".to_string()]);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_folder_xtask_did_not_write_is_not_replaced() {
    let root = scratch("foreign");
    let target = root.join("results");
    std::fs::create_dir_all(target.join("mine")).expect("user folder");
    std::fs::write(target.join("notes.txt"), "mine").expect("user file");
    let e = Staged::begin(&target, Kind::Run).expect_err("foreign content");
    assert!(
        format!("{e:#}").contains("which xtask did not write"),
        "{e:#}"
    );
    // An emitted run file is recognised by its header; a user's scenario is not.
    let emit = root.join("runs");
    std::fs::create_dir_all(&emit).expect("emit folder");
    std::fs::write(
        emit.join("pp-0001.toml"),
        "# Run 1 of `cargo xtask sweep`\n",
    )
    .expect("run");
    std::fs::write(emit.join("runs.csv"), "run,seed,file\n").expect("manifest");
    Staged::begin(&emit, Kind::Emit)
        .expect("an earlier --emit")
        .commit()
        .expect("committed");
    std::fs::write(emit.join("my.toml"), "name = \"mine\"\n").expect("user scenario");
    std::fs::remove_file(emit.join(MARKER)).expect("marker");
    assert!(
        Staged::begin(&emit, Kind::Emit).is_err(),
        "a user's scenario file"
    );
    // The working directory and its parents are never replaced.
    let cwd = std::env::current_dir().expect("cwd");
    for p in [cwd.clone(), cwd.join(".."), PathBuf::from(".")] {
        let e = Staged::begin(&p, Kind::Run).expect_err("the working directory");
        assert!(format!("{e:#}").contains("working directory"), "{e:#}");
    }
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn entries_xtask_did_not_write_survive_a_replacement() {
    let root = scratch("keep");
    let target = root.join("pp");
    let first = Staged::begin(&target, Kind::Run).expect("stageable");
    std::fs::write(first.path().join("metrics.json"), "old").expect("file");
    std::fs::write(first.path().join("weights.svg"), "old").expect("file");
    first.commit().expect("committed");
    // The user adds a note and a folder; the next run has no figures.
    std::fs::write(target.join("notes.txt"), "mine").expect("user file");
    std::fs::create_dir(target.join("analysis")).expect("user folder");
    std::fs::write(target.join("analysis/fit.py"), "mine").expect("user file");
    let second = Staged::begin(&target, Kind::Run).expect("stageable");
    std::fs::write(second.path().join("metrics.json"), "new").expect("file");
    second.commit().expect("committed");
    assert_eq!(
        names(&target),
        vec![
            MARKER.to_string(),
            "analysis".into(),
            "metrics.json".into(),
            "notes.txt".into()
        ]
    );
    assert_eq!(
        std::fs::read_to_string(target.join("analysis/fit.py")).expect("kept"),
        "mine"
    );
    assert_eq!(
        std::fs::read_to_string(target.join("metrics.json")).expect("new"),
        "new"
    );
    assert_eq!(names(&root), vec!["pp".to_string()]);
    // A kept entry whose name the new output also has: refused, nothing changed.
    std::fs::write(target.join("trace.csv"), "mine").expect("user file");
    let third = Staged::begin(&target, Kind::Run).expect("stageable");
    std::fs::write(third.path().join("trace.csv"), "new").expect("file");
    let e = third.commit().expect_err("a collision");
    assert!(
        format!("{e:#}").contains("`trace.csv`, which xtask did not write"),
        "{e:#}"
    );
    assert_eq!(
        std::fs::read_to_string(target.join("trace.csv")).expect("kept"),
        "mine"
    );
    assert_eq!(
        std::fs::read_to_string(target.join("metrics.json")).expect("old"),
        "new"
    );
    assert_eq!(names(&root), vec!["pp".to_string()]);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_folder_of_another_kind_is_refused() {
    let root = scratch("kind");
    let target = root.join("sw");
    Staged::begin(&target, Kind::Sweep)
        .expect("stageable")
        .commit()
        .expect("committed");
    let e = Staged::begin(&target, Kind::Run).expect_err("a sweep's folder");
    let msg = format!("{e:#}");
    assert!(
        msg.contains("written by `xtask sweep`") && msg.contains("`xtask run` does not"),
        "{msg}"
    );
    assert!(Staged::begin(&target, Kind::Gather).is_err());
    Staged::begin(&target, Kind::Sweep)
        .expect("its own kind")
        .commit()
        .expect("committed");
    // A suite folder of a reproduction is part of it.
    let repro = root.join("repro");
    let r = Staged::begin(&repro, Kind::Reproduce).expect("stageable");
    let inner = Staged::begin(&r.path().join("pp"), Kind::Run).expect("nested");
    inner.commit().expect("committed");
    r.commit().expect("committed");
    let e = Staged::begin(&repro.join("pp"), Kind::Run).expect_err("part of a reproduction");
    assert!(
        format!("{e:#}").contains("part of the output of `xtask reproduce`"),
        "{e:#}"
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[cfg(unix)]
#[test]
fn a_linked_lock_file_is_never_followed() {
    let root = scratch("link");
    let victim = root.join("important");
    std::fs::write(&victim, "precious").expect("victim");
    let d = root.join("d");
    std::fs::create_dir(&d).expect("root");
    std::os::unix::fs::symlink(&victim, d.join(".pp.lock")).expect("link");
    let e = Staged::begin(&d.join("pp"), Kind::Run).expect_err("a linked lock");
    assert!(format!("{e:#}").contains("symbolic link"), "{e:#}");
    assert_eq!(
        std::fs::read_to_string(&victim).expect("victim"),
        "precious"
    );
    // A dangling link is not created through either.
    std::fs::remove_file(d.join(".pp.lock")).expect("link");
    std::os::unix::fs::symlink(root.join("new-file"), d.join(".pp.lock")).expect("link");
    assert!(Staged::begin(&d.join("pp"), Kind::Run).is_err());
    assert!(!root.join("new-file").exists());
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn the_cleanup_removes_only_its_own_temporaries() {
    let root = scratch("own-temps");
    // A finished output whose folder is named like a temporary of `pp`.
    let lookalike = root.join(".pp.staging-1");
    let s = Staged::begin(&lookalike, Kind::Sweep).expect("stageable");
    std::fs::write(s.path().join("sweep.csv"), "result").expect("file");
    s.commit().expect("committed");
    // User folders with the pattern's prefix, or the pattern but no marker.
    for (d, f) in [
        (".pp.staging-abc", "notes.txt"),
        (".pp.old-7", "thesis.tex"),
    ] {
        std::fs::create_dir(root.join(d)).expect("user folder");
        std::fs::write(root.join(d).join(f), "mine").expect("user file");
    }
    // A real leftover: a killed run's staging folder.
    let killed = root.join(".pp.staging-99999999");
    std::fs::create_dir(&killed).expect("leftover");
    write_manifest(&killed, Kind::Run, OsStr::new("pp"), "staging", Vec::new()).expect("marker");
    std::fs::write(killed.join("trace.csv"), "half").expect("file");
    Staged::begin(&root.join("pp"), Kind::Run)
        .expect("stageable")
        .commit()
        .expect("committed");
    assert_eq!(
        names(&root),
        vec![
            ".pp.old-7".to_string(),
            ".pp.staging-1".into(),
            ".pp.staging-abc".into(),
            "pp".into()
        ]
    );
    assert_eq!(
        std::fs::read_to_string(lookalike.join("sweep.csv")).expect("kept"),
        "result"
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn an_output_may_not_replace_its_input() {
    let root = scratch("overlap");
    let e = root.join("E");
    std::fs::create_dir_all(e.join("results")).expect("input");
    assert!(refuse_overlap(&e, &e, "the emit folder", true).is_err());
    assert!(refuse_overlap(&root, &e, "the emit folder", true).is_err());
    assert!(refuse_overlap(
        &e.join("results/pp-0001"),
        &e.join("results"),
        "the results",
        false
    )
    .is_err());
    assert!(refuse_overlap(
        &e.join("./results/../results"),
        &e.join("results"),
        "the results",
        false
    )
    .is_err());
    refuse_overlap(&e.join("sweep"), &e, "the emit folder", true).expect("the default");
    refuse_overlap(&root.join("other"), &e, "the emit folder", true).expect("beside it");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_scenario_names_only_a_folder_below_its_own() {
    let file = Path::new("studies/a/pp.toml");
    assert_eq!(
        scenario_output_dir("out", Some(file), false).expect("below"),
        PathBuf::from("studies/a/out")
    );
    assert_eq!(
        scenario_output_dir("out/x", None, false).expect("cwd"),
        PathBuf::from("out/x")
    );
    for bad in ["/", "/tmp/x", "../../x", "a/../../x", "~/xt", "~", "", "  "] {
        let e = scenario_output_dir(bad, Some(file), false).expect_err(bad);
        assert!(
            format!("{e:#}").contains("--allow-output-dir-anywhere"),
            "{bad}: {e:#}"
        );
    }
    assert_eq!(
        scenario_output_dir("../x", Some(file), true).expect("allowed"),
        PathBuf::from("../x")
    );
    assert!(scenario_output_dir("", Some(file), true).is_err());
}

/// Makes the old folder of a target named `unremovable` impossible to remove (even for root):
/// it is swapped for a plain file right after the install.
fn break_old_folder(point: CommitPoint, target: &Path, _nested: bool) {
    if point == CommitPoint::AfterSwap && target.file_name() == Some(OsStr::new("unremovable")) {
        let old = target.with_file_name(format!(".unremovable.old-{}", std::process::id()));
        if !old.is_dir() {
            return; // the first install: no old folder
        }
        let aside = target.with_file_name("old-folder-moved");
        std::fs::rename(&old, aside).expect("old folder");
        std::fs::write(&old, "not a folder").expect("a file in its place");
    }
}

#[test]
fn an_old_folder_that_cannot_be_removed_is_recorded() {
    set_commit_hook(break_old_folder);
    let root = scratch("unremovable");
    let target = root.join("unremovable");
    let first = Staged::begin(&target, Kind::Run).expect("stageable");
    std::fs::write(first.path().join("metrics.json"), "old").expect("file");
    first.commit().expect("committed");
    let second = Staged::begin(&target, Kind::Run).expect("stageable");
    std::fs::write(second.path().join("metrics.json"), "new").expect("file");
    second.commit().expect("installed: not an error");
    assert_eq!(
        std::fs::read_to_string(target.join("metrics.json")).expect("new"),
        "new"
    );
    let old = root.join(format!(".unremovable.old-{}", std::process::id()));
    assert!(
        leftovers()
            .iter()
            .any(|(p, why)| p == &old && !why.is_empty()),
        "{:?}",
        leftovers()
    );
    let _ = std::fs::remove_dir_all(&root);
}
