//! Output folders written as a whole: one writer at a time, never a mix of two runs.
//!
//! A verb that writes a folder ([`stage`]) first takes the folder's lock (a lock file beside
//! it, so a second writer exits 2 naming the process that holds it), then writes everything
//! into a staging folder beside the target, and [`Staged::commit`] swaps it in with one
//! rename. The folder then carries a marker, [`MARKER`], listing the files nashflow wrote:
//!
//! - a folder with the marker is nashflow's own: the next run replaces the files it lists,
//!   without `--force`; any other file in it (a note the user added) is carried over;
//! - a non-empty folder without the marker needs `--force`, which replaces the files of the
//!   same name as the new run's and keeps every other one;
//! - a run that stops early (failed or interrupted) over earlier results leaves them whole and
//!   puts its partial results in `<folder>.partial` beside them.

use crate::exit::{Failure, bad_input};
use anyhow::{Context, anyhow};
use serde::{Deserialize, Serialize};
use std::fs::{self, File, OpenOptions};
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};

/// The marker file of a folder nashflow wrote.
pub const MARKER: &str = ".nashflow-run";

/// The content of [`MARKER`].
#[derive(Serialize, Deserialize, Debug)]
struct Marker {
    /// `nashflow <version>`.
    written_by: String,
    /// The files nashflow wrote (top-level names).
    files: Vec<String>,
    /// False for the partial results of a run that stopped early.
    complete: bool,
}

/// The files a nashflow marker in `dir` lists, or `None` when `dir` has no readable marker.
fn marked_files(dir: &Path) -> Option<Vec<String>> {
    let text = nashflow::scenario::read_text(&dir.join(MARKER), 1 << 20).ok()?;
    serde_json::from_str::<Marker>(&text).ok().map(|m| m.files)
}

/// The user's path (for messages) and the one operated on: absolute, through symlinks.
fn resolve(target: &Path) -> Result<(PathBuf, String), Failure> {
    let refuse = |why: &str| {
        bad_input(anyhow!(
            "output folder {}: {why}; give --out a folder of its own",
            target.display()
        ))
    };
    let absolute = fs::canonicalize(target)
        .or_else(|_| std::path::absolute(target))
        .map_err(|e| refuse(&e.to_string()))?;
    let name = absolute
        .file_name()
        .and_then(|n| n.to_str())
        .ok_or_else(|| refuse("it has no name"))?
        .to_owned();
    let cwd = std::env::current_dir().and_then(fs::canonicalize);
    if cwd.is_ok_and(|c| c.starts_with(&absolute)) {
        return Err(refuse(
            "it is the current folder or contains it, and the folder is replaced as a whole",
        ));
    }
    Ok((absolute, name))
}

/// An exclusive claim on an output folder, held until dropped.
///
/// The lock is an advisory `flock` on `.<name>.lock` beside the folder (std's
/// `File::try_lock`). The file is removed on release; a writer that locked a file another has
/// just removed sees that the path no longer names it, and tries again.
pub struct Lock {
    path: PathBuf,
    _file: File,
}

impl Lock {
    /// Takes the lock of `folder` (its parent is created if missing), or exits 2 naming the
    /// process that holds it.
    pub fn take(folder: &Path) -> Result<Lock, Failure> {
        let (absolute, name) = resolve(folder)?;
        Self::take_resolved(&absolute, &name, folder)
    }

    fn take_resolved(absolute: &Path, name: &str, folder: &Path) -> Result<Lock, Failure> {
        let parent = absolute.parent().unwrap_or(Path::new("/"));
        Self::take_in(parent, name).map_err(|e| match e {
            Held(pid) => bad_input(anyhow!(
                "output folder {} is being written by another nashflow run (process {pid}): wait for it to finish, or give another --out",
                folder.display()
            )),
            Io(e) => bad_input(anyhow!(
                "output folder {} cannot be written: {e}",
                folder.display()
            )),
        })
    }

    fn take_in(parent: &Path, name: &str) -> Result<Lock, LockError> {
        fs::create_dir_all(parent)?;
        let path = parent.join(format!(".{name}.lock"));
        loop {
            let mut file = OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)?;
            match file.try_lock() {
                Ok(()) => {}
                Err(fs::TryLockError::WouldBlock) => {
                    let mut holder = String::new();
                    let _ = file.read_to_string(&mut holder);
                    return Err(Held(holder.trim().to_owned()));
                }
                Err(fs::TryLockError::Error(e)) => return Err(Io(e)),
            }
            if same_file(&file, &path) {
                file.set_len(0)?;
                write!(file, "{}", std::process::id())?;
                return Ok(Lock { path, _file: file });
            }
        }
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        // removed while still locked: see `take_in`
        let _ = fs::remove_file(&self.path);
    }
}

/// Why a lock was not taken.
enum LockError {
    /// Another process holds it (its pid, as it wrote it).
    Held(String),
    Io(io::Error),
}
use LockError::{Held, Io};

impl From<io::Error> for LockError {
    fn from(e: io::Error) -> Self {
        Io(e)
    }
}

#[cfg(unix)]
fn same_file(file: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_file(_: &File, path: &Path) -> bool {
    path.exists()
}

/// For a folder written in place (a sweep's, which `--resume` continues): refuses to write into an existing, non-empty folder unless `force`, and a folder that
/// cannot be written at all (a file in the way, no permission, a name too long), before
/// anything is computed.
pub fn check_in_place(out: &Path, force: bool) -> Result<(), Failure> {
    let non_empty = std::fs::read_dir(out).is_ok_and(|mut d| d.next().is_some());
    if non_empty && !force {
        return Err(bad_input(anyhow::anyhow!(
            "output folder {} already exists and is not empty: pass --force to overwrite it, or --out DIR",
            out.display()
        )));
    }
    probe_writable(out).map_err(|e| {
        bad_input(anyhow::anyhow!(
            "output folder {} cannot be written: {e}",
            out.display()
        ))
    })
}

/// Creates `dir` (and its missing parents), writes and removes a file in it, then removes
/// what it created: the folder is written for real only once there is something to write.
fn probe_writable(dir: &Path) -> std::io::Result<()> {
    let missing: Vec<&Path> = dir
        .ancestors()
        .take_while(|a| !a.as_os_str().is_empty() && std::fs::symlink_metadata(a).is_err())
        .collect();
    std::fs::create_dir_all(dir)?;
    let probe = dir.join(".nashflow-probe");
    let written = std::fs::write(&probe, b"").and_then(|()| std::fs::remove_file(&probe));
    for created in missing {
        let _ = std::fs::remove_dir(created); // deepest first; only the empty ones we made
    }
    written
}

/// What the target held when the run began.
#[derive(Debug)]
enum Previous {
    /// Nothing, or an empty folder.
    Nothing,
    /// A nashflow folder: the files its marker lists.
    Ours(Vec<String>),
    /// A foreign non-empty folder, taken with `--force`.
    Foreign,
}

/// A folder being written: files go to [`Staged::dir`] until [`Staged::commit`].
pub struct Staged {
    target: PathBuf,
    shown: PathBuf,
    name: String,
    staging: PathBuf,
    previous: Previous,
    created: Vec<PathBuf>,
    done: bool,
    lock: Option<Lock>,
}

/// Claims `target` for a verb's output: refuses (exit 2, before anything is computed) a
/// foreign non-empty folder without `force`, a folder held by another run, and a place that
/// cannot be written; creates the staging folder beside it.
pub fn stage(target: &Path, force: bool) -> Result<Staged, Failure> {
    let (absolute, name) = resolve(target)?;
    let parent = absolute.parent().unwrap_or(Path::new("/")).to_path_buf();
    let unwritable = |e: &dyn std::fmt::Display| {
        bad_input(anyhow!(
            "output folder {} cannot be written: {e}",
            target.display()
        ))
    };
    let created: Vec<PathBuf> = parent
        .ancestors()
        .take_while(|a| fs::symlink_metadata(a).is_err())
        .map(Path::to_path_buf)
        .collect();
    let lock = Lock::take_resolved(&absolute, &name, target)?;
    let previous = match fs::symlink_metadata(&absolute) {
        Err(_) => Previous::Nothing,
        Ok(m) if !m.is_dir() => return Err(unwritable(&"a file is in the way")),
        Ok(_) => match marked_files(&absolute) {
            Some(files) => Previous::Ours(files),
            None if is_empty(&absolute).map_err(|e| unwritable(&e))? => Previous::Nothing,
            None if force => Previous::Foreign,
            None => {
                return Err(bad_input(anyhow!(
                    "output folder {} already exists, is not empty and was not written by nashflow: pass --force to replace the files of a run in it, or --out DIR",
                    target.display()
                )));
            }
        },
    };
    remove_stale_staging(&parent, &name);
    let staging = parent.join(format!(".{name}.staging-{}", std::process::id()));
    let staged = Staged {
        target: absolute,
        shown: target.to_path_buf(),
        name,
        staging,
        previous,
        created,
        done: false,
        lock: Some(lock),
    };
    fs::create_dir(&staged.staging).map_err(|e| unwritable(&e))?;
    let probe = staged.staging.join(MARKER);
    fs::write(&probe, b"")
        .and_then(|()| fs::remove_file(&probe))
        .map_err(|e| unwritable(&e))?;
    Ok(staged)
}

fn is_empty(dir: &Path) -> io::Result<bool> {
    Ok(fs::read_dir(dir)?.next().is_none())
}

/// Staging folders of `name` left by a process that was killed: under the lock, no live run
/// owns one.
fn remove_stale_staging(parent: &Path, name: &str) {
    let prefix = format!(".{name}.staging-");
    if let Ok(entries) = fs::read_dir(parent) {
        for entry in entries.flatten() {
            if entry
                .file_name()
                .to_str()
                .is_some_and(|n| n.starts_with(&prefix))
            {
                let _ = fs::remove_dir_all(entry.path());
            }
        }
    }
}

/// Where a committed folder ended up.
pub struct Committed {
    /// The folder that holds the new files (as the user named it, or `<folder>.partial`).
    pub path: PathBuf,
    /// True when earlier results were kept whole and the new ones went to `<folder>.partial`.
    pub beside: bool,
}

impl Staged {
    /// Where the verb writes its files.
    pub fn dir(&self) -> &Path {
        &self.staging
    }

    /// Marks the staged files as nashflow's and puts them in place: in the target, or, for
    /// the partial results (`complete = false`) of a rerun over earlier ones, in
    /// `<folder>.partial`, leaving the earlier results whole.
    pub fn commit(mut self, complete: bool) -> anyhow::Result<Committed> {
        // from here on nothing staged is deleted, whatever fails: the error says where it is
        self.done = true;
        let files = top_level_names(&self.staging)?;
        let marker = Marker {
            written_by: format!("nashflow {}", env!("CARGO_PKG_VERSION")),
            files,
            complete,
        };
        let text = serde_json::to_string_pretty(&marker)? + "\n";
        crate::output::write_atomic(&self.staging.join(MARKER), text.as_bytes())?;
        let keep_old = !complete && !matches!(self.previous, Previous::Nothing);
        let committed = if keep_old {
            let beside = self.beside_path();
            fs::rename(&self.staging, &beside)
                .with_context(|| format!("moving the partial results to {}", beside.display()))?;
            Committed {
                path: display_sibling(&self.shown, &beside),
                beside: true,
            }
        } else {
            self.swap_in(&marker.files)?;
            Committed {
                path: self.shown.clone(),
                beside: false,
            }
        };
        Ok(committed)
    }

    /// `<folder>.partial`, after removing an earlier one nashflow wrote; a foreign folder of
    /// that name is left alone and a name with the process id is used instead.
    fn beside_path(&self) -> PathBuf {
        let parent = self.target.parent().unwrap_or(Path::new("/"));
        let beside = parent.join(format!("{}.partial", self.name));
        if beside.exists() && marked_files(&beside).is_some() {
            let _ = fs::remove_dir_all(&beside);
        }
        if beside.exists() {
            parent.join(format!("{}.partial-{}", self.name, std::process::id()))
        } else {
            beside
        }
    }

    /// Swaps the staging folder in for the target, then carries over the old folder's files
    /// that the new one does not replace.
    fn swap_in(&self, new_files: &[String]) -> anyhow::Result<()> {
        let context = || {
            format!(
                "moving the new results into {} (they are kept in {})",
                self.shown.display(),
                self.staging.display()
            )
        };
        if matches!(self.previous, Previous::Nothing) {
            if self.target.exists() {
                fs::remove_dir(&self.target).with_context(context)?; // empty, checked under the lock
            }
            return fs::rename(&self.staging, &self.target).with_context(context);
        }
        exchange(&self.staging, &self.target).with_context(context)?;
        // the old folder is now at the staging path
        let replaced: &[String] = match &self.previous {
            Previous::Ours(listed) => listed,
            _ => &[],
        };
        for name in top_level_names(&self.staging)? {
            let ours = name == MARKER || replaced.contains(&name) || new_files.contains(&name);
            if !ours {
                fs::rename(self.staging.join(&name), self.target.join(&name))
                    .with_context(|| format!("keeping {name} in {}", self.shown.display()))?;
            }
        }
        fs::remove_dir_all(&self.staging)
            .with_context(|| format!("removing the previous results of {}", self.shown.display()))
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if self.done {
            return;
        }
        let _ = fs::remove_dir_all(&self.staging);
        drop(self.lock.take()); // its file is in the first folder below
        for dir in &self.created {
            let _ = fs::remove_dir(dir); // deepest first; only the empty ones `stage` made
        }
    }
}

/// `beside` shown relative to where the user's path points.
fn display_sibling(shown: &Path, beside: &Path) -> PathBuf {
    match (shown.parent(), beside.file_name()) {
        (Some(p), Some(n)) => p.join(n),
        _ => beside.to_path_buf(),
    }
}

/// The names in `dir`, sorted.
fn top_level_names(dir: &Path) -> io::Result<Vec<String>> {
    let mut names = fs::read_dir(dir)?
        .map(|e| e.map(|e| e.file_name().to_string_lossy().into_owned()))
        .collect::<io::Result<Vec<_>>>()?;
    names.retain(|n| n != MARKER);
    names.sort();
    Ok(names)
}

/// Exchanges two folders in one step (Linux `renameat2(RENAME_EXCHANGE)`), so the target is
/// never absent nor mixed; on filesystems without it (NFS, some FUSE), [`two_renames`].
#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> io::Result<()> {
    use rustix::fs::{CWD, RenameFlags, renameat_with};
    use rustix::io::Errno;
    match renameat_with(CWD, a, CWD, b, RenameFlags::EXCHANGE) {
        Err(Errno::INVAL | Errno::NOSYS | Errno::OPNOTSUPP) => two_renames(a, b),
        other => other.map_err(io::Error::from),
    }
}

/// Elsewhere: [`two_renames`].
#[cfg(not(target_os = "linux"))]
fn exchange(a: &Path, b: &Path) -> io::Result<()> {
    two_renames(a, b)
}

/// Exchanges two folders by renaming one aside: the target is briefly absent but never mixed.
fn two_renames(a: &Path, b: &Path) -> io::Result<()> {
    let aside = a.with_extension("old");
    fs::rename(b, &aside)?;
    fs::rename(a, b)?;
    fs::rename(&aside, a)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fallback swap of filesystems without RENAME_EXCHANGE exchanges the two folders'
    /// contents and leaves nothing aside.
    #[test]
    fn two_renames_exchange_two_folders() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a"), dir.path().join("b"));
        for (d, f) in [(&a, "new.txt"), (&b, "old.txt")] {
            fs::create_dir(d).unwrap();
            fs::write(d.join(f), f).unwrap();
        }
        two_renames(&a, &b).unwrap();
        assert!(b.join("new.txt").is_file() && a.join("old.txt").is_file());
        assert!(!b.join("old.txt").exists() && !a.join("new.txt").exists());
        assert_eq!(top_level_names(dir.path()).unwrap(), ["a", "b"]);
    }
}
