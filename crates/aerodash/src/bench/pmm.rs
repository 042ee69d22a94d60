//! `aerodash bench pmm`: median planning times of the `pmm` crate.
//!
//! Problems: a two-waypoint problem (the RL task's state-to-state call, rest at the goal, from a
//! moving start), 3–5 waypoint problems (the reference's S_line and S_zigzag, and the 3-waypoint
//! example of `aerodash plan --help`), and the
//! reference paths `cuboid` and `race` (waypoints copied from data/reference/pmm_paths.json so
//! the bench does not depend on that file). Each figure is the median over repetitions of one
//! planning call; the multi-waypoint figure is the median over its problems' medians.
use super::{median, Figure};
use anyhow::Result;
use pmm::{plan, state_to_state, Limits};
use setup::Config;
use std::time::Instant;

const CUBOID: &[[f64; 3]] =
    &[[0.0, 0.0, 0.0], [0.0, 10.0, 0.0], [0.0, 10.0, 5.0], [10.0, 0.0, 5.0], [0.0, 0.0, 0.0], [5.0, 5.0, 2.5]];

const RACE: &[[f64; 3]] = &[
    [-5.0, 4.5, 1.2],
    [-0.9, -1.27, 3.48],
    [9.09, 6.26, 1.08],
    [9.27, -3.46, 1.17],
    [-4.0, -6.25, 3.4],
    [-4.48, -5.94, 1.05],
    [4.45, -0.8, 1.09],
    [-2.65, 6.51, 1.3],
    [-0.9, -1.27, 3.48],
    [9.09, 6.26, 1.08],
    [9.27, -3.46, 1.17],
    [-4.0, -6.25, 3.4],
    [-4.48, -5.94, 1.05],
    [4.45, -0.8, 1.09],
    [-2.65, 6.51, 1.3],
    [-0.9, -1.27, 3.48],
    [9.09, 6.26, 1.08],
    [9.27, -3.46, 1.17],
    [-2.5, -6.0, 4.0],
];

fn few_waypoint_problems() -> Vec<(&'static str, Vec<[f64; 3]>)> {
    vec![
        ("S_line", vec![[0.0, 0.0, 0.0], [13.3333333333, 0.0, 0.0], [26.6666666667, 0.0, 0.0], [40.0, 0.0, 0.0]]),
        ("S_zigzag", vec![[0.0, 0.0, 0.0], [10.0, 5.0, 0.0], [20.0, -5.0, 0.0], [30.0, 5.0, 0.0], [40.0, 0.0, 0.0]]),
        ("three", vec![[0.0, 0.0, 0.0], [10.0, 5.0, 0.0], [20.0, -5.0, 0.0]]),
    ]
}

fn time_us(reps: usize, mut f: impl FnMut()) -> f64 {
    f(); // warm-up
    let mut xs: Vec<f64> = (0..reps)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    median(&mut xs)
}

pub fn run(cfg: &Config, quick: bool) -> Result<Vec<Figure>> {
    cfg.pmm.validate()?;
    let lim = Limits::from_config(&cfg.pmm);
    let mut figs = Vec::new();

    // Two waypoints: many distinct start states, one call timed per repetition (batched by 100
    // to get above the clock's resolution).
    let starts: Vec<([f64; 3], [f64; 3])> = (0..100)
        .map(|i| {
            let a = i as f64 * 0.37;
            ([20.0 * a.sin(), 15.0 * (1.3 * a).cos(), 10.0 * (0.7 * a).sin()], [3.0 * a.cos(), -2.0 * a.sin(), 1.0])
        })
        .collect();
    let reps = if quick { 20 } else { 400 };
    let mut sink = 0.0;
    let two = time_us(reps, || {
        for (p, v) in &starts {
            sink += state_to_state(*p, *v, [0.0; 3], &lim).map(|s| s.duration_s()).unwrap_or(0.0);
        }
    }) / starts.len() as f64;
    figs.push(Figure::new(
        "pmm_two_waypoint_us",
        two,
        "us",
        "median time of one state_to_state call (to the goal at rest)",
    ));

    let reps = if quick { 3 } else { 51 };
    let mut per = Vec::new();
    for (name, wps) in few_waypoint_problems() {
        let t = time_us(reps, || {
            sink += plan(&wps, [0.0; 3], [0.0; 3], &lim, &cfg.pmm).map(|t| t.total_time_s()).unwrap_or(0.0);
        });
        let total = plan(&wps, [0.0; 3], [0.0; 3], &lim, &cfg.pmm)?.total_time_s();
        figs.push(Figure::new(
            format!("pmm_{}_us", name.to_lowercase()),
            t,
            "us",
            format!("median plan time, {} waypoints, total {total:.4} s", wps.len()),
        ));
        per.push(t);
    }
    figs.push(Figure::new(
        "pmm_multi_waypoint_us",
        median(&mut per),
        "us",
        "median over the 3-5 waypoint problems of their median plan times",
    ));
    let reps = if quick { 3 } else { 21 };
    for (name, wps) in [("cuboid", CUBOID), ("race", RACE)] {
        let t = time_us(reps, || {
            sink += plan(wps, [0.0; 3], [0.0; 3], &lim, &cfg.pmm).map(|t| t.total_time_s()).unwrap_or(0.0);
        });
        let total = plan(wps, [0.0; 3], [0.0; 3], &lim, &cfg.pmm)?.total_time_s();
        figs.push(Figure::new(
            format!("pmm_{name}_us"),
            t,
            "us",
            format!("median plan time, {} waypoints, total {total:.4} s", wps.len()),
        ));
    }
    std::hint::black_box(sink);
    Ok(figs)
}
