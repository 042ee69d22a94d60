//! `imitate`: the policy network taught by an expert controller, with DAgger.
//!
//! Not in the paper, whose policy learns from its reward alone (PPO). PPO alone
//! (`policies/s2s/stage1/README.md`) reaches a median time ratio of 1.90 on 1000 random ±20 m tasks
//! and 77 % success, where the NMPC tracking the PMM plan reaches 1.01 and 100 % (100 tasks, seed 1,
//! randomised dynamics). The flights showed why: the policy pitches over at 2 of the 8 rad/s it may
//! use, drifts sideways, brakes early and creeps over the last metres. This crate trains the same
//! network (same observation, action, normaliser and file) to do what the expert does.
//!
//! **The expert** is [`eval::ReplanningNmpc`]: the project's NMPC tracking a PMM plan re-made from
//! the measured state at every control step (through waypoints: the plan of the last switch, from
//! its point nearest to the vehicle). Its command is a function of the state (not of the
//! time since the start, as the plan-once NMPC's is), so it is a function of what the policy
//! observes, and a memoryless network can represent it. Like the policy, it believes the nominal
//! vehicle while the simulated one is randomised.
//!
//! **DAgger** (Ross, Gordon and Bagnell, "A Reduction of Imitation Learning and Structured
//! Prediction to No-Regret Online Learning", AISTATS 2011): round `i` flies `flights_per_round`
//! random tasks in which each control step is flown by the expert with probability
//! `β_i = beta_first · beta_decay^i` and by the current network otherwise, optionally with Gaussian
//! noise on the applied action (DART: Laskey et al., "DART: Noise Injection for Robust Imitation
//! Learning", CoRL 2017). Every visited state is labelled with the expert's action (in the policy's
//! action units, [`task::ActionMap::inverse`]); the labels of all rounds are kept, and the network's
//! mean is fitted to them by minibatch Adam on the squared error. The states the network itself
//! reaches, and the expert's way back from them, are so in the data, which plain behaviour cloning
//! lacks.
//!
//! The observation normaliser and `log_std` are those of the initial policy (frozen), so that a
//! trained critic for that normaliser (a PPO checkpoint's) stays usable for fine-tuning with PPO.
//!
//! Determinism: every draw comes from per-task and per-round seeded generators; the fit splits each
//! minibatch into a fixed number of chunks whose gradients are summed in order, so the result does
//! not depend on the thread count.

#![forbid(unsafe_code)]

use eval::{Controller, EvalError, FlightResult, FlightSetup, FlightTask, PolicyController, ReplanningNmpc};
use nn::{Adam, GaussianPolicy};
use rand::{Rng, RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64Mcg;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sim::{Ctbr, State};
use std::sync::Arc;

/// Errors of the imitation trainer.
#[derive(Debug, thiserror::Error)]
pub enum ImitateError {
    /// A config value is out of its allowed range.
    #[error("{field}: {reason}")]
    Invalid {
        /// Key path of the offending config value.
        field: &'static str,
        /// Why the value was rejected.
        reason: String,
    },
    /// Flying or evaluating failed.
    #[error(transparent)]
    Eval(#[from] EvalError),
    /// The network or its file failed.
    #[error(transparent)]
    Nn(#[from] nn::NnError),
}

/// The `[imitate]` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImitateConfig {
    /// Rounds of data collection and fitting (round 0 included).
    pub rounds: usize,
    /// Random tasks flown per round.
    pub flights_per_round: usize,
    /// Probability that the expert flies a control step in round 0 (dimensionless, [0, 1]).
    pub beta_first: f64,
    /// Factor on that probability per round: `β_i = beta_first · beta_decay^i`.
    pub beta_decay: f64,
    /// Standard deviation of the Gaussian noise added to the applied action [action units, the
    /// policy's [−1, 1] range]; 0 = none. The labels are the expert's noise-free actions.
    pub action_noise_std: f64,
    /// Passes over all the data gathered so far after each round.
    pub epochs_per_round: usize,
    /// Samples per gradient step.
    pub minibatch_size: usize,
    /// Adam learning rate in the first round; it falls linearly to `lr_end` in the last.
    pub lr_start: f64,
    /// Adam learning rate in the last round.
    pub lr_end: f64,
    /// Half-range per axis of the random starts around the goal [m]; the rest of the task
    /// distribution is `[eval.random]` (by default goal poses anywhere, start and goal headings in
    /// ±π, half the starts moving).
    pub range_m: f64,
    /// Draw each flight's vehicle from `sim.randomization` (±30 % mass and inertia by default).
    pub randomize_dynamics: bool,
    /// Share of each round's flights (and of the measuring flights) that fly a waypoint sequence
    /// [0, 1]: 2 to `sequence_waypoints_max` waypoints in `eval.random`'s waypoint box, the expert
    /// re-planning through the remaining ones (docs/IMITATION.md); 0 = single goals only.
    pub sequence_share: f64,
    /// A sequence flight has 2 to this many waypoints, the last being the goal [count].
    pub sequence_waypoints_max: u32,
    /// Tasks flown by the network alone after each round to measure it (0 = none).
    pub eval_flights: usize,
    /// Seed of the tasks, vehicles, mixing draws, noise and minibatch order.
    pub seed: u64,
}

impl Default for ImitateConfig {
    fn default() -> Self {
        Self {
            rounds: 8,
            flights_per_round: 200,
            beta_first: 1.0,
            beta_decay: 0.5,
            action_noise_std: 0.05,
            epochs_per_round: 4,
            minibatch_size: 2048,
            lr_start: 1e-3,
            lr_end: 1e-4,
            range_m: 20.0,
            randomize_dynamics: true,
            sequence_share: 0.0,
            sequence_waypoints_max: 5,
            eval_flights: 200,
            seed: 1,
        }
    }
}

impl ImitateConfig {
    /// Checks every value; the error names the offending field.
    pub fn validate(&self) -> Result<(), ImitateError> {
        let bad = |field, reason: String| Err(ImitateError::Invalid { field, reason });
        if self.rounds == 0 {
            return bad("imitate.rounds", "must be ≥ 1".into());
        }
        if self.flights_per_round == 0 {
            return bad("imitate.flights_per_round", "must be ≥ 1".into());
        }
        if !(0.0..=1.0).contains(&self.beta_first) {
            return bad("imitate.beta_first", format!("must be a probability in [0, 1], got {}", self.beta_first));
        }
        if !(0.0..=1.0).contains(&self.beta_decay) {
            return bad("imitate.beta_decay", format!("must be in [0, 1], got {}", self.beta_decay));
        }
        if !(self.action_noise_std.is_finite() && self.action_noise_std >= 0.0) {
            return bad("imitate.action_noise_std", format!("must be finite and ≥ 0, got {}", self.action_noise_std));
        }
        if self.minibatch_size == 0 {
            return bad("imitate.minibatch_size", "must be ≥ 1".into());
        }
        for (field, v) in [("imitate.lr_start", self.lr_start), ("imitate.lr_end", self.lr_end)] {
            if !(v.is_finite() && v > 0.0) {
                return bad(field, format!("must be a positive learning rate, got {v}"));
            }
        }
        if !(self.range_m.is_finite() && self.range_m >= 0.0) {
            return bad("imitate.range_m", format!("must be a finite distance ≥ 0 in metres, got {}", self.range_m));
        }
        if !(0.0..=1.0).contains(&self.sequence_share) {
            return bad("imitate.sequence_share", format!("must be in [0, 1], got {}", self.sequence_share));
        }
        if self.sequence_waypoints_max < 2 {
            return bad(
                "imitate.sequence_waypoints_max",
                format!("must be ≥ 2 (a waypoint and the goal), got {}", self.sequence_waypoints_max),
            );
        }
        Ok(())
    }

    /// `n` tasks of `base` (the random task distribution, `[eval.random]`) with this config's
    /// start range, of which a share [`ImitateConfig::sequence_share`] (rounded) are waypoint
    /// sequences (ids `s0000`, ...) after the single-goal ones (`r0000`, ...); reproducible from
    /// `seed`.
    pub fn tasks(&self, base: &eval::RandomTaskConfig, n: usize, seed: u64) -> Result<Vec<FlightTask>, ImitateError> {
        let single = eval::RandomTaskConfig { start_range_m: self.range_m, waypoints_max: 0, ..base.clone() };
        let n_seq = ((self.sequence_share * n as f64).round() as usize).min(n);
        let mut tasks = single.draw(n - n_seq, seed)?;
        if n_seq > 0 {
            let seq = eval::RandomTaskConfig { waypoints_max: self.sequence_waypoints_max, ..single };
            for (i, mut t) in seq.draw(n_seq, seed ^ 0x5E9_0E5C)?.into_iter().enumerate() {
                t.id = format!("s{i:04}");
                tasks.push(t);
            }
        }
        Ok(tasks)
    }

    /// The expert's share of control steps in round `i`.
    pub fn beta(&self, i: usize) -> f64 {
        self.beta_first * self.beta_decay.powi(i as i32)
    }

    /// The learning rate of round `i`.
    pub fn lr(&self, i: usize) -> f64 {
        if self.rounds <= 1 {
            return self.lr_start;
        }
        let f = i as f64 / (self.rounds - 1) as f64;
        self.lr_start + f * (self.lr_end - self.lr_start)
    }
}

/// Observations and the expert's actions, row by row.
#[derive(Debug, Clone, Default)]
pub struct Dataset {
    /// Observation values per row.
    pub obs_dim: usize,
    /// rows × obs_dim raw observations.
    pub obs: Vec<f32>,
    /// rows × 4 expert actions in [−1, 1].
    pub actions: Vec<f32>,
}

impl Dataset {
    /// Number of recorded rows.
    pub fn rows(&self) -> usize {
        self.actions.len() / task::ACT_DIM
    }
    /// Appends the rows of `other` (same observation width).
    pub fn extend(&mut self, other: &Dataset) {
        self.obs.extend_from_slice(&other.obs);
        self.actions.extend_from_slice(&other.actions);
    }
}

/// The DAgger mixture: the expert or the network flies each control step; every step is recorded
/// with the expert's action.
pub struct DaggerController {
    expert: ReplanningNmpc,
    learner: PolicyController,
    beta: f64,
    noise_std: f64,
    rng: Pcg64Mcg,
    data: Dataset,
    act: Vec<f32>,
}

impl DaggerController {
    /// The expert flies each step with probability `beta`; `noise_std` [action units] is added to the applied action; `seed` seeds both draws.
    pub fn new(expert: ReplanningNmpc, learner: PolicyController, beta: f64, noise_std: f64, seed: u64) -> Self {
        let obs_dim = learner.policy().obs_dim();
        Self {
            expert,
            learner,
            beta,
            noise_std,
            rng: Pcg64Mcg::seed_from_u64(seed),
            data: Dataset { obs_dim, ..Dataset::default() },
            act: vec![0.0; task::ACT_DIM],
        }
    }

    /// The recorded observations and labels.
    pub fn into_data(self) -> Dataset {
        self.data
    }
}

impl Controller for DaggerController {
    fn name(&self) -> &str {
        "dagger"
    }

    fn reset(&mut self, task: &FlightTask, state: &State) -> Result<(), EvalError> {
        self.expert.reset(task, state)?;
        self.learner.reset(task, state)
    }

    fn control(&mut self, t_s: f64, state: &State) -> Ctbr {
        let obs = self.learner.observe(t_s, state).to_vec();
        let e = self.expert.control(t_s, state);
        let label = self.learner.action_map().inverse(e.thrust_mps2, e.rates_body_rad_s);
        // Both draws are made every step, so that the streams do not depend on the outcome.
        let by_expert = self.rng.random::<f64>() < self.beta;
        let noise: [f64; 4] = [0, 1, 2, 3].map(|_| self.rng.sample::<f64, _>(StandardNormal) * self.noise_std);
        let mut a = if by_expert {
            label
        } else {
            self.learner.policy().act_deterministic(&obs, &mut self.act);
            [0, 1, 2, 3].map(|k| self.act[k] as f64)
        };
        for k in 0..4 {
            a[k] += noise[k];
        }
        let (thrust, rates, applied) = self.learner.action_map().map(a);
        self.learner.set_applied_action(applied);
        self.data.obs.extend_from_slice(&obs);
        self.data.actions.extend(label.map(|x| x as f32));
        Ctbr { thrust_mps2: thrust, rates_body_rad_s: rates }
    }

    fn reference(&self, _t_s: f64) -> Option<pmm::Sample> {
        None
    }
}

/// What flying needs besides the tasks and the network.
pub struct Setup<'a> {
    /// Simulator settings, including the nominal vehicle and its randomisation.
    pub sim_cfg: &'a sim::SimConfig,
    /// Evaluation settings (duration, radii, bounds).
    pub eval_cfg: &'a eval::EvalConfig,
    /// PMM limits of the expert's reference and of the reference time.
    pub pmm_limits: pmm::Limits,
    /// PMM planner settings.
    pub pmm_cfg: &'a pmm::PmmConfig,
    /// The expert NMPC's settings.
    pub mpc_cfg: &'a mpc::MpcConfig,
    /// What the expert believes (the nominal vehicle: [`eval::mpc_model_for`]).
    pub mpc_model: mpc::MpcModel,
    /// Map from the network's normalised actions to thrust and body-rate commands.
    pub action_map: task::ActionMap,
    /// Simulator steps per control step (the policy's).
    pub substeps: usize,
    /// Draw each flight's vehicle from `sim_cfg.randomization` (else the nominal vehicle).
    pub randomize_dynamics: bool,
}

/// SplitMix64 finaliser: independent seeds from (seed, index).
fn mix(seed: u64, i: u64) -> u64 {
    let mut z = seed ^ i.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(0x6A09_E667_F3BC_C909);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Flies `tasks` with the DAgger mixture of the expert and `policy` (expert share `beta`, action
/// noise `noise_std`), in parallel; returns the recorded data in task order and each flight's result
/// (judged as `aerodash eval` judges).
pub fn collect(
    tasks: &[FlightTask],
    policy: &Arc<GaussianPolicy>,
    setup: &Setup,
    beta: f64,
    noise_std: f64,
    seed: u64,
) -> Result<(Dataset, Vec<FlightResult>), ImitateError> {
    let nominal = setup.sim_cfg.resolve_vehicle().map_err(EvalError::from)?;
    let flown = tasks
        .par_iter()
        .enumerate()
        .map(|(i, task)| {
            let mut rng = Pcg64Mcg::seed_from_u64(mix(seed, i as u64));
            let vehicle =
                if setup.randomize_dynamics { setup.sim_cfg.randomization.sample(&nominal, &mut rng) } else { nominal };
            let pmm_time_s = eval::pmm_time(task, &setup.pmm_limits, setup.pmm_cfg)?;
            let expert = ReplanningNmpc::new(
                setup.mpc_cfg,
                setup.mpc_model.clone(),
                setup.pmm_limits,
                setup.pmm_cfg,
                setup.eval_cfg.waypoint_switch_radius_m,
            )?;
            let learner =
                PolicyController::new(policy.clone(), setup.action_map, setup.eval_cfg.waypoint_switch_radius_m)?
                    .with_passing_frame(eval::passing_frame(setup.eval_cfg, setup.pmm_cfg));
            let mut c = DaggerController::new(expert, learner, beta, noise_std, rng.random());
            let fs = FlightSetup {
                vehicle,
                sim_cfg: setup.sim_cfg,
                eval_cfg: setup.eval_cfg,
                substeps: setup.substeps,
                pmm_time_s,
            };
            let (r, _) = eval::fly(task, &mut c, &fs, false);
            Ok((c.into_data(), r))
        })
        .collect::<Result<Vec<_>, ImitateError>>()?;
    let mut data = Dataset { obs_dim: policy.obs_dim(), ..Dataset::default() };
    let mut results = Vec::with_capacity(flown.len());
    for (d, r) in flown {
        data.extend(&d);
        results.push(r);
    }
    Ok((data, results))
}

/// Gradient chunks per minibatch (fixed, so that the sum does not depend on the thread count).
const CHUNKS: usize = 4;

/// `epochs` passes of minibatch Adam on the mean squared error between the network's mean action
/// and the labels (`Σ_k (μ_k − a_k)²`, averaged over the minibatch); returns the mean loss of the
/// last pass. The normaliser and `log_std` are not changed.
pub fn fit(
    policy: &mut GaussianPolicy,
    data: &Dataset,
    epochs: usize,
    minibatch: usize,
    lr: f64,
    adam: &mut Adam,
    rng: &mut impl Rng,
) -> f64 {
    let (od, ad) = (policy.obs_dim(), task::ACT_DIM);
    let n = data.rows();
    if n == 0 {
        return f64::NAN;
    }
    let mut x = vec![0f32; n * od];
    policy.obs_norm.normalise(&data.obs, &mut x, n);
    let mut idx: Vec<usize> = (0..n).collect();
    let mb = minibatch.min(n);
    let mut last = f64::NAN;
    let np = policy.actor.params.len();
    for _ in 0..epochs {
        // Fisher–Yates with the explicit generator.
        for i in (1..n).rev() {
            let j = rng.random_range(0..=i);
            idx.swap(i, j);
        }
        let (mut sum, mut count) = (0.0, 0usize);
        for batch in idx.chunks(mb) {
            if batch.len() < mb && count > 0 {
                break; // drop the ragged tail, as the PPO trainer does
            }
            let rows = batch.len();
            let per = rows.div_ceil(CHUNKS);
            let actor = &policy.actor;
            let parts: Vec<(Vec<f32>, f64)> = batch
                .chunks(per)
                .collect::<Vec<_>>()
                .par_iter()
                .map(|part| {
                    let r = part.len();
                    let mut xb = vec![0f32; r * od];
                    let mut yb = vec![0f32; r * ad];
                    for (k, &i) in part.iter().enumerate() {
                        xb[k * od..(k + 1) * od].copy_from_slice(&x[i * od..(i + 1) * od]);
                        yb[k * ad..(k + 1) * ad].copy_from_slice(&data.actions[i * ad..(i + 1) * ad]);
                    }
                    let mut work = actor.work(r);
                    let out = actor.forward(&xb, r, &mut work).to_vec();
                    let mut d = vec![0f32; r * ad];
                    let mut loss = 0.0f64;
                    for k in 0..r * ad {
                        let e = out[k] - yb[k];
                        loss += (e as f64) * (e as f64);
                        d[k] = 2.0 * e / rows as f32;
                    }
                    let mut g = vec![0f32; np];
                    actor.backward(&xb, r, &mut work, &d, &mut g, false);
                    (g, loss)
                })
                .collect();
            let mut grad = vec![0f32; np];
            let mut loss = 0.0;
            for (g, l) in &parts {
                for (a, b) in grad.iter_mut().zip(g) {
                    *a += b;
                }
                loss += l;
            }
            adam.step(&mut policy.actor.params, &grad, lr as f32);
            sum += loss / rows as f64;
            count += 1;
        }
        last = sum / count.max(1) as f64;
    }
    last
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn config_rejects_bad_fields_and_schedules_beta_and_lr() {
        let c = ImitateConfig::default();
        c.validate().unwrap();
        assert_eq!(c.beta(0), 1.0);
        assert_eq!(c.beta(2), 0.25);
        assert_eq!(c.lr(0), c.lr_start);
        assert!((c.lr(c.rounds - 1) - c.lr_end).abs() < 1e-15);
        let e = ImitateConfig { beta_first: 1.5, ..c.clone() }.validate().unwrap_err().to_string();
        assert!(e.contains("imitate.beta_first"), "{e}");
        let e = ImitateConfig { lr_end: f64::NAN, ..c.clone() }.validate().unwrap_err().to_string();
        assert!(e.contains("imitate.lr_end"), "{e}");
        let e = ImitateConfig { sequence_share: -0.1, ..c.clone() }.validate().unwrap_err().to_string();
        assert!(e.contains("imitate.sequence_share"), "{e}");
        let e = ImitateConfig { sequence_waypoints_max: 1, ..c.clone() }.validate().unwrap_err().to_string();
        assert!(e.contains("imitate.sequence_waypoints_max"), "{e}");
    }

    #[test]
    fn a_share_of_the_tasks_are_sequences() {
        let base = eval::RandomTaskConfig::default();
        let c = ImitateConfig { sequence_share: 0.3, sequence_waypoints_max: 4, range_m: 5.0, ..Default::default() };
        let t = c.tasks(&base, 20, 9).unwrap();
        assert_eq!(t.len(), 20);
        let (single, seq): (Vec<_>, Vec<_>) = t.iter().partition(|t| t.waypoints.is_empty());
        assert_eq!((single.len(), seq.len()), (14, 6));
        assert!(seq.iter().all(|t| t.id.starts_with('s') && (1..=3).contains(&t.waypoints.len())));
        // The single goals use the imitation's start range.
        assert!(single.iter().all(|t| (0..3).all(|k| (t.start.position[k] - t.goal.position[k]).abs() <= 5.0)));
        assert_eq!(t, c.tasks(&base, 20, 9).unwrap());
        let none = ImitateConfig { range_m: 5.0, ..Default::default() }.tasks(&base, 20, 9).unwrap();
        assert_eq!(none[..14], t[..14]);
        assert!(none[14..].iter().all(|t| t.waypoints.is_empty()));
    }

    /// A network whose mean action is 0 (hover thrust, no rates) and a default setup.
    fn hovering_policy() -> Arc<GaussianPolicy> {
        let actor = nn::Mlp::new(&[task::OBS_DIM, 8, task::ACT_DIM], nn::Activation::Relu).unwrap();
        Arc::new(GaussianPolicy { actor, log_std: vec![-1.0; 4], obs_norm: nn::RunningNorm::new(task::OBS_DIM, 10.0) })
    }

    /// With β = 1 the expert flies every step (the flight succeeds) and with β = 0 the network does
    /// (it hovers at the start: never arrives); both record one row per control step, labelled with
    /// the expert's action in [−1, 1], and the same seed gives the same data.
    #[test]
    fn the_mixture_flies_by_beta_and_records_every_step_with_the_experts_label() {
        let sim_cfg = sim::SimConfig::default();
        let eval_cfg = eval::EvalConfig::default();
        let pmm_cfg = pmm::PmmConfig::default();
        let mpc_cfg = mpc::MpcConfig::default();
        let nominal = sim_cfg.resolve_vehicle().unwrap();
        let (_, f_max) = nominal.motor_thrust_range_n();
        let setup = Setup {
            sim_cfg: &sim_cfg,
            eval_cfg: &eval_cfg,
            pmm_limits: pmm::Limits::from_config(&pmm_cfg),
            pmm_cfg: &pmm_cfg,
            mpc_cfg: &mpc_cfg,
            mpc_model: eval::mpc_model_for(&nominal, &mpc_cfg.model, sim_cfg.gravity_mps2),
            action_map: task::ActionMap::new(
                &task::ActionConfig::default(),
                4.0 * f_max / nominal.mass_kg,
                sim_cfg.gravity_mps2,
            )
            .unwrap(),
            substeps: 10,
            randomize_dynamics: true,
        };
        let tasks = vec![eval::from_waypoints("t", &[[0.0, 0.0, 0.0], [3.0, -2.0, 1.0]]).unwrap()];
        let p = hovering_policy();
        let (expert, r1) = collect(&tasks, &p, &setup, 1.0, 0.0, 7).unwrap();
        let (net, r0) = collect(&tasks, &p, &setup, 0.0, 0.0, 7).unwrap();
        assert!(r1[0].success, "{:?}", r1[0]);
        assert!(r0[0].arrival_time_s.is_none() && r0[0].final_position_error_m > 3.0, "{:?}", r0[0]);
        let steps = (r1[0].duration_s / 0.01).round() as usize;
        for d in [&expert, &net] {
            assert_eq!(d.rows(), steps);
            assert_eq!(d.obs.len(), steps * task::OBS_DIM);
            assert!(d.actions.iter().all(|a| (-1.0..=1.0).contains(a)));
        }
        // The labels are the expert's commands, not constants: it accelerates hard at some point.
        assert!(expert.actions.chunks(4).any(|a| a[0] > 0.3), "no thrust label above 0.3");
        let (again, _) = collect(&tasks, &p, &setup, 1.0, 0.0, 7).unwrap();
        assert_eq!(again.actions, expert.actions);
        assert_eq!(again.obs, expert.obs);
    }

    #[test]
    fn fit_drives_the_mean_action_to_the_labels() {
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        let mut actor = nn::Mlp::new(&[5, 32, 32, 4], nn::Activation::Relu).unwrap();
        actor.init_orthogonal(2f64.sqrt(), 0.01, &mut rng);
        let mut p = GaussianPolicy { actor, log_std: vec![-1.0; 4], obs_norm: nn::RunningNorm::new(5, 10.0) };
        // Labels: a fixed linear map of the observation, within [−1, 1].
        let n = 2000;
        let mut d = Dataset { obs_dim: 5, ..Dataset::default() };
        for _ in 0..n {
            let o: Vec<f32> = (0..5).map(|_| rng.random_range(-1.0..1.0)).collect();
            let a = [0.5 * o[0], -0.3 * o[1] + 0.2 * o[2], 0.4 * o[3], 0.1 - 0.2 * o[4]];
            d.obs.extend(&o);
            d.actions.extend(a);
        }
        let mut adam = Adam::new(p.actor.params.len());
        let first = fit(&mut p, &d, 1, 100, 3e-3, &mut adam, &mut rng);
        let last = fit(&mut p, &d, 30, 100, 3e-3, &mut adam, &mut rng);
        assert!(last < 0.02 * first && last < 1e-3, "loss {first} → {last}");
        let mut out = [0f32; 4];
        p.act_deterministic(&[0.5, 0.0, 0.0, 0.0, 0.0], &mut out);
        assert!((out[0] - 0.25).abs() < 0.05 && (out[3] - 0.1).abs() < 0.05, "{out:?}");
    }
}
