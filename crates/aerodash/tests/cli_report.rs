//! Smoke tests of `aerodash report`: a `--quick` report with a tiny random policy writes the
//! README with the three shapes, every figure it links, the resolved config and report.json, and
//! the same numbers with 1 and 2 threads; bad flags and a missing policy are refused with a message
//! naming the problem, before anything is flown.
use rand::SeedableRng;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn aerodash() -> Command {
    Command::new(env!("CARGO_BIN_EXE_aerodash"))
}

/// A fresh, empty temp dir unique to this test and process.
fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("aerodash_cli_report_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// A random 27 → 16 → 16 → 4 tanh policy (small output gain: near-hover commands) saved as a
/// policy directory with a minimal config.resolved.toml and a two-row metrics.csv.
fn make_policy(dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
    let mut actor = nn::Mlp::new(&[task::OBS_DIM, 16, 16, 4], nn::Activation::Tanh).unwrap();
    actor.init_orthogonal(2f64.sqrt(), 0.01, &mut rng);
    let policy =
        nn::GaussianPolicy { actor, log_std: vec![-0.5; 4], obs_norm: nn::RunningNorm::new(task::OBS_DIM, 5.0) };
    std::fs::write(dir.join("config.resolved.toml"), "[nn]\nactivation = \"tanh\"\n").unwrap();
    save_bundle(dir, &policy);
    write_metrics(dir, &[(100.0, -5.0, 80.0, 0.0), (200.0, -3.0, 120.0, 1.0)]);
}

/// Saves `policy` into `dir` as a policy bundle described by `dir/config.resolved.toml` (the
/// defaults where there is none), as training writes it.
fn save_bundle(dir: &Path, policy: &nn::GaussianPolicy) {
    let cfg_file = dir.join("config.resolved.toml");
    let cfg = setup::Config::load(cfg_file.is_file().then_some(cfg_file.as_path()), &[]).unwrap();
    let spec = task::BundleSpec::for_training(&cfg.task, &cfg.sim).unwrap();
    task::PolicyBundle { policy: policy.clone(), spec }.save(&dir.join("policy.safetensors")).unwrap();
}

fn write_metrics(dir: &Path, rows: &[(f64, f64, f64, f64)]) {
    let mut s = String::from("iteration,env_steps,ep_return_mean,ep_length_mean,stage\n");
    for (i, r) in rows.iter().enumerate() {
        s += &format!("{},{},{},{},{}\n", i + 1, r.0, r.1, r.2, r.3);
    }
    std::fs::write(dir.join("metrics.csv"), s).unwrap();
}

/// The paper shapes' ids with short paths (a smoke test, not the evaluation).
fn write_shapes(dir: &Path) -> PathBuf {
    let p = dir.join("shapes.json");
    std::fs::write(
        &p,
        r#"{"scenarios": [
            {"id": "line", "waypoints": [[0,0,0],[1,0,0],[2,0,0]]},
            {"id": "zigzag", "waypoints": [[0,0,0],[1,0.5,0],[2,-0.5,0],[3,0,0]]},
            {"id": "semicircle", "waypoints": [[1,0,0],[0,1,0.5],[-1,0,0]]}
        ]}"#,
    )
    .unwrap();
    p
}

fn report(dir: &Path, policy: &Path, threads: &str, extra: &[&str]) -> Output {
    let shapes = write_shapes(dir);
    aerodash()
        .args(["--threads", threads, "report", "--quick", "--policy"])
        .arg(policy)
        .arg("--scenarios")
        .arg(&shapes)
        .arg("--out")
        .arg(dir.join("out"))
        .args(extra)
        .output()
        .expect("runs")
}

#[test]
fn quick_report_writes_readme_figures_and_is_thread_count_independent() {
    let dir = temp_dir("quick");
    let policy = dir.join("policy");
    make_policy(&policy);
    let abl = dir.join("nocurr");
    make_policy(&abl);
    write_metrics(&abl, &[(100.0, -6.0, 60.0, 3.0), (200.0, -5.5, 70.0, 3.0)]);
    let d1 = dir.join("t1");
    let d2 = dir.join("t2");
    std::fs::create_dir_all(&d1).unwrap();
    std::fs::create_dir_all(&d2).unwrap();
    let abl_s = abl.to_str().unwrap();
    let out = report(&d1, &policy, "1", &["--ablation", abl_s]);
    assert!(out.status.success(), "exit {:?}: {}", out.status, stderr(&out));
    let out2 = report(&d2, &policy, "2", &["--ablation", abl_s]);
    assert!(out2.status.success(), "exit {:?}: {}", out2.status, stderr(&out2));

    let out_dir = d1.join("out");
    let md = std::fs::read_to_string(out_dir.join("README.md")).expect("README.md");
    // Table 2 has one row per shape, and the paper's table is there, marked as theirs.
    let table2: String = md.split("## Table 2").nth(1).unwrap().split("**Theirs**").next().unwrap().into();
    for shape in ["line", "zigzag", "semicircle"] {
        assert!(table2.lines().any(|l| l.starts_with(&format!("| {shape} |"))), "Table 2 lacks {shape}:\n{table2}");
    }
    assert!(md.contains("| zigzag (theirs)") || md.contains("| zigzag | 7.924"), "paper's numbers missing");
    assert!(md.contains("4.239") && md.contains("28.8"), "paper's numbers missing");
    for section in ["## Fig. 4", "## Fig. 5–6", "## Fig. 2–3", "## Generalisation", "## Robustness"] {
        assert!(md.contains(section), "README lacks {section}");
    }
    // Every robustness case of the standard set has a row.
    for case in [
        "motor time constant −50 %",
        "motor time constant +50 %",
        "command delay 10 ms",
        "command delay 30 ms",
        "rate-controller gains −30 %",
        "mass +30 %",
    ] {
        assert!(md.contains(&format!("| {case} |")), "robustness lacks `{case}`");
    }
    // The exact command and the resolved config sit in the report.
    assert!(md.contains("aerodash --threads 1 report --quick --policy"), "command line missing");
    assert!(out_dir.join("config.resolved.toml").is_file());
    // Every linked figure exists and is a PNG; the expected ones are linked.
    let links: Vec<&str> =
        md.split("](").skip(1).filter_map(|s| s.split(')').next()).filter(|l| l.ends_with(".png")).collect();
    for f in [
        "fig4_speed.png",
        "fig5_paths_line.png",
        "fig5_paths_zigzag.png",
        "fig5_paths_semicircle.png",
        "fig2_curriculum_ablation.png",
        "fig3_rollouts_curriculum.png",
        "fig3_rollouts_no_curriculum.png",
    ] {
        assert!(links.contains(&f), "README does not link {f}: {links:?}");
    }
    for l in &links {
        let bytes = std::fs::read(out_dir.join(l)).unwrap_or_else(|_| panic!("{l} missing"));
        assert!(bytes.len() > 1000 && bytes.starts_with(b"\x89PNG"), "{l} is not a PNG");
    }
    // report.json: three shapes with a PMM time, four generalisation rows, nominal + 9 cases.
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out_dir.join("report.json")).unwrap()).unwrap();
    let shapes = v["shapes"].as_array().unwrap();
    assert_eq!(shapes.len(), 3);
    assert!(shapes.iter().all(|s| s["pmm_time_s"].as_f64().is_some_and(|t| t > 0.0)), "{shapes:?}");
    assert!(shapes.iter().all(|s| s["nmpc"]["success"] == true), "the NMPC flies the short shapes: {shapes:?}");
    assert_eq!(v["generalisation"].as_array().unwrap().len(), 4);
    assert_eq!(v["robustness"].as_array().unwrap().len(), 10);
    // Same numbers with 2 threads (the README differs only in the command line).
    let j2 = std::fs::read_to_string(d2.join("out").join("report.json")).unwrap();
    assert_eq!(
        v,
        serde_json::from_str::<serde_json::Value>(&j2).unwrap(),
        "report.json differs between 1 and 2 threads"
    );
    let md2 = std::fs::read_to_string(d2.join("out").join("README.md")).unwrap();
    assert_eq!(
        md.replace("--threads 1", "").replace(d1.to_str().unwrap(), ""),
        md2.replace("--threads 2", "").replace(d2.to_str().unwrap(), "")
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_flags_and_a_missing_policy_are_refused_naming_the_problem() {
    let dir = temp_dir("flags");
    let policy = dir.join("policy");
    make_policy(&policy);
    let p = policy.to_str().unwrap().to_string();
    let out_dir = dir.join("out");
    let o = out_dir.to_str().unwrap().to_string();
    let shapes = write_shapes(&dir);
    let s = shapes.to_str().unwrap().to_string();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["report", "--policy", "/no/such/policy", "--out", &o], "--policy /no/such/policy"),
        (vec!["report", "--out", &o], "--policy"),
        (vec!["report", "--policy", &p], "--out"),
        (vec!["report", "--policy", &p, "--out", &o, "--tasks", "0"], "--tasks"),
        (vec!["report", "--policy", &p, "--out", &o, "--robust-tasks", "0"], "--robust-tasks"),
        (vec!["report", "--policy", &p, "--out", &o, "--range", "NaN"], "--range"),
        (vec!["report", "--policy", &p, "--out", &o, "--rollouts", "0"], "--rollouts"),
        (
            vec!["report", "--policy", &p, "--out", &o, "--scenarios", &s, "--ablation", "/no/such/run"],
            "--ablation /no/such/run",
        ),
        (vec!["report", "--policy", &p, "--out", &o, "--scenarios", &s, "--main-run", "/no/such/run"], "--main-run"),
        (vec!["report", "--policy", &p, "--out", &o, "--scenarios", "/no/such/shapes.json"], "--scenarios"),
        (vec!["report", "--policy", &p, "--out", &o, "--scenarios", &s, "--bogus"], "--bogus"),
        (
            vec!["--set", "eval.settle_radius_m=0", "report", "--policy", &p, "--out", &o, "--scenarios", &s],
            "settle_radius_m",
        ),
    ];
    for (args, needle) in cases {
        let out = aerodash().args(&args).output().expect("runs");
        let err = stderr(&out);
        assert!(!out.status.success(), "{args:?} should fail; stderr: {err}");
        assert!(err.contains(needle), "{args:?}: stderr lacks `{needle}`: {err}");
    }
    assert!(!out_dir.join("README.md").exists(), "no report on refused input");
    // A policy directory whose weights are not a policy.
    let broken = dir.join("broken");
    std::fs::create_dir_all(&broken).unwrap();
    std::fs::write(broken.join("policy.safetensors"), b"not safetensors").unwrap();
    let out = aerodash().args(["report", "--scenarios", &s, "--out", &o, "--policy"]).arg(&broken).output().unwrap();
    assert!(!out.status.success());
    assert!(stderr(&out).contains("cannot load the policy"), "{}", stderr(&out));
    let _ = std::fs::remove_dir_all(&dir);
}
