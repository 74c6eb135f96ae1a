//! Where a train job's folder keeps its networks: written by the runner, read by the
//! controllers that evaluate them and by the cluster merge.

use std::path::{Path, PathBuf};

/// The final checkpoint of `agent` in the train job folder `dir`.
pub fn checkpoint_path(dir: &Path, agent: &str) -> PathBuf {
    dir.join(checkpoint_file(agent))
}

/// The file name of `agent`'s final checkpoint.
pub fn checkpoint_file(agent: &str) -> String {
    format!("agent-{agent}.safetensors")
}

/// Where `agents.<name>.keep_checkpoints` puts the networks of `agent` after `step` training
/// steps.
pub fn intermediate_checkpoint_path(dir: &Path, agent: &str, step: u64) -> PathBuf {
    dir.join("checkpoints")
        .join(format!("agent-{agent}-step-{step}.safetensors"))
}
