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
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../policies/s2s-ppo")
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

/// `scripts/put_actor.py` puts an imitated network into a PPO run's checkpoint: the run resumed
/// (one iteration at a learning rate of 1e-12, so the weights stay) writes the imitated weights,
/// not its own, and its amendments log says so.
#[test]
fn put_actor_script_gives_a_run_the_imitated_network_to_resume_with() {
    if Command::new("python3").arg("--version").output().map(|o| !o.status.success()).unwrap_or(true) {
        eprintln!("skipped: no python3");
        return;
    }
    let dir = temp_dir("put_actor");
    let (src, im, dst) = (dir.join("src"), dir.join("im"), dir.join("dst"));
    let tiny = ["ppo.num_envs=8", "ppo.rollout_steps=16", "ppo.total_env_steps=384", "ppo.minibatch_size=64"];
    let mut cmd = aerodash();
    cmd.arg("train");
    for s in tiny.iter().chain(&["nn.actor_hidden=[16]", "nn.critic_hidden=[16]", "train.env=quadrotor"]) {
        cmd.args(["--set", s]);
    }
    let out = cmd.args(["--quiet", "--out"]).arg(&src).output().unwrap();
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
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scripts/put_actor.py");
    let out =
        Command::new("python3").arg(script).arg(&src).arg(im.join("policy.safetensors")).arg(&dst).output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let log = std::fs::read_to_string(dst.join("amendments.log")).unwrap();
    assert!(log.contains("env_steps 384: actor and log_std from") && log.contains("put_actor.py"), "{log}");
    let out = aerodash()
        .args(["--set", "ppo.total_env_steps=512", "--set", "ppo.lr_start=1e-12", "--set", "ppo.lr_end=1e-12"])
        .args(["train", "--quiet", "--resume"])
        .arg(&dst)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let load = |p: PathBuf| nn::GaussianPolicy::load(&p).unwrap();
    let (imitated, resumed, own) = (
        load(im.join("policy.safetensors")),
        load(dst.join("policy.safetensors")),
        load(src.join("policy.safetensors")),
    );
    let max_diff = |a: &nn::GaussianPolicy, b: &nn::GaussianPolicy| {
        a.actor.params.iter().zip(&b.actor.params).map(|(x, y)| (x - y).abs()).fold(0f32, f32::max)
    };
    assert!(max_diff(&imitated, &resumed) < 1e-6, "{}", max_diff(&imitated, &resumed));
    assert!(max_diff(&own, &resumed) > 1e-3, "the run kept its own network");
    // The run's normaliser count is kept by default and taken from the policy file with --count:
    // the source run goes one iteration further first (count 512 against the imitated 384).
    let out = aerodash()
        .args(["--set", "ppo.total_env_steps=512", "train", "--quiet", "--resume"])
        .arg(&src)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let dst2 = dir.join("dst2");
    let out = Command::new("python3")
        .arg(script)
        .arg("--count")
        .arg(&src)
        .arg(im.join("policy.safetensors"))
        .arg(&dst2)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(std::fs::read_to_string(dst2.join("amendments.log")).unwrap().contains("its count too"));
    let out = aerodash()
        .args(["--set", "ppo.total_env_steps=640", "train", "--quiet", "--resume"])
        .arg(&dst2)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let resumed2 = load(dst2.join("policy.safetensors"));
    // One iteration adds 8 × 16 observations to whichever count the run starts from.
    assert!((imitated.obs_norm.count - 384.0).abs() < 1.0, "{}", imitated.obs_norm.count);
    assert!((resumed.obs_norm.count - 512.0).abs() < 1.0, "{}", resumed.obs_norm.count);
    assert!((resumed2.obs_norm.count - 512.0).abs() < 1.0, "{} (640 without --count)", resumed2.obs_norm.count);
    let _ = std::fs::remove_dir_all(&dir);
}
