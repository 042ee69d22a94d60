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
    "--set", "ppo.num_envs=8",
    "--set", "ppo.rollout_steps=16",
    "--set", "ppo.total_env_steps=384",
    "--set", "ppo.minibatch_size=64",
    "--set", "nn.actor_hidden=[16]",
    "--set", "nn.critic_hidden=[16]",
    "--set", "ppo.checkpoint_every_iters=1",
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
        .args(["bench", "ppo", "--quick", "--json", "--set", "nn.actor_hidden=[32,32]", "--set", "nn.critic_hidden=[32,32]"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for k in ["ppo_update_samples_per_s", "policy_forward_batch500_per_s", "ppo_update_mb65536_t2_samples_per_s"] {
        assert!(v[k].as_f64().is_some_and(|x| x > 0.0), "{k}: {v}");
    }
}
