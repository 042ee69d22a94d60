//! `aerodash bench [SECTION...] [--json]`: throughput figures.
//!
//! Each section lives in its own module and returns a list of [`Figure`]s measured on this machine
//! (medians over repetitions). Without `--json` the figures are printed for people; with it, stdout
//! holds one JSON object mapping each key to its value (plus `threads`), and progress goes to stderr.

mod env;
mod mpc;
mod pmm;
mod policy;
mod ppo;
mod sim;
mod train;

use crate::Global;
use anyhow::Result;

/// One measured figure.
#[derive(Debug, Clone)]
pub struct Figure {
    /// JSON key, e.g. `sim_steps_per_s`.
    pub key: String,
    /// The measured value.
    pub value: f64,
    /// Unit, for people.
    pub unit: &'static str,
    /// What was measured, for people.
    pub what: String,
}

impl Figure {
    pub fn new(key: impl Into<String>, value: f64, unit: &'static str, what: impl Into<String>) -> Self {
        Self { key: key.into(), value, unit, what: what.into() }
    }
}

/// The sections `aerodash bench` knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Section {
    Sim,
    Pmm,
    Ppo,
    Mpc,
    Env,
    Policy,
    Train,
}

/// Arguments of `aerodash bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Sections to run (default: all but `train`, which takes about a minute).
    #[arg(value_enum)]
    pub sections: Vec<Section>,
    /// Print one JSON object on stdout instead of text.
    #[arg(long)]
    pub json: bool,
    /// Shorter runs (fewer repetitions), for smoke tests.
    #[arg(long)]
    pub quick: bool,
}

/// Median of a sample (sorts in place). NaN-free input assumed; empty gives NaN.
pub fn median(xs: &mut [f64]) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    xs.sort_by(|a, b| a.total_cmp(b));
    let n = xs.len();
    if n % 2 == 1 {
        xs[n / 2]
    } else {
        0.5 * (xs[n / 2 - 1] + xs[n / 2])
    }
}

pub fn run(args: BenchArgs, global: &Global) -> Result<()> {
    let cfg = global.config()?;
    let sections = if args.sections.is_empty() {
        vec![Section::Sim, Section::Pmm, Section::Ppo, Section::Env, Section::Mpc, Section::Policy]
    } else {
        args.sections.clone()
    };
    let mut figures = Vec::new();
    for s in sections {
        eprintln!("bench: {s:?} ...");
        let f = match s {
            Section::Sim => sim::run(&cfg, args.quick)?,
            Section::Pmm => pmm::run(&cfg, args.quick)?,
            Section::Ppo => ppo::run(&cfg, args.quick)?,
            Section::Mpc => mpc::run(&cfg, args.quick)?,
            Section::Env => env::run(&cfg, args.quick)?,
            Section::Policy => policy::run(&cfg, args.quick)?,
            Section::Train => train::run(global, args.quick)?,
        };
        if !args.json {
            for x in &f {
                println!("{:<34} {:>14.4} {:<12} {}", x.key, x.value, x.unit, x.what);
            }
        }
        figures.extend(f);
    }
    if args.json {
        let mut obj = serde_json::Map::new();
        obj.insert("threads".into(), serde_json::json!(rayon::current_num_threads()));
        for x in figures {
            obj.insert(x.key, serde_json::json!(x.value));
        }
        println!("{}", serde_json::Value::Object(obj));
    }
    Ok(())
}
