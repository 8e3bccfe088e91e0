//! The set-up cache on disk (`sandservo_sim::cache`): a run whose set-up is read back from it
//! is the run made afresh, bit for bit; a corrupt entry is detected and remade; `--no-cache`
//! neither reads nor writes it; `sandservo cache` lists, sizes and clears it.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::{output_text, succeeded_or_skip};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("sandservo-cache-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch");
    dir
}

/// `sandservo ARGS` with the cache in `cache`.
fn sandservo(cache: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sandservo"))
        .args(args)
        .env("SANDSERVO_CACHE_DIR", cache)
        .env_remove("RUST_BACKTRACE")
        .output()
        .expect("sandservo runs")
}

fn run(cache: &Path, out: &Path, extra: &[&str]) -> Output {
    let out = out.to_string_lossy().into_owned();
    let mut args = vec!["run", "push_small", "--max-iters", "2", "--out", &out];
    args.extend(extra);
    sandservo(cache, &args)
}

fn entries(cache: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(cache)
        .map(|rd| {
            rd.map(|e| e.expect("entry").path())
                .filter(|p| p.extension().is_some_and(|e| e == "bin"))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// The files of a run that must be the same whoever made its set-up: the record without its
/// wall times, the images.
fn record(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).expect("summary"))
            .expect("json");
    out.push(("errors".into(), summary["errors"].to_string().into_bytes()));
    out.push((
        "actions".into(),
        summary["actions"].to_string().into_bytes(),
    ));
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("truth.json")).expect("truth"))
            .expect("json");
    for k in ["iou_per_iteration", "height_rms_mm_per_iteration", "grains"] {
        out.push((k.into(), truth[k].to_string().into_bytes()));
    }
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| n == "desired.png" || n.starts_with("iter_"))
        .collect();
    names.sort();
    for n in names {
        let pixels = image::open(dir.join(&n)).expect("png").to_rgb8().into_raw();
        out.push((n, pixels));
    }
    out
}

#[test]
fn a_cached_set_up_is_the_fresh_one_and_a_corrupt_entry_is_remade() {
    let test = "a_cached_set_up_is_the_fresh_one_and_a_corrupt_entry_is_remade";
    let root = scratch("hit");
    let cache = root.join("cache");
    // Made afresh, without the cache: nothing written to it.
    let fresh = root.join("fresh");
    let out = run(&cache, &fresh, &["--no-cache"]);
    if !succeeded_or_skip(test, &out) {
        return;
    }
    assert!(entries(&cache).is_empty(), "--no-cache wrote the cache");
    // The first cached run makes the entry; the second reads it back.
    let first = root.join("first");
    let out = run(&cache, &first, &[]);
    assert!(out.status.success(), "{}", output_text(&out));
    assert!(!output_text(&out).contains("read from the cache"));
    assert_eq!(entries(&cache).len(), 1, "one entry");
    let second = root.join("second");
    let out = run(&cache, &second, &[]);
    assert!(out.status.success(), "{}", output_text(&out));
    assert!(
        output_text(&out).contains("set-up read from the cache"),
        "{}",
        output_text(&out)
    );
    let want = record(&fresh);
    assert!(
        record(&first) == want,
        "{test}: the first cached run is the fresh one"
    );
    assert!(
        record(&second) == want,
        "{test}: the run from the cache is the fresh one"
    );

    // A corrupt entry is not used: the set-up is made again and the entry rewritten.
    let entry = &entries(&cache)[0];
    let mut bytes = std::fs::read(entry).expect("entry");
    let n = bytes.len();
    bytes[n / 2] ^= 0x5a;
    std::fs::write(entry, &bytes).expect("corrupt");
    let third = root.join("third");
    let out = run(&cache, &third, &[]);
    assert!(out.status.success(), "{}", output_text(&out));
    assert!(
        !output_text(&out).contains("read from the cache"),
        "corrupt entry used"
    );
    assert!(record(&third) == want, "{test}: remade");
    assert_ne!(std::fs::read(entry).expect("rewritten"), bytes, "rewritten");

    // Another seed is another entry.
    let other = root.join("other");
    let out = run(&cache, &other, &["--seed", "3"]);
    assert!(out.status.success(), "{}", output_text(&out));
    assert_eq!(entries(&cache).len(), 2);

    // `cache size`, `list`, `clear`.
    let out = sandservo(&cache, &["cache", "size"]);
    let text = output_text(&out);
    assert!(out.status.success() && text.contains("2 entries"), "{text}");
    let out = sandservo(&cache, &["cache", "list"]);
    assert_eq!(
        output_text(&out).lines().count(),
        2,
        "{}",
        output_text(&out)
    );
    let out = sandservo(&cache, &["cache", "clear"]);
    assert!(
        output_text(&out).contains("removed 2"),
        "{}",
        output_text(&out)
    );
    assert!(entries(&cache).is_empty());
    let _ = std::fs::remove_dir_all(&root);
}
