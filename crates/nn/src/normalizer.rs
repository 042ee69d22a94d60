//! Running observation normaliser: per-dimension mean and variance over every observation seen,
//! merged batch by batch with Chan et al.'s parallel update (exact, order-fixed, in f64).
//!
//! Optional compression before the statistics: dimension `j` with `asinh_scale[j] = s > 0` is
//! replaced by `s·asinh(x/s)` (≈ x for |x| ≪ s, ≈ s·ln(2|x|/s) for |x| ≫ s; odd, smooth, monotone).
//! A wide-ranging input (a position error of ±20 m) then keeps its resolution near zero after the
//! division by its standard deviation: with a plain standardisation, 0.2 m is 0.03σ when σ is 7 m.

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
    /// Per-dimension compression scale (observation units; 0 = none), or empty for none at all.
    /// The statistics are those of the compressed values.
    pub asinh_scale: Vec<f32>,
}

/// `s·asinh(x/s)` for `s > 0`, else `x`.
#[inline]
pub fn compress(x: f32, s: f32) -> f32 {
    if s > 0.0 {
        s * (x / s).asinh()
    } else {
        x
    }
}

impl RunningNorm {
    /// Fresh statistics for `dim` dimensions (mean 0, variance 1), clipping at ±`clip` standard deviations, no compression.
    pub fn new(dim: usize, clip: f32) -> Self {
        Self { mean: vec![0.0; dim], var: vec![1.0; dim], count: 1e-4, clip, asinh_scale: Vec::new() }
    }

    /// The same statistics with more dimensions appended, one `(mean, variance, compression
    /// scale)` each (the scale in observation units, 0 for none; the statistics are of the
    /// compressed values). The count is kept.
    pub fn with_extra_dims(&self, extra: &[(f64, f64, f32)]) -> Self {
        let mut out = self.clone();
        if out.asinh_scale.is_empty() && extra.iter().any(|e| e.2 != 0.0) {
            out.asinh_scale = vec![0.0; self.dim()];
        }
        for &(m, v, s) in extra {
            out.mean.push(m);
            out.var.push(v);
            if !out.asinh_scale.is_empty() {
                out.asinh_scale.push(s);
            }
        }
        out
    }

    /// The compression scale of dimension `j` (0: none).
    #[inline]
    fn scale(&self, j: usize) -> f32 {
        self.asinh_scale.get(j).copied().unwrap_or(0.0)
    }

    /// Number of observation dimensions.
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
            let c = self.scale(j);
            for r in 0..rows {
                s += compress(x[r * d + j], c) as f64;
            }
            let bm = s / n;
            let mut q = 0.0;
            for r in 0..rows {
                let e = compress(x[r * d + j], c) as f64 - bm;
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
        normalise_with(&mean, &inv_std, self.clip, &self.asinh_scale, raw, out, rows);
    }
}

/// `out = clip((compress(raw) − mean)·inv_std, ±clip)` row by row; `asinh_scale` empty: no
/// compression.
pub fn normalise_with(
    mean: &[f32],
    inv_std: &[f32],
    clip: f32,
    asinh_scale: &[f32],
    raw: &[f32],
    out: &mut [f32],
    rows: usize,
) {
    let d = mean.len();
    for (o, x) in out[..rows * d].chunks_exact_mut(d).zip(raw[..rows * d].chunks_exact(d)) {
        if asinh_scale.is_empty() {
            for j in 0..d {
                o[j] = ((x[j] - mean[j]) * inv_std[j]).clamp(-clip, clip);
            }
        } else {
            for j in 0..d {
                o[j] = ((compress(x[j], asinh_scale[j]) - mean[j]) * inv_std[j]).clamp(-clip, clip);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extra_dims_are_appended_with_their_statistics_and_scales() {
        let mut n = RunningNorm::new(2, 10.0);
        n.update(&[1.0, 2.0, 3.0, 5.0], 2);
        let w = n.with_extra_dims(&[(0.5, 4.0, 2.0), (0.0, 1.0, 0.0)]);
        assert_eq!(w.mean[..2], n.mean[..]);
        assert_eq!(w.var[..2], n.var[..]);
        assert_eq!(&w.mean[2..], &[0.5, 0.0]);
        assert_eq!(&w.var[2..], &[4.0, 1.0]);
        assert_eq!(w.asinh_scale, vec![0.0, 0.0, 2.0, 0.0]);
        assert_eq!(w.count, n.count);
        let (mut a, mut b) = ([0f32; 2], [0f32; 4]);
        n.normalise(&[2.0, 4.0], &mut a, 1);
        w.normalise(&[2.0, 4.0, 0.5, 1.0], &mut b, 1);
        assert_eq!(a[..], b[..2]);
        assert!((b[2] - (2.0 * 0.25f32.asinh() - 0.5) / 2.0).abs() < 1e-6, "{}", b[2]);
        assert!((b[3] - 1.0).abs() < 1e-6, "{}", b[3]);
    }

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

    #[test]
    fn compression_is_applied_before_the_statistics() {
        // Dimension 0 compressed with s = 1, dimension 1 left alone.
        let data: Vec<f32> = vec![0.1, 0.1, -20.0, -20.0, 20.0, 20.0, 0.5, 0.5];
        let mut n = RunningNorm::new(2, 10.0);
        n.asinh_scale = vec![1.0, 0.0];
        n.update(&data, 4);
        let c: Vec<f64> = [0.1f32, -20.0, 20.0, 0.5].iter().map(|&x| x.asinh() as f64).collect();
        let m = c.iter().sum::<f64>() / 4.0;
        assert!((n.mean[0] - m).abs() < 1e-5, "{} vs {m}", n.mean[0]);
        assert!((n.mean[1] - 0.15).abs() < 1e-4);
        // Near zero the compressed input keeps its size; far out it is squeezed.
        assert!((compress(0.1, 1.0) - 0.1).abs() < 2e-4 && compress(20.0, 1.0) < 4.0);
        assert_eq!(compress(-3.0, 0.0), -3.0);
        let mut out = vec![0.0; 2];
        n.normalise(&data[6..8], &mut out, 1);
        let want0 = ((0.5f32.asinh() as f64 - n.mean[0]) / (n.var[0] + 1e-8).sqrt()) as f32;
        let want1 = ((0.5 - n.mean[1]) / (n.var[1] + 1e-8).sqrt()) as f32;
        assert!((out[0] - want0).abs() < 1e-5 && (out[1] - want1).abs() < 1e-5, "{out:?}");
    }
}
