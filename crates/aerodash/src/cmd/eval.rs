//! `aerodash eval`: many tasks flown in parallel by one controller, judged the same way for all.

use super::common::{factory, resolve_config, ControllerArgs};
use crate::Global;
use anyhow::{bail, Context, Result};
use std::path::PathBuf;

/// Arguments of `aerodash eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    #[command(flatten)]
    pub ctl: ControllerArgs,
    /// Tasks file ({"tasks": [{"id", "start": {"position", "velocity"?, "heading"?}, "waypoints"?, "goal": {"position", "heading"?}}]}).
    #[arg(long, value_name = "FILE", conflicts_with = "random")]
    pub tasks: Option<PathBuf>,
    /// Generate N random state-to-state tasks instead, from `[eval.random]`: by default the full
    /// task (goal anywhere in ±10 m, start within ±20 m of it per axis, start and goal heading
    /// uniform in ±π, half the starts moving at up to 3 m/s). `--goal-heading 0 --start-speed 0
    /// --goal-box 0` gives the paper's distribution.
    #[arg(long, value_name = "N")]
    pub random: Option<usize>,
    /// Start offset from the goal, per axis, uniform in ±this [m] (eval.random.start_range_m).
    #[arg(long, value_name = "M")]
    pub range: Option<f64>,
    /// Goal position per axis uniform in ±this [m] (eval.random.goal_box_half_extent_m).
    #[arg(long, value_name = "M")]
    pub goal_box: Option<f64>,
    /// Every goal at this heading [rad] (eval.random.goal_heading_rad; default uniform in ±π).
    #[arg(long, value_name = "RAD", allow_hyphen_values = true)]
    pub goal_heading: Option<f64>,
    /// Every start at this heading [rad] (eval.random.start_heading_rad; default uniform in ±π).
    #[arg(long, value_name = "RAD", allow_hyphen_values = true)]
    pub start_heading: Option<f64>,
    /// Moving starts up to this speed [m/s] (eval.random.speed_max_mps; 0: every start at rest).
    #[arg(long, value_name = "MPS")]
    pub start_speed: Option<f64>,
    /// Share of moving starts [0, 1] (eval.random.moving_share).
    #[arg(long, value_name = "SHARE")]
    pub moving_share: Option<f64>,
    /// Waypoint sequences: every task flies through 2 to K waypoints, the last being the goal, with
    /// the start and the waypoints uniform in the `--waypoint-box` (eval.random.waypoints_max; 0:
    /// single goals).
    #[arg(long, value_name = "K")]
    pub waypoints_max: Option<u32>,
    /// Per-axis half extent of the waypoint sequences' box [m] (eval.random.waypoint_box_half_extent_m).
    #[arg(long, value_name = "M")]
    pub waypoint_box: Option<f64>,
    /// Sample each task's vehicle from sim.randomization.
    #[arg(long)]
    pub randomize_dynamics: bool,
    /// Seed of the random tasks and vehicles.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Results JSON; the resolved config goes beside it as `STEM.config.resolved.toml`.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Also draw the flown paths of the first `--plot-n` tasks (top, side and 3-D views; PNG or SVG by
    /// the extension), with the goal marked: the paper's Fig. 3 for `--random 100 --range 20`.
    #[arg(long, value_name = "FILE")]
    pub plot_paths: Option<PathBuf>,
    /// How many tasks `--plot-paths` draws.
    #[arg(long, default_value_t = 100)]
    pub plot_n: usize,
}

pub fn run(args: EvalArgs, global: &Global) -> Result<()> {
    let mut cfg = resolve_config(global, &args.ctl)?;
    let r = &mut cfg.eval.random;
    if let Some(v) = args.range {
        r.start_range_m = v;
    }
    if let Some(v) = args.goal_box {
        r.goal_box_half_extent_m = v;
    }
    if let Some(v) = args.goal_heading {
        r.goal_heading_rad = Some(v);
    }
    if let Some(v) = args.start_heading {
        r.start_heading_rad = Some(v);
    }
    if let Some(v) = args.start_speed {
        r.speed_max_mps = v;
    }
    if let Some(v) = args.moving_share {
        r.moving_share = v;
    }
    if let Some(v) = args.waypoints_max {
        r.waypoints_max = v;
    }
    if let Some(v) = args.waypoint_box {
        r.waypoint_box_half_extent_m = v;
    }
    cfg.eval.random.validate()?;
    let limits = pmm::Limits::from_config(&cfg.pmm);
    eval::check_stoppable(
        "eval.random.speed_max_mps (--start-speed)",
        "random",
        cfg.eval.random.speed_max_mps,
        &limits,
        cfg.eval.bounds_margin_m,
    )?;
    let tasks = match (&args.tasks, args.random) {
        (Some(path), _) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read the tasks file {}", path.display()))?;
            eval::parse_tasks(&text).with_context(|| format!("{}", path.display()))?
        }
        (None, Some(n)) => {
            if n == 0 {
                bail!("--random needs at least one task");
            }
            cfg.eval.random.draw(n, args.seed)?
        }
        (None, None) => bail!("give --tasks FILE or --random N"),
    };
    let (substeps, make) = factory(&cfg, &args.ctl)?;
    let setup = eval::EvalSetup {
        sim_cfg: &cfg.sim,
        eval_cfg: &cfg.eval,
        limits,
        pmm_cfg: &cfg.pmm,
        substeps,
        randomize_dynamics: args.randomize_dynamics,
        seed: args.seed,
    };
    let t0 = std::time::Instant::now();
    let record = if args.plot_paths.is_some() { args.plot_n } else { 0 };
    let (results, paths) = eval::evaluate_recorded(&tasks, make.as_ref(), &setup, record)?;
    let summary = eval::summarize(&results);
    let name = args.ctl.kind().name();
    let doc = serde_json::json!({"controller": name, "tasks": tasks, "results": results, "summary": summary});
    if let Some(dir) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    std::fs::write(&args.out, serde_json::to_string_pretty(&doc)?)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    cfg.write_resolved_beside(&args.out)?;
    if let Some(plot_path) = &args.plot_paths {
        let n_ok = results.iter().take(record).filter(|r| r.success).count();
        let plot = plot::PathPlot {
            title: format!(
                "{name}: {} flights from random starts in ±{} m (success {n_ok}/{}), seed {}",
                paths.len(),
                cfg.eval.random.start_range_m,
                paths.len(),
                args.seed
            ),
            paths: paths.into_iter().map(|points| plot::Path3 { name: String::new(), points }).collect(),
            markers: tasks.iter().take(record).map(|t| t.goal.position).collect::<Vec<_>>(),
        };
        plot::path_views(plot_path, &plot).with_context(|| format!("cannot draw {}", plot_path.display()))?;
    }
    let f = |x: Option<f64>| x.map(|v| format!("{v:.3}")).unwrap_or_else(|| "—".into());
    println!(
        "{name}: {} tasks, success {:.1} %, arrived {:.1} %, out of bounds {:.1} %, time ratio median {} p90 {} ({:.1} s)",
        summary.n,
        100.0 * summary.success_rate,
        100.0 * summary.arrived_rate,
        100.0 * summary.out_of_bounds_rate,
        f(summary.median_time_ratio),
        f(summary.p90_time_ratio),
        t0.elapsed().as_secs_f64()
    );
    let p = |q: &eval::Percentiles, unit: &str| format!("{} / {} / {} {unit}", f(q.p50), f(q.p90), f(q.p99));
    println!(
        "{name}: final error median / p90 / p99: position {}, heading {}",
        p(&summary.final_position_error_m, "m"),
        p(&summary.final_heading_error_rad, "rad")
    );
    if !summary.approach.is_empty() {
        let parts: Vec<String> = summary
            .approach
            .iter()
            .map(|a| format!("{} m: {} ({:.1} % reached)", a.radius_m, f(a.median_time_ratio), 100.0 * a.reached_rate))
            .collect();
        println!("{name}: time to within r of the goal over the PMM time, median: {}", parts.join(", "));
    }
    if summary.waypoint_closest_m.p50.is_some() {
        println!(
            "{name}: closest approach to the waypoints before the goal, median / p90 / p99: {}",
            p(&summary.waypoint_closest_m, "m")
        );
    }
    Ok(())
}
