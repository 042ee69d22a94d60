//! `aerodash curve`: a run's learning curve, the deterministic policy of every snapshot flown on
//! one fixed set of random tasks (`setup::curve`), written to `RUN/learning_curve.csv` and drawn
//! in `RUN/learning_curve.png`. Snapshots already in the file are not flown again, so the command
//! can follow a run that is still training.

use crate::Global;
use anyhow::{bail, Context, Result};
use setup::curve::{self, CurvePoint, CURVE_FILE, CURVE_HEADER};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The figure's file name inside the run directory.
pub const CURVE_PLOT: &str = "learning_curve.png";

/// Arguments of `aerodash curve`.
#[derive(Debug, clap::Args)]
pub struct CurveArgs {
    /// Training run directory (its `snapshots/`, `metrics.csv` and `config.resolved.toml`).
    #[arg(long, value_name = "DIR")]
    pub run: PathBuf,
    /// Random tasks flown per snapshot, drawn from the run's `[eval.random]` (the full task by
    /// default) with randomised dynamics.
    #[arg(long, value_name = "N", default_value_t = 1000)]
    pub random: usize,
    /// Seed of the tasks and vehicles: the same set for every snapshot. The default, 3, keeps the
    /// seeds that shipped figures are quoted on (1 and 2) apart from the one snapshots are chosen on.
    #[arg(long, default_value_t = 3)]
    pub seed: u64,
    /// Fly only every k-th snapshot (and always the last).
    ///
    /// Rows already in the file are matched to a task set by `--random` and `--seed` alone: after
    /// changing the distribution with `--set eval.random.*`, use another seed or remove the file.
    #[arg(long, value_name = "K", default_value_t = 1)]
    pub every: usize,
}

pub fn run(args: CurveArgs, global: &Global) -> Result<()> {
    if args.random == 0 {
        bail!("--random needs at least one task");
    }
    if args.every == 0 {
        bail!("--every must be ≥ 1");
    }
    let run = &args.run;
    let cfg_file = run.join(setup::RESOLVED_FILE);
    if !cfg_file.is_file() {
        bail!("--run {}: no {} there (not a training run directory)", run.display(), setup::RESOLVED_FILE);
    }
    let cfg = setup::Config::load(Some(&cfg_file), &global.set)?;
    cfg.eval.random.validate()?;
    let tasks = cfg.eval.random.draw(args.random, args.seed)?;
    let snaps = curve::snapshots(run).with_context(|| format!("--run {}", run.display()))?;
    if snaps.is_empty() {
        bail!("--run {}: no snapshots (train with ppo.snapshot_every_iters > 0)", run.display());
    }
    let last = snaps.len() - 1;
    let wall = curve::wall_times(run);
    // Rows of other task sets stay in the file; this one's are drawn.
    let mut points = curve::read_curve(run);
    let ours = |p: &CurvePoint| p.tasks == args.random && p.seed == args.seed;
    for (i, (steps, path)) in snaps.iter().enumerate() {
        if (i % args.every != 0 && i != last) || points.iter().any(|p| ours(p) && p.env_steps == *steps) {
            continue;
        }
        let summary = curve::evaluate_policy_file(&cfg, path, &tasks, args.seed)
            .with_context(|| format!("snapshot {}", path.display()))?;
        let p = curve::curve_point(*steps, wall.get(steps).copied().unwrap_or(f64::NAN), args.seed, &summary);
        println!(
            "{:>7.1} M steps: success {:.1} %, arrived {:.1} %, time ratio median {:.3}, final error median {:.3} m",
            *steps as f64 / 1e6,
            100.0 * p.success_rate,
            100.0 * p.arrived_rate,
            p.time_ratio_median,
            p.final_error_median_m
        );
        points.push(p);
        points.sort_by_key(|p| (p.seed, p.tasks, p.env_steps));
        write_curve(run, &points)?;
    }
    write_curve(run, &points)?;
    let drawn: Vec<CurvePoint> = points.into_iter().filter(|p| ours(p)).collect();
    draw(run, &drawn)?;
    println!("{} and {} in {}", CURVE_FILE, CURVE_PLOT, run.display());
    Ok(())
}

fn write_curve(run: &Path, points: &[CurvePoint]) -> Result<()> {
    let path = run.join(CURVE_FILE);
    let mut f = std::fs::File::create(&path).with_context(|| format!("cannot write {}", path.display()))?;
    writeln!(f, "{CURVE_HEADER}")?;
    for p in points {
        writeln!(f, "{}", p.csv_row())?;
    }
    Ok(())
}

fn draw(run: &Path, points: &[CurvePoint]) -> Result<()> {
    let by = |x: &dyn Fn(&CurvePoint) -> f64, y: &dyn Fn(&CurvePoint) -> f64, name: &str| {
        plot::Series::new(name, points.iter().map(|p| (x(p), y(p))).collect())
    };
    let steps = |p: &CurvePoint| p.env_steps as f64 / 1e6;
    let hours = |p: &CurvePoint| p.wall_time_s / 3600.0;
    let chart = |x: &dyn Fn(&CurvePoint) -> f64, x_label: &str, rates: bool| {
        let series = if rates {
            vec![by(x, &|p| 100.0 * p.success_rate, "success"), by(x, &|p| 100.0 * p.arrived_rate, "arrived (0.5 m)")]
        } else {
            vec![by(x, &|p| p.time_ratio_median, "median"), by(x, &|p| p.time_ratio_p90, "p90")]
        };
        plot::LineChart {
            title: if rates { "success [%]" } else { "time ratio (arrival / PMM time)" }.into(),
            x_label: x_label.into(),
            y_label: if rates { "%" } else { "ratio" }.into(),
            series,
        }
    };
    let charts = [
        chart(&steps, "environment steps [M]", true),
        chart(&steps, "environment steps [M]", false),
        chart(&hours, "training wall time [h]", true),
        chart(&hours, "training wall time [h]", false),
    ];
    let path = run.join(CURVE_PLOT);
    plot::line_chart_grid(&path, &charts, 2).with_context(|| format!("cannot draw {}", path.display()))
}
