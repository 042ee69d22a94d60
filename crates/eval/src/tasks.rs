//! Flight tasks: the tasks file (`aerodash eval --tasks`), the paper shapes and random tasks.

use crate::EvalError;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

/// How a flight starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StartSpec {
    /// Start position [m, world].
    pub position: [f64; 3],
    /// Start velocity [m/s, world] (default at rest).
    #[serde(default)]
    pub velocity: [f64; 3],
    /// Start heading [rad] (default 0).
    #[serde(default)]
    pub heading: f64,
}

/// Where a flight ends: hover at `position` with `heading`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoalSpec {
    /// Goal position [m, world].
    pub position: [f64; 3],
    /// Goal heading [rad] (default 0).
    #[serde(default)]
    pub heading: f64,
}

/// One flight: start, intermediate waypoints (in order, before the goal), goal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FlightTask {
    /// Unique name of the task within its file.
    pub id: String,
    /// Where and how the flight starts.
    pub start: StartSpec,
    /// Intermediate waypoints, in flight order [m, world frame] (default none).
    #[serde(default)]
    pub waypoints: Vec<[f64; 3]>,
    /// Where the flight ends.
    pub goal: GoalSpec,
}

#[derive(Deserialize)]
struct TasksFile {
    tasks: Vec<serde_json::Value>,
}

impl FlightTask {
    /// All points of the flight in order: start, waypoints, goal.
    pub fn points(&self) -> Vec<[f64; 3]> {
        let mut v = Vec::with_capacity(self.waypoints.len() + 2);
        v.push(self.start.position);
        v.extend_from_slice(&self.waypoints);
        v.push(self.goal.position);
        v
    }

    /// Checks every number is finite.
    pub fn validate(&self) -> Result<(), EvalError> {
        let bad = |field: String| Err(EvalError::Task { id: self.id.clone(), field, reason: "must be finite".into() });
        if self.start.position.iter().any(|x| !x.is_finite()) {
            return bad("start.position".into());
        }
        if self.start.velocity.iter().any(|x| !x.is_finite()) {
            return bad("start.velocity".into());
        }
        if !self.start.heading.is_finite() {
            return bad("start.heading".into());
        }
        for (i, w) in self.waypoints.iter().enumerate() {
            if w.iter().any(|x| !x.is_finite()) {
                return bad(format!("waypoints[{i}]"));
            }
        }
        if self.goal.position.iter().any(|x| !x.is_finite()) {
            return bad("goal.position".into());
        }
        if !self.goal.heading.is_finite() {
            return bad("goal.heading".into());
        }
        Ok(())
    }
}

/// Parses a tasks file (`{"tasks": [...]}`); unknown keys are ignored; an error names the task
/// (by index and id) and the field.
pub fn parse_tasks(text: &str) -> Result<Vec<FlightTask>, EvalError> {
    let file: TasksFile = serde_json::from_str(text).map_err(|e| EvalError::TasksFile(format!("{e}")))?;
    if file.tasks.is_empty() {
        return Err(EvalError::TasksFile("`tasks` is empty".into()));
    }
    let mut out = Vec::with_capacity(file.tasks.len());
    let mut ids = std::collections::HashSet::new();
    for (i, v) in file.tasks.into_iter().enumerate() {
        let id = v.get("id").and_then(|x| x.as_str()).map(str::to_string).unwrap_or_else(|| format!("#{i}"));
        let t: FlightTask = serde_path_to_error::deserialize(v)
            .map_err(|e| EvalError::TasksFile(format!("tasks[{i}] (id {id}): at `{}`: {}", e.path(), e.inner())))?;
        t.validate()?;
        if !ids.insert(t.id.clone()) {
            return Err(EvalError::TasksFile(format!("tasks[{i}]: duplicate id `{}`", t.id)));
        }
        out.push(t);
    }
    Ok(out)
}

/// `n` random state-to-state tasks: start uniform in ±`range_m` per axis around the origin, heading
/// uniform in ±π, at rest; goal hover at the origin with heading 0 — the training distribution's
/// last stage. Reproducible from `seed`.
pub fn random_tasks(n: usize, range_m: f64, seed: u64) -> Vec<FlightTask> {
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
    (0..n)
        .map(|i| {
            let p = [0, 1, 2].map(|_| if range_m > 0.0 { rng.random_range(-range_m..=range_m) } else { 0.0 });
            let h = rng.random_range(-std::f64::consts::PI..=std::f64::consts::PI);
            FlightTask {
                id: format!("r{i:04}"),
                start: StartSpec { position: p, velocity: [0.0; 3], heading: h },
                waypoints: vec![],
                goal: GoalSpec { position: [0.0; 3], heading: 0.0 },
            }
        })
        .collect()
}

/// The scenarios file format of `data/scenarios/paper_shapes.json`.
#[derive(Deserialize)]
struct ScenarioFile {
    scenarios: Vec<Scenario>,
}

#[derive(Deserialize)]
struct Scenario {
    id: String,
    waypoints: Vec<[f64; 3]>,
}

/// The paper's three evaluation shapes (line, zigzag, 3-D semicircle), as this project defines them
/// in `data/scenarios/paper_shapes.json` (the paper gives no coordinates); built into the library.
pub const PAPER_SHAPES_JSON: &str = include_str!("../../../data/scenarios/paper_shapes.json");

/// The paper's shapes ([`PAPER_SHAPES_JSON`]) as tasks from rest to hover at the last point.
pub fn paper_shapes() -> Vec<FlightTask> {
    parse_scenarios(PAPER_SHAPES_JSON).expect("the built-in scenarios parse (tested)")
}

/// The scenarios of `file`, or the built-in paper shapes ([`paper_shapes`]) without it, with the
/// name of where they came from (for messages and reports).
pub fn load_scenarios(file: Option<&std::path::Path>) -> Result<(Vec<FlightTask>, String), EvalError> {
    match file {
        None => Ok((paper_shapes(), "data/scenarios/paper_shapes.json".to_string())),
        Some(f) => {
            let text =
                std::fs::read_to_string(f).map_err(|source| EvalError::Read { path: f.to_path_buf(), source })?;
            Ok((parse_scenarios(&text)?, f.display().to_string()))
        }
    }
}

/// Reads a scenarios file (`{"scenarios": [{"id", "waypoints": [start, ..., goal]}]}`) as tasks
/// from rest to hover at the last point.
pub fn parse_scenarios(text: &str) -> Result<Vec<FlightTask>, EvalError> {
    let f: ScenarioFile = serde_json::from_str(text).map_err(|e| EvalError::TasksFile(format!("{e}")))?;
    f.scenarios.into_iter().map(|s| from_waypoints(&s.id, &s.waypoints)).collect()
}

/// A task through `points` (start first, goal last), from rest, heading 0.
pub fn from_waypoints(id: &str, points: &[[f64; 3]]) -> Result<FlightTask, EvalError> {
    if points.len() < 2 {
        return Err(EvalError::Task {
            id: id.into(),
            field: "waypoints".into(),
            reason: "needs at least a start and a goal".into(),
        });
    }
    let t = FlightTask {
        id: id.to_string(),
        start: StartSpec { position: points[0], velocity: [0.0; 3], heading: 0.0 },
        waypoints: points[1..points.len() - 1].to_vec(),
        goal: GoalSpec { position: points[points.len() - 1], heading: 0.0 },
    };
    t.validate()?;
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_defaults_and_ignores_unknown_keys() {
        let t = parse_tasks(
            r#"{"tasks": [{"id": "a", "start": {"position": [1,2,3]}, "goal": {"position": [0,0,0]}, "extra": 5}]}"#,
        )
        .unwrap();
        assert_eq!(t[0].start.velocity, [0.0; 3]);
        assert_eq!(t[0].points(), vec![[1.0, 2.0, 3.0], [0.0; 3]]);
    }

    #[test]
    fn rejects_malformed_files_naming_the_place() {
        for (text, needle) in [
            ("not json", "expected"),
            (r#"{"tasks": []}"#, "empty"),
            (r#"{"tasks": [{"id": "a", "goal": {"position": [0,0,0]}}]}"#, "start"),
            (
                r#"{"tasks": [{"id": "a", "start": {"position": [1,2]}, "goal": {"position": [0,0,0]}}]}"#,
                "start.position",
            ),
            (
                r#"{"tasks": [{"id": "a", "start": {"position": [1,2,3]}, "goal": {"position": [0,0,"x"]}}]}"#,
                "goal.position",
            ),
            (
                r#"{"tasks": [{"id": "a", "start": {"position": [1,2,3]}, "goal": {"position": [0,0,0]}}, {"id": "a", "start": {"position": [1,2,3]}, "goal": {"position": [0,0,0]}}]}"#,
                "duplicate",
            ),
        ] {
            let e = parse_tasks(text).unwrap_err().to_string();
            assert!(e.contains(needle), "{text}: {e}");
        }
    }

    #[test]
    fn random_tasks_are_reproducible_and_in_range() {
        let a = random_tasks(50, 20.0, 7);
        assert_eq!(a, random_tasks(50, 20.0, 7));
        assert_ne!(a, random_tasks(50, 20.0, 8));
        assert!(a.iter().all(|t| t.start.position.iter().all(|x| x.abs() <= 20.0)));
    }

    #[test]
    fn paper_shapes_parse() {
        let t = parse_scenarios(PAPER_SHAPES_JSON).unwrap();
        assert_eq!(t, paper_shapes());
        assert_eq!(t.iter().map(|t| t.id.as_str()).collect::<Vec<_>>(), ["line", "zigzag", "semicircle"]);
        assert_eq!(t[1].waypoints.len(), 3);
    }
}
