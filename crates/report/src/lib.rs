//! The report of `aerodash report`: the paper's experiments, reproduced side by side from
//! Aerodash's own runs, as one Markdown report with figures (`DIR/README.md`, PNG, optionally SVG)
//! and every number in `DIR/report.json`.
//!
//! Sections (definitions of arrival, success, time ratio: docs/EVALUATION.md):
//! - Table 2: the paper shapes flown by the policy, by PMM+NMPC, and by PMM+NMPC with the PMM
//!   velocity limit lowered to the policy's top speed on that shape; the PMM time and the
//!   policy/PMM time ratio; the paper's own numbers beside Aerodash's, marked as theirs.
//! - Fig. 4: speed over time per shape; Fig. 5–6: the paths (top, side and 3-D views).
//! - Fig. 2–3: the curriculum ablation from two training runs' `metrics.csv`, and rollouts of
//!   each run's policy from random starts.
//! - Generalisation: random tasks, nominal and randomised dynamics, policy and NMPC.
//! - Robustness: the vehicle differs from the nominal one ([`eval::Perturbation`]).
//!
//! Every flight is flown by the library code `aerodash fly` and `aerodash eval` use
//! ([`eval::fly`], [`eval::evaluate`], [`eval::evaluate_perturbed`]) with the controllers
//! [`setup::controller_factory`] builds, all from one resolved config, written beside the report.
//! Every number is simulated, so the report (README.md, report.json) is the same for the same seed
//! whatever the size of the rayon pool — except the command line it quotes.
//!
//! Layout: [`write_report`] runs everything from a [`ReportOptions`]; the flights are in
//! `experiments`, the training runs of the ablation in `runs`, the Markdown sections in
//! `markdown` and the figure files in `figures`.

#![forbid(unsafe_code)]

mod experiments;
mod figures;
mod markdown;
mod runs;

pub use experiments::{GenRow, RobustRow, ShapeRow};

use experiments::Controllers;
use figures::Figures;
use setup::{Config, ControllerChoice, ControllerKind, LoadedPolicy, SetupError};
use std::fmt;
use std::path::{Path, PathBuf};

/// Errors of writing a report; each keeps its cause as its source.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// An option is invalid (the message names the command-line flag).
    #[error("{0}")]
    Invalid(String),
    /// A config could not be resolved or a controller could not be built.
    #[error("{context}")]
    Setup {
        /// What was being set up.
        context: String,
        /// Why it failed.
        #[source]
        source: Box<SetupError>,
    },
    /// A flight, a plan or an input file of the evaluation failed.
    #[error("{context}")]
    Eval {
        /// What was being done.
        context: String,
        /// Why it failed.
        #[source]
        source: Box<eval::EvalError>,
    },
    /// The simulator rejected the configured vehicle.
    #[error("[sim] vehicle")]
    Sim(#[source] sim::SimError),
    /// A figure could not be drawn.
    #[error("figure {file}")]
    Plot {
        /// The figure's file name.
        file: String,
        /// Why.
        #[source]
        source: plot::PlotError,
    },
    /// A file or directory could not be read, created or written.
    #[error("{context} {}", path.display())]
    Io {
        /// What was being done (`cannot write`, ...).
        context: &'static str,
        /// The file or directory.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// report.json could not be serialised.
    #[error("cannot serialise report.json")]
    Json(#[source] serde_json::Error),
}

impl ReportError {
    fn setup(context: impl Into<String>) -> impl FnOnce(SetupError) -> Self {
        let context = context.into();
        move |source| ReportError::Setup { context, source: Box::new(source) }
    }

    fn eval(context: impl Into<String>) -> impl FnOnce(eval::EvalError) -> Self {
        let context = context.into();
        move |source| ReportError::Eval { context, source: Box::new(source) }
    }
}

/// What to report on and how much to fly; the command line's options.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportOptions {
    /// Policy directory (policy.safetensors + config.resolved.toml) or a policy.safetensors file.
    pub policy: PathBuf,
    /// Training run directory trained without the curriculum (its metrics.csv) for Fig. 2–3.
    pub ablation: Option<PathBuf>,
    /// Training run directory with the curriculum (its metrics.csv); `None`: the policy directory.
    pub main_run: Option<PathBuf>,
    /// Output directory (README.md, figures, report.json, config.resolved.toml).
    pub out: PathBuf,
    /// Tiny run for smoke tests: the defaults of the sizes below become 2, 1, 3 and 3 m.
    pub quick: bool,
    /// Random tasks of the generalisation section [default: 1000; 2 with `quick`].
    pub tasks: Option<usize>,
    /// Random tasks per robustness case flown by the policy (the first N of the random tasks)
    /// [default: 1000; 1 with `quick`].
    pub robust_tasks: Option<usize>,
    /// Random tasks per robustness case flown by the NMPC (the first N; its solves make it ~50×
    /// slower than the policy) [default: 200; 1 with `quick`].
    pub robust_nmpc_tasks: Option<usize>,
    /// Rollouts per policy in Fig. 3 [default: 100; 3 with `quick`].
    pub rollouts: Option<usize>,
    /// Half-range per axis of the random starts [m] [default: 20; 3 with `quick`].
    pub range_m: Option<f64>,
    /// Seed of the random tasks and randomised vehicles.
    pub seed: u64,
    /// Scenario file ({"scenarios": [{"id", "waypoints"}]}); `None`: the paper's shapes.
    pub scenarios: Option<PathBuf>,
    /// Also write every figure as SVG.
    pub svg: bool,
    /// The config file given instead of each policy's training config (`--config`).
    pub config_file: Option<PathBuf>,
    /// `key.path=value` overrides on top of each policy's config (`--set`).
    pub sets: Vec<String>,
    /// The command line that regenerates the report, quoted in it ([`command_line`]).
    pub command_line: String,
}

/// Sizes of the random-task sections, after defaults.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sizes {
    /// Random tasks of the generalisation section.
    pub gen_tasks: usize,
    /// Random tasks per robustness case, policy.
    pub robust_tasks: usize,
    /// Random tasks per robustness case, NMPC.
    pub robust_nmpc_tasks: usize,
    /// Rollouts per policy in Fig. 3.
    pub rollouts: usize,
    /// Half-range per axis of the random starts [m].
    pub range_m: f64,
}

impl Sizes {
    /// The random-task distribution of the generalisation and robustness sections: the config's
    /// `[eval.random]` (by default the full task: goal poses, moving starts) with the start range
    /// `range_m`.
    pub fn distribution(&self, cfg: &Config) -> eval::RandomTaskConfig {
        eval::RandomTaskConfig { start_range_m: self.range_m, ..cfg.eval.random.clone() }
    }
}

impl ReportOptions {
    /// Checks the options that need no flight (the policy exists, the sizes are positive) and
    /// returns the sizes with their defaults.
    pub fn sizes(&self) -> Result<Sizes, ReportError> {
        if !self.policy.exists() {
            return Err(ReportError::Invalid(format!("--policy {}: no such file or directory", self.policy.display())));
        }
        let q = self.quick;
        let s = Sizes {
            gen_tasks: self.tasks.unwrap_or(if q { 2 } else { 1000 }),
            robust_tasks: self.robust_tasks.unwrap_or(if q { 1 } else { 1000 }),
            robust_nmpc_tasks: self.robust_nmpc_tasks.unwrap_or(if q { 1 } else { 200 }),
            rollouts: self.rollouts.unwrap_or(if q { 3 } else { 100 }),
            range_m: self.range_m.unwrap_or(if q { 3.0 } else { 20.0 }),
        };
        let invalid = |m: &str| Err(ReportError::Invalid(m.to_string()));
        if s.gen_tasks == 0 {
            return invalid("--tasks needs at least one task");
        }
        if s.robust_tasks == 0 {
            return invalid("--robust-tasks needs at least one task");
        }
        if s.robust_nmpc_tasks == 0 {
            return invalid("--robust-nmpc-tasks needs at least one task");
        }
        if s.rollouts == 0 {
            return invalid("--rollouts needs at least one rollout");
        }
        if !(s.range_m.is_finite() && s.range_m >= 0.0) {
            return Err(ReportError::Invalid(format!(
                "--range must be a finite distance ≥ 0 in metres, got {}",
                s.range_m
            )));
        }
        Ok(s)
    }

    /// The config the policy at `path` flies under: `config_file`, else its training config,
    /// with `sets` on top ([`setup::policy_config`]).
    pub fn policy_config(&self, path: &Path) -> Result<Config, SetupError> {
        setup::policy_config(path, self.config_file.as_deref(), &self.sets)
    }
}

/// What a report found, for a summary on the terminal (its [`fmt::Display`]: one line per shape
/// and per generalisation row).
#[derive(Debug, Clone)]
pub struct ReportSummary {
    /// The README.md written.
    pub readme: PathBuf,
    /// Table 2's rows.
    pub shapes: Vec<ShapeRow>,
    /// The generalisation table's rows.
    pub generalisation: Vec<GenRow>,
    /// The robustness table's rows.
    pub robustness: Vec<RobustRow>,
}

impl fmt::Display for ReportSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use markdown::f3;
        for r in &self.shapes {
            writeln!(
                f,
                "{:<12} pmm {:.3} s | policy {} s, top {:.1} m/s | nmpc {} s, top {:.1} m/s | nmpc reduced ({:.1} m/s) {} s",
                r.id,
                r.pmm_time_s,
                f3(r.policy.arrival_time_s),
                r.policy.max_speed_mps,
                f3(r.nmpc.arrival_time_s),
                r.nmpc.max_speed_mps,
                r.reduced_vel_limit_mps,
                f3(r.nmpc_reduced.arrival_time_s)
            )?;
        }
        for g in &self.generalisation {
            writeln!(
                f,
                "{:<6} {:<10} success {:.1} %, time ratio median {}",
                g.controller,
                if g.randomized_dynamics { "randomised" } else { "nominal" },
                100.0 * g.summary.success_rate,
                f3(g.summary.median_time_ratio)
            )?;
        }
        Ok(())
    }
}

/// The command line `aerodash ARGS…`, each argument quoted for a POSIX shell where it needs it.
pub fn command_line(args: impl IntoIterator<Item = String>) -> String {
    let quote = |a: &str| {
        if !a.is_empty() && a.chars().all(|c| c.is_ascii_alphanumeric() || "-_./=,:+@".contains(c)) {
            a.to_string()
        } else {
            format!("'{}'", a.replace('\'', "'\\''"))
        }
    };
    std::iter::once("aerodash".to_string()).chain(args.into_iter().map(|a| quote(&a))).collect::<Vec<_>>().join(" ")
}

/// Simulator steps per control step and a factory of the policy at `path` flying under `cfg`.
fn policy_factory(path: &Path, cfg: &Config) -> Result<(usize, setup::Factory), SetupError> {
    if !path.exists() {
        return Err(SetupError::NoPolicy(path.to_path_buf()));
    }
    let lp = LoadedPolicy::with_config(path, cfg.clone())?;
    let choice =
        ControllerChoice { kind: ControllerKind::Policy, policy: Some(path.to_path_buf()), pmm_max_vel_mps: None };
    setup::controller_factory(cfg, &choice, Some(&lp))
}

/// Simulator steps per control step and a factory of the NMPC (PMM velocity limit `pmm_max_vel_mps`
/// when given).
fn nmpc_factory(cfg: &Config, pmm_max_vel_mps: Option<f64>) -> Result<(usize, setup::Factory), SetupError> {
    let choice = ControllerChoice { kind: ControllerKind::Nmpc, policy: None, pmm_max_vel_mps };
    setup::controller_factory(cfg, &choice, None)
}

/// [`write_report_with_progress`] without progress messages.
pub fn write_report(opts: &ReportOptions, cfg: &Config) -> Result<ReportSummary, ReportError> {
    write_report_with_progress(opts, cfg, &mut |_| {})
}

/// Flies every experiment of the report with `cfg` (the policy's resolved config,
/// [`ReportOptions::policy_config`]) and writes `opts.out`: README.md, report.json,
/// config.resolved.toml and the figures. `progress` hears of each finished stage ("rollouts
/// done", ...). Bad options and unreadable inputs are refused before anything is flown or written.
pub fn write_report_with_progress(
    opts: &ReportOptions,
    cfg: &Config,
    progress: &mut dyn FnMut(&str),
) -> Result<ReportSummary, ReportError> {
    let sizes = opts.sizes()?;

    // Training runs: an explicit --main-run or --ablation must be readable; the default main run
    // (the policy directory) may lack metrics.csv.
    let policy_dir = if opts.policy.is_dir() {
        opts.policy.clone()
    } else {
        opts.policy.parent().map(Path::to_path_buf).unwrap_or_default()
    };
    let main_run = match &opts.main_run {
        Some(d) => Some(runs::read_run(d, "--main-run")?),
        None => runs::read_run(&policy_dir, "--policy").ok(),
    };
    let ablation = opts.ablation.as_deref().map(|d| runs::read_run(d, "--ablation")).transpose()?;

    let (shapes, shapes_source) =
        eval::load_scenarios(opts.scenarios.as_deref()).map_err(ReportError::eval("--scenarios".to_string()))?;
    if shapes.is_empty() {
        return Err(ReportError::Invalid(format!("--scenarios {shapes_source}: no scenarios")));
    }

    let policy_context = format!("--policy {}: cannot load the policy", opts.policy.display());
    let policy = policy_factory(&opts.policy, cfg).map_err(ReportError::setup(policy_context))?;
    let nmpc = nmpc_factory(cfg, None).map_err(ReportError::setup("the NMPC"))?;
    let ctl = Controllers { policy: (policy.0, &policy.1), nmpc: (nmpc.0, &nmpc.1) };
    std::fs::create_dir_all(&opts.out).map_err(|source| ReportError::Io {
        context: "--out: cannot create",
        path: opts.out.clone(),
        source,
    })?;
    cfg.write_resolved(&opts.out).map_err(ReportError::setup("--out"))?;
    let figs = Figures { dir: opts.out.clone(), svg: opts.svg };

    // --- Fig. 3 first (policy flights are cheap, and a broken ablation policy fails early):
    // rollouts of the policy and, if the ablation run has one, of its policy.
    let main_rollouts =
        experiments::rollouts(cfg, &opts.policy, &sizes, opts.seed, &format!("--policy {}", opts.policy.display()))?;
    let abl_rollouts = match &ablation {
        Some(a) if a.dir.join("policy.safetensors").is_file() => {
            let context = "--ablation: its policy";
            let acfg = opts.policy_config(&a.dir).map_err(ReportError::setup(context))?;
            Some(experiments::rollouts(&acfg, &a.dir, &sizes, opts.seed, context)?)
        }
        _ => None,
    };
    progress("rollouts done");

    // --- Table 2, Fig. 4–6: the paper shapes.
    let (rows, logs) = experiments::fly_shapes(&shapes, cfg, &ctl)?;
    progress("paper shapes flown");

    // --- Generalisation and robustness: random tasks.
    let distribution = sizes.distribution(cfg);
    let n_random = sizes.gen_tasks.max(sizes.robust_tasks).max(sizes.robust_nmpc_tasks);
    let all_tasks = distribution.draw(n_random, opts.seed).map_err(ReportError::eval("[eval.random]".to_string()))?;
    let gen = experiments::generalisation(&all_tasks[..sizes.gen_tasks], cfg, &ctl, opts.seed)?;
    progress("generalisation done");
    let robust = experiments::robustness(
        (&all_tasks[..sizes.robust_tasks], &all_tasks[..sizes.robust_nmpc_tasks]),
        cfg,
        &ctl,
        &gen,
        opts.seed,
    )?;
    progress("robustness done");

    // --- Figures and the report.
    let command = opts.command_line.as_str();
    let mut md = String::new();
    markdown::write_header(&mut md, command, opts, cfg, &sizes);
    markdown::write_table2(&mut md, &rows, &cfg.eval, command);
    markdown::write_speed_and_paths(&mut md, &figs, &rows, &logs, &shapes, command)?;
    markdown::write_ablation(&mut md, &figs, main_run.as_ref(), ablation.as_ref(), command)?;
    markdown::write_rollouts(
        &mut md,
        &figs,
        &main_rollouts,
        abl_rollouts.as_ref(),
        ablation.is_some(),
        &sizes,
        command,
    )?;
    markdown::write_generalisation(&mut md, &figs, &gen, &all_tasks[..sizes.gen_tasks], &sizes, opts.seed, command)?;
    markdown::write_robustness(&mut md, &robust, &sizes, command);
    let readme = opts.out.join("README.md");
    std::fs::write(&readme, md).map_err(|source| ReportError::Io {
        context: "cannot write",
        path: readme.clone(),
        source,
    })?;
    let doc = serde_json::json!({
        "seed": opts.seed,
        "random_tasks": sizes.gen_tasks,
        "robust_tasks": sizes.robust_tasks,
        "robust_nmpc_tasks": sizes.robust_nmpc_tasks,
        "distribution": distribution,
        "range_m": sizes.range_m,
        "shapes": rows,
        "generalisation": gen,
        "robustness": robust,
    });
    let json_path = opts.out.join("report.json");
    let text = serde_json::to_string_pretty(&doc).map_err(ReportError::Json)?;
    std::fs::write(&json_path, text).map_err(|source| ReportError::Io {
        context: "cannot write",
        path: json_path.clone(),
        source,
    })?;
    Ok(ReportSummary { readme, shapes: rows, generalisation: gen, robustness: robust })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn opts() -> ReportOptions {
        ReportOptions {
            policy: PathBuf::from("."),
            ablation: None,
            main_run: None,
            out: PathBuf::from("out"),
            quick: true,
            tasks: None,
            robust_tasks: None,
            robust_nmpc_tasks: None,
            rollouts: None,
            range_m: None,
            seed: 1,
            scenarios: None,
            svg: false,
            config_file: None,
            sets: Vec::new(),
            command_line: String::new(),
        }
    }

    #[test]
    fn sizes_take_the_quick_defaults_and_refuse_empty_sections() {
        let s = opts().sizes().unwrap();
        assert_eq!(s, Sizes { gen_tasks: 2, robust_tasks: 1, robust_nmpc_tasks: 1, rollouts: 3, range_m: 3.0 });
        let full = ReportOptions { quick: false, ..opts() }.sizes().unwrap();
        assert_eq!(
            full,
            Sizes { gen_tasks: 1000, robust_tasks: 1000, robust_nmpc_tasks: 200, rollouts: 100, range_m: 20.0 }
        );
        for (o, flag) in [
            (ReportOptions { tasks: Some(0), ..opts() }, "--tasks"),
            (ReportOptions { robust_tasks: Some(0), ..opts() }, "--robust-tasks"),
            (ReportOptions { robust_nmpc_tasks: Some(0), ..opts() }, "--robust-nmpc-tasks"),
            (ReportOptions { rollouts: Some(0), ..opts() }, "--rollouts"),
            (ReportOptions { range_m: Some(f64::NAN), ..opts() }, "--range"),
            (ReportOptions { policy: PathBuf::from("/no/such/policy"), ..opts() }, "--policy /no/such/policy"),
        ] {
            let e = o.sizes().unwrap_err().to_string();
            assert!(e.starts_with(flag), "{e}");
        }
    }

    #[test]
    fn command_line_quotes_what_a_shell_would_split() {
        let c = command_line(["report".to_string(), "--out".into(), "my dir".into(), "it's".into()]);
        assert_eq!(c, "aerodash report --out 'my dir' 'it'\\''s'");
    }
}
