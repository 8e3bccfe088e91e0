//! Helpers shared by the integration tests (each test file includes what it uses with
//! `mod common;`).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use sandservo::scenes::Scene;
use sandservo::sim::render::{ENV_REQUIRE_ADAPTER, RenderConfig, RenderError};
use sandservo::sim::scenario::{self, Scenario};
use sandservo::sim::{SimConfig, SimError};

/// CI sets this to 1: browser checks fail instead of skipping when Chromium is missing.
pub const ENV_REQUIRE_BROWSER: &str = "SANDSERVO_REQUIRE_BROWSER";

/// The scenario, or `None` (with a message) when no wgpu adapter exists and CI does not
/// require one; any other failure is a bug in the scene or the physics.
pub fn prepare_or_skip(scene: &Scene) -> Option<Scenario> {
    or_skip(
        &scene.name,
        scenario::prepare(scene, SimConfig::default(), RenderConfig::default()),
    )
}

/// `result`'s value, or `None` (with a message) when it failed for want of a wgpu adapter and
/// CI does not require one; any other failure panics, naming `what`.
pub fn or_skip<T>(what: &str, result: Result<T, SimError>) -> Option<T> {
    match result {
        Ok(s) => Some(s),
        Err(e @ SimError::Render(RenderError::NoAdapter { .. }))
            if !std::env::var(ENV_REQUIRE_ADAPTER).is_ok_and(|v| v == "1") =>
        {
            eprintln!("skipped: {e}");
            None
        }
        Err(e) => panic!("scenario {what}: {e}"),
    }
}

/// Debian's Chromium, if installed.
pub fn chromium() -> Option<PathBuf> {
    ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .iter()
        .map(PathBuf::from)
        .find(|p| p.exists())
}

/// The page's DOM after load, from headless Chromium (with the flags a closed network needs),
/// or `None` when Chromium is missing and CI does not require it.
pub fn dump_dom_or_skip(test: &str, page: &Path) -> Option<String> {
    let Some(browser) = chromium() else {
        if std::env::var(ENV_REQUIRE_BROWSER).is_ok_and(|v| v == "1") {
            panic!("{test}: no Chromium (scripts/setup.sh installs it)");
        }
        eprintln!("{test}: browser check skipped: no Chromium");
        return None;
    };
    let page = page.canonicalize().expect("page path");
    let profile = std::env::temp_dir().join(format!(
        "sandservo-chromium-{}-{}",
        test,
        std::process::id()
    ));
    let out = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--allow-file-access-from-files",
            "--virtual-time-budget=5000",
            "--dump-dom",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("file://{}", page.display()))
        .output()
        .expect("chromium runs");
    let _ = std::fs::remove_dir_all(&profile);
    assert!(
        out.status.success(),
        "{test}: chromium: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Whether a `sandservo` command succeeded: `false` (with a message) when it failed only for
/// want of a wgpu adapter and CI does not require one; any other failure panics with its
/// stderr.
pub fn succeeded_or_skip(test: &str, output: &std::process::Output) -> bool {
    if output.status.success() {
        return true;
    }
    let stderr = String::from_utf8_lossy(&output.stderr);
    let required = std::env::var(ENV_REQUIRE_ADAPTER).is_ok_and(|v| v == "1");
    if stderr.contains("no wgpu adapter") && !required {
        eprintln!("{test}: skipped: {stderr}");
        return false;
    }
    panic!("{test}: {stderr}");
}

/// `sandservo ARGS` run in `dir`, its output captured.
pub fn sandservo_in(dir: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sandservo"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("sandservo runs")
}

/// A command's stdout and stderr, for assertion messages.
pub fn output_text(o: &std::process::Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A sweep folder's results by cell id, each with its file's text.
pub fn sweep_results(
    out: &Path,
) -> std::collections::BTreeMap<String, (sandservo::sweep::run::CellResult, String)> {
    let mut map = std::collections::BTreeMap::new();
    for e in std::fs::read_dir(out.join("cells")).expect("cells") {
        let p = e.expect("entry").path().join("result.json");
        if let Ok(t) = std::fs::read_to_string(&p) {
            let r: sandservo::sweep::run::CellResult =
                serde_json::from_str(&t).expect("result parses");
            map.insert(r.id.clone(), (r, t));
        }
    }
    map
}
