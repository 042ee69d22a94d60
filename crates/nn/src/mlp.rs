//! Multi-layer perceptron with flat parameter storage and preallocated work buffers.
//!
//! Layout: layer `l` maps `sizes[l]` inputs to `sizes[l+1]` outputs with `y = x·W + b`; `W` is
//! stored row-major as `in × out` followed by `b` (`out`), layers one after the other in one flat
//! `Vec<f32>`. Gradients use the same layout, so Adam and norm clipping work on flat slices.
//! Activations are row-major `rows × width`. Hidden layers apply the activation; the output layer is
//! linear.

use crate::gemm_ops::{matmul, matmul_a_bt, matmul_at_b};
use crate::{Activation, NnError};
use rand::RngExt;
use rand_distr::StandardNormal;

/// A fully connected network `sizes[0] → … → sizes[L]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    sizes: Vec<usize>,
    activation: Activation,
    /// Flat parameters (see the module docs for the layout).
    pub params: Vec<f32>,
    /// (weight offset, bias offset) of each layer into `params`.
    offsets: Vec<(usize, usize)>,
}

/// Work buffers for forward/backward passes on up to `capacity` rows. Allocate once, reuse.
#[derive(Debug, Clone)]
pub struct MlpWork {
    capacity: usize,
    /// Output of each layer (post-activation for hidden layers, linear for the last).
    acts: Vec<Vec<f32>>,
    /// Two ping-pong buffers for back-propagated gradients, each `capacity × max width`.
    delta_a: Vec<f32>,
    delta_b: Vec<f32>,
}

impl MlpWork {
    /// Rows this workspace can hold.
    pub fn capacity(&self) -> usize {
        self.capacity
    }
}

/// Number of parameters of a network with these layer sizes.
pub fn param_count(sizes: &[usize]) -> usize {
    sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum()
}

impl Mlp {
    /// A zero-initialised network. `sizes` = [inputs, hidden…, outputs], at least two entries, all > 0.
    pub fn new(sizes: &[usize], activation: Activation) -> Result<Self, NnError> {
        if sizes.len() < 2 || sizes.contains(&0) {
            return Err(NnError::Shape(format!("layer sizes must have ≥ 2 entries, all > 0; got {sizes:?}")));
        }
        let mut offsets = Vec::with_capacity(sizes.len() - 1);
        let mut off = 0;
        for w in sizes.windows(2) {
            offsets.push((off, off + w[0] * w[1]));
            off += w[0] * w[1] + w[1];
        }
        Ok(Self { sizes: sizes.to_vec(), activation, params: vec![0.0; off], offsets })
    }

    /// Orthogonal initialisation (Saxe et al. 2014, as in the usual PPO implementations): each
    /// weight matrix is an orthonormal basis (rows or columns, whichever are fewer) scaled by `gain`;
    /// biases zero. Hidden layers use `hidden_gain` (√2 for ReLU), the output layer `output_gain`.
    pub fn init_orthogonal(&mut self, hidden_gain: f64, output_gain: f64, rng: &mut impl rand::Rng) {
        let n = self.num_layers();
        for l in 0..n {
            let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
            let gain = if l + 1 == n { output_gain } else { hidden_gain };
            let q = orthogonal(fan_in, fan_out, rng);
            let (wo, bo) = self.offsets[l];
            for (dst, src) in self.params[wo..bo].iter_mut().zip(&q) {
                *dst = (gain * src) as f32;
            }
            self.params[bo..bo + fan_out].fill(0.0);
        }
    }

    /// Layer sizes [inputs, hidden…, outputs].
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }
    /// Activation of the hidden layers (the output layer is linear).
    pub fn activation(&self) -> Activation {
        self.activation
    }
    /// Number of weight layers (`sizes().len() − 1`).
    pub fn num_layers(&self) -> usize {
        self.sizes.len() - 1
    }
    /// Number of inputs.
    pub fn in_dim(&self) -> usize {
        self.sizes[0]
    }
    /// Number of outputs.
    pub fn out_dim(&self) -> usize {
        self.sizes[self.sizes.len() - 1]
    }
    /// Weight slice (`in × out`, row-major) of layer `l`.
    pub fn weight(&self, l: usize) -> &[f32] {
        let (wo, bo) = self.offsets[l];
        &self.params[wo..bo]
    }
    /// Bias slice of layer `l`.
    pub fn bias(&self, l: usize) -> &[f32] {
        let (_, bo) = self.offsets[l];
        &self.params[bo..bo + self.sizes[l + 1]]
    }
    /// (weight offset, bias offset) of layer `l` into the flat parameter vector.
    pub fn layer_offsets(&self, l: usize) -> (usize, usize) {
        self.offsets[l]
    }

    /// The same network with `extra` more inputs, appended after the existing ones, whose weights
    /// are zero: its outputs do not depend on them (equal up to the rounding of the longer sums).
    pub fn with_extra_inputs(&self, extra: usize) -> Self {
        let mut sizes = self.sizes.clone();
        sizes[0] += extra;
        let mut out = Self::new(&sizes, self.activation).expect("sizes stay valid");
        let (wo, bo) = self.offsets[0];
        let (nwo, _) = out.offsets[0];
        // Layer 0's weights are `in × out` row-major: the old rows, then zero rows.
        out.params[nwo..nwo + (bo - wo)].copy_from_slice(&self.params[wo..bo]);
        let rest = out.offsets[0].1;
        out.params[rest..].copy_from_slice(&self.params[bo..]);
        out
    }

    /// Work buffers for up to `capacity` rows.
    pub fn work(&self, capacity: usize) -> MlpWork {
        let maxw = *self.sizes.iter().max().expect("non-empty sizes");
        MlpWork {
            capacity,
            acts: self.sizes[1..].iter().map(|&s| vec![0.0; capacity * s]).collect(),
            delta_a: vec![0.0; capacity * maxw],
            delta_b: vec![0.0; capacity * maxw],
        }
    }

    /// Forward pass of `rows` inputs (`x`: rows × in). Returns the outputs (rows × out), kept in
    /// `work` for a following [`Mlp::backward`].
    pub fn forward<'w>(&self, x: &[f32], rows: usize, work: &'w mut MlpWork) -> &'w [f32] {
        assert!(rows <= work.capacity, "forward: {rows} rows exceed workspace capacity {}", work.capacity);
        assert!(x.len() >= rows * self.in_dim(), "forward: input too short");
        let n = self.num_layers();
        for l in 0..n {
            let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
            let (prev, rest) = work.acts.split_at_mut(l);
            let input: &[f32] = if l == 0 { x } else { &prev[l - 1] };
            let out = &mut rest[0][..rows * fan_out];
            matmul(out, input, self.weight(l), rows, fan_out, fan_in, false);
            let b = self.bias(l);
            let hidden = l + 1 < n;
            // Bias and activation in one pass over the output (vectorised with target-cpu=native).
            match (hidden, self.activation) {
                (true, Activation::Relu) => {
                    for row in out.chunks_exact_mut(fan_out) {
                        for (y, &bb) in row.iter_mut().zip(b) {
                            *y = (*y + bb).max(0.0);
                        }
                    }
                }
                (true, Activation::Tanh) => {
                    for row in out.chunks_exact_mut(fan_out) {
                        for (y, &bb) in row.iter_mut().zip(b) {
                            *y = (*y + bb).tanh();
                        }
                    }
                }
                (false, _) => {
                    for row in out.chunks_exact_mut(fan_out) {
                        for (y, &bb) in row.iter_mut().zip(b) {
                            *y += bb;
                        }
                    }
                }
            }
        }
        &work.acts[n - 1][..rows * self.out_dim()]
    }

    /// Backward pass after [`Mlp::forward`] on the same `x`/`rows`/`work`: given `d_out`
    /// (rows × out, the loss gradient w.r.t. the outputs), adds (`accumulate`) or writes the
    /// parameter gradients into `grad` (same layout as `params`). The input gradient is not formed.
    pub fn backward(
        &self,
        x: &[f32],
        rows: usize,
        work: &mut MlpWork,
        d_out: &[f32],
        grad: &mut [f32],
        accumulate: bool,
    ) {
        assert_eq!(grad.len(), self.params.len(), "backward: gradient length");
        assert!(d_out.len() >= rows * self.out_dim(), "backward: d_out too short");
        let n = self.num_layers();
        let MlpWork { acts, delta_a, delta_b, .. } = work;
        let mut cur: &mut Vec<f32> = delta_a;
        let mut nxt: &mut Vec<f32> = delta_b;
        cur[..rows * self.out_dim()].copy_from_slice(&d_out[..rows * self.out_dim()]);
        for l in (0..n).rev() {
            let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
            let (wo, bo) = self.offsets[l];
            let input: &[f32] = if l == 0 { x } else { &acts[l - 1] };
            let d = &cur[..rows * fan_out];
            {
                let (gw, gb) = grad[wo..bo + fan_out].split_at_mut(bo - wo);
                matmul_at_b(gw, input, d, fan_in, fan_out, rows, accumulate);
                if !accumulate {
                    gb.fill(0.0);
                }
                for row in d.chunks_exact(fan_out) {
                    for (g, &dv) in gb.iter_mut().zip(row) {
                        *g += dv;
                    }
                }
            }
            if l > 0 {
                let dn = &mut nxt[..rows * fan_in];
                matmul_a_bt(dn, d, self.weight(l), rows, fan_in, fan_out, false);
                let a = &acts[l - 1][..rows * fan_in];
                match self.activation {
                    Activation::Relu => {
                        for (g, &av) in dn.iter_mut().zip(a) {
                            if av <= 0.0 {
                                *g = 0.0;
                            }
                        }
                    }
                    Activation::Tanh => {
                        for (g, &av) in dn.iter_mut().zip(a) {
                            *g *= 1.0 - av * av;
                        }
                    }
                }
                std::mem::swap(&mut cur, &mut nxt);
            }
        }
    }
}

/// An `r × c` matrix (row-major, f64) whose rows (if r ≤ c) or columns (if r > c) are orthonormal:
/// a Gaussian matrix orthonormalised by modified Gram–Schmidt (equivalent to the Q of its QR
/// decomposition with a positive diagonal, as `torch.nn.init.orthogonal_` computes).
fn orthogonal(r: usize, c: usize, rng: &mut impl rand::Rng) -> Vec<f64> {
    // Work on the shorter dimension's vectors: `k` vectors of length `len`.
    let (k, len) = if r <= c { (r, c) } else { (c, r) };
    let mut v: Vec<Vec<f64>> =
        (0..k).map(|_| (0..len).map(|_| rng.sample::<f64, _>(StandardNormal)).collect()).collect();
    for i in 0..k {
        for j in 0..i {
            let dot: f64 = v[i].iter().zip(&v[j]).map(|(a, b)| a * b).sum();
            let (head, tail) = v.split_at_mut(i);
            for (a, b) in tail[0].iter_mut().zip(&head[j]) {
                *a -= dot * b;
            }
        }
        let norm = v[i].iter().map(|a| a * a).sum::<f64>().sqrt().max(1e-12);
        v[i].iter_mut().for_each(|a| *a /= norm);
    }
    let mut out = vec![0.0; r * c];
    for i in 0..r {
        for j in 0..c {
            out[i * c + j] = if r <= c { v[i][j] } else { v[j][i] };
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn loss(m: &Mlp, x: &[f32], rows: usize, coef: &[f32]) -> f64 {
        let mut w = m.work(rows);
        let y = m.forward(x, rows, &mut w);
        y.iter().zip(coef).map(|(a, b)| (*a as f64) * (*b as f64)).sum()
    }

    fn grad_check(act: Activation) {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        let mut m = Mlp::new(&[3, 6, 5, 2], act).unwrap();
        m.init_orthogonal(1.4, 1.0, &mut rng);
        for p in m.params.iter_mut() {
            *p += 0.05 * rng.sample::<f32, _>(StandardNormal); // non-zero biases too
        }
        let rows = 4;
        let x: Vec<f32> = (0..rows * 3).map(|_| rng.sample::<f32, _>(StandardNormal)).collect();
        let coef: Vec<f32> = (0..rows * 2).map(|_| rng.sample::<f32, _>(StandardNormal)).collect();
        let mut w = m.work(rows);
        m.forward(&x, rows, &mut w);
        let mut g = vec![0.0; m.params.len()];
        m.backward(&x, rows, &mut w, &coef, &mut g, false);
        let eps = 1e-2f32;
        let mut worst: f64 = 0.0;
        for i in 0..m.params.len() {
            let mut mp = m.clone();
            mp.params[i] += eps;
            let lp = loss(&mp, &x, rows, &coef);
            mp.params[i] -= 2.0 * eps;
            let lm = loss(&mp, &x, rows, &coef);
            let fd = (lp - lm) / (2.0 * eps as f64);
            let err = (fd - g[i] as f64).abs() / (1.0 + fd.abs());
            worst = worst.max(err);
        }
        assert!(worst < 2e-3, "finite-difference mismatch {worst} for {act:?}");
        // Accumulating adds the same gradient again.
        let mut g2 = g.clone();
        m.forward(&x, rows, &mut w);
        m.backward(&x, rows, &mut w, &coef, &mut g2, true);
        for (a, b) in g.iter().zip(&g2) {
            assert!((2.0 * a - b).abs() <= 1e-5 * (1.0 + a.abs()));
        }
    }

    #[test]
    fn gradient_matches_finite_differences_tanh() {
        grad_check(Activation::Tanh);
    }

    #[test]
    fn gradient_matches_finite_differences_relu() {
        grad_check(Activation::Relu);
    }

    #[test]
    fn orthogonal_rows_are_orthonormal() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(1);
        for (r, c) in [(4, 9), (9, 4), (6, 6)] {
            let q = orthogonal(r, c, &mut rng);
            type Get<'a> = Box<dyn Fn(usize, usize) -> f64 + 'a>;
            let (k, len, get): (usize, usize, Get<'_>) =
                if r <= c { (r, c, Box::new(|i, j| q[i * c + j])) } else { (c, r, Box::new(|i, j| q[j * c + i])) };
            for i in 0..k {
                for j in 0..k {
                    let d: f64 = (0..len).map(|t| get(i, t) * get(j, t)).sum();
                    let want = if i == j { 1.0 } else { 0.0 };
                    assert!((d - want).abs() < 1e-9, "({r},{c}) [{i},{j}] = {d}");
                }
            }
        }
    }

    #[test]
    fn extra_inputs_with_zero_weights_leave_the_outputs_unchanged() {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let mut m = Mlp::new(&[5, 16, 3], Activation::Relu).unwrap();
        m.init_orthogonal(2f64.sqrt(), 1.0, &mut rng);
        for (i, b) in m.params.iter_mut().enumerate() {
            *b += 0.01 * (i % 7) as f32;
        }
        let wide = m.with_extra_inputs(4);
        assert_eq!(wide.sizes(), &[9, 16, 3]);
        assert_eq!(&wide.weight(0)[..5 * 16], m.weight(0));
        assert!(wide.weight(0)[5 * 16..].iter().all(|&w| w == 0.0));
        assert_eq!(wide.bias(0), m.bias(0));
        assert_eq!(wide.weight(1), m.weight(1));
        let rows = 6;
        let x: Vec<f32> = (0..rows * 5).map(|i| ((i * 13 % 11) as f32) * 0.3 - 1.5).collect();
        let xw: Vec<f32> = x.chunks(5).flat_map(|r| r.iter().copied().chain([7.0, -3.0, 0.5, 1.0])).collect();
        let (mut a, mut b) = (m.work(rows), wide.work(rows));
        let ya = m.forward(&x, rows, &mut a).to_vec();
        let yb = wide.forward(&xw, rows, &mut b).to_vec();
        for (p, q) in ya.iter().zip(&yb) {
            assert!((p - q).abs() <= 1e-6 * (1.0 + p.abs()), "{p} vs {q}");
        }
    }

    #[test]
    fn bad_sizes_rejected() {
        assert!(Mlp::new(&[3], Activation::Relu).is_err());
        assert!(Mlp::new(&[3, 0, 2], Activation::Relu).is_err());
        assert_eq!(param_count(&[3, 4, 2]), 3 * 4 + 4 + 4 * 2 + 2);
    }
}
