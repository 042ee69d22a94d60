//! Batch planning (`aerodash plan --problems IN.json --out OUT.json`, docs/PMM.md has both
//! formats): each problem of `{"problems": [...]}` is planned independently; a bad problem gets
//! `"ok": false` and an error naming its field while the rest of the batch runs.

use crate::{Limits, PmmConfig};
use serde::{Deserialize, Serialize};

/// A problem file that is not `{"problems": [...]}`.
#[derive(Debug, thiserror::Error)]
#[error("malformed problem file (expected {{\"problems\": [...]}})")]
pub struct ProblemFileError(#[source] serde_json::Error);

/// One batch problem. Unknown keys are ignored.
#[derive(Debug, Deserialize)]
struct Problem {
    waypoints: Option<Vec<Vec<f64>>>,
    start_velocity: Option<Vec<f64>>,
    end_velocity: Option<Vec<f64>>,
    max_acc_norm: Option<f64>,
    max_vel: Option<f64>,
    g: Option<f64>,
    sample_times: Option<Vec<f64>>,
}

#[derive(Debug, Deserialize)]
struct ProblemFile {
    problems: Vec<serde_json::Value>,
}

/// One sample of a planned trajectory: time (s), position (m), velocity (m/s), acceleration (m/s²).
#[derive(Debug, Serialize)]
pub struct SampleOut {
    /// Time [s].
    pub t: f64,
    /// Position [m].
    pub p: [f64; 3],
    /// Velocity [m/s].
    pub v: [f64; 3],
    /// Acceleration [m/s²].
    pub a: [f64; 3],
}

/// The result of one problem, as written into the output file.
#[derive(Debug, Serialize)]
pub struct ResultOut {
    /// The problem's `id`, as given (null when it has none).
    pub id: serde_json::Value,
    /// Whether it was planned.
    pub ok: bool,
    /// Minimum time through all waypoints [s].
    pub total_time: Option<f64>,
    /// Time of each segment [s].
    pub segment_times: Option<Vec<f64>>,
    /// Velocity at each waypoint [m/s].
    pub waypoint_velocities: Option<Vec<[f64; 3]>>,
    /// The samples asked for (`sample_times`, or 9 evenly spaced).
    pub samples: Option<Vec<SampleOut>>,
    /// Planning time [µs] (machine-dependent).
    pub plan_time_us: Option<f64>,
    /// Why it was not planned, naming the field.
    pub error: Option<String>,
}

fn vec3(v: &[f64], field: &str) -> std::result::Result<[f64; 3], String> {
    if v.len() != 3 {
        return Err(format!("invalid `{field}`: needs 3 components, got {}", v.len()));
    }
    Ok([v[0], v[1], v[2]])
}

fn field_num(x: Option<f64>, default: f64) -> f64 {
    x.unwrap_or(default)
}

/// A problem's waypoints, start and end velocity [m/s] and limits, checked.
type Prepared = (Vec<[f64; 3]>, [f64; 3], [f64; 3], Limits);

/// Plans one batch problem; errors are messages naming the field.
pub fn plan_problem(raw: &serde_json::Value, cfg: &PmmConfig) -> ResultOut {
    let id = raw.get("id").cloned().unwrap_or(serde_json::Value::Null);
    let fail = |id: serde_json::Value, e: String| ResultOut {
        id,
        ok: false,
        total_time: None,
        segment_times: None,
        waypoint_velocities: None,
        samples: None,
        plan_time_us: None,
        error: Some(e),
    };
    let p: Problem = match serde_json::from_value(raw.clone()) {
        Ok(p) => p,
        Err(e) => return fail(id, format!("malformed problem: {e}")),
    };
    let prep = || -> std::result::Result<Prepared, String> {
        let wps = p.waypoints.as_ref().ok_or("missing `waypoints`")?;
        let mut w = Vec::with_capacity(wps.len());
        for (i, x) in wps.iter().enumerate() {
            w.push(vec3(x, &format!("waypoints[{i}]"))?);
        }
        let v0 = match &p.start_velocity {
            Some(v) => vec3(v, "start_velocity")?,
            None => [0.0; 3],
        };
        let v1 = match &p.end_velocity {
            Some(v) => vec3(v, "end_velocity")?,
            None => [0.0; 3],
        };
        let lim = Limits {
            max_acc_norm_mps2: field_num(p.max_acc_norm, cfg.max_acc_norm_mps2),
            max_vel_mps: field_num(p.max_vel, cfg.max_vel_mps),
            g_mps2: field_num(p.g, 9.8066),
        };
        if let Some(ts) = &p.sample_times {
            if let Some(i) = ts.iter().position(|t| !t.is_finite()) {
                return Err(format!("invalid `sample_times[{i}]`: must be finite"));
            }
        }
        Ok((w, v0, v1, lim))
    };
    let (w, v0, v1, lim) = match prep() {
        Ok(x) => x,
        Err(e) => return fail(id, e),
    };
    let t0 = std::time::Instant::now();
    let tr = match crate::plan(&w, v0, v1, &lim, cfg) {
        Ok(t) => t,
        Err(e) => return fail(id, e.to_string()),
    };
    let us = t0.elapsed().as_secs_f64() * 1e6;
    let total = tr.total_time_s();
    let times: Vec<f64> = match &p.sample_times {
        Some(ts) => ts.clone(),
        None => (0..9).map(|i| total * i as f64 / 8.0).collect(),
    };
    let samples = times
        .iter()
        .map(|&t| {
            let s = tr.sample(t);
            SampleOut { t, p: s.p, v: s.v, a: s.a }
        })
        .collect();
    ResultOut {
        id,
        ok: true,
        total_time: Some(total),
        segment_times: Some(tr.segment_times_s().to_vec()),
        waypoint_velocities: Some(tr.waypoint_velocities().to_vec()),
        samples: Some(samples),
        plan_time_us: Some(us),
        error: None,
    }
}

/// Plans every problem of a problem file's text, in order.
pub fn plan_batch(text: &str, cfg: &PmmConfig) -> Result<Vec<ResultOut>, ProblemFileError> {
    let file: ProblemFile = serde_json::from_str(text).map_err(ProblemFileError)?;
    Ok(file.problems.iter().map(|p| plan_problem(p, cfg)).collect())
}
