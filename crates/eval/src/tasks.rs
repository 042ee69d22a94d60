//! Flight tasks: the tasks file (`aerodash eval --tasks`), the paper shapes and random tasks.

use crate::EvalError;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

/// How a flight starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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
#[serde(deny_unknown_fields)]
pub struct GoalSpec {
    /// Goal position [m, world].
    pub position: [f64; 3],
    /// Goal heading [rad] (default 0).
    #[serde(default)]
    pub heading: f64,
}

/// One flight: start, intermediate waypoints (in order, before the goal), goal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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

/// Frame of the positions, velocities and headings of a tasks file (its optional top-level
/// `"frame"`): the world frame, the only one.
pub const TASKS_FRAME: &str = "world";

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TasksFile {
    #[serde(default)]
    frame: Option<String>,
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

/// Parses a tasks file (`{"frame"?: "world", "tasks": [...]}`); an unknown key, or a frame
/// other than [`TASKS_FRAME`], is refused; an error names the task (by index and id) and the field.
pub fn parse_tasks(text: &str) -> Result<Vec<FlightTask>, EvalError> {
    let file: TasksFile = serde_json::from_str(text).map_err(|e| EvalError::TasksFile(format!("{e}")))?;
    if let Some(f) = file.frame.as_deref().filter(|f| *f != TASKS_FRAME) {
        return Err(EvalError::TasksFile(format!(
            "`frame` is `{f}`; tasks are given in the `{TASKS_FRAME}` frame (positions in m, velocities in m/s, headings in rad about world z)"
        )));
    }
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

/// The distribution of random state-to-state tasks (the `[eval.random]` table; `eval --random`):
/// by default the full task, from any start state to any goal pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RandomTaskConfig {
    /// Goal position: each axis uniform in ±this around the origin [m] (world frame).
    pub goal_box_half_extent_m: f64,
    /// Start position: the goal plus, per axis, uniform in ±this [m] (`--range`).
    pub start_range_m: f64,
    /// Start heading [rad]: this value for every task (`--start-heading`); absent: uniform in ±π.
    pub start_heading_rad: Option<f64>,
    /// Goal heading [rad]: this value for every task (`--goal-heading`); absent: uniform in ±π.
    pub goal_heading_rad: Option<f64>,
    /// Share of tasks that start moving [0, 1] (`--moving-share`).
    pub moving_share: f64,
    /// A moving start's speed is uniform in [0, this] [m/s] in a direction uniform on the sphere
    /// (`task::draw_start_velocity`; `--start-speed`; 0: every start at rest).
    pub speed_max_mps: f64,
    /// Waypoint sequences (`--waypoints-max`): 0 for single-goal tasks (the default); K ≥ 2: every
    /// task flies through 2 to K waypoints, uniformly, the last being the goal, with the start and
    /// every waypoint uniform in ±[`RandomTaskConfig::waypoint_box_half_extent_m`] per axis (the
    /// goal box and the start range are then not used) [count].
    pub waypoints_max: u32,
    /// The box of waypoint sequences: per axis ±this around the origin [m] (`--waypoint-box`).
    pub waypoint_box_half_extent_m: f64,
}

impl Default for RandomTaskConfig {
    fn default() -> Self {
        Self {
            goal_box_half_extent_m: 10.0,
            start_range_m: 20.0,
            start_heading_rad: None,
            goal_heading_rad: None,
            moving_share: 0.5,
            speed_max_mps: 3.0,
            waypoints_max: 0,
            waypoint_box_half_extent_m: 20.0,
        }
    }
}

impl RandomTaskConfig {
    /// The paper's distribution: goal hover at the origin with heading 0, starts at rest.
    pub fn paper(start_range_m: f64) -> Self {
        Self {
            goal_box_half_extent_m: 0.0,
            start_range_m,
            start_heading_rad: None,
            goal_heading_rad: Some(0.0),
            moving_share: 0.0,
            speed_max_mps: 0.0,
            ..Self::default()
        }
    }

    /// Checks every value, naming the field.
    pub fn validate(&self) -> Result<(), EvalError> {
        let bad = |field: &'static str, reason: String| Err(EvalError::Invalid { field, reason });
        for (f, v) in [
            ("eval.random.goal_box_half_extent_m (--goal-box)", self.goal_box_half_extent_m),
            ("eval.random.start_range_m (--range)", self.start_range_m),
            ("eval.random.speed_max_mps (--start-speed)", self.speed_max_mps),
            ("eval.random.waypoint_box_half_extent_m (--waypoint-box)", self.waypoint_box_half_extent_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, format!("must be finite and ≥ 0, got {v}"));
            }
        }
        for (f, v) in [
            ("eval.random.start_heading_rad (--start-heading)", self.start_heading_rad),
            ("eval.random.goal_heading_rad (--goal-heading)", self.goal_heading_rad),
        ] {
            if let Some(v) = v.filter(|v| !v.is_finite()) {
                return bad(f, format!("must be a finite angle in radians, got {v}"));
            }
        }
        if !(0.0..=1.0).contains(&self.moving_share) {
            return bad(
                "eval.random.moving_share (--moving-share)",
                format!("must be in [0, 1], got {}", self.moving_share),
            );
        }
        if self.waypoints_max == 1 {
            return bad(
                "eval.random.waypoints_max (--waypoints-max)",
                "must be 0 (single goals) or ≥ 2 (a waypoint and the goal), got 1".into(),
            );
        }
        Ok(())
    }

    /// `n` tasks, reproducible from `seed`; task `i` depends only on (`seed`, `i`), and each task
    /// draws its values in one order (goal position, start offset, start heading, goal heading,
    /// start velocity) whether or not a value is fixed, so restricting one dimension keeps the
    /// others. A sequence's count and points are drawn after those.
    pub fn draw(&self, n: usize, seed: u64) -> Result<Vec<FlightTask>, EvalError> {
        self.validate()?;
        let pi = std::f64::consts::PI;
        let sym = |rng: &mut rand_pcg::Pcg64Mcg, r: f64| if r > 0.0 { rng.random_range(-r..=r) } else { 0.0 };
        Ok((0..n)
            .map(|i| {
                let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(crate::task_seed(seed ^ 0x7A5C_0DE5, i));
                let goal = [0, 1, 2].map(|_| sym(&mut rng, self.goal_box_half_extent_m));
                let offset = [0, 1, 2].map(|_| sym(&mut rng, self.start_range_m));
                let start_heading = rng.random_range(-pi..=pi);
                let goal_heading = rng.random_range(-pi..=pi);
                let velocity = task::draw_start_velocity(&mut rng, self.moving_share, self.speed_max_mps);
                let mut start = [0, 1, 2].map(|k| goal[k] + offset[k]);
                let (mut goal, mut waypoints) = (goal, vec![]);
                if self.waypoints_max >= 2 {
                    let n = rng.random_range(2..=self.waypoints_max) as usize;
                    let b = self.waypoint_box_half_extent_m;
                    let mut pts: Vec<[f64; 3]> = (0..=n).map(|_| [0, 1, 2].map(|_| sym(&mut rng, b))).collect();
                    start = pts[0];
                    goal = pts[n];
                    pts.truncate(n);
                    waypoints = pts.split_off(1);
                }
                FlightTask {
                    id: format!("r{i:04}"),
                    start: StartSpec {
                        position: start,
                        velocity,
                        heading: self.start_heading_rad.unwrap_or(start_heading),
                    },
                    waypoints,
                    goal: GoalSpec { position: goal, heading: self.goal_heading_rad.unwrap_or(goal_heading) },
                }
            })
            .collect())
    }
}

/// `n` random tasks of the paper's distribution ([`RandomTaskConfig::paper`]): start uniform in
/// ±`range_m` per axis around the origin, heading uniform in ±π, at rest; goal hover at the origin
/// with heading 0. Reproducible from `seed`.
pub fn random_tasks(n: usize, range_m: f64, seed: u64) -> Vec<FlightTask> {
    RandomTaskConfig::paper(range_m.max(0.0)).draw(n, seed).expect("the paper's distribution is valid")
}

/// The shortest distance [m] in which the vehicle stops from `speed_mps` [m/s] braking at
/// `max_acc_norm − g` (the least deceleration its thrust gives in any direction).
pub fn stopping_distance_m(speed_mps: f64, limits: &pmm::Limits) -> f64 {
    speed_mps * speed_mps / (2.0 * (limits.max_acc_norm_mps2 - limits.g_mps2))
}

/// Refuses a start speed the vehicle cannot stop from inside the flight's bounds
/// (`eval.bounds_margin_m` around its points), naming the field.
pub fn check_stoppable(
    field: &str,
    id: &str,
    speed_mps: f64,
    limits: &pmm::Limits,
    bounds_margin_m: f64,
) -> Result<(), EvalError> {
    let d = stopping_distance_m(speed_mps, limits);
    if d > bounds_margin_m {
        return Err(EvalError::Task {
            id: id.to_string(),
            field: field.to_string(),
            reason: format!(
                "speed {speed_mps:.2} m/s needs {d:.1} m to stop (at max_acc_norm − g = {:.2} m/s²), more than the \
                 {bounds_margin_m} m of eval.bounds_margin_m the flight may leave its points by",
                limits.max_acc_norm_mps2 - limits.g_mps2
            ),
        });
    }
    Ok(())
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
    fn parses_defaults_and_refuses_unknown_keys_and_frames() {
        let t = parse_tasks(
            r#"{"frame": "world", "tasks": [{"id": "a", "start": {"position": [1,2,3]}, "goal": {"position": [0,0,0]}}]}"#,
        )
        .unwrap();
        for (text, needle) in [
            (
                r#"{"tasks": [{"id": "a", "start": {"position": [1,2,3], "velocty": [1,0,0]}, "goal": {"position": [0,0,0]}}]}"#,
                "velocty",
            ),
            (
                r#"{"tasks": [{"id": "a", "start": {"position": [1,2,3]}, "goal": {"position": [0,0,0]}, "extra": 5}]}"#,
                "extra",
            ),
            (
                r#"{"frame": "goal", "tasks": [{"id": "a", "start": {"position": [1,2,3]}, "goal": {"position": [0,0,0]}}]}"#,
                "`goal`",
            ),
        ] {
            let e = parse_tasks(text).unwrap_err().to_string();
            assert!(e.contains(needle), "{text}: {e}");
        }
        assert!(parse_tasks(r#"{"frame": "body", "tasks": []}"#).unwrap_err().to_string().contains("`world`"));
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
    fn the_full_distribution_covers_goal_poses_and_moving_starts() {
        let c = RandomTaskConfig::default();
        let t = c.draw(2000, 3).unwrap();
        assert_eq!(t, c.draw(2000, 3).unwrap());
        let pi = std::f64::consts::PI;
        let frac = |f: &dyn Fn(&FlightTask) -> bool| t.iter().filter(|x| f(x)).count() as f64 / t.len() as f64;
        assert!((frac(&|x| x.start.velocity != [0.0; 3]) - 0.5).abs() < 0.05);
        assert!(t.iter().all(|x| x.start.velocity.iter().map(|v| v * v).sum::<f64>().sqrt() <= 3.0 + 1e-12));
        assert!(frac(&|x| x.goal.heading.abs() > 0.5 * pi) > 0.4 && frac(&|x| x.goal.heading.abs() < 0.5 * pi) > 0.4);
        assert!(frac(&|x| x.start.heading.abs() > 0.5 * pi) > 0.4);
        assert!(frac(&|x| x.goal.position[1] > 5.0) > 0.15 && t.iter().all(|x| x.goal.position[2].abs() <= 10.0));
        assert!(t.iter().all(|x| (0..3).all(|k| (x.start.position[k] - x.goal.position[k]).abs() <= 20.0 + 1e-9)));
        // Moving starts point every way: mean velocity near zero, vertical ones too.
        let vz: f64 = t.iter().map(|x| x.start.velocity[2]).sum::<f64>() / t.len() as f64;
        assert!(vz.abs() < 0.1 && frac(&|x| x.start.velocity[2] > 1.0) > 0.04);
        // Restricting a dimension keeps the others task by task.
        let fixed =
            RandomTaskConfig { goal_heading_rad: Some(0.0), speed_max_mps: 0.0, ..c.clone() }.draw(50, 3).unwrap();
        for (a, b) in t.iter().zip(&fixed) {
            assert_eq!(
                (a.start.position, a.start.heading, a.goal.position),
                (b.start.position, b.start.heading, b.goal.position)
            );
            assert_eq!((b.goal.heading, b.start.velocity), (0.0, [0.0; 3]));
        }
        for (bad, field) in [
            (RandomTaskConfig { goal_heading_rad: Some(f64::NAN), ..c.clone() }, "goal_heading_rad"),
            (RandomTaskConfig { speed_max_mps: f64::INFINITY, ..c.clone() }, "speed_max_mps"),
            (RandomTaskConfig { moving_share: 1.5, ..c.clone() }, "moving_share"),
        ] {
            let e = bad.draw(1, 0).unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
        }
    }

    #[test]
    fn a_start_too_fast_to_stop_in_bounds_is_refused() {
        let lim = pmm::Limits::default();
        assert!(check_stoppable("start.velocity", "a", 3.0, &lim, 10.0).is_ok());
        let e = check_stoppable("start.velocity", "a", 30.0, &lim, 10.0).unwrap_err().to_string();
        assert!(e.contains("start.velocity") && e.contains("bounds_margin_m"), "{e}");
    }

    #[test]
    fn random_tasks_are_reproducible_and_in_range() {
        let a = random_tasks(50, 20.0, 7);
        assert_eq!(a, random_tasks(50, 20.0, 7));
        assert_ne!(a, random_tasks(50, 20.0, 8));
        assert!(a.iter().all(|t| t.start.position.iter().all(|x| x.abs() <= 20.0)));
    }

    #[test]
    fn waypoint_sequences_have_two_to_k_points_in_their_box_and_keep_the_other_draws() {
        let single = RandomTaskConfig::default().draw(300, 5).unwrap();
        let cfg = RandomTaskConfig { waypoints_max: 5, ..Default::default() };
        let seq = cfg.draw(300, 5).unwrap();
        let mut counts = [0usize; 6];
        for (a, b) in single.iter().zip(&seq) {
            let n = b.waypoints.len() + 1;
            assert!((2..=5).contains(&n), "{n} waypoints");
            counts[n] += 1;
            for p in b.points() {
                assert!(p.iter().all(|x| x.abs() <= 20.0), "{p:?}");
            }
            // Headings and the start velocity are the single-goal task's.
            assert_eq!(
                (a.start.heading, a.start.velocity, a.goal.heading),
                (b.start.heading, b.start.velocity, b.goal.heading)
            );
        }
        assert!(counts[2..].iter().all(|&c| c > 40), "{counts:?}");
        assert!(single.iter().all(|t| t.waypoints.is_empty()));
        let e = RandomTaskConfig { waypoints_max: 1, ..Default::default() }.validate().unwrap_err().to_string();
        assert!(e.contains("--waypoints-max"), "{e}");
        let e = RandomTaskConfig { waypoint_box_half_extent_m: f64::NAN, ..cfg }.validate().unwrap_err().to_string();
        assert!(e.contains("--waypoint-box"), "{e}");
    }

    #[test]
    fn paper_shapes_parse() {
        let t = parse_scenarios(PAPER_SHAPES_JSON).unwrap();
        assert_eq!(t, paper_shapes());
        assert_eq!(t.iter().map(|t| t.id.as_str()).collect::<Vec<_>>(), ["line", "zigzag", "semicircle"]);
        assert_eq!(t[1].waypoints.len(), 3);
    }
}
