//! The eight reference paths (data/reference/pmm_paths.json): our total time must not exceed
//! the reference planner's by more than 0.1 %, and every trajectory must respect its limits.

use pmm::{plan, Limits, PmmConfig, Trajectory};

const PATHS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/reference/pmm_paths.json");

struct Problem {
    id: String,
    waypoints: Vec<[f64; 3]>,
    v0: [f64; 3],
    v1: [f64; 3],
    limits: Limits,
    reference_s: f64,
}

fn vec3(v: &serde_json::Value) -> [f64; 3] {
    let a = v.as_array().unwrap();
    [a[0].as_f64().unwrap(), a[1].as_f64().unwrap(), a[2].as_f64().unwrap()]
}

fn load() -> Vec<Problem> {
    let text = std::fs::read_to_string(PATHS).expect("reference paths file");
    let j: serde_json::Value = serde_json::from_str(&text).unwrap();
    j["problems"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| Problem {
            id: p["id"].as_str().unwrap().to_string(),
            waypoints: p["waypoints"].as_array().unwrap().iter().map(vec3).collect(),
            v0: vec3(&p["start_velocity"]),
            v1: vec3(&p["end_velocity"]),
            limits: Limits {
                max_acc_norm_mps2: p["max_acc_norm"].as_f64().unwrap(),
                max_vel_mps: p["max_vel"].as_f64().unwrap(),
                g_mps2: p["g"].as_f64().unwrap_or(9.8066),
            },
            reference_s: p["reference_total_time_s"].as_f64().unwrap(),
        })
        .collect()
}

/// Samples at 1 ms and checks thrust norm, per-axis speed, waypoints and the end state.
pub fn check_limits(tr: &Trajectory, wps: &[[f64; 3]], v1: &[f64; 3], l: &Limits) -> Result<(), String> {
    let total = tr.total_time_s();
    let n = (total / 1e-3).ceil() as usize;
    for k in 0..=n {
        let t = (k as f64 * 1e-3).min(total);
        let s = tr.sample(t);
        let f = (s.a[0].powi(2) + s.a[1].powi(2) + (s.a[2] + l.g_mps2).powi(2)).sqrt();
        if f > l.max_acc_norm_mps2 + 0.01 {
            return Err(format!("thrust {f} at t {t}"));
        }
        if s.v.iter().any(|v| v.abs() > l.max_vel_mps + 1e-9) {
            return Err(format!("speed {:?} at t {t}", s.v));
        }
    }
    let mut t = 0.0;
    for (j, w) in wps.iter().enumerate() {
        if j > 0 {
            t += tr.segment_times_s()[j - 1];
        }
        let s = tr.sample(t);
        let e = (0..3).map(|i| (s.p[i] - w[i]).abs()).fold(0.0, f64::max);
        if e > 1e-6 {
            return Err(format!("waypoint {j} missed by {e} m"));
        }
    }
    let end = tr.sample(total);
    if end.v != *v1 {
        return Err(format!("end velocity {:?} != {:?}", end.v, v1));
    }
    Ok(())
}

#[test]
fn reference_paths_no_longer_than_reference_and_within_limits() {
    let cfg = PmmConfig::default();
    let mut report = String::new();
    let mut fails = Vec::new();
    for p in load() {
        let t0 = std::time::Instant::now();
        let tr = plan(&p.waypoints, p.v0, p.v1, &p.limits, &cfg).unwrap();
        let us = t0.elapsed().as_secs_f64() * 1e6;
        let ours = tr.total_time_s();
        let rel = (ours / p.reference_s - 1.0) * 100.0;
        report +=
            &format!("{:<14} ref {:>9.4} ours {:>9.4} ({:+.3} %) {:>8.0} us\n", p.id, p.reference_s, ours, rel, us);
        if ours > p.reference_s * 1.001 {
            fails.push(format!("{}: {ours} > {} + 0.1 %", p.id, p.reference_s));
        }
        if let Err(e) = check_limits(&tr, &p.waypoints, &p.v1, &p.limits) {
            fails.push(format!("{}: {e}", p.id));
        }
    }
    println!("{report}");
    assert!(fails.is_empty(), "{report}\n{fails:#?}");
}
