//! Thin safe wrappers over the `gemm` crate's strided f32 matrix product.
//!
//! All matrices here are dense row-major slices; transposes are expressed through strides, so no
//! copy is ever made. `gemm` picks its AVX2/AVX-512 micro-kernel at run time; we always call it
//! single-threaded (`Parallelism::None`) because the callers split batches into fixed row chunks
//! across rayon workers, which was measured faster than letting `gemm` thread one product (NOTES.md)
//! and keeps results independent of the thread count.

use gemm::{gemm, Parallelism};

/// `c (m×n) [+]= a (m×k) · b (k×n)`, all row-major and contiguous.
pub fn matmul(c: &mut [f32], a: &[f32], b: &[f32], m: usize, n: usize, k: usize, accumulate: bool) {
    assert!(c.len() >= m * n && a.len() >= m * k && b.len() >= k * n, "matmul: slice too short");
    // SAFETY: the asserts above bound every index gemm touches: c is m×n with row stride n,
    // a is m×k with row stride k, b is k×n with row stride n.
    unsafe {
        gemm(
            m, n, k, c.as_mut_ptr(), 1, n as isize, accumulate, a.as_ptr(), 1, k as isize, b.as_ptr(), 1,
            n as isize, 1.0, 1.0, false, false, false, Parallelism::None,
        )
    }
}

/// `c (m×n) [+]= aᵀ · b` where `a` is stored row-major as k×m and `b` as k×n (weight gradients:
/// `dW = Xᵀ · dY`).
pub fn matmul_at_b(c: &mut [f32], a: &[f32], b: &[f32], m: usize, n: usize, k: usize, accumulate: bool) {
    assert!(c.len() >= m * n && a.len() >= k * m && b.len() >= k * n, "matmul_at_b: slice too short");
    // SAFETY: aᵀ element (i, r) is a[r*m + i] (column stride m, row stride 1), in bounds by the assert.
    unsafe {
        gemm(
            m, n, k, c.as_mut_ptr(), 1, n as isize, accumulate, a.as_ptr(), m as isize, 1, b.as_ptr(), 1,
            n as isize, 1.0, 1.0, false, false, false, Parallelism::None,
        )
    }
}

/// `c (m×n) [+]= a · bᵀ` where `a` is m×k and `b` is stored row-major as n×k (input gradients:
/// `dX = dY · Wᵀ` with W stored in×out, i.e. `b` = W, n = in, k = out).
pub fn matmul_a_bt(c: &mut [f32], a: &[f32], b: &[f32], m: usize, n: usize, k: usize, accumulate: bool) {
    assert!(c.len() >= m * n && a.len() >= m * k && b.len() >= n * k, "matmul_a_bt: slice too short");
    // SAFETY: bᵀ element (o, i) is b[i*k + o] (column stride k, row stride 1), in bounds by the assert.
    unsafe {
        gemm(
            m, n, k, c.as_mut_ptr(), 1, n as isize, accumulate, a.as_ptr(), 1, k as isize, b.as_ptr(),
            k as isize, 1, 1.0, 1.0, false, false, false, Parallelism::None,
        )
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

    #[test]
    #[ignore]
    fn gemm_rate() {
        let (m, n, k) = (512, 256, 256);
        let a = vec![0.5f32; m * k];
        let b = vec![0.25f32; k * n];
        let mut c = vec![0.0f32; m * n];
        for (name, f) in [
            ("a·b", matmul as fn(&mut [f32], &[f32], &[f32], usize, usize, usize, bool)),
            ("aᵀ·b", matmul_at_b),
            ("a·bᵀ", matmul_a_bt),
        ] {
            f(&mut c, &a, &b, m, n, k, false);
            let c0 = cpu_s();
            let reps = 400;
            for _ in 0..reps {
                f(&mut c, &a, &b, m, n, k, false);
            }
            let cpu = cpu_s() - c0;
            eprintln!("{name}: {:.1} GFLOP per CPU-s", (2 * m * n * k * reps) as f64 / cpu / 1e9);
        }
    }
}
