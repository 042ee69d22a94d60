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
        p.act_full(&obs, &mut act, &mut norm).unwrap();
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
        p.act(&obs, &mut act2).unwrap();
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
    // 70 = one full tile + a 6-wide remainder; 23 → 256 → 256 → 4 is the paper's network.
    check_against_reference(&[23, 70, 70, 4], "relu");
    check_against_reference(&[23, 70, 70, 4], "tanh");
    check_against_reference(&[23, 256, 256, 4], "relu");
    check_against_reference(&[5, 3], "relu"); // no hidden layer
}

#[test]
fn action_map_and_sanitising_follow_the_formulas() {
    // Zero weights: the output is the bias, so the map is checked exactly.
    let sizes = [23, 64, 4];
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
    p.act_full(&[0.0; 23], &mut act, &mut norm).unwrap();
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
    p.act(&[0.0; 23], &mut act).unwrap();
    assert_eq!(act, [9.8 - 3.75, 0.0, 0.0, 0.0]);
    for (n, _, v) in t.iter_mut() {
        if n == "layer.1.bias" {
            *v = vec![-0.9, 0.0, 0.0, 0.0]; // 9.8 − 0.9·7.5 = 3.05 < action_min 4
        }
    }
    let mut p = Policy::from_bytes(&serialize(&t, &meta("relu"))).unwrap();
    p.act(&[0.0; 23], &mut act).unwrap();
    assert_eq!(act[0], 4.0);
    // A NaN observation normalises to NaN; ReLU (f32::max) maps it to 0 as the nn forward pass does,
    // so the result is finite and sanitised.
    let mut obs = [0.0f32; 23];
    obs[3] = f32::NAN;
    p.act(&obs, &mut act).unwrap();
    assert!(act.iter().all(|v| v.is_finite()));
}

#[test]
fn metadata_is_readable() {
    let t = random_tensors(&[23, 8, 4], 3);
    let p = Policy::from_bytes(&serialize(&t, &meta("relu"))).unwrap();
    assert_eq!(p.metadata("aerodash.note"), Some("units: m/s² and rad/s"));
    assert_eq!(p.metadata(FORMAT_KEY), Some(FORMAT));
    assert_eq!(p.metadata("nope"), None);
    assert_eq!((p.obs_dim(), p.act_dim()), (23, 4));
}

fn err_of(t: &Tensors, m: &[(&str, &str)]) -> String {
    Policy::from_bytes(&serialize(t, m)).unwrap_err().to_string()
}

#[test]
fn bad_files_are_refused_naming_what_is_wrong() {
    let good = random_tensors(&[23, 8, 4], 5);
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
    let e = err_of(&with("obs_mean", vec![22], vec![0.0; 22]), &meta("relu"));
    assert!(e.contains("obs_mean") && e.contains("expected [23]"), "{e}");
    let e = err_of(&with("layer.1.weight", vec![9, 4], vec![0.0; 36]), &meta("relu"));
    assert!(e.contains("layer.1.weight") && e.contains("previous layer has 8"), "{e}");
    let e = err_of(&with("layer.0.bias", vec![7], vec![0.0; 7]), &meta("relu"));
    assert!(e.contains("layer.0.bias"), "{e}");
    let mut nan = vec![1.0; 23];
    nan[4] = f32::NAN;
    let e = err_of(&with("obs_inv_std", vec![23], nan), &meta("relu"));
    assert!(e.contains("obs_inv_std") && e.contains("value 4 is not finite"), "{e}");
    let e = err_of(&with("obs_inv_std", vec![23], vec![0.0; 23]), &meta("relu"));
    assert!(e.contains("not positive"), "{e}");
    let e = err_of(&with("action_min", vec![4], vec![200.0; 4]), &meta("relu"));
    assert!(e.contains("action_min") && e.contains("exceeds action_max"), "{e}");
    let e = err_of(&with("obs_clip", vec![1], vec![-1.0]), &meta("relu"));
    assert!(e.contains("obs_clip"), "{e}");
}

#[test]
fn wrong_buffer_lengths_are_errors() {
    let t = random_tensors(&[23, 8, 4], 5);
    let mut p = Policy::from_bytes(&serialize(&t, &meta("relu"))).unwrap();
    let mut act = [0.0f32; 4];
    let e = p.act(&[0.0; 22], &mut act).unwrap_err();
    assert_eq!(e, PolicyError::Length { what: "observation", expected: 23, got: 22 });
    assert!(e.to_string().contains("observation has 22 values, expected 23"));
    let mut short = [0.0f32; 3];
    assert!(p.act(&[0.0; 23], &mut short).unwrap_err().to_string().contains("action has 3"));
}

#[test]
fn f64_dtype_is_refused_by_name() {
    let mut t = random_tensors(&[23, 8, 4], 5);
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
