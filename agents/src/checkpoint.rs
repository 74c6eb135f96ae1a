//! Checkpoints: network weights in safetensors, loadable from PyTorch (`nn.Linear` layout:
//! `<net>.<layer>.weight` `[out, in]`, `<net>.<layer>.bias` `[out]`), with a JSON manifest in
//! the file's metadata (key `manifest`). Saving is atomic (temp file + rename); loading checks
//! the format version, the shapes and the parameter counts.

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::nn::{Mlp, MlpSpec};

/// Format version written into every manifest.
pub const FORMAT_VERSION: u32 = 1;

/// Everything about a checkpoint except the weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Checkpoint format version ([`FORMAT_VERSION`]).
    pub format_version: u32,
    /// Shapes and activations of the stored networks, by name (`actor`, `critic`, …).
    pub networks: Vec<(String, MlpSpec)>,
    /// Free-form configuration (the training configuration, scenario name, …).
    pub config: serde_json::Value,
    /// Training seed.
    pub seed: u64,
    /// Environment steps trained.
    pub steps: u64,
    /// Final metrics.
    pub metrics: serde_json::Value,
}

/// Why a checkpoint could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// File system error.
    #[error("checkpoint {path}: {source}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Not a valid checkpoint.
    #[error("checkpoint {path}: {what}")]
    Invalid {
        /// File.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
}

fn tensor_names(name: &str, l: usize) -> (String, String) {
    (format!("{name}.{l}.weight"), format!("{name}.{l}.bias"))
}

/// Serializes networks and manifest to safetensors bytes.
pub fn to_bytes(nets: &[(&str, &Mlp)], manifest: &Manifest) -> Result<Vec<u8>, String> {
    let mut owned: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::new();
    for (name, net) in nets {
        let sizes = &net.spec().sizes;
        for l in 0..net.spec().layers() {
            let (i, o) = (sizes[l], sizes[l + 1]);
            let (w, b) = net.layer(l);
            // Our weights are [in, out]; PyTorch's are [out, in].
            let mut wt = Vec::with_capacity(i * o * 4);
            for r in 0..o {
                for c in 0..i {
                    wt.extend_from_slice(&w[c * o + r].to_le_bytes());
                }
            }
            let bb: Vec<u8> = b.iter().flat_map(|v| v.to_le_bytes()).collect();
            let (wn, bn) = tensor_names(name, l);
            owned.push((wn, vec![o, i], wt));
            owned.push((bn, vec![o], bb));
        }
    }
    let views: Vec<(String, TensorView<'_>)> = owned
        .iter()
        .map(|(n, s, d)| TensorView::new(Dtype::F32, s.clone(), d).map(|v| (n.clone(), v)))
        .collect::<Result<_, _>>()
        .map_err(|e| e.to_string())?;
    let meta = HashMap::from([(
        "manifest".to_string(),
        serde_json::to_string(manifest).map_err(|e| e.to_string())?,
    )]);
    safetensors::serialize(views, Some(meta)).map_err(|e| e.to_string())
}

/// Writes a checkpoint atomically.
pub fn save(
    path: &Path,
    nets: &[(&str, &Mlp)],
    manifest: &Manifest,
) -> Result<(), CheckpointError> {
    let bytes = to_bytes(nets, manifest).map_err(|what| CheckpointError::Invalid {
        path: path.to_path_buf(),
        what,
    })?;
    let tmp = path.with_extension("safetensors.tmp");
    let io = |source| CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    std::fs::write(&tmp, &bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// Reads a checkpoint: the manifest and every network it lists.
pub fn load(path: &Path) -> Result<(Manifest, Vec<(String, Mlp)>), CheckpointError> {
    let bytes = std::fs::read(path).map_err(|source| CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    from_bytes(&bytes).map_err(|what| CheckpointError::Invalid {
        path: path.to_path_buf(),
        what,
    })
}

/// Parses checkpoint bytes.
pub fn from_bytes(bytes: &[u8]) -> Result<(Manifest, Vec<(String, Mlp)>), String> {
    let (_, meta) =
        SafeTensors::read_metadata(bytes).map_err(|e| format!("not a safetensors file: {e}"))?;
    let text = meta
        .metadata()
        .as_ref()
        .and_then(|m| m.get("manifest"))
        .ok_or("no `manifest` in the safetensors metadata")?;
    let manifest: Manifest = serde_json::from_str(text).map_err(|e| format!("manifest: {e}"))?;
    if manifest.format_version != FORMAT_VERSION {
        return Err(format!(
            "manifest.format_version: expected {FORMAT_VERSION}, found {}",
            manifest.format_version
        ));
    }
    let st = SafeTensors::deserialize(bytes).map_err(|e| format!("tensors: {e}"))?;
    let mut nets = Vec::new();
    for (name, spec) in &manifest.networks {
        if spec.sizes.len() < 2 || spec.sizes.contains(&0) {
            return Err(format!("network {name}: invalid sizes {:?}", spec.sizes));
        }
        let mut params = Vec::with_capacity(spec.param_count());
        for l in 0..spec.layers() {
            let (i, o) = (spec.sizes[l], spec.sizes[l + 1]);
            let (wn, bn) = tensor_names(name, l);
            let read = |n: &str, shape: &[usize]| -> Result<Vec<f32>, String> {
                let t = st.tensor(n).map_err(|e| format!("{n}: {e}"))?;
                if t.dtype() != Dtype::F32 || t.shape() != shape {
                    return Err(format!(
                        "{n}: expected F32 {shape:?}, found {:?} {:?}",
                        t.dtype(),
                        t.shape()
                    ));
                }
                Ok(t.data()
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect())
            };
            let w = read(&wn, &[o, i])?;
            for c in 0..i {
                for r in 0..o {
                    params.push(w[r * i + c]);
                }
            }
            params.extend(read(&bn, &[o])?);
        }
        let net = Mlp::from_params(spec.clone(), params)
            .ok_or(format!("network {name}: parameter count"))?;
        nets.push((name.clone(), net));
    }
    Ok((manifest, nets))
}
