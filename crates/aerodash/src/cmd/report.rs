//! `aerodash report`: the paper's experiments, reproduced side by side from our own runs, as one
//! Markdown report with figures (`DIR/README.md`, PNG, optionally SVG).
//!
//! Sections (definitions of arrival, success, time ratio: docs/EVALUATION.md):
//! - Table 2: the paper shapes flown by the policy, by PMM+NMPC, and by PMM+NMPC with the PMM
//!   velocity limit lowered to the policy's top speed on that shape; the PMM time and the
//!   policy/PMM time ratio; the paper's own numbers beside ours, marked as theirs.
//! - Fig. 4: speed over time per shape; Fig. 5–6: the paths (top, side and 3-D views).
//! - Fig. 2–3: the curriculum ablation from two training runs' `metrics.csv`.
//! - Generalisation: random tasks, nominal and randomised dynamics, policy and NMPC.
//! - Robustness: the vehicle differs from the nominal one ([`eval::Perturbation`]).
//!
//! Every flight is flown by the library code `aerodash fly` and `aerodash eval` use
//! ([`eval::fly`], [`eval::evaluate`], [`eval::evaluate_perturbed`]) with the controllers built by
//! [`super::common::factory`], all from one resolved config (the policy's training config unless
//! `--config`, with `--set` on top), written beside the report. Every number is simulated, so the
//! report (README.md, report.json) is the same for the same seed whatever `--threads` — except the
//! command line it quotes.

use super::common::{factory, resolve_config, ControllerArgs, ControllerFlag};
use crate::Global;
use anyhow::{bail, Context, Result};
use eval::{FlightResult, FlightTask, LogRow, Perturbation, Summary, TrainingMetrics};
use rayon::prelude::*;
use serde::Serialize;
use setup::Config;
use setup::Factory;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Arguments of `aerodash report`.
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// Policy directory (policy.safetensors + config.resolved.toml) or a policy.safetensors file.
    #[arg(long, value_name = "DIR")]
    pub policy: PathBuf,
    /// Training run directory trained without the curriculum (its metrics.csv) for Fig. 2–3.
    #[arg(long, value_name = "DIR_NOCURR")]
    pub ablation: Option<PathBuf>,
    /// Training run directory with the curriculum (its metrics.csv); default: the policy directory.
    #[arg(long, value_name = "DIR")]
    pub main_run: Option<PathBuf>,
    /// Output directory (README.md, figures, report.json, config.resolved.toml).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Tiny run for smoke tests (2 random tasks, 1 per robustness case, ±3 m).
    #[arg(long)]
    pub quick: bool,
    /// Random tasks of the generalisation section [default: 40; 2 with --quick].
    #[arg(long, value_name = "N")]
    pub tasks: Option<usize>,
    /// Random tasks per robustness case (the first N of the generalisation tasks) [default: 12;
    /// 1 with --quick].
    #[arg(long, value_name = "N")]
    pub robust_tasks: Option<usize>,
    /// Rollouts per policy in Fig. 3 (random starts to a hover at the origin) [default: 100; 3 with
    /// --quick].
    #[arg(long, value_name = "N")]
    pub rollouts: Option<usize>,
    /// Half-range per axis of the random starts [m] [default: 20; 3 with --quick].
    #[arg(long, value_name = "M")]
    pub range: Option<f64>,
    /// Seed of the random tasks and randomised vehicles.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Scenario file ({"scenarios": [{"id", "waypoints"}]}); default: the paper's shapes
    /// (data/scenarios/paper_shapes.json, built in).
    #[arg(long, value_name = "FILE")]
    pub scenarios: Option<PathBuf>,
    /// Also write every figure as SVG.
    #[arg(long)]
    pub svg: bool,
}

/// The paper's Table 2 (Dantu et al. 2025, "Comparison of flight times and maximum velocity"),
/// flown on its own shapes (coordinates unpublished): flight time [s] RL / PMM+NMPC / PMM+NMPC
/// reduced velocity, then top speed [m/s] in the same order.
const PAPER_TABLE2: [(&str, [f64; 3], [f64; 3]); 3] = [
    ("line", [4.239, 3.119, 4.127], [17.20, 28.8, 20.1]),
    ("zigzag", [7.924, 5.092, 7.503], [14.5, 22.6, 15.9]),
    ("3-D semicircle", [8.169, 5.614, 8.202], [12.8, 19.0, 12.5]),
];

/// Lowest per-axis PMM velocity limit of the reduced-velocity NMPC [m/s]: a policy that barely
/// moves (an untrained one) would otherwise ask for a plan of minutes.
const MIN_REDUCED_VEL_MPS: f64 = 1.0;

/// Bins of the time-ratio histograms.
const HIST_BINS: usize = 20;

/// One recorded flight.
struct Flown {
    result: FlightResult,
    log: Vec<LogRow>,
    failed_solves: Option<usize>,
}

/// A paper shape flown three ways.
#[derive(Serialize)]
struct ShapeRow {
    id: String,
    /// PMM minimum time with the default limits [s].
    pmm_time_s: f64,
    /// The reduced per-axis PMM velocity limit (the policy's top speed, clamped) [m/s].
    reduced_vel_limit_mps: f64,
    /// PMM minimum time with the reduced limit [s].
    reduced_pmm_time_s: f64,
    policy: FlightResult,
    nmpc: FlightResult,
    nmpc_reduced: FlightResult,
    nmpc_failed_solves: Option<usize>,
    nmpc_reduced_failed_solves: Option<usize>,
}

#[derive(Serialize)]
struct GenRow {
    controller: &'static str,
    randomized_dynamics: bool,
    summary: Summary,
    results: Vec<FlightResult>,
}

#[derive(Serialize)]
struct RobustRow {
    perturbation: Perturbation,
    label: String,
    policy: Result<Summary, String>,
    nmpc: Result<Summary, String>,
}

/// Sizes of the random-task sections.
struct Sizes {
    gen_tasks: usize,
    robust_tasks: usize,
    rollouts: usize,
    range_m: f64,
}

impl Sizes {
    fn from_args(a: &ReportArgs) -> Result<Self> {
        let s = Sizes {
            gen_tasks: a.tasks.unwrap_or(if a.quick { 2 } else { 40 }),
            robust_tasks: a.robust_tasks.unwrap_or(if a.quick { 1 } else { 12 }),
            rollouts: a.rollouts.unwrap_or(if a.quick { 3 } else { 100 }),
            range_m: a.range.unwrap_or(if a.quick { 3.0 } else { 20.0 }),
        };
        if s.gen_tasks == 0 {
            bail!("--tasks needs at least one task");
        }
        if s.robust_tasks == 0 {
            bail!("--robust-tasks needs at least one task");
        }
        if s.rollouts == 0 {
            bail!("--rollouts needs at least one rollout");
        }
        if !(s.range_m.is_finite() && s.range_m >= 0.0) {
            bail!("--range must be a finite distance ≥ 0 in metres, got {}", s.range_m);
        }
        Ok(s)
    }
}

/// A training run's curves and whether its config had the curriculum on.
struct Run {
    dir: PathBuf,
    metrics: TrainingMetrics,
    curriculum: Option<bool>,
    /// The run's resolved config as a TOML table, when readable (for the list of differences).
    config: Option<toml::Table>,
}

/// Fig. 3: one policy's rollouts from random starts to a hover at the origin.
struct Rollouts {
    policy: PathBuf,
    paths: Vec<Vec<[f64; 3]>>,
    successes: usize,
}

/// Flies `n` random tasks (±`range_m`, seed) with the policy in `dir` (its own config unless
/// `--config`), recording every path.
fn rollouts(global: &Global, dir: &Path, n: usize, range_m: f64, seed: u64) -> Result<Rollouts> {
    let args =
        ControllerArgs { controller: ControllerFlag::Policy, policy: Some(dir.to_path_buf()), pmm_max_vel: None };
    let cfg = resolve_config(global, &args)?;
    let (substeps, make) = factory(&cfg, &args)?;
    let tasks = eval::random_tasks(n, range_m, seed);
    let setup = eval::EvalSetup {
        sim_cfg: &cfg.sim,
        eval_cfg: &cfg.eval,
        limits: pmm::Limits::from_config(&cfg.pmm),
        pmm_cfg: &cfg.pmm,
        substeps,
        randomize_dynamics: false,
        seed,
    };
    let (results, paths) = eval::evaluate_recorded(&tasks, make.as_ref(), &setup, n)?;
    Ok(Rollouts { policy: dir.to_path_buf(), paths, successes: results.iter().filter(|r| r.success).count() })
}

fn read_run(dir: &Path, flag: &str) -> Result<Run> {
    let path = dir.join("metrics.csv");
    let metrics = TrainingMetrics::read(&path).with_context(|| format!("{flag} {}", dir.display()))?;
    let cfg_path = dir.join("config.resolved.toml");
    let loaded = cfg_path.is_file().then(|| Config::load(Some(&cfg_path), &[]).ok()).flatten();
    let curriculum = loaded.as_ref().map(|c| c.task.curriculum.enabled);
    let config = loaded.and_then(|c| c.to_toml().ok()).and_then(|t| t.parse::<toml::Table>().ok());
    Ok(Run { dir: dir.to_path_buf(), metrics, curriculum, config })
}

pub fn run(args: ReportArgs, global: &Global) -> Result<()> {
    let t0 = Instant::now();
    let command = command_line();
    if !args.policy.exists() {
        bail!("--policy {}: no such file or directory", args.policy.display());
    }
    let sizes = Sizes::from_args(&args)?;
    let pol_args =
        ControllerArgs { controller: ControllerFlag::Policy, policy: Some(args.policy.clone()), pmm_max_vel: None };
    let nmpc_args = ControllerArgs { controller: ControllerFlag::Nmpc, policy: None, pmm_max_vel: None };
    let cfg = resolve_config(global, &pol_args)?;

    // Training runs: an explicit --main-run or --ablation must be readable; the default main run
    // (the policy directory) may lack metrics.csv.
    let policy_dir = if args.policy.is_dir() {
        args.policy.clone()
    } else {
        args.policy.parent().map(Path::to_path_buf).unwrap_or_default()
    };
    let main_run = match &args.main_run {
        Some(d) => Some(read_run(d, "--main-run")?),
        None => read_run(&policy_dir, "--policy").ok(),
    };
    let ablation = args.ablation.as_deref().map(|d| read_run(d, "--ablation")).transpose()?;

    let (shapes, shapes_source) = super::common::scenarios(args.scenarios.as_deref())?;
    if shapes.is_empty() {
        bail!("--scenarios {shapes_source}: no scenarios");
    }

    let (pol_sub, pol_make) = factory(&cfg, &pol_args)?;
    let (nmpc_sub, nmpc_make) = factory(&cfg, &nmpc_args)?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("--out: cannot create {}", args.out.display()))?;
    cfg.write_resolved(&args.out)?;
    let figs = Figures { dir: args.out.clone(), svg: args.svg };

    // --- Fig. 3 first (policy flights are cheap, and a broken ablation policy fails early):
    // rollouts of the policy and, if the ablation run has one, of its policy.
    let main_rollouts = rollouts(global, &args.policy, sizes.rollouts, sizes.range_m, args.seed)?;
    let abl_rollouts = match &ablation {
        Some(a) if a.dir.join("policy.safetensors").is_file() => {
            Some(rollouts(global, &a.dir, sizes.rollouts, sizes.range_m, args.seed).context("--ablation: its policy")?)
        }
        _ => None,
    };
    eprintln!("report: rollouts done ({:.1} s)", t0.elapsed().as_secs_f64());

    // --- Table 2, Fig. 4–6: the paper shapes.
    let (rows, logs) = fly_shapes(&shapes, &cfg, (pol_sub, &pol_make), (nmpc_sub, &nmpc_make))?;
    eprintln!("report: paper shapes flown ({:.1} s)", t0.elapsed().as_secs_f64());

    // --- Generalisation and robustness: random tasks.
    let all_tasks = eval::random_tasks(sizes.gen_tasks.max(sizes.robust_tasks), sizes.range_m, args.seed);
    let gen_tasks = &all_tasks[..sizes.gen_tasks];
    let limits = pmm::Limits::from_config(&cfg.pmm);
    let setup = |substeps: usize, randomize: bool| eval::EvalSetup {
        sim_cfg: &cfg.sim,
        eval_cfg: &cfg.eval,
        limits,
        pmm_cfg: &cfg.pmm,
        substeps,
        randomize_dynamics: randomize,
        seed: args.seed,
    };
    let mut gen = Vec::new();
    for (name, sub, make) in [("policy", pol_sub, &pol_make), ("nmpc", nmpc_sub, &nmpc_make)] {
        for randomized in [false, true] {
            let results = eval::evaluate(gen_tasks, make.as_ref(), &setup(sub, randomized))?;
            gen.push(GenRow {
                controller: name,
                randomized_dynamics: randomized,
                summary: eval::summarize(&results),
                results,
            });
        }
    }
    eprintln!("report: generalisation done ({:.1} s)", t0.elapsed().as_secs_f64());

    let rob_tasks = &all_tasks[..sizes.robust_tasks];
    let hold = sim::Ctbr::hover(&cfg.sim.resolve_vehicle()?);
    let nominal_of = |name: &str| -> Result<Summary, String> {
        let g = gen.iter().find(|g| g.controller == name && !g.randomized_dynamics).expect("flown above");
        if rob_tasks.len() <= g.results.len() {
            Ok(eval::summarize(&g.results[..rob_tasks.len()]))
        } else {
            Err("not flown".into())
        }
    };
    let mut robust = vec![RobustRow {
        perturbation: Perturbation::Nominal,
        label: Perturbation::Nominal.label(),
        policy: nominal_of("policy"),
        nmpc: nominal_of("nmpc"),
    }];
    let perturbed: Vec<RobustRow> = Perturbation::standard_set()
        .par_iter()
        .map(|p| {
            let go = |sub: usize, make: &Factory| {
                eval::evaluate_perturbed(rob_tasks, make.as_ref(), &setup(sub, false), p, hold)
                    .map(|r| eval::summarize(&r))
                    .map_err(|e| e.to_string())
            };
            RobustRow {
                perturbation: *p,
                label: p.label(),
                policy: go(pol_sub, &pol_make),
                nmpc: go(nmpc_sub, &nmpc_make),
            }
        })
        .collect();
    robust.extend(perturbed);
    eprintln!("report: robustness done ({:.1} s)", t0.elapsed().as_secs_f64());

    // --- Figures and the report.
    let mut md = String::new();
    write_header(&mut md, &command, &args, &cfg, &sizes);
    write_table2(&mut md, &rows, &command);
    write_speed_and_paths(&mut md, &figs, &rows, &logs, &shapes, &command)?;
    write_ablation(&mut md, &figs, main_run.as_ref(), ablation.as_ref(), &command)?;
    write_rollouts(&mut md, &figs, &main_rollouts, abl_rollouts.as_ref(), ablation.is_some(), &sizes, &command)?;
    write_generalisation(&mut md, &figs, &gen, &sizes, args.seed, &command)?;
    write_robustness(&mut md, &robust, &sizes, &command);
    std::fs::write(args.out.join("README.md"), md)
        .with_context(|| format!("cannot write {}", args.out.join("README.md").display()))?;
    let doc = serde_json::json!({
        "seed": args.seed,
        "random_tasks": sizes.gen_tasks,
        "robust_tasks": sizes.robust_tasks,
        "range_m": sizes.range_m,
        "shapes": rows,
        "generalisation": gen,
        "robustness": robust,
    });
    let json_path = args.out.join("report.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&doc)?)
        .with_context(|| format!("cannot write {}", json_path.display()))?;

    for r in &rows {
        println!(
            "{:<12} pmm {:.3} s | policy {} s, top {:.1} m/s | nmpc {} s, top {:.1} m/s | nmpc reduced ({:.1} m/s) {} s",
            r.id,
            r.pmm_time_s,
            f3(r.policy.arrival_time_s),
            r.policy.max_speed_mps,
            f3(r.nmpc.arrival_time_s),
            r.nmpc.max_speed_mps,
            r.reduced_vel_limit_mps,
            f3(r.nmpc_reduced.arrival_time_s)
        );
    }
    for g in &gen {
        println!(
            "{:<6} {:<10} success {:.1} %, time ratio median {}",
            g.controller,
            if g.randomized_dynamics { "randomised" } else { "nominal" },
            100.0 * g.summary.success_rate,
            f3(g.summary.median_time_ratio)
        );
    }
    println!("wrote {} ({:.1} s)", args.out.join("README.md").display(), t0.elapsed().as_secs_f64());
    Ok(())
}

/// Flies every shape with the policy and the NMPC (in parallel), then the NMPC with the PMM
/// velocity limit lowered to the policy's top speed on that shape. The reduced flight lasts as long
/// as the others (`2 × pmm_time + 3 s` with the unreduced PMM time, as `aerodash fly
/// --pmm-max-vel`), and its time ratio is against the unreduced PMM time.
fn fly_shapes(
    shapes: &[FlightTask],
    cfg: &Config,
    policy: (usize, &Factory),
    nmpc: (usize, &Factory),
) -> Result<(Vec<ShapeRow>, Vec<ShapeLogs>)> {
    let limits = pmm::Limits::from_config(&cfg.pmm);
    let pmm_times: Vec<f64> = shapes.iter().map(|t| eval::pmm_time(t, &limits, &cfg.pmm)).collect::<Result<_, _>>()?;
    let vehicle = cfg.sim.resolve_vehicle()?;
    let fly_one = |task: &FlightTask, (substeps, make): (usize, &Factory), pmm_time_s: f64| -> Result<Flown> {
        let mut c = make()?;
        let setup = eval::FlightSetup { vehicle, sim_cfg: &cfg.sim, eval_cfg: &cfg.eval, substeps, pmm_time_s };
        let (result, log) = eval::fly(task, c.as_mut(), &setup, true);
        Ok(Flown { result, log, failed_solves: c.solve_stats().map(|s| s.failures) })
    };
    let jobs: Vec<(usize, bool)> = (0..shapes.len()).flat_map(|i| [(i, true), (i, false)]).collect();
    let mut flown: Vec<Option<Flown>> = jobs
        .par_iter()
        .map(|&(i, is_policy)| fly_one(&shapes[i], if is_policy { policy } else { nmpc }, pmm_times[i]).map(Some))
        .collect::<Result<_>>()?;
    // The reduced limits, from the policy's top speeds.
    let reduced: Vec<(f64, f64)> = (0..shapes.len())
        .map(|i| {
            let top = flown[2 * i].as_ref().map(|f| f.result.max_speed_mps).unwrap_or(0.0);
            let v =
                if top.is_finite() { top.clamp(MIN_REDUCED_VEL_MPS, cfg.pmm.max_vel_mps) } else { cfg.pmm.max_vel_mps };
            let lim = pmm::Limits { max_vel_mps: v, ..limits };
            Ok((v, eval::pmm_time(&shapes[i], &lim, &cfg.pmm)?))
        })
        .collect::<Result<_>>()?;
    let reduced_flown: Vec<Flown> = (0..shapes.len())
        .into_par_iter()
        .map(|i| {
            let args =
                ControllerArgs { controller: ControllerFlag::Nmpc, policy: None, pmm_max_vel: Some(reduced[i].0) };
            let (sub, make) = factory(cfg, &args)?;
            fly_one(&shapes[i], (sub, &make), pmm_times[i])
        })
        .collect::<Result<_>>()?;
    let mut rows = Vec::new();
    for (i, red) in reduced_flown.into_iter().enumerate() {
        let (p, n) = (flown[2 * i].take().expect("flown"), flown[2 * i + 1].take().expect("flown"));
        rows.push((
            ShapeRow {
                id: shapes[i].id.clone(),
                pmm_time_s: pmm_times[i],
                reduced_vel_limit_mps: reduced[i].0,
                reduced_pmm_time_s: reduced[i].1,
                policy: p.result,
                nmpc: n.result,
                nmpc_reduced: red.result,
                nmpc_failed_solves: n.failed_solves,
                nmpc_reduced_failed_solves: red.failed_solves,
            },
            [p.log, n.log, red.log],
        ));
    }
    Ok(rows.into_iter().unzip())
}

/// The logs of one shape's flights: policy, NMPC, reduced NMPC.
type ShapeLogs = [Vec<LogRow>; 3];

/// Where figures go; PNG always, SVG too with `--svg`.
struct Figures {
    dir: PathBuf,
    svg: bool,
}

impl Figures {
    /// Draws `stem`.png (and .svg) with `draw`; returns the PNG's file name.
    fn draw(&self, stem: &str, draw: impl Fn(&Path) -> Result<(), plot::PlotError>) -> Result<String> {
        let png = format!("{stem}.png");
        draw(&self.dir.join(&png)).with_context(|| format!("figure {png}"))?;
        if self.svg {
            draw(&self.dir.join(format!("{stem}.svg"))).with_context(|| format!("figure {stem}.svg"))?;
        }
        Ok(png)
    }
}

fn command_line() -> String {
    let quote = |a: &str| {
        if !a.is_empty() && a.chars().all(|c| c.is_ascii_alphanumeric() || "-_./=,:+@".contains(c)) {
            a.to_string()
        } else {
            format!("'{}'", a.replace('\'', "'\\''"))
        }
    };
    std::iter::once("aerodash".to_string())
        .chain(std::env::args().skip(1).map(|a| quote(&a)))
        .collect::<Vec<_>>()
        .join(" ")
}

fn f3(x: Option<f64>) -> String {
    x.filter(|v| v.is_finite()).map(|v| format!("{v:.3}")).unwrap_or_else(|| "—".into())
}

fn f2(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.2}")
    } else {
        "—".into()
    }
}

fn pct(x: f64) -> String {
    if x.is_finite() {
        format!("{:.1} %", 100.0 * x)
    } else {
        "—".into()
    }
}

/// A flight time with its outcome: `2.040` (settled), `2.040 (not settled)`, `—` (never arrived).
fn time_cell(r: &FlightResult) -> String {
    match r.arrival_time_s {
        Some(t) if r.success => format!("{t:.3}"),
        Some(t) => format!("{t:.3} (not settled)"),
        None => "— (no arrival)".into(),
    }
}

fn source(md: &mut String, command: &str, what: &str) {
    let _ = writeln!(
        md,
        "\n<sub>{what}: produced by `{command}` with [`config.resolved.toml`](config.resolved.toml).</sub>\n"
    );
}

fn write_header(md: &mut String, command: &str, args: &ReportArgs, cfg: &Config, s: &Sizes) {
    let _ = writeln!(md, "# The paper's experiments, reproduced side by side\n");
    let _ = writeln!(
        md,
        "Dantu et al. 2025 (\"learning minimum-time state-to-state flight\"), its Table 2 and Figs. 2–6, \
         redone with Aerodash's own policy, simulator and PMM+NMPC baseline, plus our own generalisation \
         and robustness tests. Generated by `aerodash report`; regenerate it with exactly:\n"
    );
    let _ = writeln!(md, "```sh\n{command}\n```\n");
    let _ = writeln!(
        md,
        "- Policy: `{}`. Shapes: `{}`. Seed {}; random tasks: {} (robustness: the first {} of them), \
         starts uniform in ±{} m per axis, heading in ±π, goal hover at the origin.",
        args.policy.display(),
        args.scenarios.as_deref().map_or("data/scenarios/paper_shapes.json".to_string(), |p| p.display().to_string()),
        args.seed,
        s.gen_tasks,
        s.robust_tasks,
        s.range_m
    );
    let _ = writeln!(
        md,
        "- Config: [`config.resolved.toml`](config.resolved.toml), the resolved configuration every flight \
         below used (the policy's training config unless `--config`, with `--set` overrides). Vehicle `{}`; \
         simulator step {} s; policy control period {} s; NMPC control period {} s.",
        cfg.sim.vehicle,
        cfg.sim.dt_s,
        cfg.sim.dt_s * cfg.task.substeps as f64,
        cfg.eval.control_period_s
    );
    let _ = writeln!(
        md,
        "- All numbers are simulated (full simulator: 1 ms RK4, motor lag, body-rate controller), so the \
         report is the same for the same seed whatever `--threads`. Every number is also in \
         [`report.json`](report.json)."
    );
    let _ = writeln!(
        md,
        "- Definitions (docs/EVALUATION.md): flight time = arrival = first time within {} m of the final goal; \
         success = arrived, never out of bounds, and the whole last {} s within {} m of the goal under {} m/s; \
         each flight lasts {} × PMM time + {} s; time ratio = arrival / PMM time (default PMM limits: \
         thrust {} m/s², per-axis speed {} m/s).\n",
        cfg.eval.arrival_radius_m,
        cfg.eval.settle_window_s,
        cfg.eval.settle_radius_m,
        cfg.eval.settle_speed_mps,
        cfg.eval.time_factor,
        cfg.eval.time_margin_s,
        cfg.pmm.max_acc_norm_mps2,
        cfg.pmm.max_vel_mps
    );
}

fn write_table2(md: &mut String, rows: &[ShapeRow], command: &str) {
    let _ = writeln!(md, "## Table 2: flight time and top speed on the paper's shapes\n");
    let _ = writeln!(md, "**Ours** (flight time in s; top speed in m/s; nominal vehicle):\n");
    let _ = writeln!(
        md,
        "| shape | PMM time | policy | PMM+NMPC | PMM+NMPC reduced vel. | policy top speed | PMM+NMPC top speed | reduced top speed | reduced PMM limit | policy / PMM time |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        let _ = writeln!(
            md,
            "| {} | {:.3} | {} | {} | {} | {} | {} | {} | {:.2} | {} |",
            r.id,
            r.pmm_time_s,
            time_cell(&r.policy),
            time_cell(&r.nmpc),
            time_cell(&r.nmpc_reduced),
            f2(r.policy.max_speed_mps),
            f2(r.nmpc.max_speed_mps),
            f2(r.nmpc_reduced.max_speed_mps),
            r.reduced_vel_limit_mps,
            f3(r.policy.time_ratio)
        );
    }
    let _ = writeln!(
        md,
        "\n\"PMM+NMPC reduced vel.\": the NMPC tracks a PMM plan whose per-axis speed limit is the policy's top \
         speed on that shape (clamped to [{MIN_REDUCED_VEL_MPS}, `pmm.max_vel_mps`] m/s; column \"reduced PMM limit\"), \
         as in the paper. \"(not settled)\": arrived but not a success (did not settle, or left the bounds); \
         \"no arrival\": never within the arrival radius. The last column is our addition.\n"
    );
    let _ = writeln!(md, "Per flight:\n");
    let _ = writeln!(md, "| shape | controller | success | arrival (s) | top speed (m/s) | RMSE to PMM reference (m) | final error (m) | out of bounds | failed NMPC solves |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        for (name, f, fails) in [
            ("policy", &r.policy, None),
            ("PMM+NMPC", &r.nmpc, r.nmpc_failed_solves),
            ("PMM+NMPC reduced", &r.nmpc_reduced, r.nmpc_reduced_failed_solves),
        ] {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                r.id,
                name,
                f.success,
                f3(f.arrival_time_s),
                f2(f.max_speed_mps),
                f3(f.rmse_to_reference_m),
                f3(Some(f.final_position_error_m)),
                f.out_of_bounds,
                fails.map(|n| n.to_string()).unwrap_or_else(|| "—".into())
            );
        }
    }
    let _ = writeln!(
        md,
        "\n**Theirs** (Dantu et al. 2025, Table 2; flown on *their own* line, zigzag and 3-D semicircle, whose \
         coordinates are not published — different shapes from ours, so compare ratios and trends, not seconds):\n"
    );
    let _ = writeln!(md, "| shape (theirs) | RL | PMM+NMPC | PMM+NMPC reduced vel. | RL top speed | PMM+NMPC top speed | reduced top speed | RL / PMM+NMPC time |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    for (name, t, v) in PAPER_TABLE2 {
        let _ = writeln!(
            md,
            "| {name} | {:.3} | {:.3} | {:.3} | {:.1} | {:.1} | {:.1} | {:.2} |",
            t[0],
            t[1],
            t[2],
            v[0],
            v[1],
            v[2],
            t[0] / t[1]
        );
    }
    source(md, command, "Table 2 (ours)");
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn speed_series(name: &str, log: &[LogRow], reference: bool) -> plot::Series {
    let pts = log
        .iter()
        .map(|l| (l.t_s, norm(if reference { l.ref_vel_world } else { l.state.vel_world })))
        .filter(|p| p.1.is_finite())
        .collect();
    plot::Series::new(name, pts)
}

fn write_speed_and_paths(
    md: &mut String,
    figs: &Figures,
    rows: &[ShapeRow],
    logs: &[ShapeLogs],
    shapes: &[FlightTask],
    command: &str,
) -> Result<()> {
    let charts: Vec<plot::LineChart> = rows
        .iter()
        .zip(logs)
        .map(|(r, [p, n, red])| plot::LineChart {
            title: format!("{}: speed over time", r.id),
            x_label: "t [s]".into(),
            y_label: "speed [m/s]".into(),
            series: vec![
                speed_series("policy", p, false),
                speed_series("PMM", n, true),
                speed_series(&format!("PMM reduced ({:.1} m/s)", r.reduced_vel_limit_mps), red, true),
                speed_series("PMM+NMPC", n, false),
                speed_series("PMM+NMPC reduced", red, false),
            ],
        })
        .collect();
    let _ = writeln!(md, "## Fig. 4: velocity profiles\n");
    let f = figs.draw("fig4_speed", |p| plot::line_chart_grid(p, &charts, charts.len().min(3)))?;
    let _ = writeln!(
        md,
        "![speed over time]({f})\n\nSpeed over time on each shape: the policy, the PMM plan (default limits) and the \
         reduced PMM plan (the speeds of the references the NMPC tracks), and the NMPC tracking each."
    );
    source(md, command, &format!("Fig. 4 (`{f}`)"));
    let _ = writeln!(md, "## Fig. 5–6: paths\n");
    let _ =
        writeln!(md, "Top view (x–y), side view (x–z) and 3-D view of each shape's flights; dots are the waypoints.\n");
    for ((r, [p, n, _]), task) in rows.iter().zip(logs).zip(shapes) {
        let path = |name: &str, log: &[LogRow], reference: bool| plot::Path3 {
            name: name.into(),
            points: log
                .iter()
                .map(|l| if reference { l.ref_pos_world } else { l.state.pos_world })
                .filter(|q| q.iter().all(|x| x.is_finite()))
                .collect(),
        };
        let plot_def = plot::PathPlot {
            title: format!("{}: policy vs PMM vs PMM+NMPC", r.id),
            paths: vec![path("policy", p, false), path("PMM", n, true), path("PMM+NMPC", n, false)],
            markers: task.points(),
        };
        let f = figs.draw(&format!("fig5_paths_{}", file_safe(&r.id)), |q| plot::path_views(q, &plot_def))?;
        let _ = writeln!(md, "![{} paths]({f})", r.id);
        source(md, command, &format!("Fig. 5–6, {} (`{f}`)", r.id));
    }
    Ok(())
}

fn file_safe(s: &str) -> String {
    s.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
}

fn write_ablation(
    md: &mut String,
    figs: &Figures,
    main: Option<&Run>,
    ablation: Option<&Run>,
    command: &str,
) -> Result<()> {
    let _ = writeln!(md, "## Fig. 2–3: curriculum ablation\n");
    let describe = |r: &Run, what: &str| {
        let steps = r.metrics.last("env_steps").map(|s| format!("{:.1} M", s / 1e6)).unwrap_or_else(|| "?".into());
        let cur = match r.curriculum {
            Some(true) => "curriculum on",
            Some(false) => "curriculum off",
            None => "curriculum setting unknown (no readable config.resolved.toml)",
        };
        format!(
            "- {what}: `{}` ({} iterations, {steps} environment steps, {cur}; last mean return {}, last mean episode length {} steps)",
            r.dir.display(),
            r.metrics.rows.len(),
            f3(r.metrics.last("ep_return_mean")),
            f2(r.metrics.last("ep_length_mean").unwrap_or(f64::NAN))
        )
    };
    if let Some(m) = main {
        let _ = writeln!(md, "{}", describe(m, "With curriculum (main run)"));
        let starts = m.metrics.stage_starts();
        if !starts.is_empty() {
            let list: Vec<String> =
                starts.iter().map(|(stage, steps)| format!("stage {stage} from {:.2} M steps", steps / 1e6)).collect();
            let _ = writeln!(md, "  - curriculum stages reached: {}", list.join(", "));
        }
    }
    let (Some(m), Some(a)) = (main, ablation) else {
        let missing = match (main, ablation) {
            (None, None) => {
                "neither a main run (`--main-run`, or metrics.csv in the policy directory) nor `--ablation` was given"
            }
            (None, Some(_)) => "no main run: give `--main-run DIR` (or a policy directory with metrics.csv)",
            _ => "no run without curriculum was given (`--ablation DIR_NOCURR`)",
        };
        let _ = writeln!(md, "\n*Skipped: {missing}.*\n");
        return Ok(());
    };
    let _ = writeln!(md, "{}", describe(a, "Without curriculum (ablation)"));
    if a.curriculum == Some(true) || m.curriculum == Some(false) {
        let _ = writeln!(
            md,
            "\n**Warning:** the runs' configs do not match their labels (see the curriculum settings above)."
        );
    }
    if let (Some(mc), Some(ac)) = (&m.config, &a.config) {
        let diffs = config_differences(mc, ac);
        let list: Vec<String> = diffs.iter().map(|(k, x, y)| format!("`{k}` ({x} / {y})")).collect();
        let _ = writeln!(
            md,
            "- The two runs' resolved configs (with / without curriculum) differ in {} key(s): {}.",
            list.len(),
            if list.is_empty() { "none".to_string() } else { list.join(", ") }
        );
    }
    let chart = |title: &str, col: &str, y: &str| plot::LineChart {
        title: title.into(),
        x_label: "environment steps".into(),
        y_label: y.into(),
        series: vec![
            plot::Series::new("with curriculum", m.metrics.series(col).unwrap_or_default()),
            plot::Series::new("without curriculum", a.metrics.series(col).unwrap_or_default()),
        ],
    };
    let charts = [
        chart("mean episode return", "ep_return_mean", "return"),
        chart("mean episode length", "ep_length_mean", "steps"),
    ];
    let f = figs.draw("fig2_curriculum_ablation", |p| plot::line_chart_grid(p, &charts, 2))?;
    let _ = writeln!(
        md,
        "\n![curriculum ablation]({f})\n\nMean episode return (left) and mean episode length (right) against environment \
         steps, with and without the curriculum, from the two runs' `metrics.csv` (the paper's Fig. 2)."
    );
    source(md, command, &format!("Fig. 2 (`{f}`, from the runs' metrics.csv)"));
    Ok(())
}

/// The leaf keys (dotted paths) whose values differ between two config tables, in key order,
/// with both values as TOML text (`—` where a key is missing on one side).
fn config_differences(a: &toml::Table, b: &toml::Table) -> Vec<(String, String, String)> {
    fn walk(prefix: &str, a: Option<&toml::Value>, b: Option<&toml::Value>, out: &mut Vec<(String, String, String)>) {
        match (a, b) {
            (Some(toml::Value::Table(x)), Some(toml::Value::Table(y))) => {
                let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
                for k in keys {
                    let path = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                    walk(&path, x.get(k), y.get(k), out);
                }
            }
            (x, y) if x != y => {
                let show = |v: Option<&toml::Value>| v.map(|v| v.to_string()).unwrap_or_else(|| "—".into());
                out.push((prefix.to_string(), show(x), show(y)));
            }
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk("", Some(&toml::Value::Table(a.clone())), Some(&toml::Value::Table(b.clone())), &mut out);
    out
}

fn write_rollouts(
    md: &mut String,
    figs: &Figures,
    main: &Rollouts,
    abl: Option<&Rollouts>,
    have_ablation: bool,
    s: &Sizes,
    command: &str,
) -> Result<()> {
    let _ = writeln!(
        md,
        "### Fig. 3: rollouts\n\n{} flights of each policy from random starts in ±{} m per axis (heading in ±π, at rest) to a \
         hover at the origin (black dot), nominal vehicle, seed as above.\n",
        s.rollouts, s.range_m
    );
    let mut draw = |r: &Rollouts, label: &str, stem: &str| -> Result<()> {
        let plot_def = plot::PathPlot {
            title: format!(
                "{label}: {} rollouts from ±{} m (success {}/{})",
                r.paths.len(),
                s.range_m,
                r.successes,
                r.paths.len()
            ),
            paths: r.paths.iter().map(|points| plot::Path3 { name: String::new(), points: points.clone() }).collect(),
            markers: vec![[0.0; 3]],
        };
        let f = figs.draw(stem, |p| plot::path_views(p, &plot_def))?;
        let _ = writeln!(
            md,
            "![{label} rollouts]({f})\n\n{label} (`{}`): success {} of {}.",
            r.policy.display(),
            r.successes,
            r.paths.len()
        );
        source(md, command, &format!("Fig. 3, {label} (`{f}`)"));
        Ok(())
    };
    draw(main, "with curriculum (the --policy)", "fig3_rollouts_curriculum")?;
    match abl {
        Some(a) => draw(a, "without curriculum (the --ablation run's policy)", "fig3_rollouts_no_curriculum")?,
        None if have_ablation => {
            let _ = writeln!(md, "*The --ablation run has no policy.safetensors: no rollouts without curriculum.*\n");
        }
        None => {
            let _ = writeln!(md, "*No --ablation run: no rollouts without curriculum.*\n");
        }
    }
    Ok(())
}

fn write_generalisation(
    md: &mut String,
    figs: &Figures,
    gen: &[GenRow],
    s: &Sizes,
    seed: u64,
    command: &str,
) -> Result<()> {
    let _ = writeln!(md, "## Generalisation (our addition)\n");
    let _ = writeln!(
        md,
        "{} random tasks (seed {seed}, starts in ±{} m, goal hover at the origin), flown with the nominal vehicle and \
         with each task's vehicle drawn from `[sim.randomization]` (the training's domain randomisation; the same \
         vehicle per task for both controllers). Time ratios over the tasks that arrived.\n",
        s.gen_tasks, s.range_m
    );
    let _ = writeln!(
        md,
        "| controller | dynamics | tasks | success | arrived | out of bounds | time ratio median | time ratio p90 |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
    for g in gen {
        let sm = &g.summary;
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            g.controller,
            if g.randomized_dynamics { "randomised" } else { "nominal" },
            sm.n,
            pct(sm.success_rate),
            pct(sm.arrived_rate),
            pct(sm.out_of_bounds_rate),
            f3(sm.median_time_ratio),
            f3(sm.p90_time_ratio)
        );
    }
    source(md, command, "Generalisation table");
    for randomized in [false, true] {
        let label = if randomized { "randomised" } else { "nominal" };
        let samples: Vec<(String, Vec<f64>)> = gen
            .iter()
            .filter(|g| g.randomized_dynamics == randomized)
            .map(|g| (g.controller.to_string(), eval::report::arrived_ratios(&g.results)))
            .collect();
        if samples.iter().all(|s| s.1.is_empty()) {
            let _ = writeln!(md, "*No flight arrived with the {label} vehicle: no time-ratio histogram.*\n");
            continue;
        }
        let h = plot::Histogram {
            title: format!("time ratio (arrival / PMM time), {label} dynamics"),
            x_label: "time ratio".into(),
            samples,
            bins: HIST_BINS,
        };
        let f = figs.draw(&format!("generalisation_ratio_{label}"), |p| plot::histogram(p, &h))?;
        let _ = writeln!(md, "![time ratio, {label} dynamics]({f})");
        source(md, command, &format!("Time-ratio histogram, {label} dynamics (`{f}`)"));
    }
    Ok(())
}

fn write_robustness(md: &mut String, rows: &[RobustRow], s: &Sizes, command: &str) {
    let _ = writeln!(md, "## Robustness (our addition)\n");
    let _ = writeln!(
        md,
        "The first {} random tasks, flown by a vehicle that differs from the one the controllers were built for, \
         one mismatch at a time (eval::perturb, docs/EVALUATION.md \"The report\"): the true motor time constant, a \
         FIFO delay on the CTBR commands (hover command until the first one arrives), the rate controller's kp/ki/kd, \
         the true mass (the rate controller and the NMPC keep the nominal mass). The paper's real flights lost \
         altitude from such mismatches.\n",
        s.robust_tasks
    );
    let _ = writeln!(md, "| vehicle | policy success | policy arrived | policy time ratio median (p90) | NMPC success | NMPC arrived | NMPC time ratio median (p90) |");
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    let cells = |r: &Result<Summary, String>| match r {
        Ok(sm) => [
            pct(sm.success_rate),
            pct(sm.arrived_rate),
            format!("{} ({})", f3(sm.median_time_ratio), f3(sm.p90_time_ratio)),
        ],
        Err(e) => [format!("n/a: {e}"), "—".into(), "—".into()],
    };
    for r in rows {
        let [ps, pa, pr] = cells(&r.policy);
        let [ns, na, nr] = cells(&r.nmpc);
        let _ = writeln!(md, "| {} | {ps} | {pa} | {pr} | {ns} | {na} | {nr} |", r.label);
    }
    source(md, command, "Robustness table");
}

#[cfg(test)]
mod tests {
    use super::config_differences;

    #[test]
    fn config_differences_lists_changed_added_and_removed_leaves() {
        let a: toml::Table =
            "[task.reward]\nk_acc = -0.05\nscale = 0.02\n[task.curriculum]\nenabled = true\n[ppo]\nseed = 1\n"
                .parse()
                .unwrap();
        let b: toml::Table = "[task.reward]\nk_acc = -0.15\nscale = 0.02\n[task.curriculum]\nenabled = false\n[ppo]\nseed = 1\nextra = [1, 2]\n".parse().unwrap();
        let d = config_differences(&a, &b);
        let keys: Vec<&str> = d.iter().map(|(k, _, _)| k.as_str()).collect();
        assert_eq!(keys, ["ppo.extra", "task.curriculum.enabled", "task.reward.k_acc"]);
        assert_eq!(d[0].1, "—");
        assert_eq!((d[2].1.as_str(), d[2].2.as_str()), ("-0.05", "-0.15"));
        assert!(config_differences(&a, &a).is_empty());
    }
}
