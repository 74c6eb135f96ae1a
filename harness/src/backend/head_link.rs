//! The sensor head of a hardware backend.
use serde::{Deserialize, Serialize};
/// Head link settings.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeadLinkConfig {}
impl HeadLinkConfig {
    /// Checks.
    pub fn validate(&self) -> Result<(), crate::env::config::ConfigError> { Ok(()) }
}
