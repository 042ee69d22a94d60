//! `aerodash train`.
use crate::Global;
use anyhow::Result;

/// Arguments of `aerodash train`.
#[derive(Debug, clap::Args)]
pub struct TrainArgs {}

pub fn run(_args: TrainArgs, global: &Global) -> Result<()> {
    let _cfg = global.config()?;
    anyhow::bail!("`aerodash train` is not implemented yet")
}
