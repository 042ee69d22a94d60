//! Tests of `aerodash export`, `aerodash act`, the `policy` crate through the CLI and its C example,
//! and `aerodash bench policy`. Each test makes its own tiny random policy in a temp dir.
//!
//! Every runtime takes the world-frame observation and the goal heading and turns the observation
//! into the goal frame itself; the tests feed each the same rows at the goal headings of
//! [`HEADINGS`] (0, 0.7, −2.5, π and others) and random ones.
//!
//! With the `tract` feature (`cargo test -p aerodash --features tract`) the exported ONNX file is
//! run through tract here and compared with our own forward pass computed in this file from the
//! `nn` and `task` crates (`task::obs::to_goal_frame`, then the network): max |Δ| ≤ 1e-5 on random
//! observations. Without it (the default, and
//! CI's `cargo test --workspace`), the same policies are exported and, when the environment
//! variable `AERODASH_ONNX_VARIANTS` names a directory, their policy directories are written there
//! for scripts/check_onnx.py, which runs every one in onnxruntime against `aerodash act` (.ci/run
//! does this).
#[cfg(feature = "tract")]
use deploy::tract_onnx;
use rand::{RngExt, SeedableRng};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Width of the world-frame observation (`task::obs::OBS_WORLD_LAYOUT`): the paper's 23 values,
/// the next waypoint relative to the goal (23..26) and `has_next` (26).
const N: usize = task::OBS_DIM;
/// The goal-turn pairs as docs/DEPLOYMENT.md lists them, the next waypoint's (23, 24) last.
const TURNED: [(usize, usize); 6] = [(0, 1), (3, 6), (4, 7), (5, 8), (12, 13), (23, 24)];

fn aerodash() -> Command {
    Command::new(env!("CARGO_BIN_EXE_aerodash"))
}

/// A fresh, empty temp dir unique to this test and process.
fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("aerodash_cli_export_{name}_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn run_ok(cmd: &mut Command) -> Output {
    let out = cmd.output().expect("runs");
    assert!(out.status.success(), "{cmd:?} failed: {}", stderr(&out));
    out
}

/// The action settings written into the test policy's config.resolved.toml.
fn action_config(high_floor: bool) -> task::ActionConfig {
    task::ActionConfig {
        thrust_min_mps2: if high_floor { 6.0 } else { 2.0 },
        thrust_max_mps2: 25.0,
        rate_max_body_rad_s: [7.0, 6.0, 2.5],
    }
}

/// The action map our forward pass uses for that config (default vehicle and gravity).
fn action_map(high_floor: bool) -> task::ActionMap {
    let sim = sim::SimConfig::default();
    let v = sim.resolve_vehicle().unwrap();
    let (_, f_max) = v.motor_thrust_range_n();
    task::ActionMap::new(&action_config(high_floor), 4.0 * f_max / v.mass_kg, sim.gravity_mps2).unwrap()
}

/// A random 27 → h → h → 4 policy with a non-trivial normaliser, saved as a policy directory.
/// Output weights are scaled so that actions fall both inside (−1, 1) and beyond the clamp.
fn make_policy(
    dir: &Path,
    hidden: usize,
    activation: nn::Activation,
    high_floor: bool,
    seed: u64,
) -> nn::GaussianPolicy {
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
    let mut actor = nn::Mlp::new(&[N, hidden, hidden, 4], activation).unwrap();
    actor.init_orthogonal(2f64.sqrt(), 1.0, &mut rng);
    for p in actor.params.iter_mut() {
        *p += rng.random_range(-0.02f32..0.02); // non-zero biases too
    }
    let mut obs_norm = nn::RunningNorm::new(N, 5.0);
    let data: Vec<f32> =
        (0..N * 200).map(|i| rng.random_range(-1.0f32..1.0) * (1.0 + (i % N) as f32) + (i % 7) as f32).collect();
    obs_norm.update(&data, 200);
    let policy = nn::GaussianPolicy { actor, log_std: vec![-0.5; 4], obs_norm };
    let c = action_config(high_floor);
    let toml = format!(
        "[nn]\nactivation = \"{}\"\n\n[task.action]\nthrust_min_mps2 = {:?}\nthrust_max_mps2 = {:?}\nrate_max_body_rad_s = {:?}\n",
        if activation == nn::Activation::Relu { "relu" } else { "tanh" },
        c.thrust_min_mps2,
        c.thrust_max_mps2,
        c.rate_max_body_rad_s,
    );
    std::fs::write(dir.join("config.resolved.toml"), toml).unwrap();
    save_bundle(dir, &policy);
    policy
}

/// Saves `policy` into `dir` as a policy bundle described by `dir/config.resolved.toml` (the
/// defaults where there is none), as training writes it.
fn save_bundle(dir: &Path, policy: &nn::GaussianPolicy) {
    let cfg_file = dir.join("config.resolved.toml");
    let cfg = setup::Config::load(cfg_file.is_file().then_some(cfg_file.as_path()), &[]).unwrap();
    let spec = task::BundleSpec::for_training(&cfg.task, &cfg.sim).unwrap();
    task::PolicyBundle { policy: policy.clone(), spec }.save(&dir.join("policy.safetensors")).unwrap();
}

/// The goal headings every runtime is checked at: row `r` of [`observations`] has heading
/// `HEADINGS[r % 8]` on the first 8 of every 10 rows, a random one on the other two.
const HEADINGS: [f32; 8] = [0.0, 0.7, -2.5, std::f32::consts::PI, -std::f32::consts::PI, 1.9, -0.3, -0.0];

/// World-frame observations and their goal headings, `rows` of each: goal-frame values (what the
/// network sees) most within ±3σ of the normaliser's mean, every 8th far outside (so the
/// observation clip is exercised), prev_action in [−1, 1], a next waypoint (`has_next` 1) on two
/// rows in three and none (the four values 0) on the third, turned back into the world frame by the
/// row's goal heading (see [`HEADINGS`]).
fn observations(policy: &nn::GaussianPolicy, rows: usize, seed: u64) -> (Vec<f32>, Vec<f32>) {
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
    let (mean, inv_std) = policy.obs_norm.coefficients();
    let (mut v, mut yaw) = (Vec::new(), Vec::new());
    for r in 0..rows {
        let k = if r % 8 == 7 { 12.0 } else { 3.0 };
        let mut g: Vec<f32> = (0..N)
            .map(|j| {
                let x = mean[j] + rng.random_range(-k..k) / inv_std[j];
                if (19..23).contains(&j) {
                    x.clamp(-1.0, 1.0)
                } else {
                    x
                }
            })
            .collect();
        if has_next(r) {
            g[26] = 1.0;
        } else {
            g[23..27].fill(0.0);
        }
        let psi = if r % 10 < 8 { HEADINGS[r % 8] } else { rng.random_range(-4.0f32..4.0) };
        v.extend(to_world(&g, psi));
        yaw.push(psi);
    }
    (v, yaw)
}

/// Whether row `r` of [`observations`] has a next waypoint.
fn has_next(r: usize) -> bool {
    r % 3 != 2
}

/// A goal-frame observation turned back into the world frame (`R_z(ψ)` on each pair, the heading
/// made absolute), in f64.
fn to_world(g: &[f32], psi: f32) -> Vec<f32> {
    let mut w = g.to_vec();
    let (s, c) = (psi as f64).sin_cos();
    assert_eq!(task::obs::GOAL_TURN_PAIRS, TURNED);
    for (x, y) in TURNED {
        let (gx, gy) = (g[x] as f64, g[y] as f64);
        w[x] = (c * gx - s * gy) as f32;
        w[y] = (s * gx + c * gy) as f32;
    }
    w[18] = task::obs::wrap_pi_f32(g[18] + psi);
    w
}

/// The goal-frame observations the network takes: `task::obs::to_goal_frame` row by row.
fn goal_frame(obs_world: &[f32], yaw: &[f32]) -> Vec<f32> {
    let mut out = vec![0.0f32; obs_world.len()];
    for ((w, g), &psi) in obs_world.chunks_exact(N).zip(out.chunks_exact_mut(N)).zip(yaw) {
        task::obs::to_goal_frame(w, psi, g);
    }
    out
}

/// [`goal_frame`], but with the next waypoint's (23, 24) left in the world frame: what a runtime
/// that did not turn the next waypoint would feed the network.
fn goal_frame_but_next_unturned(obs_world: &[f32], yaw: &[f32]) -> Vec<f32> {
    let mut out = goal_frame(obs_world, yaw);
    for (w, g) in obs_world.chunks_exact(N).zip(out.chunks_exact_mut(N)) {
        g[23] = w[23];
        g[24] = w[24];
    }
    out
}

/// The number of rows whose command in `a` differs from that in `b`, and the number of rows they
/// could differ on (a next waypoint and a goal heading other than 0).
fn rows_moved_by_the_next_waypoint_turn(a: &[f32], b: &[f32], yaw: &[f32]) -> (usize, usize) {
    let eligible: Vec<usize> = (0..yaw.len()).filter(|&r| has_next(r) && yaw[r] != 0.0).collect();
    let moved = eligible.iter().filter(|&&r| max_abs_diff(&a[4 * r..4 * r + 4], &b[4 * r..4 * r + 4]) > 1e-4).count();
    (moved, eligible.len())
}

/// Our own forward pass: `task::obs::to_goal_frame`, nn actor, task::ActionMap; rows × 4
/// physical commands and the normalised actions.
fn reference(
    policy: &nn::GaussianPolicy,
    map: &task::ActionMap,
    obs_world: &[f32],
    yaw: &[f32],
    rows: usize,
) -> (Vec<f32>, Vec<f32>) {
    let obs = goal_frame(obs_world, yaw);
    let mut raw = vec![0.0f32; rows * 4];
    policy.act_deterministic_batch(&obs, rows, &mut raw);
    let mut phys = Vec::new();
    let mut norm = Vec::new();
    for a in raw.chunks_exact(4) {
        let (t, w, applied) = map.map([a[0] as f64, a[1] as f64, a[2] as f64, a[3] as f64]);
        phys.extend([t as f32, w[0] as f32, w[1] as f32, w[2] as f32]);
        norm.extend(applied.map(|x| x as f32));
    }
    (phys, norm)
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (*x as f64 - *y as f64).abs()).fold(0.0, f64::max)
}

/// Max |Δ| of two `rows × 4` command sets over the rows at each goal heading of [`HEADINGS`] (the
/// two zeros together) and over the random ones; printed (`--nocapture`) and returned as
/// (label, max |Δ|).
fn max_abs_diff_by_heading(what: &str, a: &[f32], b: &[f32], yaw: &[f32]) -> Vec<(String, f64)> {
    let mut groups: Vec<(String, f64)> = Vec::new();
    for (r, &psi) in yaw.iter().enumerate() {
        let label =
            if HEADINGS.contains(&psi) { format!("{}", if psi == 0.0 { 0.0 } else { psi }) } else { "random".into() };
        let d = max_abs_diff(&a[4 * r..4 * r + 4], &b[4 * r..4 * r + 4]);
        match groups.iter_mut().find(|(l, _)| *l == label) {
            Some(g) => g.1 = g.1.max(d),
            None => groups.push((label, d)),
        }
    }
    let text: Vec<String> = groups.iter().map(|(l, d)| format!("ψ_g {l}: {d:.2e}")).collect();
    eprintln!("{what}: max |Δ| {}", text.join(", "));
    groups
}

/// An observations CSV: the 27 world-frame values, then the goal_yaw_rad column.
fn write_obs_csv(path: &Path, obs: &[f32], yaw: &[f32]) {
    let mut text = String::from(
        "vel_x,vel_y,vel_z,r00,r01,r02,r10,r11,r12,r20,r21,r22,px,py,pz,wx,wy,wz,heading,a0,a1,a2,a3,nx,ny,nz,has_next,\
         goal_yaw_rad\n",
    );
    for (row, psi) in obs.chunks_exact(N).zip(yaw) {
        text.push_str(&row.iter().map(|v| format!("{v}")).collect::<Vec<_>>().join(","));
        text.push_str(&format!(",{psi}\n"));
    }
    std::fs::write(path, text).unwrap();
}

/// Reads an actions CSV (header + 4 numbers per row).
fn read_actions(text: &str) -> Vec<f32> {
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("thrust_mps2,omega_x_body_rad_s,omega_y_body_rad_s,omega_z_body_rad_s"));
    lines
        .flat_map(|l| {
            let v: Vec<f32> = l.split(',').map(|x| x.trim().parse().unwrap()).collect();
            assert_eq!(v.len(), 4, "{l}");
            v
        })
        .collect()
}

fn export(policy_dir: &Path, format: &str, out: &Path) -> Output {
    run_ok(aerodash().args(["export", "--format", format, "--policy"]).arg(policy_dir).arg("--out").arg(out))
}

fn act(policy: &Path, obs_csv: &Path, out_csv: &Path) -> Vec<f32> {
    run_ok(aerodash().arg("act").arg("--policy").arg(policy).arg("--obs").arg(obs_csv).arg("--out").arg(out_csv));
    read_actions(&std::fs::read_to_string(out_csv).unwrap())
}

/// The two outputs of the ONNX model through tract, for `rows` world-frame observations and goal
/// headings in one batch.
#[cfg(feature = "tract")]
fn run_tract(model: &Path, obs: &[f32], yaw: &[f32], rows: usize) -> (Vec<f32>, Vec<f32>) {
    use tract_onnx::prelude::*;
    let plan = tract_onnx::onnx().model_for_path(model).unwrap().into_optimized().unwrap().into_runnable().unwrap();
    let out = plan
        .run(tvec!(
            Tensor::from_shape(&[rows, N], obs).unwrap().into(),
            Tensor::from_shape(&[rows, 1], yaw).unwrap().into()
        ))
        .unwrap();
    assert_eq!(out.len(), 2);
    let v = |i: usize| {
        let a = out[i].to_plain_array_view::<f32>().unwrap();
        assert_eq!(a.shape(), [rows, 4]);
        a.iter().copied().collect::<Vec<f32>>()
    };
    (v(0), v(1))
}

/// Copies a test policy directory (weights + config) to `$AERODASH_ONNX_VARIANTS/name` for
/// scripts/check_onnx.py; does nothing when the variable is unset.
fn keep_for_onnxruntime(dir: &Path, name: &str) {
    if let Some(root) = std::env::var_os("AERODASH_ONNX_VARIANTS") {
        let dst = Path::new(&root).join(name);
        std::fs::create_dir_all(&dst).unwrap();
        for f in ["policy.safetensors", "config.resolved.toml"] {
            std::fs::copy(dir.join(f), dst.join(f)).unwrap();
        }
    }
}

#[cfg(not(feature = "tract"))]
fn check_onnx_export(name: &str, hidden: usize, activation: nn::Activation, high_floor: bool) {
    // The pairs as `aerodash.goal_frame_turn` writes them (compact JSON).
    const PAIRS_JSON: &str = "\"pairs\":[[0,1],[3,6],[4,7],[5,8],[12,13],[23,24]]";
    let dir = temp_dir(name);
    make_policy(&dir, hidden, activation, high_floor, 17);
    let model = dir.join("policy.onnx");
    let out = export(&dir, "onnx", &model);
    assert!(stderr(&out).contains("not run back"), "{}", stderr(&out));
    let bytes = std::fs::read(&model).unwrap();
    // Weights of 27·h + h·h + 4·h floats at least, and the metadata keys in the file.
    assert!(bytes.len() > 4 * (N * hidden + hidden * hidden + 4 * hidden), "{} bytes", bytes.len());
    for key in [
        "aerodash.obs_layout",
        "aerodash.obs_frame",
        "aerodash.network_obs_layout",
        "aerodash.goal_frame_turn",
        "aerodash.action_map",
        "aerodash-policy-onnx/3",
        "goal_yaw_rad",
        "obs_world",
        "next_rel_goal_world",
        "next_rel_goal_goal",
        "has_next",
        PAIRS_JSON,
    ] {
        assert!(bytes.windows(key.len()).any(|w| w == key.as_bytes()), "{key} missing");
    }
    // An ONNX file is refused by `act` with a message naming the missing feature.
    let csv = dir.join("obs.csv");
    write_obs_csv(&csv, &[0.0; N], &[0.7]);
    let out = aerodash().arg("act").arg("--policy").arg(&model).arg("--obs").arg(&csv).output().unwrap();
    assert!(!out.status.success() && stderr(&out).contains("--features tract"), "{}", stderr(&out));
    keep_for_onnxruntime(&dir, name);
    let _ = std::fs::remove_dir_all(&dir);
}

#[cfg(feature = "tract")]
fn check_onnx_export(name: &str, hidden: usize, activation: nn::Activation, high_floor: bool) {
    let dir = temp_dir(name);
    let policy = make_policy(&dir, hidden, activation, high_floor, 17);
    let model = dir.join("policy.onnx");
    let out = export(&dir, "onnx", &model);
    assert!(stderr(&out).contains("read back with tract"), "{}", stderr(&out));
    keep_for_onnxruntime(&dir, name);

    // The model's structure, read back with tract's own protobuf types.
    use tract_onnx::prelude::Framework;
    let proto = tract_onnx::onnx().proto_model_for_path(&model).unwrap();
    assert!(proto.opset_import.iter().any(|o| o.domain.is_empty() && o.version >= 13), "{:?}", proto.opset_import);
    let graph = proto.graph.as_ref().unwrap();
    let names = |v: &[tract_onnx::pb::ValueInfoProto]| v.iter().map(|x| x.name.clone()).collect::<Vec<_>>();
    assert_eq!(names(&graph.input), ["obs_world", "goal_yaw_rad"]);
    assert_eq!(names(&graph.output), ["action", "action_normalised"]);
    // The turn is built from standard operators before the normaliser.
    let ops: Vec<&str> = graph.node.iter().map(|n| n.op_type.as_str()).collect();
    for op in ["Cos", "Sin", "Gather", "Round", "Div"] {
        assert!(ops.contains(&op), "no {op} node: {ops:?}");
    }
    let meta: std::collections::HashMap<String, String> =
        proto.metadata_props.iter().map(|e| (e.key.clone(), e.value.clone())).collect();
    for key in [
        "aerodash.obs_layout",
        "aerodash.network_obs_layout",
        "aerodash.goal_frame_turn",
        "aerodash.action_layout",
        "aerodash.vehicle",
        "aerodash.action_map",
        "aerodash.network",
    ] {
        let v: serde_json::Value =
            serde_json::from_str(meta.get(key).unwrap_or_else(|| panic!("metadata {key} missing"))).unwrap();
        assert!(!v.is_null(), "{key}");
    }
    assert_eq!(meta["aerodash.format"], "aerodash-policy-onnx/3");
    assert!(meta["aerodash.inputs"].contains("obs_world") && meta["aerodash.inputs"].contains("goal_yaw_rad"));
    assert!(meta["aerodash.inputs"].contains("[batch, 27]"), "{}", meta["aerodash.inputs"]);
    assert!(meta["aerodash.obs_frame"].starts_with("world:"), "{}", meta["aerodash.obs_frame"]);
    let layout: serde_json::Value = serde_json::from_str(&meta["aerodash.obs_layout"]).unwrap();
    assert_eq!(layout[0]["name"], "vel_world");
    assert_eq!(layout[4]["name"], "heading_world");
    assert_eq!(layout[5]["start"], 19);
    assert_eq!(
        layout[6],
        serde_json::json!({"name": "next_rel_goal_world", "start": 23, "len": 3, "unit": layout[6]["unit"]})
    );
    assert_eq!(layout[7], serde_json::json!({"name": "has_next", "start": 26, "len": 1, "unit": layout[7]["unit"]}));
    let network: serde_json::Value = serde_json::from_str(&meta["aerodash.network_obs_layout"]).unwrap();
    assert_eq!(network[0]["name"], "vel_goal");
    assert_eq!(network[6]["name"], "next_rel_goal_goal");
    let turn: serde_json::Value = serde_json::from_str(&meta["aerodash.goal_frame_turn"]).unwrap();
    assert_eq!(turn["pairs"], serde_json::json!(TURNED));
    assert_eq!(turn["heading_index"], 18);
    let vehicle: serde_json::Value = serde_json::from_str(&meta["aerodash.vehicle"]).unwrap();
    assert_eq!(vehicle["name"], sim::SimConfig::default().vehicle);
    assert!(vehicle["mass_kg"].as_f64().unwrap() > 0.0);
    let amap: serde_json::Value = serde_json::from_str(&meta["aerodash.action_map"]).unwrap();
    assert_eq!(amap["thrust_map"], "linear");
    assert_eq!(amap["thrust_min_mps2"], if high_floor { 6.0 } else { 2.0 });
    assert!(meta["aerodash.action_layout"].contains("m/s²") && meta["aerodash.action_layout"].contains("rad/s"));

    // Numbers: tract on a batch of random observations at every goal heading vs our forward pass.
    let rows = 300;
    let (obs, yaw) = observations(&policy, rows, 3);
    let (phys, norm) = run_tract(&model, &obs, &yaw, rows);
    let (want_phys, want_norm) = reference(&policy, &action_map(high_floor), &obs, &yaw, rows);
    max_abs_diff_by_heading(&format!("{name}: tract vs nn"), &phys, &want_phys, &yaw);
    let d_phys = max_abs_diff(&phys, &want_phys);
    let d_norm = max_abs_diff(&norm, &want_norm);
    assert!(d_phys <= 1e-5 && d_norm <= 1e-5, "{name}: max |Δ| action {d_phys:e}, normalised {d_norm:e}");
    // The graph turns the observation itself: on the goal-frame rows at heading 0 it gives the
    // same commands (up to its f32 Cos/Sin, an ulp from the f64 values rounded).
    let (phys_g, _) = run_tract(&model, &goal_frame(&obs, &yaw), &vec![0.0; rows], rows);
    let d_frame = max_abs_diff(&phys, &phys_g);
    assert!(d_frame <= 1e-5, "{name}: (obs_world, ψ) vs (goal frame, 0): {d_frame:e}");
    // And the heading is not ignored.
    let (phys_0, _) = run_tract(&model, &obs, &vec![0.0; rows], rows);
    assert!(max_abs_diff(&phys, &phys_0) > 1e-2, "{name}: the goal heading changes nothing");
    // The graph turns the next waypoint too: leaving it in the world frame changes the commands.
    let (phys_n, _) = run_tract(&model, &goal_frame_but_next_unturned(&obs, &yaw), &vec![0.0; rows], rows);
    let (moved, eligible) = rows_moved_by_the_next_waypoint_turn(&phys, &phys_n, &yaw);
    assert!(moved * 2 > eligible, "{name}: the next waypoint's turn moved {moved} of {eligible} commands");
    // The data cover the clamped and the interior part of the action range on every output.
    for j in 0..4 {
        let col: Vec<f32> = want_norm.iter().skip(j).step_by(4).copied().collect();
        assert!(
            col.iter().any(|v| v.abs() == 1.0) && col.iter().filter(|v| v.abs() < 0.99).count() > 30,
            "output {j}: {col:?}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn onnx_export_of_each_network_kind() {
    // 70 wide: one 64-tile + remainder in the policy crate; relu with a thrust floor of 2 m/s², tanh with 6 m/s².
    check_onnx_export("onnx_relu", 70, nn::Activation::Relu, false);
    check_onnx_export("onnx_tanh", 32, nn::Activation::Tanh, true);
}

#[test]
fn act_gives_the_same_commands_through_every_runtime() {
    let dir = temp_dir("act_runtimes");
    let policy = make_policy(&dir, 70, nn::Activation::Relu, false, 5);
    let (model, deploy) = (dir.join("p.onnx"), dir.join("p.safetensors"));
    export(&dir, "onnx", &model);
    let out = export(&dir, "safetensors", &deploy);
    assert!(stderr(&out).contains("read back with the policy crate"), "{}", stderr(&out));
    let rows = 200;
    let (obs, yaw) = observations(&policy, rows, 9);
    let csv = dir.join("obs.csv");
    write_obs_csv(&csv, &obs, &yaw);

    let by_dir = act(&dir, &csv, &dir.join("a_dir.csv"));
    let by_file = act(&dir.join("policy.safetensors"), &csv, &dir.join("a_file.csv"));
    let by_crate = act(&deploy, &csv, &dir.join("a_crate.csv"));
    // The directory runs our forward pass: exactly the in-test reference (f32 printed round-trip).
    let (want, _) = reference(&policy, &action_map(false), &obs, &yaw, rows);
    assert_eq!(by_dir, want);
    assert_eq!(by_file, want);
    #[cfg(feature = "tract")]
    {
        let by_onnx = act(&model, &csv, &dir.join("a_onnx.csv"));
        max_abs_diff_by_heading("act: tract vs nn", &by_onnx, &want, &yaw);
        let d_onnx = max_abs_diff(&by_onnx, &want);
        assert!(d_onnx <= 1e-5, "tract vs nn: {d_onnx:e}");
    }
    max_abs_diff_by_heading("act: policy crate vs nn", &by_crate, &want, &yaw);
    let d_crate = max_abs_diff(&by_crate, &want);
    assert!(d_crate <= 1e-5, "policy crate vs nn: {d_crate:e}");
    // The crate turns the observation itself: (obs_world, ψ) gives bit for bit what the
    // goal-frame observation gives at ψ = 0 (its sin/cos are std's rounded to f32).
    let csv_goal = dir.join("obs_goal_frame.csv");
    write_obs_csv(&csv_goal, &goal_frame(&obs, &yaw), &vec![0.0; rows]);
    assert_eq!(act(&deploy, &csv_goal, &dir.join("a_crate_goal.csv")), by_crate);
    // And at ψ = 0 on those rows the nn path gives the reference as well.
    assert_eq!(act(&dir, &csv_goal, &dir.join("a_dir_goal.csv")), want);
    // The goal heading is not ignored.
    let csv_zero = dir.join("obs_zero.csv");
    write_obs_csv(&csv_zero, &obs, &vec![0.0; rows]);
    assert!(max_abs_diff(&act(&deploy, &csv_zero, &dir.join("a_zero.csv")), &by_crate) > 1e-2);
    // Nor is the next waypoint's turn: the goal-frame rows with (23, 24) left in the world frame
    // give other commands on the rows that have a next waypoint.
    let csv_unturned = dir.join("obs_next_unturned.csv");
    write_obs_csv(&csv_unturned, &goal_frame_but_next_unturned(&obs, &yaw), &vec![0.0; rows]);
    let unturned = act(&deploy, &csv_unturned, &dir.join("a_next_unturned.csv"));
    let (moved, eligible) = rows_moved_by_the_next_waypoint_turn(&by_crate, &unturned, &yaw);
    assert!(eligible > 80 && moved * 2 > eligible, "the next waypoint's turn moved {moved} of {eligible} commands");
    // And rows without a next waypoint are the paper's observation with four zeros after it.
    assert!(
        (0..rows).any(|r| !has_next(r)) && obs.chunks_exact(N).enumerate().all(|(r, o)| has_next(r) == (o[26] == 1.0))
    );
    // The deployment file names its format, the C ABI version and the turn with the next
    // waypoint's pair.
    let p = aerodash_policy::Policy::from_bytes(&std::fs::read(&deploy).unwrap()).unwrap();
    assert_eq!(p.metadata("aerodash.format"), Some("aerodash-policy-deploy/3"));
    assert!(p.metadata("aerodash.inputs").unwrap().contains("C ABI version 3"));
    let turn: serde_json::Value = serde_json::from_str(p.metadata("aerodash.goal_frame_turn").unwrap()).unwrap();
    assert_eq!(turn["pairs"], serde_json::json!(TURNED));
    assert_eq!(p.sizes()[0], N);
    // Standard output when --out is left out.
    let out = run_ok(aerodash().arg("act").arg("--policy").arg(&deploy).arg("--obs").arg(&csv));
    assert_eq!(read_actions(&String::from_utf8_lossy(&out.stdout)), by_crate);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_input_is_refused_naming_the_row_column_or_field() {
    let dir = temp_dir("bad_input");
    make_policy(&dir, 8, nn::Activation::Relu, false, 1);
    let row = vec!["0.5"; N + 1].join(",");
    let header = format!("{},goal_yaw_rad", vec!["h"; N].join(","));
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "columns",
            format!("{header}\n{row}\n{}\n", vec!["1"; 26].join(",")),
            vec!["line 3", "26 columns, expected 28", "goal_yaw_rad"],
        ),
        // The observation alone, without the goal heading: refused naming the column.
        (
            "no_goal_heading",
            format!("{}\n{}\n", vec!["h"; N].join(","), vec!["1"; N].join(",")),
            vec!["no `goal_yaw_rad` column"],
        ),
        (
            "no_goal_heading_no_header",
            format!("{}\n", vec!["1"; N].join(",")),
            vec!["line 1: 27 columns, expected 28", "goal_yaw_rad"],
        ),
        // Rows of the 23 values without the next waypoint, with the goal heading.
        (
            "no_next_waypoint",
            format!("{}\n", vec!["1"; 24].join(",")),
            vec!["line 1: 24 columns, expected 28", "27 world-frame observation values"],
        ),
        (
            "number",
            format!("{row}\n{}\n", row.replacen("0.5", "abc", 5).replacen("abc", "0.5", 4)),
            vec!["line 2, column 5", "`abc`"],
        ),
        ("empty", format!("{header}\n"), vec!["no observation rows"]),
    ];
    for (name, text, needles) in cases {
        let csv = dir.join(format!("{name}.csv"));
        std::fs::write(&csv, text).unwrap();
        let out = aerodash().arg("act").arg("--policy").arg(&dir).arg("--obs").arg(&csv).output().unwrap();
        assert!(!out.status.success(), "{name} should fail");
        for n in needles {
            assert!(stderr(&out).contains(n), "{name}: stderr lacks `{n}`: {}", stderr(&out));
        }
    }
    let out =
        aerodash().arg("act").arg("--policy").arg(&dir).arg("--obs").arg(dir.join("missing.csv")).output().unwrap();
    assert!(!out.status.success() && stderr(&out).contains("cannot read the observations file"), "{}", stderr(&out));
    let good = dir.join("good.csv");
    std::fs::write(&good, &row).unwrap();
    let out = aerodash().arg("act").arg("--policy").arg(dir.join("nope")).arg("--obs").arg(&good).output().unwrap();
    assert!(!out.status.success() && stderr(&out).contains("--policy"), "{}", stderr(&out));
    // export: unknown format, missing policy, a policy of the wrong shape, bad config values.
    let out =
        aerodash().args(["export", "--format", "tflite", "--out", "x"]).arg("--policy").arg(&dir).output().unwrap();
    assert!(!out.status.success() && stderr(&out).contains("--format"), "{}", stderr(&out));
    let out = aerodash()
        .args(["export", "--format", "onnx", "--out"])
        .arg(dir.join("x.onnx"))
        .arg("--policy")
        .arg(dir.join("nope"))
        .output()
        .unwrap();
    assert!(!out.status.success() && stderr(&out).contains("no such file"), "{}", stderr(&out));
    let small = temp_dir("bad_input_shape");
    let mut actor = nn::Mlp::new(&[5, 4, 4], nn::Activation::Relu).unwrap();
    actor.params.iter_mut().for_each(|p| *p = 0.1);
    let narrow = nn::GaussianPolicy { actor, log_std: vec![0.0; 4], obs_norm: nn::RunningNorm::new(5, 5.0) };
    let export_small = || {
        aerodash()
            .args(["export", "--format", "onnx", "--out"])
            .arg(small.join("x.onnx"))
            .arg("--policy")
            .arg(&small)
            .output()
            .unwrap()
    };
    // A bare network file does not say what its inputs are: refused.
    narrow.save(&small.join("policy.safetensors")).unwrap();
    let out = export_small();
    assert!(!out.status.success() && stderr(&out).contains("no `aerodash_bundle`"), "{}", stderr(&out));
    // A bundle whose network does not take the 27 observations it describes: refused.
    save_bundle(&small, &narrow);
    let out = export_small();
    assert!(
        !out.status.success() && stderr(&out).contains("network widths") && stderr(&out).contains("5 → 4"),
        "{}",
        stderr(&out)
    );
    let out = aerodash()
        .args(["export", "--format", "safetensors", "--set", "task.action.thrust_max_mps2=5", "--out"])
        .arg(dir.join("x.safetensors"))
        .arg("--policy")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!out.status.success() && stderr(&out).contains("task.action.thrust_max_mps2"), "{}", stderr(&out));
    // A file that is not a deployment file is refused by the policy crate path with a reason.
    let out = aerodash().arg("act").arg("--policy").arg(&good).arg("--obs").arg(&good).output().unwrap();
    assert!(!out.status.success() && stderr(&out).contains("neither a directory"), "{}", stderr(&out));
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&small);
}

/// Where `cc` is, if anywhere on PATH.
fn which_cc() -> Option<PathBuf> {
    let out = Command::new("which").arg("cc").output().ok()?;
    out.status.success().then(|| PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()))
}

#[test]
fn the_c_example_prints_what_act_prints() {
    let Some(cc) = which_cc() else {
        eprintln!("skipped: no `cc` on this machine");
        return;
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    // The static library, built by a nested cargo in its own target dir (beside this build's), as
    // examples/c/Makefile does.
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_aerodash"));
    let target = bin.parent().and_then(Path::parent).unwrap().join("c-example");
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(["build", "--offline", "--release", "-p", "policy", "--target-dir"])
        .arg(&target)
        .current_dir(&root)
        .output()
        .unwrap();
    assert!(out.status.success(), "building the policy library failed: {}", stderr(&out));
    let lib = target.join("release/libaerodash_policy.a");
    assert!(lib.is_file(), "{} missing", lib.display());

    let dir = temp_dir("c_example");
    let demo = dir.join("policy_demo");
    let out = Command::new(cc)
        .args(["-O2", "-Wall", "-Wextra", "-Werror", "-std=c99"])
        .arg("-I")
        .arg(root.join("crates/policy/include"))
        .arg(root.join("examples/c/policy_demo.c"))
        .arg(&lib)
        .args(["-lpthread", "-ldl", "-lm", "-o"])
        .arg(&demo)
        .output()
        .unwrap();
    assert!(out.status.success(), "cc failed: {}", stderr(&out));

    let policy = make_policy(&dir, 16, nn::Activation::Relu, true, 23);
    let deploy = dir.join("p.safetensors");
    export(&dir, "safetensors", &deploy);
    let (obs, yaw) = observations(&policy, 50, 4);
    let csv = dir.join("obs.csv");
    write_obs_csv(&csv, &obs, &yaw);
    let out = run_ok(Command::new(&demo).arg(&deploy).arg(&csv));
    let from_c = read_actions(&String::from_utf8_lossy(&out.stdout));
    let from_act = act(&deploy, &csv, &dir.join("a.csv"));
    assert_eq!(from_c.len(), 50 * 4);
    // %.9g round-trips f32, so the C ABI must give exactly the crate's numbers.
    assert_eq!(from_c, from_act);
    let (want, _) = reference(&policy, &action_map(true), &obs, &yaw, 50);
    max_abs_diff_by_heading("C ABI vs nn", &from_c, &want, &yaw);
    assert!(max_abs_diff(&from_c, &want) <= 1e-5);
    // Errors come back through aerodash_policy_last_error.
    let out = Command::new(&demo).arg(&csv).arg(&csv).output().unwrap();
    assert!(!out.status.success() && stderr(&out).contains("aerodash_policy_new"), "{}", stderr(&out));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bench_policy_reports_its_figures() {
    let out = run_ok(aerodash().args(["bench", "policy", "--quick", "--json"]));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let mut keys = vec!["policy_inference_us", "policy_nn_forward_us"];
    if cfg!(feature = "tract") {
        keys.push("policy_tract_us");
    } else {
        assert!(v.get("policy_tract_us").is_none(), "{v}");
    }
    for k in keys {
        let x = v[k].as_f64().unwrap_or_else(|| panic!("{k} missing: {v}"));
        assert!(x > 0.0 && x.is_finite(), "{k} = {x}");
    }
}

#[test]
fn compressed_observations_give_the_same_commands_through_every_runtime() {
    // nn.obs_asinh_scale on velocity (1 m/s), position and the next waypoint (1 m): nn, tract
    // (Asinh node) and the no_std policy crate (its own asinh) must agree, also on raw values far
    // out (±30 m).
    let dir = temp_dir("act_compressed");
    let mut policy = make_policy(&dir, 70, nn::Activation::Relu, false, 29);
    let mut scale = vec![0.0f32; N];
    for j in (0..3).chain(12..15).chain(23..26) {
        scale[j] = 1.0;
    }
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(30);
    let mut norm = nn::RunningNorm::new(N, 5.0);
    norm.asinh_scale = scale;
    // The next waypoint's offset spread like the position error (±13..15 m).
    let spread = |j: usize| 1.0 + if (23..26).contains(&j) { j - 11 } else { j } as f32;
    let data: Vec<f32> = (0..N * 200).map(|i| rng.random_range(-1.0f32..1.0) * spread(i % N)).collect();
    norm.update(&data, 200);
    policy.obs_norm = norm;
    save_bundle(&dir, &policy);
    let (model, deploy) = (dir.join("p.onnx"), dir.join("p.safetensors"));
    export(&dir, "onnx", &model);
    export(&dir, "safetensors", &deploy);
    let rows = 200;
    let (mut obs, yaw) = observations(&policy, rows, 31);
    for r in 0..rows {
        let next = if has_next(r) { 23..26 } else { 0..0 };
        for j in (0..3).chain(12..15).chain(next) {
            obs[r * N + j] = rng.random_range(-30.0f32..30.0) * if r % 2 == 0 { 1.0 } else { 0.01 };
        }
    }
    let csv = dir.join("obs.csv");
    write_obs_csv(&csv, &obs, &yaw);
    let (want, _) = reference(&policy, &action_map(false), &obs, &yaw, rows);
    let by_dir = act(&dir, &csv, &dir.join("a_dir.csv"));
    assert_eq!(by_dir, want);
    #[cfg(feature = "tract")]
    {
        let by_onnx = act(&model, &csv, &dir.join("a_onnx.csv"));
        max_abs_diff_by_heading("compressed: tract vs nn", &by_onnx, &want, &yaw);
        let d_onnx = max_abs_diff(&by_onnx, &want);
        assert!(d_onnx <= 1e-4, "tract vs nn: {d_onnx:e}");
    }
    keep_for_onnxruntime(&dir, "onnx_compressed");
    let by_crate = act(&deploy, &csv, &dir.join("a_crate.csv"));
    max_abs_diff_by_heading("compressed: policy crate vs nn", &by_crate, &want, &yaw);
    let d_crate = max_abs_diff(&by_crate, &want);
    assert!(d_crate <= 1e-4, "policy crate vs nn: {d_crate:e}");
    // The compression changes the commands (it is really applied).
    let mut plain = policy.clone();
    plain.obs_norm.asinh_scale.clear();
    let (uncompressed, _) = reference(&plain, &action_map(false), &obs, &yaw, rows);
    assert!(max_abs_diff(&uncompressed, &want) > 1e-2);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The README's deployment commands, run as written from the repository root: both exports of the
/// shipped policy and `act` on the example observations through the deployment file, which agrees
/// with the policy directory's own forward pass.
#[test]
fn readme_deployment_commands_run_as_written() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = temp_dir("readme_deploy");
    let run = |args: &[&str]| run_ok(aerodash().current_dir(&root).args(args));
    let (onnx, deploy, acts) = (dir.join("policy.onnx"), dir.join("policy.safetensors"), dir.join("act.csv"));
    let s = |p: &Path| p.to_str().unwrap().to_string();
    run(&["export", "--policy", "policies/s2s", "--format", "onnx", "--out", &s(&onnx)]);
    run(&["export", "--policy", "policies/s2s", "--format", "safetensors", "--out", &s(&deploy)]);
    run(&["act", "--policy", &s(&deploy), "--obs", "data/examples/obs.csv", "--out", &s(&acts)]);
    let by_crate = read_actions(&std::fs::read_to_string(&acts).unwrap());
    assert_eq!(by_crate.len(), 3 * 4);
    let own = dir.join("own.csv");
    run(&["act", "--policy", "policies/s2s", "--obs", "data/examples/obs.csv", "--out", &s(&own)]);
    let by_dir = read_actions(&std::fs::read_to_string(&own).unwrap());
    assert!(max_abs_diff(&by_crate, &by_dir) < 1e-4, "{by_crate:?} vs {by_dir:?}");
    // Near hover at 1 m from the goal: a thrust near g, finite rates.
    assert!((by_crate[0] - 9.8).abs() < 5.0 && by_crate.iter().all(|v| v.is_finite()), "{by_crate:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
