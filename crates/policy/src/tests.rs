//! Unit tests: files are written with the reference `safetensors` crate (a dev-dependency), so the
//! reader is checked against an independent writer; results are checked against a plain f64
//! evaluation of the same formulas.

use super::*;
use alloc::string::ToString;
use safetensors::tensor::{Dtype, TensorView};
use std::collections::HashMap;

/// Deterministic pseudo-random numbers in [−1, 1) (SplitMix64), enough for test data.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f32 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        ((z >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
    fn vec(&mut self, n: usize, scale: f32) -> Vec<f32> {
        (0..n).map(|_| self.next() * scale).collect()
    }
}

type Tensors = Vec<(String, Vec<usize>, Vec<f32>)>;

fn serialize(tensors: &Tensors, meta: &[(&str, &str)]) -> Vec<u8> {
    let bytes: Vec<Vec<u8>> =
        tensors.iter().map(|(_, _, v)| v.iter().flat_map(|x| x.to_le_bytes()).collect()).collect();
    let views: Vec<(String, TensorView<'_>)> = tensors
        .iter()
        .zip(&bytes)
        .map(|((n, s, _), b)| (n.clone(), TensorView::new(Dtype::F32, s.clone(), b).unwrap()))
        .collect();
    let meta: HashMap<String, String> = meta.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    safetensors::tensor::serialize(views, Some(meta)).unwrap()
}

/// A random network with the given sizes plus normaliser and action map, as tensors.
fn random_tensors(sizes: &[usize], seed: u64) -> Tensors {
    let mut r = Rng(seed);
    let d = sizes[0];
    let a = *sizes.last().unwrap();
    let mut t: Tensors = vec![
        ("obs_mean".into(), vec![d], r.vec(d, 2.0)),
        ("obs_inv_std".into(), vec![d], (0..d).map(|_| 0.2 + r.next().abs() * 3.0).collect()),
        ("obs_clip".into(), vec![1], vec![5.0]),
        ("action_scale_pos".into(), vec![a], (0..a).map(|j| 10.0 + j as f32).collect()),
        ("action_scale_neg".into(), vec![a], (0..a).map(|j| if j == 0 { 7.5 } else { 10.0 + j as f32 }).collect()),
        ("action_offset".into(), vec![a], (0..a).map(|j| if j == 0 { 9.8 } else { 0.0 }).collect()),
        // The thrust clamp bites (4 < 9.8 − 7.5), the rate clamps do not.
        ("action_min".into(), vec![a], (0..a).map(|j| if j == 0 { 4.0 } else { -100.0 }).collect()),
        ("action_max".into(), vec![a], (0..a).map(|j| if j == 0 { 18.0 } else { 100.0 }).collect()),
    ];
    for (l, w) in sizes.windows(2).enumerate() {
        let scale = (1.0 / w[0] as f32).sqrt() * 1.5;
        t.push((format!("layer.{l}.weight"), vec![w[0], w[1]], r.vec(w[0] * w[1], scale)));
        t.push((format!("layer.{l}.bias"), vec![w[1]], r.vec(w[1], 0.1)));
    }
    t
}

fn meta(activation: &str) -> Vec<(&'static str, &str)> {
    vec![(FORMAT_KEY, FORMAT), (ACTIVATION_KEY, activation), ("aerodash.note", "units: m/s² and rad/s")]
}

fn get<'t>(t: &'t Tensors, name: &str) -> &'t [f32] {
    &t.iter().find(|(n, _, _)| n == name).unwrap().2
}

/// The documented formulas in f64: (physical action, normalised action).
fn reference(t: &Tensors, sizes: &[usize], tanh: bool, obs: &[f32]) -> (Vec<f64>, Vec<f64>) {
    let (mean, inv, clip) = (get(t, "obs_mean"), get(t, "obs_inv_std"), get(t, "obs_clip")[0] as f64);
    let mut x: Vec<f64> =
        (0..sizes[0]).map(|j| ((obs[j] as f64 - mean[j] as f64) * inv[j] as f64).clamp(-clip, clip)).collect();
    let n = sizes.len() - 1;
    for l in 0..n {
        let (w, b) = (get(t, &format!("layer.{l}.weight")), get(t, &format!("layer.{l}.bias")));
        let (fi, fo) = (sizes[l], sizes[l + 1]);
        let mut y: Vec<f64> =
            (0..fo).map(|j| b[j] as f64 + (0..fi).map(|i| x[i] * w[i * fo + j] as f64).sum::<f64>()).collect();
        if l + 1 < n {
            y.iter_mut().for_each(|v| *v = if tanh { v.tanh() } else { v.max(0.0) });
        }
        x = y;
    }
    let (sp, sn, off) = (get(t, "action_scale_pos"), get(t, "action_scale_neg"), get(t, "action_offset"));
    let a: Vec<f64> = x.iter().map(|&v| if v.is_finite() { v.clamp(-1.0, 1.0) } else { 0.0 }).collect();
    let (lo, hi) = (get(t, "action_min"), get(t, "action_max"));
    let phys = a
        .iter()
        .enumerate()
        .map(|(j, &v)| {
            (v.max(0.0) * sp[j] as f64 + v.min(0.0) * sn[j] as f64 + off[j] as f64).clamp(lo[j] as f64, hi[j] as f64)
        })
        .collect();
    (phys, a)
}

fn check_against_reference(sizes: &[usize], activation: &str) {
    let t = random_tensors(sizes, 7 + sizes[1] as u64);
    let mut p = Policy::from_bytes(&serialize(&t, &meta(activation))).unwrap();
    assert_eq!(p.sizes(), sizes);
    let tanh = activation == "tanh";
    assert_eq!(p.activation(), if tanh { Activation::Tanh } else { Activation::Relu });
    let mut r = Rng(99);
    let (mut worst, mut worst_norm, mut clipped, mut interior) = (0.0f64, 0.0f64, 0, 0);
    let a = *sizes.last().unwrap();
    for _ in 0..200 {
        let obs = r.vec(sizes[0], 4.0);
        let (mut act, mut norm) = (vec![0.0; a], vec![0.0; a]);
        p.act_full(&obs, 0.0, &mut act, &mut norm).unwrap();
        let (want, want_norm) = reference(&t, sizes, tanh, &obs);
        for j in 0..a {
            worst = worst.max((act[j] as f64 - want[j]).abs());
            worst_norm = worst_norm.max((norm[j] as f64 - want_norm[j]).abs());
            if want_norm[j].abs() == 1.0 {
                clipped += 1
            } else {
                interior += 1
            }
        }
        let mut act2 = vec![0.0; a];
        p.act(&obs, 0.0, &mut act2).unwrap();
        assert_eq!(act, act2, "act and act_full agree");
    }
    // f32 against f64: the network's f32 sums leave ~1e-7..1e-6 in the normalised action (this
    // test network's activations are O(1..5), harsher than a trained one's), which the action map
    // multiplies by its scale (≤ 13 here); then the output's own f32 rounding.
    let max_scale =
        get(&t, "action_scale_pos").iter().chain(get(&t, "action_scale_neg")).fold(0.0f32, |m, &v| m.max(v)) as f64;
    assert!(worst_norm <= 2e-6, "{sizes:?} {activation}: normalised action off by {worst_norm:e}");
    assert!(worst <= 2e-6 * max_scale + 4e-6, "{sizes:?} {activation}: action off by {worst:e}");
    // The data exercise both the interior and the clamped part of the action range.
    let total = clipped + interior;
    assert!(clipped >= 10 && interior * 10 > total, "clipped {clipped}, interior {interior}");
}

#[test]
fn matches_the_f64_reference_relu_and_tanh() {
    // 70 = one full tile + a 6-wide remainder; 27 → 256 → 256 → 4 is the shipped network.
    check_against_reference(&[OBS_DIM, 70, 70, 4], "relu");
    check_against_reference(&[OBS_DIM, 70, 70, 4], "tanh");
    check_against_reference(&[OBS_DIM, 256, 256, 4], "relu");
    check_against_reference(&[OBS_DIM, 3], "relu"); // no hidden layer
}

#[test]
fn action_map_and_sanitising_follow_the_formulas() {
    // Zero weights: the output is the bias, so the map is checked exactly.
    let sizes = [OBS_DIM, 64, 4];
    let mut t = random_tensors(&sizes, 1);
    for (n, _, v) in t.iter_mut() {
        if n.ends_with("weight") {
            v.iter_mut().for_each(|x| *x = 0.0);
        }
        if n == "layer.1.bias" {
            *v = vec![2.0, -0.5, 0.25, -3.0];
        }
    }
    let mut p = Policy::from_bytes(&serialize(&t, &meta("relu"))).unwrap();
    let (mut act, mut norm) = ([0.0f32; 4], [0.0f32; 4]);
    p.act_full(&[0.0; OBS_DIM], 0.0, &mut act, &mut norm).unwrap();
    assert_eq!(norm, [1.0, -0.5, 0.25, -1.0]);
    // thrust: 9.8 + 1·10 = 19.8, clamped to 18; rates: a·scale (scale_pos = scale_neg = 10 + j).
    assert_eq!(act, [18.0, -5.5, 3.0, -13.0]);
    // Negative thrust action uses scale_neg: a0 = -0.5 → 9.8 − 0.5·7.5.
    for (n, _, v) in t.iter_mut() {
        if n == "layer.1.bias" {
            *v = vec![-0.5, 0.0, 0.0, 0.0];
        }
    }
    let mut p = Policy::from_bytes(&serialize(&t, &meta("relu"))).unwrap();
    p.act(&[0.0; OBS_DIM], 0.0, &mut act).unwrap();
    assert_eq!(act, [9.8 - 3.75, 0.0, 0.0, 0.0]);
    for (n, _, v) in t.iter_mut() {
        if n == "layer.1.bias" {
            *v = vec![-0.9, 0.0, 0.0, 0.0]; // 9.8 − 0.9·7.5 = 3.05 < action_min 4
        }
    }
    let mut p = Policy::from_bytes(&serialize(&t, &meta("relu"))).unwrap();
    p.act(&[0.0; OBS_DIM], 0.0, &mut act).unwrap();
    assert_eq!(act[0], 4.0);
    // A NaN observation normalises to NaN; ReLU (f32::max) maps it to 0 as the nn forward pass does,
    // so the result is finite and sanitised.
    let mut obs = [0.0f32; OBS_DIM];
    obs[3] = f32::NAN;
    p.act(&obs, 0.0, &mut act).unwrap();
    assert!(act.iter().all(|v| v.is_finite()));
}

#[test]
fn metadata_is_readable() {
    let t = random_tensors(&[OBS_DIM, 8, 4], 3);
    let p = Policy::from_bytes(&serialize(&t, &meta("relu"))).unwrap();
    assert_eq!(p.metadata("aerodash.note"), Some("units: m/s² and rad/s"));
    assert_eq!(p.metadata(FORMAT_KEY), Some(FORMAT));
    assert_eq!(p.metadata("nope"), None);
    assert_eq!((p.obs_dim(), p.act_dim()), (27, 4));
}

fn err_of(t: &Tensors, m: &[(&str, &str)]) -> String {
    Policy::from_bytes(&serialize(t, m)).unwrap_err().to_string()
}

#[test]
fn bad_files_are_refused_naming_what_is_wrong() {
    let good = random_tensors(&[OBS_DIM, 8, 4], 5);
    let bytes = serialize(&good, &meta("relu"));
    // Truncations anywhere are errors, never panics.
    for cut in [0, 4, 8, 20, bytes.len() / 2, bytes.len() - 1] {
        assert!(Policy::from_bytes(&bytes[..cut]).is_err(), "cut at {cut}");
    }
    assert!(Policy::from_bytes(&bytes[..4]).unwrap_err().to_string().contains("too short"));
    let mut huge = bytes.clone();
    huge[..8].copy_from_slice(&(1u64 << 40).to_le_bytes());
    assert!(Policy::from_bytes(&huge).unwrap_err().to_string().contains("header length"));
    let mut garbled = bytes.clone();
    garbled[9] = b'!';
    assert!(Policy::from_bytes(&garbled).unwrap_err().to_string().contains("header JSON at byte 1"));

    assert!(err_of(&good, &[(ACTIVATION_KEY, "relu")]).contains("aerodash.format"));
    assert!(err_of(&good, &[(FORMAT_KEY, "v0"), (ACTIVATION_KEY, "relu")]).contains("`v0` is not supported"));
    // A file of the first format (goal-frame input) is refused naming both formats.
    let e = err_of(&good, &[(FORMAT_KEY, "aerodash-policy-deploy/1"), (ACTIVATION_KEY, "relu")]);
    assert!(
        e.contains("`aerodash-policy-deploy/1` is not supported (expected `aerodash-policy-deploy/3`)")
            && e.contains("goal heading")
            && e.contains("export the policy again"),
        "{e}"
    );
    // So is a file of the 23-value world-frame observation (without the next waypoint).
    let e =
        err_of(&random_tensors(&[23, 8, 4], 5), &[(FORMAT_KEY, "aerodash-policy-deploy/2"), (ACTIVATION_KEY, "relu")]);
    assert!(
        e.contains("`aerodash-policy-deploy/2` is not supported (expected `aerodash-policy-deploy/3`)")
            && e.contains("23-value")
            && e.contains("27 values")
            && e.contains("export the policy again"),
        "{e}"
    );
    assert_eq!(FORMAT, "aerodash-policy-deploy/3");
    // The first layer takes the 27 observation values: 23 (the observation without the next
    // waypoint) are refused too.
    let e = err_of(&random_tensors(&[5, 8, 4], 5), &meta("relu"));
    assert!(e.contains("layer.0.weight") && e.contains("5 inputs, expected the 27"), "{e}");
    let e = err_of(&random_tensors(&[23, 8, 4], 5), &meta("relu"));
    assert!(e.contains("layer.0.weight") && e.contains("23 inputs, expected the 27"), "{e}");
    assert!(err_of(&good, &[(FORMAT_KEY, FORMAT)]).contains("aerodash.activation"));
    assert!(err_of(&good, &meta("gelu")).contains("`gelu`"));

    let without = |name: &str| good.iter().filter(|(n, _, _)| n != name).cloned().collect::<Tensors>();
    for name in [
        "obs_mean",
        "obs_inv_std",
        "obs_clip",
        "action_scale_pos",
        "action_scale_neg",
        "action_offset",
        "action_min",
        "action_max",
        "layer.0.bias",
    ] {
        let e = err_of(&without(name), &meta("relu"));
        assert!(e.contains(&format!("`{name}` is missing")), "{name}: {e}");
    }
    assert!(err_of(&without("layer.0.weight"), &meta("relu")).contains("layer.0.weight"));

    let with = |name: &str, shape: Vec<usize>, v: Vec<f32>| {
        good.iter()
            .map(
                |(n, s, x)| {
                    if n == name {
                        (n.clone(), shape.clone(), v.clone())
                    } else {
                        (n.clone(), s.clone(), x.clone())
                    }
                },
            )
            .collect::<Tensors>()
    };
    let e = err_of(&with("obs_mean", vec![23], vec![0.0; 23]), &meta("relu"));
    assert!(e.contains("obs_mean") && e.contains("expected [27]"), "{e}");
    let e = err_of(&with("layer.1.weight", vec![9, 4], vec![0.0; 36]), &meta("relu"));
    assert!(e.contains("layer.1.weight") && e.contains("previous layer has 8"), "{e}");
    let e = err_of(&with("layer.0.bias", vec![7], vec![0.0; 7]), &meta("relu"));
    assert!(e.contains("layer.0.bias"), "{e}");
    let mut nan = vec![1.0; OBS_DIM];
    nan[25] = f32::NAN;
    let e = err_of(&with("obs_inv_std", vec![OBS_DIM], nan), &meta("relu"));
    assert!(e.contains("obs_inv_std") && e.contains("value 25 is not finite"), "{e}");
    let e = err_of(&with("obs_inv_std", vec![OBS_DIM], vec![0.0; OBS_DIM]), &meta("relu"));
    assert!(e.contains("not positive"), "{e}");
    let e = err_of(&with("action_min", vec![4], vec![200.0; 4]), &meta("relu"));
    assert!(e.contains("action_min") && e.contains("exceeds action_max"), "{e}");
    let e = err_of(&with("obs_clip", vec![1], vec![-1.0]), &meta("relu"));
    assert!(e.contains("obs_clip"), "{e}");
}

#[test]
fn wrong_buffer_lengths_are_errors() {
    let t = random_tensors(&[OBS_DIM, 8, 4], 5);
    let mut p = Policy::from_bytes(&serialize(&t, &meta("relu"))).unwrap();
    let mut act = [0.0f32; 4];
    // The 23 values of the observation without the next waypoint are refused.
    let e = p.act(&[0.0; 23], 0.0, &mut act).unwrap_err();
    assert_eq!(e, PolicyError::Length { what: "observation", expected: 27, got: 23 });
    assert!(e.to_string().contains("observation has 23 values, expected 27"));
    assert!(p.act(&[0.0; 28], 0.0, &mut act).is_err());
    let mut short = [0.0f32; 3];
    assert!(p.act(&[0.0; OBS_DIM], 0.0, &mut short).unwrap_err().to_string().contains("action has 3"));
    // The goal heading must be a finite angle of sensible size.
    for bad in [f32::NAN, f32::INFINITY, -f32::INFINITY, 2.0e6, -1.5e6] {
        let e = p.act(&[0.0; OBS_DIM], bad, &mut act).unwrap_err();
        assert_eq!(e.to_string(), format!("goal_yaw_rad = {bad}: expected a finite angle in rad within ±1e6"));
    }
    p.act(&[0.0; OBS_DIM], GOAL_YAW_MAX_RAD, &mut act).unwrap();
}

#[test]
fn f64_dtype_is_refused_by_name() {
    let mut t = random_tensors(&[OBS_DIM, 8, 4], 5);
    t.retain(|(n, _, _)| n != "obs_clip");
    let mut bytes_of: Vec<Vec<u8>> =
        t.iter().map(|(_, _, v)| v.iter().flat_map(|x| x.to_le_bytes()).collect()).collect();
    bytes_of.push(1.0f64.to_le_bytes().to_vec());
    let mut views: Vec<(String, TensorView<'_>)> = t
        .iter()
        .zip(&bytes_of)
        .map(|((n, s, _), b)| (n.clone(), TensorView::new(Dtype::F32, s.clone(), b).unwrap()))
        .collect();
    views.push(("obs_clip".into(), TensorView::new(Dtype::F64, vec![1], bytes_of.last().unwrap()).unwrap()));
    let m: HashMap<String, String> = meta("relu").iter().map(|(k, v)| (k.to_string(), v.to_string())).collect();
    let bytes = safetensors::tensor::serialize(views, Some(m)).unwrap();
    let e = Policy::from_bytes(&bytes).unwrap_err().to_string();
    assert!(e.contains("obs_clip") && e.contains("dtype F64"), "{e}");
}

/// A world-frame observation: a proper rotation matrix (yaw, then a tilt), its heading, the
/// other blocks random; `r.next()` in [−1, 1). About two in three have a next waypoint (offset
/// from the goal up to ±20 m, `has_next` 1), the others none (the four values 0).
fn world_observation(r: &mut Rng) -> Vec<f32> {
    let yaw = r.next() as f64 * core::f64::consts::PI;
    let (tilt, axis) = (r.next().abs() as f64 * 1.2, r.next() as f64 * core::f64::consts::PI);
    // R = R_z(yaw) · R_axis(tilt), axis horizontal at angle `axis`.
    let (ux, uy) = (axis.cos(), axis.sin());
    let (st, ct) = (tilt.sin(), tilt.cos());
    let tl = [
        [ct + ux * ux * (1.0 - ct), ux * uy * (1.0 - ct), uy * st],
        [ux * uy * (1.0 - ct), ct + uy * uy * (1.0 - ct), -ux * st],
        [-uy * st, ux * st, ct],
    ];
    let (sy, cy) = (yaw.sin(), yaw.cos());
    let z = [[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]];
    let mut m = [[0.0f64; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] = (0..3).map(|k| z[i][k] * tl[k][j]).sum();
        }
    }
    let mut o = vec![0.0f32; OBS_DIM];
    for k in 0..3 {
        o[k] = r.next() * 8.0;
        o[12 + k] = r.next() * 25.0;
        o[15 + k] = r.next() * 4.0;
    }
    for i in 0..3 {
        for j in 0..3 {
            o[3 + 3 * i + j] = m[i][j] as f32;
        }
    }
    o[18] = (m[1][0] - m[0][1]).atan2(m[0][0] + m[1][1]) as f32;
    for k in 0..4 {
        o[19 + k] = r.next();
    }
    if r.next() > -0.33 {
        o[23] = r.next() * 20.0;
        o[24] = r.next() * 20.0;
        o[25] = r.next() * 5.0;
        o[26] = 1.0;
    }
    o
}

/// The goal headings the turn is tested at: 0, ±π, the brief's examples and a spread.
const HEADINGS: [f32; 9] = [0.0, 0.7, -2.5, core::f32::consts::PI, -core::f32::consts::PI, 1.3, -0.4, 3.0, 12.9];

/// The pairs the turn must rotate, written out here rather than taken from the crate: velocity,
/// the three columns of the attitude matrix, the position error and the next waypoint relative to
/// the goal.
const TURNED: [(usize, usize); 6] = [(0, 1), (3, 6), (4, 7), (5, 8), (12, 13), (23, 24)];

/// The goal-frame turn of the documented formulas on the given pairs, in f32 (`goal_turn`'s
/// `c`, `s`; the heading wrapped), unchanged at ψ_g = 0.
fn turned_by_hand(w: &[f32], psi: f32, pairs: &[(usize, usize)]) -> Vec<f32> {
    let mut g = w.to_vec();
    if psi == 0.0 {
        return g;
    }
    let (c, s) = goal_turn(psi);
    for &(ix, iy) in pairs {
        g[ix] = c * w[ix] + s * w[iy];
        g[iy] = c * w[iy] - s * w[ix];
    }
    g[HEADING_INDEX] = wrap_pi_f32(w[HEADING_INDEX] - psi);
    g
}

#[test]
fn the_goal_frame_turn_follows_its_formulas() {
    assert_eq!(GOAL_TURN_PAIRS, TURNED);
    assert_eq!(OBS_DIM, 27);
    let untouched: Vec<usize> =
        (0..OBS_DIM).filter(|&j| j != HEADING_INDEX && !TURNED.iter().any(|&(x, y)| x == j || y == j)).collect();
    // Vertical components, the third row of R, body rates, previous action, has_next.
    assert_eq!(untouched, [2, 9, 10, 11, 14, 15, 16, 17, 19, 20, 21, 22, 25, 26]);
    let mut r = Rng(41);
    let (mut with_next, mut without_next) = (0, 0);
    for _ in 0..200 {
        let w = world_observation(&mut r);
        if w[26] == 1.0 {
            with_next += 1;
        } else {
            without_next += 1;
        }
        for psi in HEADINGS {
            let mut g = [0.0f32; OBS_DIM];
            to_goal_frame(&w, psi, &mut g);
            if psi == 0.0 {
                assert_eq!(g.map(f32::to_bits).to_vec(), w.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
                continue;
            }
            // R_z(ψ)ᵀ in f64 on the f32 values: within f32 rounding.
            let (s, c) = (psi as f64).sin_cos();
            for (ix, iy) in TURNED {
                let (x, y) = (w[ix] as f64, w[iy] as f64);
                let scale = 1.0 + x.abs() + y.abs();
                assert!((g[ix] as f64 - (c * x + s * y)).abs() < 2e-7 * scale, "ψ {psi}, index {ix}");
                assert!((g[iy] as f64 - (c * y - s * x)).abs() < 2e-7 * scale, "ψ {psi}, index {iy}");
            }
            // In f32 exactly the hand-written turn.
            assert_eq!(g.to_vec(), turned_by_hand(&w, psi, &TURNED), "ψ {psi}");
            for &j in &untouched {
                assert_eq!(g[j].to_bits(), w[j].to_bits(), "ψ {psi}: index {j} is not turned");
            }
            // The next waypoint turns with the rest of the scene: the vehicle's horizontal offset
            // to it, (p_next − p_goal) − (p − p_goal), keeps its length and its angle to the
            // velocity. Without a next waypoint its four values stay 0.
            let horizontal =
                |o: &[f32], a: usize, b: usize| [o[a] as f64 - o[b] as f64, o[a + 1] as f64 - o[b + 1] as f64];
            let (dw, dg) = (horizontal(&w, 23, 12), horizontal(&g, 23, 12));
            let (vw, vg) = ([w[0] as f64, w[1] as f64], [g[0] as f64, g[1] as f64]);
            let dot = |a: [f64; 2], b: [f64; 2]| a[0] * b[0] + a[1] * b[1];
            let cross = |a: [f64; 2], b: [f64; 2]| a[0] * b[1] - a[1] * b[0];
            let tol = 1e-5 * (1.0 + dot(dw, dw) + dot(vw, vw));
            assert!((dot(dg, dg) - dot(dw, dw)).abs() < tol, "ψ {psi}: |next − p| {dw:?} → {dg:?}");
            assert!((dot(vg, dg) - dot(vw, dw)).abs() < tol, "ψ {psi}: v·(next − p)");
            assert!((cross(vg, dg) - cross(vw, dw)).abs() < tol, "ψ {psi}: v×(next − p)");
            if w[26] == 0.0 {
                assert!(g[23..27].iter().all(|&v| v == 0.0), "ψ {psi}: {:?}", &g[23..27]);
            } else {
                assert_eq!(g[26], 1.0);
                assert_ne!((g[23], g[24]), (w[23], w[24]), "ψ {psi}: the next waypoint is turned");
            }
            // The heading relative to the goal's, wrapped: the turned attitude matrix's own
            // heading, up to the f32 rounding of both.
            let h = (g[6] as f64 - g[4] as f64).atan2(g[3] as f64 + g[7] as f64);
            let d = (g[18] as f64 - h).rem_euclid(core::f64::consts::TAU);
            assert!(d.min(core::f64::consts::TAU - d) < 2e-6, "ψ {psi}: {} vs {h}", g[18]);
            assert!(g[18].abs() <= core::f32::consts::PI, "{}", g[18]);
            // In f32 exactly: d − 2π·round_half_even(d/2π).
            let dd = w[18] - psi;
            assert_eq!(g[18], dd - core::f32::consts::TAU * (dd / core::f32::consts::TAU).round_ties_even());
            // cos and sin are std's, rounded to f32.
            assert_eq!(goal_turn(psi), ((psi as f64).cos() as f32, (psi as f64).sin() as f32));
        }
    }
    // Both kinds of observation are covered.
    assert!(with_next > 100 && without_next > 40, "{with_next} with a next waypoint, {without_next} without");
    assert_eq!(wrap_pi_f32(1.0), 1.0);
    // −0.0 is a goal heading of zero too.
    let w = world_observation(&mut r);
    let mut g = [0.0f32; OBS_DIM];
    to_goal_frame(&w, -0.0, &mut g);
    assert_eq!(g.to_vec(), w);
}

#[test]
fn act_at_a_goal_heading_is_act_on_the_goal_frame_observation_at_zero() {
    for (sizes, activation) in [([OBS_DIM, 70, 70, 4], "relu"), ([OBS_DIM, 70, 70, 4], "tanh")] {
        let t = random_tensors(&sizes, 13);
        let mut p = Policy::from_bytes(&serialize(&t, &meta(activation))).unwrap();
        let mut r = Rng(5);
        let (mut moved, mut next_moved, mut next_rows) = (0, 0, 0);
        for _ in 0..100 {
            let w = world_observation(&mut r);
            let (mut a0, mut n0) = ([0.0f32; 4], [0.0f32; 4]);
            p.act_full(&w, 0.0, &mut a0, &mut n0).unwrap();
            // At ψ_g = 0 the command is that of the documented formulas on the observation itself.
            let (want, _) = reference(&t, &sizes, activation == "tanh", &w);
            assert!(a0.iter().zip(&want).all(|(a, b)| (*a as f64 - b).abs() < 1e-4), "{a0:?} {want:?}");
            for psi in HEADINGS {
                let mut g = [0.0f32; OBS_DIM];
                to_goal_frame(&w, psi, &mut g);
                let (mut a, mut n, mut b, mut m) = ([0.0f32; 4], [0.0f32; 4], [0.0f32; 4], [0.0f32; 4]);
                p.act_full(&w, psi, &mut a, &mut n).unwrap();
                p.act_full(&g, 0.0, &mut b, &mut m).unwrap();
                assert_eq!((a.map(f32::to_bits), n.map(f32::to_bits)), (b.map(f32::to_bits), m.map(f32::to_bits)));
                // The same on the turn written out in this file, with the next waypoint turned.
                let (mut c, mut k) = ([0.0f32; 4], [0.0f32; 4]);
                p.act_full(&turned_by_hand(&w, psi, &TURNED), 0.0, &mut c, &mut k).unwrap();
                assert_eq!((a.map(f32::to_bits), n.map(f32::to_bits)), (c.map(f32::to_bits), k.map(f32::to_bits)));
                let mut a2 = [0.0f32; 4];
                p.act(&w, psi, &mut a2).unwrap();
                assert_eq!(a2, a);
                moved += usize::from(psi != 0.0 && a != a0);
                // Leaving the next waypoint in the world frame gives another command: the network
                // reads those values, so the equalities above check their turn.
                if psi != 0.0 && w[26] == 1.0 {
                    let mut d = [0.0f32; 4];
                    p.act(&turned_by_hand(&w, psi, &TURNED[..5]), 0.0, &mut d).unwrap();
                    next_rows += 1;
                    next_moved += usize::from(d != a);
                }
            }
        }
        // The goal heading changes the command (the turn is applied).
        assert!(moved > 700, "{moved}");
        assert!(next_rows > 300 && next_moved * 2 > next_rows, "{next_moved} of {next_rows}");
    }
}

/// The C ABI takes the 27 values and gives what [`Policy::act_full`] gives, at every goal heading.
#[test]
fn the_c_abi_acts_as_act_full_on_the_27_values() {
    let t = random_tensors(&[OBS_DIM, 70, 4], 17);
    let bytes = serialize(&t, &meta("tanh"));
    let mut p = Policy::from_bytes(&bytes).unwrap();
    // SAFETY: `bytes` holds `len` bytes; the handle is freed below and not used after.
    let h = unsafe { ffi::aerodash_policy_new(bytes.as_ptr(), bytes.len()) };
    assert!(!h.is_null());
    let mut r = Rng(23);
    for _ in 0..50 {
        let w = world_observation(&mut r);
        for psi in HEADINGS {
            let (mut a, mut n, mut b, mut m) = ([0.0f32; 4], [0.0f32; 4], [0.0f32; 4], [0.0f32; 4]);
            p.act_full(&w, psi, &mut a, &mut n).unwrap();
            // SAFETY: `w` holds OBS_DIM floats, `b` and `m` ACT_DIM.
            let rc = unsafe { ffi::aerodash_policy_act(h, w.as_ptr(), psi, b.as_mut_ptr(), m.as_mut_ptr()) };
            assert_eq!(rc, 0);
            assert_eq!((a.map(f32::to_bits), n.map(f32::to_bits)), (b.map(f32::to_bits), m.map(f32::to_bits)));
        }
    }
    // SAFETY: from aerodash_policy_new, freed once.
    unsafe { ffi::aerodash_policy_free(h) };
}
