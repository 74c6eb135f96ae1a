//! Process.
use serde::{Deserialize, Serialize};
/// Process settings.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProcessConfig {}
impl ProcessConfig {
    /// Checks.
    pub fn validate(&self, _on: bool) -> Result<(), crate::env::config::ConfigError> { Ok(()) }
}
/// Backend.
pub struct ProcessBackend;
