//! The report's flights: the paper shapes flown three ways (Table 2, Fig. 4–6), rollouts from
//! random starts (Fig. 3), random tasks with nominal and randomised dynamics (generalisation) and
//! with a mismatched vehicle (robustness).

use crate::{nmpc_factory, policy_factory, ReportError, Sizes};
use eval::{FlightResult, FlightTask, LogRow, Perturbation, Summary};
use rayon::prelude::*;
use serde::Serialize;
use setup::{Config, Factory};
use std::path::{Path, PathBuf};

/// Lowest per-axis PMM velocity limit of the reduced-velocity NMPC [m/s]: a policy that barely
/// moves (an untrained one) would otherwise ask for a plan of minutes.
pub(crate) const MIN_REDUCED_VEL_MPS: f64 = 1.0;

/// The two controllers every section flies: simulator steps per control step and a factory each.
pub(crate) struct Controllers<'a> {
    pub policy: (usize, &'a Factory),
    pub nmpc: (usize, &'a Factory),
}

/// One recorded flight.
struct Flown {
    result: FlightResult,
    log: Vec<LogRow>,
    failed_solves: Option<usize>,
}

/// A paper shape flown three ways (a row of Table 2).
#[derive(Debug, Clone, Serialize)]
pub struct ShapeRow {
    /// The shape's id.
    pub id: String,
    /// PMM minimum time with the default limits [s].
    pub pmm_time_s: f64,
    /// The reduced per-axis PMM velocity limit (the policy's top speed, clamped) [m/s].
    pub reduced_vel_limit_mps: f64,
    /// PMM minimum time with the reduced limit [s].
    pub reduced_pmm_time_s: f64,
    /// The policy's flight.
    pub policy: FlightResult,
    /// The NMPC's flight, tracking the PMM plan.
    pub nmpc: FlightResult,
    /// The NMPC's flight, tracking the reduced PMM plan.
    pub nmpc_reduced: FlightResult,
    /// Failed NMPC solves of `nmpc`.
    pub nmpc_failed_solves: Option<usize>,
    /// Failed NMPC solves of `nmpc_reduced`.
    pub nmpc_reduced_failed_solves: Option<usize>,
}

/// One controller on the random tasks, nominal or randomised dynamics (a row of the
/// generalisation table).
#[derive(Debug, Clone, Serialize)]
pub struct GenRow {
    /// `policy` or `nmpc`.
    pub controller: &'static str,
    /// Whether each task's vehicle was drawn from `[sim.randomization]`.
    pub randomized_dynamics: bool,
    /// The figures over the tasks.
    pub summary: Summary,
    /// Every task's flight.
    pub results: Vec<FlightResult>,
}

/// Both controllers with one vehicle mismatch (a row of the robustness table); a case that could
/// not be flown holds its message.
#[derive(Debug, Clone, Serialize)]
pub struct RobustRow {
    /// The mismatch.
    pub perturbation: Perturbation,
    /// Its label in the table.
    pub label: String,
    /// The policy's figures.
    pub policy: Result<Summary, String>,
    /// The NMPC's figures.
    pub nmpc: Result<Summary, String>,
}

/// The logs of one shape's flights: policy, NMPC, reduced NMPC.
pub(crate) type ShapeLogs = [Vec<LogRow>; 3];

/// Fig. 3: one policy's rollouts from random starts to a hover at the origin.
pub(crate) struct Rollouts {
    pub policy: PathBuf,
    pub paths: Vec<Vec<[f64; 3]>>,
    pub successes: usize,
}

fn eval_setup(cfg: &Config, substeps: usize, randomize_dynamics: bool, seed: u64) -> eval::EvalSetup<'_> {
    eval::EvalSetup {
        sim_cfg: &cfg.sim,
        eval_cfg: &cfg.eval,
        limits: pmm::Limits::from_config(&cfg.pmm),
        pmm_cfg: &cfg.pmm,
        substeps,
        randomize_dynamics,
        seed,
    }
}

/// Flies `sizes.rollouts` random tasks (±`sizes.range_m`, `seed`) with the policy in `dir` under
/// `cfg`, recording every path; errors name `context`.
pub(crate) fn rollouts(
    cfg: &Config,
    dir: &Path,
    sizes: &Sizes,
    seed: u64,
    context: &str,
) -> Result<Rollouts, ReportError> {
    let (substeps, make) = policy_factory(dir, cfg).map_err(ReportError::setup(context))?;
    let n = sizes.rollouts;
    let tasks = eval::random_tasks(n, sizes.range_m, seed);
    let (results, paths) = eval::evaluate_recorded(&tasks, make.as_ref(), &eval_setup(cfg, substeps, false, seed), n)
        .map_err(ReportError::eval(context))?;
    Ok(Rollouts { policy: dir.to_path_buf(), paths, successes: results.iter().filter(|r| r.success).count() })
}

/// Flies every shape with the policy and the NMPC (in parallel), then the NMPC with the PMM
/// velocity limit lowered to the policy's top speed on that shape. The reduced flight lasts as long
/// as the others (`2 × pmm_time + 3 s` with the unreduced PMM time, as `aerodash fly
/// --pmm-max-vel`), and its time ratio is against the unreduced PMM time.
pub(crate) fn fly_shapes(
    shapes: &[FlightTask],
    cfg: &Config,
    ctl: &Controllers,
) -> Result<(Vec<ShapeRow>, Vec<ShapeLogs>), ReportError> {
    let limits = pmm::Limits::from_config(&cfg.pmm);
    let plan_err = |id: &str| ReportError::eval(format!("PMM plan of shape {id}"));
    let pmm_times: Vec<f64> = shapes
        .iter()
        .map(|t| eval::pmm_time(t, &limits, &cfg.pmm).map_err(plan_err(&t.id)))
        .collect::<Result<_, _>>()?;
    let vehicle = cfg.sim.resolve_vehicle().map_err(ReportError::Sim)?;
    let fly_one = |task: &FlightTask, (substeps, make): (usize, &Factory), pmm_time_s: f64| {
        let mut c = make().map_err(ReportError::eval(format!("a controller for shape {}", task.id)))?;
        let setup = eval::FlightSetup { vehicle, sim_cfg: &cfg.sim, eval_cfg: &cfg.eval, substeps, pmm_time_s };
        let (result, log) = eval::fly(task, c.as_mut(), &setup, true);
        Ok::<_, ReportError>(Flown { result, log, failed_solves: c.solve_stats().map(|s| s.failures) })
    };
    let jobs: Vec<(usize, bool)> = (0..shapes.len()).flat_map(|i| [(i, true), (i, false)]).collect();
    let mut flown: Vec<Option<Flown>> = jobs
        .par_iter()
        .map(|&(i, is_policy)| {
            fly_one(&shapes[i], if is_policy { ctl.policy } else { ctl.nmpc }, pmm_times[i]).map(Some)
        })
        .collect::<Result<_, _>>()?;
    // The reduced limits, from the policy's top speeds.
    let reduced: Vec<(f64, f64)> = (0..shapes.len())
        .map(|i| {
            let top = flown[2 * i].as_ref().map(|f| f.result.max_speed_mps).unwrap_or(0.0);
            let v =
                if top.is_finite() { top.clamp(MIN_REDUCED_VEL_MPS, cfg.pmm.max_vel_mps) } else { cfg.pmm.max_vel_mps };
            let lim = pmm::Limits { max_vel_mps: v, ..limits };
            Ok((v, eval::pmm_time(&shapes[i], &lim, &cfg.pmm).map_err(plan_err(&shapes[i].id))?))
        })
        .collect::<Result<_, ReportError>>()?;
    let reduced_flown: Vec<Flown> = (0..shapes.len())
        .into_par_iter()
        .map(|i| {
            let (sub, make) = nmpc_factory(cfg, Some(reduced[i].0))
                .map_err(ReportError::setup(format!("the reduced-velocity NMPC of shape {}", shapes[i].id)))?;
            fly_one(&shapes[i], (sub, &make), pmm_times[i])
        })
        .collect::<Result<_, _>>()?;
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

/// The policy, then the NMPC, each on `tasks` with the nominal and with randomised dynamics.
pub(crate) fn generalisation(
    tasks: &[FlightTask],
    cfg: &Config,
    ctl: &Controllers,
    seed: u64,
) -> Result<Vec<GenRow>, ReportError> {
    let mut gen = Vec::new();
    for (name, (sub, make)) in [("policy", ctl.policy), ("nmpc", ctl.nmpc)] {
        for randomized in [false, true] {
            let results = eval::evaluate(tasks, make.as_ref(), &eval_setup(cfg, sub, randomized, seed))
                .map_err(ReportError::eval(format!("generalisation flights of the {name}")))?;
            gen.push(GenRow {
                controller: name,
                randomized_dynamics: randomized,
                summary: eval::summarize(&results),
                results,
            });
        }
    }
    Ok(gen)
}

/// The nominal row (the first tasks of the nominal generalisation flights in `gen`), then one row
/// per case of [`Perturbation::standard_set`], flown in parallel: the policy on `tasks.0`, the NMPC
/// on `tasks.1`.
pub(crate) fn robustness(
    tasks: (&[FlightTask], &[FlightTask]),
    cfg: &Config,
    ctl: &Controllers,
    gen: &[GenRow],
    seed: u64,
) -> Result<Vec<RobustRow>, ReportError> {
    let hold = sim::Ctbr::hover(&cfg.sim.resolve_vehicle().map_err(ReportError::Sim)?);
    let nominal_of = |name: &str, n: usize| -> Result<Summary, String> {
        let g = gen.iter().find(|g| g.controller == name && !g.randomized_dynamics).expect("flown before");
        if n <= g.results.len() {
            Ok(eval::summarize(&g.results[..n]))
        } else {
            Err("not flown".into())
        }
    };
    let mut robust = vec![RobustRow {
        perturbation: Perturbation::Nominal,
        label: Perturbation::Nominal.label(),
        policy: nominal_of("policy", tasks.0.len()),
        nmpc: nominal_of("nmpc", tasks.1.len()),
    }];
    let perturbed: Vec<RobustRow> = Perturbation::standard_set()
        .par_iter()
        .map(|p| {
            let go = |(sub, make): (usize, &Factory), tasks: &[FlightTask]| {
                eval::evaluate_perturbed(tasks, make.as_ref(), &eval_setup(cfg, sub, false, seed), p, hold)
                    .map(|r| eval::summarize(&r))
                    .map_err(|e| e.to_string())
            };
            RobustRow {
                perturbation: *p,
                label: p.label(),
                policy: go(ctl.policy, tasks.0),
                nmpc: go(ctl.nmpc, tasks.1),
            }
        })
        .collect();
    robust.extend(perturbed);
    Ok(robust)
}
