//! The export formats: a trained policy as a self-contained file for flight software
//! (`aerodash export --policy DIR --format onnx|safetensors --out FILE`).
//!
//! Both formats carry the same computation, (27-value world-frame observation `obs_world` of
//! `task::obs::observe_world`, goal heading `goal_yaw_rad`) → 4 commands in physical units
//! (docs/DEPLOYMENT.md): first the goal frame `obs = to_goal_frame(obs_world, ψ_g)` (each pair of
//! `task::obs::GOAL_TURN_PAIRS` — velocity, attitude columns, position error and the next waypoint
//! relative to the goal — rotated by `R_z(ψ_g)ᵀ`, `(c·x + s·y, c·y − s·x)` with `c = cos ψ_g`,
//! `s = sin ψ_g`, and index 18 `wrap(obs_world[18] − ψ_g)`), then
//! `x = clip((comp(obs) − mean)·inv_std, ±c)` (`comp`: the optional per-observation compression
//! `s·asinh(obs/s)`, `nn.obs_asinh_scale`), hidden `h = relu(h·W + b)` (or tanh), `y = h·W + b`,
//! `a = finite(y) ? clip(y, −1, 1) : 0` (`action_normalised`), and
//! `action = clamp(max(a,0)·scale_pos + min(a,0)·scale_neg + offset, action_min, action_max)`,
//! the action map of `task::action` (collective mass-normalised thrust m/s², body rates rad/s).
//! - `onnx`: an ONNX model (opset [`ONNX_OPSET`]) with inputs `obs_world` `[batch, 27]` and
//!   `goal_yaw_rad` `[batch, 1]` and outputs `action` and `action_normalised` `[batch, 4]`, written
//!   by the hand-made encoder in [`crate::onnx`]; the turn is made of standard operators (`Cos`,
//!   `Sin`, `Gather`, `Mul`, `Add`, and `Sub`, `Div`, `Round` for the wrap); the observation
//!   layouts, units, vehicle and action map are in its `metadata_props`.
//! - `safetensors`: the deployment file the no_std `policy` crate (`aerodash_policy`) loads, whose
//!   `act(obs_world, goal_yaw_rad, …)` makes the same turn; its layout is documented in that crate.
//!   The same metadata is in its `__metadata__`.
//!
//! Both are checked after writing: the file is read back (tract for ONNX, the `policy` crate for
//! safetensors) and compared with `task::obs::to_goal_frame` + the `nn` forward pass +
//! `task::ActionMap` on 64 observations at as many goal headings.

use crate::onnx;
use crate::DeployError;
use rand::{RngExt, SeedableRng};

type Result<T> = std::result::Result<T, DeployError>;

/// ONNX operator set of the exported model (Clip takes its bounds as inputs from opset 11 on).
pub const ONNX_OPSET: i64 = 17;
/// ONNX IR version matching opset 17.
pub const ONNX_IR_VERSION: i64 = 8;
/// `aerodash.format` of an exported ONNX model: version 3 takes `obs_world` `[batch, 27]` (with the
/// next waypoint) and `goal_yaw_rad` (version 1 took the goal-frame observation `obs`, version 2 the
/// 23-value world-frame observation).
pub const ONNX_FORMAT: &str = "aerodash-policy-onnx/3";
/// Index of the heading in the observation (world heading in, relative heading to the network).
pub const HEADING_INDEX: usize = 18;
/// First index of the previous action (4 values, in [−1, 1]).
const PREV_ACTION_START: usize = 19;
/// First index of the next waypoint relative to the goal (3 values, m).
const NEXT_START: usize = 23;
/// Index of `has_next` (1 when a next waypoint exists, else 0).
const HAS_NEXT_INDEX: usize = 26;
/// Names and units of the four outputs, in order.
pub const ACTION_LAYOUT: [(&str, &str); 4] = [
    ("thrust_mps2", "collective mass-normalised thrust, m/s²"),
    ("omega_x_body_rad_s", "body rate command about body x, rad/s"),
    ("omega_y_body_rad_s", "body rate command about body y, rad/s"),
    ("omega_z_body_rad_s", "body rate command about body z, rad/s"),
];

/// A policy in the form both export formats carry (f32, as evaluated).
#[derive(Debug, Clone, PartialEq)]
pub struct Deployment {
    /// Layer sizes [27, hidden…, 4].
    pub sizes: Vec<usize>,
    /// Activation of the hidden layers (the output layer is linear).
    pub activation: nn::Activation,
    /// Per-observation compression scale `s` (`obs → s·asinh(obs/s)` before the normaliser; 0:
    /// none); empty when the policy has none.
    pub obs_asinh_scale: Vec<f32>,
    /// Normaliser mean per observation (observation units, after compression).
    pub obs_mean: Vec<f32>,
    /// 1/σ per observation, σ = √(var + 1e-8) (the normaliser's coefficients).
    pub obs_inv_std: Vec<f32>,
    /// Normalised observations are clipped to ±this (standard deviations).
    pub obs_clip: f32,
    /// Per layer, `in × out` row-major.
    pub weights: Vec<Vec<f32>>,
    /// Per layer, the `out` biases.
    pub biases: Vec<Vec<f32>>,
    /// Action map: physical units per unit of positive action [m/s², rad/s ×3], see the module docs.
    pub scale_pos: [f32; 4],
    /// Physical units per unit of negative action [m/s², rad/s ×3].
    pub scale_neg: [f32; 4],
    /// Command at zero action [m/s², rad/s ×3].
    pub offset: [f32; 4],
    /// Lower bound of each command [m/s², rad/s ×3].
    pub action_min: [f32; 4],
    /// Upper bound of each command [m/s², rad/s ×3].
    pub action_max: [f32; 4],
    /// `aerodash.*` metadata entries (both formats).
    pub metadata: Vec<(String, String)>,
}

impl Deployment {
    /// The deployment of a policy bundle: its network, normaliser and action map, with its spec
    /// (observation, vehicle, control period) in the metadata.
    pub fn new(bundle: &task::PolicyBundle) -> Result<Self> {
        let (policy, spec) = (&bundle.policy, &bundle.spec);
        let map = &spec.action_map;
        let vehicle = &spec.vehicle.params;
        let od = spec.observation.dim;
        if spec.observation.frame != task::ObsFrame::Goal.name() || od != task::OBS_DIM {
            return Err(DeployError::Invalid(format!(
                "the policy takes a {}-value observation in the `{}` frame; the deployment formats turn the \
                 {}-value world-frame observation into the `{}` frame",
                od,
                spec.observation.frame,
                task::OBS_DIM,
                task::ObsFrame::Goal.name()
            )));
        }
        let (mean, inv_std) = policy.obs_norm.coefficients();
        let actor = &policy.actor;
        let (scale_pos, scale_neg, offset, action_min, action_max) = action_coefficients(map)?;
        let header = policy.header();
        let mut d = Self {
            sizes: actor.sizes().to_vec(),
            activation: actor.activation(),
            obs_asinh_scale: policy.obs_norm.asinh_scale.clone(),
            obs_mean: mean,
            obs_inv_std: inv_std,
            obs_clip: policy.obs_norm.clip,
            weights: (0..actor.num_layers()).map(|l| actor.weight(l).to_vec()).collect(),
            biases: (0..actor.num_layers()).map(|l| actor.bias(l).to_vec()).collect(),
            scale_pos,
            scale_neg,
            offset,
            action_min,
            action_max,
            metadata: Vec::new(),
        };
        let obs_layout: Vec<serde_json::Value> = task::obs::OBS_WORLD_LAYOUT
            .iter()
            .map(|(name, start, len, unit)| serde_json::json!({"name": name, "start": start, "len": len, "unit": unit}))
            .collect();
        let network_obs_layout: Vec<serde_json::Value> = spec
            .observation
            .layout
            .iter()
            .map(|b| serde_json::json!({"name": b.name, "start": b.start, "len": b.len, "unit": b.unit}))
            .collect();
        let action_layout: Vec<serde_json::Value> = ACTION_LAYOUT
            .iter()
            .enumerate()
            .map(|(i, (name, unit))| serde_json::json!({"name": name, "index": i, "unit": unit}))
            .collect();
        let (_, f_max) = vehicle.motor_thrust_range_n();
        let meta = [
            ("aerodash.activation", activation_name(d.activation).to_string()),
            (
                "aerodash.outputs",
                "action: float32 [batch, 4], the command in physical units (aerodash.action_layout); \
                 action_normalised: float32 [batch, 4], the sanitised network action in [-1, 1], which the \
                 next observation's prev_action block must hold"
                    .to_string(),
            ),
            ("aerodash.obs_layout", serde_json::Value::Array(obs_layout).to_string()),
            (
                "aerodash.obs_frame",
                "world: obs_world holds the state estimate in the ENU world frame (z up): velocity, the rotation \
                 matrix body→world and p − p_goal in the world frame, body rates in the body frame, the heading \
                 atan2(R10 − R01, R00 + R11) of that matrix, the previous action, p_next − p_goal of the waypoint \
                 after the goal in the world frame (0 when the goal is the last) and has_next (1 or 0), as in \
                 aerodash.obs_layout; the policy turns it into \
                 the goal frame with goal_yaw_rad (aerodash.goal_frame_turn) and the network never sees \
                 world-frame values"
                    .to_string(),
            ),
            ("aerodash.network_obs_layout", serde_json::Value::Array(network_obs_layout).to_string()),
            (
                "aerodash.network_obs_frame",
                format!(
                    "{}: the world turned about z by the goal heading; velocity, rotation, position and next-waypoint \
                     blocks in that frame, heading relative to the goal's, as in aerodash.network_obs_layout",
                    spec.observation.frame
                ),
            ),
            (
                "aerodash.goal_frame_turn",
                serde_json::json!({
                    "c": "cos(goal_yaw_rad)",
                    "s": "sin(goal_yaw_rad)",
                    "pairs": task::obs::GOAL_TURN_PAIRS,
                    "x": "c*obs_world[x] + s*obs_world[y]",
                    "y": "c*obs_world[y] - s*obs_world[x]",
                    "heading_index": HEADING_INDEX,
                    "heading": "d - 2*pi*round_half_even(d / (2*pi)), d = obs_world[18] - goal_yaw_rad (float32)",
                    "other_indices": "unchanged",
                })
                .to_string(),
            ),
            ("aerodash.action_layout", serde_json::Value::Array(action_layout).to_string()),
            (
                "aerodash.action_map",
                serde_json::json!({
                    "thrust_map": "linear",
                    "thrust_min_mps2": map.thrust_min_mps2,
                    "thrust_hover_mps2": map.thrust_hover_mps2,
                    "thrust_max_mps2": map.thrust_max_mps2,
                    "rate_max_body_rad_s": map.rate_max_body_rad_s,
                })
                .to_string(),
            ),
            (
                "aerodash.vehicle",
                serde_json::json!({
                    "name": spec.vehicle.name,
                    "mass_kg": vehicle.mass_kg,
                    "inertia_kg_m2": vehicle.inertia_kg_m2,
                    "arm_length_m": vehicle.arm_length_m,
                    "max_thrust_mps2": 4.0 * f_max / vehicle.mass_kg,
                    "gravity_mps2": vehicle.gravity_mps2,
                })
                .to_string(),
            ),
            (
                "aerodash.network",
                serde_json::json!({"sizes": header.sizes, "activation": header.activation, "obs_clip": header.obs_clip}).to_string(),
            ),
            ("aerodash.control_period_s", format!("{}", spec.control_period_s)),
            (task::BUNDLE_KEY, spec.metadata().1),
            ("aerodash.producer", format!("aerodash {}", env!("CARGO_PKG_VERSION"))),
        ];
        d.metadata = meta.into_iter().map(|(k, v)| (k.to_string(), v)).collect();
        Ok(d)
    }

    /// The ONNX model (see the module docs for the graph).
    pub fn to_onnx(&self) -> onnx::Model {
        let mut g = Graph::default();
        let scalar = |name: &str, v: f32| onnx::Tensor {
            name: name.into(),
            dims: vec![],
            data: onnx::TensorData::Float(vec![v]),
        };
        let vector = |name: &str, v: &[f32]| onnx::Tensor {
            name: name.into(),
            dims: vec![v.len() as i64],
            data: onnx::TensorData::Float(v.to_vec()),
        };
        g.init.push(vector("obs_mean", &self.obs_mean));
        g.init.push(vector("obs_inv_std", &self.obs_inv_std));
        g.init.push(scalar("obs_clip_min", -self.obs_clip));
        g.init.push(scalar("obs_clip_max", self.obs_clip));
        goal_frame_nodes(&mut g);
        let mut obs_in = "obs";
        if !self.obs_asinh_scale.is_empty() {
            // c(o) = o + m·(s·asinh(o/s) − o), m = 1 where s > 0 (s replaced by 1 where it is 0).
            let safe: Vec<f32> = self.obs_asinh_scale.iter().map(|&s| if s > 0.0 { s } else { 1.0 }).collect();
            let mask: Vec<f32> = self.obs_asinh_scale.iter().map(|&s| if s > 0.0 { 1.0 } else { 0.0 }).collect();
            g.init.push(vector("obs_asinh_scale", &safe));
            g.init.push(vector("obs_asinh_mask", &mask));
            g.node("Div", &["obs", "obs_asinh_scale"], "obs_over_scale");
            g.node("Asinh", &["obs_over_scale"], "obs_asinh");
            g.node("Mul", &["obs_asinh", "obs_asinh_scale"], "obs_asinh_scaled");
            g.node("Sub", &["obs_asinh_scaled", "obs"], "obs_asinh_delta");
            g.node("Mul", &["obs_asinh_delta", "obs_asinh_mask"], "obs_asinh_masked");
            g.node("Add", &["obs", "obs_asinh_masked"], "obs_compressed");
            obs_in = "obs_compressed";
        }
        g.node("Sub", &[obs_in, "obs_mean"], "obs_centred");
        g.node("Mul", &["obs_centred", "obs_inv_std"], "obs_scaled");
        g.node("Clip", &["obs_scaled", "obs_clip_min", "obs_clip_max"], "obs_normalised");
        let mut x = "obs_normalised".to_string();
        let n = self.weights.len();
        for l in 0..n {
            let (fi, fo) = (self.sizes[l], self.sizes[l + 1]);
            let (w, b) = (format!("layer.{l}.weight"), format!("layer.{l}.bias"));
            g.init.push(onnx::Tensor {
                name: w.clone(),
                dims: vec![fi as i64, fo as i64],
                data: onnx::TensorData::Float(self.weights[l].clone()),
            });
            g.init.push(vector(&b, &self.biases[l]));
            let (mm, lin) = (format!("layer.{l}.matmul"), format!("layer.{l}.linear"));
            g.node("MatMul", &[&x, &w], &mm);
            g.node("Add", &[&mm, &b], &lin);
            x = lin;
            if l + 1 < n {
                let (op, out) = match self.activation {
                    nn::Activation::Relu => ("Relu", format!("layer.{l}.relu")),
                    nn::Activation::Tanh => ("Tanh", format!("layer.{l}.tanh")),
                };
                g.node(op, &[&x], &out);
                x = out;
            }
        }
        // Sanitise as task::action::sanitize: non-finite → 0, else clamp to [−1, 1].
        g.init.push(scalar("zero", 0.0));
        g.init.push(scalar("minus_one", -1.0));
        g.init.push(scalar("one", 1.0));
        g.node("IsNaN", &[&x], "action_is_nan");
        g.node("IsInf", &[&x], "action_is_inf");
        g.node("Or", &["action_is_nan", "action_is_inf"], "action_not_finite");
        g.node("Clip", &[&x, "minus_one", "one"], "action_clipped");
        g.node("Where", &["action_not_finite", "zero", "action_clipped"], "action_normalised");
        // The action map.
        g.init.push(vector("action_scale_pos", &self.scale_pos));
        g.init.push(vector("action_scale_neg", &self.scale_neg));
        g.init.push(vector("action_offset", &self.offset));
        g.init.push(vector("action_min", &self.action_min));
        g.init.push(vector("action_max", &self.action_max));
        g.node("Max", &["action_normalised", "zero"], "action_pos");
        g.node("Min", &["action_normalised", "zero"], "action_neg");
        g.node("Mul", &["action_pos", "action_scale_pos"], "action_pos_scaled");
        g.node("Mul", &["action_neg", "action_scale_neg"], "action_neg_scaled");
        g.node("Add", &["action_pos_scaled", "action_neg_scaled"], "action_scaled");
        g.node("Add", &["action_scaled", "action_offset"], "action_mapped");
        g.node("Max", &["action_mapped", "action_min"], "action_above_min");
        g.node("Min", &["action_above_min", "action_max"], "action");

        let batch = || onnx::Dim::Symbolic("batch".into());
        let act_dims = vec![batch(), onnx::Dim::Fixed(task::ACT_DIM as i64)];
        onnx::Model {
            ir_version: ONNX_IR_VERSION,
            opset: ONNX_OPSET,
            producer_name: "aerodash".into(),
            producer_version: env!("CARGO_PKG_VERSION").into(),
            doc: format!(
                "Aerodash minimum-time quadrotor policy {:?}: world-frame observation ({}) and goal heading → \
                 collective thrust [m/s²] and body rates [rad/s]. Goal-frame turn, normalisation, MLP and action \
                 map included; see metadata_props.",
                self.sizes, self.sizes[0]
            ),
            graph_name: "aerodash_policy".into(),
            nodes: g.nodes,
            initializers: g.init,
            inputs: vec![
                onnx::ValueInfo {
                    name: "obs_world".into(),
                    dims: vec![batch(), onnx::Dim::Fixed(self.sizes[0] as i64)],
                    doc: "world-frame observation (ENU, z up), layout in metadata aerodash.obs_layout".into(),
                },
                onnx::ValueInfo {
                    name: "goal_yaw_rad".into(),
                    dims: vec![batch(), onnx::Dim::Fixed(1)],
                    doc: "goal heading [rad]; the graph turns obs_world into the goal frame by it".into(),
                },
            ],
            outputs: vec![
                onnx::ValueInfo {
                    name: "action".into(),
                    dims: act_dims.clone(),
                    doc: "thrust [m/s², mass-normalised], body rates x, y, z [rad/s]".into(),
                },
                onnx::ValueInfo {
                    name: "action_normalised".into(),
                    dims: act_dims,
                    doc: "sanitised network action in [-1, 1] (the next observation's prev_action)".into(),
                },
            ],
            metadata: [
                ("aerodash.format".to_string(), ONNX_FORMAT.to_string()),
                (
                    "aerodash.inputs".to_string(),
                    format!(
                        "obs_world: float32 [batch, {}], the world-frame observation (layout in aerodash.obs_layout); \
                         goal_yaw_rad: float32 [batch, 1], the goal heading in rad",
                        self.sizes[0]
                    ),
                ),
            ]
            .into_iter()
            .chain(self.metadata.iter().cloned())
            .collect(),
        }
    }

    /// The deployment file of the `policy` crate (layout documented there).
    pub fn to_safetensors(&self) -> Result<Vec<u8>> {
        let mut w = nn::io::TensorWriter::new();
        w.f32("obs_mean", &[self.obs_mean.len()], &self.obs_mean);
        w.f32("obs_inv_std", &[self.obs_inv_std.len()], &self.obs_inv_std);
        w.f32("obs_clip", &[1], &[self.obs_clip]);
        if !self.obs_asinh_scale.is_empty() {
            w.f32("obs_asinh_scale", &[self.obs_asinh_scale.len()], &self.obs_asinh_scale);
        }
        for l in 0..self.weights.len() {
            w.f32(&format!("layer.{l}.weight"), &[self.sizes[l], self.sizes[l + 1]], &self.weights[l]);
            w.f32(&format!("layer.{l}.bias"), &[self.sizes[l + 1]], &self.biases[l]);
        }
        for (name, v) in [
            ("action_scale_pos", &self.scale_pos),
            ("action_scale_neg", &self.scale_neg),
            ("action_offset", &self.offset),
            ("action_min", &self.action_min),
            ("action_max", &self.action_max),
        ] {
            w.f32(name, &[4], v);
        }
        w.metadata.insert(aerodash_policy::FORMAT_KEY.into(), aerodash_policy::FORMAT.into());
        w.metadata.insert(
            "aerodash.inputs".into(),
            format!(
                "obs_world: {} float32, the world-frame observation (layout in aerodash.obs_layout); goal_yaw_rad: \
                 float32, the goal heading in rad (aerodash_policy::Policy::act, aerodash_policy_act of the C ABI \
                 version {})",
                self.sizes[0],
                aerodash_policy::ffi::ABI_VERSION
            ),
        );
        for (k, v) in &self.metadata {
            w.metadata.insert(k.clone(), v.clone());
        }
        Ok(w.to_bytes()?)
    }
}

/// The activation's name in the metadata and the ONNX graph (`relu`, `tanh`).
pub fn activation_name(a: nn::Activation) -> &'static str {
    match a {
        nn::Activation::Relu => "relu",
        nn::Activation::Tanh => "tanh",
    }
}

/// Nodes and initializers under construction.
#[derive(Default)]
struct Graph {
    nodes: Vec<onnx::Node>,
    init: Vec<onnx::Tensor>,
}

impl Graph {
    fn node(&mut self, op: &str, inputs: &[&str], output: &str) {
        self.nodes.push(onnx::Node {
            op_type: op.into(),
            name: format!("{op}:{output}"),
            inputs: inputs.iter().map(|s| s.to_string()).collect(),
            outputs: vec![output.into()],
            int_attributes: Vec::new(),
        });
    }

    /// `Gather(data, indices, axis = 1)`: columns of a `[batch, n]` value.
    fn gather_columns(&mut self, data: &str, indices: &str, output: &str) {
        self.node("Gather", &[data, indices], output);
        self.nodes.last_mut().expect("just pushed").int_attributes.push(("axis".into(), 1));
    }
}

/// The goal-frame turn as graph nodes: `obs_world` `[batch, 27]` and `goal_yaw_rad` `[batch, 1]`
/// → `obs` `[batch, 27]`, value for value `task::obs::to_goal_frame` (up to the runtime's f32
/// `Cos`/`Sin`), on every pair of `task::obs::GOAL_TURN_PAIRS` (the next waypoint's (23, 24)
/// included):
///
/// - `obs_turned = obs_world·(keep + c·pair) + s·(Gather(obs_world, swap)·sign)`, `keep` 1 on the
///   values not turned and 0 on the pairs and the heading, `pair` 1 on the pairs, `swap` exchanging
///   each pair's indices and `sign` +1 on x, −1 on y, 0 elsewhere: on a pair `c·x + s·y` and
///   `c·y − s·x` with the roundings of the reference (`Gather` moves values without arithmetic);
/// - the heading `wrap(obs_world[18] − ψ_g) = d − 2π·Round(d / 2π)` (`Round`: half to even), or
///   `obs_world[18]` itself where ψ_g = 0 (`Where(Equal(ψ_g, 0), …)`: the reference copies the
///   observation at ψ_g = 0, which differs from the wrap only for a heading outside [−π, π]), added
///   into slot 18 through a one-hot row.
fn goal_frame_nodes(g: &mut Graph) {
    let n = task::OBS_DIM;
    let float = |name: &str, dims: Vec<i64>, v: Vec<f32>| onnx::Tensor {
        name: name.into(),
        dims,
        data: onnx::TensorData::Float(v),
    };
    let int64 = |name: &str, v: Vec<i64>| onnx::Tensor {
        name: name.into(),
        dims: vec![v.len() as i64],
        data: onnx::TensorData::Int64(v),
    };
    let (mut keep, mut pair, mut sign, mut onehot) = (vec![1.0f32; n], vec![0.0f32; n], vec![0.0f32; n], vec![0.0; n]);
    let mut swap: Vec<i64> = (0..n as i64).collect();
    for (x, y) in task::obs::GOAL_TURN_PAIRS {
        keep[x] = 0.0;
        keep[y] = 0.0;
        pair[x] = 1.0;
        pair[y] = 1.0;
        sign[x] = 1.0;
        sign[y] = -1.0;
        swap[x] = y as i64;
        swap[y] = x as i64;
    }
    keep[HEADING_INDEX] = 0.0;
    onehot[HEADING_INDEX] = 1.0;
    g.init.push(float("goal_turn_keep", vec![n as i64], keep));
    g.init.push(float("goal_turn_pair", vec![n as i64], pair));
    g.init.push(float("goal_turn_sign", vec![n as i64], sign));
    g.init.push(float("goal_heading_onehot", vec![n as i64], onehot));
    g.init.push(float("two_pi", vec![], vec![std::f32::consts::TAU]));
    g.init.push(float("goal_yaw_zero", vec![], vec![0.0]));
    g.init.push(int64("goal_turn_swap", swap));
    g.init.push(int64("goal_heading_index", vec![HEADING_INDEX as i64]));
    g.node("Cos", &["goal_yaw_rad"], "goal_cos");
    g.node("Sin", &["goal_yaw_rad"], "goal_sin");
    g.node("Mul", &["goal_cos", "goal_turn_pair"], "goal_turn_cos");
    g.node("Add", &["goal_turn_keep", "goal_turn_cos"], "goal_turn_factor");
    g.node("Mul", &["obs_world", "goal_turn_factor"], "obs_turn_c");
    g.gather_columns("obs_world", "goal_turn_swap", "obs_swapped");
    g.node("Mul", &["obs_swapped", "goal_turn_sign"], "obs_swapped_signed");
    g.node("Mul", &["obs_swapped_signed", "goal_sin"], "obs_turn_s");
    g.node("Add", &["obs_turn_c", "obs_turn_s"], "obs_turned");
    g.gather_columns("obs_world", "goal_heading_index", "heading_world");
    g.node("Sub", &["heading_world", "goal_yaw_rad"], "heading_delta");
    g.node("Div", &["heading_delta", "two_pi"], "heading_turns");
    g.node("Round", &["heading_turns"], "heading_turns_rounded");
    g.node("Mul", &["heading_turns_rounded", "two_pi"], "heading_wound");
    g.node("Sub", &["heading_delta", "heading_wound"], "heading_wrapped");
    g.node("Equal", &["goal_yaw_rad", "goal_yaw_zero"], "goal_yaw_is_zero");
    g.node("Where", &["goal_yaw_is_zero", "heading_world", "heading_wrapped"], "heading_rel_goal");
    g.node("Mul", &["heading_rel_goal", "goal_heading_onehot"], "heading_slot");
    g.node("Add", &["obs_turned", "heading_slot"], "obs");
}

type Coefficients = ([f32; 4], [f32; 4], [f32; 4], [f32; 4], [f32; 4]);

/// (scale_pos, scale_neg, offset, min, max) of `clamp(max(a,0)·scale_pos + min(a,0)·scale_neg +
/// offset, min, max)` reproducing `map` for sanitised actions; checked against `ActionMap::map` on
/// a grid, so a map this form cannot express is refused instead of exported wrongly.
pub fn action_coefficients(map: &task::ActionMap) -> Result<Coefficients> {
    let g = map.thrust_hover_mps2;
    let (tmin, tmax) = (map.thrust_min_mps2, map.thrust_max_mps2);
    let r = map.rate_max_body_rad_s;
    let (up, down) = (tmax - g, tmax - g);
    let f = |v: [f64; 4]| v.map(|x| x as f32);
    let c = (
        f([up, r[0], r[1], r[2]]),
        f([down, r[0], r[1], r[2]]),
        f([g, 0.0, 0.0, 0.0]),
        f([tmin, -r[0], -r[1], -r[2]]),
        f([tmax, r[0], r[1], r[2]]),
    );
    for i in 0..=200 {
        let a = -1.0 + i as f64 * 0.01;
        let raw = [a, a, -a, 0.5 * a];
        let (thrust, rates, applied) = map.map(raw);
        let want = [thrust, rates[0], rates[1], rates[2]];
        let got = apply_map(&c, applied.map(|x| x as f32));
        for j in 0..4 {
            if (got[j] as f64 - want[j]).abs() > 1e-4 * (1.0 + want[j].abs()) {
                return Err(DeployError::Invalid(format!(
                    "the action map {map:?} cannot be exported: at a = {a}, output {j} is {} instead of {}",
                    got[j], want[j]
                )));
            }
        }
    }
    Ok(c)
}

/// The exported action map on a sanitised action (f32, in the order the graph computes it).
pub fn apply_map(c: &Coefficients, a: [f32; 4]) -> [f32; 4] {
    let (sp, sn, off, lo, hi) = c;
    std::array::from_fn(|j| ((a[j].max(0.0) * sp[j] + a[j].min(0.0) * sn[j]) + off[j]).clamp(lo[j], hi[j]))
}

/// The goal-frame observations (`task::obs::to_goal_frame`, what the network takes) of
/// `rows × 27` world-frame observations, row `r` turned by `goal_yaw_rad[r]`.
pub fn goal_frame_observations(obs_world: &[f32], goal_yaw_rad: &[f32]) -> Vec<f32> {
    let n = task::OBS_DIM;
    debug_assert_eq!(obs_world.len(), goal_yaw_rad.len() * n);
    let mut out = vec![0.0f32; obs_world.len()];
    for ((w, g), &psi) in obs_world.chunks_exact(n).zip(out.chunks_exact_mut(n)).zip(goal_yaw_rad) {
        task::obs::to_goal_frame(w, psi, g);
    }
    out
}

/// Our own forward pass: `task::obs::to_goal_frame`, the `nn` actor and `task::ActionMap` (f64);
/// `rows × 4` commands for `rows × 27` world-frame observations and `rows` goal headings [rad]
/// (the reference every exported runtime is compared with).
pub fn reference_actions(
    policy: &nn::GaussianPolicy,
    map: &task::ActionMap,
    obs_world: &[f32],
    goal_yaw_rad: &[f32],
    rows: usize,
) -> Vec<f32> {
    let obs = goal_frame_observations(obs_world, goal_yaw_rad);
    let mut raw = vec![0.0f32; rows * task::ACT_DIM];
    policy.act_deterministic_batch(&obs, rows, &mut raw);
    raw.chunks_exact(task::ACT_DIM)
        .flat_map(|a| {
            let (thrust, rates, _) = map.map([a[0] as f64, a[1] as f64, a[2] as f64, a[3] as f64]);
            [thrust as f32, rates[0] as f32, rates[1] as f32, rates[2] as f32]
        })
        .collect()
}

/// `rows` world-frame observations and their goal headings (seeded): goal-frame observations drawn
/// uniformly within ±3σ of the normaliser's mean (the values a policy sees in flight; prev_action
/// kept in [−1, 1]; a next waypoint on every other row, `has_next` 1, and none on the others, the
/// four values 0), turned back into the world frame by a goal heading that is 0 on every fourth
/// row and uniform in [−π, π] on the others. Returns (`rows × 27` observations, `rows` headings).
pub fn sample_world_observations(policy: &nn::GaussianPolicy, rows: usize, seed: u64) -> (Vec<f32>, Vec<f32>) {
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
    let (mean, inv_std) = policy.obs_norm.coefficients();
    let mut out = Vec::with_capacity(rows * mean.len());
    let mut headings = Vec::with_capacity(rows);
    for r in 0..rows {
        let mut g = Vec::with_capacity(mean.len());
        for j in 0..mean.len() {
            let mut v = mean[j] + rng.random_range(-3.0f32..3.0) / inv_std[j];
            // With compression the statistics are of s·asinh(o/s): map back to a raw value.
            if let Some(&c) = policy.obs_norm.asinh_scale.get(j).filter(|&&c| c > 0.0) {
                v = c * (v / c).sinh();
            }
            g.push(if (PREV_ACTION_START..PREV_ACTION_START + task::ACT_DIM).contains(&j) {
                v.clamp(-1.0, 1.0)
            } else {
                v
            });
        }
        // The next waypoint: present (has_next 1) on the odd rows, absent (all four 0) on the even.
        if g.len() == task::OBS_DIM {
            if r % 2 == 1 {
                g[HAS_NEXT_INDEX] = 1.0;
            } else {
                g[NEXT_START..=HAS_NEXT_INDEX].fill(0.0);
            }
        }
        // A relative heading is an angle in [−π, π].
        g[HEADING_INDEX] = task::obs::wrap_pi_f32(g[HEADING_INDEX]);
        let psi = if r % 4 == 0 { 0.0 } else { rng.random_range(-std::f32::consts::PI..std::f32::consts::PI) };
        out.extend(to_world_frame(&g, psi));
        headings.push(psi);
    }
    (out, headings)
}

/// The inverse of `task::obs::to_goal_frame` (up to f32 rounding): each pair turned by `R_z(ψ_g)`
/// and the heading made absolute, `wrap(h + ψ_g)`; unchanged at ψ_g = 0.
pub fn to_world_frame(obs_goal: &[f32], goal_yaw_rad: f32) -> Vec<f32> {
    let mut w = obs_goal.to_vec();
    if goal_yaw_rad == 0.0 {
        return w;
    }
    let (c, s) = task::obs::goal_turn(goal_yaw_rad);
    for (ix, iy) in task::obs::GOAL_TURN_PAIRS {
        let (x, y) = (obs_goal[ix], obs_goal[iy]);
        w[ix] = c * x - s * y;
        w[iy] = s * x + c * y;
    }
    w[HEADING_INDEX] = task::obs::wrap_pi_f32(obs_goal[HEADING_INDEX] + goal_yaw_rad);
    w
}

/// Largest |a − b| over two equally long slices.
pub fn max_abs_diff(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (*x as f64 - *y as f64).abs()).fold(0.0, f64::max)
}
#[cfg(test)]
mod tests {
    use super::*;

    /// World-frame observations from `task::obs::observe_world` on varied states (tilted attitudes,
    /// every heading), deterministic; every third row has no next waypoint, the others one within
    /// ±20 m of the goal.
    fn world_observations(rows: usize) -> Vec<f32> {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let mut out = vec![0.0f32; rows * task::OBS_DIM];
        for (r, row) in out.chunks_exact_mut(task::OBS_DIM).enumerate() {
            let mut q: [f64; 4] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
            let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
            q.iter_mut().for_each(|v| *v /= n);
            let mut v3 = |k: f64| -> [f64; 3] { std::array::from_fn(|_| rng.random_range(-k..k)) };
            let s = task::obs::ObsInputs {
                vel_world: v3(15.0),
                quat_body_to_world: q,
                pos_world: v3(30.0),
                goal_world: v3(5.0),
                goal_yaw_rad: 0.0,
                next_world: if r % 3 == 0 { None } else { Some(v3(20.0)) },
                omega_body: v3(6.0),
                prev_action: [0.3, -0.7, 1.0, -1.0],
            };
            task::obs::observe_world(&s, row);
        }
        out
    }

    const HEADINGS: [f32; 8] = [0.0, -0.0, 0.7, -2.5, std::f32::consts::PI, -std::f32::consts::PI, 1e-3, 40.0];

    /// The pairs the turn must rotate, written out: velocity, the attitude's columns, the position
    /// error and the next waypoint relative to the goal.
    const TURNED: [(usize, usize); 6] = [(0, 1), (3, 6), (4, 7), (5, 8), (12, 13), (23, 24)];

    /// A small deployment (27 → 8 → 4) with a non-trivial normaliser and network.
    pub(super) fn deployment() -> Deployment {
        let n = task::OBS_DIM;
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(2);
        let mut v = |k: usize, s: f32| (0..k).map(|_| rng.random_range(-s..s)).collect::<Vec<f32>>();
        Deployment {
            sizes: vec![n, 8, 4],
            activation: nn::Activation::Relu,
            obs_asinh_scale: Vec::new(),
            obs_mean: v(n, 1.0),
            obs_inv_std: v(n, 1.0).iter().map(|x| 0.5 + x.abs()).collect(),
            obs_clip: 5.0,
            weights: vec![v(n * 8, 0.5), v(8 * 4, 0.5)],
            biases: vec![v(8, 0.1), v(4, 0.1)],
            scale_pos: [1.0; 4],
            scale_neg: [1.0; 4],
            offset: [0.0; 4],
            action_min: [-10.0; 4],
            action_max: [10.0; 4],
            metadata: Vec::new(),
        }
    }

    #[test]
    fn the_layout_indices_are_tasks() {
        let start = |name: &str| {
            task::obs::OBS_WORLD_LAYOUT.iter().find(|b| b.0 == name).map(|b| b.1).unwrap_or_else(|| panic!("{name}"))
        };
        assert_eq!(start("heading_world"), HEADING_INDEX);
        assert_eq!(start("prev_action"), PREV_ACTION_START);
        assert_eq!(start("next_rel_goal_world"), NEXT_START);
        assert_eq!(start("has_next"), HAS_NEXT_INDEX);
        assert_eq!((task::OBS_DIM, aerodash_policy::OBS_DIM), (27, 27));
        assert_eq!(task::obs::GOAL_TURN_PAIRS, TURNED);
        // The CSV columns name the layout's values in order, then the goal heading.
        let cols = crate::runtime::OBS_CSV_COLUMNS;
        assert_eq!(cols.len(), task::OBS_DIM + 1);
        assert_eq!(
            &cols[NEXT_START..],
            ["next_rel_goal_x", "next_rel_goal_y", "next_rel_goal_z", "has_next", "goal_yaw_rad"]
        );
    }

    /// The policy crate's turn (its own no_std sin/cos and round) is task's, bit for bit, on rows
    /// with and without a next waypoint.
    #[test]
    fn the_policy_crates_goal_frame_turn_is_tasks_bit_for_bit() {
        let rows = 2000;
        let obs = world_observations(rows);
        let with_next = obs.chunks_exact(task::OBS_DIM).filter(|r| r[HAS_NEXT_INDEX] == 1.0).count();
        assert_eq!(with_next, rows - rows.div_ceil(3));
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(8);
        let mut headings: Vec<f32> = HEADINGS.to_vec();
        headings.extend((0..200).map(|_| rng.random_range(-7.0f32..7.0)));
        for &psi in &headings {
            assert_eq!(aerodash_policy::goal_turn(psi), task::obs::goal_turn(psi), "ψ {psi}");
            for row in obs.chunks_exact(task::OBS_DIM) {
                let (mut a, mut b) = ([0f32; task::OBS_DIM], [0f32; task::OBS_DIM]);
                aerodash_policy::to_goal_frame(row, psi, &mut a);
                task::obs::to_goal_frame(row, psi, &mut b);
                assert_eq!(a.map(f32::to_bits), b.map(f32::to_bits), "ψ {psi}: {row:?}");
            }
        }
        assert_eq!(aerodash_policy::GOAL_TURN_PAIRS, task::obs::GOAL_TURN_PAIRS);
        assert_eq!(aerodash_policy::HEADING_INDEX, HEADING_INDEX);
    }

    fn floats<'m>(model: &'m onnx::Model, name: &str) -> &'m [f32] {
        match &model.initializers.iter().find(|t| t.name == name).unwrap_or_else(|| panic!("{name}")).data {
            onnx::TensorData::Float(v) => v,
            other => panic!("{name}: {other:?}"),
        }
    }

    fn ints<'m>(model: &'m onnx::Model, name: &str) -> &'m [i64] {
        match &model.initializers.iter().find(|t| t.name == name).unwrap_or_else(|| panic!("{name}")).data {
            onnx::TensorData::Int64(v) => v,
            other => panic!("{name}: {other:?}"),
        }
    }

    /// The turn's constants in the ONNX graph, evaluated here in the graph's order of operations
    /// (with the f64 `cos`/`sin` rounded, where a runtime uses its f32 ones), give
    /// `task::obs::to_goal_frame`: every pair turned, the next waypoint's included.
    #[test]
    fn the_onnx_turn_constants_turn_every_pair() {
        let model = deployment().to_onnx();
        let n = task::OBS_DIM;
        assert_eq!(model.inputs[0].dims[1], onnx::Dim::Fixed(n as i64));
        let (keep, pair, sign, onehot) = (
            floats(&model, "goal_turn_keep"),
            floats(&model, "goal_turn_pair"),
            floats(&model, "goal_turn_sign"),
            floats(&model, "goal_heading_onehot"),
        );
        let swap = ints(&model, "goal_turn_swap");
        assert_eq!((keep.len(), pair.len(), sign.len(), onehot.len(), swap.len()), (n, n, n, n, n));
        for (x, y) in TURNED {
            assert_eq!((swap[x], swap[y]), (y as i64, x as i64), "pair ({x}, {y})");
            assert_eq!((pair[x], pair[y], sign[x], sign[y], keep[x], keep[y]), (1.0, 1.0, 1.0, -1.0, 0.0, 0.0));
        }
        // The next waypoint's z and has_next are kept as they are.
        for j in [2, 14, 25, 26] {
            assert_eq!((keep[j], pair[j], sign[j], swap[j]), (1.0, 0.0, 0.0, j as i64), "index {j}");
        }
        let obs = world_observations(300);
        for psi in HEADINGS {
            let (c, s) = task::obs::goal_turn(psi);
            for row in obs.chunks_exact(n) {
                let mut want = vec![0f32; n];
                task::obs::to_goal_frame(row, psi, &mut want);
                let d = row[HEADING_INDEX] - psi;
                let heading = if psi == 0.0 {
                    row[HEADING_INDEX]
                } else {
                    d - (d / std::f32::consts::TAU).round_ties_even() * std::f32::consts::TAU
                };
                for j in 0..n {
                    let turned = row[j] * (keep[j] + c * pair[j]) + row[swap[j] as usize] * sign[j] * s;
                    let got = turned + heading * onehot[j];
                    assert!(got == want[j], "ψ {psi}, index {j}: {got} vs {}", want[j]);
                }
            }
        }
    }

    #[test]
    fn to_world_frame_undoes_the_turn() {
        let obs = world_observations(300);
        for psi in HEADINGS {
            for row in obs.chunks_exact(task::OBS_DIM) {
                let mut g = [0f32; task::OBS_DIM];
                task::obs::to_goal_frame(row, psi, &mut g);
                let back = to_world_frame(&g, psi);
                for j in 0..task::OBS_DIM {
                    let mut d = (back[j] - row[j]).abs();
                    if j == HEADING_INDEX {
                        d = task::obs::wrap_pi_f32(back[j] - row[j]).abs();
                    }
                    assert!(d <= 4e-6 * (1.0 + row[j].abs()), "ψ {psi}, index {j}: {} vs {}", back[j], row[j]);
                }
            }
        }
    }

    /// The export's check data: world-frame rows whose goal-frame turn lands back near the
    /// normaliser's statistics, a quarter of them at goal heading 0, half of them with a next
    /// waypoint.
    #[test]
    fn sampled_world_observations_turn_into_the_sampled_goal_frame_ones() {
        let n = task::OBS_DIM;
        let actor = nn::Mlp::new(&[n, 8, 4], nn::Activation::Relu).unwrap();
        let mut obs_norm = nn::RunningNorm::new(n, 5.0);
        for j in 0..n {
            obs_norm.mean[j] = 0.3 * j as f64 - 2.0;
            obs_norm.var[j] = 1.0 + j as f64;
        }
        let policy = nn::GaussianPolicy { actor, log_std: vec![0.0; 4], obs_norm };
        let (obs, yaw) = sample_world_observations(&policy, 64, 1);
        assert_eq!((obs.len(), yaw.len()), (64 * n, 64));
        assert_eq!(yaw.iter().filter(|&&p| p == 0.0).count(), 16);
        assert!(yaw.iter().all(|p| p.abs() <= std::f32::consts::PI));
        let g = goal_frame_observations(&obs, &yaw);
        let (mean, inv_std) = policy.obs_norm.coefficients();
        for (r, row) in g.chunks_exact(n).enumerate() {
            assert!(row[PREV_ACTION_START..NEXT_START].iter().all(|a| a.abs() <= 1.0), "{row:?}");
            let has_next = r % 2 == 1;
            assert_eq!(row[HAS_NEXT_INDEX], if has_next { 1.0 } else { 0.0 }, "row {r}");
            if !has_next {
                assert!(row[NEXT_START..HAS_NEXT_INDEX].iter().all(|&v| v == 0.0), "row {r}: {row:?}");
            }
            for j in (0..NEXT_START).chain(if has_next { NEXT_START..HAS_NEXT_INDEX } else { 0..0 }) {
                let z = (row[j] - mean[j]) * inv_std[j];
                // ±3σ, up to the wrap of the heading and f32 rounding; prev_action is clamped.
                assert!(
                    z.abs() <= 3.001 || j == HEADING_INDEX || (PREV_ACTION_START..NEXT_START).contains(&j),
                    "row {r}, index {j}: {z}σ"
                );
            }
        }
        // The next waypoint's offset is in the world frame in `obs`: turned with the heading.
        let turned = (0..64)
            .filter(|&r| r % 2 == 1 && yaw[r] != 0.0)
            .filter(|&r| obs[r * n + NEXT_START] != g[r * n + NEXT_START]);
        assert!(turned.count() >= 20);
    }
}

#[cfg(all(test, feature = "tract"))]
mod tract_tests {
    use super::*;
    use tract_onnx::prelude::*;

    fn run(model: &onnx::Model, obs: &[f32], yaw: &[f32]) -> TVec<TValue> {
        let bytes = model.encode();
        let plan = tract_onnx::onnx()
            .model_for_read(&mut bytes.as_slice())
            .unwrap()
            .into_optimized()
            .unwrap()
            .into_runnable()
            .unwrap();
        let rows = yaw.len();
        plan.run(tvec!(
            Tensor::from_shape(&[rows, task::OBS_DIM], obs).unwrap().into(),
            Tensor::from_shape(&[rows, 1], yaw).unwrap().into()
        ))
        .unwrap()
    }

    fn values(v: &TValue) -> Vec<f32> {
        v.to_plain_array_view::<f32>().unwrap().iter().copied().collect()
    }

    /// The graph's goal-frame observation (its value `obs`, made an output here) is
    /// `task::obs::to_goal_frame`'s, up to the runtime's f32 `Cos`/`Sin`; and the commands for
    /// (obs_world, ψ) are those for (the goal-frame observation, 0).
    #[test]
    fn the_onnx_turn_is_to_goal_frame_in_tract() {
        let n = task::OBS_DIM;
        let d = super::tests::deployment();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(4);
        let rows = 64;
        // Headings out to ±9 rad: at ψ_g = 0 the graph passes one outside [−π, π] on unchanged, as
        // the reference does. Odd rows have a next waypoint (has_next 1), even rows none (all four 0).
        let mut obs: Vec<f32> =
            (0..rows * n).map(|i| rng.random_range(-3.0f32..3.0) * if i % n == 18 { 3.0 } else { 1.0 }).collect();
        for (r, row) in obs.chunks_exact_mut(n).enumerate() {
            if r % 2 == 1 {
                row[HAS_NEXT_INDEX] = 1.0;
            } else {
                row[NEXT_START..=HAS_NEXT_INDEX].fill(0.0);
            }
        }
        let yaw: Vec<f32> = (0..rows).map(|r| [0.0, 0.7, -2.5, std::f32::consts::PI][r % 4]).collect();
        let want = goal_frame_observations(&obs, &yaw);
        let plain = d.to_onnx();
        let a = values(&run(&plain, &obs, &yaw)[0]);
        let b = values(&run(&plain, &want, &vec![0.0; rows])[0]);
        let mut probe = plain.clone();
        probe.outputs.push(onnx::ValueInfo {
            name: "obs".into(),
            dims: vec![onnx::Dim::Symbolic("batch".into()), onnx::Dim::Fixed(n as i64)],
            doc: String::new(),
        });
        let out = run(&probe, &obs, &yaw);
        let got = values(&out[2]);
        let c = values(&out[0]);
        for r in 0..rows {
            for j in 0..n {
                let (g, w) = (got[r * n + j], want[r * n + j]);
                assert!((g - w).abs() <= 1e-6 * (1.0 + w.abs()), "row {r} (ψ {}), index {j}: {g} vs {w}", yaw[r]);
            }
        }
        assert!(max_abs_diff(&c, &b) <= 1e-5, "with the probe: {}", max_abs_diff(&c, &b));
        assert!(max_abs_diff(&a, &b) <= 1e-5, "{}: {a:?} vs {b:?}", max_abs_diff(&a, &b));
        // The runtime of `aerodash act` (from a file) gives the same commands.
        let path = std::env::temp_dir().join(format!("deploy_tract_turn_{}.onnx", std::process::id()));
        std::fs::write(&path, plain.encode()).unwrap();
        let e = crate::runtime::tract_actions(&path, &obs, &yaw, rows).unwrap();
        let _ = std::fs::remove_file(&path);
        assert!(max_abs_diff(&e, &a) <= 1e-6, "tract_actions: {}", max_abs_diff(&e, &a));
    }
}
