//! Where the real reference data lives (top-down images and the human push dataset recorded
//! with the paper's setup). It is never part of the project: it is read at run time from
//! `$SANDSERVO_REAL_DATA`, or `../shared/real` next to the working directory or the workspace.

use std::path::PathBuf;

/// Environment variable naming the real-data folder.
pub const ENV_DIR: &str = "SANDSERVO_REAL_DATA";
/// Environment variable that turns a missing real-data folder into a test failure (set by CI).
pub const ENV_REQUIRE: &str = "SANDSERVO_REQUIRE_REAL_DATA";

/// The real-data folder (absolute), if it exists.
pub fn dir() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os(ENV_DIR) {
        return PathBuf::from(p).canonicalize().ok().filter(|p| p.is_dir());
    }
    let workspace = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    [
        PathBuf::from("../shared/real"),
        workspace.join("../shared/real"),
    ]
    .into_iter()
    .find(|p| p.is_dir())
    .and_then(|p| p.canonicalize().ok())
}

/// For tests: the real-data folder, or `None` after printing a clear skip message.
///
/// # Panics
/// When the folder is missing and `SANDSERVO_REQUIRE_REAL_DATA=1` (CI): there the data must be
/// present, and a test that silently skipped would hide a broken set-up.
pub fn dir_or_skip(test: &str) -> Option<PathBuf> {
    match dir() {
        Some(d) => Some(d),
        None => {
            let wanted = std::env::var(ENV_DIR).unwrap_or_else(|_| "../shared/real".into());
            if std::env::var(ENV_REQUIRE).is_ok_and(|v| v == "1") {
                panic!("{test}: real data not found at {wanted} and {ENV_REQUIRE}=1");
            }
            eprintln!("{test}: skipped: real data not found at {wanted} (set {ENV_DIR})");
            None
        }
    }
}
