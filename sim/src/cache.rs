//! The set-up cache on disk: a scene's set-up ([`SceneSetup`]: the settled bed and the desired
//! state's image and ground truth) made once and read back by every later run of the same
//! scene, seed, simulator and camera settings, and code.
//!
//! - **Where**: `$SANDSERVO_CACHE_DIR`, else `$XDG_CACHE_HOME/sandservo`, else
//!   `~/.cache/sandservo` ([`DiskCache::from_env`]); one file per set-up, `setup-KEY.bin`.
//! - **Key**: the SHA-256 of the set-up's inputs ([`crate::scenario::setup_key`]: the bed's
//!   sandbox, camera, material, initial sand, robot, workspace, seed and the simulator's
//!   settings, and the target), the renderer's configuration, the file format and the code
//!   that makes set-ups ([`CODE_VERSION`], a hash of this crate's and the scenes crate's
//!   sources at build time): any change to any of them is another key.
//! - **Integrity**: an entry holds its key and the SHA-256 of its contents; one that does not
//!   check out (torn, corrupt, another key's) is removed and remade, never used.
//! - **Concurrency**: an entry is written under a unique temporary name and renamed into place,
//!   so a reader (another process, a Slurm task on a shared folder) sees a whole entry or none.
//! - **Size**: at most `$SANDSERVO_CACHE_MAX_GIB` (default 2 GiB); past it the least recently
//!   used entries are removed. A read refreshes an entry's time.

use std::path::{Path, PathBuf};
use std::time::SystemTime;

use image::RgbImage;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::SimConfig;
use crate::error::SimError;
use crate::render::RenderConfig;
use crate::scenario::SceneSetup;
use crate::truth::Heightmap;
use sandservo_scenes::Scene;

/// Environment variable: the cache's folder.
pub const ENV_DIR: &str = "SANDSERVO_CACHE_DIR";
/// Environment variable: the cache's size cap, GiB.
pub const ENV_MAX_GIB: &str = "SANDSERVO_CACHE_MAX_GIB";
/// The default size cap, bytes.
pub const DEFAULT_MAX_BYTES: u64 = 2 << 30;
/// The version of the code that makes set-ups: a hash of the sim and scenes crates' sources.
pub const CODE_VERSION: &str = env!("SANDSERVO_SETUP_CODE_HASH");
/// The entry file format.
const FORMAT: u32 = 1;
/// An entry file's first bytes.
const MAGIC: &[u8; 8] = b"SSSETUP1";

/// What one entry holds.
#[derive(Serialize, Deserialize)]
struct Entry {
    format: u32,
    key: String,
    world_state: Vec<u8>,
    desired_size_px: [u32; 2],
    desired_rgb: Vec<u8>,
    desired_heightmap: Option<Heightmap>,
}

/// One entry as [`DiskCache::entries`] lists it.
#[derive(Debug, Clone, PartialEq)]
pub struct EntryInfo {
    /// The file.
    pub path: PathBuf,
    /// Its size, bytes.
    pub bytes: u64,
    /// When it was last written or read.
    pub last_used: SystemTime,
}

/// The set-up cache (module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct DiskCache {
    dir: PathBuf,
    max_bytes: u64,
}

fn io(path: &Path, e: impl std::fmt::Display) -> SimError {
    SimError::Cache {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

impl DiskCache {
    /// The cache in `dir`, at most `max_bytes` big.
    pub fn at(dir: impl Into<PathBuf>, max_bytes: u64) -> Self {
        Self {
            dir: dir.into(),
            max_bytes,
        }
    }

    /// The cache where the environment says (module doc); a bad [`ENV_MAX_GIB`] or no home
    /// folder is an error.
    pub fn from_env() -> Result<Self, SimError> {
        let dir = match std::env::var_os(ENV_DIR) {
            Some(d) if !d.is_empty() => PathBuf::from(d),
            _ => match std::env::var_os("XDG_CACHE_HOME") {
                Some(d) if !d.is_empty() => PathBuf::from(d).join("sandservo"),
                _ => std::env::var_os("HOME")
                    .filter(|h| !h.is_empty())
                    .map(|h| PathBuf::from(h).join(".cache").join("sandservo"))
                    .ok_or_else(|| SimError::InvalidConfig {
                        field: ENV_DIR.into(),
                        reason: "no HOME, XDG_CACHE_HOME or SANDSERVO_CACHE_DIR to put the \
                                 set-up cache in"
                            .into(),
                    })?,
            },
        };
        let max_bytes = match std::env::var(ENV_MAX_GIB) {
            Ok(text) => {
                let gib: f64 = text.trim().parse().map_err(|_| SimError::InvalidConfig {
                    field: ENV_MAX_GIB.into(),
                    reason: format!("`{text}` is not a number of GiB"),
                })?;
                if !(gib.is_finite() && gib >= 0.0) {
                    return Err(SimError::InvalidConfig {
                        field: ENV_MAX_GIB.into(),
                        reason: format!("{gib} GiB: want 0 or more"),
                    });
                }
                (gib * f64::from(1u32 << 30)) as u64
            }
            Err(_) => DEFAULT_MAX_BYTES,
        };
        Ok(Self::at(dir, max_bytes))
    }

    /// The cache's folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The size cap, bytes.
    pub fn max_bytes(&self) -> u64 {
        self.max_bytes
    }

    /// The key of `scene`'s set-up under `sim` and `render` (module doc): 64 hex digits.
    pub fn key(scene: &Scene, sim: &SimConfig, render: &RenderConfig) -> Result<String, SimError> {
        let inputs = crate::scenario::setup_key(scene, sim)?;
        let mut h = Sha256::new();
        h.update(format!("format {FORMAT} code {CODE_VERSION}\n{inputs}\n{render:?}").as_bytes());
        Ok(hex(&h.finalize()))
    }

    fn path(&self, key: &str) -> PathBuf {
        self.dir.join(format!("setup-{key}.bin"))
    }

    /// The set-up cached under `key`, if a whole and matching entry is there (one that is not
    /// is removed).
    pub fn get(&self, key: &str) -> Option<SceneSetup> {
        let path = self.path(key);
        let bytes = std::fs::read(&path).ok()?;
        match decode(&bytes, key) {
            Some(setup) => {
                // Last used now (for the eviction); a read-only cache is still read.
                if let Ok(f) = std::fs::File::options().append(true).open(&path) {
                    let _ = f.set_modified(SystemTime::now());
                }
                Some(setup)
            }
            None => {
                let _ = std::fs::remove_file(&path);
                None
            }
        }
    }

    /// Stores `setup` under `key` (whole or not at all), then evicts the least recently used
    /// entries past the size cap.
    pub fn put(&self, key: &str, setup: &SceneSetup) -> Result<(), SimError> {
        std::fs::create_dir_all(&self.dir).map_err(|e| io(&self.dir, e))?;
        let (world_state, desired, desired_heightmap) = setup.parts();
        let entry = Entry {
            format: FORMAT,
            key: key.to_string(),
            world_state: world_state.to_vec(),
            desired_size_px: [desired.width(), desired.height()],
            desired_rgb: desired.as_raw().clone(),
            desired_heightmap: desired_heightmap.cloned(),
        };
        let payload = postcard::to_stdvec(&entry).map_err(|e| io(&self.path(key), e))?;
        let mut bytes = Vec::with_capacity(payload.len() + 40);
        bytes.extend_from_slice(MAGIC);
        bytes.extend_from_slice(&Sha256::digest(&payload));
        bytes.extend_from_slice(&payload);
        let path = self.path(key);
        let tmp = self.dir.join(format!(
            ".setup-{key}.{}.{}.tmp",
            std::process::id(),
            SystemTime::now()
                .duration_since(SystemTime::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos())
        ));
        let written = std::fs::write(&tmp, &bytes).and_then(|()| std::fs::rename(&tmp, &path));
        if let Err(e) = written {
            let _ = std::fs::remove_file(&tmp);
            return Err(io(&path, e));
        }
        self.evict()?;
        Ok(())
    }

    /// The entries, least recently used first.
    pub fn entries(&self) -> Result<Vec<EntryInfo>, SimError> {
        let rd = match std::fs::read_dir(&self.dir) {
            Ok(rd) => rd,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(e) => return Err(io(&self.dir, e)),
        };
        let mut out = Vec::new();
        for e in rd {
            let e = e.map_err(|e| io(&self.dir, e))?;
            let name = e.file_name().to_string_lossy().into_owned();
            if !(name.starts_with("setup-") && name.ends_with(".bin")) {
                continue;
            }
            let Ok(meta) = e.metadata() else { continue };
            out.push(EntryInfo {
                path: e.path(),
                bytes: meta.len(),
                last_used: meta.modified().unwrap_or(SystemTime::UNIX_EPOCH),
            });
        }
        out.sort_by(|a, b| a.last_used.cmp(&b.last_used).then(a.path.cmp(&b.path)));
        Ok(out)
    }

    /// Removes every entry; returns how many.
    pub fn clear(&self) -> Result<usize, SimError> {
        let entries = self.entries()?;
        for e in &entries {
            std::fs::remove_file(&e.path).map_err(|err| io(&e.path, err))?;
        }
        Ok(entries.len())
    }

    /// Removes the least recently used entries until the rest fit the cap.
    fn evict(&self) -> Result<(), SimError> {
        let entries = self.entries()?;
        let mut total: u64 = entries.iter().map(|e| e.bytes).sum();
        for e in &entries {
            if total <= self.max_bytes {
                break;
            }
            // Another process may have removed it already.
            if std::fs::remove_file(&e.path).is_ok() || !e.path.exists() {
                total = total.saturating_sub(e.bytes);
            }
        }
        Ok(())
    }
}

/// An entry's set-up, if `bytes` is a whole entry of `key`.
fn decode(bytes: &[u8], key: &str) -> Option<SceneSetup> {
    let rest = bytes.strip_prefix(MAGIC.as_slice())?;
    if rest.len() < 32 {
        return None;
    }
    let (sum, payload) = rest.split_at(32);
    if Sha256::digest(payload).as_slice() != sum {
        return None;
    }
    let entry: Entry = postcard::from_bytes(payload).ok()?;
    if entry.format != FORMAT || entry.key != key {
        return None;
    }
    let [w, h] = entry.desired_size_px;
    let desired = RgbImage::from_raw(w, h, entry.desired_rgb)?;
    Some(SceneSetup::from_parts(
        entry.world_state,
        desired,
        entry.desired_heightmap,
    ))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup(seed: u8) -> SceneSetup {
        SceneSetup::from_parts(
            vec![seed; 1000],
            RgbImage::from_pixel(8, 6, image::Rgb([seed, 2, 3])),
            None,
        )
    }

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("sandservo-cache-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn an_entry_reads_back_whole_and_a_corrupt_one_is_removed() {
        let cache = DiskCache::at(scratch("rw"), 1 << 30);
        assert!(cache.get("k1").is_none());
        cache.put("k1", &setup(7)).expect("put");
        let back = cache.get("k1").expect("hit");
        assert_eq!(back.parts().0, setup(7).parts().0);
        assert_eq!(back.parts().1, setup(7).parts().1);
        // Another key's entry under this name is not used.
        std::fs::copy(cache.path("k1"), cache.path("k2")).expect("copy");
        assert!(cache.get("k2").is_none());
        assert!(!cache.path("k2").exists(), "removed");
        // A flipped byte or a torn file: removed, not used.
        let mut bytes = std::fs::read(cache.path("k1")).expect("read");
        let n = bytes.len();
        bytes[n - 3] ^= 0xff;
        std::fs::write(cache.path("k1"), &bytes).expect("write");
        assert!(cache.get("k1").is_none());
        assert!(!cache.path("k1").exists());
        cache.put("k1", &setup(7)).expect("put");
        let bytes = std::fs::read(cache.path("k1")).expect("read");
        std::fs::write(cache.path("k1"), &bytes[..bytes.len() / 2]).expect("write");
        assert!(cache.get("k1").is_none());
        let _ = std::fs::remove_dir_all(cache.dir());
    }

    #[test]
    fn past_the_cap_the_least_recently_used_entries_go() {
        let probe = DiskCache::at(scratch("probe"), u64::MAX);
        probe.put("p", &setup(1)).expect("put");
        let size = probe.entries().expect("list")[0].bytes;
        let _ = std::fs::remove_dir_all(probe.dir());
        let cache = DiskCache::at(scratch("lru"), 2 * size);
        cache.put("a", &setup(1)).expect("put");
        std::thread::sleep(std::time::Duration::from_millis(20));
        cache.put("b", &setup(2)).expect("put");
        std::thread::sleep(std::time::Duration::from_millis(20));
        assert!(
            cache.get("a").is_some(),
            "a used again: b is now the oldest"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
        cache.put("c", &setup(3)).expect("put");
        assert!(cache.get("a").is_some());
        assert!(cache.get("b").is_none(), "b evicted");
        assert!(cache.get("c").is_some());
        assert_eq!(cache.clear().expect("clear"), 2);
        assert!(cache.entries().expect("list").is_empty());
        let _ = std::fs::remove_dir_all(cache.dir());
    }
}
