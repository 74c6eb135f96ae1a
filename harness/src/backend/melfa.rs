//! MELFA.
use serde::{Deserialize, Serialize};
/// MELFA settings.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MelfaConfig {}
impl MelfaConfig {
    /// Checks.
    pub fn validate(&self) -> Result<(), crate::env::config::ConfigError> { Ok(()) }
}
/// Backend.
pub struct MelfaBackend;
