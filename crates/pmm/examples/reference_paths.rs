//! Plans the eight reference paths (data/reference/pmm_paths.json) and prints our total time
//! against the reference planner's, with the best-of-20 planning time.
//!
//! `cargo run --release -p pmm --example reference_paths [-- 'TOML overrides of [pmm]']`
use pmm::{plan, Limits, PmmConfig};

fn vec3(v: &serde_json::Value) -> [f64; 3] {
    let a = v.as_array().expect("3-vector");
    [a[0].as_f64().unwrap(), a[1].as_f64().unwrap(), a[2].as_f64().unwrap()]
}

fn main() {
    let cfg: PmmConfig = toml::from_str(&std::env::args().nth(1).unwrap_or_default()).expect("[pmm] TOML");
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../data/reference/pmm_paths.json");
    let text = std::fs::read_to_string(path).expect("reference file");
    let j: serde_json::Value = serde_json::from_str(&text).unwrap();
    println!("| path | waypoints | reference (s) | ours (s) | difference | plan time (best of 20) |");
    println!("| --- | --- | --- | --- | --- | --- |");
    for p in j["problems"].as_array().unwrap() {
        let wps: Vec<[f64; 3]> = p["waypoints"].as_array().unwrap().iter().map(vec3).collect();
        let l = Limits {
            max_acc_norm_mps2: p["max_acc_norm"].as_f64().unwrap(),
            max_vel_mps: p["max_vel"].as_f64().unwrap(),
            g_mps2: p["g"].as_f64().unwrap_or(9.8066),
        };
        let r = p["reference_total_time_s"].as_f64().unwrap();
        let mut best = f64::INFINITY;
        let mut total = 0.0;
        for _ in 0..20 {
            let t0 = std::time::Instant::now();
            let tr = plan(&wps, vec3(&p["start_velocity"]), vec3(&p["end_velocity"]), &l, &cfg).unwrap();
            best = best.min(t0.elapsed().as_secs_f64() * 1e6);
            total = tr.total_time_s();
        }
        println!(
            "| {} | {} | {:.4} | {:.4} | {:+.3} % | {:.0} µs |",
            p["id"].as_str().unwrap(),
            wps.len(),
            r,
            total,
            (total / r - 1.0) * 100.0,
            best
        );
    }
}
