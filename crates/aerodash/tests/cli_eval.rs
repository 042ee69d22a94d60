//! Smoke tests of `aerodash fly` and `aerodash eval`: bad input is refused with a message naming
//! what is wrong; tiny flights and evaluations succeed and write the documented keys.
use std::path::PathBuf;
use std::process::{Command, Output};

fn aerodash() -> Command {
    Command::new(env!("CARGO_BIN_EXE_aerodash"))
}

/// A fresh, empty temp dir unique to this test and process.
fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("aerodash_cli_eval_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Runs `eval --controller nmpc --tasks FILE` on `json` and expects a failure whose stderr
/// contains every string of `needles`.
fn eval_tasks_fails(name: &str, json: &str, needles: &[&str]) {
    let dir = temp_dir(name);
    let tasks = dir.join("tasks.json");
    std::fs::write(&tasks, json).unwrap();
    let out_json = dir.join("r.json");
    let out = aerodash()
        .args(["eval", "--controller", "nmpc", "--tasks"])
        .arg(&tasks)
        .arg("--out")
        .arg(&out_json)
        .output()
        .expect("runs");
    let err = stderr(&out);
    assert!(!out.status.success(), "{name}: should fail, stderr: {err}");
    for n in needles {
        assert!(err.contains(n), "{name}: stderr lacks `{n}`: {err}");
    }
    assert!(!out_json.exists(), "{name}: no results file on a refused tasks file");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn malformed_tasks_files_are_refused_with_a_clear_message() {
    eval_tasks_fails("truncated", "{\"tasks\": [", &["tasks file", "EOF"]);
    eval_tasks_fails("empty", "{\"tasks\": []}", &["empty"]);
    eval_tasks_fails("no_start", r#"{"tasks":[{"id":"a","goal":{"position":[0,0,0]}}]}"#, &["id a", "start"]);
    eval_tasks_fails(
        "nan_literal",
        r#"{"tasks":[{"id":"a","start":{"position":[NaN,0,0]},"goal":{"position":[0,0,0]}}]}"#,
        &["tasks file", "line 1"],
    );
    eval_tasks_fails(
        "overflow",
        r#"{"tasks":[{"id":"a","start":{"position":[1e999,0,0]},"goal":{"position":[0,0,0]}}]}"#,
        &["out of range"],
    );
    eval_tasks_fails(
        "string_number",
        r#"{"tasks":[{"id":"a","start":{"position":["x",0,0]},"goal":{"position":[0,0,0]}}]}"#,
        &["start.position[0]"],
    );
    eval_tasks_fails(
        "short_goal",
        r#"{"tasks":[{"id":"a","start":{"position":[1,0,0]},"goal":{"position":[0,0]}}]}"#,
        &["goal.position"],
    );
    eval_tasks_fails(
        "duplicate_id",
        r#"{"tasks":[{"id":"a","start":{"position":[1,0,0]},"goal":{"position":[0,0,0]}},
                     {"id":"a","start":{"position":[2,0,0]},"goal":{"position":[0,0,0]}}]}"#,
        &["duplicate id"],
    );
}

#[test]
fn bad_flags_are_refused_naming_the_flag() {
    let dir = temp_dir("flags");
    let out_json = dir.join("r.json");
    let out_s = out_json.to_str().unwrap();
    let scen = dir.join("shapes.json");
    std::fs::write(&scen, r#"{"scenarios": [{"id": "line", "waypoints": [[0,0,0],[3,0,0]]}]}"#).unwrap();
    let scen_s = scen.to_str().unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["eval", "--controller", "nmpc", "--random", "0", "--out", out_s], "--random"),
        (vec!["eval", "--controller", "nmpc", "--random", "2", "--range", "NaN", "--out", out_s], "--range"),
        (vec!["eval", "--controller", "nmpc", "--out", out_s], "--tasks FILE or --random N"),
        (vec!["eval", "--controller", "policy", "--random", "2", "--out", out_s], "--policy"),
        (vec!["fly", "--controller", "policy", "--waypoints", "0,0,0;1,0,0"], "--policy"),
        (vec!["fly", "--controller", "nmpc", "--waypoints", "0,0,0;1,2"], "--waypoints"),
        (vec!["fly", "--controller", "nmpc", "--waypoints", "0,0,0;a,b,c"], "--waypoints"),
        (vec!["fly", "--controller", "nmpc", "--waypoints", "0,0,0"], "--waypoints"),
        (vec!["fly", "--controller", "nmpc", "--waypoints", "0,0,0;inf,0,0"], "--waypoints"),
        // A start with a negative first coordinate is a value, not a flag: the point validator answers.
        (
            vec!["fly", "--controller", "nmpc", "--waypoints", "-1,0,0;inf,0,0"],
            "point 1 `inf,0,0` must be three finite numbers",
        ),
        (
            vec!["fly", "--controller", "nmpc", "--scenario", "no_such_shape", "--scenarios", scen_s],
            "--scenario `no_such_shape`",
        ),
        (
            vec!["fly", "--controller", "nmpc", "--scenario", "line", "--scenarios", "/no/such/file.json"],
            "scenarios file",
        ),
        (vec!["fly", "--controller", "nmpc", "--waypoints", "0,0,0;3,0,0", "--pmm-max-vel=0"], "--pmm-max-vel"),
        (vec!["fly", "--controller", "nmpc", "--waypoints", "0,0,0;3,0,0", "--start-heading=nan"], "--start-heading"),
        (vec!["fly", "--controller", "nmpc", "--waypoints", "0,0,0;3,0,0", "--goal-heading=inf"], "--goal-heading"),
        (
            vec!["fly", "--controller", "nmpc", "--waypoints", "0,0,0;3,0,0", "--start-velocity", "1,nan,0"],
            "--start-velocity",
        ),
        (
            vec!["fly", "--controller", "nmpc", "--waypoints", "0,0,0;3,0,0", "--start-velocity", "40,0,0"],
            "--start-velocity",
        ),
        (
            vec!["eval", "--controller", "nmpc", "--random", "2", "--goal-heading", "nan", "--out", out_s],
            "--goal-heading",
        ),
        (vec!["eval", "--controller", "nmpc", "--random", "2", "--start-speed", "50", "--out", out_s], "--start-speed"),
        (
            vec!["eval", "--controller", "nmpc", "--random", "2", "--waypoints-max", "1", "--out", out_s],
            "--waypoints-max",
        ),
        (
            vec![
                "eval",
                "--controller",
                "nmpc",
                "--random",
                "2",
                "--waypoints-max",
                "3",
                "--waypoint-box=-1",
                "--out",
                out_s,
            ],
            "--waypoint-box",
        ),
        (vec!["fly", "--controller", "nmpc"], "--waypoints"),
        (
            vec!["--set", "eval.arrival_radius_m=-1", "fly", "--controller", "nmpc", "--waypoints", "0,0,0;3,0,0"],
            "arrival_radius_m",
        ),
        (vec!["--set", "mpc.step_s=0", "fly", "--controller", "nmpc", "--waypoints", "0,0,0;3,0,0"], "step_s"),
    ];
    for (args, needle) in cases {
        let out = aerodash().args(&args).output().expect("runs");
        let err = stderr(&out);
        assert!(!out.status.success(), "{args:?} should fail; stderr: {err}");
        assert!(err.contains(needle), "{args:?}: stderr lacks `{needle}`: {err}");
    }
    assert!(!out_json.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn fly_a_short_line_writes_the_log_and_succeeds() {
    let dir = temp_dir("fly");
    let csv = dir.join("flight.csv");
    let out = aerodash()
        .args(["fly", "--controller", "nmpc", "--waypoints", "0,0,0;2,0,0", "--out"])
        .arg(&csv)
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "exit {:?}: {}", out.status, stderr(&out));
    assert!(stdout.lines().any(|l| l.starts_with("success") && l.trim_end().ends_with("true")), "{stdout}");
    assert!(stdout.contains("failed 0 of"), "{stdout}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header.len(), 24, "{header:?}");
    for k in ["t", "px", "ref_px", "cmd_thrust", "cmd_wz"] {
        assert!(header.contains(&k), "{k} missing in {header:?}");
    }
    // The last logged row is near the goal (2, 0, 0).
    let last: Vec<f64> = text.lines().last().unwrap().split(',').map(|x| x.parse().unwrap()).collect();
    assert_eq!(last.len(), 24);
    assert!((last[1] - 2.0).abs() < 0.2 && last[2].abs() < 0.2 && last[3].abs() < 0.2, "{last:?}");
    assert!(lines.count() > 100);
    assert!(dir.join("flight.config.resolved.toml").exists(), "the resolved config sits beside the log");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A flight log written into the policy's own directory leaves the policy's training config alone
/// (it used to be replaced by the flight's resolved config, `--set` overrides included, so that
/// later evaluations of that directory silently ran with them).
#[test]
fn fly_out_into_the_policy_directory_keeps_its_config() {
    let dir = temp_dir("fly_policy_dir");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    for f in ["policy.safetensors", "config.resolved.toml"] {
        std::fs::copy(root.join("policies/s2s").join(f), dir.join(f)).unwrap();
    }
    let before = std::fs::read(dir.join("config.resolved.toml")).unwrap();
    let out = aerodash()
        .args(["--set", "eval.time_margin_s=0.5", "fly", "--controller", "policy", "--policy"])
        .arg(&dir)
        .args(["--waypoints", "0,0,0;1,0,0", "--out"])
        .arg(dir.join("flight.csv"))
        .output()
        .expect("runs");
    assert!(out.status.success(), "exit {:?}: {}", out.status, stderr(&out));
    assert_eq!(std::fs::read(dir.join("config.resolved.toml")).unwrap(), before, "the policy's config changed");
    let flown = std::fs::read_to_string(dir.join("flight.config.resolved.toml")).unwrap();
    assert!(flown.contains("time_margin_s = 0.5"), "the flight's config lacks its override");
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--waypoints-max` draws waypoint sequences, flown by the policy with the time ratio against
/// the PMM time through the same waypoints.
#[test]
fn eval_random_waypoint_sequences() {
    let dir = temp_dir("eval_seq");
    let out_json = dir.join("seq.json");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let out = aerodash()
        .args(["eval", "--controller", "policy", "--policy"])
        .arg(root.join("policies/s2s"))
        .args(["--random", "6", "--waypoints-max", "4", "--seed", "2", "--out"])
        .arg(&out_json)
        .output()
        .expect("runs");
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out_json).unwrap()).unwrap();
    let tasks = v["tasks"].as_array().unwrap();
    assert_eq!(tasks.len(), 6);
    for (t, r) in tasks.iter().zip(v["results"].as_array().unwrap()) {
        let n = t["waypoints"].as_array().unwrap().len();
        assert!((1..=3).contains(&n), "{t}");
        assert!(r["pmm_time_s"].as_f64().unwrap() > 0.0);
        assert!(r["arrival_time_s"].is_number(), "{r}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn eval_two_random_tasks_writes_results_and_summary() {
    let dir = temp_dir("eval");
    let out_json = dir.join("sub").join("r.json");
    let paths_png = dir.join("paths.png");
    let out = aerodash()
        .args([
            "eval",
            "--controller",
            "nmpc",
            "--random",
            "2",
            "--range",
            "2",
            "--seed",
            "3",
            "--plot-n",
            "1",
            "--out",
        ])
        .arg(&out_json)
        .arg("--plot-paths")
        .arg(&paths_png)
        .output()
        .expect("runs");
    assert!(out.status.success(), "exit {:?}: {}", out.status, stderr(&out));
    let png = std::fs::read(&paths_png).expect("--plot-paths wrote the figure");
    assert!(png.len() > 10_000 && png.starts_with(b"\x89PNG"), "not a PNG figure: {} bytes", png.len());
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out_json).unwrap()).unwrap();
    assert_eq!(v["controller"], "nmpc");
    assert!(dir.join("sub").join("r.config.resolved.toml").is_file(), "the resolved config sits beside the results");
    let results = v["results"].as_array().expect("results array");
    assert_eq!(results.len(), 2);
    for r in results {
        for k in [
            "id",
            "success",
            "arrival_time_s",
            "pmm_time_s",
            "time_ratio",
            "max_speed_mps",
            "final_position_error_m",
            "out_of_bounds",
            "error",
        ] {
            assert!(r.get(k).is_some(), "result lacks `{k}`: {r}");
        }
        assert_eq!(r["success"], true, "{r}");
        assert!(r["error"].is_null(), "{r}");
        let ratio = r["time_ratio"].as_f64().unwrap();
        assert!(ratio > 0.3 && ratio < 3.0, "{r}");
        assert!(r["final_position_error_m"].as_f64().unwrap() < 0.2, "{r}");
    }
    let s = &v["summary"];
    assert_eq!(s["n"], 2);
    assert_eq!(s["success_rate"].as_f64(), Some(1.0));
    for k in ["median_time_ratio", "p90_time_ratio"] {
        assert!(s[k].as_f64().is_some_and(|x| x.is_finite() && x > 0.0), "summary.{k}: {s}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The README's "see it fly" commands, run from an empty directory with a copy of the shipped
/// policy and nothing else beside it: the paper's shapes are built in, the policy directory says
/// what its network means, and the plot is written.
#[test]
fn readme_flights_run_from_an_empty_directory() {
    let dir = temp_dir("readme_fly");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    std::fs::create_dir_all(dir.join("policies/s2s")).unwrap();
    for f in ["policy.safetensors", "config.resolved.toml"] {
        std::fs::copy(root.join("policies/s2s").join(f), dir.join("policies/s2s").join(f)).unwrap();
    }
    let fly = |args: &[&str]| {
        let out = aerodash().current_dir(&dir).args(args).output().expect("runs");
        assert!(out.status.success(), "{args:?}: {}", stderr(&out));
        String::from_utf8_lossy(&out.stdout).into_owned()
    };
    let policy = fly(&[
        "fly",
        "--controller",
        "policy",
        "--policy",
        "policies/s2s",
        "--scenario",
        "zigzag",
        "--plot",
        "zigzag.png",
    ]);
    assert!(policy.lines().any(|l| l.starts_with("success") && l.trim_end().ends_with("true")), "{policy}");
    assert!(std::fs::metadata(dir.join("zigzag.png")).unwrap().len() > 10_000);
    let nmpc = fly(&["fly", "--controller", "nmpc", "--scenario", "zigzag", "--plot", "zigzag_nmpc.png"]);
    assert!(nmpc.lines().any(|l| l.starts_with("success") && l.trim_end().ends_with("true")), "{nmpc}");
    let both = fly(&[
        "fly",
        "--controller",
        "policy",
        "--policy",
        "policies/s2s",
        "--scenario",
        "line",
        "--compare-nmpc",
        "--plot",
        "line.png",
    ]);
    // The NMPC's arrival and the ratio of the two arrivals are printed, and both flights drawn.
    let value = |key: &str| -> f64 {
        let line = both.lines().find(|l| l.starts_with(key)).unwrap_or_else(|| panic!("no `{key}` in {both}"));
        line[key.len()..].trim().trim_end_matches(" s").parse().unwrap_or_else(|_| panic!("{line}"))
    };
    let (policy_s, nmpc_s, ratio) = (value("arrival time"), value("nmpc arrival time"), value("arrival / nmpc"));
    assert!(nmpc_s > 1.0 && nmpc_s < policy_s, "{both}");
    assert!((ratio - policy_s / nmpc_s).abs() < 2e-3, "{both}");
    assert!(std::fs::metadata(dir.join("line.png")).unwrap().len() > 10_000);
    let free = fly(&["fly", "--controller", "policy", "--policy", "policies/s2s", "--waypoints", "0,0,0;12,-4,3"]);
    assert!(free.lines().any(|l| l.starts_with("success") && l.trim_end().ends_with("true")), "{free}");
    let out =
        aerodash().current_dir(&dir).args(["fly", "--controller", "nmpc", "--scenario", "loop"]).output().unwrap();
    assert!(!out.status.success() && stderr(&out).contains("zigzag"), "{}", stderr(&out));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The shipped policy through the paper's line: with the passing frame (the default) it passes the
/// two waypoints at speed, without it (`eval.passing_speed_scale = 0`) it brakes at each; the
/// state-to-state flight of the zigzag's sharp turns is the same either way; with the frame's filter
/// and hold the line and the semicircle take at most 1.15× the NMPC's time (docs/TASK.md).
#[test]
fn the_passing_frame_flies_the_line_faster_and_leaves_sharp_turns_alone() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let policy = root.join("policies/s2s");
    let fly = |scenario: &str, set: &[&str]| -> (f64, String) {
        let mut args: Vec<&str> = set.to_vec();
        args.extend(["fly", "--controller", "policy", "--policy", policy.to_str().unwrap(), "--scenario", scenario]);
        let out = aerodash().args(&args).output().expect("runs");
        assert!(out.status.success(), "{args:?}: {}", stderr(&out));
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        let line = text.lines().find(|l| l.starts_with("arrival time")).unwrap_or_else(|| panic!("{text}"));
        (line["arrival time".len()..].trim().trim_end_matches(" s").parse().unwrap_or_else(|_| panic!("{line}")), text)
    };
    let off = ["--set", "eval.passing_speed_scale=0"];
    let ((with, t_with), (without, t_without)) = (fly("line", &[]), fly("line", &off));
    assert!(with < 2.7 && without > 3.7, "{t_with}\n{t_without}");
    let (zig_with, _) = fly("zigzag", &[]);
    let (zig_without, _) = fly("zigzag", &off);
    assert_eq!(zig_with, zig_without);
    // The filter and the hold of the frame (the defaults) bring the line and the semicircle within
    // 1.15× the NMPC's 2.04 s and 2.28 s; the frame re-planned at every step does not.
    let plain = ["--set", "eval.passing_filter_s=0", "--set", "eval.passing_hold_s=0"];
    let ((semi, t_semi), (semi_plain, t_semi_plain)) = (fly("semicircle", &[]), fly("semicircle", &plain));
    assert!(with <= 1.15 * 2.04 && semi <= 1.15 * 2.28, "{t_with}\n{t_semi}");
    assert!(semi_plain > 3.0 && fly("line", &plain).0 > 2.4, "{t_semi_plain}");
}

/// `inspect` prints the shipped policy's rest point, the same at every goal heading (the goal
/// frame), close to the goal; bad values are refused naming the flag.
#[test]
fn inspect_prints_the_rest_point_at_every_goal_heading() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let out = aerodash()
        .args(["inspect", "--policy"])
        .arg(root.join("policies/s2s"))
        .args(["--goal-heading", "0,2.5,-1", "--duration", "6", "--json"])
        .output()
        .expect("runs");
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let pts = v.as_array().unwrap();
    assert_eq!(pts.len(), 3);
    let first: Vec<f64> = pts[0]["offset_goal_m"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    for p in pts {
        let o: Vec<f64> = p["offset_goal_m"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        assert!(o.iter().zip(&first).all(|(a, b)| (a - b).abs() < 1e-3), "{v}");
        assert!(p["offset_m"].as_f64().unwrap() < 0.1, "{v}");
        assert!(p["speed_mps"].as_f64().unwrap() < 0.05, "{v}");
    }
    for (args, flag) in [
        (vec!["--window", "0"], "--window"),
        (vec!["--duration", "1", "--window", "2"], "--window"),
        (vec!["--goal-heading", "nan"], "--goal-heading"),
    ] {
        let out = aerodash().args(["inspect", "--policy"]).arg(root.join("policies/s2s")).args(&args).output().unwrap();
        assert!(!out.status.success() && stderr(&out).contains(flag), "{args:?}: {}", stderr(&out));
    }
}

/// The PPO-only policy flies the full task distribution with randomised dynamics (goal headings,
/// moving starts it was never trained on): of 50 tasks of a seed no shipped figure uses, at most
/// one fails and the median time ratio stays under the 1.3 of its 1000-task figures plus a margin.
#[test]
fn the_ppo_only_policy_flies_random_full_distribution_tasks() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let out_file = std::env::temp_dir().join(format!("aerodash_ppo_only_{}.json", std::process::id()));
    let out = aerodash()
        .args(["eval", "--controller", "policy", "--policy"])
        .arg(root.join("policies/s2s-ppo"))
        .args(["--random", "50", "--range", "20", "--seed", "11", "--randomize-dynamics", "--out"])
        .arg(&out_file)
        .output()
        .expect("runs");
    assert!(out.status.success(), "{}", stderr(&out));
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out_file).unwrap()).unwrap();
    let s = &v["summary"];
    assert!(s["success_rate"].as_f64().unwrap() >= 0.98, "{s}");
    let ratio = s["median_time_ratio"].as_f64().unwrap();
    assert!((1.0..1.4).contains(&ratio), "{s}");
    let _ = std::fs::remove_file(&out_file);
}
