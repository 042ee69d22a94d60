//! Adam (Kingma & Ba 2015) with bias correction, and global gradient-norm clipping.

/// Adam state for one flat parameter vector.
#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    /// First-moment decay β₁ (dimensionless).
    pub beta1: f32,
    /// Second-moment decay β₂ (dimensionless).
    pub beta2: f32,
    /// Denominator offset ε (same unit as the gradient).
    pub eps: f32,
    /// First moments.
    pub m: Vec<f32>,
    /// Second moments.
    pub v: Vec<f32>,
    /// Steps taken.
    pub t: u64,
}

impl Adam {
    /// Adam for `n` parameters with the PyTorch defaults except ε = 1e-5 (as in SB3's PPO).
    pub fn new(n: usize) -> Self {
        Self { beta1: 0.9, beta2: 0.999, eps: 1e-5, m: vec![0.0; n], v: vec![0.0; n], t: 0 }
    }

    /// One update `params -= lr · m̂ / (√v̂ + ε)` with learning rate `lr` (per unit gradient).
    pub fn step(&mut self, params: &mut [f32], grad: &[f32], lr: f32) {
        assert!(params.len() == self.m.len() && grad.len() == self.m.len(), "Adam: length mismatch");
        self.t += 1;
        let (b1, b2) = (self.beta1, self.beta2);
        let bc1 = 1.0 - (b1 as f64).powi(self.t.min(i32::MAX as u64) as i32);
        let bc2 = 1.0 - (b2 as f64).powi(self.t.min(i32::MAX as u64) as i32);
        // PyTorch's formulation: step = lr/bc1 · m / (√v/√bc2 + ε).
        let step = (lr as f64 / bc1) as f32;
        let inv_sqrt_bc2 = (1.0 / bc2.sqrt()) as f32;
        let eps = self.eps;
        for (((p, &g), m), v) in params.iter_mut().zip(grad).zip(self.m.iter_mut()).zip(self.v.iter_mut()) {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            *p -= step * *m / (v.sqrt() * inv_sqrt_bc2 + eps);
        }
    }
}

/// Global L2 norm of several gradient slices (accumulated in f64, in the order given).
pub fn global_norm(grads: &[&[f32]]) -> f64 {
    grads.iter().flat_map(|g| g.iter()).map(|&x| (x as f64) * (x as f64)).sum::<f64>().sqrt()
}

/// Scales every slice so that the global norm is at most `max_norm` (no-op if `max_norm` ≤ 0).
/// Returns the norm before clipping.
pub fn clip_global_norm(grads: &mut [&mut [f32]], max_norm: f64) -> f64 {
    let norm = grads.iter().flat_map(|g| g.iter()).map(|&x| (x as f64) * (x as f64)).sum::<f64>().sqrt();
    if max_norm > 0.0 && norm > max_norm {
        let s = (max_norm / (norm + 1e-6)) as f32;
        for g in grads.iter_mut() {
            g.iter_mut().for_each(|x| *x *= s);
        }
    }
    norm
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adam_minimises_a_quadratic() {
        let mut p = vec![3.0f32, -2.0];
        let mut opt = Adam::new(2);
        for _ in 0..2000 {
            let g: Vec<f32> = p.iter().map(|x| 2.0 * x).collect();
            opt.step(&mut p, &g, 0.01);
        }
        assert!(p.iter().all(|x| x.abs() < 1e-2), "{p:?}");
    }

    #[test]
    fn first_adam_step_is_lr_times_sign() {
        let mut p = vec![0.0f32, 0.0];
        let mut opt = Adam::new(2);
        opt.step(&mut p, &[4.0, -0.5], 0.1);
        assert!((p[0] + 0.1).abs() < 1e-5 && (p[1] - 0.1).abs() < 1e-5, "{p:?}");
    }

    #[test]
    fn clipping_scales_to_max_norm() {
        let mut a = vec![3.0f32];
        let mut b = vec![4.0f32];
        let n = clip_global_norm(&mut [&mut a, &mut b], 1.0);
        assert!((n - 5.0).abs() < 1e-9);
        assert!((global_norm(&[&a, &b]) - 1.0).abs() < 1e-5);
        let n2 = clip_global_norm(&mut [&mut a, &mut b], 10.0);
        assert!((n2 - 1.0).abs() < 1e-5 && (a[0] - 0.6).abs() < 1e-5);
    }
}
