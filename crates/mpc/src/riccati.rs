//! A structure-exploiting interior-point solver for the NMPC's QP (the default `qp_solver`).
//!
//! # The problem
//! Stage `k = 0..N−1` has the input `u_k` (4) and produces the state `x_{k+1}` (13); `x_0 = 0`
//! (the NMPC replaces the plan's first state by the measurement, so its step is zero):
//!
//! ```text
//! min  Σ_k ½ x_{k+1}ᵀ Q_k x_{k+1} + g_kᵀ x_{k+1} + ½ u_kᵀ diag(R_k) u_k + r_kᵀ u_k
//! s.t. x_{k+1} = A_k x_k + B_k u_k + d_k,     lb_k ≤ u_k ≤ ub_k
//! ```
//!
//! # The method
//! A Mehrotra predictor-corrector primal-dual interior-point method on the inputs only (the
//! approach of HPIPM and of acados' default QP solver, hand-written here for the two block sizes):
//!
//! - The states are kept *equal* to the roll-out of the inputs through the dynamics. Every search
//!   direction satisfies `Δx_{k+1} = A_k Δx_k + B_k Δu_k`, so the dynamics hold after any step
//!   length and only the box constraints need slacks `s_l = u − lb`, `s_u = ub − u` (kept > 0 by
//!   the step length) with multipliers `λ_l, λ_u > 0`.
//! - Eliminating `Δλ` from the Newton system leaves an unconstrained LQR problem in `(Δx, Δu)`
//!   with the input Hessian `R + Σ`, `Σ = λ_l/s_l + λ_u/s_u`, and the linear terms
//!   `Q_k x_{k+1} + g_k` (states) and `R u_k + r_k − w_l/s_l + w_u/s_u` (inputs), where `w` is the
//!   complementarity target (0 for the affine predictor, `σμ − Δλ_aff Δs_aff` for the corrector).
//!   A backward Riccati recursion factorises it once per iteration (a 4×4 Cholesky per stage, no
//!   fill-in, `O(N·nx³)`); the predictor and the corrector each cost one backward and one forward
//!   vector sweep.
//! - Convergence (as `clarabel`'s defaults, with the tolerance `qp_tol`): the stationarity
//!   residual `∇f − λ_l + λ_u` (the gradient `∇f` by an adjoint sweep) at most `tol` relative to the
//!   size of the gradient terms, and the duality gap `Σ λ s` at most `tol` absolutely or relative
//!   to the objective. At the iteration limit, 100× looser tolerances give `AlmostSolved` (as
//!   clarabel's reduced tolerances), otherwise the solve fails.
//!
//! Why hand-written: `clarabel` treats the 340-variable KKT system as a general sparse matrix
//! (sparse LDLᵀ with index indirection, plus slacks for the 260 equality rows); the Riccati
//! recursion works on dense 13×13 and 4×4 blocks in fixed-size arrays that the compiler unrolls and
//! vectorises. docs/MPC.md has the side-by-side timings.

use crate::model::{NU, NX};

/// One stage's data; see the module docs for the meaning of each block.
#[derive(Debug, Clone, Copy)]
pub struct Stage {
    /// `A_k` (row-major); unused for `k = 0` since `x_0 = 0`.
    pub a: [[f64; NX]; NX],
    /// `B_k` (row-major, `NX × NU`).
    pub b: [[f64; NU]; NX],
    /// Defect `d_k`.
    pub d: [f64; NX],
    /// Hessian `Q_k` of the cost in `x_{k+1}` (symmetric, positive semidefinite; the full matrix).
    pub q_hess: [[f64; NX]; NX],
    /// Gradient `g_k` of the cost in `x_{k+1}`.
    pub q_grad: [f64; NX],
    /// Diagonal of the input Hessian `R_k` (positive).
    pub r_diag: [f64; NU],
    /// Gradient `r_k` of the cost in `u_k`.
    pub r_grad: [f64; NU],
    /// Lower input bound.
    pub lb: [f64; NU],
    /// Upper input bound (≥ `lb`).
    pub ub: [f64; NU],
}

impl Default for Stage {
    fn default() -> Self {
        Self {
            a: [[0.0; NX]; NX],
            b: [[0.0; NU]; NX],
            d: [0.0; NX],
            q_hess: [[0.0; NX]; NX],
            q_grad: [0.0; NX],
            r_diag: [1.0; NU],
            r_grad: [0.0; NU],
            lb: [-1.0; NU],
            ub: [1.0; NU],
        }
    }
}

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RiccatiStatus {
    /// Converged to the tolerance.
    Solved,
    /// Iteration limit reached, but within 100× the tolerance.
    AlmostSolved,
    /// Iteration limit reached far from convergence.
    MaxIterations,
    /// A non-finite number or a non-positive pivot (the data is not a convex QP).
    NumericalError,
    /// The bounds are inconsistent (`lb > ub`) or the data has the wrong number of stages.
    BadData,
}

/// Result of a solve; the solution is in [`RiccatiQp::u`] and [`RiccatiQp::x`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RiccatiInfo {
    /// How the solve ended.
    pub status: RiccatiStatus,
    /// Interior-point iterations (each one Riccati factorisation and two sweeps).
    pub iterations: u32,
}

/// Solver with its workspace (no allocation after [`RiccatiQp::new`]).
#[derive(Debug, Clone)]
pub struct RiccatiQp {
    n: usize,
    /// The stages; fill them, then call [`RiccatiQp::solve`].
    pub stages: Vec<Stage>,
    /// Solution: inputs `u_0..u_{N−1}`.
    pub u: Vec<[f64; NU]>,
    /// Solution: states `x_1..x_N` (index `k` holds `x_{k+1}`).
    pub x: Vec<[f64; NX]>,
    lam_l: Vec<[f64; NU]>,
    lam_u: Vec<[f64; NU]>,
    // Riccati factorisation: P_{k+1} at index k, the Cholesky factor of H_uu,k, the gain K_k.
    p_mat: Vec<[[f64; NX]; NX]>,
    chol: Vec<[[f64; NU]; NU]>,
    gain: Vec<[[f64; NX]; NU]>,
    // Vector sweeps.
    p_vec: Vec<[f64; NX]>,
    k_ff: Vec<[f64; NU]>,
    qx: Vec<[f64; NX]>,
    grad_u: Vec<[f64; NU]>,
    du: Vec<[f64; NU]>,
    dx: Vec<[f64; NX]>,
    rt: Vec<[f64; NU]>,
    // Complementarity targets of the current direction (0 for the predictor).
    w_l: Vec<[f64; NU]>,
    w_u: Vec<[f64; NU]>,
}
/// Fraction of the distance to the boundary a step may take.
const STEP_FRACTION: f64 = 0.99;
/// Initial complementarity `λ·s` of every bound (units of gradient × input).
const MU0: f64 = 1.0;
/// Relative distance of the initial inputs from the bounds (fraction of `ub − lb`).
const INIT_MARGIN: f64 = 0.01;

impl RiccatiQp {
    /// Workspace for `n` stages.
    pub fn new(n: usize) -> Self {
        Self {
            n,
            stages: vec![Stage::default(); n],
            u: vec![[0.0; NU]; n],
            x: vec![[0.0; NX]; n],
            lam_l: vec![[0.0; NU]; n],
            lam_u: vec![[0.0; NU]; n],
            p_mat: vec![[[0.0; NX]; NX]; n],
            chol: vec![[[0.0; NU]; NU]; n],
            gain: vec![[[0.0; NX]; NU]; n],
            p_vec: vec![[0.0; NX]; n],
            k_ff: vec![[0.0; NU]; n],
            qx: vec![[0.0; NX]; n],
            grad_u: vec![[0.0; NU]; n],
            du: vec![[0.0; NU]; n],
            dx: vec![[0.0; NX]; n],
            rt: vec![[0.0; NU]; n],
            w_l: vec![[0.0; NU]; n],
            w_u: vec![[0.0; NU]; n],
        }
    }

    /// Number of stages.
    pub fn stages_len(&self) -> usize {
        self.n
    }

    /// Solves the QP in `stages` with at most `max_iter` iterations to tolerance `tol`.
    pub fn solve(&mut self, max_iter: u32, tol: f64) -> RiccatiInfo {
        let bad = |status| RiccatiInfo { status, iterations: 0 };
        let n = self.n;
        if n == 0 || self.stages.len() != n {
            return bad(RiccatiStatus::BadData);
        }
        for st in &self.stages {
            if (0..NU).any(|j| !(st.lb[j] <= st.ub[j])) {
                return bad(RiccatiStatus::BadData);
            }
        }
        // Start: inputs inside the box (0 where that is well inside), states rolled out,
        // multipliers with λ·s = MU0.
        for k in 0..n {
            let st = &self.stages[k];
            for j in 0..NU {
                let m = INIT_MARGIN * (st.ub[j] - st.lb[j]);
                let (lo, hi) = (st.lb[j] + m, st.ub[j] - m);
                let v = if lo < hi { 0.0f64.clamp(lo, hi) } else { 0.5 * (st.lb[j] + st.ub[j]) };
                self.u[k][j] = v;
            }
        }
        self.rollout();
        for k in 0..n {
            let st = &self.stages[k];
            for j in 0..NU {
                let (sl, su) = (self.u[k][j] - st.lb[j], st.ub[j] - self.u[k][j]);
                self.lam_l[k][j] = MU0 / sl.max(1e-12);
                self.lam_u[k][j] = MU0 / su.max(1e-12);
            }
        }
        let m_total = (2 * NU * n) as f64;
        let mut iter = 0u32;
        loop {
            // Residuals at the current point.
            let (stat, scale, gap, obj) = self.residuals();
            if !(stat.is_finite() && gap.is_finite() && obj.is_finite()) {
                return RiccatiInfo { status: RiccatiStatus::NumericalError, iterations: iter };
            }
            let converged = |t: f64| stat <= t * scale && (gap <= t || gap <= t * obj.abs());
            if converged(tol) {
                return RiccatiInfo { status: RiccatiStatus::Solved, iterations: iter };
            }
            if iter >= max_iter {
                let status =
                    if converged(100.0 * tol) { RiccatiStatus::AlmostSolved } else { RiccatiStatus::MaxIterations };
                return RiccatiInfo { status, iterations: iter };
            }
            iter += 1;
            let mu = gap / m_total;

            // Factorise with Σ = λ_l/s_l + λ_u/s_u.
            if !self.factorise() {
                return RiccatiInfo { status: RiccatiStatus::NumericalError, iterations: iter };
            }
            // Predictor (affine scaling): w = 0.
            for k in 0..n {
                let st = &self.stages[k];
                self.w_l[k] = [0.0; NU];
                self.w_u[k] = [0.0; NU];
                for j in 0..NU {
                    self.rt[k][j] = st.r_diag[j] * self.u[k][j] + st.r_grad[j];
                }
            }
            self.sweep();
            let alpha_aff = self.max_step();
            let mut mu_aff = 0.0;
            for k in 0..n {
                let st = &self.stages[k];
                for j in 0..NU {
                    let d = self.du[k][j];
                    let (sl, su) = (self.u[k][j] - st.lb[j], st.ub[j] - self.u[k][j]);
                    let (ll, lu) = (self.lam_l[k][j], self.lam_u[k][j]);
                    let (dll, dlu) = (-ll - ll * d / sl, -lu + lu * d / su);
                    mu_aff +=
                        (sl + alpha_aff * d) * (ll + alpha_aff * dll) + (su - alpha_aff * d) * (lu + alpha_aff * dlu);
                }
            }
            mu_aff /= m_total;
            let sigma = (mu_aff / mu).clamp(0.0, 1.0).powi(3);
            // Corrector: w = σμ − Δλ_aff Δs_aff (Δs_l = Δu, Δs_u = −Δu).
            for k in 0..n {
                let st = &self.stages[k];
                for j in 0..NU {
                    let d = self.du[k][j];
                    let (sl, su) = (self.u[k][j] - st.lb[j], st.ub[j] - self.u[k][j]);
                    let (ll, lu) = (self.lam_l[k][j], self.lam_u[k][j]);
                    let (dll, dlu) = (-ll - ll * d / sl, -lu + lu * d / su);
                    let (wl, wu) = (sigma * mu - dll * d, sigma * mu + dlu * d);
                    self.w_l[k][j] = wl;
                    self.w_u[k][j] = wu;
                    self.rt[k][j] = st.r_diag[j] * self.u[k][j] + st.r_grad[j] - wl / sl + wu / su;
                }
            }
            self.sweep();
            let alpha = (STEP_FRACTION * self.max_step()).min(1.0);
            self.take_step(alpha);
        }
    }

    /// `x` = roll-out of `u` through the dynamics from `x_0 = 0`.
    fn rollout(&mut self) {
        let mut prev = [0.0; NX];
        for k in 0..self.n {
            let st = &self.stages[k];
            let mut nx = st.d;
            if k > 0 {
                mat_vec_add(&st.a, &prev, &mut nx);
            }
            for (i, row) in st.b.iter().enumerate() {
                for j in 0..NU {
                    nx[i] += row[j] * self.u[k][j];
                }
            }
            self.x[k] = nx;
            prev = nx;
        }
    }

    /// Stationarity residual `max |∇f − λ_l + λ_u|`, its scale, the gap `Σ λ·s` and the objective;
    /// leaves `Q x + g` in `qx` and `∇f` in `grad_u`.
    fn residuals(&mut self) -> (f64, f64, f64, f64) {
        let n = self.n;
        let mut obj = 0.0;
        for k in 0..n {
            let st = &self.stages[k];
            let mut qx = st.q_grad;
            mat_vec_add(&st.q_hess, &self.x[k], &mut qx);
            for i in 0..NX {
                obj += 0.5 * self.x[k][i] * (qx[i] + st.q_grad[i]);
            }
            self.qx[k] = qx;
        }
        // Adjoint π_k (for x_{k+1}): π_{N−1} = Q x_N + g, π_{k−1} = Q x_k + g + A_kᵀ π_k.
        let mut pi = self.qx[n - 1];
        let (mut stat, mut scale, mut gap) = (0.0f64, 1.0f64, 0.0);
        for k in (0..n).rev() {
            let st = &self.stages[k];
            for j in 0..NU {
                let ru = st.r_diag[j] * self.u[k][j] + st.r_grad[j];
                obj += self.u[k][j] * (0.5 * st.r_diag[j] * self.u[k][j] + st.r_grad[j]);
                let mut bt = 0.0;
                for i in 0..NX {
                    bt += st.b[i][j] * pi[i];
                }
                let g = ru + bt;
                self.grad_u[k][j] = g;
                let (ll, lu) = (self.lam_l[k][j], self.lam_u[k][j]);
                stat = stat.max((g - ll + lu).abs());
                scale = scale.max(ru.abs()).max(bt.abs()).max(ll).max(lu);
                gap += ll * (self.u[k][j] - st.lb[j]) + lu * (st.ub[j] - self.u[k][j]);
            }
            if k > 0 {
                let mut next = self.qx[k - 1];
                mat_t_vec_add(&st.a, &pi, &mut next);
                pi = next;
            }
        }
        (stat, scale, gap, obj)
    }

    /// Backward Riccati recursion for the Hessian with `Σ` from the current point. False on a
    /// non-positive or non-finite pivot.
    fn factorise(&mut self) -> bool {
        let n = self.n;
        self.p_mat[n - 1] = self.stages[n - 1].q_hess;
        for k in (0..n).rev() {
            let st = &self.stages[k];
            let p = &self.p_mat[k];
            // PB = P B (NX × NU), H_uu = R + Σ + Bᵀ P B.
            let mut pb = [[0.0; NU]; NX];
            for i in 0..NX {
                for l in 0..NX {
                    let pil = p[i][l];
                    for j in 0..NU {
                        pb[i][j] += pil * st.b[l][j];
                    }
                }
            }
            let mut h = [[0.0; NU]; NU];
            for i in 0..NU {
                for j in 0..NU {
                    let mut s = 0.0;
                    for l in 0..NX {
                        s += st.b[l][i] * pb[l][j];
                    }
                    h[i][j] = s;
                }
                let sl = self.u[k][i] - st.lb[i];
                let su = st.ub[i] - self.u[k][i];
                h[i][i] += st.r_diag[i] + self.lam_l[k][i] / sl + self.lam_u[k][i] / su;
            }
            let Some(c) = chol4(&h) else { return false };
            self.chol[k] = c;
            if k == 0 {
                break;
            }
            // H_ux = (P B)ᵀ A (NU × NX), K = −H_uu⁻¹ H_ux.
            let mut hux = [[0.0; NX]; NU];
            for l in 0..NX {
                for j in 0..NU {
                    let v = pb[l][j];
                    for c2 in 0..NX {
                        hux[j][c2] += v * st.a[l][c2];
                    }
                }
            }
            let mut gain = [[0.0; NX]; NU];
            for c2 in 0..NX {
                let col: [f64; NU] = core::array::from_fn(|j| hux[j][c2]);
                let sol = chol4_solve(&c, &col);
                for j in 0..NU {
                    gain[j][c2] = -sol[j];
                }
            }
            // P_k = Q_{k−1} + Aᵀ P A + H_uxᵀ K.
            let mut pa = [[0.0; NX]; NX];
            for i in 0..NX {
                for l in 0..NX {
                    let pil = p[i][l];
                    if pil != 0.0 {
                        for c2 in 0..NX {
                            pa[i][c2] += pil * st.a[l][c2];
                        }
                    }
                }
            }
            let mut newp = self.stages[k - 1].q_hess;
            for l in 0..NX {
                for i in 0..NX {
                    let ali = st.a[l][i];
                    if ali != 0.0 {
                        for c2 in 0..NX {
                            newp[i][c2] += ali * pa[l][c2];
                        }
                    }
                }
            }
            for j in 0..NU {
                for i in 0..NX {
                    let h = hux[j][i];
                    for c2 in 0..NX {
                        newp[i][c2] += h * gain[j][c2];
                    }
                }
            }
            // Symmetrise against rounding drift.
            for i in 0..NX {
                for c2 in (i + 1)..NX {
                    let v = 0.5 * (newp[i][c2] + newp[c2][i]);
                    newp[i][c2] = v;
                    newp[c2][i] = v;
                }
            }
            self.gain[k] = gain;
            self.p_mat[k - 1] = newp;
        }
        true
    }

    /// Backward and forward vector sweeps: the direction `(du, dx)` for the linear input terms in
    /// `rt` and the state terms in `qx`.
    fn sweep(&mut self) {
        let n = self.n;
        let mut pv = self.qx[n - 1];
        for k in (0..n).rev() {
            let st = &self.stages[k];
            let mut hu = self.rt[k];
            for i in 0..NX {
                for j in 0..NU {
                    hu[j] += st.b[i][j] * pv[i];
                }
            }
            let sol = chol4_solve(&self.chol[k], &hu);
            self.k_ff[k] = sol.map(|v| -v);
            if k > 0 {
                let mut next = self.qx[k - 1];
                mat_t_vec_add(&st.a, &pv, &mut next);
                let g = &self.gain[k];
                for j in 0..NU {
                    for i in 0..NX {
                        next[i] += g[j][i] * hu[j];
                    }
                }
                pv = next;
            }
            self.p_vec[k] = pv;
        }
        let mut prev = [0.0; NX];
        for k in 0..n {
            let st = &self.stages[k];
            let mut du = self.k_ff[k];
            if k > 0 {
                for j in 0..NU {
                    for i in 0..NX {
                        du[j] += self.gain[k][j][i] * prev[i];
                    }
                }
            }
            let mut dx = [0.0; NX];
            if k > 0 {
                mat_vec_add(&st.a, &prev, &mut dx);
            }
            for i in 0..NX {
                for j in 0..NU {
                    dx[i] += st.b[i][j] * du[j];
                }
            }
            self.du[k] = du;
            self.dx[k] = dx;
            prev = dx;
        }
    }

    /// Multiplier steps of the current direction for component `j` of stage `k`.
    #[inline]
    fn dlam(&self, k: usize, j: usize) -> (f64, f64) {
        let st = &self.stages[k];
        let d = self.du[k][j];
        let (sl, su) = (self.u[k][j] - st.lb[j], st.ub[j] - self.u[k][j]);
        let (ll, lu) = (self.lam_l[k][j], self.lam_u[k][j]);
        ((self.w_l[k][j] - ll * sl - ll * d) / sl, (self.w_u[k][j] - lu * su + lu * d) / su)
    }

    /// Largest step in (0, 1] that keeps slacks and multipliers non-negative.
    fn max_step(&self) -> f64 {
        let mut a = 1.0f64;
        for k in 0..self.n {
            let st = &self.stages[k];
            for j in 0..NU {
                let d = self.du[k][j];
                let (sl, su) = (self.u[k][j] - st.lb[j], st.ub[j] - self.u[k][j]);
                let (dll, dlu) = self.dlam(k, j);
                if d < 0.0 {
                    a = a.min(-sl / d);
                }
                if d > 0.0 {
                    a = a.min(su / d);
                }
                if dll < 0.0 {
                    a = a.min(-self.lam_l[k][j] / dll);
                }
                if dlu < 0.0 {
                    a = a.min(-self.lam_u[k][j] / dlu);
                }
            }
        }
        a
    }

    fn take_step(&mut self, alpha: f64) {
        for k in 0..self.n {
            for j in 0..NU {
                let (dll, dlu) = self.dlam(k, j);
                self.lam_l[k][j] += alpha * dll;
                self.lam_u[k][j] += alpha * dlu;
                self.u[k][j] += alpha * self.du[k][j];
            }
            for i in 0..NX {
                self.x[k][i] += alpha * self.dx[k][i];
            }
        }
    }
}

/// `y += M v`.
#[inline]
fn mat_vec_add(m: &[[f64; NX]; NX], v: &[f64; NX], y: &mut [f64; NX]) {
    for i in 0..NX {
        let mut s = 0.0;
        for c in 0..NX {
            s += m[i][c] * v[c];
        }
        y[i] += s;
    }
}

/// `y += Mᵀ v`.
#[inline]
fn mat_t_vec_add(m: &[[f64; NX]; NX], v: &[f64; NX], y: &mut [f64; NX]) {
    for r in 0..NX {
        let vr = v[r];
        for c in 0..NX {
            y[c] += m[r][c] * vr;
        }
    }
}

/// Lower Cholesky factor of a symmetric 4×4 matrix; `None` unless positive definite and finite.
fn chol4(h: &[[f64; NU]; NU]) -> Option<[[f64; NU]; NU]> {
    let mut l = [[0.0; NU]; NU];
    for i in 0..NU {
        for j in 0..=i {
            let mut s = h[i][j];
            for m in 0..j {
                s -= l[i][m] * l[j][m];
            }
            if i == j {
                if !(s > 0.0 && s.is_finite()) {
                    return None;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    Some(l)
}

/// Solves `L Lᵀ y = b`.
fn chol4_solve(l: &[[f64; NU]; NU], b: &[f64; NU]) -> [f64; NU] {
    let mut y = *b;
    for i in 0..NU {
        for m in 0..i {
            y[i] -= l[i][m] * y[m];
        }
        y[i] /= l[i][i];
    }
    for i in (0..NU).rev() {
        for m in (i + 1)..NU {
            y[i] -= l[m][i] * y[m];
        }
        y[i] /= l[i][i];
    }
    y
}

#[cfg(test)]
mod tests {
    use super::*;
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

    /// Deterministic pseudo-random numbers in [−1, 1) (no RNG dependency in this crate).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        }
    }

    /// A random OCP-QP whose unconstrained optimum violates some bounds.
    fn random_problem(n: usize, seed: u64, bound: f64) -> RiccatiQp {
        let mut rng = Lcg(seed);
        let mut qp = RiccatiQp::new(n);
        for st in qp.stages.iter_mut() {
            for i in 0..NX {
                for c in 0..NX {
                    st.a[i][c] = if i == c { 1.0 } else { 0.0 } + 0.08 * rng.next();
                }
                for j in 0..NU {
                    st.b[i][j] = 0.3 * rng.next();
                }
                st.d[i] = 0.5 * rng.next();
                st.q_grad[i] = 3.0 * rng.next();
            }
            // Q = M Mᵀ + 0.01 I (dense, positive definite).
            let m: [[f64; NX]; NX] = core::array::from_fn(|_| core::array::from_fn(|_| rng.next()));
            for i in 0..NX {
                for c in 0..NX {
                    st.q_hess[i][c] = (0..NX).map(|l| m[i][l] * m[c][l]).sum::<f64>() + if i == c { 0.01 } else { 0.0 };
                }
            }
            for j in 0..NU {
                st.r_diag[j] = 0.05 + 0.5 * (rng.next() + 1.0);
                st.r_grad[j] = rng.next();
                st.lb[j] = -bound * (1.0 + 0.5 * rng.next());
                st.ub[j] = bound * (1.0 + 0.5 * rng.next());
            }
        }
        qp
    }

    /// The same problem through clarabel with dense blocks: z = [u_0, x_1, u_1, x_2, …].
    fn solve_with_clarabel(qp: &RiccatiQp) -> Vec<f64> {
        let n = qp.stages.len();
        let nz = NX + NU;
        let (nvar, neq) = (nz * n, NX * n);
        let mut cols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); nvar];
        let mut pcols: Vec<Vec<(usize, f64)>> = vec![Vec::new(); nvar];
        let mut q = vec![0.0; nvar];
        let mut b = vec![0.0; neq + 2 * NU * n];
        for (k, st) in qp.stages.iter().enumerate() {
            let (ub0, xb0) = (k * nz, k * nz + NU);
            for j in 0..NU {
                pcols[ub0 + j].push((ub0 + j, st.r_diag[j]));
                q[ub0 + j] = st.r_grad[j];
                for i in 0..NX {
                    cols[ub0 + j].push((NX * k + i, -st.b[i][j]));
                }
                cols[ub0 + j].push((neq + 2 * NU * k + j, 1.0));
                cols[ub0 + j].push((neq + 2 * NU * k + NU + j, -1.0));
                b[neq + 2 * NU * k + j] = st.ub[j];
                b[neq + 2 * NU * k + NU + j] = -st.lb[j];
            }
            for i in 0..NX {
                for r in 0..=i {
                    pcols[xb0 + i].push((xb0 + r, st.q_hess[r][i]));
                }
                q[xb0 + i] = st.q_grad[i];
                cols[xb0 + i].push((NX * k + i, 1.0));
                if k + 1 < n {
                    for r in 0..NX {
                        cols[xb0 + i].push((NX * (k + 1) + r, -qp.stages[k + 1].a[r][i]));
                    }
                }
                b[NX * k + i] = st.d[i];
            }
        }
        let csc = |cols: Vec<Vec<(usize, f64)>>, rows: usize| {
            let (mut cp, mut rv, mut nv) = (vec![0], vec![], vec![]);
            for c in cols {
                for (r, v) in c {
                    rv.push(r);
                    nv.push(v);
                }
                cp.push(rv.len());
            }
            CscMatrix::new(rows, nvar, cp, rv, nv)
        };
        let p = csc(pcols, nvar);
        let a = csc(cols, neq + 2 * NU * n);
        let s = DefaultSettings::<f64> {
            verbose: false,
            tol_gap_abs: 1e-10,
            tol_gap_rel: 1e-10,
            tol_feas: 1e-10,
            ..DefaultSettings::<f64>::default()
        };
        let cones = [SupportedConeT::ZeroConeT(neq), SupportedConeT::NonnegativeConeT(2 * NU * n)];
        let mut solver = DefaultSolver::new(&p, &q, &a, &b, &cones, s).unwrap();
        solver.solve();
        assert_eq!(solver.solution.status, SolverStatus::Solved);
        solver.solution.x.clone()
    }

    #[test]
    fn matches_clarabel_with_and_without_active_bounds() {
        for (seed, bound) in [(1u64, 100.0), (2, 0.3), (3, 0.05)] {
            let n = 12;
            let mut qp = random_problem(n, seed, bound);
            let info = qp.solve(60, 1e-10);
            assert_eq!(info.status, RiccatiStatus::Solved, "seed {seed}: {info:?}");
            let z = solve_with_clarabel(&qp);
            let mut worst: f64 = 0.0;
            let mut active = 0;
            for k in 0..n {
                for j in 0..NU {
                    worst = worst.max((qp.u[k][j] - z[k * (NX + NU) + j]).abs());
                    let st = &qp.stages[k];
                    assert!(qp.u[k][j] >= st.lb[j] - 1e-9 && qp.u[k][j] <= st.ub[j] + 1e-9, "bound violated");
                    if qp.u[k][j] - st.lb[j] < 1e-6 || st.ub[j] - qp.u[k][j] < 1e-6 {
                        active += 1;
                    }
                }
                for i in 0..NX {
                    worst = worst.max((qp.x[k][i] - z[k * (NX + NU) + NU + i]).abs());
                }
            }
            assert!(worst < 1e-6, "seed {seed}: largest difference to clarabel {worst}");
            if bound < 1.0 {
                assert!(active > 5, "seed {seed}: only {active} active bounds, the test is too easy");
            } else {
                assert_eq!(active, 0, "seed {seed}: loose bounds should not bind");
            }
            // The dynamics hold exactly for the returned states.
            let mut prev = [0.0; NX];
            for k in 0..n {
                let st = &qp.stages[k];
                for i in 0..NX {
                    let mut v = st.d[i];
                    if k > 0 {
                        v += (0..NX).map(|c| st.a[i][c] * prev[c]).sum::<f64>();
                    }
                    v += (0..NU).map(|j| st.b[i][j] * qp.u[k][j]).sum::<f64>();
                    assert!((v - qp.x[k][i]).abs() < 1e-9 * (1.0 + v.abs()), "dynamics residual at stage {k}");
                }
                prev = qp.x[k];
            }
        }
    }

    #[test]
    fn iteration_limit_and_bad_data_are_reported() {
        let mut qp = random_problem(8, 4, 0.05);
        assert_eq!(qp.solve(1, 1e-8).status, RiccatiStatus::MaxIterations);
        let mut qp2 = random_problem(8, 4, 0.05);
        qp2.stages[3].lb[2] = 1.0;
        qp2.stages[3].ub[2] = -1.0;
        assert_eq!(qp2.solve(50, 1e-8).status, RiccatiStatus::BadData);
        // An indefinite input Hessian with nothing to hold it: a non-positive pivot.
        let mut qp3 = random_problem(8, 5, 1e6);
        qp3.stages[7].r_diag = [-1e9; NU];
        assert_eq!(qp3.solve(50, 1e-8).status, RiccatiStatus::NumericalError);
        // A NaN in the data.
        qp.stages[2].q_grad[5] = f64::NAN;
        assert_eq!(qp.solve(50, 1e-8).status, RiccatiStatus::NumericalError);
    }
}
