//! One module per subcommand; each has an `Args` (clap) and a `run`.

use std::path::Path;

use anyhow::{Context, Result};
use sandservo::controller::Params;
use sandservo::scenes::{MAX_SCENE_FILE_BYTES, read_text_capped};

pub mod bench_policies;
pub mod cache;
pub mod dataset;
pub mod demos;
pub mod pushes;
pub mod realism;
pub mod render;
pub mod report;
pub mod run;
pub mod scenes;
pub mod suite;
pub mod sweep;
pub mod train;
pub mod vision;

/// Runs `work` on a pool of `jobs` threads that have all ended (joined, their thread-local
/// destructors run) when it returns. A renderer's wgpu instance, made on a worker thread,
/// may load libglvnd (EGL), which frees per-thread state when a thread ends: a pool thread
/// still ending while the process ran its exit handlers aborted with "double free or
/// corruption" (2 sweeps in 100 here; the core dumps show libEGL's fini and a worker's TSD
/// destructor freeing the same table). The renderer no longer loads GL unless asked
/// (`sandservo_sim::render`), and joined threads cannot race the exit either way.
pub fn in_joined_pool<R: Send>(jobs: usize, work: impl FnOnce() -> R + Send) -> Result<R> {
    let handles = std::sync::Mutex::new(Vec::new());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .spawn_handler(|thread| {
            let handle = std::thread::Builder::new().spawn(move || thread.run())?;
            handles
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .push(handle);
            Ok(())
        })
        .build()
        .context("the run pool")?;
    let out = pool.install(work);
    // Dropping the pool tells its threads to end; joining waits until they have.
    drop(pool);
    for handle in handles
        .into_inner()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
    {
        let _ = handle.join();
    }
    Ok(out)
}

/// The set-up cache on disk (`sandservo_sim::cache`), or none with `--no-cache`.
pub fn disk_cache(
    no_cache: bool,
) -> Result<Option<std::sync::Arc<sandservo::sim::cache::DiskCache>>> {
    if no_cache {
        return Ok(None);
    }
    let cache = sandservo::sim::cache::DiskCache::from_env()
        .context("the set-up cache (--no-cache runs without it)")?;
    Ok(Some(std::sync::Arc::new(cache)))
}

/// The controller parameters of `--params FILE` (JSON, any subset of `Params`; at most
/// [`MAX_SCENE_FILE_BYTES`]), or the defaults.
pub fn read_params(path: Option<&Path>) -> Result<Params> {
    let Some(path) = path else {
        return Ok(Params::default());
    };
    let text = read_text_capped(path, MAX_SCENE_FILE_BYTES)
        .map_err(anyhow::Error::msg)
        .with_context(|| format!("reading params {}", path.display()))?;
    Params::from_json(&text).with_context(|| format!("params file {}", path.display()))
}
