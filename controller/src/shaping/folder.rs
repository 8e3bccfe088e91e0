//! Output folders: one writer per folder, nothing of the user's ever deleted, and files that
//! are either whole or absent.
//!
//! Every folder the tool writes (a run's, a benchmark's, a suite's) keeps a manifest,
//! [`MANIFEST_FILE`]: its kind on the first line, then the name of every file or folder the
//! tool created in it, each listed *before* it is created ([`claim`]; [`write_atomic`] claims
//! for its caller). Only listed names are ever replaced or deleted: a folder that holds
//! anything else is refused, naming the file, whatever flag was given.
//!
//! One writer per folder: the writer holds an advisory lock on [`LOCK_FILE`] ([`FolderLock`],
//! released when the process ends, however it ends); a second writer is refused at once with
//! the holder's process, host, command and start time.
//!
//! A run is finished only when its last file is in place: [`PreparedRun::finish`] writes
//! [`FINISHED_FILE`] after the report, and [`prepare_output_folder`] with
//! [`ExistingOutput::Resume`] keeps a run only when that marker is there.
//!
//! [`prepare_output_folder`] checks and locks a run's folder before any work is spent; the
//! earlier run's files are deleted only by [`PreparedRun::clear`], which the caller runs once
//! the set-up has succeeded, so an `--overwrite` whose set-up fails keeps the old run.

use std::collections::BTreeSet;
use std::fs::{self, File, TryLockError};
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{ControllerError, Result};
use crate::shaping::RunSummary;
use crate::shaping::termination::StopRule;

/// The manifest of a folder the tool writes (module doc).
pub const MANIFEST_FILE: &str = ".sandservo-files";
/// The lock file of a folder being written (module doc).
pub const LOCK_FILE: &str = ".lock";
/// A run's completion marker, written after its last file.
pub const FINISHED_FILE: &str = ".finished";

/// The kind of a run's folder in its manifest.
pub const RUN_FOLDER: &str = "run";

/// What to do with an output folder that already holds files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ExistingOutput {
    /// Refuse (the default): no two runs in one folder.
    #[default]
    Refuse,
    /// Replace the earlier run whole.
    Overwrite,
    /// Keep a finished run and do nothing; replace an unfinished (interrupted, aborted or
    /// torn) one.
    Resume,
}

/// What [`prepare_output_folder`] decided.
#[derive(Debug)]
pub enum OutputFolder {
    /// The folder is locked for this run: run into it ([`PreparedRun::clear`] first).
    Ready(PreparedRun),
    /// The folder holds a finished run (`--resume`): nothing to do.
    Finished {
        /// How that run ended.
        rule: StopRule,
        /// Its iterations.
        k: u32,
    },
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> ControllerError {
    ControllerError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// The tool's own bookkeeping files, never listed in a manifest.
fn is_bookkeeping(name: &str) -> bool {
    name == MANIFEST_FILE || name == LOCK_FILE || name.strip_suffix(".tmp") == Some(MANIFEST_FILE)
}

/// An exclusive hold on a folder (module doc); released on drop or when the process ends.
#[derive(Debug)]
pub struct FolderLock {
    dir: PathBuf,
    // Held for the lock; `None` where the file system has no locks (warned once).
    _file: Option<File>,
}

static NO_LOCK_WARNED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

impl FolderLock {
    /// Creates `dir` if needed and locks it for this process (its command line goes into the
    /// lock file, for the message a second writer gets). A folder another process holds is
    /// refused at once, naming it.
    pub fn acquire(dir: &Path) -> Result<Self> {
        fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
        let path = dir.join(LOCK_FILE);
        let mut file = File::options()
            .create(true)
            .truncate(false)
            .read(true)
            .write(true)
            .open(&path)
            .map_err(|e| io_err(&path, e))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let holder = fs::read_to_string(&path).unwrap_or_default();
                let holder = holder.trim();
                return Err(ControllerError::FolderBusy {
                    path: dir.display().to_string(),
                    holder: if holder.is_empty() {
                        "another process".into()
                    } else {
                        holder.to_string()
                    },
                });
            }
            // Lustre without `flock`, some FUSE file systems: unlocked, and said once.
            Err(TryLockError::Error(e)) if e.kind() == std::io::ErrorKind::Unsupported => {
                if !NO_LOCK_WARNED.swap(true, std::sync::atomic::Ordering::Relaxed) {
                    eprintln!(
                        "warning: {} does not support file locks ({e}); folders are written \
                         unlocked: do not start two commands on one folder",
                        dir.display()
                    );
                }
                return Ok(Self {
                    dir: dir.to_path_buf(),
                    _file: None,
                });
            }
            Err(TryLockError::Error(e)) => return Err(io_err(&path, e)),
        }
        // Who holds it, for the next one's message.
        let since = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs());
        let host = fs::read_to_string("/proc/sys/kernel/hostname")
            .map(|h| h.trim().to_string())
            .unwrap_or_else(|_| "this host".into());
        let what = std::env::args().collect::<Vec<_>>().join(" ");
        let text = format!(
            "pid {} on {host} ({what}), since unix time {since} s\n",
            std::process::id()
        );
        file.set_len(0).map_err(|e| io_err(&path, e))?;
        file.write_all(text.as_bytes())
            .map_err(|e| io_err(&path, e))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            _file: Some(file),
        })
    }

    /// The locked folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

/// The manifest of `dir`: its kind and the names listed, or `None` without one.
pub fn read_manifest(dir: &Path) -> Result<Option<(String, BTreeSet<String>)>> {
    let path = dir.join(MANIFEST_FILE);
    let text = match fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(io_err(&path, e)),
    };
    let mut lines = text.lines();
    let kind = lines
        .next()
        .and_then(|l| l.strip_prefix("# sandservo "))
        .ok_or_else(|| {
            io_err(
                &path,
                "not a sandservo manifest (no `# sandservo KIND` line)",
            )
        })?
        .trim()
        .to_string();
    Ok(Some((
        kind,
        lines
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .map(String::from)
            .collect(),
    )))
}

/// Starts a fresh manifest of `kind` in `dir` (replacing an earlier one).
fn new_manifest(dir: &Path, kind: &str) -> Result<()> {
    let path = dir.join(MANIFEST_FILE);
    let tmp = dir.join(format!("{MANIFEST_FILE}.tmp"));
    fs::write(&tmp, format!("# sandservo {kind}\n")).map_err(|e| io_err(&tmp, e))?;
    fs::rename(&tmp, &path).map_err(|e| io_err(&path, e))
}

/// Lists `path`'s name in its folder's manifest before it is created, when that folder has
/// one (a folder without a manifest is not one the tool keeps: nothing to list). Listing a
/// name twice is harmless.
pub fn claim(path: &Path) -> Result<()> {
    let (Some(dir), Some(name)) = (path.parent(), path.file_name()) else {
        return Ok(());
    };
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    let name = name.to_string_lossy();
    let name = name.strip_suffix(".tmp").unwrap_or(&name);
    if is_bookkeeping(name) || name.contains('\n') {
        return Ok(());
    }
    let Some((_, listed)) = read_manifest(dir)? else {
        return Ok(());
    };
    if listed.contains(name) {
        return Ok(());
    }
    let manifest = dir.join(MANIFEST_FILE);
    let mut f = File::options()
        .append(true)
        .open(&manifest)
        .map_err(|e| io_err(&manifest, e))?;
    // One write per line: appends of one line are not torn on a local file system.
    f.write_all(format!("{name}\n").as_bytes())
        .map_err(|e| io_err(&manifest, e))?;
    f.sync_data().map_err(|e| io_err(&manifest, e))
}

/// The entries of `dir` besides the bookkeeping files (empty when it does not exist).
fn entries(dir: &Path) -> Result<Vec<String>> {
    let mut names: Vec<String> = match fs::read_dir(dir) {
        Ok(rd) => rd
            .map(|e| e.map(|e| e.file_name().to_string_lossy().into_owned()))
            .collect::<std::io::Result<_>>()
            .map_err(|e| io_err(dir, e))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(io_err(dir, e)),
    };
    names.retain(|n| !is_bookkeeping(n));
    names.sort();
    Ok(names)
}

/// Checks that everything in `dir` is the tool's, from a folder of `kind`: returns the
/// entries (besides the bookkeeping files). A name the manifest does not list, a manifest of
/// another kind, or files without a manifest are refused, naming the first such file.
pub fn owned_entries(dir: &Path, kind: &str) -> Result<Vec<String>> {
    let names = entries(dir)?;
    let manifest = read_manifest(dir)?;
    if names.is_empty() {
        if let Some((have, _)) = &manifest
            && have != kind
        {
            return Err(io_err(
                dir,
                format!("is a `{have}` folder, not a `{kind}` one: choose another --out"),
            ));
        }
        return Ok(names);
    }
    let Some((have, listed)) = manifest else {
        // A run folder of a version before the manifests is told apart, and left alone too.
        let older = if names
            .iter()
            .any(|n| n == "summary.json" || n == "table.json")
        {
            " (if an older sandservo wrote it, before folders kept this list, remove it by \
             hand to reuse the name)"
        } else {
            ""
        };
        return Err(io_err(
            dir,
            format!(
                "holds `{}` and has no {MANIFEST_FILE} (the list of files sandservo wrote \
                 there): not touching a folder sandservo did not make; move its files or \
                 choose another --out{older}",
                names[0]
            ),
        ));
    };
    if have != kind {
        return Err(io_err(
            dir,
            format!("is a `{have}` folder, not a `{kind}` one: choose another --out"),
        ));
    }
    let owned = |n: &str| listed.contains(n.strip_suffix(".tmp").unwrap_or(n));
    if let Some(other) = names.iter().find(|n| !owned(n)) {
        return Err(io_err(
            dir,
            format!(
                "holds `{other}`, which sandservo did not write (it is not in {MANIFEST_FILE}): \
                 not touching it; move it or choose another --out"
            ),
        ));
    }
    Ok(names)
}

/// Locks `dir` for a multi-run command of `kind` (`bench-policies`, `suite`, ...) and checks
/// it holds only that command's files (a new or empty folder gets a fresh manifest). The
/// command then claims what it writes ([`claim`], [`write_atomic`]).
pub fn open_command_folder(dir: &Path, kind: &str) -> Result<FolderLock> {
    // Checked before the lock file is made (a refused folder gets nothing), and again under
    // the lock.
    owned_entries(dir, kind)?;
    let lock = FolderLock::acquire(dir)?;
    owned_entries(dir, kind)?;
    if read_manifest(dir)?.is_none() {
        new_manifest(dir, kind)?;
    }
    Ok(lock)
}

/// A run folder locked for one run: the earlier run's files (if any) are still there until
/// [`Self::clear`].
#[derive(Debug)]
pub struct PreparedRun {
    lock: FolderLock,
    stale: Vec<String>,
    cleared: bool,
}

impl PreparedRun {
    /// The folder.
    pub fn dir(&self) -> &Path {
        self.lock.dir()
    }

    /// Whether the folder still holds an earlier run's files.
    pub fn holds_earlier_run(&self) -> bool {
        !self.stale.is_empty()
    }

    /// Deletes the earlier run's files (listed in the manifest, checked when prepared) and
    /// starts a fresh manifest: call once the set-up has succeeded.
    pub fn clear(&mut self) -> Result<()> {
        if self.cleared {
            return Ok(());
        }
        let dir = self.lock.dir().to_path_buf();
        // Checked again: a file may have appeared since.
        let names = owned_entries(&dir, RUN_FOLDER)?;
        for name in &names {
            let path = dir.join(name);
            let removed = if path.is_dir() {
                fs::remove_dir_all(&path)
            } else {
                fs::remove_file(&path)
            };
            removed.map_err(|e| io_err(&path, e))?;
        }
        new_manifest(&dir, RUN_FOLDER)?;
        self.stale.clear();
        self.cleared = true;
        Ok(())
    }

    /// Marks the run finished: its last file is in place.
    pub fn finish(&self) -> Result<()> {
        let path = self.lock.dir().join(FINISHED_FILE);
        write_atomic(&path, b"")
    }

    /// Gives the folder up without a run: removes the bookkeeping files and the folder when
    /// nothing else is in it (a refused or failed set-up leaves no trace; an earlier run is
    /// kept whole).
    pub fn abandon(self) {
        let dir = self.lock.dir().to_path_buf();
        if entries(&dir).is_ok_and(|e| e.is_empty()) {
            let _ = fs::remove_file(dir.join(MANIFEST_FILE));
            let _ = fs::remove_file(dir.join(LOCK_FILE));
            drop(self.lock);
            let _ = fs::remove_dir(&dir);
        }
    }
}

/// Checks and locks `dir` for a run, or says why not (module doc). Nothing is deleted here.
pub fn prepare_output_folder(dir: &Path, existing: ExistingOutput) -> Result<OutputFolder> {
    // Refused before anything is created: a folder that holds someone else's files.
    let names = entries(dir)?;
    if !names.is_empty() && existing == ExistingOutput::Refuse {
        return Err(io_err(
            dir,
            format!(
                "already holds {} file(s) (e.g. {}): pass --overwrite to replace that run, \
                 --resume to keep it if it finished, or another --out",
                names.len(),
                names[0]
            ),
        ));
    }
    owned_entries(dir, RUN_FOLDER)?;
    let lock = FolderLock::acquire(dir)?;
    // Checked again under the lock: another writer may have changed it meanwhile.
    let names = owned_entries(dir, RUN_FOLDER)?;
    if existing == ExistingOutput::Resume
        && let Some((rule, k)) = finished_run(dir)
    {
        return Ok(OutputFolder::Finished { rule, k });
    }
    if read_manifest(dir)?.is_none() {
        new_manifest(dir, RUN_FOLDER)?;
    }
    // Writable? Checked now, not after the sand is built.
    let probe = dir.join(".write-check");
    fs::write(&probe, b"").map_err(|e| io_err(&probe, e))?;
    fs::remove_file(&probe).map_err(|e| io_err(&probe, e))?;
    Ok(OutputFolder::Ready(PreparedRun {
        lock,
        cleared: names.is_empty(),
        stale: names,
    }))
}

/// How the run recorded in `dir/summary.json` ended, if it finished: its completion marker is
/// there (all its files are) and it was not interrupted or aborted.
pub fn finished_run(dir: &Path) -> Option<(StopRule, u32)> {
    if !dir.join(FINISHED_FILE).is_file() {
        return None;
    }
    let text = fs::read_to_string(dir.join("summary.json")).ok()?;
    let summary: RunSummary = serde_json::from_str(&text).ok()?;
    let rule = summary.termination.rule;
    (!matches!(rule, StopRule::Interrupted | StopRule::Aborted))
        .then_some((rule, summary.termination.k))
}

/// Writes `bytes` to `path` whole or not at all: into `path.tmp`, synced, then renamed. The
/// name is listed in the folder's manifest first, when the folder has one ([`claim`]).
/// A path that is a folder is refused before anything is written, and a failed write leaves
/// no temporary behind.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    if path.is_dir() {
        return Err(io_err(path, "is a folder: name a file"));
    }
    claim(path)?;
    let mut tmp = PathBuf::from(path);
    tmp.as_mut_os_string().push(".tmp");
    let written = (|| {
        let mut f = File::create(&tmp).map_err(|e| io_err(&tmp, e))?;
        f.write_all(bytes).map_err(|e| io_err(&tmp, e))?;
        f.sync_all().map_err(|e| io_err(&tmp, e))?;
        drop(f);
        fs::rename(&tmp, path).map_err(|e| io_err(path, e))
    })();
    if written.is_err() {
        let _ = fs::remove_file(&tmp);
    }
    written
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("sandservo-folder-{name}-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        dir
    }

    fn ready(dir: &Path, existing: ExistingOutput) -> PreparedRun {
        match prepare_output_folder(dir, existing).expect("prepared") {
            OutputFolder::Ready(run) => run,
            other => panic!("not ready: {other:?}"),
        }
    }

    #[test]
    fn an_empty_or_missing_folder_is_ready_and_abandoning_it_leaves_nothing() {
        let dir = scratch("ready");
        let run = ready(&dir, ExistingOutput::Refuse);
        assert!(dir.is_dir());
        assert!(!run.holds_earlier_run());
        assert_eq!(entries(&dir).expect("dir"), Vec::<String>::new());
        run.abandon();
        assert!(!dir.exists(), "an abandoned new folder is removed");
    }

    #[test]
    fn files_the_tool_did_not_write_are_never_deleted_whatever_the_flag() {
        // The reproduction: names a run writes, but written by the user.
        let dir = scratch("foreign");
        fs::create_dir_all(&dir).expect("dir");
        for f in [
            "draft.tmp",
            "report.json",
            "report.html",
            "report_figure1.png",
        ] {
            fs::write(dir.join(f), b"mine").expect("file");
        }
        for existing in [ExistingOutput::Resume, ExistingOutput::Overwrite] {
            let err = prepare_output_folder(&dir, existing).expect_err("refused");
            assert!(err.to_string().contains("draft.tmp"), "{err}");
        }
        assert_eq!(entries(&dir).expect("dir").len(), 4, "nothing deleted");
        assert!(!dir.join(LOCK_FILE).exists(), "nothing created either");
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_run_is_replaced_only_by_clear_and_only_its_own_files() {
        let dir = scratch("run");
        let mut run = ready(&dir, ExistingOutput::Refuse);
        run.clear().expect("nothing to clear");
        for f in ["iter_003.png", "report.html", "summary.json"] {
            write_atomic(&dir.join(f), b"old").expect("written");
        }
        drop(run);
        let err = prepare_output_folder(&dir, ExistingOutput::Refuse).expect_err("refused");
        assert!(err.to_string().contains("--overwrite"), "{err}");
        // Unfinished (no marker): resume replaces it, but only once the caller clears.
        let mut run = ready(&dir, ExistingOutput::Resume);
        assert!(run.holds_earlier_run());
        assert!(dir.join("summary.json").exists(), "kept until clear");
        // A file of the user's that appeared meanwhile stops the clear, and is kept.
        fs::write(dir.join("notes.txt"), b"mine").expect("file");
        let err = run.clear().expect_err("foreign file");
        assert!(err.to_string().contains("notes.txt"), "{err}");
        fs::remove_file(dir.join("notes.txt")).expect("rm");
        run.clear().expect("cleared");
        assert_eq!(entries(&dir).expect("dir"), Vec::<String>::new());
        drop(run);
        fs::write(dir.join("notes.txt"), b"mine").expect("file");
        let err = prepare_output_folder(&dir, ExistingOutput::Overwrite).expect_err("foreign");
        assert!(err.to_string().contains("notes.txt"), "{err}");
        assert!(dir.join("notes.txt").exists(), "nothing deleted");
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_second_writer_is_refused_with_the_holder() {
        let dir = scratch("lock");
        let run = ready(&dir, ExistingOutput::Refuse);
        let err = prepare_output_folder(&dir, ExistingOutput::Overwrite).expect_err("busy");
        let msg = err.to_string();
        assert!(
            msg.contains(&format!("pid {}", std::process::id())),
            "{msg}"
        );
        let err = open_command_folder(&dir, RUN_FOLDER).expect_err("busy");
        assert!(matches!(err, ControllerError::FolderBusy { .. }), "{err}");
        drop(run);
        ready(&dir, ExistingOutput::Overwrite).abandon();
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_run_without_its_completion_marker_is_not_finished() {
        let dir = scratch("marker");
        let run = ready(&dir, ExistingOutput::Refuse);
        assert_eq!(finished_run(&dir), None);
        run.finish().expect("marker");
        // The marker alone (no whole summary) is not a finished run either.
        assert_eq!(finished_run(&dir), None);
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn folders_of_another_kind_are_refused() {
        let dir = scratch("kind");
        let lock = open_command_folder(&dir, "bench-policies").expect("opened");
        write_atomic(&dir.join("table.csv"), b"x").expect("written");
        drop(lock);
        let err = prepare_output_folder(&dir, ExistingOutput::Overwrite).expect_err("kind");
        assert!(err.to_string().contains("bench-policies"), "{err}");
        let err = open_command_folder(&dir, "suite").expect_err("kind");
        assert!(err.to_string().contains("bench-policies"), "{err}");
        open_command_folder(&dir, "bench-policies").expect("its own kind");
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn atomic_writes_leave_no_temporary_and_are_listed() {
        let dir = scratch("atomic");
        let _run = ready(&dir, ExistingOutput::Refuse);
        let path = dir.join("summary.json");
        write_atomic(&path, b"{}").expect("written");
        assert_eq!(fs::read(&path).expect("read"), b"{}");
        assert!(!dir.join("summary.json.tmp").exists());
        let (_, listed) = read_manifest(&dir).expect("read").expect("manifest");
        assert!(listed.contains("summary.json"), "{listed:?}");
        // A folder in the file's place: refused, nothing left beside it.
        fs::create_dir_all(dir.join("stats")).expect("dir");
        let err = write_atomic(&dir.join("stats"), b"{}").expect_err("a folder");
        assert!(err.to_string().contains("is a folder"), "{err}");
        assert!(!dir.join("stats.tmp").exists());
        let _ = fs::remove_dir_all(&dir);
    }
}
