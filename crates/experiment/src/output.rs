//! Output folders (SPEC §14): whole or absent, one run at a time, nothing stale.
//!
//! A run never writes into its target folder `T`. [`Staged::begin`] takes the lock `.T.lock`
//! beside it (an advisory `flock`, released by the kernel when the process dies, so a killed
//! run never blocks the next one), removes what killed runs left (`.T.staging-*`, `.T.old-*`),
//! and creates the empty staging folder `.T.staging-<pid>`, which receives every file.
//! [`Staged::commit`] moves the old `T` aside, renames the staging folder to `T` and removes the
//! old one: `T` is the old complete folder or the new complete one, never a mix, and holds no
//! file of an earlier run. Dropping a [`Staged`] without committing (an error, a panic) removes
//! the staging folder and the lock file; SIGINT and SIGTERM do the same (the program's handler calls [`remove_live`])
//! and exit with 130 / 143.
//!
//! A second run into the same `T` while the first holds the lock is refused with the first
//! one's pid. A folder that `xtask` did not write (no `.xtask-output` marker and a file that is
//! not one of its outputs) is refused rather than replaced, and so are `.`, `..` and the
//! working directory's ancestors.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::Write as _;
use std::path::{Component, Path, PathBuf};
use std::sync::Mutex;

use anyhow::{bail, Context, Result};

/// The marker file of a folder written by `xtask` (its content says what wrote it).
pub const MARKER: &str = ".xtask-output";

/// Folders being staged and lock files held by this process, for the signal handler.
static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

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

/// Removes the folders and lock files registered by live [`Staged`]s and [`Lock`]s (what a
/// signal handler calls before the process exits).
pub fn remove_live() {
    // A panicking holder poisons the mutex; the paths are still right.
    let v = LIVE
        .lock()
        .map_or_else(|e| e.into_inner().clone(), |v| v.clone());
    for p in v.iter().rev() {
        if p.is_dir() {
            let _ = std::fs::remove_dir_all(p);
        } else {
            let _ = std::fs::remove_file(p);
        }
    }
}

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

/// `parent` and file name of `target`, refusing paths that cannot be replaced as a folder.
fn split(target: &Path) -> Result<(PathBuf, String)> {
    let abs = normalised(target)?;
    if abs.file_name().is_none() {
        bail!(
            "the output folder {} must be a named folder (not the root), because it is replaced whole",
            target.display()
        );
    }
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
    let name = abs
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    Ok((parent, name))
}

/// An exclusive lock on the output folder `target` (the file `.NAME.lock` beside it), held
/// until dropped; the lock file is removed then.
#[derive(Debug)]
pub struct Lock {
    path: PathBuf,
    _file: File,
}

impl Lock {
    /// Takes the lock of the output folder `target` (`.NAME.lock` beside it), creating its
    /// parent folder.
    ///
    /// # Errors
    /// When another process holds it (with that process's pid), or on I/O errors.
    pub fn acquire(target: &Path) -> Result<Self> {
        let (parent, name) = split(target)?;
        std::fs::create_dir_all(&parent)
            .with_context(|| format!("creating {}", parent.display()))?;
        Self::at(parent.join(format!(".{name}.lock")), target)
    }

    /// Takes the lock of a folder whose content is written piece by piece (`reproduce`'s
    /// `DIR`, whose sub-folders are each [`Staged`]): the file `.xtask.lock` inside it.
    ///
    /// # Errors
    /// As [`Lock::acquire`].
    pub fn inside(dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        Self::at(dir.join(".xtask.lock"), dir)
    }

    fn at(path: PathBuf, target: &Path) -> Result<Self> {
        // A lock file removed between our open and our lock belonged to a finished run: open
        // the new one and try again.
        for _ in 0..100 {
            let mut file = OpenOptions::new()
                .create(true)
                .truncate(false)
                .read(true)
                .write(true)
                .open(&path)
                .with_context(|| format!("opening the lock file {}", path.display()))?;
            match file.try_lock() {
                Ok(()) => {}
                Err(TryLockError::WouldBlock) => {
                    let holder = std::fs::read_to_string(&path).unwrap_or_default();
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
                .and_then(|()| {
                    writeln!(
                        file,
                        "pid {}: {}",
                        std::process::id(),
                        std::env::args().collect::<Vec<_>>().join(" ")
                    )
                })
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
    match (file.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_file(_file: &File, path: &Path) -> bool {
    path.exists()
}

/// Whether `name` is a file `xtask` writes into an output folder (for folders written before
/// the marker existed).
fn is_own_output(dir: &Path, name: &str) -> bool {
    const FILES: [&str; 7] = [
        "metrics.json",
        "trace.csv",
        "sweep.csv",
        "summary.json",
        "SUMMARY.md",
        "runs.csv",
        "REPORT.md",
    ];
    if FILES.contains(&name) || name == MARKER {
        return true;
    }
    if name.starts_with('.') && name.contains(".tmp") {
        return true; // a temporary file of an interrupted writer
    }
    if name.ends_with(".svg") || name.ends_with(".png") {
        return true;
    }
    // An emitted scenario starts with the header comment of `sweep --emit`.
    name.ends_with(".toml")
        && std::fs::read_to_string(dir.join(name)).is_ok_and(|t| t.starts_with("# Run "))
}

/// Refuses to replace a folder that `xtask` did not write.
fn check_replaceable(target: &Path) -> Result<()> {
    let meta = match std::fs::symlink_metadata(target) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(e).with_context(|| format!("reading {}", target.display())),
    };
    if !meta.is_dir() {
        bail!(
            "the output folder {} exists and is not a folder; remove it or choose another",
            target.display()
        );
    }
    if target.join(MARKER).is_file() {
        return Ok(());
    }
    let entries =
        std::fs::read_dir(target).with_context(|| format!("reading {}", target.display()))?;
    for e in entries {
        let e = e.with_context(|| format!("reading {}", target.display()))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let is_file = e.file_type().is_ok_and(|t| t.is_file());
        if !(is_file && is_own_output(target, &name)) {
            bail!(
                "the output folder {} holds `{name}`, which xtask did not write; it would be replaced whole, so remove it or choose another folder",
                target.display()
            );
        }
    }
    Ok(())
}

/// A staging folder for the output folder `target`, renamed into place by [`Staged::commit`].
#[derive(Debug)]
pub struct Staged {
    target: PathBuf,
    staging: PathBuf,
    parent: PathBuf,
    name: String,
    committed: bool,
    _lock: Lock,
}

impl Staged {
    /// Locks `target`, removes leftovers of killed runs, checks that `target` may be replaced
    /// and creates the empty staging folder beside it.
    ///
    /// # Errors
    /// A folder in use, a folder `xtask` did not write, I/O errors.
    pub fn begin(target: &Path) -> Result<Self> {
        let lock = Lock::acquire(target)?;
        let (parent, name) = split(target)?;
        check_replaceable(target)?;
        // Under the lock, every staging or old folder of this target is a killed run's.
        let prefixes = [format!(".{name}.staging-"), format!(".{name}.old-")];
        if let Ok(entries) = std::fs::read_dir(&parent) {
            for e in entries.flatten() {
                let n = e.file_name().to_string_lossy().into_owned();
                if prefixes.iter().any(|p| n.starts_with(p.as_str())) {
                    let _ = std::fs::remove_dir_all(e.path());
                }
            }
        }
        let staging = parent.join(format!(".{name}.staging-{}", std::process::id()));
        std::fs::create_dir(&staging)
            .with_context(|| format!("creating the staging folder {}", staging.display()))?;
        register(&staging);
        Ok(Self {
            target: target.to_path_buf(),
            staging,
            parent,
            name,
            committed: false,
            _lock: lock,
        })
    }

    /// The folder to write into.
    #[must_use]
    pub fn path(&self) -> &Path {
        &self.staging
    }

    /// Renames the staging folder to the target, replacing (and removing) the old one.
    ///
    /// # Errors
    /// I/O errors, naming the folders; the old target is put back when the new one cannot be
    /// moved into place.
    pub fn commit(mut self) -> Result<()> {
        let marker = format!(
            "written by `{}` (pid {})\n",
            std::env::args().collect::<Vec<_>>().join(" "),
            std::process::id()
        );
        sim::write_bytes_atomic(self.staging.join(MARKER), marker.as_bytes())?;
        let old = self
            .parent
            .join(format!(".{}.old-{}", self.name, std::process::id()));
        let had_old = self.target.exists();
        if had_old {
            std::fs::rename(&self.target, &old)
                .with_context(|| format!("moving the old {} aside", self.target.display()))?;
        }
        if let Err(e) = std::fs::rename(&self.staging, &self.target) {
            if had_old {
                let _ = std::fs::rename(&old, &self.target);
            }
            return Err(e).with_context(|| {
                format!(
                    "renaming {} to {}",
                    self.staging.display(),
                    self.target.display()
                )
            });
        }
        self.committed = true;
        unregister(&self.staging);
        if had_old {
            std::fs::remove_dir_all(&old)
                .with_context(|| format!("removing the old output {}", old.display()))?;
        }
        Ok(())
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

#[cfg(test)]
mod tests;
