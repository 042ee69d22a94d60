//! `aerodash act --policy DIR|FILE --obs obs.csv --out act.csv`: commands for given observations,
//! through the runtime the `--policy` path selects, so runtimes can be compared row by row.
//!
//! - a policy directory (or its `policy.safetensors`): our own forward pass (`nn` + `task::ActionMap`);
//! - a `.onnx` file (from `aerodash export --format onnx`, or any model with input `[N, 23]` whose
//!   first output is `[N, 4]`): tract;
//! - a deployment `.safetensors` (from `aerodash export --format safetensors`): the `policy` crate.
//!
//! Input: 23 comma-separated numbers per row; a first line starting with a letter is a header and
//! is skipped; blank lines are skipped. Output: a header line, then 4 numbers per row (collective
//! mass-normalised thrust m/s², body rates x, y, z rad/s), each the shortest decimal that reads
//! back as the same f32.

use super::common::load_policy;
use super::export::{reference_actions, ACTION_LAYOUT};
use crate::Global;
use anyhow::{anyhow, bail, Context, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Arguments of `aerodash act`.
#[derive(Debug, clap::Args)]
pub struct ActArgs {
    /// Policy directory, policy.safetensors, exported deployment .safetensors, or exported .onnx.
    #[arg(long, value_name = "DIR|FILE")]
    pub policy: PathBuf,
    /// Observations CSV: 23 numbers per row (optional header line).
    #[arg(long, value_name = "FILE")]
    pub obs: PathBuf,
    /// Actions CSV to write (`-`: standard output).
    #[arg(long, value_name = "FILE", default_value = "-")]
    pub out: PathBuf,
}

/// Which runtime evaluates the policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Runtime {
    /// `nn` forward pass + `task::ActionMap`.
    Nn,
    /// tract-onnx on an ONNX file.
    Tract,
    /// The no_std `policy` crate on a deployment file.
    PolicyCrate,
}

/// The runtime a `--policy` path selects.
pub fn runtime_for(path: &Path) -> Result<Runtime> {
    if path.is_dir() {
        return Ok(Runtime::Nn);
    }
    if !path.is_file() {
        bail!("--policy {}: no such file or directory", path.display());
    }
    if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("onnx")) {
        return Ok(Runtime::Tract);
    }
    let r = nn::io::TensorReader::open(path).with_context(|| {
        format!("--policy {}: neither a directory, an .onnx file nor a safetensors file", path.display())
    })?;
    Ok(if r.meta(aerodash_policy::FORMAT_KEY).is_ok() { Runtime::PolicyCrate } else { Runtime::Nn })
}

/// Reads the observations CSV: `rows × 23` values, row-major. Errors
/// name the line and column.
pub fn read_obs_csv(path: &Path) -> Result<(Vec<f32>, usize)> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the observations file {}", path.display()))?;
    parse_obs_csv(&text).with_context(|| format!("observations file {}", path.display()))
}

/// Parses observation rows (see the module docs).
pub fn parse_obs_csv(text: &str) -> Result<(Vec<f32>, usize)> {
    let mut values = Vec::new();
    let mut rows = 0;
    let mut width: Option<usize> = None;
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = line.trim();
        if line.is_empty() || (i == 0 && line.starts_with(|c: char| c.is_ascii_alphabetic())) {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let want = *width.get_or_insert(task::OBS_DIM);
        if fields.len() != want {
            bail!("line {line_no}: {} columns, expected {want} (one observation per row)", fields.len());
        }
        for (c, f) in fields.iter().enumerate() {
            let v: f32 = f.parse().map_err(|_| anyhow!("line {line_no}, column {}: `{f}` is not a number", c + 1))?;
            if !v.is_finite() {
                bail!("line {line_no}, column {}: `{f}` is not a finite number", c + 1);
            }
            values.push(v);
        }
        rows += 1;
    }
    if rows == 0 {
        bail!("no observation rows");
    }
    Ok((values, rows))
}

/// Commands through tract for `rows × width` observations (23 wide): the model's first output, `rows × 4`.
/// Needs the `tract` cargo feature; without it, an error that says so.
#[cfg(not(feature = "tract"))]
pub fn tract_actions(model_path: &Path, _obs: &[f32], _rows: usize) -> Result<Vec<f32>> {
    bail!(
        "{}: this aerodash was built without an ONNX runtime (the `tract` cargo feature); rebuild with \
         `cargo build --release --features tract`, or run the policy directory or its deployment file \
         (`aerodash export --format safetensors`) instead",
        model_path.display()
    )
}

/// Whether this binary can run ONNX files (the `tract` feature).
pub const HAS_TRACT: bool = cfg!(feature = "tract");

/// Commands through tract for `rows × width` observations (23 wide): the model's first output, `rows × 4`.
#[cfg(feature = "tract")]
pub fn tract_actions(model_path: &Path, obs: &[f32], rows: usize) -> Result<Vec<f32>> {
    use tract_onnx::prelude::*;
    let model = tract_onnx::onnx()
        .model_for_path(model_path)
        .and_then(|m| m.into_optimized())
        .and_then(|m| m.into_runnable())
        .map_err(|e| anyhow!("tract cannot load {}: {e:#}", model_path.display()))?;
    let input = Tensor::from_shape(&[rows, obs.len() / rows.max(1)], obs)?;
    let outputs =
        model.run(tvec!(input.into())).map_err(|e| anyhow!("tract cannot run {}: {e:#}", model_path.display()))?;
    let first = outputs.first().ok_or_else(|| anyhow!("{}: the model has no output", model_path.display()))?;
    let view = first.to_plain_array_view::<f32>()?;
    if view.shape() != [rows, task::ACT_DIM] {
        bail!(
            "{}: first output has shape {:?}, expected [{rows}, {}]",
            model_path.display(),
            view.shape(),
            task::ACT_DIM
        );
    }
    Ok(view.iter().copied().collect())
}

/// Commands through the `policy` crate for `rows × width` observations (23 wide) from a deployment
/// file's bytes.
pub fn crate_actions(bytes: &[u8], obs: &[f32], rows: usize) -> Result<Vec<f32>> {
    let mut p = aerodash_policy::Policy::from_bytes(bytes)?;
    let width = obs.len() / rows.max(1);
    if p.obs_dim() != width {
        bail!("the deployment file takes {} observations, the rows hold {width}", p.obs_dim());
    }
    let mut out = vec![0.0f32; rows * p.act_dim()];
    for (o, a) in obs.chunks_exact(width).zip(out.chunks_exact_mut(task::ACT_DIM)) {
        p.act(o, a)?;
    }
    Ok(out)
}

/// Writes the actions CSV (header + `rows × 4`).
pub fn write_actions(out: &Path, actions: &[f32]) -> Result<()> {
    let mut text = ACTION_LAYOUT.map(|(n, _)| n).join(",");
    text.push('\n');
    for a in actions.chunks_exact(task::ACT_DIM) {
        let row: Vec<String> = a.iter().map(|v| format!("{v}")).collect();
        text.push_str(&row.join(","));
        text.push('\n');
    }
    if out == Path::new("-") {
        std::io::stdout().lock().write_all(text.as_bytes()).context("cannot write to standard output")?;
    } else {
        std::fs::write(out, text).with_context(|| format!("cannot write {}", out.display()))?;
    }
    Ok(())
}

pub fn run(args: ActArgs, global: &Global) -> Result<()> {
    let runtime = runtime_for(&args.policy)?;
    let (obs, rows) = read_obs_csv(&args.obs)?;
    let actions = match runtime {
        Runtime::Nn => {
            let lp = load_policy(global, &args.policy)?;
            let od = obs.len() / rows;
            if lp.policy.obs_dim() != od || lp.policy.act_dim() != task::ACT_DIM {
                bail!(
                    "the policy maps {} → {}, the rows hold {od} observations (expected {} → {})",
                    lp.policy.obs_dim(),
                    lp.policy.act_dim(),
                    task::OBS_DIM,
                    task::ACT_DIM
                );
            }
            reference_actions(&lp.policy, &lp.action_map, &obs, rows)
        }
        Runtime::Tract => tract_actions(&args.policy, &obs, rows)?,
        Runtime::PolicyCrate => {
            let bytes =
                std::fs::read(&args.policy).with_context(|| format!("cannot read {}", args.policy.display()))?;
            crate_actions(&bytes, &obs, rows).with_context(|| format!("{}", args.policy.display()))?
        }
    };
    write_actions(&args.out, &actions)?;
    let name = match runtime {
        Runtime::Nn => "the nn forward pass",
        Runtime::Tract => "tract (ONNX)",
        Runtime::PolicyCrate => "the policy crate",
    };
    eprintln!("act: {rows} observations through {name}");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(v: f32) -> String {
        vec![format!("{v}"); 23].join(",")
    }

    #[test]
    fn csv_rows_header_and_errors() {
        let text = format!("vel_x,...\n{}\n\n{}\n", row(1.0), row(-2.5));
        let (v, rows) = parse_obs_csv(&text).unwrap();
        assert_eq!(rows, 2);
        assert_eq!(v.len(), 46);
        assert_eq!((v[0], v[23]), (1.0, -2.5));
        // Without a header the first line is data.
        assert_eq!(parse_obs_csv(&row(0.5)).unwrap().1, 1);
        let short = vec!["1"; 22].join(",");
        let e = parse_obs_csv(&format!("{}\n{short}\n", row(1.0))).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("22 columns"), "{e}");
        let mut bad: Vec<String> = vec!["0".into(); 23];
        bad[4] = "x1".into();
        let e = parse_obs_csv(&bad.join(",")).unwrap_err().to_string();
        assert!(e.contains("line 1, column 5") && e.contains("`x1`"), "{e}");
        bad[4] = "NaN".into();
        let e = parse_obs_csv(&format!("h\n{}", bad.join(","))).unwrap_err().to_string();
        assert!(e.contains("line 2, column 5") && e.contains("finite"), "{e}");
        // A letter on a later line is an error, not a header.
        let e = parse_obs_csv(&format!("{}\nabc\n", row(1.0))).unwrap_err().to_string();
        assert!(e.contains("line 2"), "{e}");
        assert!(parse_obs_csv("header only\n").unwrap_err().to_string().contains("no observation rows"));
    }
}
