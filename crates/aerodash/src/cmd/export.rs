//! `aerodash export --policy DIR --format onnx|safetensors --out FILE`: the trained policy as a
//! self-contained file for flight software (the formats: `deploy::export`, docs/DEPLOYMENT.md).
//! The file is read back with the runtime it is meant for (tract for ONNX when built with the
//! `tract` feature, the `policy` crate for safetensors) and compared with our forward pass on
//! world-frame observations at a spread of goal headings.

use super::common::load_policy;
use crate::Global;
use anyhow::{bail, Context, Result};
use deploy::export::{activation_name, max_abs_diff};
use deploy::{reference_actions, sample_world_observations, Deployment};
use std::path::PathBuf;

/// Output format of `aerodash export`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// ONNX model (opset 17), for onnxruntime, tract, TensorRT, ...
    Onnx,
    /// The deployment file of the `policy` crate (and its C ABI).
    Safetensors,
}

/// Arguments of `aerodash export`.
#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// Policy directory (policy.safetensors + config.resolved.toml) or a policy.safetensors file.
    #[arg(long, value_name = "DIR")]
    pub policy: PathBuf,
    /// Output format.
    #[arg(long, value_enum)]
    pub format: Format,
    /// Output file.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

/// Observations used by the check after writing.
const CHECK_ROWS: usize = 64;

/// Runs `aerodash export`.
pub fn run(args: ExportArgs, global: &Global) -> Result<()> {
    let lp = load_policy(global, &args.policy)?;
    let dep = Deployment::new(&lp.bundle)?;
    let bytes = match args.format {
        Format::Onnx => dep.to_onnx().encode(),
        Format::Safetensors => dep.to_safetensors()?,
    };
    nn::io::write_atomic(&args.out, &bytes).with_context(|| format!("cannot write {}", args.out.display()))?;
    let what = format!(
        "export: {} {:?} policy ({}) → {} ({} bytes)",
        activation_name(dep.activation),
        dep.sizes,
        lp.file.display(),
        args.out.display(),
        bytes.len()
    );
    if matches!(args.format, Format::Onnx) && !deploy::HAS_TRACT {
        eprintln!(
            "{what}; not run back: this aerodash was built without the `tract` feature (check the file with \
             scripts/check_onnx.py in onnxruntime, or rebuild with --features tract)"
        );
        return Ok(());
    }
    let policy = &lp.bundle.policy;
    let (obs, yaw) = sample_world_observations(policy, CHECK_ROWS, 1);
    let want = reference_actions(policy, &lp.bundle.spec.action_map, &obs, &yaw, CHECK_ROWS);
    let (got, runtime) = match args.format {
        Format::Onnx => (deploy::tract_actions(&args.out, &obs, &yaw, CHECK_ROWS)?, "tract"),
        Format::Safetensors => (deploy::crate_actions(&bytes, &obs, &yaw, CHECK_ROWS)?, "the policy crate"),
    };
    let diff = max_abs_diff(&got, &want);
    eprintln!(
        "{what}; read back with {runtime}: max |Δ| = {diff:.2e} vs the nn forward pass on {CHECK_ROWS} observations \
         and goal headings"
    );
    if diff > 1e-4 {
        bail!("the exported file disagrees with the policy (max |Δ| = {diff:.3e} > 1e-4): please report this");
    }
    Ok(())
}
