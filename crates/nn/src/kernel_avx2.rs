//! Hand-written AVX2 + FMA kernels for the three f32 matrix products of `gemm_ops` (row-major,
//! single-threaded, deterministic), for x86-64 CPUs without AVX-512F (e.g. AMD Zen 2/3).
//!
//! Why hand-written (project rule: only where measurably better, and say so): on a 2-core AMD
//! EPYC (Zen 3, 2026-12-23, `gemm_rate` in `gemm_ops.rs`, GFLOP per CPU-second, the register-only
//! AVX2 FMA loop at 76.8) the `gemm` crate's AVX2 kernels already reach 72–86 on the 256-wide
//! products, and these are level there (0.92–1.11×), but they are 1.4–2.9× faster on the 4-wide
//! output layers (63 against 22 forward, 41 against 19 for the weight gradient) and the PPO update
//! went from 58–59 k to 70–71 k samples per CPU-second (`ppo` `cpu_time` bench, 1 thread; 1.06–1.15×
//! end to end in `aerodash bench train`). The AVX-512 machine keeps `kernel.rs`.
//!
//! Every output element is `c₀ + Σ_p a_ip·b_pj` with one fused multiply-add per `p` in increasing
//! `p`, on every path (the AVX-512 kernels' main-path order), so a result is a pure function of
//! its inputs: independent of m, of the row position, of any thread split, and equal, bit for bit,
//! to a scalar `mul_add` loop (tested) and to the AVX-512 kernels' main path.
//!
//! Design
//! - Main path: micro-tiles of [`MR`]×[`NR`] = 6 rows × 16 columns in 12 ymm accumulators; per
//!   step `p` two vectors of packed B are loaded and each of the 6 A elements is broadcast and
//!   FMA-ed into its row (2 FMA + ~1.3 loads per cycle: the FMA ports are the bound). B is packed,
//!   [`KC`] = 256 rows × up to [`NC`] columns at a time (≤ 256 KiB, L2-resident), into 16-column
//!   panels (zero-padded), from row-major B or from its transpose (`a·bᵀ`); C is swept row block
//!   by row block so A's row block stays in L1 across the panels. Outputs at most 8 wide use one
//!   vector per tile row. Column edges use masked loads and stores, row edges smaller tiles.
//! - Narrow `aᵀ·b` (n ≤ 8: the output layers' weight gradients): vectorised over the m output
//!   rows, which are contiguous in each row of a; all n columns in registers.
//! - k = 1: an outer product row by row.

#![warn(unsafe_op_in_unsafe_fn)]

use std::arch::x86_64::*;
use std::cell::RefCell;
use std::sync::OnceLock;

/// Rows of a micro-tile.
pub(crate) const MR: usize = 6;
/// Columns of a micro-tile (two ymm vectors).
pub(crate) const NR: usize = 16;
/// Rows of B per packed block.
pub(crate) const KC: usize = 256;
/// Columns of B per packed block (KC × NC × 4 B = 256 KiB).
pub(crate) const NC: usize = 256;
/// `aᵀ·b` outputs at most this wide take the narrow path.
pub(crate) const NARROW: usize = 8;

/// Proof that the running CPU supports AVX2 and FMA; only [`Avx2::detect_cpu`] makes one, so the
/// safe entry points below can call the `#[target_feature]` kernels.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Avx2(());

impl Avx2 {
    /// `Some` if the CPU has AVX2 and FMA (detected once, then cached).
    pub(crate) fn detect_cpu() -> Option<Self> {
        static HAS: OnceLock<bool> = OnceLock::new();
        HAS.get_or_init(|| is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")).then_some(Avx2(()))
    }
}

thread_local! {
    /// Reused per-thread packing scratch: allocated on first use, so steady-state products
    /// allocate nothing.
    static SCRATCH: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
}

/// Floats of packing scratch.
const PANEL_CAP: usize = KC * NC;

/// Runs `f` on a 32-byte aligned scratch pointer valid for PANEL_CAP f32 reads and writes.
fn with_panel<R>(f: impl FnOnce(*mut f32) -> R) -> R {
    SCRATCH.with_borrow_mut(|v| {
        if v.len() < PANEL_CAP + 8 {
            v.resize(PANEL_CAP + 8, 0.0);
        }
        let off = v.as_ptr().align_offset(32).min(8);
        f(v[off..off + PANEL_CAP].as_mut_ptr())
    })
}

/// Lane mask of the first `w` (clamped to 0..=8) lanes of a ymm vector.
#[inline]
#[target_feature(enable = "avx2,fma")]
fn lane_mask(w: usize) -> __m256i {
    _mm256_cmpgt_epi32(_mm256_set1_epi32(w.min(8) as i32), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7))
}

/// Handles empty products; returns true when nothing is left to do.
fn trivial(c: &mut [f32], m: usize, n: usize, k: usize, accumulate: bool) -> bool {
    if m == 0 || n == 0 {
        return true;
    }
    if k == 0 {
        if !accumulate {
            c[..m * n].fill(0.0);
        }
        return true;
    }
    false
}

/// How B(p, j) is stored.
#[derive(Clone, Copy, PartialEq, Eq)]
enum BSrc {
    /// b[p·n + j] (k×n row-major).
    RowMajor,
    /// b[j·k + p] (n×k row-major, i.e. bᵀ).
    Transposed,
}

/// `c (m×n) [+]= a (m×k) · b (k×n)`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn matmul(_cpu: Avx2, c: &mut [f32], a: &[f32], b: &[f32], m: usize, n: usize, k: usize, accumulate: bool) {
    assert!(c.len() >= m * n && a.len() >= m * k && b.len() >= k * n, "matmul: slice too short");
    if trivial(c, m, n, k, accumulate) {
        return;
    }
    if k == 1 {
        // SAFETY: AVX2+FMA present; with k = 1 every layout is a (m) and b (n), asserted above.
        return unsafe { outer(c.as_mut_ptr(), a.as_ptr(), b.as_ptr(), m, n, accumulate) };
    }
    if n <= NARROW && n * k <= PANEL_CAP {
        return with_panel(|bt| {
            // SAFETY: bt[j·k + p] = b[p·n + j] with p < k, j < n stays inside both (n·k ≤
            // PANEL_CAP, b.len() ≥ k·n above).
            unsafe {
                for p in 0..k {
                    for j in 0..n {
                        *bt.add(j * k + p) = b[p * n + j];
                    }
                }
            }
            // SAFETY: AVX2+FMA present; c is m×n, a is m×k (asserted above), bt is n×k (filled).
            unsafe { dot_all(c.as_mut_ptr(), a.as_ptr(), bt, m, n, k, accumulate) }
        });
    }
    with_panel(|panel| {
        // SAFETY: AVX2+FMA present; A(i,p) = a[i·k + p] (m×k), B(p,j) = b[p·n + j] (k×n), c is
        // m×n, all asserted above; panel holds PANEL_CAP floats, 32-byte aligned.
        unsafe { blocked::<false>(c.as_mut_ptr(), a.as_ptr(), b.as_ptr(), m, n, k, BSrc::RowMajor, accumulate, panel) }
    });
}

/// `c (m×n) [+]= aᵀ · b` with a stored k×m and b stored k×n.
#[allow(clippy::too_many_arguments)]
pub(crate) fn matmul_at_b(
    _cpu: Avx2,
    c: &mut [f32],
    a: &[f32],
    b: &[f32],
    m: usize,
    n: usize,
    k: usize,
    accumulate: bool,
) {
    assert!(c.len() >= m * n && a.len() >= k * m && b.len() >= k * n, "matmul_at_b: slice too short");
    if trivial(c, m, n, k, accumulate) {
        return;
    }
    if k == 1 {
        // SAFETY: AVX2+FMA present; with k = 1 every layout is a (m) and b (n), asserted above.
        return unsafe { outer(c.as_mut_ptr(), a.as_ptr(), b.as_ptr(), m, n, accumulate) };
    }
    if n <= NARROW {
        // SAFETY: AVX2+FMA present; a is k×m, b is k×n, c is m×n (asserted above).
        return unsafe { at_b_narrow_all(c.as_mut_ptr(), a.as_ptr(), b.as_ptr(), m, n, k, accumulate) };
    }
    with_panel(|panel| {
        // SAFETY: AVX2+FMA present; A(i,p) = a[p·m + i] (a is k×m), B(p,j) = b[p·n + j], c is
        // m×n, all asserted above; panel holds PANEL_CAP floats, 32-byte aligned.
        unsafe { blocked::<true>(c.as_mut_ptr(), a.as_ptr(), b.as_ptr(), m, n, k, BSrc::RowMajor, accumulate, panel) }
    });
}

/// `c (m×n) [+]= a · bᵀ` with a stored m×k and b stored n×k.
#[allow(clippy::too_many_arguments)]
pub(crate) fn matmul_a_bt(
    _cpu: Avx2,
    c: &mut [f32],
    a: &[f32],
    b: &[f32],
    m: usize,
    n: usize,
    k: usize,
    accumulate: bool,
) {
    assert!(c.len() >= m * n && a.len() >= m * k && b.len() >= n * k, "matmul_a_bt: slice too short");
    if trivial(c, m, n, k, accumulate) {
        return;
    }
    if k == 1 {
        // SAFETY: AVX2+FMA present; with k = 1 every layout is a (m) and b (n), asserted above.
        return unsafe { outer(c.as_mut_ptr(), a.as_ptr(), b.as_ptr(), m, n, accumulate) };
    }
    if n <= NARROW {
        // SAFETY: AVX2+FMA present; a is m×k, b is n×k (= the transposed operand dot_all wants),
        // c is m×n, all asserted above.
        return unsafe { dot_all(c.as_mut_ptr(), a.as_ptr(), b.as_ptr(), m, n, k, accumulate) };
    }
    with_panel(|panel| {
        // SAFETY: AVX2+FMA present; A(i,p) = a[i·k + p], B(p,j) = b[j·k + p] (b is n×k), c is
        // m×n, all asserted above; panel holds PANEL_CAP floats, 32-byte aligned.
        unsafe {
            blocked::<false>(c.as_mut_ptr(), a.as_ptr(), b.as_ptr(), m, n, k, BSrc::Transposed, accumulate, panel)
        }
    });
}

/// k = 1: C(i, j) = fma(a[i], b[j], c₀ or 0), row by row.
///
/// # Safety
/// AVX2+FMA; c valid for m·n, a for m, b for n floats.
#[target_feature(enable = "avx2,fma")]
unsafe fn outer(c: *mut f32, a: *const f32, b: *const f32, m: usize, n: usize, accumulate: bool) {
    for i in 0..m {
        // SAFETY: i < m.
        let ai = _mm256_set1_ps(unsafe { *a.add(i) });
        let mut j = 0;
        while j + 8 <= n {
            // SAFETY: columns j..j + 8 ≤ n of row i < m.
            unsafe {
                let dst = c.add(i * n + j);
                let c0 = if accumulate { _mm256_loadu_ps(dst) } else { _mm256_setzero_ps() };
                _mm256_storeu_ps(dst, _mm256_fmadd_ps(ai, _mm256_loadu_ps(b.add(j)), c0));
            }
            j += 8;
        }
        if j < n {
            let mask = lane_mask(n - j);
            // SAFETY: lanes masked to j + l < n, row i < m.
            unsafe {
                let dst = c.add(i * n + j);
                let c0 = if accumulate { _mm256_maskload_ps(dst, mask) } else { _mm256_setzero_ps() };
                _mm256_maskstore_ps(dst, mask, _mm256_fmadd_ps(ai, _mm256_maskload_ps(b.add(j), mask), c0));
            }
        }
    }
}

/// Main path: C (m×n, row stride n) [+]= A·B with A(i,p) = a[p·m + i] if `AT` else a[i·k + p].
///
/// # Safety
/// AVX2+FMA; c valid for m·n reads/writes; a valid for m·k reads; b valid for k·n reads in the
/// layout `bsrc`; `panel` valid for PANEL_CAP reads/writes, 32-byte aligned, not aliasing the
/// others; m, n, k ≥ 1.
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn blocked<const AT: bool>(
    c: *mut f32,
    a: *const f32,
    b: *const f32,
    m: usize,
    n: usize,
    k: usize,
    bsrc: BSrc,
    accumulate: bool,
    panel: *mut f32,
) {
    let lda = if AT { m } else { k };
    let mut p0 = 0;
    while p0 < k {
        let kc = KC.min(k - p0);
        let load_c = accumulate || p0 > 0;
        let mut j0 = 0;
        while j0 < n {
            let nc = NC.min(n - j0);
            let panels = nc.div_ceil(NR);
            for jp in 0..panels {
                let (jj, w) = (j0 + jp * NR, NR.min(nc - jp * NR));
                // SAFETY: panel jp's slot ends at (jp + 1)·kc·NR ≤ KC·NC = PANEL_CAP; the source
                // block (rows p0..p0+kc, columns jj..jj+w of B) is inside b.
                unsafe {
                    let dst = panel.add(jp * kc * NR);
                    match bsrc {
                        BSrc::RowMajor => pack_rows(dst, b.add(p0 * n + jj), n, kc, w),
                        BSrc::Transposed => pack_cols(dst, b.add(jj * k + p0), k, kc, w),
                    }
                }
            }
            for i0 in (0..m).step_by(MR) {
                let r = MR.min(m - i0);
                for jp in 0..panels {
                    let (jj, w) = (j0 + jp * NR, NR.min(nc - jp * NR));
                    // SAFETY: i0 + r ≤ m and jj + w ≤ n, so A(i0.., p0..p0+kc), C(i0.., jj..) and the
                    // tile's masked columns are inside a and c; the packed panel holds kc rows of NR.
                    unsafe {
                        let ap = if AT { a.add(p0 * m + i0) } else { a.add(i0 * k + p0) };
                        tile_dyn::<AT>(r, w, kc, ap, lda, panel.add(jp * kc * NR), c.add(i0 * n + jj), n, load_c);
                    }
                }
            }
            j0 += NC;
        }
        p0 += KC;
    }
}

/// Copies rows 0..kc of a w ≤ 16 column block of row-major B (row stride `ldb`) into the panel
/// (row stride NR), zero-padding columns ≥ w.
///
/// # Safety
/// AVX2; `src` valid for reads of the kc×w block; `panel` valid for kc·NR writes, 32-byte aligned.
#[target_feature(enable = "avx2,fma")]
unsafe fn pack_rows(panel: *mut f32, src: *const f32, ldb: usize, kc: usize, w: usize) {
    let (m0, m1) = (lane_mask(w), lane_mask(w.saturating_sub(8)));
    for p in 0..kc {
        // SAFETY: masked lanes are < w, so inside row p of the block; panel row p has NR floats
        // and stays 32-byte aligned (NR·4 = 64 bytes a row).
        unsafe {
            let s = src.add(p * ldb);
            _mm256_store_ps(panel.add(p * NR), _mm256_maskload_ps(s, m0));
            let hi = if w > 8 { _mm256_maskload_ps(s.add(8), m1) } else { _mm256_setzero_ps() };
            _mm256_store_ps(panel.add(p * NR + 8), hi);
        }
    }
}

/// Packs B(p, j) = src[j·ldb + p] (bᵀ storage, j < w ≤ 16, p < kc) into the panel (row stride
/// NR), zero-padding columns ≥ w.
///
/// # Safety
/// `src` valid for reads of src[j·ldb + p], j < w, p < kc; `panel` valid for kc·NR writes.
#[target_feature(enable = "avx2,fma")]
unsafe fn pack_cols(panel: *mut f32, src: *const f32, ldb: usize, kc: usize, w: usize) {
    for p in 0..kc {
        for j in 0..NR {
            // SAFETY: j < w reads inside the block by the contract; panel row p has NR floats.
            unsafe { *panel.add(p * NR + j) = if j < w { *src.add(j * ldb + p) } else { 0.0 } };
        }
    }
}

/// Dispatches one tile of `r` (1..=MR) rows and `w` (1..=NR) columns to its monomorphised
/// [`tile`].
///
/// # Safety
/// As [`tile`].
#[inline]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn tile_dyn<const AT: bool>(
    r: usize,
    w: usize,
    kc: usize,
    a: *const f32,
    lda: usize,
    b: *const f32,
    c: *mut f32,
    ldc: usize,
    load_c: bool,
) {
    macro_rules! go {
        ($r:literal, $nv:literal) => {
            // SAFETY: forwarded contract.
            unsafe { tile::<$r, $nv, AT>(kc, a, lda, b, c, ldc, w, load_c) }
        };
    }
    macro_rules! rows {
        ($($r:literal)*) => {
            match (r, w > 8) {
                $( ($r, false) => go!($r, 1), ($r, true) => go!($r, 2), )*
                _ => unreachable!("tile shape beyond MR × NR"),
            }
        };
    }
    const _: () = assert!(MR == 6 && NR == 16, "the match below lists 6 rows × 2 vectors");
    rows!(1 2 3 4 5 6)
}

/// One R × w (w ≤ 8·NV) tile: C(i, j) [+]= Σ_{p<kc} A(i,p)·B(p,j), with A(i,p) = a[p·lda + i] if
/// `AT` else a[i·lda + p], B(p, j) = b[p·NR + j] (packed, 32-byte aligned), C(i, j) = c[i·ldc + j].
///
/// # Safety
/// AVX2+FMA; i < R, p < kc address valid A elements; C rows i < R valid for columns j < w; b valid
/// for kc rows of NR floats, 32-byte aligned.
#[inline]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)]
unsafe fn tile<const R: usize, const NV: usize, const AT: bool>(
    kc: usize,
    a: *const f32,
    lda: usize,
    b: *const f32,
    c: *mut f32,
    ldc: usize,
    w: usize,
    load_c: bool,
) {
    let full = w == 8 * NV;
    let masks: [__m256i; NV] = std::array::from_fn(|v| lane_mask(w.saturating_sub(8 * v)));
    let mut acc = [[_mm256_setzero_ps(); NV]; R];
    if load_c {
        for (i, row) in acc.iter_mut().enumerate() {
            for (v, x) in row.iter_mut().enumerate() {
                // SAFETY: row i < R; lanes limited to the tile's w columns (full or masked).
                *x = unsafe {
                    let q = c.add(i * ldc + 8 * v);
                    if full {
                        _mm256_loadu_ps(q)
                    } else {
                        _mm256_maskload_ps(q, masks[v])
                    }
                };
            }
        }
    }
    // Row pointers of A (for !AT; rows are lda apart, the step p moves 1 along each).
    let rows: [*const f32; R] = std::array::from_fn(|i| a.wrapping_add(i * lda));
    for p in 0..kc {
        // SAFETY: packed B row p < kc holds NR floats, 32-byte aligned.
        let bv: [__m256; NV] = std::array::from_fn(|v| unsafe { _mm256_load_ps(b.add(p * NR + 8 * v)) });
        for (i, row) in acc.iter_mut().enumerate() {
            // SAFETY: A(i, p) with i < R, p < kc is a valid element by the contract.
            let x = unsafe {
                if AT {
                    *a.add(p * lda + i)
                } else {
                    *rows[i].add(p)
                }
            };
            let av = _mm256_set1_ps(x);
            for (x, &bb) in row.iter_mut().zip(&bv) {
                *x = _mm256_fmadd_ps(av, bb, *x);
            }
        }
    }
    for (i, row) in acc.iter().enumerate() {
        for (v, &x) in row.iter().enumerate() {
            // SAFETY: row i < R; lanes limited to the tile's w columns (full or masked).
            unsafe {
                let q = c.add(i * ldc + 8 * v);
                if full {
                    _mm256_storeu_ps(q, x)
                } else {
                    _mm256_maskstore_ps(q, masks[v], x)
                }
            }
        }
    }
}

/// Narrow `aᵀ·b`: C (m×n) [+]= aᵀ·b, a k×m, b k×n, n ≤ NARROW.
///
/// # Safety
/// AVX2+FMA; c valid for m·n, a for k·m, b for k·n floats; 1 ≤ n ≤ NARROW.
#[target_feature(enable = "avx2,fma")]
unsafe fn at_b_narrow_all(c: *mut f32, a: *const f32, b: *const f32, m: usize, n: usize, k: usize, accumulate: bool) {
    // SAFETY: forwarded contract, N = n.
    unsafe {
        match n {
            1 => at_b_narrow::<1, 8>(c, a, b, m, k, accumulate),
            2 => at_b_narrow::<2, 6>(c, a, b, m, k, accumulate),
            3 => at_b_narrow::<3, 4>(c, a, b, m, k, accumulate),
            4 => at_b_narrow::<4, 3>(c, a, b, m, k, accumulate),
            5 => at_b_narrow::<5, 2>(c, a, b, m, k, accumulate),
            6 => at_b_narrow::<6, 2>(c, a, b, m, k, accumulate),
            7 => at_b_narrow::<7, 1>(c, a, b, m, k, accumulate),
            8 => at_b_narrow::<8, 1>(c, a, b, m, k, accumulate),
            _ => unreachable!("narrow path needs 1 ≤ n ≤ NARROW"),
        }
    }
}

/// Blocks of 8·IV output rows; per step p, IV vectors of a's row p (contiguous in i) times a
/// broadcast of each b(p, j). C(i, j) = c[i·N + j] goes through a transposing stack buffer.
///
/// # Safety
/// As [`at_b_narrow_all`] with n = N.
#[target_feature(enable = "avx2,fma")]
unsafe fn at_b_narrow<const N: usize, const IV: usize>(
    c: *mut f32,
    a: *const f32,
    b: *const f32,
    m: usize,
    k: usize,
    accumulate: bool,
) {
    let zero = _mm256_setzero_ps();
    let mut i0 = 0;
    while i0 < m {
        let rows = (8 * IV).min(m - i0);
        let masks: [__m256i; IV] = std::array::from_fn(|v| lane_mask(rows.saturating_sub(8 * v)));
        // Offsets of the live vectors; dead ones (no row left) re-point at the block start, so
        // every pointer formed stays inside a (their lanes are masked off anyway).
        let offs: [usize; IV] = std::array::from_fn(|v| if 8 * v < rows { 8 * v } else { 0 });
        let mut acc = [[zero; IV]; N];
        // Transposed C block: buf[j][r] = C(i0 + r, j).
        let mut buf = [[0.0f32; 64]; N];
        if accumulate {
            for r in 0..rows {
                for (j, bj) in buf.iter_mut().enumerate() {
                    // SAFETY: row i0 + r < m, column j < N.
                    bj[r] = unsafe { *c.add((i0 + r) * N + j) };
                }
            }
            for (accj, bj) in acc.iter_mut().zip(&buf) {
                for (v, x) in accj.iter_mut().enumerate() {
                    // SAFETY: bj holds 64 ≥ 8·IV floats.
                    *x = unsafe { _mm256_loadu_ps(bj.as_ptr().add(8 * v)) };
                }
            }
        }
        for p in 0..k {
            // SAFETY: row p < k of a, columns i0 + offs[v] + lane (masked to < m); b(p, j), j < N.
            unsafe {
                let ap = a.add(p * m + i0);
                let av: [__m256; IV] = std::array::from_fn(|v| _mm256_maskload_ps(ap.add(offs[v]), masks[v]));
                for (j, accj) in acc.iter_mut().enumerate() {
                    let bj = _mm256_set1_ps(*b.add(p * N + j));
                    for (x, &aa) in accj.iter_mut().zip(&av) {
                        *x = _mm256_fmadd_ps(aa, bj, *x);
                    }
                }
            }
        }
        for (accj, bj) in acc.iter().zip(buf.iter_mut()) {
            for (v, &x) in accj.iter().enumerate() {
                // SAFETY: bj holds 64 ≥ 8·IV floats.
                unsafe { _mm256_storeu_ps(bj.as_mut_ptr().add(8 * v), x) };
            }
        }
        for r in 0..rows {
            for (j, bj) in buf.iter().enumerate() {
                // SAFETY: row i0 + r < m, column j < N.
                unsafe { *c.add((i0 + r) * N + j) = bj[r] };
            }
        }
        i0 += 8 * IV;
    }
}

/// Narrow `a·bᵀ`: C (m×n) [+]= A·Btᵀ with A m×k and Bt n×k row-major, n ≤ NARROW.
///
/// # Safety
/// AVX2+FMA; c valid for m·n, a for m·k, bt for n·k floats; 1 ≤ n ≤ NARROW, k ≥ 1.
#[target_feature(enable = "avx2,fma")]
unsafe fn dot_all(c: *mut f32, a: *const f32, bt: *const f32, m: usize, n: usize, k: usize, accumulate: bool) {
    // SAFETY: forwarded contract, N = n.
    unsafe {
        match n {
            1 => dot_rows::<8, 1>(c, a, bt, m, k, accumulate),
            2 => dot_rows::<4, 2>(c, a, bt, m, k, accumulate),
            3 => dot_rows::<3, 3>(c, a, bt, m, k, accumulate),
            4 => dot_rows::<2, 4>(c, a, bt, m, k, accumulate),
            5 => dot_rows::<1, 5>(c, a, bt, m, k, accumulate),
            6 => dot_rows::<1, 6>(c, a, bt, m, k, accumulate),
            7 => dot_rows::<1, 7>(c, a, bt, m, k, accumulate),
            8 => dot_rows::<1, 8>(c, a, bt, m, k, accumulate),
            _ => unreachable!("narrow path needs 1 ≤ n ≤ NARROW"),
        }
    }
}

/// # Safety
/// As [`dot_all`] with n = N.
#[target_feature(enable = "avx2,fma")]
unsafe fn dot_rows<const R: usize, const N: usize>(
    c: *mut f32,
    a: *const f32,
    bt: *const f32,
    m: usize,
    k: usize,
    accumulate: bool,
) {
    let mut i = 0;
    while i + R <= m {
        // SAFETY: rows i..i+R < m.
        unsafe { dot_tile::<R, N>(c.add(i * N), a.add(i * k), bt, k, accumulate) };
        i += R;
    }
    while i < m {
        // SAFETY: row i < m.
        unsafe { dot_tile::<1, N>(c.add(i * N), a.add(i * k), bt, k, accumulate) };
        i += 1;
    }
}

/// R rows × N columns of dot products along k: lane l of an 8-lane accumulator sums the terms
/// p ≡ l (mod 8) by sequential FMA (the tail zero-padded), then the lanes are added as
/// ((s₀+s₄) + (s₂+s₆)) + ((s₁+s₅) + (s₃+s₇)), and added to c₀ when accumulating (the order the
/// tests reproduce in scalar code).
///
/// # Safety
/// AVX2+FMA; a valid for R rows of k floats, bt for N rows of k, c for R rows of N.
#[inline]
#[target_feature(enable = "avx2,fma")]
unsafe fn dot_tile<const R: usize, const N: usize>(
    c: *mut f32,
    a: *const f32,
    bt: *const f32,
    k: usize,
    accumulate: bool,
) {
    let mut acc = [[_mm256_setzero_ps(); N]; R];
    let mut p = 0;
    while p + 8 <= k {
        // SAFETY: p + 8 ≤ k; rows r < R of a, j < N of bt.
        unsafe {
            let bv: [__m256; N] = std::array::from_fn(|j| _mm256_loadu_ps(bt.add(j * k + p)));
            for (r, row) in acc.iter_mut().enumerate() {
                let av = _mm256_loadu_ps(a.add(r * k + p));
                for (x, &bb) in row.iter_mut().zip(&bv) {
                    *x = _mm256_fmadd_ps(av, bb, *x);
                }
            }
        }
        p += 8;
    }
    if p < k {
        let mask = lane_mask(k - p);
        // SAFETY: lanes masked to p + l < k; rows r < R of a, j < N of bt.
        unsafe {
            let bv: [__m256; N] = std::array::from_fn(|j| _mm256_maskload_ps(bt.add(j * k + p), mask));
            for (r, row) in acc.iter_mut().enumerate() {
                let av = _mm256_maskload_ps(a.add(r * k + p), mask);
                for (x, &bb) in row.iter_mut().zip(&bv) {
                    *x = _mm256_fmadd_ps(av, bb, *x);
                }
            }
        }
    }
    for (r, row) in acc.iter().enumerate() {
        for (j, &x) in row.iter().enumerate() {
            let t = _mm_add_ps(_mm256_castps256_ps128(x), _mm256_extractf128_ps::<1>(x));
            let u = _mm_add_ps(t, _mm_movehl_ps(t, t));
            let s = _mm_cvtss_f32(_mm_add_ss(u, _mm_shuffle_ps::<1>(u, u)));
            // SAFETY: r < R, j < N.
            unsafe {
                let dst = c.add(r * N + j);
                *dst = if accumulate { *dst + s } else { s };
            }
        }
    }
}
