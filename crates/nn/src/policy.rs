//! The saved policy artefact: actor MLP + state-independent log-std + observation normaliser.
//!
//! File: `policy.safetensors` with tensors `actor.{l}.weight` (`in × out`, f32), `actor.{l}.bias`,
//! `log_std` (act_dim), `obs_mean`, `obs_var` (obs_dim, f64), `obs_count` (1, f64) and the metadata entry
//! `aerodash_policy` holding a JSON [`PolicyHeader`] (layer sizes, activation, dims, clip).

use crate::io::{TensorReader, TensorWriter};
use crate::mlp::{Mlp, MlpWork};
use crate::normalizer::{normalise_with, RunningNorm};
use crate::{Activation, NnError};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// JSON header stored in the safetensors metadata under `aerodash_policy`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyHeader {
    /// Format version (1).
    pub version: u32,
    /// Layer sizes [obs_dim, hidden…, act_dim].
    pub sizes: Vec<usize>,
    /// Activation of the actor's hidden layers.
    pub activation: Activation,
    /// Observation dimension (actor inputs).
    pub obs_dim: usize,
    /// Action dimension (actor outputs).
    pub act_dim: usize,
    /// Normalised observations are clipped to ±this many standard deviations.
    pub obs_clip: f32,
}

/// A diagonal Gaussian policy: `a ~ N(μ(norm(obs)), diag(exp(log_std))²)`.
#[derive(Debug, Clone, PartialEq)]
pub struct GaussianPolicy {
    /// Actor network: normalised observation → mean action.
    pub actor: Mlp,
    /// Log standard deviation per action dimension (state-independent).
    pub log_std: Vec<f32>,
    /// Observation normaliser applied before the actor.
    pub obs_norm: RunningNorm,
}

impl GaussianPolicy {
    /// Observation dimension (actor inputs).
    pub fn obs_dim(&self) -> usize {
        self.actor.in_dim()
    }
    /// Action dimension (actor outputs).
    pub fn act_dim(&self) -> usize {
        self.actor.out_dim()
    }

    /// Mean action (no sampling) for one raw observation; normalises it first.
    pub fn act_deterministic(&self, obs_raw: &[f32], out: &mut [f32]) {
        self.act_deterministic_batch(obs_raw, 1, out);
    }

    /// Mean actions for `rows` raw observations (`obs_raw`: rows × obs_dim, `out`: rows × act_dim).
    pub fn act_deterministic_batch(&self, obs_raw: &[f32], rows: usize, out: &mut [f32]) {
        let mut work: MlpWork = self.actor.work(rows.max(1));
        let (mean, inv_std) = self.obs_norm.coefficients();
        let mut x = vec![0.0; rows * self.obs_dim()];
        normalise_with(&mean, &inv_std, self.obs_norm.clip, &self.obs_norm.asinh_scale, obs_raw, &mut x, rows);
        let y = self.actor.forward(&x, rows, &mut work);
        out[..rows * self.act_dim()].copy_from_slice(y);
    }

    /// The header describing this policy.
    pub fn header(&self) -> PolicyHeader {
        PolicyHeader {
            version: 1,
            sizes: self.actor.sizes().to_vec(),
            activation: self.actor.activation(),
            obs_dim: self.obs_dim(),
            act_dim: self.act_dim(),
            obs_clip: self.obs_norm.clip,
        }
    }

    /// The safetensors file contents.
    pub fn to_writer(&self) -> Result<TensorWriter, NnError> {
        let mut w = TensorWriter::new();
        for l in 0..self.actor.num_layers() {
            let s = self.actor.sizes();
            w.f32(&format!("actor.{l}.weight"), &[s[l], s[l + 1]], self.actor.weight(l));
            w.f32(&format!("actor.{l}.bias"), &[s[l + 1]], self.actor.bias(l));
        }
        w.f32("log_std", &[self.act_dim()], &self.log_std);
        w.f64("obs_mean", &self.obs_norm.mean);
        w.f64("obs_var", &self.obs_norm.var);
        w.f64("obs_count", &[self.obs_norm.count]);
        if !self.obs_norm.asinh_scale.is_empty() {
            w.f32("obs_asinh_scale", &[self.obs_dim()], &self.obs_norm.asinh_scale);
        }
        let header = serde_json::to_string(&self.header()).map_err(|e| NnError::Format(e.to_string()))?;
        w.metadata.insert("aerodash_policy".into(), header);
        Ok(w)
    }

    /// Writes `policy.safetensors`-style file atomically.
    pub fn save(&self, path: &Path) -> Result<(), NnError> {
        self.to_writer()?.write(path)
    }

    /// [`GaussianPolicy::save`] with extra string metadata entries in the file's header (e.g. what
    /// the network's inputs and outputs mean, written by the crate that knows it).
    pub fn save_with_metadata(&self, path: &Path, metadata: &[(String, String)]) -> Result<(), NnError> {
        let mut w = self.to_writer()?;
        for (k, v) in metadata {
            w.metadata.insert(k.clone(), v.clone());
        }
        w.write(path)
    }

    /// Reads a file written by [`GaussianPolicy::save`], checking every shape against the header.
    pub fn load(path: &Path) -> Result<Self, NnError> {
        let r = TensorReader::open(path)?;
        let header: PolicyHeader = serde_json::from_str(&r.meta("aerodash_policy")?)
            .map_err(|e| NnError::Format(format!("{}: header: {e}", path.display())))?;
        let mut actor = Mlp::new(&header.sizes, header.activation)?;
        if actor.in_dim() != header.obs_dim || actor.out_dim() != header.act_dim {
            return Err(NnError::Shape(format!("header sizes {:?} disagree with obs_dim/act_dim", header.sizes)));
        }
        for l in 0..actor.num_layers() {
            let (fi, fo) = (header.sizes[l], header.sizes[l + 1]);
            let (ws, w) = r.f32(&format!("actor.{l}.weight"))?;
            let (bs, b) = r.f32(&format!("actor.{l}.bias"))?;
            if ws != [fi, fo] || bs != [fo] {
                return Err(NnError::Shape(format!("actor.{l}: shapes {ws:?}/{bs:?}, expected [{fi}, {fo}]/[{fo}]")));
            }
            let (wo, bo) = actor.layer_offsets(l);
            actor.params[wo..bo].copy_from_slice(&w);
            actor.params[bo..bo + fo].copy_from_slice(&b);
        }
        let (_, log_std) = r.f32("log_std")?;
        let mean = r.f64("obs_mean")?;
        let var = r.f64("obs_var")?;
        if log_std.len() != header.act_dim || mean.len() != header.obs_dim || var.len() != header.obs_dim {
            return Err(NnError::Shape("log_std/obs_mean/obs_var length disagrees with the header".into()));
        }
        let mut obs_norm = RunningNorm::new(header.obs_dim, header.obs_clip);
        obs_norm.mean = mean;
        obs_norm.var = var;
        obs_norm.count = r.f64("obs_count")?.first().copied().unwrap_or(1e-4);
        if r.has("obs_asinh_scale") {
            let (_, s) = r.f32("obs_asinh_scale")?;
            if s.len() != header.obs_dim || s.iter().any(|x| !(x.is_finite() && *x >= 0.0)) {
                return Err(NnError::Shape(format!(
                    "obs_asinh_scale: {} values (need {} finite, >= 0)",
                    s.len(),
                    header.obs_dim
                )));
            }
            obs_norm.asinh_scale = s;
        }
        Ok(Self { actor, log_std, obs_norm })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn save_load_round_trip_and_act() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let mut actor = Mlp::new(&[5, 8, 8, 2], Activation::Relu).unwrap();
        actor.init_orthogonal(2f64.sqrt(), 1.0, &mut rng);
        let mut obs_norm = RunningNorm::new(5, 10.0);
        let data: Vec<f32> = (0..50).map(|i| (i as f32 * 0.37).sin() * 3.0 + 1.0).collect();
        obs_norm.update(&data, 10);
        let p = GaussianPolicy { actor, log_std: vec![-0.5, 0.25], obs_norm };
        let dir = std::env::temp_dir().join(format!("nn_policy_test_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("policy.safetensors");
        p.save(&path).unwrap();
        let q = GaussianPolicy::load(&path).unwrap();
        assert_eq!(p, q);
        let mut a1 = vec![0.0; 2];
        q.act_deterministic(&data[..5], &mut a1);
        // By hand: normalise, then forward.
        let mut x = vec![0.0; 5];
        p.obs_norm.normalise(&data[..5], &mut x, 1);
        let mut w = p.actor.work(1);
        let want = p.actor.forward(&x, 1, &mut w).to_vec();
        assert_eq!(a1, want);
        let mut ab = vec![0.0; 4];
        q.act_deterministic_batch(&data[..10], 2, &mut ab);
        assert_eq!(&ab[..2], &a1[..]);
        // With compression: saved, loaded and applied.
        let mut p2 = p.clone();
        p2.obs_norm.asinh_scale = vec![1.0, 0.0, 0.5, 0.0, 2.0];
        p2.save(&path).unwrap();
        let q2 = GaussianPolicy::load(&path).unwrap();
        assert_eq!(p2, q2);
        let mut a2 = vec![0.0; 2];
        q2.act_deterministic(&data[..5], &mut a2);
        assert_ne!(a2, a1);
        // A corrupt file is an error, not a panic.
        std::fs::write(&path, b"not a safetensors file").unwrap();
        assert!(GaussianPolicy::load(&path).is_err());
        std::fs::remove_dir_all(&dir).ok();
    }
}

/// ½·ln(2π), the per-dimension constant of a Gaussian log-density.
pub const HALF_LN_2PI: f32 = 0.918_938_5;

/// Log-density of `action` under `N(mean, diag(exp(log_std))²)`:
/// `Σ_j −½ z_j² − log_std_j − ½ ln 2π`, with `z = (a − μ)/σ`.
pub fn gaussian_log_prob(mean: &[f32], log_std: &[f32], action: &[f32]) -> f32 {
    let mut lp = 0.0;
    for ((&m, &ls), &a) in mean.iter().zip(log_std).zip(action) {
        let z = (a - m) * (-ls).exp();
        lp += -0.5 * z * z - ls - HALF_LN_2PI;
    }
    lp
}

/// Differential entropy of the diagonal Gaussian: `Σ_j (log_std_j + ½ ln(2πe))` (nats).
pub fn gaussian_entropy(log_std: &[f32]) -> f32 {
    log_std.iter().map(|&ls| ls + HALF_LN_2PI + 0.5).sum()
}

#[cfg(test)]
mod head_tests {
    use super::*;

    #[test]
    fn log_prob_matches_the_scalar_formula() {
        // N(1, 0.5²) at 2: z = 2, log p = −2 − ln 0.5 − ½ ln 2π.
        let lp = gaussian_log_prob(&[1.0], &[0.5f32.ln()], &[2.0]);
        let want = -2.0 - 0.5f64.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
        assert!((lp as f64 - want).abs() < 1e-5, "{lp} vs {want}");
        let h = gaussian_entropy(&[0.0, 0.0]);
        let want_h = (2.0 * std::f64::consts::PI * std::f64::consts::E).ln();
        assert!((h as f64 - want_h).abs() < 1e-5);
    }
}
