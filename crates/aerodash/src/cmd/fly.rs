//! `aerodash fly`: one flight in the simulator with a chosen controller; prints its figures and
//! optionally writes the flown state with the reference (CSV) and a plot.

use super::common::{factory, resolve_config, ControllerArgs};
use crate::Global;
use anyhow::{bail, Context, Result};
use std::path::PathBuf;

/// Arguments of `aerodash fly`.
#[derive(Debug, clap::Args)]
pub struct FlyArgs {
    #[command(flatten)]
    pub ctl: ControllerArgs,
    /// The flight's points "x,y,z;x,y,z;..." in metres: start first, goal last.
    #[arg(long, value_name = "POINTS", conflicts_with = "scenario", allow_hyphen_values = true)]
    pub waypoints: Option<String>,
    /// A scenario id: one of the paper's shapes (line, zigzag, semicircle), or one of --scenarios.
    #[arg(long, value_name = "ID")]
    pub scenario: Option<String>,
    /// Scenario file ({"scenarios": [{"id", "waypoints"}]}); default: the paper's shapes
    /// (data/scenarios/paper_shapes.json, built in).
    #[arg(long, value_name = "FILE")]
    pub scenarios: Option<PathBuf>,
    /// Start heading (twist about world z from world x) [rad]; default 0.
    #[arg(long, value_name = "RAD", default_value_t = 0.0, allow_hyphen_values = true)]
    pub start_heading: f64,
    /// Goal heading [rad]: the heading to hover at, at the last point; default 0.
    #[arg(long, value_name = "RAD", default_value_t = 0.0, allow_hyphen_values = true)]
    pub goal_heading: f64,
    /// Start velocity "vx,vy,vz" [m/s, world frame]; default at rest.
    #[arg(long, value_name = "V", allow_hyphen_values = true)]
    pub start_velocity: Option<String>,
    /// Fly a vehicle sampled from sim.randomization instead of the nominal one.
    #[arg(long)]
    pub randomize_dynamics: bool,
    /// Seed of the randomised vehicle.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// CSV of the flight (state, reference, command) at the control rate; the resolved config goes
    /// beside it as `STEM.config.resolved.toml`.
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Plot of the flight (.png or .svg): path against the reference, speed over time.
    #[arg(long, value_name = "FILE")]
    pub plot: Option<PathBuf>,
    /// Also fly the same task with the NMPC tracking the PMM trajectory (same vehicle), print its
    /// arrival time and the ratio of the two, and draw both flights on `--plot`.
    #[arg(long)]
    pub compare_nmpc: bool,
}

/// "a,b,c" as three numbers: `Err` if a part is not a number, `Ok(None)` if there are not three
/// or one is not finite.
fn parse_triple(text: &str) -> Result<Option<[f64; 3]>, std::num::ParseFloatError> {
    let v: Vec<f64> = text.split(',').map(|x| x.trim().parse::<f64>()).collect::<Result<_, _>>()?;
    Ok((v.len() == 3 && v.iter().all(|x| x.is_finite())).then(|| [v[0], v[1], v[2]]))
}

/// Parses "x,y,z;x,y,z;..." into points.
pub fn parse_points(s: &str) -> Result<Vec<[f64; 3]>> {
    let mut out = Vec::new();
    for (i, part) in s.split(';').map(str::trim).filter(|p| !p.is_empty()).enumerate() {
        let p = parse_triple(part).with_context(|| format!("--waypoints: point {i} `{part}` is not three numbers"))?;
        let Some(p) = p else {
            bail!("--waypoints: point {i} `{part}` must be three finite numbers x,y,z");
        };
        out.push(p);
    }
    if out.len() < 2 {
        bail!("--waypoints needs at least a start and a goal, e.g. \"0,0,0;10,0,0\"");
    }
    Ok(out)
}

pub fn run(args: FlyArgs, global: &Global) -> Result<()> {
    let cfg = resolve_config(global, &args.ctl)?;
    if !args.start_heading.is_finite() {
        bail!("--start-heading must be a finite number of radians, got {}", args.start_heading);
    }
    if !args.goal_heading.is_finite() {
        bail!("--goal-heading must be a finite number of radians, got {}", args.goal_heading);
    }
    let start_velocity = match &args.start_velocity {
        None => [0.0; 3],
        Some(text) => parse_triple(text)
            .with_context(|| format!("--start-velocity `{text}` is not three numbers vx,vy,vz"))?
            .with_context(|| format!("--start-velocity `{text}` must be three finite numbers vx,vy,vz in m/s"))?,
    };
    let mut task = match (&args.waypoints, &args.scenario) {
        (Some(w), _) => eval::from_waypoints("flight", &parse_points(w)?)?,
        (None, Some(id)) => {
            let (all, source) = super::common::scenarios(args.scenarios.as_deref())?;
            let ids: Vec<String> = all.iter().map(|t| t.id.clone()).collect();
            all.into_iter()
                .find(|t| &t.id == id)
                .with_context(|| format!("--scenario `{id}` is not in {source} (it has {ids:?})"))?
        }
        (None, None) => bail!("give --waypoints \"x,y,z;...\" or --scenario ID"),
    };
    task.start.heading = args.start_heading;
    task.goal.heading = args.goal_heading;
    task.start.velocity = start_velocity;
    let speed = start_velocity.iter().map(|v| v * v).sum::<f64>().sqrt();
    eval::check_stoppable(
        "--start-velocity",
        &task.id,
        speed,
        &pmm::Limits::from_config(&cfg.pmm),
        cfg.eval.bounds_margin_m,
    )?;
    let (substeps, make) = factory(&cfg, &args.ctl)?;
    let vehicle = super::common::flight_vehicle(&cfg, args.randomize_dynamics, args.seed)?;
    let limits = pmm::Limits::from_config(&cfg.pmm);
    let pmm_time_s = eval::pmm_time(&task, &limits, &cfg.pmm)?;
    let mut controller = make()?;
    let setup = eval::FlightSetup { vehicle, sim_cfg: &cfg.sim, eval_cfg: &cfg.eval, substeps, pmm_time_s };
    let (res, log) = eval::fly(&task, controller.as_mut(), &setup, args.out.is_some() || args.plot.is_some());
    let nmpc = if args.compare_nmpc {
        let ctl = ControllerArgs { controller: super::common::ControllerFlag::Nmpc, policy: None, pmm_max_vel: None };
        let (substeps, make) = factory(&cfg, &ctl)?;
        let mut c = make()?;
        let setup = eval::FlightSetup { substeps, ..setup };
        Some(eval::fly(&task, c.as_mut(), &setup, args.plot.is_some()))
    } else {
        None
    };
    let fmt = |x: Option<f64>| x.map(|v| format!("{v:.3}")).unwrap_or_else(|| "—".into());
    println!("controller            {}", controller.name());
    println!("pmm time              {:.3} s", res.pmm_time_s);
    println!("arrival time          {} s", fmt(res.arrival_time_s));
    println!("time ratio            {}", fmt(res.time_ratio));
    for a in &res.approach {
        println!("{:<22}{} s", format!("within {} m", a.radius_m), fmt(a.time_s));
    }
    println!("top speed             {:.2} m/s", res.max_speed_mps);
    print_passes(&res.waypoints, "");
    println!("rmse to reference     {} m", fmt(res.rmse_to_reference_m));
    println!("final position error  {:.3} m", res.final_position_error_m);
    println!("final heading error   {:.3} rad", res.final_heading_error_rad);
    println!("out of bounds         {}", res.out_of_bounds);
    println!("success               {}", res.success);
    if let Some(st) = controller.solve_stats() {
        println!(
            "solve time            median {:.3} ms, p99 {:.3} ms, max {:.3} ms, failed {} of {}",
            st.median_s * 1e3,
            st.p99_s * 1e3,
            st.max_s * 1e3,
            st.failures,
            st.steps
        );
    }
    if let Some(e) = &res.error {
        println!("error                 {e}");
    }
    if let Some((n, _)) = &nmpc {
        println!("nmpc arrival time     {} s", fmt(n.arrival_time_s));
        print_passes(&n.waypoints, "nmpc ");
        let ratio = res.arrival_time_s.zip(n.arrival_time_s).map(|(a, b)| a / b);
        println!("arrival / nmpc        {}", fmt(ratio));
    }
    if let Some(path) = &args.out {
        eval::flight::write_log_csv(path, &log).with_context(|| format!("cannot write {}", path.display()))?;
        cfg.write_resolved_beside(path)?;
    }
    if let Some(path) = &args.plot {
        let flown = plot::Path3 {
            name: format!("{} (flown)", controller.name()),
            points: log.iter().map(|l| l.state.pos_world).collect(),
        };
        let mut paths = vec![flown];
        let refs: Vec<[f64; 3]> = log.iter().map(|l| l.ref_pos_world).filter(|p| p[0].is_finite()).collect();
        if !refs.is_empty() {
            paths.push(plot::Path3 { name: "PMM reference".into(), points: refs });
        }
        let speed =
            plot::Series::new(controller.name(), log.iter().map(|l| (l.t_s, norm(l.state.vel_world))).collect());
        let mut series = vec![speed];
        if let Some((_, nlog)) = &nmpc {
            paths.insert(
                1,
                plot::Path3 { name: "nmpc (flown)".into(), points: nlog.iter().map(|l| l.state.pos_world).collect() },
            );
            series.push(plot::Series::new("nmpc", nlog.iter().map(|l| (l.t_s, norm(l.state.vel_world))).collect()));
            // The reference drawn is the NMPC's (the PMM trajectory), where the policy has none.
            if refs_empty(&log) {
                let refs: Vec<[f64; 3]> = nlog.iter().map(|l| l.ref_pos_world).filter(|p| p[0].is_finite()).collect();
                paths.push(plot::Path3 { name: "PMM reference".into(), points: refs });
            }
        }
        let ref_log = match &nmpc {
            Some((_, nlog)) if refs_empty(&log) => nlog,
            _ => &log,
        };
        let ref_speed: Vec<(f64, f64)> =
            ref_log.iter().filter(|l| l.ref_vel_world[0].is_finite()).map(|l| (l.t_s, norm(l.ref_vel_world))).collect();
        if !ref_speed.is_empty() {
            series.push(plot::Series::new("PMM reference", ref_speed));
        }
        plot::paths_and_chart(
            path,
            &plot::PathPlot {
                title: if nmpc.is_some() {
                    format!("{}: {} and nmpc", task.id, controller.name())
                } else {
                    format!("{}: {}", task.id, controller.name())
                },
                paths,
                markers: task.points(),
            },
            &plot::LineChart { title: "speed".into(), x_label: "t [s]".into(), y_label: "speed [m/s]".into(), series },
        )?;
    }
    Ok(())
}

fn refs_empty(log: &[eval::flight::LogRow]) -> bool {
    !log.iter().any(|l| l.ref_pos_world[0].is_finite())
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// Prints the closest approach to each waypoint between start and goal, and the speed there.
fn print_passes(passes: &[eval::WaypointPass], prefix: &str) {
    if passes.is_empty() {
        return;
    }
    let join = |f: &dyn Fn(&eval::WaypointPass) -> f64, digits: usize| {
        passes.iter().map(|p| format!("{:.digits$}", f(p))).collect::<Vec<_>>().join(" / ")
    };
    println!("{:<22}{} m", format!("{prefix}waypoint closest"), join(&|p| p.closest_m, 2));
    println!("{:<22}{} m/s", format!("{prefix}waypoint speed"), join(&|p| p.speed_mps, 1));
}
