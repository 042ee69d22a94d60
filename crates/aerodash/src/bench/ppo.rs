//! `aerodash bench ppo`.
use super::Figure;
use crate::config::Config;
use anyhow::Result;

pub fn run(_cfg: &Config, _quick: bool) -> Result<Vec<Figure>> {
    anyhow::bail!("bench section `ppo` is not implemented yet")
}
