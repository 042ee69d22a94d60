//! Smoke tests of `aerodash train` and `aerodash bench ppo`.
use std::path::PathBuf;
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_aerodash"))
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("aerodash_cli_ppo_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

const TINY: [&str; 14] = [
    "--set",
    "ppo.num_envs=8",
    "--set",
    "ppo.rollout_steps=16",
    "--set",
    "ppo.total_env_steps=384",
    "--set",
    "ppo.minibatch_size=64",
    "--set",
    "nn.actor_hidden=[16]",
    "--set",
    "nn.critic_hidden=[16]",
    "--set",
    "ppo.checkpoint_every_iters=1",
];

/// Trains the tiny quadrotor run into `dir` with `sets` (`--set` values) on top; panics on failure.
fn train_tiny_quadrotor(dir: &PathBuf, sets: &[&str]) {
    let mut cmd = bin();
    cmd.arg("train").args(TINY).args(["--set", "train.env=quadrotor"]);
    for s in sets {
        cmd.args(["--set", s]);
    }
    let out = cmd.args(["--quiet", "--out"]).arg(dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn train_writes_a_run_and_resumes() {
    let dir = tmp("run");
    let out = bin().arg("train").args(TINY).arg("--out").arg(&dir).arg("--quiet").output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for f in ["metrics.csv", "checkpoint.safetensors", "policy.safetensors", "config.resolved.toml", "curves.png"] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 3, "{csv}");
    let resolved = std::fs::read_to_string(dir.join("config.resolved.toml")).unwrap();
    assert!(resolved.contains("num_envs = 8"), "{resolved}");
    // A finished run resumes to nothing more to do.
    let out = bin().arg("train").arg("--resume").arg(&dir).arg("--quiet").output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stdout).contains("after 3 iterations"));
    // Starting a fresh run over an existing one is refused.
    let out = bin().arg("train").args(TINY).arg("--out").arg(&dir).arg("--quiet").output().unwrap();
    assert!(!out.status.success());
    // `--replot` redraws the curves from metrics.csv alone, and refuses a directory without one.
    std::fs::remove_file(dir.join("curves.png")).unwrap();
    let out = bin().arg("train").arg("--replot").arg(&dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(std::fs::metadata(dir.join("curves.png")).unwrap().len() > 1000);
    let out = bin().arg("train").arg("--replot").arg(dir.join("no_such_run")).output().unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("no metrics.csv"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn resume_with_set_amends_the_config_and_logs_it() {
    let dir = tmp("amend");
    let out = bin().arg("train").args(TINY).arg("--out").arg(&dir).arg("--quiet").output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // Extend the finished run by two iterations with a new σ floor.
    let out = bin()
        .args(["train", "--resume"])
        .arg(&dir)
        .args(["--set", "ppo.total_env_steps=640", "--set", "ppo.log_std_min=-3.0", "--quiet"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("after 5 iterations"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 5, "{csv}");
    let resolved = std::fs::read_to_string(dir.join("config.resolved.toml")).unwrap();
    assert!(resolved.contains("total_env_steps = 640") && resolved.contains("log_std_min = -3.0"), "{resolved}");
    let log = std::fs::read_to_string(dir.join("amendments.log")).unwrap();
    assert!(log.contains("iteration 3, env_steps 384: --set ppo.total_env_steps=640"), "{log}");
    // A later plain resume keeps the amended config (the checkpoint stores it).
    let out = bin().arg("train").arg("--resume").arg(&dir).arg("--quiet").output().unwrap();
    assert!(out.status.success() && String::from_utf8_lossy(&out.stdout).contains("after 5 iterations"));
    // Shape changes are refused, naming the key; so is --config.
    for (set, key) in [
        ("ppo.num_envs=4", "ppo.num_envs"),
        ("nn.actor_hidden=[8]", "[nn]"),
        ("ppo.gamma=2", "ppo.gamma"),
        ("task.obs_frame=heading", "task.obs_frame cannot change"),
    ] {
        let out = bin().args(["train", "--resume"]).arg(&dir).args(["--set", set, "--quiet"]).output().unwrap();
        assert!(!out.status.success(), "{set}");
        assert!(String::from_utf8_lossy(&out.stderr).contains(key), "{set}: {}", String::from_utf8_lossy(&out.stderr));
    }
    let out = bin()
        .args(["train", "--resume"])
        .arg(&dir)
        .args(["--config", "configs/default.toml", "--quiet"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn until_steps_pauses_a_run_that_resume_finishes() {
    let dir = tmp("until");
    // 128 steps an iteration: paused after the second (256 ≥ 200), with a checkpoint.
    let out =
        bin().arg("train").args(TINY).args(["--until-steps", "200", "--quiet", "--out"]).arg(&dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("stopped after 2 iterations"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert_eq!(std::fs::read_to_string(dir.join("metrics.csv")).unwrap().lines().count(), 1 + 2);
    // Already past the pause point: nothing more is trained.
    let out = bin().args(["train", "--until-steps", "200", "--quiet", "--resume"]).arg(&dir).output().unwrap();
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("stopped after 2 iterations"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let out = bin().args(["train", "--quiet", "--resume"]).arg(&dir).output().unwrap();
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("finished after 3 iterations"),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn snapshots_are_kept_and_evaluate_with_the_run_config() {
    let dir = tmp("snap");
    let out = bin()
        .arg("train")
        .args(TINY)
        // An arrival radius no start in ±1 m can be outside of: only evaluated with this run's
        // config (not the defaults' 0.5 m) does every task arrive.
        .args([
            "--set",
            "train.env=quadrotor",
            "--set",
            "ppo.snapshot_every_iters=2",
            "--set",
            "eval.arrival_radius_m=5",
        ])
        .args(["--quiet", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // 3 iterations of 128 steps: a snapshot after the second only.
    let mut names: Vec<String> = std::fs::read_dir(dir.join("snapshots"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, vec!["policy_000000000256.safetensors".to_string()]);
    // The snapshot flies with the run's config (found one directory up).
    let snap = dir.join("snapshots").join(&names[0]);
    let json = dir.join("eval.json");
    let out = bin()
        .args(["eval", "--controller", "policy", "--random", "2", "--range", "1", "--policy"])
        .arg(&snap)
        .arg("--out")
        .arg(&json)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let doc: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(doc["summary"]["arrived_rate"], serde_json::json!(1.0), "{}", doc["summary"]);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_config_names_the_field() {
    let dir = tmp("bad");
    let out = bin().args(["train", "--set", "ppo.gamma=1.5", "--quiet", "--out"]).arg(&dir).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("ppo.gamma"));
    let out = bin().args(["train", "--set", "train.env=moon", "--quiet", "--out"]).arg(&dir).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("train.env"));
    let out = bin().args(["train", "--resume"]).arg(tmp("missing")).output().unwrap();
    assert!(!out.status.success());
}

#[test]
fn bench_ppo_json_has_the_keys() {
    let out = bin()
        .args([
            "bench",
            "ppo",
            "--quick",
            "--json",
            "--set",
            "nn.actor_hidden=[32,32]",
            "--set",
            "nn.critic_hidden=[32,32]",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for k in ["ppo_update_samples_per_s", "policy_forward_batch500_per_s", "ppo_update_mb65536_t2_samples_per_s"] {
        assert!(v[k].as_f64().is_some_and(|x| x > 0.0), "{k}: {v}");
    }
}

#[test]
fn a_heading_frame_policy_flies_in_the_frame_it_was_trained_in() {
    let dir = tmp("heading_frame");
    train_tiny_quadrotor(&dir, &["task.obs_frame=heading"]);
    let resolved = std::fs::read_to_string(dir.join("config.resolved.toml")).unwrap();
    assert!(resolved.contains("obs_frame = \"heading\""), "{resolved}");
    // Flown from heading 2 rad with its own config, and with the frame overridden to the world's:
    // the observations differ, so the flights do.
    let fly = |extra: &[&str]| {
        let out = bin()
            .args(extra)
            .args(["fly", "--controller", "policy", "--waypoints", "0,0,0;1,1,0", "--start-heading", "2.0", "--policy"])
            .arg(&dir)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let own = fly(&[]);
    let world = fly(&["--set", "task.obs_frame=world"]);
    let final_error = |s: &str| s.lines().find(|l| l.starts_with("final position error")).unwrap().to_string();
    assert_ne!(final_error(&own), final_error(&world), "{own}\n{world}");
    let out = bin().args(["train", "--set", "task.obs_frame=body", "--quiet", "--out"]).arg(&dir).output().unwrap();
    assert!(
        !out.status.success() && String::from_utf8_lossy(&out.stderr).contains("obs_frame"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_integral_observation_policy_trains_flies_exports_and_acts_with_26_inputs() {
    let dir = tmp("obs_integral");
    train_tiny_quadrotor(&dir, &["task.obs_integral.radius_m=1.0"]);
    let fly = |extra: &[&str]| {
        bin()
            .args(extra)
            .args(["fly", "--controller", "policy", "--waypoints", "0,0,0;0.3,0,0", "--policy"])
            .arg(&dir)
            .output()
            .unwrap()
    };
    let own = fly(&[]);
    assert!(own.status.success(), "{}", String::from_utf8_lossy(&own.stderr));
    // Flown without the option, the 26-wide network is refused by name.
    let off = fly(&["--set", "task.obs_integral.radius_m=0"]);
    assert!(!off.status.success() && String::from_utf8_lossy(&off.stderr).contains("obs_integral"));
    // Exported and read back by the policy crate; the metadata says how to keep the integral.
    // CI runs its ONNX export in onnxruntime too (scripts/check_onnx.py, .ci/run).
    if let Some(root) = std::env::var_os("AERODASH_ONNX_VARIANTS") {
        let dst = PathBuf::from(root).join("onnx_obs_integral");
        std::fs::create_dir_all(&dst).unwrap();
        for f in ["policy.safetensors", "config.resolved.toml"] {
            std::fs::copy(dir.join(f), dst.join(f)).unwrap();
        }
    }
    let st = dir.join("p.safetensors");
    let out =
        bin().args(["export", "--format", "safetensors", "--policy"]).arg(&dir).arg("--out").arg(&st).output().unwrap();
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() && log.contains("[26, 16, 4]") && log.contains("read back"), "{log}");
    let bytes = std::fs::read(&st).unwrap();
    assert!(String::from_utf8_lossy(&bytes).contains("aerodash.obs_integral"));
    // `act` takes 26 columns for it, from the directory and the deployment file alike, and refuses 23.
    let row = |n: usize| vec!["0.01"; n].join(",");
    let csv26 = dir.join("obs26.csv");
    std::fs::write(&csv26, format!("{}\n{}\n", row(26), row(26))).unwrap();
    for policy in [dir.clone(), st.clone()] {
        let out = bin()
            .args(["act", "--obs"])
            .arg(&csv26)
            .arg("--policy")
            .arg(&policy)
            .args(["--out", "-"])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}: {}", policy.display(), String::from_utf8_lossy(&out.stderr));
        assert_eq!(String::from_utf8_lossy(&out.stdout).lines().count(), 3);
    }
    let csv23 = dir.join("obs23.csv");
    std::fs::write(&csv23, format!("{}\n", row(23))).unwrap();
    let out = bin().args(["act", "--obs"]).arg(&csv23).arg("--policy").arg(&dir).args(["--out", "-"]).output().unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("23 observations"));
    // The width cannot change on --resume.
    let out = bin()
        .args(["train", "--resume"])
        .arg(&dir)
        .args(["--set", "task.obs_integral.radius_m=0", "--quiet"])
        .output()
        .unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("task.obs_integral"));
    std::fs::remove_dir_all(&dir).ok();
}

/// `scripts/add_obs_integral.py` (needs python3; skipped with a message without it): the widened
/// run resumes, observes 26 values, and its first rollout after the resume is the unwidened run's
/// (the new input weights are zero), up to float rounding.
#[test]
fn add_obs_integral_script_widens_a_run_that_resumes_acting_as_before() {
    if Command::new("python3").arg("--version").output().map(|o| !o.status.success()).unwrap_or(true) {
        eprintln!("skipped: no python3");
        return;
    }
    let src = tmp("widen_src");
    let dst = tmp("widen_dst");
    train_tiny_quadrotor(&src, &["nn.obs_asinh_scale=[0,0,0,0,0,0,0,0,0,0,0,0,2,2,2,0,0,0,0,0,0,0,0]"]);
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scripts/add_obs_integral.py");
    let out = Command::new("python3").arg(script).arg(&src).arg(&dst).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let resolved = std::fs::read_to_string(dst.join("config.resolved.toml")).unwrap();
    assert!(resolved.contains("[task.obs_integral]\nradius_m = 1.0"), "{resolved}");
    // Twice on the same run is refused.
    let again = tmp("widen_again");
    let out = Command::new("python3").arg(script).arg(&dst).arg(&again).output().unwrap();
    assert!(!out.status.success());
    // One more iteration (8 envs × 16 steps) of each.
    let last_row = |dir: &PathBuf| {
        let out = bin()
            .args(["--set", "ppo.total_env_steps=1024", "train", "--resume"])
            .arg(dir)
            .args(["--until-steps", "512", "--quiet"])
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
        let header: Vec<String> = csv.lines().next().unwrap().split(',').map(String::from).collect();
        let row: Vec<String> = csv.lines().last().unwrap().split(',').map(String::from).collect();
        header.into_iter().zip(row).collect::<Vec<(String, String)>>()
    };
    let (a, b) = (last_row(&src), last_row(&dst));
    assert_eq!(a[1], b[1], "same env_steps");
    assert_eq!(a[1].1, "512");
    let mut compared = 0;
    for ((k, x), (_, y)) in a.iter().zip(&b) {
        if k.starts_with("r_") {
            let (x, y): (f64, f64) = (x.parse().unwrap(), y.parse().unwrap());
            assert!((x - y).abs() <= 1e-4 * (1.0 + x.abs()), "{k}: {x} vs {y}");
            compared += 1;
        }
    }
    assert!(compared >= 8, "{compared} reward terms compared");
    // The widened policy flies with 26 observations.
    let out = bin()
        .args(["fly", "--controller", "policy", "--waypoints", "0,0,0;0.3,0,0", "--policy"])
        .arg(&dst)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    for d in [src, dst, again] {
        std::fs::remove_dir_all(&d).ok();
    }
}
