//! Safe wrappers for the three row-major f32 matrix products the MLPs need.
//!
//! On x86-64 CPUs with AVX-512F they run the hand-written kernels of `kernel.rs` (measured 1.5–2.4×
//! faster than the `gemm` crate on the 256-wide and first-layer products, 2–6× on the 4-wide
//! output layers, level on the 1-wide ones: table below); on those with AVX2 and FMA but no
//! AVX-512F the ones of `kernel_avx2.rs` (level with `gemm` on the 256-wide products, 1.4–2.9× on
//! the narrow ones: second table); elsewhere, or with the environment variable `NN_KERNEL=gemm`
//! (A/B measurements; `NN_KERNEL=avx2` picks the AVX2 kernels on an AVX-512 CPU), they call the
//! `gemm` crate's strided product,
//! where transposes are expressed through strides (no copy) and `gemm` picks its AVX2/NEON
//! micro-kernel at run time. Both are always single-threaded (`Parallelism::None` for
//! `gemm`) because the callers split batches into fixed row chunks across rayon workers, which was
//! measured faster than threading one product (docs/BENCHMARKS.md) and keeps results independent of the
//! thread count: each product is a pure function of its inputs.
//!
//! Measured (`cargo test --release -p nn -- --ignored gemm_rate --nocapture`, GFLOP per CPU-second,
//! best of 3, one run; 2-core Xeon Sapphire Rapids, 1 thread, load average ~5 from training runs;
//! "gemm" = the `gemm` crate 0.19 as configured, whose AVX2+FMA kernels run here; register-only
//! AVX-512 FMA loop in the same run: 170.7 GFLOP per CPU-s). Repeats under this load vary
//! by ±20 %, the ratios less (the 256-wide products ranged 1.5–2.8×):
//!
//! ```text
//! product             m    n    k       new     gemm  ratio
//! fwd hidden a·b    256  256  256     112.4     52.9  2.13×
//! fwd hidden a·b    512  256  256     119.9     63.1  1.90×
//! fwd first a·b     512  256   23     144.0     61.0  2.36×
//! fwd out a·b       512    4  256      57.1     18.4  3.11×
//! fwd out a·b       512    1  256      25.0     19.6  1.28×
//! dW hidden aᵀ·b    256  256  512      92.2     53.7  1.72×
//! dW first aᵀ·b      23  256  512      90.0     58.1  1.55×
//! dW out aᵀ·b       256    4  512     102.9     16.9  6.09×
//! dX hidden a·bᵀ    512  256  256     143.9     66.6  2.16×
//! dX out a·bᵀ       512  256    4      59.0     27.7  2.13×
//! dX out a·bᵀ       512  256    1      20.1     19.5  1.03×
//! ```
//!
//! The AVX2 + FMA kernels, same command, 2-core AMD EPYC (Zen 3, no AVX-512), load average ~9 from
//! other builds, best of 3; register-only AVX2 FMA loop in an earlier run of the same sitting:
//! 76.8 GFLOP per CPU-s:
//!
//! ```text
//! product             m    n    k       new     gemm  ratio
//! fwd hidden a·b    256  256  256      83.7     79.9  1.05×
//! fwd hidden a·b    512  256  256      87.7     85.6  1.02×
//! fwd first a·b     512  256   23      78.2     70.6  1.11×
//! fwd out a·b       512    4  256      63.2     22.1  2.86×
//! fwd out a·b       512    1  256      29.5     21.7  1.36×
//! dW hidden aᵀ·b    256  256  512      73.4     78.2  0.94×
//! dW first aᵀ·b      23  256  512      67.9     73.5  0.92×
//! dW out aᵀ·b       256    4  512      41.4     18.8  2.20×
//! dX hidden a·bᵀ    512  256  256      83.7     83.7  1.00×
//! dX out a·bᵀ       512  256    4      46.8     34.3  1.36×
//! dX out a·bᵀ       512  256    1      24.0     23.1  1.04×
//! ```

/// `c (m×n) [+]= a (m×k) · b (k×n)`, all row-major and contiguous.
pub fn matmul(c: &mut [f32], a: &[f32], b: &[f32], m: usize, n: usize, k: usize, accumulate: bool) {
    #[cfg(target_arch = "x86_64")]
    match crate::kernel::Kernels::detect() {
        Some(crate::kernel::Kernels::Avx512(cpu)) => return crate::kernel::matmul(cpu, c, a, b, m, n, k, accumulate),
        Some(crate::kernel::Kernels::Avx2(cpu)) => {
            return crate::kernel_avx2::matmul(cpu, c, a, b, m, n, k, accumulate)
        }
        None => {}
    }
    gemm_crate::matmul(c, a, b, m, n, k, accumulate)
}

/// `c (m×n) [+]= aᵀ · b` where `a` is stored row-major as k×m and `b` as k×n (weight gradients:
/// `dW = Xᵀ · dY`).
pub fn matmul_at_b(c: &mut [f32], a: &[f32], b: &[f32], m: usize, n: usize, k: usize, accumulate: bool) {
    #[cfg(target_arch = "x86_64")]
    match crate::kernel::Kernels::detect() {
        Some(crate::kernel::Kernels::Avx512(cpu)) => {
            return crate::kernel::matmul_at_b(cpu, c, a, b, m, n, k, accumulate)
        }
        Some(crate::kernel::Kernels::Avx2(cpu)) => {
            return crate::kernel_avx2::matmul_at_b(cpu, c, a, b, m, n, k, accumulate)
        }
        None => {}
    }
    gemm_crate::matmul_at_b(c, a, b, m, n, k, accumulate)
}

/// `c (m×n) [+]= a · bᵀ` where `a` is m×k and `b` is stored row-major as n×k (input gradients:
/// `dX = dY · Wᵀ` with W stored in×out, i.e. `b` = W, n = in, k = out).
pub fn matmul_a_bt(c: &mut [f32], a: &[f32], b: &[f32], m: usize, n: usize, k: usize, accumulate: bool) {
    #[cfg(target_arch = "x86_64")]
    match crate::kernel::Kernels::detect() {
        Some(crate::kernel::Kernels::Avx512(cpu)) => {
            return crate::kernel::matmul_a_bt(cpu, c, a, b, m, n, k, accumulate)
        }
        Some(crate::kernel::Kernels::Avx2(cpu)) => {
            return crate::kernel_avx2::matmul_a_bt(cpu, c, a, b, m, n, k, accumulate)
        }
        None => {}
    }
    gemm_crate::matmul_a_bt(c, a, b, m, n, k, accumulate)
}

/// The `gemm` crate's strided product: the fallback, and the reference the kernels are tested and
/// measured against.
mod gemm_crate {
    use gemm::{gemm, Parallelism};

    /// `c (m×n) [+]= a (m×k) · b (k×n)`, all row-major and contiguous.
    pub(crate) fn matmul(c: &mut [f32], a: &[f32], b: &[f32], m: usize, n: usize, k: usize, accumulate: bool) {
        assert!(c.len() >= m * n && a.len() >= m * k && b.len() >= k * n, "matmul: slice too short");
        // SAFETY: the asserts above bound every index gemm touches: c is m×n with row stride n,
        // a is m×k with row stride k, b is k×n with row stride n.
        unsafe {
            gemm(
                m,
                n,
                k,
                c.as_mut_ptr(),
                1,
                n as isize,
                accumulate,
                a.as_ptr(),
                1,
                k as isize,
                b.as_ptr(),
                1,
                n as isize,
                1.0,
                1.0,
                false,
                false,
                false,
                Parallelism::None,
            )
        }
    }

    /// `c (m×n) [+]= aᵀ · b` where `a` is stored row-major as k×m and `b` as k×n (weight gradients:
    /// `dW = Xᵀ · dY`).
    pub(crate) fn matmul_at_b(c: &mut [f32], a: &[f32], b: &[f32], m: usize, n: usize, k: usize, accumulate: bool) {
        assert!(c.len() >= m * n && a.len() >= k * m && b.len() >= k * n, "matmul_at_b: slice too short");
        // SAFETY: aᵀ element (i, r) is a[r*m + i] (column stride m, row stride 1), in bounds by the assert.
        unsafe {
            gemm(
                m,
                n,
                k,
                c.as_mut_ptr(),
                1,
                n as isize,
                accumulate,
                a.as_ptr(),
                m as isize,
                1,
                b.as_ptr(),
                1,
                n as isize,
                1.0,
                1.0,
                false,
                false,
                false,
                Parallelism::None,
            )
        }
    }

    /// `c (m×n) [+]= a · bᵀ` where `a` is m×k and `b` is stored row-major as n×k (input gradients:
    /// `dX = dY · Wᵀ` with W stored in×out, i.e. `b` = W, n = in, k = out).
    pub(crate) fn matmul_a_bt(c: &mut [f32], a: &[f32], b: &[f32], m: usize, n: usize, k: usize, accumulate: bool) {
        assert!(c.len() >= m * n && a.len() >= m * k && b.len() >= n * k, "matmul_a_bt: slice too short");
        // SAFETY: bᵀ element (o, i) is b[i*k + o] (column stride k, row stride 1), in bounds by the assert.
        unsafe {
            gemm(
                m,
                n,
                k,
                c.as_mut_ptr(),
                1,
                n as isize,
                accumulate,
                a.as_ptr(),
                1,
                k as isize,
                b.as_ptr(),
                k as isize,
                1,
                1.0,
                1.0,
                false,
                false,
                false,
                Parallelism::None,
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(a: &[f32], b: &[f32], m: usize, n: usize, k: usize) -> Vec<f32> {
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                c[i * n + j] = (0..k).map(|p| a[i * k + p] * b[p * n + j]).sum();
            }
        }
        c
    }

    fn transpose(x: &[f32], rows: usize, cols: usize) -> Vec<f32> {
        let mut t = vec![0.0; x.len()];
        for r in 0..rows {
            for c in 0..cols {
                t[c * rows + r] = x[r * cols + c];
            }
        }
        t
    }

    #[test]
    fn products_match_naive() {
        let (m, n, k) = (7, 5, 9);
        let a: Vec<f32> = (0..m * k).map(|i| ((i * 37 % 11) as f32) - 5.0).collect();
        let b: Vec<f32> = (0..k * n).map(|i| ((i * 13 % 7) as f32) - 3.0).collect();
        let want = naive(&a, &b, m, n, k);
        let mut c = vec![0.0; m * n];
        matmul(&mut c, &a, &b, m, n, k, false);
        assert_eq!(c, want);
        let at = transpose(&a, m, k); // k×m
        let mut c2 = vec![0.0; m * n];
        matmul_at_b(&mut c2, &at, &b, m, n, k, false);
        assert_eq!(c2, want);
        let bt = transpose(&b, k, n); // n×k
        let mut c3 = vec![1.0; m * n];
        matmul_a_bt(&mut c3, &a, &bt, m, n, k, true);
        let want_acc: Vec<f32> = want.iter().map(|x| x + 1.0).collect();
        assert_eq!(c3, want_acc);
    }

    /// A product's signature; index 0 = a·b, 1 = aᵀ·b, 2 = a·bᵀ.
    pub(super) type Product = fn(&mut [f32], &[f32], &[f32], usize, usize, usize, bool);
    const OPS: [(&str, Product, Product); 3] = [
        ("a·b", matmul, gemm_crate::matmul),
        ("aᵀ·b", matmul_at_b, gemm_crate::matmul_at_b),
        ("a·bᵀ", matmul_a_bt, gemm_crate::matmul_a_bt),
    ];

    /// Deterministic values in [-1, 1) (a few exact zeros included).
    fn data(len: usize, seed: u64) -> Vec<f32> {
        let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        (0..len)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                ((x >> 40) as f32 / (1u64 << 23) as f32) - 1.0
            })
            .collect()
    }

    /// A(i, p) and B(p, j) of product `op` in its storage layout.
    fn elem_a(op: usize, a: &[f32], i: usize, p: usize, m: usize, k: usize) -> f32 {
        if op == 1 {
            a[p * m + i]
        } else {
            a[i * k + p]
        }
    }
    fn elem_b(op: usize, b: &[f32], p: usize, j: usize, n: usize, k: usize) -> f32 {
        if op == 2 {
            b[j * k + p]
        } else {
            b[p * n + j]
        }
    }

    /// f64 reference and a rigorous error bound (any summation order, with or without FMA):
    /// |fl − exact| ≤ γ · (|c₀| + Σ|a·b|) with γ = (k + 2)·ε_f32.
    #[allow(clippy::too_many_arguments)]
    fn reference(
        op: usize,
        a: &[f32],
        b: &[f32],
        c0: &[f32],
        m: usize,
        n: usize,
        k: usize,
        acc: bool,
    ) -> (Vec<f64>, Vec<f64>) {
        let gamma = (k as f64 + 2.0) * f32::EPSILON as f64;
        let mut want = vec![0.0; m * n];
        let mut bound = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                let (mut s, mut mag) =
                    if acc { (c0[i * n + j] as f64, c0[i * n + j].abs() as f64) } else { (0.0, 0.0) };
                for p in 0..k {
                    let t = elem_a(op, a, i, p, m, k) as f64 * elem_b(op, b, p, j, n, k) as f64;
                    s += t;
                    mag += t.abs();
                }
                want[i * n + j] = s;
                bound[i * n + j] = gamma * mag + f32::MIN_POSITIVE as f64;
            }
        }
        (want, bound)
    }

    /// The main kernel path's exact result: c₀ + Σ_p a·b as one f32 FMA per p in increasing p.
    #[allow(clippy::too_many_arguments)]
    fn sequential_fma(
        op: usize,
        a: &[f32],
        b: &[f32],
        c0: &[f32],
        m: usize,
        n: usize,
        k: usize,
        acc: bool,
    ) -> Vec<f32> {
        let mut c = vec![0.0f32; m * n];
        for i in 0..m {
            for j in 0..n {
                let mut s = if acc { c0[i * n + j] } else { 0.0 };
                for p in 0..k {
                    s = elem_a(op, a, i, p, m, k).mul_add(elem_b(op, b, p, j, n, k), s);
                }
                c[i * n + j] = s;
            }
        }
        c
    }

    /// The AVX2 kernels' narrow-path result: lane l = Σ_{p ≡ l mod 8} by sequential FMA over the
    /// zero-padded k, then ((s₀+s₄) + (s₂+s₆)) + ((s₁+s₅) + (s₃+s₇)), then c₀ + that.
    #[allow(clippy::too_many_arguments)]
    fn dot8(op: usize, a: &[f32], b: &[f32], c0: &[f32], m: usize, n: usize, k: usize, acc: bool) -> Vec<f32> {
        let mut c = vec![0.0f32; m * n];
        for i in 0..m {
            for j in 0..n {
                let mut s = [0.0f32; 8];
                for p in 0..k.div_ceil(8) * 8 {
                    let (x, y) =
                        if p < k { (elem_a(op, a, i, p, m, k), elem_b(op, b, p, j, n, k)) } else { (0.0, 0.0) };
                    s[p % 8] = x.mul_add(y, s[p % 8]);
                }
                let t: [f32; 4] = std::array::from_fn(|l| s[l] + s[l + 4]);
                let sum = (t[0] + t[2]) + (t[1] + t[3]);
                c[i * n + j] = if acc { c0[i * n + j] + sum } else { sum };
            }
        }
        c
    }

    /// The AVX-512 kernel of product `op` called directly (whatever `NN_KERNEL` says), if the CPU
    /// has it.
    #[cfg(target_arch = "x86_64")]
    pub(super) fn kernel_op(op: usize) -> Option<Product> {
        crate::kernel::Avx512::detect_cpu()?;
        // The closures re-detect (a cached flag) so they can be plain fn pointers.
        let k: [Product; 3] = [
            |c, a, b, m, n, k, acc| {
                crate::kernel::matmul(crate::kernel::Avx512::detect_cpu().unwrap(), c, a, b, m, n, k, acc)
            },
            |c, a, b, m, n, k, acc| {
                crate::kernel::matmul_at_b(crate::kernel::Avx512::detect_cpu().unwrap(), c, a, b, m, n, k, acc)
            },
            |c, a, b, m, n, k, acc| {
                crate::kernel::matmul_a_bt(crate::kernel::Avx512::detect_cpu().unwrap(), c, a, b, m, n, k, acc)
            },
        ];
        Some(k[op])
    }
    #[cfg(not(target_arch = "x86_64"))]
    pub(super) fn kernel_op(_op: usize) -> Option<Product> {
        None
    }

    /// The AVX2 + FMA kernel of product `op` called directly (whatever `NN_KERNEL` says), if the
    /// CPU has it.
    #[cfg(target_arch = "x86_64")]
    pub(super) fn avx2_op(op: usize) -> Option<Product> {
        use crate::kernel_avx2 as k2;
        k2::Avx2::detect_cpu()?;
        let k: [Product; 3] = [
            |c, a, b, m, n, k, acc| k2::matmul(k2::Avx2::detect_cpu().unwrap(), c, a, b, m, n, k, acc),
            |c, a, b, m, n, k, acc| k2::matmul_at_b(k2::Avx2::detect_cpu().unwrap(), c, a, b, m, n, k, acc),
            |c, a, b, m, n, k, acc| k2::matmul_a_bt(k2::Avx2::detect_cpu().unwrap(), c, a, b, m, n, k, acc),
        ];
        Some(k[op])
    }
    #[cfg(not(target_arch = "x86_64"))]
    pub(super) fn avx2_op(_op: usize) -> Option<Product> {
        None
    }

    /// Runs product `op` on (m, n, k) through the public function, the AVX-512 kernel (where the
    /// CPU has it), the AVX2 kernel (likewise) and the `gemm` crate; checks each against the f64
    /// reference, the AVX-512 kernel against the `gemm` crate and, where its sequential-FMA order
    /// applies (main path, aᵀ·b, k = 1), bit-exactly against a scalar `mul_add` loop, and the AVX2
    /// kernel bit-exactly against that loop on every path.
    fn check(op: usize, m: usize, n: usize, k: usize, acc: bool, seed: u64) {
        let (name, public, fallback) = OPS[op];
        let a = data(m * k, seed);
        let b = data(k * n, seed + 1);
        let c0 = data(m * n, seed + 2);
        let (want, bound) = reference(op, &a, &b, &c0, m, n, k, acc);
        let run = |f: Product| {
            let mut c = c0.clone();
            f(&mut c, &a, &b, m, n, k, acc);
            c
        };
        let old = run(fallback);
        for (label, got) in [("public", run(public)), ("gemm crate", old.clone())] {
            for idx in 0..m * n {
                let (g, w, e) = (got[idx] as f64, want[idx], bound[idx]);
                assert!(
                    (g - w).abs() <= e,
                    "{label} {name} m={m} n={n} k={k} acc={acc} [{idx}]: got {g}, want {w} ± {e}"
                );
            }
        }
        if let Some(kernel) = kernel_op(op) {
            let got = run(kernel);
            for idx in 0..m * n {
                let (g, o, w, e) = (got[idx] as f64, old[idx] as f64, want[idx], bound[idx]);
                assert!(
                    (g - w).abs() <= e,
                    "kernel {name} m={m} n={n} k={k} acc={acc} [{idx}]: got {g}, want {w} ± {e}"
                );
                assert!((g - o).abs() <= 2.0 * e, "{name} m={m} n={n} k={k} [{idx}]: kernel {g} vs gemm crate {o}");
            }
            #[cfg(target_arch = "x86_64")]
            if op == 1 || n > crate::kernel::NARROW || k == 1 {
                let exact = sequential_fma(op, &a, &b, &c0, m, n, k, acc);
                for idx in 0..m * n {
                    assert_eq!(
                        got[idx].to_bits(),
                        exact[idx].to_bits(),
                        "{name} m={m} n={n} k={k} acc={acc} [{idx}]: not the sequential-FMA sum"
                    );
                }
            }
        }
        // The AVX2 kernels: the 8-lane dot order on the narrow a·b and a·bᵀ paths, the
        // sequential-FMA order everywhere else.
        #[cfg(target_arch = "x86_64")]
        if let Some(avx2) = avx2_op(op) {
            let got = run(avx2);
            let exact = if op != 1 && n <= crate::kernel_avx2::NARROW && k > 1 {
                dot8(op, &a, &b, &c0, m, n, k, acc)
            } else {
                sequential_fma(op, &a, &b, &c0, m, n, k, acc)
            };
            for idx in 0..m * n {
                assert_eq!(
                    got[idx].to_bits(),
                    exact[idx].to_bits(),
                    "AVX2 {name} m={m} n={n} k={k} acc={acc} [{idx}]: not the sequential-FMA sum"
                );
            }
        }
    }

    #[test]
    fn edge_shapes_match_reference() {
        let mut seed = 10;
        for op in 0..3 {
            for m in [1, 5, 11, 12, 13, 25] {
                for n in [1, 2, 3, 4, 5, 7, 8, 9, 15, 16, 17, 31, 32, 33, 47, 64, 65] {
                    for k in [1, 2, 4, 15, 16, 17, 23, 33] {
                        check(op, m, n, k, seed % 2 == 0, seed);
                        seed += 1;
                    }
                }
            }
        }
    }

    #[test]
    fn real_shapes_match_reference() {
        // (op, m, n, k): the MLP's forward (a·b), weight-gradient (aᵀ·b, k = chunk rows) and
        // input-gradient (a·bᵀ) products for 23→256→256→{4,1}, with 512/256/244-row chunks, and k
        // across the KC = 256 block edges.
        let shapes = [
            (0, 512, 256, 23),
            (0, 512, 256, 256),
            (0, 256, 256, 256),
            (0, 244, 256, 256),
            (0, 512, 4, 256),
            (0, 512, 1, 256),
            (0, 244, 4, 256),
            (0, 37, 256, 300),
            (1, 256, 256, 512),
            (1, 23, 256, 512),
            (1, 256, 4, 512),
            (1, 256, 1, 512),
            (1, 23, 256, 244),
            (1, 256, 256, 244),
            (1, 256, 4, 244),
            (1, 70, 40, 300),
            (2, 512, 256, 256),
            (2, 512, 256, 4),
            (2, 512, 256, 1),
            (2, 244, 256, 256),
            (2, 244, 256, 4),
            (2, 30, 23, 300),
            // B blocks wider than the packing scratch (panel-by-panel order), and small m.
            (0, 30, 530, 300),
            (1, 30, 530, 300),
            (2, 30, 530, 300),
            (0, 24, 300, 140),
            (1, 24, 300, 140),
        ];
        for (s, &(op, m, n, k)) in shapes.iter().enumerate() {
            for acc in [false, true] {
                check(op, m, n, k, acc, 1000 + 3 * s as u64);
            }
        }
    }

    #[test]
    fn empty_products() {
        for (_, f, _) in OPS {
            let mut c = vec![3.0f32; 6];
            f(&mut c, &[], &[], 2, 3, 0, true);
            assert_eq!(c, vec![3.0; 6]);
            f(&mut c, &[], &[], 2, 3, 0, false);
            assert_eq!(c, vec![0.0; 6]);
            f(&mut c, &[], &[1.0; 4], 0, 2, 2, false);
            f(&mut c, &[1.0; 4], &[], 2, 0, 2, false);
        }
    }

    /// With the hand-written kernels, row chunks give the same rows as the whole batch and split-k
    /// accumulation of aᵀ·b equals one call (the `gemm` crate does not promise that); with either,
    /// results do not depend on the thread nor on what ran before on it (scratch reuse).
    #[test]
    fn chunking_and_threads_do_not_change_bits() {
        #[cfg(target_arch = "x86_64")]
        let kernel = crate::kernel::Kernels::detect().is_some();
        #[cfg(not(target_arch = "x86_64"))]
        let kernel = false;
        let (rows, wide, narrow) = (500, 256, 4);
        for n in [wide, narrow, 1] {
            let x = data(rows * wide, 7);
            let w = data(wide * n, 8);
            let mut full = vec![0.0; rows * n];
            matmul(&mut full, &x, &w, rows, n, wide, false);
            let mut parts = vec![0.0; rows * n];
            let (top, bottom) = parts.split_at_mut(256 * n);
            matmul(top, &x, &w, 256, n, wide, false);
            matmul(bottom, &x[256 * wide..], &w, rows - 256, n, wide, false);
            assert!(
                !kernel || full.iter().zip(&parts).all(|(p, q)| p.to_bits() == q.to_bits()),
                "a·b row chunks, n={n}"
            );

            let wt = data(n * wide, 9); // n×k for a·bᵀ
            let mut full = vec![0.0; rows * n];
            matmul_a_bt(&mut full, &x, &wt, rows, n, wide, false);
            let mut parts = vec![0.0; rows * n];
            let (top, bottom) = parts.split_at_mut(244 * n);
            matmul_a_bt(top, &x, &wt, 244, n, wide, false);
            matmul_a_bt(bottom, &x[244 * wide..], &wt, rows - 244, n, wide, false);
            assert!(
                !kernel || full.iter().zip(&parts).all(|(p, q)| p.to_bits() == q.to_bits()),
                "a·bᵀ row chunks, n={n}"
            );

            let d = data(rows * n, 10); // rows × n
            let mut one = data(wide * n, 11);
            let mut two = one.clone();
            matmul_at_b(&mut one, &x, &d, wide, n, rows, true);
            matmul_at_b(&mut two, &x[..300 * wide], &d[..300 * n], wide, n, 300, true);
            matmul_at_b(&mut two, &x[300 * wide..], &d[300 * n..], wide, n, rows - 300, true);
            assert!(!kernel || one.iter().zip(&two).all(|(p, q)| p.to_bits() == q.to_bits()), "aᵀ·b split k, n={n}");

            let on_other_thread = std::thread::spawn(move || {
                // Dirty this thread's scratch with other shapes first.
                let mut junk = vec![0.0; 70 * 70];
                matmul_a_bt(&mut junk, &data(70 * 33, 1), &data(70 * 33, 2), 70, 70, 33, false);
                matmul(&mut junk, &data(70 * 3, 3), &data(3 * 7, 4), 70, 7, 3, false);
                let mut c = vec![0.0; rows * n];
                matmul(&mut c, &x, &w, rows, n, wide, false);
                let mut g = vec![0.0; rows * n];
                matmul_a_bt(&mut g, &x, &wt, rows, n, wide, false);
                (c, g)
            })
            .join()
            .unwrap();
            let mut c = vec![0.0; rows * n];
            matmul(&mut c, &data(rows * wide, 7), &data(wide * n, 8), rows, n, wide, false);
            assert!(c.iter().zip(&on_other_thread.0).all(|(p, q)| p.to_bits() == q.to_bits()), "a·b across threads");
            assert!(
                full.iter().zip(&on_other_thread.1).all(|(p, q)| p.to_bits() == q.to_bits()),
                "a·bᵀ across threads"
            );
        }
    }

    #[test]
    fn best_kernels_are_used_where_available() {
        #[cfg(target_arch = "x86_64")]
        {
            use crate::kernel::Kernels;
            let (m, n, k) = (13, 40, 29);
            let (a, b) = (data(m * k, 1), data(k * n, 2));
            let mut public = vec![0.0; m * n];
            matmul(&mut public, &a, &b, m, n, k, false);
            let mut direct = vec![0.0; m * n];
            match Kernels::detect() {
                Some(Kernels::Avx512(cpu)) => crate::kernel::matmul(cpu, &mut direct, &a, &b, m, n, k, false),
                Some(Kernels::Avx2(cpu)) => crate::kernel_avx2::matmul(cpu, &mut direct, &a, &b, m, n, k, false),
                None => gemm_crate::matmul(&mut direct, &a, &b, m, n, k, false),
            }
            assert_eq!(public, direct);
            let forced = std::env::var("NN_KERNEL").ok();
            if forced.is_none() {
                assert_eq!(
                    matches!(Kernels::detect(), Some(Kernels::Avx512(_))),
                    crate::kernel::Avx512::detect_cpu().is_some(),
                    "AVX-512F present but not chosen"
                );
                assert_eq!(
                    Kernels::detect().is_some(),
                    crate::kernel::Avx512::detect_cpu().is_some() || crate::kernel_avx2::Avx2::detect_cpu().is_some(),
                    "AVX2 + FMA present but not chosen"
                );
            }
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(400))]
        #[test]
        fn random_shapes_match_reference(op in 0usize..3, m in 1usize..=70, n in 1usize..=70, k in 1usize..=70,
                                         acc in proptest::bool::ANY, seed in 0u64..1_000_000) {
            check(op, m, n, k, acc, seed);
        }
    }
}

#[cfg(test)]
mod cpu_time_bench {
    //! `cargo test -p nn -- --ignored gemm_rate --nocapture`: GFLOP per CPU-second of the products.
    use super::*;

    fn cpu_s() -> f64 {
        let s = std::fs::read_to_string("/proc/self/stat").unwrap();
        let rest = &s[s.rfind(')').unwrap() + 2..];
        let f: Vec<&str> = rest.split(' ').collect();
        (f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap()) / 100.0
    }

    /// Deterministic values in [-1, 1).
    fn data(len: usize) -> Vec<f32> {
        (0..len).map(|i| ((i * 7919 % 2000) as f32) / 1000.0 - 1.0).collect()
    }

    use super::tests::Product;

    /// GFLOP per CPU-second of `f` on (m, n, k), over at least `budget` CPU-seconds of
    /// repetitions (the clock ticks every 10 ms, so the budget, not a repetition count, sets the
    /// resolution: ±2 % at 0.6 s on any CPU).
    fn rate(f: Product, m: usize, n: usize, k: usize, acc: bool, budget: f64) -> f64 {
        let (a, b) = (data(m * k), data(k * n));
        let mut c = vec![0.0f32; m * n];
        let flop = (2 * m * n * k) as f64;
        for _ in 0..10 {
            f(&mut c, &a, &b, m, n, k, acc);
        }
        let c0 = cpu_s();
        let mut reps = 0usize;
        loop {
            for _ in 0..10 {
                f(&mut c, &a, &b, m, n, k, acc);
            }
            reps += 10;
            let dt = cpu_s() - c0;
            if dt >= budget {
                std::hint::black_box(&c);
                return flop * reps as f64 / dt / 1e9;
            }
        }
    }

    /// Register-only AVX-512 FMA loop (24 independent chains): the core's practical FMA peak, in
    /// GFLOP per CPU-second, printed as the table's yardstick.
    #[cfg(target_arch = "x86_64")]
    fn fma_peak() -> Option<f64> {
        use std::arch::x86_64::*;
        #[target_feature(enable = "avx512f")]
        fn chains(iters: usize) -> f32 {
            let mut acc = [_mm512_set1_ps(1.0); 24];
            let (b, a) = (_mm512_set1_ps(0.999_999), _mm512_set1_ps(1e-7));
            for _ in 0..iters {
                for x in acc.iter_mut() {
                    *x = _mm512_fmadd_ps(*x, b, a);
                }
            }
            _mm512_reduce_add_ps(acc.iter().fold(_mm512_setzero_ps(), |s, &x| _mm512_add_ps(s, x)))
        }
        crate::kernel::Avx512::detect_cpu()?;
        let iters = 200_000_000;
        let c0 = cpu_s();
        // SAFETY: AVX-512F was detected just above.
        std::hint::black_box(unsafe { chains(iters) });
        Some((iters * 24 * 32) as f64 / (cpu_s() - c0) / 1e9)
    }

    /// Register-only AVX2 FMA loop (12 independent chains), GFLOP per CPU-second.
    #[cfg(target_arch = "x86_64")]
    fn fma_peak_avx2() -> Option<f64> {
        use std::arch::x86_64::*;
        #[target_feature(enable = "avx2,fma")]
        fn chains(iters: usize) -> f32 {
            let mut acc = [_mm256_set1_ps(1.0); 12];
            let (b, a) = (_mm256_set1_ps(0.999_999), _mm256_set1_ps(1e-7));
            for _ in 0..iters {
                for x in acc.iter_mut() {
                    *x = _mm256_fmadd_ps(*x, b, a);
                }
            }
            let s = acc.iter().fold(_mm256_setzero_ps(), |s, &x| _mm256_add_ps(s, x));
            let mut out = [0.0f32; 8];
            // SAFETY: out holds 8 floats.
            unsafe { _mm256_storeu_ps(out.as_mut_ptr(), s) };
            out.iter().sum()
        }
        crate::kernel_avx2::Avx2::detect_cpu()?;
        let iters = 400_000_000;
        let c0 = cpu_s();
        // SAFETY: AVX2 and FMA were detected just above.
        std::hint::black_box(unsafe { chains(iters) });
        Some((iters * 12 * 16) as f64 / (cpu_s() - c0) / 1e9)
    }

    #[test]
    #[ignore]
    fn gemm_rate() {
        #[cfg(target_arch = "x86_64")]
        if let Some(peak) = fma_peak() {
            eprintln!("AVX-512 FMA peak (register-only loop): {peak:.1} GFLOP per CPU-s");
        } else if let Some(peak) = fma_peak_avx2() {
            eprintln!("AVX2 FMA peak (register-only loop): {peak:.1} GFLOP per CPU-s");
        }
        let shapes: [(&str, usize, usize, usize, usize, bool); 11] = [
            ("fwd hidden a·b", 0, 256, 256, 256, false),
            ("fwd hidden a·b", 0, 512, 256, 256, false),
            ("fwd first a·b", 0, 512, 256, 23, false),
            ("fwd out a·b", 0, 512, 4, 256, false),
            ("fwd out a·b", 0, 512, 1, 256, false),
            ("dW hidden aᵀ·b", 1, 256, 256, 512, true),
            ("dW first aᵀ·b", 1, 23, 256, 512, true),
            ("dW out aᵀ·b", 1, 256, 4, 512, true),
            ("dX hidden a·bᵀ", 2, 512, 256, 256, false),
            ("dX out a·bᵀ", 2, 512, 256, 4, false),
            ("dX out a·bᵀ", 2, 512, 256, 1, false),
        ];
        let fallback: [Product; 3] = [gemm_crate::matmul, gemm_crate::matmul_at_b, gemm_crate::matmul_a_bt];
        eprintln!("{:<16} {:>4} {:>4} {:>4}  {:>8} {:>8} {:>6}", "product", "m", "n", "k", "new", "gemm", "ratio");
        // GEMM_RATE_ONLY=<index> measures one shape (e.g. under a profiler).
        let only: Option<usize> = std::env::var("GEMM_RATE_ONLY").ok().and_then(|v| v.parse().ok());
        for (idx, (name, op, m, n, k, acc)) in shapes.into_iter().enumerate() {
            if only.is_some_and(|o| o != idx) {
                continue;
            }
            let Some(new) = super::tests::kernel_op(op).or_else(|| super::tests::avx2_op(op)) else {
                eprintln!("no AVX-512F nor AVX2 + FMA: nothing to compare");
                return;
            };
            let old = fallback[op];
            // Best of three interleaved rounds each (background load makes single rounds noisy).
            let mut best = [0.0f64; 2];
            for _ in 0..3 {
                best[0] = best[0].max(rate(new, m, n, k, acc, 0.6));
                best[1] = best[1].max(rate(old, m, n, k, acc, 0.6));
            }
            eprintln!("{name:<16} {m:>4} {n:>4} {k:>4}  {:>8.1} {:>8.1} {:>5.2}×", best[0], best[1], best[0] / best[1]);
        }
    }
}
