//! Smoke tests of `aerodash plan` and `aerodash bench pmm`.
use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_aerodash"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("aerodash_cli_pmm_{}_{}", name, std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn batch_plans_good_problems_and_reports_bad_ones() {
    let d = tmp("batch");
    let input = d.join("in.json");
    let out = d.join("out.json");
    std::fs::write(
        &input,
        r#"{"problems": [
            {"id": "A", "waypoints": [[0,0,0],[10,5,0],[20,-5,0]], "start_velocity": [0,0,0], "end_velocity": [0,0,0],
             "max_acc_norm": 34.32, "max_vel": 90.0, "extra_key": 1},
            {"id": "B", "waypoints": [[0,0,0]], "max_acc_norm": 34.32, "max_vel": 90.0},
            {"id": "C", "waypoints": [[0,0,0],[5,0,0]], "max_acc_norm": 5.0, "max_vel": 90.0},
            {"id": "D", "waypoints": [[0,0,0],[5,0,0]], "max_acc_norm": 34.32, "max_vel": 0.0},
            {"id": "E", "waypoints": [[0,0,0],[5,0,0]], "end_velocity": [1,2,0], "sample_times": [0.0, 0.1, 100.0]}
        ]}"#,
    )
    .unwrap();
    let o = bin().args(["plan", "--problems"]).arg(&input).arg("--out").arg(&out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out
        .with_file_name(format!("{}.config.resolved.toml", out.file_stem().unwrap().to_string_lossy()))
        .is_file());
    let j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let r = j["results"].as_array().unwrap();
    assert_eq!(r.len(), 5);
    assert_eq!(r[0]["id"], "A");
    assert_eq!(r[0]["ok"], true);
    assert!(r[0]["error"].is_null());
    let total = r[0]["total_time"].as_f64().unwrap();
    let segs: f64 = r[0]["segment_times"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).sum();
    assert!((total - segs).abs() < 1e-9 && total > 0.0);
    assert_eq!(r[0]["samples"].as_array().unwrap().len(), 9);
    assert_eq!(r[0]["waypoint_velocities"].as_array().unwrap().len(), 3);
    assert!(r[0]["plan_time_us"].as_f64().unwrap() > 0.0);
    for (i, field) in [(1, "waypoints"), (2, "max_acc_norm"), (3, "max_vel")] {
        assert_eq!(r[i]["ok"], false);
        let e = r[i]["error"].as_str().unwrap();
        assert!(e.contains(field), "problem {i}: `{e}` should name {field}");
    }
    // Non-zero end velocity, explicit sample times (the last after the end: the end state).
    assert_eq!(r[4]["ok"], true);
    let s = r[4]["samples"].as_array().unwrap();
    assert_eq!(s.len(), 3);
    assert_eq!(s[2]["p"], serde_json::json!([5.0, 0.0, 0.0]));
    assert_eq!(s[2]["v"], serde_json::json!([1.0, 2.0, 0.0]));
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn unreadable_batch_file_is_an_error() {
    let d = tmp("bad");
    let input = d.join("in.json");
    std::fs::write(&input, "{not json").unwrap();
    let o = bin().args(["plan", "--problems"]).arg(&input).arg("--out").arg(d.join("o.json")).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("malformed problem file"));
    let o = bin()
        .args(["plan", "--problems"])
        .arg(d.join("missing.json"))
        .arg("--out")
        .arg(d.join("o.json"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot read"));
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn single_mode_prints_times_and_writes_csv_and_plot() {
    let d = tmp("single");
    let csv = d.join("traj.csv");
    let png = d.join("traj.png");
    let o = bin()
        .args(["plan", "--waypoints", "0,0,0;10,5,0;20,-5,0", "--csv"])
        .arg(&csv)
        .arg("--plot")
        .arg(&png)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(out.contains("total time:") && out.contains("segment 1:"), "{out}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), "t,px,py,pz,vx,vy,vz,ax,ay,az");
    let rows: Vec<&str> = lines.collect();
    let total: f64 = out.lines().next().unwrap().split_whitespace().nth(2).unwrap().parse().unwrap();
    assert_eq!(rows.len(), (total / 1e-3).round() as usize + 1);
    let last: Vec<f64> = rows.last().unwrap().split(',').map(|x| x.parse().unwrap()).collect();
    assert!((last[1] - 20.0).abs() < 1e-6 && (last[2] + 5.0).abs() < 1e-6);
    assert!(png.exists() && d.join("traj_profiles.png").exists());
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn single_mode_rejects_bad_input() {
    let o = bin().args(["plan", "--waypoints", "0,0,0;1,2"]).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("waypoints[1]"));
    let o = bin().args(["plan", "--waypoints", "0,0,0;1,2,3", "--max-acc-norm", "3"]).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("max_acc_norm"));
    let o = bin().args(["plan", "--waypoints", "0,0,0;1,2,3", "--max-vel", "-1"]).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("max_vel"));
}

#[test]
fn bench_pmm_quick_reports_json_keys() {
    let o = bin().args(["bench", "pmm", "--quick", "--json"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in ["pmm_two_waypoint_us", "pmm_multi_waypoint_us", "pmm_cuboid_us", "pmm_race_us"] {
        assert!(j[k].as_f64().unwrap() > 0.0, "{k}");
    }
}

/// Output into a pipe that is already closed ends the process quietly (SIGPIPE's default action,
/// restored in main.rs), as `aerodash plan ... | head -0` would, instead of a `println!` panic.
#[cfg(unix)]
#[test]
fn a_closed_stdout_pipe_is_not_a_panic() {
    use std::os::unix::process::ExitStatusExt;
    // The read end is closed before the child starts, so its first write fails for certain.
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = bin()
        .args(["plan", "--waypoints", "0,0,0;10,0,0;10,10,0"])
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.signal(), Some(13), "{:?} {stderr}", out.status); // SIGPIPE
}
