//! Hand-written AVX-512 kernels for the three f32 matrix products of `gemm_ops` (row-major,
//! single-threaded, deterministic).
//!
//! Why hand-written (project rule: only where measurably better, and say so): the `gemm` crate
//! as configured (0.19 without its `x86-v4` feature) runs its AVX2+FMA micro-kernels on this
//! Sapphire Rapids (profile: `gemm_f32::microkernel::fma::f32::x2x6`), ~50 GFLOP per CPU-second at
//! 512×256×256; these kernels reach ~95–110 there (register-only FMA loop: ~150–170), and 3–6× on
//! the narrow output layers, where `gemm` is at 13–20. Table: `gemm_rate` in `gemm_ops.rs` (same
//! run, both implementations, background training load); end to end the PPO update per CPU-second
//! went from ~52 k to ~85–100 k samples (`ppo` `cpu_time` bench). For the record, `gemm` with
//! `x86-v4` (AVX-512) measured about level with these kernels on the 256-wide products (within
//! the ±15 % noise of the loaded machine) but stays 3–6× slower on the narrow ones, and does not
//! give the row-chunk/split-k bit-invariance below. CPUs with AVX2 + FMA but no AVX-512F run
//! `kernel_avx2.rs` (the same main-path summation order, so the two agree bit for bit there);
//! other CPUs and architectures keep `gemm`.
//!
//! Design
//! - Main path (n > [`NARROW`]): register-blocked micro-tiles of [`MR`]×[`NR`] = 12 rows × 32
//!   columns held in 24 zmm accumulators; per step `p` two vectors of B are loaded and each of the
//!   12 A elements is broadcast and FMA-ed into its row (12×32, 6×64, 8×48, 14×32 measured alike
//!   in L1 on a Sapphire Rapids; 6×64 0.96× on a Zen 5 EPYC; 12×32 kept). B is packed into an
//!   aligned, contiguous per-thread buffer, in [`KC`] = 256 row blocks (1.04× the PPO update of
//!   KC = 128 on the Zen 5, per CPU-second; KC = 256 measured slower on the Sapphire Rapids),
//!   whenever several row blocks reuse it (m > MR) and always when it is stored transposed
//!   (`a·bᵀ`, packed by in-register 16×16 transposes). With m > 2·MR the whole
//!   KC-row block of B is packed (≤ 512 KiB) and C is swept row block by row block, so A's row
//!   block stays in L1 across the 32-column panels; with few row blocks (or a very wide B) one
//!   32 KiB panel at a time is packed and all row blocks run over it from L1. In the row-block
//!   sweep a row-major A (`a·b`, `a·bᵀ`) is packed too, one MR×KC block at a time, column by
//!   column, so every tile reads A as `aᵀ·b` reads it in place: MR broadcasts from one pointer
//!   (read through twelve row pointers the tile loop spilled accumulators; packing took the
//!   512×256×256 `a·b` from 55 % to the `aᵀ·b` path's share of the FMA peak on a Zen 5 EPYC).
//!   Otherwise A is read in place through its strides. Column edges use masked loads/stores, row
//!   edges smaller tiles (1..=11 rows).
//!   Summation order: every output element is `c₀ + Σ_p a_ip·b_pj` with one fused multiply-add per
//!   `p` in increasing `p` (k-blocking reloads the partial sums, so it does not change the order).
//!   The result is therefore a pure function of the inputs, independent of m, of the row
//!   position and of any thread split, and `aᵀ·b` over k rows equals two accumulated calls over
//!   the first and the remaining rows (tested bit for bit against a scalar `mul_add` loop).
//! - k = 1 (the critic's 1-wide output layer in `a·bᵀ`): an outer product written row by row
//!   (store-bound), same FMA result as the main path.
//! - Narrow outputs (n ≤ [`NARROW`], the 1- and 4-wide output layers):
//!   - `a·b` and `a·bᵀ`: dot products along k (16 k-lanes per vector, a few rows × all n columns
//!     per tile, horizontal sum at the end); `a·b` first copies b transposed (n×k, tiny) into the
//!     per-thread buffer. (A 32-wide tile would waste 7/8 or 31/32 of its lanes.)
//!   - `aᵀ·b`: vectorised over the m output rows (contiguous in each row of a), all n columns in
//!     registers, C read/written by gather/scatter; summation order as in the main path.

#![warn(unsafe_op_in_unsafe_fn)]

#[cfg(target_arch = "x86_64")]
pub(crate) use x86::*;

#[cfg(target_arch = "x86_64")]
mod x86 {
    use std::arch::x86_64::*;
    use std::cell::RefCell;
    use std::sync::OnceLock;

    /// Rows of a micro-tile.
    pub(crate) const MR: usize = 12;
    /// Columns of a micro-tile (two zmm vectors).
    pub(crate) const NR: usize = 16 * NV_MAX;
    /// zmm vectors per tile row.
    const NV_MAX: usize = 2;
    /// Rows of B per packed panel (KC × NR × 4 B, stays in L1 while the row blocks run).
    pub(crate) const KC: usize = 256;
    /// Floats of B packing scratch (512 KiB): all panels of a KC-row block of B up to n = 512.
    const PANEL_CAP: usize = 4096 * NR;
    /// Floats of scratch per call: the B panels, then one packed MR×KC block of A.
    const SCRATCH_CAP: usize = PANEL_CAP + MR * KC;
    /// Outputs at most this wide take the narrow paths.
    pub(crate) const NARROW: usize = 8;

    /// Proof that the running CPU supports AVX-512F; only [`Avx512::detect`] makes one, so the
    /// safe entry points below can call the `#[target_feature]` kernels.
    #[derive(Clone, Copy, Debug)]
    pub(crate) struct Avx512(());

    impl Avx512 {
        /// `Some` if the CPU has AVX-512F (whatever `NN_KERNEL` says; tests and benches).
        pub(crate) fn detect_cpu() -> Option<Self> {
            static HAS: OnceLock<bool> = OnceLock::new();
            HAS.get_or_init(|| is_x86_feature_detected!("avx512f")).then_some(Avx512(()))
        }
    }

    /// The hand-written kernels the products run on.
    #[derive(Clone, Copy, Debug)]
    pub(crate) enum Kernels {
        /// AVX-512F (this file).
        Avx512(Avx512),
        /// AVX2 + FMA (`kernel_avx2.rs`).
        Avx2(crate::kernel_avx2::Avx2),
    }

    impl Kernels {
        /// The best kernels the CPU runs (AVX-512F, else AVX2 + FMA; detected once, then cached),
        /// or `None` for the `gemm` crate. The environment variable `NN_KERNEL` overrides the
        /// choice: `gemm` forces the `gemm` crate and `avx2` the AVX2 kernels (where the CPU has
        /// them), for end-to-end A/B measurements such as `NN_KERNEL=gemm aerodash bench ppo`.
        /// The AVX-512 narrow paths and the `gemm` crate round differently from the rest, so don't
        /// switch within a run that must resume bit-exactly.
        pub(crate) fn detect() -> Option<Self> {
            static USE: OnceLock<Option<Kernels>> = OnceLock::new();
            *USE.get_or_init(|| {
                let avx2 = crate::kernel_avx2::Avx2::detect_cpu().map(Kernels::Avx2);
                match std::env::var("NN_KERNEL").as_deref() {
                    Ok("gemm") => None,
                    Ok("avx2") => avx2,
                    _ => Avx512::detect_cpu().map(Kernels::Avx512).or(avx2),
                }
            })
        }
    }

    thread_local! {
        /// Reused per-thread scratch (packed B panels, transposed narrow B): allocated on first use,
        /// so steady-state products allocate nothing.
        static SCRATCH: RefCell<Vec<f32>> = const { RefCell::new(Vec::new()) };
    }

    /// Runs `f` on a 64-byte aligned scratch pointer valid for `len` f32 reads and writes (contents:
    /// leftovers of earlier calls, or zeros; every user writes what it then reads).
    fn with_scratch<R>(len: usize, f: impl FnOnce(*mut f32) -> R) -> R {
        SCRATCH.with_borrow_mut(|v| {
            if v.len() < len + 16 {
                v.resize(len + 16, 0.0);
            }
            let off = v.as_ptr().align_offset(64).min(16);
            f(v[off..off + len].as_mut_ptr())
        })
    }

    /// Bit mask of the first `w` (clamped to 0..=16) lanes.
    #[inline(always)]
    fn lane_mask(w: usize) -> u16 {
        if w >= 16 {
            u16::MAX
        } else {
            (1u16 << w) - 1
        }
    }

    /// `c (m×n) [+]= a (m×k) · b (k×n)`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn matmul(
        _cpu: Avx512,
        c: &mut [f32],
        a: &[f32],
        b: &[f32],
        m: usize,
        n: usize,
        k: usize,
        accumulate: bool,
    ) {
        assert!(c.len() >= m * n && a.len() >= m * k && b.len() >= k * n, "matmul: slice too short");
        if trivial(c, m, n, k, accumulate) {
            return;
        }
        if k == 1 {
            // SAFETY: AVX-512F is present; with k = 1 every layout is a (m) and b (n), asserted above.
            return unsafe { outer(c.as_mut_ptr(), a.as_ptr(), b.as_ptr(), m, n, accumulate) };
        }
        if n <= NARROW {
            with_scratch(n * k, |bt| {
                // SAFETY: `bt` holds n·k floats; bt[j·k + p] = b[p·n + j] with p < k, j < n stays
                // inside both (b.len() ≥ k·n by the assert).
                unsafe {
                    for p in 0..k {
                        for j in 0..n {
                            *bt.add(j * k + p) = b[p * n + j];
                        }
                    }
                }
                // SAFETY: AVX-512F is present (`_cpu`); c is m×n, a is m×k (asserted above), bt is
                // n×k (just filled).
                unsafe { dot_all(c.as_mut_ptr(), a.as_ptr(), bt, m, n, k, accumulate) }
            });
        } else {
            with_scratch(SCRATCH_CAP, |panel| {
                // SAFETY: AVX-512F is present; A(i,p) = a[i·k + p] (m×k), B(p,j) = b[p·n + j] (k×n),
                // c is m×n, all asserted above; panel holds SCRATCH_CAP floats, 64-byte aligned.
                unsafe {
                    blocked::<false>(c.as_mut_ptr(), a.as_ptr(), b.as_ptr(), m, n, k, BSrc::RowMajor, accumulate, panel)
                }
            });
        }
    }

    /// `c (m×n) [+]= aᵀ · b` with a stored k×m and b stored k×n.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn matmul_at_b(
        _cpu: Avx512,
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
            // SAFETY: AVX-512F is present; with k = 1 every layout is a (m) and b (n), asserted above.
            return unsafe { outer(c.as_mut_ptr(), a.as_ptr(), b.as_ptr(), m, n, accumulate) };
        }
        if n <= NARROW {
            // SAFETY: AVX-512F is present; a is k×m, b is k×n, c is m×n (asserted above).
            unsafe { at_b_narrow_all(c.as_mut_ptr(), a.as_ptr(), b.as_ptr(), m, n, k, accumulate) }
        } else {
            with_scratch(SCRATCH_CAP, |panel| {
                // SAFETY: AVX-512F is present; A(i,p) = a[p·m + i] (a is k×m), B(p,j) = b[p·n + j],
                // c is m×n, all asserted above; panel holds SCRATCH_CAP floats, 64-byte aligned.
                unsafe {
                    blocked::<true>(c.as_mut_ptr(), a.as_ptr(), b.as_ptr(), m, n, k, BSrc::RowMajor, accumulate, panel)
                }
            });
        }
    }

    /// `c (m×n) [+]= a · bᵀ` with a stored m×k and b stored n×k.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn matmul_a_bt(
        _cpu: Avx512,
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
            // SAFETY: AVX-512F is present; with k = 1 every layout is a (m) and b (n), asserted above.
            return unsafe { outer(c.as_mut_ptr(), a.as_ptr(), b.as_ptr(), m, n, accumulate) };
        }
        if n <= NARROW {
            // SAFETY: AVX-512F is present; a is m×k, b is n×k (= the transposed operand dot_all
            // wants), c is m×n, all asserted above.
            unsafe { dot_all(c.as_mut_ptr(), a.as_ptr(), b.as_ptr(), m, n, k, accumulate) }
        } else {
            with_scratch(SCRATCH_CAP, |panel| {
                // SAFETY: AVX-512F is present; A(i,p) = a[i·k + p], B(p,j) = b[j·k + p] (b is n×k),
                // c is m×n, all asserted above; panel holds SCRATCH_CAP floats, 64-byte aligned.
                unsafe {
                    blocked::<false>(
                        c.as_mut_ptr(),
                        a.as_ptr(),
                        b.as_ptr(),
                        m,
                        n,
                        k,
                        BSrc::Transposed,
                        accumulate,
                        panel,
                    )
                }
            });
        }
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

    /// k = 1 (all three layouts coincide): C(i, j) = fma(a[i], b[j], c₀ or 0), row by row with
    /// contiguous stores — the main path's result, written in C's memory order (the store stream is
    /// the bottleneck here).
    ///
    /// # Safety
    /// AVX-512F; c valid for m·n, a for m, b for n floats.
    #[target_feature(enable = "avx512f")]
    unsafe fn outer(c: *mut f32, a: *const f32, b: *const f32, m: usize, n: usize, accumulate: bool) {
        for i in 0..m {
            // SAFETY: i < m.
            let ai = _mm512_set1_ps(unsafe { *a.add(i) });
            let mut j = 0;
            while j < n {
                let mask = lane_mask(n - j);
                // SAFETY: lanes masked to j + l < n, row i < m.
                unsafe {
                    let dst = c.add(i * n + j);
                    let c0 = if accumulate { _mm512_maskz_loadu_ps(mask, dst) } else { _mm512_setzero_ps() };
                    let r = _mm512_fmadd_ps(ai, _mm512_maskz_loadu_ps(mask, b.add(j)), c0);
                    _mm512_mask_storeu_ps(dst, mask, r);
                }
                j += 16;
            }
        }
    }

    /// How B(p, j) is stored.
    #[derive(Clone, Copy, PartialEq, Eq)]
    enum BSrc {
        /// b[p·n + j] (k×n row-major).
        RowMajor,
        /// b[j·k + p] (n×k row-major, i.e. bᵀ).
        Transposed,
    }

    /// Main path: C (m×n, row stride n) [+]= A·B with A(i,p) = a[p·m + i] if `AT` else a[i·k + p].
    ///
    /// # Safety
    /// AVX-512F present; c valid for m·n reads/writes; a valid for m·k reads; b valid for k·n reads
    /// in the layout `bsrc`; `panel` valid for SCRATCH_CAP reads/writes and not aliasing the others;
    /// m, n, k ≥ 1.
    #[target_feature(enable = "avx512f")]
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
        // Pack when the panel is reused by several row blocks (contiguous, aligned, L1-resident,
        // no cache-set conflicts from the n-float row stride), and always for transposed B.
        let pack = bsrc == BSrc::Transposed || m > MR;
        let panels = n.div_ceil(NR);
        let mut p0 = 0;
        while p0 < k {
            let kc = KC.min(k - p0);
            let load_c = accumulate || p0 > 0;
            // SAFETY: p0 < k, so these point inside a (A(0, p0)).
            let a0 = unsafe {
                if AT {
                    a.add(p0 * m)
                } else {
                    a.add(p0)
                }
            };
            // Geometry of column panel `jp`: (j0, width, masks).
            let geom = |jp: usize| {
                let j0 = jp * NR;
                let w = NR.min(n - j0);
                let masks: [u16; NV_MAX] = std::array::from_fn(|v| lane_mask(w.saturating_sub(16 * v)));
                (j0, w, masks)
            };
            // SAFETY (both closures): jp < panels, so the source block (rows p0..p0+kc, columns
            // j0..j0+w of B) is inside b; `dst` has room for kc·NR floats (callers below).
            let pack_into = |dst: *mut f32, jp: usize| {
                let (j0, _, masks) = geom(jp);
                unsafe {
                    match bsrc {
                        BSrc::RowMajor => pack_rows(dst, b.add(p0 * n + j0), n, kc, masks),
                        BSrc::Transposed => pack_cols(dst, b.add(j0 * k + p0), k, kc, masks),
                    }
                }
            };
            // Row block at row i0 (r rows) times panel jp, B rows at `bp`, `ldb` apart.
            // SAFETY: i0 + r ≤ m and jp < panels, so A(i0, p0..), C(i0, j0..) and the tile's
            // masked columns are inside a and c; B is readable for kc rows (packed: NR lanes).
            let run = |i0: usize, jp: usize, bp: *const f32, ldb: usize| unsafe {
                let (j0, w, masks) = geom(jp);
                let ap = if AT { a0.add(i0) } else { a0.add(i0 * lda) };
                tile_dyn::<AT>(
                    MR.min(m - i0),
                    w.div_ceil(16),
                    !pack,
                    kc,
                    ap,
                    lda,
                    bp,
                    ldb,
                    c.add(i0 * n + j0),
                    n,
                    masks,
                    load_c,
                );
            };
            if pack && kc * panels * NR <= PANEL_CAP && m > 2 * MR {
                // Pack the whole KC-row block of B, then sweep C row block by row block: the row
                // block of A stays in L1 across the panels, the contiguous packed panels stream
                // from L2 (measured a little faster than panel-outer order at m = 512, n = 256).
                for jp in 0..panels {
                    // SAFETY: panel jp's slot ends at (jp + 1)·kc·NR ≤ PANEL_CAP.
                    pack_into(unsafe { panel.add(jp * kc * NR) }, jp);
                }
                // Row-major A is packed too, one row block at a time, column by column (A(i, p) at
                // apack[p·MR + i]), and the tiles read it as the `aᵀ·b` path reads its A: twelve
                // broadcasts from one pointer. Read in place through twelve row pointers, the
                // compiler spills accumulators in the unrolled tile loop (a·b at 106 GFLOP per
                // CPU-s against aᵀ·b's 200 on a Zen 5 EPYC, `gemm_rate`). Same FMAs in the same
                // order, so the same bits.
                // SAFETY: the A block follows the B panels inside the SCRATCH_CAP floats.
                let apack = unsafe { panel.add(PANEL_CAP) };
                for i0 in (0..m).step_by(MR) {
                    if AT {
                        for jp in 0..panels {
                            // SAFETY: as for the packing above.
                            run(i0, jp, unsafe { panel.add(jp * kc * NR) }, NR);
                        }
                    } else {
                        let r = MR.min(m - i0);
                        // SAFETY: AVX-512F is present; rows i0..i0 + r < m and columns p0..p0 + kc
                        // ≤ k of A (m×k, row stride lda = k) are inside a; apack holds MR·KC ≥
                        // kc·MR floats.
                        unsafe { pack_a(apack, a0.add(i0 * lda), lda, r, kc) };
                        for jp in 0..panels {
                            let (j0, w, masks) = geom(jp);
                            // SAFETY: as `run`, with A(i, p) = apack[p·MR + i] for i < r, p < kc.
                            unsafe {
                                tile_dyn::<true>(
                                    r,
                                    w.div_ceil(16),
                                    false,
                                    kc,
                                    apack,
                                    MR,
                                    panel.add(jp * kc * NR),
                                    NR,
                                    c.add(i0 * n + j0),
                                    n,
                                    masks,
                                    load_c,
                                )
                            };
                        }
                    }
                }
            } else {
                // One panel at a time, L1-resident while every row block runs over it (few row blocks,
                // or a very wide B).
                for jp in 0..panels {
                    let (bp, ldb) = if pack {
                        pack_into(panel, jp);
                        (panel as *const f32, NR)
                    } else {
                        // SAFETY: B(p0, j0) is inside b.
                        (unsafe { b.add(p0 * n + jp * NR) }, n)
                    };
                    for i0 in (0..m).step_by(MR) {
                        run(i0, jp, bp, ldb);
                    }
                }
            }
            p0 += KC;
        }
    }

    /// Packs r ≤ MR rows of A (row stride `lda`, columns 0..kc) column by column: A(i, p) at
    /// apack[p·MR + i]. Blocks of 16 columns are loaded row by row and transposed in registers
    /// (as a plain loop the compiler turns this into scatters, a tenth of a PPO update on a Zen 5
    /// EPYC).
    ///
    /// # Safety
    /// AVX-512F; `src` valid for reads of src[i·lda + p], i < r, p < kc; `apack` valid for kc·MR
    /// writes.
    #[target_feature(enable = "avx512f")]
    unsafe fn pack_a(apack: *mut f32, src: *const f32, lda: usize, r: usize, kc: usize) {
        const _: () = assert!(MR <= 16, "a packed A column is one zmm vector");
        let col_mask = lane_mask(MR);
        let mut p = 0;
        while p < kc {
            let pw = 16.min(kc - p);
            let pmask = lane_mask(pw);
            let mut rows: [__m512; 16] = std::array::from_fn(|i| {
                if i < r {
                    // SAFETY: row i < r, columns p..p + pw < kc.
                    unsafe { _mm512_maskz_loadu_ps(pmask, src.add(i * lda + p)) }
                } else {
                    _mm512_setzero_ps()
                }
            });
            transpose16(&mut rows);
            // All 16 indices with the bound inside, so the loop unrolls and `rows` stays in
            // registers (`take(pw)` indexed the array on the stack).
            for (q, col) in rows.iter().enumerate() {
                if q < pw {
                    // SAFETY: column p + q < kc; its MR floats at apack[(p + q)·MR..].
                    unsafe { _mm512_mask_storeu_ps(apack.add((p + q) * MR), col_mask, *col) };
                }
            }
            p += 16;
        }
    }

    /// Copies rows 0..kc of a w ≤ 32 column block of row-major B (row stride `ldb`) into the
    /// panel (row stride NR), zero-padding columns ≥ w.
    ///
    /// # Safety
    /// AVX-512F; `src` valid for reads of the kc×w block (masks[v] = lane mask of w − 16·v);
    /// `panel` valid for kc·NR writes.
    #[target_feature(enable = "avx512f")]
    unsafe fn pack_rows(panel: *mut f32, src: *const f32, ldb: usize, kc: usize, masks: [u16; NV_MAX]) {
        for p in 0..kc {
            for (v, &mask) in masks.iter().enumerate() {
                // SAFETY: masked lanes are < w, so inside row p of the block (vectors with no live
                // lane are not loaded); panel row p has NR floats.
                unsafe {
                    let x = if mask != 0 {
                        _mm512_maskz_loadu_ps(mask, src.add(p * ldb + 16 * v))
                    } else {
                        _mm512_setzero_ps()
                    };
                    _mm512_storeu_ps(panel.add(p * NR + 16 * v), x);
                }
            }
        }
    }

    /// Packs B(p, j) = src[j·ldb + p] (bᵀ storage, j < w ≤ 32, p < kc) into the panel (row
    /// stride NR), zero-padding columns ≥ w: per 16 columns, blocks of 16 rows of bᵀ are loaded
    /// (16 contiguous p each) and transposed in registers. (A 16-lane gather per panel half-row,
    /// as before, made this packing a tenth of a PPO update on a Zen 5 EPYC; `perf` of `bench
    /// train`.)
    ///
    /// # Safety
    /// AVX-512F; `src` valid for reads of src[j·ldb + p], j < w, p < kc (masks[v] = lane mask
    /// of w − 16·v); `panel` valid for kc·NR writes.
    #[target_feature(enable = "avx512f")]
    unsafe fn pack_cols(panel: *mut f32, src: *const f32, ldb: usize, kc: usize, masks: [u16; NV_MAX]) {
        for (v, &mask) in masks.iter().enumerate() {
            let mut p = 0;
            while p < kc {
                let pw = 16.min(kc - p);
                let pmask = lane_mask(pw);
                let mut rows: [__m512; 16] = std::array::from_fn(|l| {
                    if mask & (1 << l) != 0 {
                        // SAFETY: column j = 16·v + l < w (its mask bit), p + q < kc for the
                        // loaded lanes q < pw.
                        unsafe { _mm512_maskz_loadu_ps(pmask, src.add((16 * v + l) * ldb + p)) }
                    } else {
                        _mm512_setzero_ps()
                    }
                });
                transpose16(&mut rows);
                for (q, row) in rows.iter().enumerate() {
                    if q < pw {
                        // SAFETY: panel row p + q < kc has NR floats; lanes 16·v..16·v + 16 of it.
                        unsafe { _mm512_storeu_ps(panel.add((p + q) * NR + 16 * v), *row) };
                    }
                }
                p += 16;
            }
        }
    }

    /// In-register 16×16 transpose: afterwards lane l of `r[q]` is what lane q of `r[l]` was.
    #[inline]
    #[target_feature(enable = "avx512f")]
    fn transpose16(r: &mut [__m512; 16]) {
        // Pairs of rows interleaved within 128-bit lanes, then pairs of pairs (as f64), then
        // 128-bit blocks exchanged twice.
        let t: [__m512; 16] = std::array::from_fn(|i| {
            let (x, y) = (r[i & !1], r[i | 1]);
            if i % 2 == 0 {
                _mm512_unpacklo_ps(x, y)
            } else {
                _mm512_unpackhi_ps(x, y)
            }
        });
        let u: [__m512; 16] = std::array::from_fn(|i| {
            // Rows 4g..4g + 4: u[4g] column 0 mod 4, u[4g + 1] column 1, u[4g + 2] column 2, ...
            let g = i / 4;
            let (x, y) = match i % 4 {
                0 | 1 => (t[4 * g], t[4 * g + 2]),
                _ => (t[4 * g + 1], t[4 * g + 3]),
            };
            let (x, y) = (_mm512_castps_pd(x), _mm512_castps_pd(y));
            _mm512_castpd_ps(if i % 2 == 0 { _mm512_unpacklo_pd(x, y) } else { _mm512_unpackhi_pd(x, y) })
        });
        // u[4g + c], 128-bit block b: rows 4g..4g + 4 of column 4b + c.
        let w: [__m512; 16] = std::array::from_fn(|i| {
            // i = 8h + 4s + c: rows of groups 2h and 2h + 1, columns c + 4s (+ 8).
            let (h, s, c) = (i / 8, (i / 4) % 2, i % 4);
            let (x, y) = (u[8 * h + c], u[8 * h + 4 + c]);
            if s == 0 {
                _mm512_shuffle_f32x4::<0x88>(x, y)
            } else {
                _mm512_shuffle_f32x4::<0xdd>(x, y)
            }
        });
        // w[8h + 4s + c], blocks: (rows 8h..8h+4, column 4s + c), (8h..8h+4, 4s + c + 8),
        // (8h+4..8h+8, 4s + c), (8h+4..8h+8, 4s + c + 8).
        *r = std::array::from_fn(|q| {
            // Column q = 8e + 4s + c: blocks e of w[4s + c] and of w[8 + 4s + c].
            let (e, sc) = (q / 8, q % 8);
            let (x, y) = (w[sc], w[8 + sc]);
            if e == 0 {
                _mm512_shuffle_f32x4::<0x88>(x, y)
            } else {
                _mm512_shuffle_f32x4::<0xdd>(x, y)
            }
        });
    }

    /// Dispatches one tile of `r` (1..=MR) rows and `nv` (1..=NV_MAX) vectors of columns to its
    /// monomorphised [`tile`].
    ///
    /// # Safety
    /// As [`tile`] with R = r, NV = nv, MASKED = masked.
    #[inline]
    #[target_feature(enable = "avx512f")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn tile_dyn<const AT: bool>(
        r: usize,
        nv: usize,
        masked: bool,
        kc: usize,
        a: *const f32,
        lda: usize,
        b: *const f32,
        ldb: usize,
        c: *mut f32,
        ldc: usize,
        masks: [u16; NV_MAX],
        load_c: bool,
    ) {
        macro_rules! go {
            ($r:literal, $nv:literal) => {
                // SAFETY: forwarded contract.
                unsafe {
                    if masked {
                        tile::<$r, $nv, AT, true>(kc, a, lda, b, ldb, c, ldc, masks, load_c)
                    } else {
                        tile::<$r, $nv, AT, false>(kc, a, lda, b, ldb, c, ldc, masks, load_c)
                    }
                }
            };
        }
        macro_rules! rows {
            ($($r:literal)*) => {
                match (r, nv) {
                    $( ($r, 1) => go!($r, 1), ($r, 2) => go!($r, 2), )*
                    _ => unreachable!("tile shape beyond MR × NR"),
                }
            };
        }
        const _: () = assert!(MR <= 12 && NV_MAX <= 2, "the match below lists up to 12 rows × 2 vectors");
        rows!(1 2 3 4 5 6 7 8 9 10 11 12)
    }

    /// One R × (16·NV) tile: C(i, j) [+]= Σ_{p<kc} A(i,p)·B(p,j), with A(i,p) = a[p·lda + i] if `AT`
    /// else a[i·lda + p], B(p, j) = b[p·ldb + j], C(i, j) = c[i·ldc + j], j < 16·NV (masks).
    ///
    /// # Safety
    /// AVX-512F; i < R, p < kc address valid A elements; C rows i < R valid for the masked lanes;
    /// B rows p < kc valid for the masked lanes (`MASKED`) or for 16·NV lanes (not `MASKED`).
    #[inline]
    #[target_feature(enable = "avx512f")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn tile<const R: usize, const NV: usize, const AT: bool, const MASKED: bool>(
        kc: usize,
        a: *const f32,
        lda: usize,
        b: *const f32,
        ldb: usize,
        c: *mut f32,
        ldc: usize,
        masks: [u16; NV_MAX],
        load_c: bool,
    ) {
        let mut acc = [[_mm512_setzero_ps(); NV]; R];
        if load_c {
            for (i, row) in acc.iter_mut().enumerate() {
                for (v, x) in row.iter_mut().enumerate() {
                    // SAFETY: row i < R, lanes masked to the tile's columns.
                    *x = unsafe { _mm512_maskz_loadu_ps(masks[v], c.add(i * ldc + 16 * v)) };
                }
            }
        }
        // Row pointers of A (for !AT; rows are lda apart, the step p moves 1 along each).
        let rows: [*const f32; R] = std::array::from_fn(|i| a.wrapping_add(i * lda));
        for p in 0..kc {
            // SAFETY: B row p < kc is readable for the (masked) lanes.
            let bv: [__m512; NV] = std::array::from_fn(|v| unsafe {
                let q = b.add(p * ldb + 16 * v);
                if MASKED {
                    _mm512_maskz_loadu_ps(masks[v], q)
                } else {
                    _mm512_loadu_ps(q)
                }
            });
            for (i, row) in acc.iter_mut().enumerate() {
                // SAFETY: A(i, p) with i < R, p < kc is a valid element by the contract.
                let x = unsafe {
                    if AT {
                        *a.add(p * lda + i)
                    } else {
                        *rows[i].add(p)
                    }
                };
                let av = _mm512_set1_ps(x);
                for (x, &bb) in row.iter_mut().zip(&bv) {
                    *x = _mm512_fmadd_ps(av, bb, *x);
                }
            }
        }
        for (i, row) in acc.iter().enumerate() {
            for (v, &x) in row.iter().enumerate() {
                // SAFETY: row i < R, lanes masked to the tile's columns.
                unsafe { _mm512_mask_storeu_ps(c.add(i * ldc + 16 * v), masks[v], x) };
            }
        }
    }

    /// Narrow `a·bᵀ`: C (m×n) [+]= A·Btᵀ with A m×k and Bt n×k row-major, n ≤ NARROW.
    ///
    /// # Safety
    /// AVX-512F; c valid for m·n, a for m·k, bt for n·k floats; 1 ≤ n ≤ NARROW, k ≥ 1.
    #[target_feature(enable = "avx512f")]
    unsafe fn dot_all(c: *mut f32, a: *const f32, bt: *const f32, m: usize, n: usize, k: usize, accumulate: bool) {
        // SAFETY: forwarded contract, N = n.
        unsafe {
            match n {
                1 => dot_rows::<8, 1>(c, a, bt, m, k, accumulate),
                2 => dot_rows::<8, 2>(c, a, bt, m, k, accumulate),
                3 => dot_rows::<4, 3>(c, a, bt, m, k, accumulate),
                4 => dot_rows::<4, 4>(c, a, bt, m, k, accumulate),
                5 => dot_rows::<2, 5>(c, a, bt, m, k, accumulate),
                6 => dot_rows::<2, 6>(c, a, bt, m, k, accumulate),
                7 => dot_rows::<2, 7>(c, a, bt, m, k, accumulate),
                8 => dot_rows::<2, 8>(c, a, bt, m, k, accumulate),
                _ => unreachable!("narrow path needs 1 ≤ n ≤ NARROW"),
            }
        }
    }

    /// # Safety
    /// As [`dot_all`] with n = N.
    #[target_feature(enable = "avx512f")]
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

    /// R rows × N columns of dot products along k (16 lanes, masked tail, then a horizontal sum).
    ///
    /// # Safety
    /// AVX-512F; a valid for R rows of k floats, bt for N rows of k, c for R rows of N.
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn dot_tile<const R: usize, const N: usize>(
        c: *mut f32,
        a: *const f32,
        bt: *const f32,
        k: usize,
        accumulate: bool,
    ) {
        let mut acc = [[_mm512_setzero_ps(); N]; R];
        let mut p = 0;
        while p < k {
            let mask = lane_mask(k - p);
            // SAFETY: p < k, lanes masked to < k; rows r < R of a, j < N of bt.
            unsafe {
                let bv: [__m512; N] = std::array::from_fn(|j| _mm512_maskz_loadu_ps(mask, bt.add(j * k + p)));
                for (r, row) in acc.iter_mut().enumerate() {
                    let av = _mm512_maskz_loadu_ps(mask, a.add(r * k + p));
                    for (x, &bb) in row.iter_mut().zip(&bv) {
                        *x = _mm512_fmadd_ps(av, bb, *x);
                    }
                }
            }
            p += 16;
        }
        for (r, row) in acc.iter().enumerate() {
            for (j, &x) in row.iter().enumerate() {
                let s = _mm512_reduce_add_ps(x);
                // SAFETY: r < R, j < N.
                unsafe {
                    let dst = c.add(r * N + j);
                    *dst = if accumulate { *dst + s } else { s };
                }
            }
        }
    }

    /// Narrow `aᵀ·b`: C (m×n) [+]= aᵀ·b, a k×m, b k×n, n ≤ NARROW.
    ///
    /// # Safety
    /// AVX-512F; c valid for m·n, a for k·m, b for k·n floats; 1 ≤ n ≤ NARROW.
    #[target_feature(enable = "avx512f")]
    unsafe fn at_b_narrow_all(
        c: *mut f32,
        a: *const f32,
        b: *const f32,
        m: usize,
        n: usize,
        k: usize,
        accumulate: bool,
    ) {
        // SAFETY: forwarded contract, N = n.
        unsafe {
            match n {
                1 => at_b_narrow::<1, 8>(c, a, b, m, k, accumulate),
                2 => at_b_narrow::<2, 8>(c, a, b, m, k, accumulate),
                3 => at_b_narrow::<3, 4>(c, a, b, m, k, accumulate),
                4 => at_b_narrow::<4, 4>(c, a, b, m, k, accumulate),
                5 => at_b_narrow::<5, 2>(c, a, b, m, k, accumulate),
                6 => at_b_narrow::<6, 2>(c, a, b, m, k, accumulate),
                7 => at_b_narrow::<7, 2>(c, a, b, m, k, accumulate),
                8 => at_b_narrow::<8, 2>(c, a, b, m, k, accumulate),
                _ => unreachable!("narrow path needs 1 ≤ n ≤ NARROW"),
            }
        }
    }

    /// Blocks of 16·IV output rows; per step p, IV vectors of a's row p (contiguous in i) times a
    /// broadcast of each b(p, j). C(i, j) = c[i·N + j] is gathered/scattered with stride N.
    ///
    /// # Safety
    /// As [`at_b_narrow_all`] with n = N.
    #[target_feature(enable = "avx512f")]
    unsafe fn at_b_narrow<const N: usize, const IV: usize>(
        c: *mut f32,
        a: *const f32,
        b: *const f32,
        m: usize,
        k: usize,
        accumulate: bool,
    ) {
        let idx = _mm512_mullo_epi32(
            _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15),
            _mm512_set1_epi32(N as i32),
        );
        let zero = _mm512_setzero_ps();
        let mut i0 = 0;
        while i0 < m {
            let masks: [u16; IV] = std::array::from_fn(|v| lane_mask(m.saturating_sub(i0 + 16 * v)));
            // Offsets of the live vectors; dead ones (mask 0) re-point at the block start, so every
            // pointer formed stays inside a.
            let offs: [usize; IV] = std::array::from_fn(|v| if masks[v] != 0 { 16 * v } else { 0 });
            let mut acc = [[zero; IV]; N];
            if accumulate {
                for (j, accj) in acc.iter_mut().enumerate() {
                    for (v, x) in accj.iter_mut().enumerate() {
                        if masks[v] != 0 {
                            // SAFETY: live lanes are rows i0 + 16v + l < m, column j < N.
                            *x = unsafe {
                                _mm512_mask_i32gather_ps::<4>(zero, masks[v], idx, c.add((i0 + 16 * v) * N + j))
                            };
                        }
                    }
                }
            }
            for p in 0..k {
                // SAFETY: row p < k of a, columns i0 + offs[v] + lane (masked to < m); b(p, j), j < N.
                unsafe {
                    let ap = a.add(p * m + i0);
                    let av: [__m512; IV] = std::array::from_fn(|v| _mm512_maskz_loadu_ps(masks[v], ap.add(offs[v])));
                    for (j, accj) in acc.iter_mut().enumerate() {
                        let bj = _mm512_set1_ps(*b.add(p * N + j));
                        for (x, &aa) in accj.iter_mut().zip(&av) {
                            *x = _mm512_fmadd_ps(aa, bj, *x);
                        }
                    }
                }
            }
            for (j, accj) in acc.iter().enumerate() {
                for (v, &x) in accj.iter().enumerate() {
                    if masks[v] != 0 {
                        // SAFETY: live lanes are rows i0 + 16v + l < m, column j < N.
                        unsafe { _mm512_mask_i32scatter_ps::<4>(c.add((i0 + 16 * v) * N + j), masks[v], idx, x) };
                    }
                }
            }
            i0 += 16 * IV;
        }
    }
}
