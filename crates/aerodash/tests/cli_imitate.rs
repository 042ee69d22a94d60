//! Smoke tests of `aerodash imitate` (DAgger from the re-planning NMPC) and of
//! `--controller nmpc-replan`: a tiny run writes a policy directory that `eval` flies, with the same
//! bits for one and two threads; bad settings are refused with the field named.
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn aerodash() -> Command {
    Command::new(env!("CARGO_BIN_EXE_aerodash"))
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("aerodash_cli_imitate_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn ppo_policy() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../policies/s2s/stage1")
}

fn tiny_run(out: &Path, threads: &str) -> Output {
    aerodash()
        .args(["--threads", threads])
        .args(["--set", "imitate.rounds=2", "--set", "imitate.flights_per_round=3"])
        .args(["--set", "imitate.eval_flights=2", "--set", "imitate.epochs_per_round=1"])
        .args(["--set", "imitate.minibatch_size=256", "--set", "imitate.range_m=3"])
        .args(["--set", "eval.time_margin_s=0.5", "imitate", "--init"])
        .arg(ppo_policy())
        .arg("--out")
        .arg(out)
        .output()
        .expect("runs")
}

#[test]
fn imitate_writes_a_policy_that_eval_flies_with_the_same_bits_on_one_and_two_threads() {
    let dir = temp_dir("tiny");
    let (a, b) = (dir.join("a"), dir.join("b"));
    let out = tiny_run(&a, "1");
    assert!(out.status.success(), "exit {:?}: {}", out.status, stderr(&out));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("round 1: β 0.500"), "{text}");
    let out = tiny_run(&b, "2");
    assert!(out.status.success(), "exit {:?}: {}", out.status, stderr(&out));
    for f in ["policy.safetensors", "rounds/policy_0.safetensors", "rounds/policy_1.safetensors"] {
        let (x, y) = (std::fs::read(a.join(f)).unwrap(), std::fs::read(b.join(f)).unwrap());
        assert!(x == y, "{f} differs between one and two threads");
    }
    // The network changed: round 0 fitted it to the expert's labels.
    assert_ne!(
        std::fs::read(a.join("policy.safetensors")).unwrap(),
        std::fs::read(ppo_policy().join("policy.safetensors")).unwrap()
    );
    let csv = std::fs::read_to_string(a.join("imitate.csv")).unwrap();
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 3, "{csv}");
    assert!(rows[0].starts_with("round,beta,lr,samples,loss,"), "{csv}");
    // Round 0 flies the expert alone (β = 1): 3 flights of a few hundred control steps.
    let samples: usize = rows[1].split(',').nth(3).unwrap().parse().unwrap();
    assert!(samples > 300, "{csv}");
    let cfg = std::fs::read_to_string(a.join("config.resolved.toml")).unwrap();
    assert!(cfg.contains("[imitate]") && cfg.contains("flights_per_round = 3"), "{cfg}");
    let out = aerodash()
        .args(["eval", "--controller", "policy", "--policy"])
        .arg(&a)
        .args(["--random", "2", "--range", "2", "--seed", "1", "--out"])
        .arg(dir.join("e.json"))
        .output()
        .expect("runs");
    assert!(out.status.success(), "exit {:?}: {}", out.status, stderr(&out));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn imitate_refuses_bad_settings_naming_the_field() {
    let dir = temp_dir("bad");
    for (set, field) in [("imitate.beta_first=2", "imitate.beta_first"), ("imitate.rounds=0", "imitate.rounds")] {
        let out = aerodash()
            .args(["--set", set, "imitate", "--init"])
            .arg(ppo_policy())
            .arg("--out")
            .arg(dir.join("o"))
            .output()
            .expect("runs");
        assert!(!out.status.success(), "{set} should fail");
        assert!(stderr(&out).contains(field), "{set}: {}", stderr(&out));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_replanning_nmpc_flies_an_eval() {
    let dir = temp_dir("replan");
    let out = aerodash()
        .args(["eval", "--controller", "nmpc-replan", "--random", "2", "--range", "3", "--seed", "1", "--out"])
        .arg(dir.join("e.json"))
        .output()
        .expect("runs");
    assert!(out.status.success(), "exit {:?}: {}", out.status, stderr(&out));
    let j = std::fs::read_to_string(dir.join("e.json")).unwrap();
    assert!(j.contains("\"controller\":\"nmpc-replan\"") || j.contains("\"controller\": \"nmpc-replan\""), "{j}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `train --init-actor` gives a run an imitated network: resumed into a copy (one iteration at a
/// learning rate of 1e-12, so the weights stay) the run writes the imitated weights and normaliser,
/// not its own, logs it in amendments.log and leaves the source run as it was; a fresh run starts
/// from the imitated network; a network of other sizes is refused.
#[test]
fn init_actor_gives_a_resumed_or_fresh_run_the_imitated_network() {
    let dir = temp_dir("init_actor");
    let (src, im, dst, fresh) = (dir.join("src"), dir.join("im"), dir.join("dst"), dir.join("fresh"));
    let tiny = [
        "ppo.num_envs=8",
        "ppo.rollout_steps=16",
        "ppo.minibatch_size=64",
        "nn.actor_hidden=[16]",
        "nn.critic_hidden=[16]",
        "train.env=quadrotor",
    ];
    let train = |sets: &[&str]| {
        let mut cmd = aerodash();
        for s in sets {
            cmd.args(["--set", s]);
        }
        cmd.args(["train", "--quiet"]);
        cmd
    };
    let out = train(&[&tiny[..], &["ppo.total_env_steps=384"]].concat()).arg("--out").arg(&src).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let out = aerodash()
        .args(["--set", "imitate.rounds=1", "--set", "imitate.flights_per_round=2", "--set", "imitate.eval_flights=0"])
        .args(["--set", "imitate.minibatch_size=64", "--set", "imitate.range_m=2", "--set", "eval.time_margin_s=0.5"])
        .args(["imitate", "--init"])
        .arg(&src)
        .arg("--out")
        .arg(&im)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let policy_file = im.join("policy.safetensors");
    let src_checkpoint = std::fs::read(src.join("checkpoint.safetensors")).unwrap();
    let out = train(&["ppo.total_env_steps=512", "ppo.lr_start=1e-12", "ppo.lr_end=1e-12"])
        .arg("--resume")
        .arg(&src)
        .arg("--out")
        .arg(&dst)
        .arg("--init-actor")
        .arg(&policy_file)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(String::from_utf8_lossy(&out.stdout).contains("finished after 4 iterations"));
    let log = std::fs::read_to_string(dst.join("amendments.log")).unwrap();
    assert!(log.contains("iteration 3, env_steps 384: continued from a copy of"), "{log}");
    assert!(log.contains("iteration 3, env_steps 384: --set ppo.total_env_steps=512"), "{log}");
    assert!(log.contains(&format!("iteration 3, env_steps 384: --init-actor {}", policy_file.display())), "{log}");
    assert_eq!(std::fs::read_to_string(dst.join("metrics.csv")).unwrap().lines().count(), 1 + 4);
    assert!(std::fs::read(src.join("checkpoint.safetensors")).unwrap() == src_checkpoint, "the source run changed");
    let load = |p: PathBuf| nn::GaussianPolicy::load(&p).unwrap();
    let (imitated, resumed, own) =
        (load(policy_file.clone()), load(dst.join("policy.safetensors")), load(src.join("policy.safetensors")));
    let max_diff = |a: &nn::GaussianPolicy, b: &nn::GaussianPolicy| {
        a.actor.params.iter().zip(&b.actor.params).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max)
    };
    assert!(max_diff(&imitated, &resumed) < 1e-6, "{}", max_diff(&imitated, &resumed));
    assert!(max_diff(&own, &resumed) > 1e-3, "the run kept its own network");
    // The normaliser is the policy file's, count included, plus one iteration of 8 × 16 observations.
    assert!((resumed.obs_norm.count - (imitated.obs_norm.count + 128.0)).abs() < 1e-6, "{}", resumed.obs_norm.count);
    // A fresh run from the imitated network.
    let out = train(&[&tiny[..], &["ppo.total_env_steps=128", "ppo.lr_start=1e-12", "ppo.lr_end=1e-12"]].concat())
        .arg("--init-actor")
        .arg(&policy_file)
        .arg("--out")
        .arg(&fresh)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let started = load(fresh.join("policy.safetensors"));
    assert!(max_diff(&imitated, &started) < 1e-6, "{}", max_diff(&imitated, &started));
    assert!(std::fs::read_to_string(fresh.join("amendments.log"))
        .unwrap()
        .contains("iteration 0, env_steps 0: --init-actor"));
    // Other layer sizes are refused, naming both.
    let out = train(&[&tiny[..5], &["nn.actor_hidden=[8]", "train.env=quadrotor"]].concat())
        .arg("--init-actor")
        .arg(&policy_file)
        .arg("--out")
        .arg(dir.join("bad"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(err.contains("layer sizes") && err.contains("16") && err.contains("[27, 8, 4]"), "{err}");
    // A network whose actions mean other commands (another rate limit) is refused too.
    let out = train(&[&tiny[..], &["task.action.rate_max_body_rad_s=[5.0, 5.0, 2.0]"]].concat())
        .arg("--init-actor")
        .arg(&policy_file)
        .arg("--out")
        .arg(dir.join("bad_map"))
        .output()
        .unwrap();
    let err = stderr(&out);
    assert!(!out.status.success() && err.contains("action map"), "{err}");
    assert!(!dir.join("bad_map").exists(), "a refused run leaves no directory");
    let _ = std::fs::remove_dir_all(&dir);
}
