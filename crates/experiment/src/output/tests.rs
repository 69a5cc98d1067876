//! Staged output folders: whole or absent, locked, no leftovers (issue 14 items 1-3).

use super::*;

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
    let staged = Staged::begin(&target).expect("stageable");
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
        let staged = Staged::begin(&target).expect("stageable");
        std::fs::write(staged.path().join(".weights.svg.tmp.1"), "half").expect("partial");
    } // dropped: an error or a panic of the run
    assert_eq!(names(&target), vec!["metrics.json".to_string()]);
    assert_eq!(names(&root), vec!["pp".to_string()]);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_folder_in_use_is_refused() {
    let root = scratch("busy");
    let target = root.join("pp");
    let first = Staged::begin(&target).expect("stageable");
    let e = Staged::begin(&target).expect_err("the folder is in use");
    let msg = format!("{e:#}");
    assert!(
        msg.contains("in use by another run")
            && msg.contains(&format!("pid {}", std::process::id())),
        "{msg}"
    );
    drop(first);
    Staged::begin(&target)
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
    Staged::begin(&target)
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
    let e = Staged::begin(&target).expect_err("foreign content");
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
    Staged::begin(&emit)
        .expect("an earlier --emit")
        .commit()
        .expect("committed");
    std::fs::write(emit.join("my.toml"), "name = \"mine\"\n").expect("user scenario");
    std::fs::remove_file(emit.join(MARKER)).expect("marker");
    assert!(Staged::begin(&emit).is_err(), "a user's scenario file");
    // The working directory and its parents are never replaced.
    let cwd = std::env::current_dir().expect("cwd");
    for p in [cwd.clone(), cwd.join(".."), PathBuf::from(".")] {
        let e = Staged::begin(&p).expect_err("the working directory");
        assert!(format!("{e:#}").contains("working directory"), "{e:#}");
    }
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_reproduction_folder_is_locked_inside() {
    let root = scratch("inside");
    let lock = Lock::inside(&root).expect("lockable");
    assert!(root.join(".xtask.lock").exists());
    assert!(Lock::inside(&root).is_err());
    drop(lock);
    assert!(!root.join(".xtask.lock").exists());
    let _ = std::fs::remove_dir_all(&root);
}
