//! The runtimes an exported or trained policy runs in, so that they can be compared row by row
//! (`aerodash act --policy DIR|FILE --obs obs.csv --out act.csv`):
//!
//! - a policy directory or policy file: our own forward pass (`task::obs::to_goal_frame`, `nn`,
//!   `task::ActionMap`);
//! - a `.onnx` file (from `aerodash export --format onnx`, or any model with inputs `[N, 27]` and
//!   `[N, 1]` whose first output is `[N, 4]`): tract (the optional `tract` feature);
//! - a deployment `.safetensors` (from `aerodash export --format safetensors`): the `policy` crate.
//!
//! Every runtime gets the same inputs: the world-frame observation (`task::obs::observe_world`) and
//! the goal heading, and turns the observation into the goal frame itself.
//!
//! Observations CSV: 28 comma-separated numbers per row, the 27 world-frame observation values in
//! the order of `task::obs::OBS_WORLD_LAYOUT` (the next waypoint relative to the goal and
//! `has_next` after the previous action; four zeros when the goal is the last) and the goal heading
//! `goal_yaw_rad` [rad]. A first line starting with a letter is a header: it names 28 columns, one
//! of them `goal_yaw_rad` (at any position; the other 27 are the observation in order), and a
//! header without that column is refused. Without a header `goal_yaw_rad` is the last column.
//! Blank lines are skipped. Actions CSV: a header line, then 4 numbers per row (collective
//! mass-normalised thrust m/s², body rates x, y, z rad/s), each the shortest decimal that reads
//! back as the same f32.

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

/// Name of the goal-heading column of the observations CSV.
pub const GOAL_YAW_COLUMN: &str = "goal_yaw_rad";

/// Column names of an observations CSV as `aerodash` writes it: the world-frame observation
/// (`task::obs::OBS_WORLD_LAYOUT`), then [`GOAL_YAW_COLUMN`].
pub const OBS_CSV_COLUMNS: [&str; task::OBS_DIM + 1] = [
    "vel_x",
    "vel_y",
    "vel_z",
    "r00",
    "r01",
    "r02",
    "r10",
    "r11",
    "r12",
    "r20",
    "r21",
    "r22",
    "pos_rel_goal_x",
    "pos_rel_goal_y",
    "pos_rel_goal_z",
    "omega_x",
    "omega_y",
    "omega_z",
    "heading_world",
    "prev_thrust",
    "prev_wx",
    "prev_wy",
    "prev_wz",
    "next_rel_goal_x",
    "next_rel_goal_y",
    "next_rel_goal_z",
    "has_next",
    GOAL_YAW_COLUMN,
];

/// The rows of an observations CSV: what every runtime takes.
#[derive(Debug, Clone, PartialEq)]
pub struct Observations {
    /// `rows × 27` world-frame observations, row-major.
    pub obs_world: Vec<f32>,
    /// `rows` goal headings [rad].
    pub goal_yaw_rad: Vec<f32>,
    /// Number of rows.
    pub rows: usize,
}

/// Reads the observations CSV (see the module docs). Errors name the line and column.
pub fn read_obs_csv(path: &Path) -> Result<Observations> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| invalid(format!("cannot read the observations file {}: {e}", path.display())))?;
    parse_obs_csv(&text).map_err(|e| invalid(format!("observations file {}: {e}", path.display())))
}

/// Parses observation rows (see the module docs).
pub fn parse_obs_csv(text: &str) -> Result<Observations> {
    let want = task::OBS_DIM + 1;
    let what = format!("the {} world-frame observation values and {GOAL_YAW_COLUMN}", task::OBS_DIM);
    let mut obs = Observations { obs_world: Vec::new(), goal_yaw_rad: Vec::new(), rows: 0 };
    // Without a header the goal heading is the last column.
    let mut yaw_column = task::OBS_DIM;
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if i == 0 && line.starts_with(|c: char| c.is_ascii_alphabetic()) {
            yaw_column = fields.iter().position(|f| *f == GOAL_YAW_COLUMN).ok_or_else(|| {
                invalid(format!(
                    "the header has no `{GOAL_YAW_COLUMN}` column: each row holds {what} (the goal heading in rad)"
                ))
            })?;
            if fields.len() != want {
                return Err(invalid(format!("the header names {} columns, expected {want} ({what})", fields.len())));
            }
            continue;
        }
        if fields.len() != want {
            return Err(invalid(format!("line {line_no}: {} columns, expected {want} ({what})", fields.len())));
        }
        for (c, f) in fields.iter().enumerate() {
            let v: f32 =
                f.parse().map_err(|_| invalid(format!("line {line_no}, column {}: `{f}` is not a number", c + 1)))?;
            if !v.is_finite() {
                return Err(invalid(format!("line {line_no}, column {}: `{f}` is not a finite number", c + 1)));
            }
            if c == yaw_column {
                obs.goal_yaw_rad.push(v);
            } else {
                obs.obs_world.push(v);
            }
        }
        obs.rows += 1;
    }
    if obs.rows == 0 {
        return Err(invalid("no observation rows".into()));
    }
    Ok(obs)
}

/// An observations CSV of `rows × 27` world-frame observations and their goal headings, with the
/// header [`OBS_CSV_COLUMNS`]; each value the shortest decimal that reads back as the same f32.
pub fn obs_csv(obs_world: &[f32], goal_yaw_rad: &[f32]) -> String {
    let mut text = OBS_CSV_COLUMNS.join(",");
    text.push('\n');
    for (row, psi) in obs_world.chunks_exact(task::OBS_DIM).zip(goal_yaw_rad) {
        for v in row {
            text.push_str(&format!("{v},"));
        }
        text.push_str(&format!("{psi}\n"));
    }
    text
}

/// Commands through tract for `rows × 27` world-frame observations and `rows` goal headings: the
/// model's first output, `rows × 4`. Needs the `tract` cargo feature; without it, an error that
/// says so.
#[cfg(not(feature = "tract"))]
pub fn tract_actions(model_path: &Path, _obs_world: &[f32], _goal_yaw_rad: &[f32], _rows: usize) -> Result<Vec<f32>> {
    Err(invalid(format!(
        "{}: this aerodash was built without an ONNX runtime (the `tract` cargo feature); rebuild with \
         `cargo build --release --features tract`, or run the policy directory or its deployment file \
         (`aerodash export --format safetensors`) instead",
        model_path.display()
    )))
}

/// Whether this binary can run ONNX files (the `tract` feature).
pub const HAS_TRACT: bool = cfg!(feature = "tract");

/// Commands through tract for `rows × 27` world-frame observations and `rows` goal headings: the
/// model's first output, `rows × 4`. A model of another `aerodash.format` (such as
/// `aerodash-policy-onnx/1`, whose one input was the goal-frame observation, or
/// `aerodash-policy-onnx/2`, whose `obs_world` had 23 values) is refused naming both.
#[cfg(feature = "tract")]
pub fn tract_actions(model_path: &Path, obs_world: &[f32], goal_yaw_rad: &[f32], rows: usize) -> Result<Vec<f32>> {
    use tract_onnx::prelude::*;
    let onnx = tract_onnx::onnx();
    let proto = onnx
        .proto_model_for_path(model_path)
        .map_err(|e| invalid(format!("tract cannot read {}: {e:#}", model_path.display())))?;
    let format = proto.metadata_props.iter().find(|e| e.key == "aerodash.format").map(|e| e.value.clone());
    if let Some(f) = format.filter(|f| f != crate::export::ONNX_FORMAT) {
        return Err(invalid(format!(
            "{}: aerodash.format `{f}` is not supported (expected `{}`, whose inputs are obs_world [N, {}] and \
             goal_yaw_rad): export the policy again",
            model_path.display(),
            crate::export::ONNX_FORMAT,
            task::OBS_DIM
        )));
    }
    let inputs = proto.graph.as_ref().map_or(0, |g| g.input.len());
    if inputs != 2 {
        return Err(invalid(format!(
            "{}: the model takes {inputs} inputs, expected 2 (obs_world [N, {}], goal_yaw_rad [N, 1])",
            model_path.display(),
            task::OBS_DIM
        )));
    }
    let model = onnx
        .model_for_proto_model(&proto)
        .and_then(|m| m.into_optimized())
        .and_then(|m| m.into_runnable())
        .map_err(|e| invalid(format!("tract cannot load {}: {e:#}", model_path.display())))?;
    let input = Tensor::from_shape(&[rows, obs_world.len() / rows.max(1)], obs_world)
        .map_err(|e| invalid(format!("tract input: {e:#}")))?;
    let yaw = Tensor::from_shape(&[rows, 1], goal_yaw_rad).map_err(|e| invalid(format!("tract input: {e:#}")))?;
    let outputs = model
        .run(tvec!(input.into(), yaw.into()))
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

/// Commands through the `policy` crate for `rows × 27` world-frame observations and `rows` goal
/// headings, from a deployment file's bytes.
pub fn crate_actions(bytes: &[u8], obs_world: &[f32], goal_yaw_rad: &[f32], rows: usize) -> Result<Vec<f32>> {
    let mut p = aerodash_policy::Policy::from_bytes(bytes).map_err(DeployError::PolicyCrate)?;
    let width = obs_world.len() / rows.max(1);
    if p.obs_dim() != width {
        return Err(invalid(format!("the deployment file takes {} observations, the rows hold {width}", p.obs_dim())));
    }
    let mut out = vec![0.0f32; rows * p.act_dim()];
    for ((o, &psi), a) in obs_world.chunks_exact(width).zip(goal_yaw_rad).zip(out.chunks_exact_mut(task::ACT_DIM)) {
        p.act(o, psi, a).map_err(DeployError::PolicyCrate)?;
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

    const N: usize = task::OBS_DIM;

    fn row(v: f32, psi: f32) -> String {
        let mut r = vec![format!("{v}"); N];
        r.push(format!("{psi}"));
        r.join(",")
    }

    #[test]
    fn csv_rows_header_and_errors() {
        assert_eq!(N, 27);
        let header = OBS_CSV_COLUMNS.join(",");
        let text = format!("{header}\n{}\n\n{}\n", row(1.0, 0.7), row(-2.5, -3.0));
        let o = parse_obs_csv(&text).unwrap();
        assert_eq!(o.rows, 2);
        assert_eq!(o.obs_world.len(), 2 * N);
        assert_eq!((o.obs_world[0], o.obs_world[N - 1], o.obs_world[N]), (1.0, 1.0, -2.5));
        assert_eq!(o.goal_yaw_rad, [0.7, -3.0]);
        // Without a header the first line is data and the goal heading the last column.
        let o = parse_obs_csv(&row(0.5, 1.5)).unwrap();
        assert_eq!((o.rows, o.goal_yaw_rad[0]), (1, 1.5));
        // A header may put goal_yaw_rad first.
        let mut first: Vec<&str> = vec![GOAL_YAW_COLUMN];
        first.extend(&OBS_CSV_COLUMNS[..N]);
        let o = parse_obs_csv(&format!("{}\n0.25,{}\n", first.join(","), vec!["2"; N].join(","))).unwrap();
        assert_eq!((o.goal_yaw_rad[0], o.obs_world.clone()), (0.25, vec![2.0; N]));
        // The 27 observation values alone, with or without a header, are refused naming the column.
        let bare = vec!["1"; N].join(",");
        let e = parse_obs_csv(&format!("{}\n{bare}\n", OBS_CSV_COLUMNS[..N].join(","))).unwrap_err().to_string();
        assert!(e.contains("no `goal_yaw_rad` column"), "{e}");
        let e = parse_obs_csv(&format!("{bare}\n")).unwrap_err().to_string();
        assert!(e.contains("line 1: 27 columns, expected 28") && e.contains("goal_yaw_rad"), "{e}");
        // So are rows of the 23 values without the next waypoint and the goal heading.
        let old = vec!["1"; 24].join(",");
        let e = parse_obs_csv(&format!("{old}\n")).unwrap_err().to_string();
        assert!(e.contains("line 1: 24 columns, expected 28") && e.contains("27 world-frame"), "{e}");
        let e = parse_obs_csv(&format!("{header},extra\n{}\n", row(1.0, 0.0))).unwrap_err().to_string();
        assert!(e.contains("header names 29 columns, expected 28"), "{e}");
        let short = vec!["1"; N - 1].join(",");
        let e = parse_obs_csv(&format!("{}\n{short}\n", row(1.0, 0.0))).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("26 columns"), "{e}");
        let mut bad: Vec<String> = vec!["0".into(); N + 1];
        bad[4] = "x1".into();
        let e = parse_obs_csv(&bad.join(",")).unwrap_err().to_string();
        assert!(e.contains("line 1, column 5") && e.contains("`x1`"), "{e}");
        bad[4] = "NaN".into();
        let e = parse_obs_csv(&format!("{header}\n{}", bad.join(","))).unwrap_err().to_string();
        assert!(e.contains("line 2, column 5") && e.contains("finite"), "{e}");
        bad[4] = "0".into();
        bad[N] = "inf".into();
        let e = parse_obs_csv(&bad.join(",")).unwrap_err().to_string();
        assert!(e.contains("line 1, column 28") && e.contains("finite"), "{e}");
        // A letter on a later line is an error, not a header.
        let e = parse_obs_csv(&format!("{}\nabc\n", row(1.0, 0.0))).unwrap_err().to_string();
        assert!(e.contains("line 2"), "{e}");
        assert!(parse_obs_csv(&format!("{header}\n")).unwrap_err().to_string().contains("no observation rows"));
    }

    #[test]
    fn obs_csv_reads_back_bit_for_bit() {
        let obs: Vec<f32> = (0..2 * N).map(|i| (i as f32 * 0.37).sin() * 10.0f32.powi(i as i32 % 5 - 2)).collect();
        let psi = [0.7f32, -std::f32::consts::PI];
        let text = obs_csv(&obs, &psi);
        assert!(text.starts_with(&format!("{}\n", OBS_CSV_COLUMNS.join(","))));
        let o = parse_obs_csv(&text).unwrap();
        assert_eq!((o.obs_world, o.goal_yaw_rad, o.rows), (obs, psi.to_vec(), 2));
    }

    /// data/examples/obs.csv (the README's example) has this header and physically consistent
    /// rows: a proper rotation matrix and its heading, and a next waypoint on some rows
    /// (`has_next` 1) and none on others (the four values 0).
    #[test]
    fn the_example_observations_follow_the_layout() {
        let text = include_str!("../../../data/examples/obs.csv");
        assert_eq!(text.lines().next(), Some(OBS_CSV_COLUMNS.join(",").as_str()));
        let o = parse_obs_csv(text).unwrap();
        let (mut with_next, mut without) = (0, 0);
        for (r, row) in o.obs_world.chunks_exact(N).enumerate() {
            let m: Vec<f64> = row[3..12].iter().map(|&v| v as f64).collect();
            for i in 0..3 {
                for j in 0..3 {
                    let d: f64 = (0..3).map(|k| m[3 * i + k] * m[3 * j + k]).sum();
                    assert!((d - if i == j { 1.0 } else { 0.0 }).abs() < 1e-6, "row {r}: R Rᵀ [{i}][{j}] = {d}");
                }
            }
            let heading = (m[3] - m[1]).atan2(m[0] + m[4]);
            assert!((heading - row[18] as f64).abs() < 1e-6, "row {r}: heading {} vs {heading}", row[18]);
            assert!(row[19..23].iter().all(|a| a.abs() <= 1.0), "row {r}");
            match row[26] {
                1.0 => with_next += 1,
                0.0 => {
                    assert_eq!(&row[23..26], &[0.0; 3], "row {r}: no next waypoint, its offset must be 0");
                    without += 1;
                }
                h => panic!("row {r}: has_next {h}"),
            }
        }
        assert!(with_next >= 1 && without >= 1, "{with_next} rows with a next waypoint, {without} without");
    }
}
