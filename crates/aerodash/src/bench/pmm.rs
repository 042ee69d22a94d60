//! `aerodash bench pmm`.
use super::Figure;
use crate::config::Config;
use anyhow::Result;

pub fn run(_cfg: &Config, _quick: bool) -> Result<Vec<Figure>> {
    anyhow::bail!("bench section `pmm` is not implemented yet")
}
