//! What `aerodash train` shows and draws as a run goes: a progress bar on a terminal (one line per
//! iteration otherwise) and `curves.png`, both driven by [`ppo::TrainObserver`].
use indicatif::{ProgressBar, ProgressStyle};
use ppo::{IterationRecord, TrainObserver, METRIC_COLUMNS};
use std::io::IsTerminal;
use std::path::Path;

/// The learning-curve figure's file name inside a run directory.
pub const PLOT_FILE: &str = "curves.png";

/// Redraws `run_dir/curves.png` from `run_dir/metrics.csv` (nothing when there is no metrics file
/// yet; a drawing failure, e.g. nothing finite yet, is ignored so that it never stops training).
pub fn plot_curves(run_dir: &Path) {
    let path = run_dir.join(ppo::run_dir::METRICS_FILE);
    let Ok(text) = std::fs::read_to_string(&path) else { return };
    let mut lines = text.lines();
    let Some(header) = lines.next() else { return };
    let cols: Vec<&str> = header.split(',').collect();
    let rows: Vec<Vec<f64>> = lines.map(|l| l.split(',').map(|v| v.parse().unwrap_or(f64::NAN)).collect()).collect();
    let col = |name: &str| cols.iter().position(|c| *c == name);
    let Some(xi) = col("env_steps") else { return };
    let series = |name: &str| {
        let i = col(name)?;
        Some(plot::Series::new(name, rows.iter().filter(|r| r.len() > i).map(|r| (r[xi], r[i])).collect()))
    };
    let chart = |title: &str, names: &[&str]| plot::LineChart {
        title: title.into(),
        x_label: "env steps".into(),
        y_label: String::new(),
        series: names.iter().filter_map(|n| series(n)).collect(),
    };
    let mut charts = vec![
        chart("episode return", &["ep_return_mean"]),
        chart("episode length (steps)", &["ep_length_mean"]),
        chart("losses", &["policy_loss", "value_loss"]),
        chart("approx KL, clip fraction", &["approx_kl", "clip_fraction"]),
        chart("explained variance", &["explained_variance"]),
        chart("entropy (nats)", &["entropy"]),
        chart("learning rate", &["learning_rate"]),
        chart("samples per second", &["sps"]),
    ];
    for name in cols.iter().skip(METRIC_COLUMNS.len()) {
        charts.push(chart(name, &[name]));
    }
    // A plot failure (e.g. nothing finite yet) must not stop training.
    let _ = plot::line_chart_grid(&run_dir.join(PLOT_FILE), &charts, 4);
}

/// One progress line: steps, SPS, return, length, the environment's `stage` metric if it reports
/// one, ETA.
pub fn progress_line(rec: &IterationRecord, total_env_steps: u64) -> String {
    let stage = rec
        .env_metrics
        .iter()
        .find(|(n, _)| n.contains("stage"))
        .map(|(_, v)| format!("  stage {v}"))
        .unwrap_or_default();
    let eta_s = (total_env_steps as f64 - rec.env_steps as f64).max(0.0) / rec.sps.max(1e-9);
    format!(
        "iter {:>5}  steps {:>12}/{}  SPS {:>8.0}  return {:>9.3}  len {:>6.1}{}  ETA {:.0} s",
        rec.iteration, rec.env_steps, total_env_steps, rec.sps, rec.ep_return_mean, rec.ep_length_mean, stage, eta_s
    )
}

/// The observer of `aerodash train`: progress display and the periodic redraw of `curves.png`
/// (every `plot_every_iters` iterations, 0 = only at the end, and at the end of a run that
/// trained).
pub struct TrainProgress {
    quiet: bool,
    plot_every_iters: u64,
    total_env_steps: u64,
    bar: Option<ProgressBar>,
    rest_point: Option<RestPointLog>,
}

/// The rest point of every snapshot of a quadrotor run, appended to `rest_point.csv`.
struct RestPointLog {
    cfg: setup::Config,
    snapshot_every_iters: u64,
}

/// Header of `rest_point.csv`.
pub const REST_POINT_CSV_HEADER: &str =
    "env_steps,offset_x_goal_m,offset_y_goal_m,offset_z_goal_m,offset_m,heading_offset_rad,speed_mps";

impl RestPointLog {
    /// Appends the rest point of the snapshot written at `env_steps`, if there is one.
    fn record(&self, run_dir: &Path, iteration: u64, env_steps: u64) -> anyhow::Result<()> {
        use std::io::Write;
        if self.snapshot_every_iters == 0 || !iteration.is_multiple_of(self.snapshot_every_iters) {
            return Ok(());
        }
        let snap = run_dir.join("snapshots").join(format!("policy_{env_steps:012}.safetensors"));
        if !snap.is_file() {
            return Ok(());
        }
        let r = setup::rest_point(&self.cfg, &snap)?;
        let path = run_dir.join("rest_point.csv");
        let mut text = String::new();
        if !path.exists() {
            text.push_str(REST_POINT_CSV_HEADER);
            text.push('\n');
        }
        let o = r.offset_goal_m;
        text.push_str(&format!(
            "{env_steps},{},{},{},{},{},{}\n",
            o[0], o[1], o[2], r.offset_m, r.heading_offset_rad, r.speed_mps
        ));
        std::fs::OpenOptions::new().create(true).append(true).open(&path)?.write_all(text.as_bytes())?;
        Ok(())
    }
}

impl TrainProgress {
    /// Shows progress unless `quiet` (a bar on a terminal, else a line per iteration on stderr).
    pub fn new(quiet: bool, plot_every_iters: u64) -> Self {
        Self { quiet, plot_every_iters, total_env_steps: 0, bar: None, rest_point: None }
    }

    /// Also logs the rest point of every snapshot (`setup::rest_point`, the policy's hover at
    /// the goal) to `rest_point.csv` in the run directory: for quadrotor runs with snapshots.
    pub fn with_rest_point(mut self, cfg: &setup::Config) -> Self {
        if cfg.train.env == "quadrotor" && cfg.ppo.snapshot_every_iters > 0 {
            self.rest_point =
                Some(RestPointLog { cfg: cfg.clone(), snapshot_every_iters: cfg.ppo.snapshot_every_iters });
        }
        self
    }
}

impl TrainObserver for TrainProgress {
    fn on_start(&mut self, env_steps: u64, total_env_steps: u64) {
        self.total_env_steps = total_env_steps;
        if std::io::stderr().is_terminal() && !self.quiet {
            let pb = ProgressBar::new(total_env_steps);
            pb.set_style(
                ProgressStyle::with_template("{bar:30.cyan/blue} {human_pos}/{human_len} steps  {msg}  ETA {eta}")
                    .expect("valid template"),
            );
            pb.set_position(env_steps);
            self.bar = Some(pb);
        }
    }

    fn on_iteration(&mut self, rec: &IterationRecord, run_dir: &Path) {
        let line = progress_line(rec, self.total_env_steps);
        match &self.bar {
            Some(pb) => {
                pb.set_position(rec.env_steps);
                pb.set_message(line);
            }
            None if !self.quiet => eprintln!("{line}"),
            None => {}
        }
        if self.plot_every_iters > 0 && rec.iteration.is_multiple_of(self.plot_every_iters) {
            plot_curves(run_dir);
        }
        if let Some(log) = &self.rest_point {
            // A failed measurement is reported and training goes on.
            if let Err(e) = log.record(run_dir, rec.iteration, rec.env_steps) {
                eprintln!("warning: rest point of the snapshot at {} steps: {e:#}", rec.env_steps);
            }
        }
    }

    fn on_finish(&mut self, run_dir: &Path, trained: bool) {
        if let Some(pb) = self.bar.take() {
            pb.finish();
        }
        if trained {
            plot_curves(run_dir);
        }
    }
}
