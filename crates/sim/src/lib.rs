//! `sim`: (overview to be written by the crate's owner).

use serde::{Deserialize, Serialize};

/// Settings of the `sim` crate: the `[sim]` table of the config tree.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {}
