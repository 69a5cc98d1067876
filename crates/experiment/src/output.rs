//! Output folders (SPEC §14): whole or absent, one command at a time, and nothing removed that
//! `xtask` did not write.
//!
//! A command never writes into its target folder `T`. [`Staged::begin`] takes the lock `.T.lock`
//! beside it (a file opened without following links, created exclusively, and held by an
//! advisory `flock` that the kernel releases when the process dies, so a killed command never
//! blocks the next one), removes what killed commands left (`.T.staging-<pid>`, `.T.old-<pid>`:
//! only folders of that exact pattern that carry a marker naming `T`, and in them only what the
//! marker lists), and creates the staging folder `.T.staging-<pid>`, which receives every file.
//!
//! Every folder written carries the marker [`MARKER`], a small JSON manifest: which kind of
//! command wrote it ([`Kind`]), for which folder name, and the entries it wrote. Replacing `T`
//! removes only those entries: anything else in `T` (a user's notes, the `results/` that the
//! runs of an `--emit` folder fill) is moved into the new folder before the swap, and a command
//! of another kind (a `run` into a sweep's folder) is refused. A folder without a marker is
//! replaced only when every entry in it is recognisably `xtask`'s own output (folders written
//! before the marker existed); otherwise it is refused, and so are `.`, `..` and the working
//! directory's ancestors.
//!
//! [`Staged::commit`] writes the manifest, then, in one critical section that the signal
//! handler waits for ([`on_signal`]), moves the user's entries across, moves the old `T` aside
//! and renames the staging folder to `T`: `T` is the old complete folder or the new complete
//! one, never a mix. A signal before that section removes the staging folder and the lock (the
//! old `T` stays whole; exit 130 / 143); a signal during or after it lets the command finish
//! with the new result installed. When the old folder cannot be removed afterwards, the new one
//! is still installed, and the leftover is recorded ([`leftovers`]) for the command line to
//! report with [`EXIT_LEFTOVER`].

use std::ffi::{OsStr, OsString};
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read as _, Write as _};
use std::path::{Component, Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

/// The marker file of a folder written by `xtask`: a JSON [manifest](Kind) of what wrote it
/// and the entries it wrote.
pub const MARKER: &str = ".xtask-output";

/// The longest folder name (a scenario's `name`) an output may have: the name plus its
/// temporaries' affixes (`.NAME.staging-<pid>`, 17 bytes more) stays within the 255 bytes of a
/// file name, with room for a sweep's run numbers. The one limit of [`crate::limits`].
pub use crate::limits::MAX_NAME_LEN;

/// The exit code of a command whose new result is installed whole, but whose old result could
/// not be removed (it is left at the path the message names; the next command into the same
/// folder removes it).
pub const EXIT_LEFTOVER: u8 = 5;

/// The first line of a manifest (its format).
const FORMAT: &str = "xtask-output 2";

/// The kind of command that wrote an output folder: a folder is replaced only by a command of
/// its own kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `xtask run`'s `DIR/<name>/`, and a reproduction suite's folder (the same files).
    Run,
    /// `xtask sweep`'s folder (`sweep.csv`, `summary.json`, `SUMMARY.md`, figures).
    Sweep,
    /// `xtask sweep --emit`'s folder (scenario files and `runs.csv`).
    Emit,
    /// `xtask gather`'s folder.
    Gather,
    /// `xtask reproduce`'s `DIR` (the suite folders, `compare/`, `REPORT.md`).
    Reproduce,
}

impl Kind {
    /// The name stored in the manifest.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Kind::Run => "run",
            Kind::Sweep => "sweep",
            Kind::Emit => "sweep --emit",
            Kind::Gather => "gather",
            Kind::Reproduce => "reproduce",
        }
    }
}

/// The content of [`MARKER`].
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Manifest {
    format: String,
    kind: String,
    /// The folder name it was written for (a leftover is recognised by it).
    name: String,
    /// `staging` while the command writes, `done` once its file list is final.
    state: String,
    written_by: String,
    pid: u32,
    /// The entries (files and folders) the command wrote, the marker excepted.
    files: Vec<String>,
}

/// What a folder's marker says.
enum Marker {
    /// No marker (or one that is not a regular file).
    None,
    /// A marker of an earlier version (plain text, no file list).
    Legacy,
    /// A manifest.
    Manifest(Manifest),
}

fn read_marker(dir: &Path) -> Marker {
    let path = dir.join(MARKER);
    let Ok(meta) = std::fs::symlink_metadata(&path) else {
        return Marker::None;
    };
    if !meta.is_file() || meta.len() > 16 * 1024 * 1024 {
        return Marker::None;
    }
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Marker::Legacy;
    };
    match serde_json::from_str::<Manifest>(&text) {
        Ok(m) if m.format == FORMAT => Marker::Manifest(m),
        _ => Marker::Legacy,
    }
}

/// The command line, lossily (for the marker and the lock file's text only; paths are never
/// built from it).
fn command_line() -> String {
    std::env::args_os()
        .map(|a| a.to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join(" ")
}

#[doc(hidden)]
pub fn write_manifest(
    dir: &Path,
    kind: Kind,
    name: &OsStr,
    state: &str,
    files: Vec<String>,
) -> Result<()> {
    let m = Manifest {
        format: FORMAT.into(),
        kind: kind.as_str().into(),
        name: name.to_string_lossy().into_owned(),
        state: state.into(),
        written_by: command_line(),
        pid: std::process::id(),
        files,
    };
    let mut text = serde_json::to_string_pretty(&m)?;
    text.push('\n');
    sim::write_bytes_atomic(dir.join(MARKER), text.as_bytes())?;
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Signals

/// Folders being staged and lock files held by this process, for the signal handler.
static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
/// Held from the first move of a commit to its swap: the signal handler waits for it.
static COMMIT: Mutex<()> = Mutex::new(());
/// Set once a command's result is installed (a commit that is not inside another staging
/// folder): a signal then no longer removes anything, and the command finishes.
static INSTALLED: AtomicBool = AtomicBool::new(false);
/// Signals that reached [`on_signal`], and those it has decided.
static ARRIVED: AtomicUsize = AtomicUsize::new(0);
static DECIDED: AtomicUsize = AtomicUsize::new(0);
/// Old folders that could not be removed after an install, with the reason.
static LEFTOVERS: Mutex<Vec<(PathBuf, String)>> = Mutex::new(Vec::new());

fn register(p: &Path) {
    if let Ok(mut v) = LIVE.lock() {
        v.push(p.to_path_buf());
    }
}

fn unregister(p: &Path) {
    if let Ok(mut v) = LIVE.lock() {
        v.retain(|q| q != p);
    }
}

fn live() -> Vec<PathBuf> {
    // A panicking holder poisons the mutex; the paths are still right.
    LIVE.lock()
        .map_or_else(|e| e.into_inner().clone(), |v| v.clone())
}

/// Removes the folders and lock files registered by live [`Staged`]s and [`Lock`]s.
pub fn remove_live() {
    for p in live().iter().rev() {
        match std::fs::symlink_metadata(p) {
            Ok(m) if m.is_dir() => {
                let _ = std::fs::remove_dir_all(p);
            }
            Ok(_) => {
                let _ = std::fs::remove_file(p);
            }
            Err(_) => {}
        }
    }
}

/// What the signal handler is to do after [`on_signal`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AfterSignal {
    /// Nothing was installed: the unfinished output is removed; exit with `128 + signal`.
    Exit,
    /// The new result is installed: let the command finish (its cleanup and its exit code).
    Finish,
}

/// What a SIGINT / SIGTERM handler calls (from an ordinary thread, not a signal context): waits
/// for a commit in progress, then removes the unfinished output unless a result has been
/// installed.
pub fn on_signal() -> AfterSignal {
    ARRIVED.fetch_add(1, Ordering::SeqCst);
    let guard = COMMIT
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    let after = if INSTALLED.load(Ordering::SeqCst) {
        AfterSignal::Finish
    } else {
        remove_live();
        AfterSignal::Exit
    };
    DECIDED.fetch_add(1, Ordering::SeqCst);
    if after == AfterSignal::Finish {
        drop(guard);
    } else {
        // Hold the lock: the process exits, and no commit may start meanwhile.
        std::mem::forget(guard);
    }
    after
}

/// How many signals have reached [`on_signal`], and how many it has decided (for the
/// commit-step test hook, which waits for its own signal to arrive).
#[must_use]
pub fn signals_seen() -> (usize, usize) {
    (
        ARRIVED.load(Ordering::SeqCst),
        DECIDED.load(Ordering::SeqCst),
    )
}

/// Old folders that could not be removed after their replacement was installed, each with the
/// reason (what the command line reports with [`EXIT_LEFTOVER`]).
#[must_use]
pub fn leftovers() -> Vec<(PathBuf, String)> {
    LEFTOVERS
        .lock()
        .map_or_else(|e| e.into_inner().clone(), |v| v.clone())
}

/// A point of [`Staged::commit`], for a test hook ([`set_commit_hook`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommitPoint {
    /// The manifest is written; nothing of the target has been touched.
    BeforeCommit,
    /// Inside the critical section, before the first move.
    BeforeSwap,
    /// The new folder is in place; the old one is not removed yet.
    AfterSwap,
}

type Hook = fn(CommitPoint, &Path, bool);
static HOOK: OnceLock<Hook> = OnceLock::new();

/// Installs a function called at each [`CommitPoint`] of every commit, with its target and
/// whether that commit is nested in another staging folder (what a command line's test hook uses to signal itself
/// at an exact point of the install). The first call wins.
pub fn set_commit_hook(hook: Hook) {
    let _ = HOOK.set(hook);
}

fn hook(point: CommitPoint, target: &Path, nested: bool) {
    if let Some(h) = HOOK.get() {
        h(point, target, nested);
    }
}

// ---------------------------------------------------------------------------------------------
// Paths

/// `path` made absolute, with `.` and `..` resolved lexically.
fn normalised(path: &Path) -> Result<PathBuf> {
    let abs = std::path::absolute(path)
        .with_context(|| format!("resolving the output folder {}", path.display()))?;
    let mut out = PathBuf::new();
    for c in abs.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    Ok(out)
}

/// `path` absolute, with its longest existing prefix resolved through links and the rest
/// appended lexically (for comparing folders that may not exist yet).
fn resolved(path: &Path) -> Result<PathBuf> {
    let abs = normalised(path)?;
    let mut existing = abs.clone();
    let mut rest = Vec::new();
    loop {
        if let Ok(c) = existing.canonicalize() {
            let mut out = c;
            for r in rest.iter().rev() {
                out.push(r);
            }
            return Ok(out);
        }
        match (
            existing.file_name().map(OsStr::to_os_string),
            existing.parent(),
        ) {
            (Some(n), Some(p)) => {
                rest.push(n);
                existing = p.to_path_buf();
            }
            _ => return Ok(abs),
        }
    }
}

/// Refuses an output folder `out` that is the folder `input` a command reads, or one of its
/// parents, or (unless `inside_allowed`) a folder inside it: replacing it would remove what is
/// being read.
///
/// # Errors
/// That refusal, naming both folders and `what` the input is.
pub fn refuse_overlap(out: &Path, input: &Path, what: &str, inside_allowed: bool) -> Result<()> {
    let (o, i) = (resolved(out)?, resolved(input)?);
    if o == i || i.starts_with(&o) {
        bail!(
            "the output folder {} is {} {what} or holds it; it would be replaced, so choose another output folder",
            out.display(),
            if o == i { "the" } else { "a parent of the" }
        );
    }
    if !inside_allowed && o.starts_with(&i) {
        bail!(
            "the output folder {} is inside {what} {}; choose a folder outside it",
            out.display(),
            input.display()
        );
    }
    Ok(())
}

/// The output root a scenario file's `[output] dir` names, confined to the scenario's folder:
/// relative to the folder of `scenario_file` (the working directory for an embedded scenario,
/// `None`), with no `..`, no absolute path, no `~` and not empty. With `anywhere` the value is
/// taken as written (relative to the working directory).
///
/// # Errors
/// A value outside that rule, naming it and the way to allow it.
pub fn scenario_output_dir(
    dir: &str,
    scenario_file: Option<&Path>,
    anywhere: bool,
) -> Result<PathBuf> {
    if anywhere {
        if dir.is_empty() {
            bail!("`[output] dir` is empty; give a folder name");
        }
        return Ok(PathBuf::from(dir));
    }
    let p = Path::new(dir);
    let refuse = |why: &str| -> Result<PathBuf> {
        bail!(
            "`[output] dir = {dir:?}` {why}; a scenario file may only name a folder below its own (give --out DIR, or --allow-output-dir-anywhere to take the value as written)"
        )
    };
    if dir.trim().is_empty() {
        return refuse("is empty");
    }
    if dir.starts_with('~') {
        return refuse("starts with `~` (not expanded)");
    }
    if p.is_absolute() || p.has_root() {
        return refuse("is an absolute path");
    }
    if p.components()
        .any(|c| matches!(c, Component::ParentDir | Component::Prefix(_)))
    {
        return refuse("climbs out with `..`");
    }
    let base = scenario_file
        .and_then(Path::parent)
        .filter(|b| !b.as_os_str().is_empty())
        .map_or_else(PathBuf::new, Path::to_path_buf);
    Ok(base.join(p))
}

/// `parent` and file name of `target`, refusing paths that cannot be replaced as a folder.
/// `Err` naming the first component of `folder` that exists and is not a folder (an `--out`
/// that is a regular file), instead of the bare "File exists" of `create_dir_all`.
fn refuse_a_file_on_the_way(folder: &Path) -> Result<()> {
    for p in folder.ancestors() {
        match std::fs::metadata(p) {
            Ok(m) if m.is_dir() => return Ok(()),
            Ok(_) => bail!(
                "{} is a file, not a folder: the output folder {} cannot be made below it; choose another --out",
                p.display(),
                folder.display()
            ),
            Err(_) => continue,
        }
    }
    Ok(())
}

fn split(target: &Path) -> Result<(PathBuf, OsString)> {
    let abs = normalised(target)?;
    let Some(name) = abs.file_name().map(OsStr::to_os_string) else {
        bail!(
            "the output folder {} must be a named folder (not the root), because it is replaced whole",
            target.display()
        );
    };
    if let Ok(cwd) = std::env::current_dir() {
        let cwd = cwd.canonicalize().unwrap_or(cwd);
        let canon = abs.canonicalize().unwrap_or_else(|_| abs.clone());
        if cwd.starts_with(&canon) || cwd.starts_with(&abs) {
            bail!(
                "the output folder {} is the working directory or one of its parents; it is replaced whole, so give a folder below it",
                target.display()
            );
        }
    }
    let parent = abs
        .parent()
        .map_or_else(|| PathBuf::from("/"), Path::to_path_buf);
    Ok((parent, name))
}

/// `.NAME<suffix>`, without a lossy conversion of `NAME`.
fn dotted(name: &OsStr, suffix: &str) -> OsString {
    let mut s = OsString::from(".");
    s.push(name);
    s.push(suffix);
    s
}

// ---------------------------------------------------------------------------------------------
// Locks

/// An exclusive lock on the output folder `target` (the file `.NAME.lock` beside it), held
/// until dropped; the lock file is removed then.
#[derive(Debug)]
pub struct Lock {
    path: PathBuf,
    _file: File,
}

#[cfg(unix)]
fn open_lock(path: &Path, create: bool) -> std::io::Result<File> {
    use std::os::unix::fs::OpenOptionsExt;
    let mut o = OpenOptions::new();
    o.read(true)
        .write(true)
        .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC);
    if create {
        o.create_new(true).mode(0o644);
    }
    o.open(path)
}

#[cfg(not(unix))]
fn open_lock(path: &Path, create: bool) -> std::io::Result<File> {
    let mut o = OpenOptions::new();
    o.read(true).write(true);
    if create {
        o.create_new(true);
    }
    o.open(path)
}

#[cfg(unix)]
fn is_link_error(e: &std::io::Error) -> bool {
    e.raw_os_error() == Some(libc::ELOOP)
}

#[cfg(not(unix))]
fn is_link_error(_e: &std::io::Error) -> bool {
    false
}

impl Lock {
    /// Takes the lock of the output folder `target` (`.NAME.lock` beside it), creating its
    /// parent folder.
    ///
    /// # Errors
    /// When another process holds it (with that process's pid), when the lock file is a link
    /// or not a regular file, or on I/O errors.
    pub fn acquire(target: &Path) -> Result<Self> {
        let (parent, name) = split(target)?;
        refuse_a_file_on_the_way(&parent)?;
        std::fs::create_dir_all(&parent)
            .with_context(|| format!("creating {}", parent.display()))?;
        Self::at(parent.join(dotted(&name, ".lock")), target)
    }

    fn at(path: PathBuf, target: &Path) -> Result<Self> {
        let refuse_odd = |what: &str| -> Result<Self> {
            bail!(
                "the lock file {} is {what}, not one xtask made; remove it (xtask never follows or overwrites it)",
                path.display()
            )
        };
        // Created exclusively; an existing file (a finished or killed run's) is opened without
        // following a link, and its flock says whether its run is alive. A lock file removed
        // between our open and our lock belonged to a finished run: try again.
        for _ in 0..100 {
            let mut file = match open_lock(&path, true) {
                Ok(f) => f,
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    match open_lock(&path, false) {
                        Ok(f) => f,
                        Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
                        Err(e) if is_link_error(&e) => return refuse_odd("a symbolic link"),
                        Err(e) => {
                            return Err(e).with_context(|| {
                                format!("opening the lock file {}", path.display())
                            })
                        }
                    }
                }
                Err(e) => {
                    return Err(e)
                        .with_context(|| format!("creating the lock file {}", path.display()))
                }
            };
            if !file.metadata().is_ok_and(|m| m.is_file()) {
                return refuse_odd("not a regular file");
            }
            match file.try_lock() {
                Ok(()) => {}
                Err(TryLockError::WouldBlock) => {
                    let mut holder = String::new();
                    let _ = (&file).take(4096).read_to_string(&mut holder);
                    bail!(
                        "{} is in use by another run ({}); wait for it or choose another output folder",
                        target.display(),
                        holder.trim().lines().next().unwrap_or("pid unknown")
                    );
                }
                Err(TryLockError::Error(e)) => {
                    return Err(e).with_context(|| format!("locking {}", path.display()))
                }
            }
            if !same_file(&file, &path) {
                continue;
            }
            file.set_len(0)
                .and_then(|()| writeln!(file, "pid {}: {}", std::process::id(), command_line()))
                .with_context(|| format!("writing the lock file {}", path.display()))?;
            register(&path);
            return Ok(Self { path, _file: file });
        }
        bail!(
            "could not take the lock {} (it keeps being replaced)",
            path.display()
        )
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        // Removed while still locked, so that nobody locks a file that is about to vanish
        // without noticing (they check that the path is still their file).
        let _ = std::fs::remove_file(&self.path);
        unregister(&self.path);
    }
}

#[cfg(unix)]
fn same_file(file: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), std::fs::symlink_metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_file(_file: &File, path: &Path) -> bool {
    path.exists()
}

// ---------------------------------------------------------------------------------------------
// What a folder holds

/// Whether `name` is a file `xtask` writes into an output folder (for folders written before
/// the marker existed).
fn is_own_output(dir: &Path, name: &str) -> bool {
    const FILES: [&str; 7] = [
        "check.json",
        "metrics.json",
        "trace.csv",
        "sweep.csv",
        "summary.json",
        "SUMMARY.md",
        "runs.csv",
    ];
    if FILES.contains(&name) || name == MARKER || name == ".xtask.lock" {
        return true;
    }
    if name.starts_with('.') && name.contains(".tmp") {
        return true; // a temporary file of an interrupted writer
    }
    if name.ends_with(".svg") || name.ends_with(".png") {
        return true;
    }
    let starts = |head: &str| {
        let mut buf = vec![0; head.len()];
        File::open(dir.join(name))
            .and_then(|mut f| f.read_exact(&mut buf))
            .is_ok_and(|()| buf == head.as_bytes())
    };
    // A reproduction's report, and an emitted scenario (the header comment of `sweep --emit`).
    (name == "REPORT.md" && starts("# Reproduction report\n\nGenerated by `cargo xtask reproduce`"))
        || (name.ends_with(".toml") && starts("# Run "))
}

/// Whether `dir` carries a marker, or is a non-empty folder of folders that do.
fn is_marked_tree(dir: &Path) -> bool {
    if !matches!(read_marker(dir), Marker::None) {
        return true;
    }
    entries(dir).is_ok_and(|v| {
        !v.is_empty()
            && v.iter()
                .all(|(n, t)| t.is_dir() && !matches!(read_marker(&dir.join(n)), Marker::None))
    })
}

/// The entries of an existing folder, split into those its writer made (removed on
/// replacement) and the others (kept).
#[derive(Debug, Default)]
struct Plan {
    own: Vec<OsString>,
    keep: Vec<OsString>,
}

fn entries(dir: &Path) -> Result<Vec<(OsString, std::fs::FileType)>> {
    let mut v = Vec::new();
    for e in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let e = e.with_context(|| format!("reading {}", dir.display()))?;
        let t = e
            .file_type()
            .with_context(|| format!("reading {}", dir.display()))?;
        v.push((e.file_name(), t));
    }
    Ok(v)
}

/// What replacing `target` by a command of `kind` removes and keeps; `None` when it does not
/// exist.
///
/// # Errors
/// A target that is not a folder, was written by another kind of command, or holds foreign
/// entries without a marker.
fn plan(target: &Path, kind: Option<Kind>) -> Result<Option<Plan>> {
    let meta = match std::fs::symlink_metadata(target) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("reading {}", target.display())),
    };
    if !meta.is_dir() {
        bail!(
            "the output folder {} exists and is not a folder{}; remove it or choose another",
            target.display(),
            if meta.file_type().is_symlink() {
                " (a symbolic link)"
            } else {
                ""
            }
        );
    }
    let all = entries(target)?;
    let mut p = Plan::default();
    match read_marker(target) {
        Marker::Manifest(m) => {
            if let Some(k) = kind {
                if m.kind != k.as_str() {
                    bail!(
                        "the output folder {} was written by `xtask {}` (its {MARKER} says so); `xtask {}` does not replace it: remove it or choose another folder",
                        target.display(),
                        m.kind,
                        k.as_str()
                    );
                }
            }
            for (n, _) in all {
                let listed = n == MARKER || m.files.iter().any(|f| OsStr::new(f) == n);
                if listed {
                    p.own.push(n)
                } else {
                    p.keep.push(n)
                }
            }
        }
        Marker::Legacy => {
            for (n, t) in all {
                let own = t.is_file() && n.to_str().is_some_and(|s| is_own_output(target, s));
                if own {
                    p.own.push(n)
                } else {
                    p.keep.push(n)
                }
            }
        }
        Marker::None => {
            for (n, t) in all {
                let own = match n.to_str() {
                    Some(s) if t.is_file() => is_own_output(target, s),
                    // A reproduction root of an earlier version: its suite folders carry
                    // markers, or hold only folders that do (`pp-converged-tried/`).
                    Some(_) if t.is_dir() => is_marked_tree(&target.join(&n)),
                    _ => false,
                };
                if !own {
                    bail!(
                        "the output folder {} holds `{}`, which xtask did not write (it has no {MARKER} marker); it would be replaced, so remove it or choose another folder",
                        target.display(),
                        n.to_string_lossy()
                    );
                }
                p.own.push(n);
            }
        }
    }
    Ok(Some(p))
}

/// Refuses a target that another command's output lists as one of its entries (a suite
/// folder of a reproduction: replacing it alone would leave the report describing other
/// files).
fn refuse_part_of_other(parent: &Path, name: &OsStr, target: &Path) -> Result<()> {
    if let Marker::Manifest(m) = read_marker(parent) {
        if m.state == "done" && m.files.iter().any(|f| OsStr::new(f) == name) {
            bail!(
                "the output folder {} is part of the output of `xtask {}` in {}; replacing it alone would leave that output inconsistent: choose another folder",
                target.display(),
                m.kind,
                parent.display()
            );
        }
    }
    Ok(())
}

/// Removes a killed command's leftover `dir` (a staging or old folder of the target `name`):
/// only when it carries a marker naming `name` (or, without one, holds only `xtask`'s own
/// files), and in it only what its writer made; a folder left holding anything else stays.
fn remove_leftover(dir: &Path, name: &OsStr) {
    let own_name = name.to_string_lossy();
    let plan = match read_marker(dir) {
        Marker::Manifest(m) if m.name != own_name => return,
        Marker::Manifest(m) if m.state == "staging" => {
            let _ = std::fs::remove_dir_all(dir);
            return;
        }
        _ => match plan(dir, None) {
            Ok(Some(p)) => p,
            _ => return,
        },
    };
    remove_entries(dir, &plan.own);
    if std::fs::remove_dir(dir).is_err() && !plan.keep.is_empty() {
        let _ = writeln!(
            std::io::stderr(),
            "note: {} (left by a killed run) holds entries xtask did not write; it is left in place",
            dir.display()
        );
    }
}

fn remove_entries(dir: &Path, names: &[OsString]) -> Option<std::io::Error> {
    let mut first = None;
    // The marker last, so that a partial removal stays recognisable.
    let mut ordered: Vec<&OsString> = names.iter().filter(|n| *n != MARKER).collect();
    if names.iter().any(|n| n == MARKER) {
        ordered.push(names.iter().find(|n| *n == MARKER).expect("present"));
    }
    for n in ordered {
        let p = dir.join(n);
        let r = match std::fs::symlink_metadata(&p) {
            Ok(m) if m.is_dir() => std::fs::remove_dir_all(&p),
            Ok(_) => std::fs::remove_file(&p),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
            Err(e) => Err(e),
        };
        if let Err(e) = r {
            first.get_or_insert(e);
        }
    }
    first
}

/// Whether `n` is `.NAME.staging-<digits>` or `.NAME.old-<digits>`.
fn is_temporary_of(n: &OsStr, name: &OsStr) -> bool {
    let n = n.as_encoded_bytes();
    [".staging-", ".old-"].iter().any(|kind| {
        let prefix = dotted(name, kind);
        let prefix = prefix.as_encoded_bytes();
        n.len() > prefix.len()
            && n.starts_with(prefix)
            && n[prefix.len()..].iter().all(u8::is_ascii_digit)
    })
}

// ---------------------------------------------------------------------------------------------
// Staging

/// A staging folder for the output folder `target`, renamed into place by [`Staged::commit`].
#[derive(Debug)]
pub struct Staged {
    target: PathBuf,
    staging: PathBuf,
    parent: PathBuf,
    name: OsString,
    kind: Kind,
    committed: bool,
    _lock: Lock,
}

impl Staged {
    /// Locks `target`, removes leftovers of killed commands, checks that a command of `kind`
    /// may replace `target` and creates the staging folder beside it.
    ///
    /// # Errors
    /// A folder in use, a folder `xtask` did not write or another kind of command wrote, I/O
    /// errors.
    pub fn begin(target: &Path, kind: Kind) -> Result<Self> {
        let lock = Lock::acquire(target)?;
        let (parent, name) = split(target)?;
        let abs_target = parent.join(&name);
        plan(&abs_target, Some(kind))?;
        refuse_part_of_other(&parent, &name, target)?;
        // Under the lock, every staging or old folder of this target is a killed command's.
        if let Ok(entries) = std::fs::read_dir(&parent) {
            for e in entries.flatten() {
                let n = e.file_name();
                if is_temporary_of(&n, &name) && e.file_type().is_ok_and(|t| t.is_dir()) {
                    remove_leftover(&e.path(), &name);
                }
            }
        }
        let staging = parent.join(dotted(&name, &format!(".staging-{}", std::process::id())));
        std::fs::create_dir(&staging)
            .with_context(|| format!("creating the staging folder {}", staging.display()))?;
        register(&staging);
        write_manifest(&staging, kind, &name, "staging", Vec::new())?;
        Ok(Self {
            target: abs_target,
            staging,
            parent,
            name,
            kind,
            committed: false,
            _lock: lock,
        })
    }

    /// The folder to write into.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// Installs the staging folder as the target: the target's entries that its writer did not
    /// make are moved into the new folder, the old folder is moved aside, the new one renamed
    /// into place, and the old one's own entries removed.
    ///
    /// # Errors
    /// Before the swap (nothing changed: the old target is whole): a target that may no longer
    /// be replaced, an entry to keep whose name the new output also has, I/O errors naming the
    /// folders. After the swap nothing fails: an old folder that cannot be removed is recorded
    /// in [`leftovers`].
    pub fn commit(mut self) -> Result<()> {
        let mut files: Vec<String> = entries(&self.staging)?
            .into_iter()
            .filter(|(n, _)| n != MARKER)
            .map(|(n, _)| n.to_string_lossy().into_owned())
            .collect();
        files.sort();
        write_manifest(&self.staging, self.kind, &self.name, "done", files)?;
        let nested = live()
            .iter()
            .any(|p| p != &self.staging && self.target.starts_with(p));
        hook(CommitPoint::BeforeCommit, &self.target, nested);

        let old = self
            .parent
            .join(dotted(&self.name, &format!(".old-{}", std::process::id())));
        let guard = COMMIT
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        hook(CommitPoint::BeforeSwap, &self.target, nested);
        let own = self.swap(&old)?;
        if !nested {
            INSTALLED.store(true, Ordering::SeqCst);
        }
        self.committed = true;
        unregister(&self.staging);
        drop(guard);
        hook(CommitPoint::AfterSwap, &self.target, nested);

        if let Some(own) = own {
            let e = remove_entries(&old, &own);
            if let Err(e2) = std::fs::remove_dir(&old) {
                let why = e.unwrap_or(e2).to_string();
                if let Ok(mut v) = LEFTOVERS.lock() {
                    v.push((old, why));
                }
            }
        }
        Ok(())
    }

    /// The moves of [`Staged::commit`] (under its critical section): the entries to keep into
    /// the staging folder, the old target aside, the staging folder into place. Every step is
    /// undone when a later one fails. Returns the old folder's own entries, when there was one.
    fn swap(&self, old: &Path) -> Result<Option<Vec<OsString>>> {
        let Some(plan) = plan(&self.target, Some(self.kind))? else {
            std::fs::rename(&self.staging, &self.target).with_context(|| {
                format!(
                    "renaming {} to {}",
                    self.staging.display(),
                    self.target.display()
                )
            })?;
            return Ok(None);
        };
        let mut moved: Vec<&OsString> = Vec::new();
        let undo = |moved: &[&OsString]| {
            for n in moved {
                let _ = std::fs::rename(self.staging.join(n), self.target.join(n));
            }
        };
        for n in &plan.keep {
            let to = self.staging.join(n);
            if std::fs::symlink_metadata(&to).is_ok() {
                undo(&moved);
                bail!(
                    "the output folder {} holds `{}`, which xtask did not write, and the new output has an entry of that name; move it away and run again (nothing was written)",
                    self.target.display(),
                    n.to_string_lossy()
                );
            }
            if let Err(e) = std::fs::rename(self.target.join(n), &to) {
                undo(&moved);
                return Err(e).with_context(|| {
                    format!(
                        "moving `{}`, which xtask did not write, from {} into the new output (nothing was written)",
                        n.to_string_lossy(),
                        self.target.display()
                    )
                });
            }
            moved.push(n);
        }
        if let Err(e) = std::fs::rename(&self.target, old) {
            undo(&moved);
            return Err(e)
                .with_context(|| format!("moving the old {} aside", self.target.display()));
        }
        if let Err(e) = std::fs::rename(&self.staging, &self.target) {
            let _ = std::fs::rename(old, &self.target);
            undo(&moved);
            return Err(e).with_context(|| {
                format!(
                    "renaming {} to {}",
                    self.staging.display(),
                    self.target.display()
                )
            });
        }
        Ok(Some(plan.own))
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.staging);
            unregister(&self.staging);
        }
    }
}
