//! `aerodash imitate`: DAgger from the re-planning NMPC into a policy network (the `imitate` crate).
//!
//! Starts from a policy directory (its network, normaliser, `log_std` and training config), writes
//! a policy directory that `eval`, `fly`, `export` and `act` take as they take a trained one:
//! `policy.safetensors`, `config.resolved.toml` (the initial policy's config with the `[imitate]`
//! table used), `imitate.csv` (one row per round) and `rounds/policy_R.safetensors`.

use crate::Global;
use anyhow::{bail, Context, Result};
use rand::SeedableRng;
use std::io::Write;
use std::path::PathBuf;
use std::sync::Arc;

/// Arguments of `aerodash imitate`.
#[derive(Debug, clap::Args)]
pub struct ImitateArgs {
    /// The policy to start from (a directory with policy.safetensors and config.resolved.toml, or a
    /// policy file); its config is the run's unless --config is given.
    #[arg(long, value_name = "DIR")]
    pub init: PathBuf,
    /// Re-initialise the network's weights (orthogonal, as PPO does) and keep only the initial
    /// policy's normaliser, log-std and config.
    #[arg(long)]
    pub fresh: bool,
    /// Output directory.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Seeds of round `r`'s tasks and of the measuring tasks: far from the small seeds `eval` is run
/// with (1, 2, 3), so that no training task is an evaluated one by construction of the seed.
fn round_seed(seed: u64, r: usize) -> u64 {
    1_000_000 + seed * 1_000 + r as u64
}
const MEASURE_SEED: u64 = 999_999;

pub fn run(args: ImitateArgs, global: &Global) -> Result<()> {
    let lp = setup::policy_config(&args.init, global.config.as_deref(), &global.set)
        .and_then(|cfg| setup::LoadedPolicy::init_for_training(&args.init, cfg))
        .with_context(|| format!("--init {}", args.init.display()))?;
    let cfg = lp.config.clone();
    let ic = cfg.imitate.clone();
    ic.validate()?;
    cfg.eval.validate()?;
    cfg.mpc.validate().context("[mpc]")?;
    let mut policy = lp.bundle.policy.clone();
    let nominal = cfg.sim.resolve_vehicle().context("sim.vehicle")?;
    let action_map = lp.bundle.spec.action_map;
    // The imitated network flies the config's vehicle, whatever the initial policy's was.
    let spec = task::BundleSpec::for_training(&cfg.task, &cfg.sim)?;
    let od = task::OBS_DIM;
    if policy.obs_dim() != od || policy.act_dim() != task::ACT_DIM {
        bail!(
            "the initial policy maps {} observations to {} actions; its config's task needs {od} → {}",
            policy.obs_dim(),
            policy.act_dim(),
            task::ACT_DIM
        );
    }
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(ic.seed);
    if args.fresh {
        policy.actor.init_orthogonal(2f64.sqrt(), 0.01, &mut rng);
    }
    let limits = pmm::Limits::from_config(&cfg.pmm);
    limits.validate().context("PMM limits")?;
    let setup = imitate::Setup {
        sim_cfg: &cfg.sim,
        eval_cfg: &cfg.eval,
        pmm_limits: limits,
        pmm_cfg: &cfg.pmm,
        mpc_cfg: &cfg.mpc,
        mpc_model: eval::mpc_model_for(&nominal, &cfg.mpc.model, cfg.sim.gravity_mps2),
        action_map,
        substeps: cfg.task.substeps,
        randomize_dynamics: ic.randomize_dynamics,
    };
    std::fs::create_dir_all(args.out.join("rounds"))
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    cfg.write_resolved(&args.out)?;
    let csv_path = args.out.join("imitate.csv");
    let mut csv = std::fs::File::create(&csv_path).with_context(|| format!("cannot write {}", csv_path.display()))?;
    writeln!(
        csv,
        "round,beta,lr,samples,loss,mixture_success,mixture_arrived,success,arrived,time_ratio_median,time_ratio_p90,final_error_median_m,wall_s"
    )?;
    let measure_tasks = ic.tasks(&cfg.eval.random, ic.eval_flights, MEASURE_SEED)?;
    let mut data = imitate::Dataset { obs_dim: od, ..Default::default() };
    let mut adam = nn::Adam::new(policy.actor.params.len());
    let t0 = std::time::Instant::now();
    for r in 0..ic.rounds {
        let beta = ic.beta(r);
        let tasks = ic.tasks(&cfg.eval.random, ic.flights_per_round, round_seed(ic.seed, r))?;
        let shared = Arc::new(policy.clone());
        let (d, flown) = imitate::collect(&tasks, &shared, &setup, beta, ic.action_noise_std, round_seed(ic.seed, r))?;
        let mix = eval::summarize(&flown);
        data.extend(&d);
        let lr = ic.lr(r);
        let loss = imitate::fit(&mut policy, &data, ic.epochs_per_round, ic.minibatch_size, lr, &mut adam, &mut rng);
        let bundle = task::PolicyBundle { policy: policy.clone(), spec: spec.clone() };
        bundle.save(&args.out.join("rounds").join(format!("policy_{r}.safetensors")))?;
        bundle.save(&args.out.join("policy.safetensors"))?;
        let (mut success, mut arrived, mut med, mut p90, mut err) = (f64::NAN, f64::NAN, None, None, f64::NAN);
        if ic.eval_flights > 0 {
            let p = Arc::new(policy.clone());
            let radius = cfg.eval.waypoint_switch_radius_m;
            let frame = eval::passing_frame(&cfg.eval, &cfg.pmm);
            let make = move || -> Result<Box<dyn eval::Controller>, eval::EvalError> {
                Ok(Box::new(
                    eval::PolicyController::new(p.clone(), action_map, radius)?.with_passing_frame(frame.clone()),
                ))
            };
            let es = eval::EvalSetup {
                sim_cfg: &cfg.sim,
                eval_cfg: &cfg.eval,
                limits,
                pmm_cfg: &cfg.pmm,
                substeps: cfg.task.substeps,
                randomize_dynamics: ic.randomize_dynamics,
                seed: MEASURE_SEED,
            };
            let results = eval::evaluate(&measure_tasks, &make, &es)?;
            let s = eval::summarize(&results);
            let mut errs: Vec<f64> =
                results.iter().map(|r| r.final_position_error_m).filter(|e| e.is_finite()).collect();
            errs.sort_by(f64::total_cmp);
            (success, arrived, med, p90) = (s.success_rate, s.arrived_rate, s.median_time_ratio, s.p90_time_ratio);
            err = eval::quantile(&errs, 0.5).unwrap_or(f64::NAN);
        }
        let wall = t0.elapsed().as_secs_f64();
        let f = |x: Option<f64>| x.map(|v| format!("{v:.4}")).unwrap_or_default();
        writeln!(
            csv,
            "{r},{beta:.4},{lr:.3e},{},{loss:.6},{:.4},{:.4},{success:.4},{arrived:.4},{},{},{err:.4},{wall:.1}",
            data.rows(),
            mix.success_rate,
            mix.arrived_rate,
            f(med),
            f(p90)
        )?;
        csv.flush()?;
        println!(
            "round {r}: β {beta:.3}, {} samples, loss {loss:.5}; mixture success {:.1} %; network alone on {} tasks: success {:.1} %, arrived {:.1} %, time ratio median {} p90 {}, final error median {err:.3} m ({wall:.0} s)",
            data.rows(),
            100.0 * mix.success_rate,
            ic.eval_flights,
            100.0 * success,
            100.0 * arrived,
            f(med),
            f(p90)
        );
    }
    println!("wrote {}", args.out.join("policy.safetensors").display());
    Ok(())
}
