//! Smoke tests of `aerodash bench mpc`.
use std::process::Command;

fn aerodash() -> Command {
    Command::new(env!("CARGO_BIN_EXE_aerodash"))
}

#[test]
fn bench_mpc_quick_prints_json_figures() {
    let out = aerodash().args(["bench", "mpc", "--quick", "--json"]).output().expect("runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "exit {:?}: {stderr}", out.status);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is one JSON object");
    for key in ["mpc_solve_ms_median", "mpc_solve_ms_p99", "mpc_track_rmse_m", "mpc_failures"] {
        let x = v[key].as_f64().unwrap_or_else(|| panic!("missing {key} in {v}"));
        assert!(x.is_finite() && x >= 0.0, "{key} = {x}");
    }
    assert!(v["mpc_solve_ms_median"].as_f64().unwrap() > 0.0);
    assert!(v["mpc_solve_ms_p99"].as_f64().unwrap() >= v["mpc_solve_ms_median"].as_f64().unwrap());
    assert_eq!(v["mpc_failures"].as_f64().unwrap(), 0.0);
    // The other QP solver is flown alongside for comparison.
    for key in ["mpc_solve_cpu_ms_median", "mpc_cmp_solve_ms_median", "mpc_cmp_speedup_cpu", "mpc_cmp_failures"] {
        let x = v[key].as_f64().unwrap_or_else(|| panic!("missing {key} in {v}"));
        assert!(x.is_finite() && x >= 0.0, "{key} = {x}");
    }
    assert_eq!(v["mpc_cmp_failures"].as_f64().unwrap(), 0.0);
}

#[test]
fn bench_mpc_runs_with_clarabel_and_rejects_an_unknown_solver() {
    let out = aerodash()
        .args(["--set", "mpc.qp_solver=\"clarabel\"", "bench", "mpc", "--quick", "--json"])
        .output()
        .expect("runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "exit {:?}: {stderr}", out.status);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is one JSON object");
    assert_eq!(v["mpc_failures"].as_f64(), Some(0.0), "{v}");
    let out =
        aerodash().args(["--set", "mpc.qp_solver=\"fastest\"", "bench", "mpc", "--quick"]).output().expect("runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("qp_solver"), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn bench_mpc_rejects_bad_config_naming_the_field() {
    let out = aerodash().args(["--set", "mpc.horizon_steps=0", "bench", "mpc", "--quick"]).output().expect("runs");
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("horizon_steps"), "{stderr}");
    let out =
        aerodash().args(["--set", "mpc.model.thrust_max_mps2=-1", "bench", "mpc", "--quick"]).output().expect("runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("model.thrust_max_mps2"));
}
