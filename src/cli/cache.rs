//! `sandservo cache list|size|clear`: the set-up cache on disk (`sandservo_sim::cache`).

use anyhow::{Context, Result};
use sandservo::sim::cache::DiskCache;

const AFTER_HELP: &str = "\
Every set-up (the settled bed, the desired state's image and ground truth) is cached on disk
and read back, bit for bit, by later runs of the same scene, seed, simulator and camera
settings and code: `run`, `bench-policies`, `suite` and `sweep` use it unless given
--no-cache. The folder is $SANDSERVO_CACHE_DIR, else $XDG_CACHE_HOME/sandservo, else
~/.cache/sandservo; at most $SANDSERVO_CACHE_MAX_GIB GiB (default 2), the least recently used
entries removed past it. An entry that does not check out (torn, corrupt, of another key) is
removed and remade. Any change to the simulator's or the scenes' code is another key.";

/// Arguments of `sandservo cache`.
#[derive(Debug, clap::Args)]
#[command(after_help = AFTER_HELP)]
pub struct Args {
    /// What to do.
    #[command(subcommand)]
    pub action: Action,
}

/// The actions.
#[derive(Debug, clap::Subcommand)]
pub enum Action {
    /// The entries, least recently used first: size and age.
    List,
    /// The folder, the entries' total size and the cap.
    Size,
    /// Removes every entry.
    Clear,
}

/// Runs the subcommand.
pub fn run(args: &Args) -> Result<()> {
    let cache = DiskCache::from_env().context("the set-up cache")?;
    let mib = |b: u64| b as f64 / f64::from(1u32 << 20);
    match args.action {
        Action::List => {
            let now = std::time::SystemTime::now();
            for e in cache.entries()? {
                let age_s = now
                    .duration_since(e.last_used)
                    .map_or(0.0, |d| d.as_secs_f64());
                println!(
                    "{:>9.1} MiB  used {:>8.0} s ago  {}",
                    mib(e.bytes),
                    age_s,
                    e.path.display()
                );
            }
        }
        Action::Size => {
            let entries = cache.entries()?;
            let total: u64 = entries.iter().map(|e| e.bytes).sum();
            println!(
                "{}: {} entries, {:.1} MiB (cap {:.1} MiB)",
                cache.dir().display(),
                entries.len(),
                mib(total),
                mib(cache.max_bytes())
            );
        }
        Action::Clear => {
            let n = cache.clear()?;
            println!("{}: removed {n} entries", cache.dir().display());
        }
    }
    Ok(())
}
