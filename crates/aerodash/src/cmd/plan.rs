//! `aerodash plan`: minimum-time point-mass trajectories (the `pmm` crate).
//!
//! Batch mode: `aerodash plan --problems IN.json --out OUT.json` (see docs/PMM.md for both
//! formats). Each problem is planned independently; a bad problem gets `"ok": false` and an error
//! naming its field while the rest of the batch runs. An unreadable or malformed file is an error.
//!
//! Single mode: `aerodash plan --waypoints "0,0,0;10,5,0;20,-5,0" [--max-acc-norm A]
//! [--max-vel V] [--csv traj.csv] [--plot traj.png]`. Limits default to the `[pmm]` section.
use crate::Global;
use anyhow::{bail, Context, Result};
use pmm::{Limits, PmmConfig, Trajectory};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Arguments of `aerodash plan`.
#[derive(Debug, clap::Args)]
pub struct PlanArgs {
    /// Batch input JSON (`{"problems": [...]}`); requires --out.
    #[arg(long, value_name = "IN.json", conflicts_with = "waypoints")]
    pub problems: Option<PathBuf>,
    /// Batch output JSON.
    #[arg(long, value_name = "OUT.json", requires = "problems")]
    pub out: Option<PathBuf>,
    /// Single mode: waypoints "x,y,z;x,y,z;..." (m), start and end included; start and end at rest.
    #[arg(long, allow_hyphen_values = true)]
    pub waypoints: Option<String>,
    /// Thrust-acceleration norm limit (m/s²; default: pmm.max_acc_norm_mps2).
    #[arg(long, allow_negative_numbers = true)]
    pub max_acc_norm: Option<f64>,
    /// Per-axis speed limit (m/s; default: pmm.max_vel_mps).
    #[arg(long, allow_negative_numbers = true)]
    pub max_vel: Option<f64>,
    /// Single mode: write t,px,py,pz,vx,vy,vz,ax,ay,az at 1 ms.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Single mode: path views to FILE, speed/acceleration profiles to FILE_profiles.<ext>.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
}

pub fn run(args: PlanArgs, global: &Global) -> Result<()> {
    let cfg = global.config()?;
    cfg.pmm.validate().context("invalid [pmm] configuration")?;
    if let Some(input) = &args.problems {
        let Some(out) = &args.out else { bail!("--problems needs --out") };
        batch(input, out, &cfg.pmm)?;
        cfg.write_resolved_beside(out)?;
        return Ok(());
    }
    let Some(wps) = &args.waypoints else {
        bail!("give either --problems IN.json --out OUT.json or --waypoints \"x,y,z;...\"")
    };
    single(wps, &args, &cfg.pmm)
}

fn batch(input: &Path, out: &Path, cfg: &PmmConfig) -> Result<()> {
    let text =
        std::fs::read_to_string(input).with_context(|| format!("cannot read problem file {}", input.display()))?;
    let results = pmm::problems::plan_batch(&text, cfg).with_context(|| format!("problem file {}", input.display()))?;
    let n_bad = results.iter().filter(|r| !r.ok).count();
    let json = serde_json::json!({ "results": results });
    std::fs::write(out, serde_json::to_string_pretty(&json)?)
        .with_context(|| format!("cannot write {}", out.display()))?;
    eprintln!("planned {} problems ({} failed) -> {}", results.len(), n_bad, out.display());
    for r in results.iter().filter(|r| !r.ok) {
        eprintln!("  problem {}: {}", r.id, r.error.as_deref().unwrap_or(""));
    }
    Ok(())
}

fn parse_waypoints(s: &str) -> Result<Vec<[f64; 3]>> {
    let mut out = Vec::new();
    for (i, part) in s.split(';').filter(|p| !p.trim().is_empty()).enumerate() {
        let nums: Vec<f64> = part
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .with_context(|| format!("invalid `waypoints[{i}]`: `{part}` is not x,y,z"))?;
        if nums.len() != 3 {
            bail!("invalid `waypoints[{i}]`: `{part}` needs 3 components");
        }
        out.push([nums[0], nums[1], nums[2]]);
    }
    Ok(out)
}

fn single(wps: &str, args: &PlanArgs, cfg: &PmmConfig) -> Result<()> {
    let w = parse_waypoints(wps)?;
    let lim = Limits {
        max_acc_norm_mps2: args.max_acc_norm.unwrap_or(cfg.max_acc_norm_mps2),
        max_vel_mps: args.max_vel.unwrap_or(cfg.max_vel_mps),
        g_mps2: cfg.g_mps2,
    };
    let t0 = std::time::Instant::now();
    let tr = pmm::plan(&w, [0.0; 3], [0.0; 3], &lim, cfg).context("planning failed")?;
    let us = t0.elapsed().as_secs_f64() * 1e6;
    println!("total time: {:.6} s  (planned in {:.0} us)", tr.total_time_s(), us);
    for (i, t) in tr.segment_times_s().iter().enumerate() {
        println!("segment {i}: {t:.6} s");
    }
    if let Some(path) = &args.csv {
        write_csv(path, &tr)?;
        println!("wrote {}", path.display());
    }
    if let Some(path) = &args.plot {
        let prof = write_plot(path, &tr, &w, lim.g_mps2)?;
        println!("wrote {} and {}", path.display(), prof.display());
    }
    Ok(())
}

fn samples_1ms(tr: &Trajectory) -> impl Iterator<Item = (f64, pmm::Sample)> + '_ {
    let n = (tr.total_time_s() / 1e-3).round() as usize;
    (0..=n).map(move |k| {
        let t = k as f64 * 1e-3;
        (t, tr.sample(t))
    })
}

fn write_csv(path: &Path, tr: &Trajectory) -> Result<()> {
    let f = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = std::io::BufWriter::new(f);
    writeln!(w, "t,px,py,pz,vx,vy,vz,ax,ay,az")?;
    for (t, s) in samples_1ms(tr) {
        writeln!(
            w,
            "{t:.3},{},{},{},{},{},{},{},{},{}",
            s.p[0], s.p[1], s.p[2], s.v[0], s.v[1], s.v[2], s.a[0], s.a[1], s.a[2]
        )?;
    }
    w.flush()?;
    Ok(())
}

fn write_plot(path: &Path, tr: &Trajectory, wps: &[[f64; 3]], g_mps2: f64) -> Result<PathBuf> {
    let pts: Vec<(f64, pmm::Sample)> = samples_1ms(tr).collect();
    let views = plot::PathPlot {
        title: format!("PMM trajectory, {:.3} s", tr.total_time_s()),
        paths: vec![plot::Path3 { name: "pmm".into(), points: pts.iter().map(|(_, s)| s.p).collect() }],
        markers: wps.to_vec(),
    };
    plot::path_views(path, &views).with_context(|| format!("cannot draw {}", path.display()))?;
    let norm = |v: &[f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let speed = plot::LineChart {
        title: "speed".into(),
        x_label: "t (s)".into(),
        y_label: "|v| (m/s)".into(),
        series: vec![plot::Series::new("speed", pts.iter().map(|(t, s)| (*t, norm(&s.v))).collect())],
    };
    let acc = plot::LineChart {
        title: "acceleration norm".into(),
        x_label: "t (s)".into(),
        y_label: "m/s^2".into(),
        series: vec![
            plot::Series::new("|a|", pts.iter().map(|(t, s)| (*t, norm(&s.a))).collect()),
            plot::Series::new(
                "thrust |a - g|",
                pts.iter().map(|(t, s)| (*t, norm(&[s.a[0], s.a[1], s.a[2] + g_mps2]))).collect(),
            ),
        ],
    };
    let stem = path.file_stem().and_then(|s| s.to_str()).unwrap_or("traj");
    let ext = path.extension().and_then(|s| s.to_str()).unwrap_or("png");
    let prof = path.with_file_name(format!("{stem}_profiles.{ext}"));
    plot::line_chart_grid(&prof, &[speed, acc], 1).with_context(|| format!("cannot draw {}", prof.display()))?;
    Ok(prof)
}
