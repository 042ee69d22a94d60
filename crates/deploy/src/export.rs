//! The export formats: a trained policy as a self-contained file for flight software
//! (`aerodash export --policy DIR --format onnx|safetensors --out FILE`).
//!
//! Both formats carry the same computation, raw 23-value observation → 4 commands in physical
//! units (docs/DEPLOYMENT.md):
//! `x = clip((comp(obs) − mean)·inv_std, ±c)` (`comp`: the optional per-observation compression
//! `s·asinh(obs/s)`, `nn.obs_asinh_scale`), hidden `h = relu(h·W + b)` (or tanh), `y = h·W + b`,
//! `a = finite(y) ? clip(y, −1, 1) : 0` (`action_normalised`), and
//! `action = clamp(max(a,0)·scale_pos + min(a,0)·scale_neg + offset, action_min, action_max)`,
//! the action map of `task::action` (collective mass-normalised thrust m/s², body rates rad/s).
//! - `onnx`: an ONNX model (opset [`ONNX_OPSET`]) with input `obs` `[batch, 23]` and outputs
//!   `action` and `action_normalised` `[batch, 4]`, written by the hand-made encoder in
//!   [`crate::onnx`]; the observation layout, units, vehicle and action map are in its
//!   `metadata_props`.
//! - `safetensors`: the deployment file the no_std `policy` crate (`aerodash_policy`) loads; its
//!   layout is documented in that crate. The same metadata is in its `__metadata__`.
//!
//! Both are checked after writing: the file is read back (tract for ONNX, the `policy` crate for
//! safetensors) and compared with the `nn` forward pass + `task::ActionMap` on 64 observations.

use crate::onnx;
use crate::DeployError;
use rand::{RngExt, SeedableRng};

type Result<T> = std::result::Result<T, DeployError>;

/// ONNX operator set of the exported model (Clip takes its bounds as inputs from opset 11 on).
pub const ONNX_OPSET: i64 = 17;
/// ONNX IR version matching opset 17.
pub const ONNX_IR_VERSION: i64 = 8;
/// `aerodash.format` of an exported ONNX model.
pub const ONNX_FORMAT: &str = "aerodash-policy-onnx/1";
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
    /// Layer sizes [23, hidden…, 4].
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
        let obs_layout: Vec<serde_json::Value> = spec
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
                "aerodash.inputs",
                format!("obs: float32 [batch, {od}], the raw observation (layout in aerodash.obs_layout)"),
            ),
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
                format!(
                    "{}: vel, rotation and position blocks in the {} frame as in aerodash.obs_layout",
                    spec.observation.frame, spec.observation.frame
                ),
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
        let scalar = |name: &str, v: f32| onnx::Tensor { name: name.into(), dims: vec![], data: vec![v] };
        let vector =
            |name: &str, v: &[f32]| onnx::Tensor { name: name.into(), dims: vec![v.len() as i64], data: v.to_vec() };
        g.init.push(vector("obs_mean", &self.obs_mean));
        g.init.push(vector("obs_inv_std", &self.obs_inv_std));
        g.init.push(scalar("obs_clip_min", -self.obs_clip));
        g.init.push(scalar("obs_clip_max", self.obs_clip));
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
                data: self.weights[l].clone(),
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
                "Aerodash minimum-time quadrotor policy {:?}: raw observation ({}) → collective thrust [m/s²] and body \
                 rates [rad/s]. Normalisation, MLP and action map included; see metadata_props.",
                self.sizes, self.sizes[0]
            ),
            graph_name: "aerodash_policy".into(),
            nodes: g.nodes,
            initializers: g.init,
            inputs: vec![onnx::ValueInfo {
                name: "obs".into(),
                dims: vec![batch(), onnx::Dim::Fixed(self.sizes[0] as i64)],
                doc: "raw observation, layout in metadata aerodash.obs_layout".into(),
            }],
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
            metadata: std::iter::once(("aerodash.format".to_string(), ONNX_FORMAT.to_string()))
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
        });
    }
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

/// Our own forward pass: `nn` actor + `task::ActionMap` (f64), `rows × 4` commands for `rows × obs_dim`
/// raw observations (the reference every exported runtime is compared with).
pub fn reference_actions(policy: &nn::GaussianPolicy, map: &task::ActionMap, obs: &[f32], rows: usize) -> Vec<f32> {
    let mut raw = vec![0.0f32; rows * task::ACT_DIM];
    policy.act_deterministic_batch(obs, rows, &mut raw);
    raw.chunks_exact(task::ACT_DIM)
        .flat_map(|a| {
            let (thrust, rates, _) = map.map([a[0] as f64, a[1] as f64, a[2] as f64, a[3] as f64]);
            [thrust as f32, rates[0] as f32, rates[1] as f32, rates[2] as f32]
        })
        .collect()
}

/// `rows` observations drawn uniformly within ±3σ of the normaliser's mean (seeded), the values a
/// policy sees in flight; prev_action entries are kept in [−1, 1].
pub fn sample_observations(policy: &nn::GaussianPolicy, rows: usize, seed: u64) -> Vec<f32> {
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
    let (mean, inv_std) = policy.obs_norm.coefficients();
    let mut out = Vec::with_capacity(rows * mean.len());
    for _ in 0..rows {
        for j in 0..mean.len() {
            let mut v = mean[j] + rng.random_range(-3.0f32..3.0) / inv_std[j];
            // With compression the statistics are of s·asinh(o/s): map back to a raw value.
            if let Some(&c) = policy.obs_norm.asinh_scale.get(j).filter(|&&c| c > 0.0) {
                v = c * (v / c).sinh();
            }
            out.push(if j >= 19 { v.clamp(-1.0, 1.0) } else { v });
        }
    }
    out
}

/// Largest |a − b| over two equally long slices.
pub fn max_abs_diff(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (*x as f64 - *y as f64).abs()).fold(0.0, f64::max)
}
