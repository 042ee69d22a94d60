//! `aerodash sim`.
use crate::Global;
use anyhow::Result;

/// Arguments of `aerodash sim`.
#[derive(Debug, clap::Args)]
pub struct SimArgs {}

pub fn run(_args: SimArgs, global: &Global) -> Result<()> {
    let _cfg = global.config()?;
    anyhow::bail!("`aerodash sim` is not implemented yet")
}
