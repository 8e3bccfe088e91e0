//! Model files: the weights as safetensors (`MODEL.safetensors`) and a JSON description beside
//! them (`MODEL.json`: format and version, layer sizes, normalisation, `N`, the training data's
//! hash, the weights' hash, how it was trained).

use std::fs;
use std::io::Read;
use std::path::{Path, PathBuf};

use candle_core::Device;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::error::{LearnError, Result};
use crate::model::{DatasetInfo, PushNet};
use crate::network::{Mlp, bias_name, check_sizes, weight_name};
use crate::normalise::Normaliser;
use crate::samples::hex;
use crate::train::TrainingInfo;

/// The `format` field of every model description.
pub const MODEL_FORMAT: &str = "sandservo-push-model";

/// The version of the format this build reads and writes.
pub const FORMAT_VERSION: u32 = 1;

/// Largest model file read, bytes (the paper's network is ~100 KiB; the largest network
/// [`check_sizes`] allows is ~1 GiB, which no push model needs).
pub const MAX_MODEL_FILE_BYTES: u64 = 64 << 20;

/// The JSON description of a model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelMeta {
    /// Always [`MODEL_FORMAT`].
    pub format: String,
    /// [`FORMAT_VERSION`] when written.
    pub format_version: u32,
    /// `[in, hidden..., out]`.
    pub layers: Vec<usize>,
    /// Between layers (always `relu`).
    pub activation: String,
    /// `N`, samples per contour (`layers[0] = 4N`).
    pub contour_samples: usize,
    /// Input standardisation.
    pub input_normalisation: Normaliser,
    /// Output standardisation.
    pub output_normalisation: Normaliser,
    /// The training data.
    pub dataset: DatasetInfo,
    /// SHA-256 of the weights (each tensor's `f32` little-endian bytes, layer by layer, weight
    /// then bias): ties this description to its safetensors file.
    pub weights_sha256: String,
    /// How it was trained.
    pub training: Option<TrainingInfo>,
}

/// The description's path for a weights path: `MODEL.safetensors` -> `MODEL.json`.
pub fn meta_path(weights: &Path) -> PathBuf {
    weights.with_extension("json")
}

fn file_err(path: &Path, message: impl Into<String>) -> LearnError {
    LearnError::ModelFile {
        file: path.display().to_string(),
        message: message.into(),
    }
}

fn check_weights_path(path: &Path) -> Result<()> {
    if path.extension().and_then(|e| e.to_str()) != Some("safetensors") {
        return Err(file_err(
            path,
            "a model is named by its weights file, MODEL.safetensors (its description is MODEL.json)",
        ));
    }
    Ok(())
}

/// The weights' hash ([`ModelMeta::weights_sha256`]).
pub fn weights_sha256(mlp: &Mlp) -> Result<String> {
    weights_digest(mlp).map(|(hash, _)| hash)
}

/// [`weights_sha256`], and the first tensor holding a NaN or an infinity (one pass).
fn weights_digest(mlp: &Mlp) -> Result<(String, Option<String>)> {
    let tensors = mlp.tensors()?;
    let mut h = Sha256::new();
    let mut non_finite = None;
    for i in 0..mlp.sizes().len() - 1 {
        for name in [weight_name(i), bias_name(i)] {
            let t = tensors
                .get(&name)
                .ok_or_else(|| LearnError::Config(format!("no tensor {name}")))?;
            for x in t.flatten_all()?.to_vec1::<f32>()? {
                if non_finite.is_none() && !x.is_finite() {
                    non_finite = Some(name.clone());
                }
                h.update(x.to_le_bytes());
            }
        }
    }
    Ok((hex(&h.finalize()), non_finite))
}

/// The description of a model.
pub fn meta_of(net: &PushNet) -> Result<ModelMeta> {
    Ok(ModelMeta {
        format: MODEL_FORMAT.into(),
        format_version: FORMAT_VERSION,
        layers: net.mlp().sizes().to_vec(),
        activation: "relu".into(),
        contour_samples: net.contour_samples(),
        input_normalisation: net.input_normaliser().clone(),
        output_normalisation: net.output_normaliser().clone(),
        dataset: net.dataset().clone(),
        weights_sha256: weights_sha256(net.mlp())?,
        training: net.training().cloned(),
    })
}

/// Writes `MODEL.safetensors` and `MODEL.json`, each through a temporary file and a rename, so
/// a crash leaves no half-written file under either name.
pub fn save(net: &PushNet, weights: &Path) -> Result<()> {
    check_weights_path(weights)?;
    let meta = meta_of(net)?;
    let mut tmp = weights.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    candle_core::safetensors::save(&net.mlp().tensors()?, &tmp)
        .map_err(|e| file_err(&tmp, e.to_string()))?;
    fs::rename(&tmp, weights).map_err(|e| file_err(weights, e.to_string()))?;
    let json = serde_json::to_string_pretty(&meta).map_err(|e| file_err(weights, e.to_string()))?;
    let meta_file = meta_path(weights);
    sandservo_controller::shaping::write_atomic(&meta_file, json.as_bytes())
        .map_err(|e| file_err(&meta_file, e.to_string()))
}

fn read_capped(path: &Path) -> Result<Vec<u8>> {
    let f = fs::File::open(path).map_err(|e| file_err(path, e.to_string()))?;
    let mut bytes = Vec::new();
    f.take(MAX_MODEL_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| file_err(path, e.to_string()))?;
    if bytes.len() as u64 > MAX_MODEL_FILE_BYTES {
        return Err(file_err(
            path,
            format!("larger than {MAX_MODEL_FILE_BYTES} bytes"),
        ));
    }
    Ok(bytes)
}

/// Reads a model from `MODEL.safetensors` and `MODEL.json` and checks that they agree with
/// each other and with this build: format and version, layer sizes against `N` and against
/// every tensor's shape, normalisation widths, the weights' hash.
pub fn load(weights: &Path) -> Result<PushNet> {
    check_weights_path(weights)?;
    let meta_file = meta_path(weights);
    let meta_bytes = read_capped(&meta_file)?;
    let meta: ModelMeta = serde_json::from_slice(&meta_bytes)
        .map_err(|e| file_err(&meta_file, format!("not a model description: {e}")))?;
    from_parts(&meta, &read_capped(weights)?, weights)
}

/// A model from its description and the bytes of its safetensors file (`what` names them in
/// errors); what [`load`] does after reading, for models embedded in a binary.
pub fn from_parts(meta: &ModelMeta, safetensors: &[u8], what: &Path) -> Result<PushNet> {
    let meta_err = |m: String| file_err(&meta_path(what), m);
    if meta.format != MODEL_FORMAT {
        return Err(meta_err(format!(
            "format {:?}, want {MODEL_FORMAT:?}",
            meta.format
        )));
    }
    if meta.format_version != FORMAT_VERSION {
        return Err(meta_err(format!(
            "format version {}, this build reads version {FORMAT_VERSION}",
            meta.format_version
        )));
    }
    if meta.activation != "relu" {
        return Err(meta_err(format!(
            "activation {:?}, want \"relu\"",
            meta.activation
        )));
    }
    check_sizes(&meta.layers).map_err(meta_err)?;
    let tensors = candle_core::safetensors::load_buffer(safetensors, &Device::Cpu)
        .map_err(|e| file_err(what, format!("not a safetensors file: {e}")))?;
    let mlp = Mlp::from_tensors(&meta.layers, &tensors).map_err(|e| match e {
        LearnError::Config(m) => file_err(what, format!("{m} (layers {:?})", meta.layers)),
        other => other,
    })?;
    let (hash, non_finite) = weights_digest(&mlp)?;
    // A NaN or infinite weight would surface only at the first push, after the set-up.
    if let Some(name) = non_finite {
        return Err(file_err(
            what,
            format!("tensor {name} holds a non-finite weight (NaN or infinity)"),
        ));
    }
    if hash != meta.weights_sha256 {
        return Err(file_err(
            what,
            format!(
                "weights hash {hash} differs from the description's {} (the two files are \
                 from different models)",
                meta.weights_sha256
            ),
        ));
    }
    let mut net = PushNet::new(
        mlp,
        meta.contour_samples,
        meta.input_normalisation.clone(),
        meta.output_normalisation.clone(),
        meta.dataset.clone(),
    )
    .map_err(|e| match e {
        LearnError::Config(m) => meta_err(m),
        other => other,
    })?;
    net.training = meta.training.clone();
    Ok(net)
}
