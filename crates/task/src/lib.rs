//! `task`: (overview to be written by the crate's owner).

use serde::{Deserialize, Serialize};

/// Settings of the `task` crate: the `[task]` table of the config tree.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TaskConfig {}
