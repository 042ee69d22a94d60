//! The runtimes an exported or trained policy runs in, so that they can be compared row by row
//! (`aerodash act --policy DIR|FILE --obs obs.csv --out act.csv`):
//!
//! - a policy directory or policy file: our own forward pass (`nn` + `task::ActionMap`);
//! - a `.onnx` file (from `aerodash export --format onnx`, or any model with input `[N, 23]` whose
//!   first output is `[N, 4]`): tract (the optional `tract` feature);
//! - a deployment `.safetensors` (from `aerodash export --format safetensors`): the `policy` crate.
//!
//! Observations CSV: 23 comma-separated numbers per row; a first line starting with a letter is a
//! header and is skipped; blank lines are skipped. Actions CSV: a header line, then 4 numbers per
//! row (collective mass-normalised thrust m/s², body rates x, y, z rad/s), each the shortest
//! decimal that reads back as the same f32.

use crate::export::ACTION_LAYOUT;
use crate::DeployError;
use std::path::Path;

type Result<T> = std::result::Result<T, DeployError>;

fn invalid(msg: String) -> DeployError {
    DeployError::Invalid(msg)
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
        return Err(invalid(format!("--policy {}: no such file or directory", path.display())));
    }
    if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("onnx")) {
        return Ok(Runtime::Tract);
    }
    let r = nn::io::TensorReader::open(path)
        .map_err(|source| DeployError::NotAPolicy { path: path.to_path_buf(), source })?;
    Ok(if r.meta(aerodash_policy::FORMAT_KEY).is_ok() { Runtime::PolicyCrate } else { Runtime::Nn })
}

/// Reads the observations CSV: `rows × 23` values, row-major. Errors
/// name the line and column.
pub fn read_obs_csv(path: &Path) -> Result<(Vec<f32>, usize)> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| invalid(format!("cannot read the observations file {}: {e}", path.display())))?;
    parse_obs_csv(&text).map_err(|e| invalid(format!("observations file {}: {e}", path.display())))
}

/// Parses observation rows (see the module docs).
pub fn parse_obs_csv(text: &str) -> Result<(Vec<f32>, usize)> {
    let mut values = Vec::new();
    let mut rows = 0;
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = line.trim();
        if line.is_empty() || (i == 0 && line.starts_with(|c: char| c.is_ascii_alphabetic())) {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let want = task::OBS_DIM;
        if fields.len() != want {
            return Err(invalid(format!(
                "line {line_no}: {} columns, expected {want} (one observation per row)",
                fields.len()
            )));
        }
        for (c, f) in fields.iter().enumerate() {
            let v: f32 =
                f.parse().map_err(|_| invalid(format!("line {line_no}, column {}: `{f}` is not a number", c + 1)))?;
            if !v.is_finite() {
                return Err(invalid(format!("line {line_no}, column {}: `{f}` is not a finite number", c + 1)));
            }
            values.push(v);
        }
        rows += 1;
    }
    if rows == 0 {
        return Err(invalid("no observation rows".into()));
    }
    Ok((values, rows))
}

/// Commands through tract for `rows × width` observations (23 wide): the model's first output, `rows × 4`.
/// Needs the `tract` cargo feature; without it, an error that says so.
#[cfg(not(feature = "tract"))]
pub fn tract_actions(model_path: &Path, _obs: &[f32], _rows: usize) -> Result<Vec<f32>> {
    Err(invalid(format!(
        "{}: this aerodash was built without an ONNX runtime (the `tract` cargo feature); rebuild with \
         `cargo build --release --features tract`, or run the policy directory or its deployment file \
         (`aerodash export --format safetensors`) instead",
        model_path.display()
    )))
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
        .map_err(|e| invalid(format!("tract cannot load {}: {e:#}", model_path.display())))?;
    let input = Tensor::from_shape(&[rows, obs.len() / rows.max(1)], obs)
        .map_err(|e| invalid(format!("tract input: {e:#}")))?;
    let outputs = model
        .run(tvec!(input.into()))
        .map_err(|e| invalid(format!("tract cannot run {}: {e:#}", model_path.display())))?;
    let first = outputs.first().ok_or_else(|| invalid(format!("{}: the model has no output", model_path.display())))?;
    let view = first.to_plain_array_view::<f32>().map_err(|e| invalid(format!("tract output: {e:#}")))?;
    if view.shape() != [rows, task::ACT_DIM] {
        return Err(invalid(format!(
            "{}: first output has shape {:?}, expected [{rows}, {}]",
            model_path.display(),
            view.shape(),
            task::ACT_DIM
        )));
    }
    Ok(view.iter().copied().collect())
}

/// Commands through the `policy` crate for `rows × width` observations (23 wide) from a deployment
/// file's bytes.
pub fn crate_actions(bytes: &[u8], obs: &[f32], rows: usize) -> Result<Vec<f32>> {
    let mut p = aerodash_policy::Policy::from_bytes(bytes).map_err(DeployError::PolicyCrate)?;
    let width = obs.len() / rows.max(1);
    if p.obs_dim() != width {
        return Err(invalid(format!("the deployment file takes {} observations, the rows hold {width}", p.obs_dim())));
    }
    let mut out = vec![0.0f32; rows * p.act_dim()];
    for (o, a) in obs.chunks_exact(width).zip(out.chunks_exact_mut(task::ACT_DIM)) {
        p.act(o, a).map_err(DeployError::PolicyCrate)?;
    }
    Ok(out)
}

/// The actions CSV (header + `rows × 4`).
pub fn actions_csv(actions: &[f32]) -> String {
    let mut text = ACTION_LAYOUT.map(|(n, _)| n).join(",");
    text.push('\n');
    for a in actions.chunks_exact(task::ACT_DIM) {
        let row: Vec<String> = a.iter().map(|v| format!("{v}")).collect();
        text.push_str(&row.join(","));
        text.push('\n');
    }
    text
}

impl Runtime {
    /// Its name in messages.
    pub fn name(self) -> &'static str {
        match self {
            Runtime::Nn => "the nn forward pass",
            Runtime::Tract => "tract (ONNX)",
            Runtime::PolicyCrate => "the policy crate",
        }
    }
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
