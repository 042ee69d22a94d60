//! Running observation normaliser: per-dimension mean and variance over every observation seen,
//! merged batch by batch with Chan et al.'s parallel update (exact, order-fixed, in f64).

/// Per-dimension running mean and (population) variance.
#[derive(Debug, Clone, PartialEq)]
pub struct RunningNorm {
    /// Mean of each observation dimension (observation units).
    pub mean: Vec<f64>,
    /// Variance of each dimension (observation units²).
    pub var: Vec<f64>,
    /// Number of observations merged (starts at a tiny 1e-4 as in SB3, so the first batch dominates).
    pub count: f64,
    /// Normalised values are clipped to ±`clip` (standard deviations).
    pub clip: f32,
}

impl RunningNorm {
    pub fn new(dim: usize, clip: f32) -> Self {
        Self { mean: vec![0.0; dim], var: vec![1.0; dim], count: 1e-4, clip }
    }

    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Merges a batch of `rows` observations (`x`: rows × dim).
    pub fn update(&mut self, x: &[f32], rows: usize) {
        let d = self.dim();
        if rows == 0 {
            return;
        }
        let n = rows as f64;
        for j in 0..d {
            let mut s = 0.0;
            for r in 0..rows {
                s += x[r * d + j] as f64;
            }
            let bm = s / n;
            let mut q = 0.0;
            for r in 0..rows {
                let e = x[r * d + j] as f64 - bm;
                q += e * e;
            }
            let bv = q / n;
            let delta = bm - self.mean[j];
            let tot = self.count + n;
            self.mean[j] += delta * n / tot;
            let m2 = self.var[j] * self.count + bv * n + delta * delta * self.count * n / tot;
            self.var[j] = m2 / tot;
        }
        self.count += n;
    }

    /// f32 (mean, 1/σ) pairs for fast normalisation: σ = √(var + 1e-8).
    pub fn coefficients(&self) -> (Vec<f32>, Vec<f32>) {
        (
            self.mean.iter().map(|&m| m as f32).collect(),
            self.var.iter().map(|&v| (1.0 / (v + 1e-8).sqrt()) as f32).collect(),
        )
    }

    /// Normalises `rows` observations from `raw` into `out`.
    pub fn normalise(&self, raw: &[f32], out: &mut [f32], rows: usize) {
        let (mean, inv_std) = self.coefficients();
        normalise_with(&mean, &inv_std, self.clip, raw, out, rows);
    }
}

/// `out = clip((raw − mean)·inv_std, ±clip)` row by row.
pub fn normalise_with(mean: &[f32], inv_std: &[f32], clip: f32, raw: &[f32], out: &mut [f32], rows: usize) {
    let d = mean.len();
    for (o, x) in out[..rows * d].chunks_exact_mut(d).zip(raw[..rows * d].chunks_exact(d)) {
        for j in 0..d {
            o[j] = ((x[j] - mean[j]) * inv_std[j]).clamp(-clip, clip);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batched_update_matches_direct_statistics() {
        let data: Vec<f32> = (0..40).map(|i| ((i * 7 % 13) as f32) * 0.5 - 2.0).collect(); // 20 × 2
        let mut n = RunningNorm::new(2, 10.0);
        n.update(&data[..14], 7);
        n.update(&data[14..], 13);
        for j in 0..2 {
            let xs: Vec<f64> = (0..20).map(|r| data[r * 2 + j] as f64).collect();
            let m = xs.iter().sum::<f64>() / 20.0;
            let v = xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / 20.0;
            // The 1e-4 prior count biases the result by ~1e-5 relative.
            assert!((n.mean[j] - m).abs() < 1e-4 && (n.var[j] - v).abs() < 1e-3 * (1.0 + v), "{j}");
        }
        let mut out = vec![0.0; 4];
        n.normalise(&data[..4], &mut out, 2);
        let want = ((data[0] as f64 - n.mean[0]) / (n.var[0] + 1e-8).sqrt()) as f32;
        assert!((out[0] - want).abs() < 1e-6);
    }
}
