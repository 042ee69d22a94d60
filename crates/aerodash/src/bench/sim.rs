//! `aerodash bench sim`.
use super::Figure;
use crate::config::Config;
use anyhow::Result;

pub fn run(_cfg: &Config, _quick: bool) -> Result<Vec<Figure>> {
    anyhow::bail!("bench section `sim` is not implemented yet")
}
