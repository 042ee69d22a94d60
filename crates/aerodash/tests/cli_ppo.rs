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
        ("task.obs_frame=heading", "task.obs_frame"),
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
    // The snapshot's rest point is logged, and it is the one `inspect` gives for that file.
    let csv = std::fs::read_to_string(dir.join("rest_point.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 2, "{csv}");
    assert!(lines[0].starts_with("env_steps,offset_x_goal_m"), "{csv}");
    let row: Vec<f64> = lines[1].split(',').map(|v| v.parse().unwrap()).collect();
    assert_eq!(row[0], 256.0);
    let snap = dir.join("snapshots").join(&names[0]);
    let out = bin().args(["inspect", "--goal-heading", "0", "--json", "--policy"]).arg(&snap).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v[0]["offset_m"].as_f64().unwrap(), row[4], "{v} against {csv}");
    // The snapshot flies with the run's config (found one directory up).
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
    // The learning curve flies every snapshot on one task set with the run's config, and a second
    // call flies nothing again.
    let curve = |extra: &[&str]| {
        let out = bin()
            .args(["curve", "--random", "3", "--set", "eval.random.start_range_m=1", "--run"])
            .arg(&dir)
            .args(extra)
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let first = curve(&[]);
    assert!(first.contains("0.0 M steps: success"), "{first}");
    let csv = std::fs::read_to_string(dir.join("learning_curve.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 2, "{csv}");
    assert!(lines[0].starts_with("env_steps,wall_time_s,tasks,seed,success_rate,arrived_rate"), "{csv}");
    let row: Vec<f64> = lines[1].split(',').map(|v| v.parse().unwrap()).collect();
    assert_eq!((row[0], row[2], row[3]), (256.0, 3.0, 3.0), "{csv}");
    // The wall time is metrics.csv's at the snapshot's step (the second of three iterations).
    let metrics = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let header: Vec<&str> = metrics.lines().next().unwrap().split(',').collect();
    let wall_col = header.iter().position(|c| *c == "wall_time_s").unwrap();
    let wall: f64 = metrics.lines().nth(2).unwrap().split(',').nth(wall_col).unwrap().parse().unwrap();
    assert!(wall > 0.0);
    assert_eq!(row[1], wall, "{csv} against {metrics}");
    assert_eq!(row[5], 1.0, "every task within 5 m arrives under the run's config: {csv}");
    assert!(std::fs::metadata(dir.join("learning_curve.png")).unwrap().len() > 1000);
    let again = curve(&[]);
    assert!(!again.contains("M steps: success"), "{again}");
    assert_eq!(std::fs::read_to_string(dir.join("learning_curve.csv")).unwrap(), csv);
    // Another task set is a new curve beside the first.
    assert!(curve(&["--seed", "4"]).contains("0.0 M steps: success"));
    let both = std::fs::read_to_string(dir.join("learning_curve.csv")).unwrap();
    assert_eq!(both.lines().count(), 3, "{both}");
    assert!(both.starts_with(&csv), "{both}");
    let out = bin().args(["curve", "--run"]).arg(dir.join("snapshots")).output().unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("not a training run"));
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

/// A shipped policy (here `policies/s2s/stage1`) is resumed only into a copy: without `--out` it is refused, with `--out` the copy trains one
/// more iteration and the policy directory stays as it was.
#[test]
fn a_shipped_policy_resumes_only_into_a_copy() {
    let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../policies/s2s/stage1");
    let before: Vec<Vec<u8>> = ["checkpoint.safetensors", "policy.safetensors", "metrics.csv"]
        .iter()
        .map(|f| std::fs::read(shipped.join(f)).unwrap())
        .collect();
    let ck = ppo::Checkpoint::load(&shipped.join("checkpoint.safetensors")).unwrap();
    assert_eq!((ck.version, ck.env_steps, ck.iteration), (ppo::checkpoint::CHECKPOINT_VERSION, 120_000_000, 2400));
    let out = bin().args(["train", "--quiet", "--resume"]).arg(&shipped).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("add --out"), "{}", String::from_utf8_lossy(&out.stderr));
    let dir = tmp("shipped");
    let out = bin()
        .args(["--set", "ppo.total_env_steps=120050000", "train", "--quiet", "--resume"])
        .arg(&shipped)
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("finished after 2401 iterations, 120050000 env steps"), "{stdout}");
    let csv = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 2401);
    // The new leg starts at the copy's step count, at ppo.lr_start.
    let last = csv.lines().last().unwrap();
    let lr: f64 = last.split(',').nth(13).unwrap().parse().unwrap();
    assert_eq!(lr, ck.ppo_config.lr_start as f32 as f64, "{last}");
    let resumed = ppo::Checkpoint::load(&dir.join("checkpoint.safetensors")).unwrap();
    assert_eq!((resumed.version, resumed.leg_start_env_steps), (ppo::CHECKPOINT_VERSION, 120_000_000));
    let log = std::fs::read_to_string(dir.join("amendments.log")).unwrap();
    assert!(log.contains("iteration 2400, env_steps 120000000: continued from a copy of"), "{log}");
    for (f, b) in ["checkpoint.safetensors", "policy.safetensors", "metrics.csv"].iter().zip(&before) {
        assert!(std::fs::read(shipped.join(f)).unwrap() == *b, "{f} of the shipped policy changed");
    }
    // A run directory with an eval.json counts as shipped too; --out into an existing run is refused.
    let run = tmp("evaluated");
    let out = bin().arg("train").args(TINY).arg("--out").arg(&run).arg("--quiet").output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    std::fs::write(run.join("eval.json"), "{}").unwrap();
    let out = bin().args(["train", "--quiet", "--resume"]).arg(&run).output().unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("add --out"));
    let out = bin().args(["train", "--quiet", "--resume"]).arg(&run).arg("--out").arg(&dir).output().unwrap();
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("already holds a run"));
    std::fs::remove_dir_all(&dir).ok();
    std::fs::remove_dir_all(&run).ok();
}

/// The committed checkpoints load and their stored configurations parse with today's
/// configuration tree.
#[test]
fn the_committed_checkpoints_load_and_their_configs_parse() {
    for (name, steps) in [("s2s", 175_000_000u64), ("s2s/stage1", 120_000_000), ("s2s-nocurr", 80_000_000)] {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../policies").join(name);
        let ck = ppo::Checkpoint::load(&path.join("checkpoint.safetensors")).unwrap();
        assert_eq!(ck.env_steps, steps, "{name}");
        let table: toml::Table = ck.config_toml.parse().unwrap();
        let cfg = setup::Config::from_table(table, name).unwrap_or_else(|e| panic!("{name}: {e:#}"));
        assert_eq!(cfg.ppo.num_envs, 500, "{name}");
        assert_eq!(cfg.nn, ck.nn_config, "{name}");
    }
}

/// A stand-in for the binary in `scripts/train_ppo.sh`: appends its arguments to `$CALLS`; for
/// `train` it writes the run's checkpoint, and exits 1 when `$FAIL` is set (a run interrupted after
/// its first checkpoint).
const STUB_AERODASH: &str = r#"#!/usr/bin/env bash
set -euo pipefail
echo "$*" >> "$CALLS"
run="" prev="" train=0
for a in "$@"; do
  case "$prev" in --out|--resume|--run) run=$a ;; esac
  [ "$a" = train ] && train=1
  prev=$a
done
[ "$train" = 1 ] || exit 0
mkdir -p "$run"
touch "$run/checkpoint.safetensors"
[ -z "${FAIL:-}" ]
"#;

/// `scripts/train_ppo.sh` starts its run and draws the learning curve; run again on the same
/// directory after an interruption it continues the run from its checkpoint (no `--config`, no
/// `--set`: the stored configuration and schedule), and a directory without a checkpoint is
/// refused with a message.
#[test]
fn train_ppo_script_continues_where_it_stopped() {
    let dir = tmp("script");
    std::fs::create_dir_all(&dir).unwrap();
    let stub = dir.join("aerodash");
    std::fs::write(&stub, STUB_AERODASH).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&stub, std::fs::Permissions::from_mode(0o755)).unwrap();
    let calls = dir.join("calls.log");
    let run = dir.join("run");
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let script = |fail: &str, run: &std::path::Path| {
        Command::new("bash")
            .arg("scripts/train_ppo.sh")
            .arg(run)
            .current_dir(&root)
            .env("AERODASH", &stub)
            .env("CALLS", &calls)
            .env("FAIL", fail)
            .output()
            .unwrap()
    };
    let take_calls = || {
        let text = std::fs::read_to_string(&calls).unwrap_or_default();
        let _ = std::fs::remove_file(&calls);
        text.replace(&run.display().to_string(), "RUN").lines().map(str::to_owned).collect::<Vec<_>>()
    };
    let start = "train --config configs/default.toml --set ppo.total_env_steps=80000000 \
                 --set sim.vehicle=\"a300-km-as-kappa\" --set ppo.gae_lambda=0.99 --set task.reward.k_pmm_pos=0 \
                 --set task.reward.k_pmm_vel=0 --set task.reward.k_pmm_time_to_go=-5 --out RUN";

    // Interrupted: the script stops with the binary's failure, before the curve.
    let out = script("1", &run);
    assert!(!out.status.success());
    assert_eq!(take_calls(), [start]);
    // Again: the run continues from its checkpoint, then the curve.
    let out = script("", &run);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(take_calls(), ["train --resume RUN", "curve --run RUN"]);

    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let out = script("", &empty);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("holds no checkpoint"), "{err}");
    assert!(take_calls().is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}
