//! Smoke tests of `aerodash sim` and `aerodash bench sim`.

use std::path::PathBuf;
use std::process::Command;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("aerodash_cli_sim_{}_{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn aerodash() -> Command {
    Command::new(env!("CARGO_BIN_EXE_aerodash"))
}

fn read_states(path: &std::path::Path) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), "t,px,py,pz,qw,qx,qy,qz,vx,vy,vz,wx,wy,wz,o1,o2,o3,o4");
    lines.map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect()
}

#[test]
fn ctbr_hover_replay_holds_position() {
    let d = tmp("ctbr");
    let cmds = d.join("cmds.csv");
    std::fs::write(&cmds, "t,thrust,wx,wy,wz\n0,9.8066,0,0,0\n").unwrap();
    let out = d.join("states.csv");
    let o = aerodash()
        .args([
            "sim",
            "--commands",
            cmds.to_str().unwrap(),
            "--position",
            "1,-2,3",
            "--duration",
            "0.5",
            "--every",
            "10",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = read_states(&out);
    assert_eq!(rows.len(), 51, "initial + 500/10 rows");
    let last = rows.last().unwrap();
    assert!((last[0] - 0.5).abs() < 1e-12);
    assert!((last[1] - 1.0).abs() < 1e-6 && (last[2] + 2.0).abs() < 1e-6 && (last[3] - 3.0).abs() < 1e-6, "{last:?}");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn motor_replay_falls_at_minimum_speed_with_lol_vehicle_file() {
    let d = tmp("motor");
    let cmds = d.join("cmds.csv");
    // Commands of 0 rad/s are clamped to Ω_min; the vehicle falls (thrust < weight).
    std::fs::write(&cmds, "t,omega_cmd_1,omega_cmd_2,omega_cmd_3,omega_cmd_4\n0,0,0,0,0\n0.2,0,0,0,0\n").unwrap();
    let out = d.join("s.csv");
    let vehicle = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/vehicles/lol.toml");
    let o = aerodash()
        .args([
            "sim",
            "--commands",
            cmds.to_str().unwrap(),
            "--vehicle",
            vehicle,
            "--motor-speed",
            "400",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = read_states(&out);
    assert_eq!(rows.len(), 201);
    let last = rows.last().unwrap();
    assert!(last[10] < -1.0, "falling: vz = {}", last[10]);
    assert!(last[15] < 400.0 && last[15] >= 349.0, "motor decays toward Ω_min: {}", last[15]);
    // The resolved config beside the states records the vehicle as flown (--vehicle included).
    let resolved =
        std::fs::read_to_string(d.join("s.config.resolved.toml")).expect("resolved config beside the states");
    assert!(resolved.contains("lol.toml"), "the resolved config lacks the --vehicle file: {resolved}");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn malformed_inputs_fail_with_named_field() {
    let d = tmp("bad");
    let out = d.join("s.csv");
    let cases: [(&str, &str); 4] = [
        ("t,thrust,wx,wy\n0,9,0,0\n", "header"),
        ("t,thrust,wx,wy,wz\n0,9,abc,0,0\n", "`wx`"),
        ("t,thrust,wx,wy,wz\n0,9,0,NaN,0\n", "`wy`"),
        ("t,thrust,wx,wy,wz\n0.2,9,0,0,0\n0.1,9,0,0,0\n", "line 3"),
    ];
    for (i, (text, needle)) in cases.iter().enumerate() {
        let cmds = d.join(format!("c{i}.csv"));
        std::fs::write(&cmds, text).unwrap();
        let o = aerodash()
            .args(["sim", "--commands", cmds.to_str().unwrap(), "--out", out.to_str().unwrap()])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "case {i} should fail");
        assert!(err.contains(needle), "case {i}: {err}");
    }
    // Malformed vehicle file.
    let cmds = d.join("ok.csv");
    std::fs::write(&cmds, "t,thrust,wx,wy,wz\n0,9.8,0,0,0\n").unwrap();
    let veh = d.join("v.toml");
    let good =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/vehicles/a300.toml")).unwrap();
    std::fs::write(&veh, good.replace("mass_kg = 1.21", "mass_kg = -1")).unwrap();
    let o = aerodash()
        .args([
            "sim",
            "--commands",
            cmds.to_str().unwrap(),
            "--vehicle",
            veh.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("mass_kg"));
    // Bad config value.
    let o = aerodash()
        .args(["sim", "--commands", cmds.to_str().unwrap(), "--set", "sim.dt_s=-1", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("sim.dt_s"));
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn bench_sim_quick_reports_both_keys() {
    let o = aerodash().args(["bench", "sim", "--quick", "--json"]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for k in ["sim_steps_per_s", "sim_steps_per_s_1t"] {
        assert!(v[k].as_f64().unwrap() > 0.0, "{k}");
    }
}

/// `bench train` on configs/default.toml shrunk by --set (20 envs × 8 steps, one epoch): the
/// figures are there and the environment, inference and update parts fit in the iteration.
#[test]
fn bench_train_quick_reports_the_split() {
    let o = aerodash()
        .args([
            "--set",
            "ppo.num_envs=20",
            "--set",
            "ppo.rollout_steps=8",
            "--set",
            "ppo.minibatch_size=40",
            "--set",
            "ppo.epochs=1",
            "bench",
            "train",
            "--quick",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let f = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{k} missing: {v}"));
    assert!(f("train_env_steps_per_s") > 0.0);
    let (iter, env, inf, upd) = (f("train_iteration_s"), f("train_env_s"), f("train_inference_s"), f("train_update_s"));
    assert!(env > 0.0 && inf > 0.0 && upd > 0.0, "{v}");
    assert!(env + inf + upd <= iter * (1.0 + 1e-9), "{v}");
    // The shrunk batch (160 samples) is what was timed: the description is not checked, the rate
    // is: 160 steps in an iteration of `iter` seconds.
    assert!((f("train_env_steps_per_s") * iter / 160.0 - 1.0).abs() < 0.2, "{v}");
}
