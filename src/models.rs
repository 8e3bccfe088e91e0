//! The push model shipped with the project: trained on synthetic demonstrations (the human
//! data cannot be shipped), reproduced by `scripts/train_default_model.sh`, embedded in the
//! binary so that `run --strategy learned` works from any folder.

use std::path::Path;

use sandservo_learn::model_file::{self, ModelMeta};
use sandservo_learn::{LearnError, PushNet};

/// Where the default model lives in the repository.
pub const DEFAULT_MODEL_PATH: &str = "models/push_default.safetensors";

const WEIGHTS: &[u8] = include_bytes!("../models/push_default.safetensors");
const META: &str = include_str!("../models/push_default.json");

/// The default push model, checked as a model file is.
pub fn default_push_model() -> Result<PushNet, LearnError> {
    let what = Path::new(DEFAULT_MODEL_PATH);
    let meta: ModelMeta = serde_json::from_str(META).map_err(|e| LearnError::ModelFile {
        file: model_file::meta_path(what).display().to_string(),
        message: format!("not a model description: {e}"),
    })?;
    model_file::from_parts(&meta, WEIGHTS, what)
}

/// Largest model file hashed, bytes (the paper's network is 0.1 MiB).
pub const MAX_MODEL_BYTES: u64 = 256 << 20;

/// SHA-256 (hex) of the model `push_model(file)` loads: its weights and its description.
/// Sweep ids of learned-strategy runs include it, so a retrained model makes new runs.
pub fn model_sha256(file: Option<&Path>) -> std::io::Result<String> {
    use sha2::{Digest, Sha256};
    // Read no more than a model can be (a device or a huge file is refused, not loaded).
    let read = |p: &Path| -> std::io::Result<Vec<u8>> {
        let len = std::fs::metadata(p)?.len();
        if len > MAX_MODEL_BYTES || !p.is_file() {
            return Err(std::io::Error::other(format!(
                "{}: not a model file (a file of at most {} MiB)",
                p.display(),
                MAX_MODEL_BYTES >> 20
            )));
        }
        std::fs::read(p)
    };
    let mut h = Sha256::new();
    match file {
        Some(f) => {
            h.update(read(f)?);
            h.update(read(&model_file::meta_path(f))?);
        }
        None => {
            h.update(WEIGHTS);
            h.update(META.as_bytes());
        }
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

/// `--model FILE` when given, else the default model.
pub fn push_model(file: Option<&Path>) -> Result<PushNet, LearnError> {
    match file {
        Some(f) => model_file::load(f),
        None => default_push_model(),
    }
}
