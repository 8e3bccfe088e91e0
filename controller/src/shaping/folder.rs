//! A run's output folder: one run per folder, never two mixed, and files that are either whole
//! or absent.
//!
//! [`prepare_output_folder`] decides what to do with the folder before any work is spent:
//! an empty or missing folder is created (and checked writable); a folder that holds files is
//! refused unless the caller asks to replace it ([`ExistingOutput::Overwrite`]) or to skip a
//! finished run ([`ExistingOutput::Resume`]). Only a folder that holds nothing but a run's files
//! is ever replaced, so a mistyped `--out ~` cannot delete anything else. [`write_atomic`]
//! writes through a temporary file and a rename, so a crash never leaves half a summary.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{ControllerError, Result};
use crate::shaping::RunSummary;
use crate::shaping::termination::StopRule;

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
#[derive(Debug, Clone, PartialEq)]
pub enum OutputFolder {
    /// The folder is empty and writable: run.
    Ready,
    /// The folder holds a finished run (`--resume`): nothing to do.
    Finished {
        /// How that run ended.
        rule: StopRule,
        /// Its iterations.
        k: u32,
    },
}

/// File names a run writes (and the temporary names of [`write_atomic`]). The run's report
/// (the `sandservo` crate's `report`) writes only names starting with `report`.
fn is_run_file(name: &str) -> bool {
    matches!(
        name,
        "summary.json" | "events.jsonl" | "desired.png" | "truth.json" | ".write-check"
    ) || (name.starts_with("iter_") && name.ends_with(".png"))
        || (name.starts_with("report")
            && [".html", ".png", ".json"].iter().any(|e| name.ends_with(e)))
        || name.ends_with(".tmp")
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> ControllerError {
    ControllerError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Makes `dir` ready for a run, or says why not (module doc).
pub fn prepare_output_folder(dir: &Path, existing: ExistingOutput) -> Result<OutputFolder> {
    let entries: Vec<String> = match fs::read_dir(dir) {
        Ok(rd) => rd
            .map(|e| e.map(|e| e.file_name().to_string_lossy().into_owned()))
            .collect::<std::io::Result<_>>()
            .map_err(|e| io_err(dir, e))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(io_err(dir, e)),
    };
    if !entries.is_empty() {
        if existing == ExistingOutput::Refuse {
            return Err(io_err(
                dir,
                format!(
                    "already holds {} file(s) (e.g. {}): pass --overwrite to replace that run, \
                     --resume to keep it if it finished, or another --out",
                    entries.len(),
                    entries[0]
                ),
            ));
        }
        if let Some(other) = entries.iter().find(|n| !is_run_file(n)) {
            return Err(io_err(
                dir,
                format!(
                    "holds `{other}`, which no run writes: not replacing a folder that is not \
                     a run folder; choose another --out"
                ),
            ));
        }
        if existing == ExistingOutput::Resume
            && let Some((rule, k)) = finished_run(dir)
        {
            return Ok(OutputFolder::Finished { rule, k });
        }
        for name in &entries {
            let path = dir.join(name);
            fs::remove_file(&path).map_err(|e| io_err(&path, e))?;
        }
    }
    fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
    // Writable? Checked now, not after the sand is built.
    write_atomic(&dir.join(".write-check"), b"")?;
    let probe = dir.join(".write-check");
    fs::remove_file(&probe).map_err(|e| io_err(&probe, e))?;
    Ok(OutputFolder::Ready)
}

/// How the run recorded in `dir/summary.json` ended, if it finished (not interrupted or
/// aborted, and the summary is whole).
fn finished_run(dir: &Path) -> Option<(StopRule, u32)> {
    let text = fs::read_to_string(dir.join("summary.json")).ok()?;
    let summary: RunSummary = serde_json::from_str(&text).ok()?;
    let rule = summary.termination.rule;
    (!matches!(rule, StopRule::Interrupted | StopRule::Aborted))
        .then_some((rule, summary.termination.k))
}

/// Writes `bytes` to `path` whole or not at all: into `path.tmp`, synced, then renamed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut tmp = PathBuf::from(path);
    tmp.as_mut_os_string().push(".tmp");
    let mut f = fs::File::create(&tmp).map_err(|e| io_err(&tmp, e))?;
    f.write_all(bytes).map_err(|e| io_err(&tmp, e))?;
    f.sync_all().map_err(|e| io_err(&tmp, e))?;
    drop(f);
    fs::rename(&tmp, path).map_err(|e| io_err(path, e))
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

    #[test]
    fn an_empty_or_missing_folder_is_ready() {
        let dir = scratch("ready");
        assert_eq!(
            prepare_output_folder(&dir, ExistingOutput::Refuse).expect("ready"),
            OutputFolder::Ready
        );
        assert!(dir.is_dir());
        assert_eq!(fs::read_dir(&dir).expect("dir").count(), 0, "no probe left");
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_folder_with_a_run_is_refused_replaced_or_kept() {
        let dir = scratch("run");
        fs::create_dir_all(&dir).expect("dir");
        fs::write(dir.join("iter_003.png"), b"stale").expect("file");
        // The run's report is part of the run.
        for f in ["report.html", "report_strip.png", "report_data.json"] {
            fs::write(dir.join(f), b"stale").expect("file");
        }
        let err = prepare_output_folder(&dir, ExistingOutput::Refuse).expect_err("refused");
        assert!(err.to_string().contains("--overwrite"), "{err}");
        // Resume with no (whole) summary: the run did not finish, so it is replaced.
        fs::write(dir.join("summary.json"), b"{ torn").expect("file");
        assert_eq!(
            prepare_output_folder(&dir, ExistingOutput::Resume).expect("replaced"),
            OutputFolder::Ready
        );
        assert_eq!(
            fs::read_dir(&dir).expect("dir").count(),
            0,
            "stale files gone"
        );
        fs::write(dir.join("notes.txt"), b"mine").expect("file");
        fs::write(dir.join("report.docx"), b"mine too").expect("file");
        let err = prepare_output_folder(&dir, ExistingOutput::Overwrite).expect_err("foreign");
        let msg = err.to_string();
        assert!(
            msg.contains("notes.txt") || msg.contains("report.docx"),
            "{msg}"
        );
        assert!(dir.join("notes.txt").exists(), "nothing deleted");
        assert!(dir.join("report.docx").exists(), "nothing deleted");
        let _ = fs::remove_dir_all(&dir);
    }

    #[test]
    fn atomic_writes_leave_no_temporary() {
        let dir = scratch("atomic");
        fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("summary.json");
        write_atomic(&path, b"{}").expect("written");
        assert_eq!(fs::read(&path).expect("read"), b"{}");
        assert!(!dir.join("summary.json.tmp").exists());
        let _ = fs::remove_dir_all(&dir);
    }
}
