//! Every case of a file replayed into an output folder: one worker per core, each with its own
//! renderer; one writer appends a line per finished case (flushed), so a run stopped at any
//! point resumes where it stopped, and a folder is only ever resumed with the settings it was
//! started with.

use std::collections::HashSet;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use super::cases::PushCase;
use super::replay::{ReplaySettings, Replayer, bed_box_px};

/// The simulated edges, one line per case: `{"id": ..., "after_px": [[u, v], ...]}`.
pub const REPLAYS: &str = "replays.jsonl";
/// Grains and wall time per case, one line per case.
pub const TIMINGS: &str = "timings.jsonl";
/// The settings the folder was started with.
pub const SETTINGS: &str = "settings.json";
/// The last camera image of each case (and its overlay, from the report).
pub const IMAGES: &str = "images";

/// One line of [`REPLAYS`], in exactly this format (other real pushes are scored from it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReplayLine {
    /// The case's id.
    pub id: String,
    /// The simulated edge, an ordered polyline sampled every <= 5 px.
    pub after_px: Vec<[f64; 2]>,
}

/// One line of [`TIMINGS`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimingLine {
    /// The case's id.
    pub id: String,
    /// Grains in its bed.
    pub grains: usize,
    /// Wall-clock seconds on one worker.
    pub seconds: f64,
    /// Of which building and settling the bed, s.
    #[serde(default)]
    pub bed_s: f64,
    /// Of which the push, s (the rest: the camera and the vision).
    #[serde(default)]
    pub push_s: f64,
}

/// What a call of [`replay_cases`] did.
#[derive(Debug, Clone, Default)]
pub struct RunOutcome {
    /// Cases found done in the folder.
    pub resumed: usize,
    /// Cases replayed now.
    pub replayed: usize,
    /// Cases that failed, with why (not written: a rerun tries them again).
    pub failed: Vec<(String, String)>,
}

/// Reads a JSON-lines file of `T` written by this module; a last line cut short by a stop is
/// dropped (it is rewritten on resume), any other bad line is an error.
pub fn read_lines<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<Vec<T>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let text = crate::scenes::read_text_capped(path, super::cases::MAX_CASES_FILE_BYTES * 4)
        .map_err(anyhow::Error::msg)
        .with_context(|| format!("reading {}", path.display()))?;
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    let complete = text.ends_with('\n');
    let mut out = Vec::with_capacity(lines.len());
    for (i, line) in lines.iter().enumerate() {
        match serde_json::from_str(line) {
            Ok(v) => out.push(v),
            Err(_) if i + 1 == lines.len() && !complete => break,
            Err(e) => bail!("{} line {}: {e}", path.display(), i + 1),
        }
    }
    Ok(out)
}

/// Rewrites `path` with only its complete lines (after a stop cut the last one short), so
/// that appends start on a fresh line. Nothing else of the file changes.
fn drop_cut_line(path: &Path) -> Result<()> {
    if !path.exists() {
        return Ok(());
    }
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    if text.is_empty() || text.ends_with('\n') {
        return Ok(());
    }
    let keep = text.rfind('\n').map_or(0, |i| i + 1);
    let file = std::fs::OpenOptions::new()
        .write(true)
        .open(path)
        .with_context(|| format!("opening {}", path.display()))?;
    file.set_len(keep as u64)
        .with_context(|| format!("truncating {}", path.display()))?;
    Ok(())
}

/// Opens (or creates) `dir` for `settings`: a new or empty folder is started, a folder
/// started with the same settings is resumed, anything else is refused untouched. The folder
/// is locked for the caller while the returned lock lives (one writer per folder: a second
/// replay into it is refused, naming the first).
pub fn open_folder(
    dir: &Path,
    settings: &ReplaySettings,
) -> Result<sandservo_controller::shaping::FolderLock> {
    check_folder(dir, settings)?;
    let lock = sandservo_controller::shaping::FolderLock::acquire(dir)
        .with_context(|| format!("replay folder {}", dir.display()))?;
    // Checked again under the lock.
    check_folder(dir, settings)?;
    let settings_path = dir.join(SETTINGS);
    if !settings_path.exists() {
        std::fs::create_dir_all(dir.join(IMAGES))
            .with_context(|| format!("creating {}", dir.display()))?;
        std::fs::write(&settings_path, serde_json::to_string_pretty(settings)?)
            .with_context(|| format!("writing {}", settings_path.display()))?;
    }
    Ok(lock)
}

/// [`open_folder`]'s check: a replay folder of `settings`, or a new or empty one.
fn check_folder(dir: &Path, settings: &ReplaySettings) -> Result<()> {
    let settings_path = dir.join(SETTINGS);
    if settings_path.exists() {
        let text = std::fs::read_to_string(&settings_path)
            .with_context(|| format!("reading {}", settings_path.display()))?;
        let had: ReplaySettings = serde_json::from_str(&text).with_context(|| {
            format!(
                "{}: not a replay folder's settings",
                settings_path.display()
            )
        })?;
        if &had != settings {
            bail!(
                "{} was started with other settings ({}): replay into a new folder, or remove \
                 it to start again",
                dir.display(),
                settings_path.display()
            );
        }
        return Ok(());
    }
    if dir.exists() {
        let entries =
            std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))?;
        for e in entries {
            let name = e?.file_name();
            // The lock (and images/) of a replay that stopped before its settings were
            // written are its own.
            if name != sandservo_controller::shaping::LOCK_FILE && name != IMAGES {
                bail!(
                    "{} exists and is not a replay folder (no {SETTINGS}; it holds {}): \
                     nothing written; name a new or empty folder",
                    dir.display(),
                    name.to_string_lossy()
                );
            }
        }
    }
    Ok(())
}

/// Replays every case not yet in `dir` on `jobs` workers, appending to [`REPLAYS`] and
/// [`TIMINGS`] as each finishes and saving its last image; `progress(done, total, id)` after
/// each. The folder must have been opened with [`open_folder`].
pub fn replay_cases(
    cases: &[PushCase],
    settings: &ReplaySettings,
    dir: &Path,
    jobs: usize,
    progress: &(dyn Fn(usize, usize, &str) + Sync),
) -> Result<RunOutcome> {
    let replays_path = dir.join(REPLAYS);
    let timings_path = dir.join(TIMINGS);
    drop_cut_line(&replays_path)?;
    drop_cut_line(&timings_path)?;
    let done: HashSet<String> = read_lines::<ReplayLine>(&replays_path)?
        .into_iter()
        .map(|l| l.id)
        .collect();
    let mut todo: Vec<&PushCase> = cases.iter().filter(|c| !done.contains(&c.id)).collect();
    // The largest beds first (a bed's cost grows with its area), so that no worker is left
    // with a long case while the others idle at the end.
    let area = |c: &PushCase| {
        let b = bed_box_px(c, settings);
        (b[2] - b[0]) * (b[3] - b[1])
    };
    todo.sort_by(|a, b| area(b).total_cmp(&area(a)));
    let mut outcome = RunOutcome {
        resumed: cases.len() - todo.len(),
        ..RunOutcome::default()
    };
    if todo.is_empty() {
        return Ok(outcome);
    }
    let open = |p: &PathBuf| {
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(p)
            .with_context(|| format!("opening {}", p.display()))
    };
    let writer = Mutex::new((open(&replays_path)?, open(&timings_path)?));
    let next = AtomicUsize::new(0);
    let finished = AtomicUsize::new(outcome.resumed);
    let failed = Mutex::new(Vec::new());
    let replayed = AtomicUsize::new(0);
    let total = cases.len();
    let jobs = jobs.clamp(1, todo.len());
    let worker = || -> Result<()> {
        let mut replayer = Replayer::new()?;
        loop {
            let i = next.fetch_add(1, Ordering::SeqCst);
            let Some(case) = todo.get(i) else {
                return Ok(());
            };
            match replayer.replay(case, settings) {
                Ok(r) => {
                    let image_path = dir.join(IMAGES).join(format!("{}.png", file_stem(&r.id)));
                    r.image
                        .save(&image_path)
                        .with_context(|| format!("writing {}", image_path.display()))?;
                    let line = serde_json::to_string(&ReplayLine {
                        id: r.id.clone(),
                        after_px: r.after_px,
                    })?;
                    let timing = serde_json::to_string(&TimingLine {
                        id: r.id.clone(),
                        grains: r.grains,
                        seconds: r.seconds,
                        bed_s: r.bed_s,
                        push_s: r.push_s,
                    })?;
                    let mut w = writer
                        .lock()
                        .unwrap_or_else(std::sync::PoisonError::into_inner);
                    // The timing first: a case is done once its replay line is whole.
                    writeln!(w.1, "{timing}")?;
                    w.1.flush()?;
                    writeln!(w.0, "{line}")?;
                    w.0.flush()?;
                    replayed.fetch_add(1, Ordering::SeqCst);
                }
                Err(e) => failed
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner)
                    .push((case.id.clone(), format!("{e:#}"))),
            }
            let n = finished.fetch_add(1, Ordering::SeqCst) + 1;
            progress(n, total, &case.id);
        }
    };
    let results: Vec<Result<()>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..jobs).map(|_| s.spawn(worker)).collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("a replay worker panicked")))
            })
            .collect()
    });
    for r in results {
        r?;
    }
    outcome.replayed = replayed.into_inner();
    in_case_order(&replays_path, cases)?;
    outcome.failed = failed
        .into_inner()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    Ok(outcome)
}

/// Rewrites `path` (one JSON line per case, appended as workers finished) in the cases'
/// order, lines of ids not among `cases` last in their order: a reader sees the file it gave.
/// Written beside and renamed over, so that an interruption leaves the old file whole.
fn in_case_order(path: &Path, cases: &[PushCase]) -> Result<()> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let rank: std::collections::HashMap<&str, usize> = cases
        .iter()
        .enumerate()
        .map(|(i, c)| (c.id.as_str(), i))
        .collect();
    let mut lines: Vec<(usize, &str)> = text
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            let id = serde_json::from_str::<ReplayLine>(l).map(|r| r.id).ok();
            let at = id
                .and_then(|id| rank.get(id.as_str()).copied())
                .unwrap_or(usize::MAX);
            (at, l)
        })
        .collect();
    // Stable: lines of unknown ids keep their order.
    lines.sort_by_key(|l| l.0);
    let tmp = path.with_extension("jsonl.tmp");
    let mut out = String::with_capacity(text.len());
    for (_, l) in &lines {
        out.push_str(l);
        out.push('\n');
    }
    std::fs::write(&tmp, out).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming over {}", path.display()))?;
    Ok(())
}

/// A case id as a file name: the id itself where it is letters, digits, `-`, `_` and `.`
/// only (and does not start with `.`); otherwise those characters with the rest as `_` and
/// the id's hash after them, so that two ids never share a file.
pub fn file_stem(id: &str) -> String {
    let plain = |c: char| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.');
    if !id.is_empty() && !id.starts_with('.') && id.chars().all(plain) {
        return id.to_string();
    }
    use sha2::Digest;
    let hash = sha2::Sha256::digest(id.as_bytes());
    let hex: String = hash.iter().take(6).map(|b| format!("{b:02x}")).collect();
    let cleaned: String = id
        .chars()
        .take(64)
        .map(|c| if plain(c) { c } else { '_' })
        .collect();
    format!("{}-{hex}", cleaned.trim_start_matches('.'))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_replay_folder_has_one_writer_and_refuses_other_settings_or_files() {
        let dir =
            std::env::temp_dir().join(format!("sandservo-replay-open-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let settings = ReplaySettings::default();
        let lock = open_folder(&dir, &settings).expect("a new folder");
        let err = open_folder(&dir, &settings).expect_err("a second writer");
        assert!(format!("{err:#}").contains("in use by"), "{err:#}");
        drop(lock);
        drop(open_folder(&dir, &settings).expect("resumed once free"));
        let other = ReplaySettings {
            seed: settings.seed + 1,
            ..settings.clone()
        };
        let err = open_folder(&dir, &other).expect_err("other settings");
        assert!(format!("{err:#}").contains("other settings"), "{err:#}");
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("dir");
        std::fs::write(dir.join("notes.txt"), "mine").expect("file");
        let err = open_folder(&dir, &settings).expect_err("a user's folder");
        assert!(format!("{err:#}").contains("notes.txt"), "{err:#}");
        assert!(!dir.join(sandservo_controller::shaping::LOCK_FILE).exists());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
