//! `aerodash plan`.
use crate::Global;
use anyhow::Result;

/// Arguments of `aerodash plan`.
#[derive(Debug, clap::Args)]
pub struct PlanArgs {}

pub fn run(_args: PlanArgs, global: &Global) -> Result<()> {
    let _cfg = global.config()?;
    anyhow::bail!("`aerodash plan` is not implemented yet")
}
