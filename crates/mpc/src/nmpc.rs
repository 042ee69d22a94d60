//! The SQP-RTI controller.
//!
//! # The QP
//! Multiple shooting over N intervals of `step_s`, linearised about the current plan
//! (`x̄_0..x̄_N`, `ū_0..ū_{N−1}`), with `x̄_0` set to the measured state so `δx_0 = 0` and the
//! initial-value constraint disappears. Decision vector, ordered by stage so the KKT matrix is
//! banded: `z = [δu_0, δx_1, δu_1, δx_2, …, δu_{N−1}, δx_N]` (17 N = 340 variables at N = 20).
//!
//! ```text
//! min ½ zᵀ H z + gᵀ z
//! s.t. δx_{k+1} − A_k δx_k − B_k δu_k = f_d(x̄_k, ū_k) − x̄_{k+1}     (13 N equalities)
//!      u_min − ū_k ≤ δu_k ≤ u_max − ū_k                               (8 N inequalities)
//! ```
//! `H`, `g` are the Gauss-Newton Hessian and gradient of the least-squares cost: diagonal blocks
//! for position, velocity, rates and inputs, and a 4×4 block per quaternion. The attitude residual is
//! the vector part of `q_ref⁻¹ ⊗ q` (with `q_ref` sign-aligned to `q̄`), which is linear in `q`:
//! `r = M(q_ref) q` with `M = [−r_v | r_w I − [r_v]×]`, so its GN block `Mᵀ W M` is exact but has
//! rank 3 (null direction `q_ref`). The norm residual `½(‖q‖² − 1)` (Jacobian `q̄ᵀ`) weighted by
//! `quat_norm_weight`, plus `hessian_reg · I`, make the block positive definite. After the step the
//! quaternions are renormalised (outside the QP).
//!
//! The QP is kept by stages ([`crate::riccati::Stage`]: `A_k`, `B_k`, defect, cost blocks, input
//! bounds) and solved by the Riccati-recursion interior-point method of [`crate::riccati`]
//! (`qp_solver = "riccati"`, default) or by `clarabel` (`"clarabel"`). For clarabel the sparsity
//! of `H` and of the constraint matrix is fixed (structural patterns of `A_k`, `B_k` in
//! [`crate::model::a_pattern`]): the solver is created once and only its values are overwritten
//! each iteration (`update_P`, `update_q`, `update_A`, `update_b`), which keeps the symbolic
//! factorisation and the equilibration of the first problem.

use crate::model::{a_pattern, b_pattern, normalize_quat, MpcModel, MpcState, NU, NX};
use crate::reference::RefPoint;
use crate::riccati::{RiccatiQp, RiccatiStatus, Stage};
use crate::{MpcConfig, MpcError, QpSolver};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use std::time::Instant;

/// Variables per stage (`δu_k`, `δx_{k+1}`).
const NZ: usize = NX + NU;

/// What one control step returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOut {
    /// Commanded mass-normalised collective thrust (m/s²), within the model's limits.
    pub thrust_mps2: f64,
    /// Commanded body rates (rad/s), within the model's limits.
    pub rates_body_rad_s: [f64; 3],
    /// Wall time of this control step: shift, linearisation, QP solve(s) (s).
    pub solve_time_s: f64,
    /// False when the step fell back to the shifted previous solution (failed or non-finite solve,
    /// or a non-finite state).
    pub ok: bool,
    /// Interior-point iterations of the last QP of this step (0 when none ran).
    pub qp_iterations: u32,
    /// Wall time spent in the QP solver (for clarabel: data update and solve) over this step's
    /// QPs (s).
    pub qp_solve_time_s: f64,
    /// Wall time of the linearisation (Jacobian pass by dual numbers, defects) and the cost
    /// blocks over this step's SQP iterations (s).
    pub linearise_time_s: f64,
    /// On-CPU time of this control step on the calling thread (s): unlike the wall time it does
    /// not count time the thread waited for a core on a loaded machine. NaN where the platform
    /// has no thread CPU clock (see [`thread_cpu_time_s`]).
    pub solve_cpu_time_s: f64,
}

/// CPU time consumed by the calling thread so far (s), from `CLOCK_THREAD_CPUTIME_ID`; `None`
/// off Linux or if the clock fails. Costs one system call (~1 µs).
pub fn thread_cpu_time_s() -> Option<f64> {
    #[cfg(target_os = "linux")]
    {
        #[repr(C)]
        struct Timespec {
            tv_sec: i64,
            tv_nsec: i64,
        }
        extern "C" {
            fn clock_gettime(clock_id: i32, tp: *mut Timespec) -> i32;
        }
        /// `CLOCK_THREAD_CPUTIME_ID` in Linux's <time.h>.
        const CLOCK_THREAD_CPUTIME_ID: i32 = 3;
        let mut ts = Timespec { tv_sec: 0, tv_nsec: 0 };
        // SAFETY: `clock_gettime` only writes the `timespec` we pass, which has the C layout of
        // `struct timespec` on 64-bit Linux (two 64-bit fields); std links the C library already.
        let rc = unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut ts) };
        if rc == 0 {
            return Some(ts.tv_sec as f64 + 1e-9 * ts.tv_nsec as f64);
        }
        None
    }
    #[cfg(not(target_os = "linux"))]
    {
        None
    }
}

/// Solve-time statistics over every control step since construction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveStats {
    /// Control steps taken.
    pub steps: usize,
    /// Steps that fell back (see [`ControlOut::ok`]).
    pub failures: usize,
    /// Median step time (s); NaN before the first step.
    pub median_s: f64,
    /// 99th percentile step time (nearest rank) (s); NaN before the first step.
    pub p99_s: f64,
    /// Longest step time (s); NaN before the first step.
    pub max_s: f64,
}

/// Per-node reference, sampled at `t_now + k·step_s`.
#[derive(Debug, Clone, Copy)]
struct NodeRef {
    pos: [f64; 3],
    vel: [f64; 3],
    quat: [f64; 4],
    thrust: f64,
}

/// The clarabel path (`qp_solver = "clarabel"`): the solver with its fixed-pattern matrices.
struct ClarabelQp {
    solver: DefaultSolver<f64>,
    p_csc: CscMatrix<f64>,
    a_csc: CscMatrix<f64>,
    q_vec: Vec<f64>,
    b_vec: Vec<f64>,
}

/// The NMPC controller (see the module docs).
pub struct Nmpc {
    cfg: MpcConfig,
    model: MpcModel,
    n: usize,
    /// Plan: states x̄_0..x̄_N.
    xs: Vec<[f64; NX]>,
    /// Plan: inputs ū_0..ū_{N−1}.
    us: Vec<[f64; NU]>,
    /// Time of the last control call with a usable plan.
    t_plan: Option<f64>,
    refs: Vec<NodeRef>,
    /// The QP by stages (dynamics, cost, bounds) and the Riccati solver's workspace; the clarabel
    /// path assembles its matrices from the same stages.
    qp: RiccatiQp,
    clarabel: Option<ClarabelQp>,
    u_min: [f64; NU],
    u_max: [f64; NU],
    times_s: Vec<f64>,
    failures: usize,
    // Scratch copies for the warm-start shift and the fallback (no allocation once warm).
    old_x: Vec<[f64; NX]>,
    old_u: Vec<[f64; NU]>,
}

impl Nmpc {
    /// Validates `cfg` and `model`, builds the QP structure and the solver.
    pub fn new(cfg: &MpcConfig, model: MpcModel) -> Result<Self, MpcError> {
        cfg.validate()?;
        model.validate()?;
        let n = cfg.horizon_steps;
        let hover_u = [model.gravity_mps2.clamp(model.thrust_min_mps2, model.thrust_max_mps2), 0.0, 0.0, 0.0];
        let hover_x = MpcState::hover_at([0.0; 3]).to_array();
        let (u_min, u_max) = (model.input_min(), model.input_max());
        let mut me = Self {
            cfg: cfg.clone(),
            model,
            n,
            xs: vec![hover_x; n + 1],
            us: vec![hover_u; n],
            t_plan: None,
            refs: vec![NodeRef { pos: [0.0; 3], vel: [0.0; 3], quat: [1.0, 0.0, 0.0, 0.0], thrust: hover_u[0] }; n + 1],
            qp: RiccatiQp::new(n),
            clarabel: None,
            u_min,
            u_max,
            times_s: Vec::new(),
            failures: 0,
            old_x: vec![hover_x; n + 1],
            old_u: vec![hover_u; n],
        };
        if cfg.qp_solver == QpSolver::Clarabel {
            // The first problem (hover about the origin) fixes sparsity and equilibration.
            me.linearise();
            me.fill_costs();
            let mut c = ClarabelQp {
                solver: placeholder_solver()?,
                p_csc: CscMatrix::zeros((0, 0)),
                a_csc: CscMatrix::zeros((0, 0)),
                q_vec: Vec::new(),
                b_vec: Vec::new(),
            };
            assemble_csc(&me.qp.stages, &mut c);
            let settings = me.settings();
            let cones = [SupportedConeT::ZeroConeT(NX * n), SupportedConeT::NonnegativeConeT(2 * NU * n)];
            c.solver = DefaultSolver::new(&c.p_csc, &c.q_vec, &c.a_csc, &c.b_vec, &cones, settings)
                .map_err(|e| MpcError::QpSetup(e.to_string()))?;
            if !c.solver.is_data_update_allowed() {
                return Err(MpcError::QpSetup("clarabel does not allow data updates with these settings".into()));
            }
            me.clarabel = Some(c);
        }
        Ok(me)
    }

    fn settings(&self) -> DefaultSettings<f64> {
        DefaultSettings::<f64> {
            verbose: false,
            presolve_enable: false,
            input_sparse_dropzeros: false,
            max_iter: self.cfg.qp_max_iter,
            tol_gap_abs: self.cfg.qp_tol,
            tol_gap_rel: self.cfg.qp_tol,
            tol_feas: self.cfg.qp_tol,
            max_threads: 1,
            iterative_refinement_enable: self.cfg.qp_iterative_refinement,
            ..DefaultSettings::<f64>::default()
        }
    }

    /// The controller's model.
    pub fn model(&self) -> &MpcModel {
        &self.model
    }

    /// The configuration it was built with.
    pub fn config(&self) -> &MpcConfig {
        &self.cfg
    }

    /// Current plan of states `x̄_0..x̄_N` (packed `[p, q, v, ω]`).
    pub fn predicted_states(&self) -> &[[f64; NX]] {
        &self.xs
    }

    /// Current plan of inputs `ū_0..ū_{N−1}` (`[c, ω_cmd]`).
    pub fn predicted_inputs(&self) -> &[[f64; NU]] {
        &self.us
    }

    /// Forgets the warm start: the next call is a cold start with `sqp_iters_first` iterations.
    /// Statistics are kept.
    pub fn reset(&mut self) {
        self.t_plan = None;
    }

    /// Solve-time statistics so far.
    pub fn stats(&self) -> SolveStats {
        let mut t = self.times_s.clone();
        t.sort_by(|a, b| a.total_cmp(b));
        let len = t.len();
        let (median_s, p99_s, max_s) = if len == 0 {
            (f64::NAN, f64::NAN, f64::NAN)
        } else {
            let med = if len % 2 == 1 { t[len / 2] } else { 0.5 * (t[len / 2 - 1] + t[len / 2]) };
            let rank = ((0.99 * len as f64).ceil() as usize).clamp(1, len);
            (med, t[rank - 1], t[len - 1])
        };
        SolveStats { steps: len, failures: self.failures, median_s, p99_s, max_s }
    }

    /// One control step at absolute time `t_now_s` from the measured state `x`; `reference` is
    /// sampled at `t_now_s + k·step_s`. Never panics: bad input or a failed QP gives `ok = false`
    /// and the first input of the shifted previous plan (hover thrust when there is none).
    pub fn control(&mut self, x: &MpcState, reference: &dyn Fn(f64) -> RefPoint, t_now_s: f64) -> ControlOut {
        let start = Instant::now();
        let cpu_start = thread_cpu_time_s();
        let mut xhat = x.to_array();
        let finite_in = xhat.iter().all(|v| v.is_finite()) && t_now_s.is_finite();
        let qn2: f64 = xhat[3..7].iter().map(|v| v * v).sum();
        let mut ok = finite_in && qn2 > 1e-12;
        let mut qp_iterations = 0;
        let mut qp_solve_time_s = 0.0;
        let mut linearise_time_s = 0.0;

        // Warm start: shift the plan by the elapsed time, or start cold.
        let mut iters = self.cfg.sqp_iters;
        let horizon_s = self.n as f64 * self.cfg.step_s;
        match self.t_plan {
            Some(tp) if t_now_s.is_finite() && t_now_s >= tp && t_now_s - tp < horizon_s => {
                if t_now_s > tp {
                    self.shift(t_now_s - tp);
                }
            }
            _ => {
                iters = self.cfg.sqp_iters_first;
                if ok {
                    normalize_quat(&mut xhat);
                    self.sample_refs(reference, t_now_s);
                    self.cold_start(&xhat);
                }
            }
        }

        if ok {
            normalize_quat(&mut xhat);
            self.xs[0] = xhat;
            self.sample_refs(reference, t_now_s);
            self.old_x.copy_from_slice(&self.xs);
            self.old_u.copy_from_slice(&self.us);
            for _ in 0..iters {
                match self.sqp_iteration(&mut linearise_time_s) {
                    Some((it, qp_s)) => {
                        qp_iterations = it;
                        qp_solve_time_s += qp_s;
                    }
                    None => {
                        ok = false;
                        break;
                    }
                }
            }
            if !ok {
                self.xs.copy_from_slice(&self.old_x);
                self.us.copy_from_slice(&self.old_u);
            }
            self.t_plan = Some(t_now_s);
        } else if t_now_s.is_finite() && self.t_plan.is_some() {
            // Keep the (shifted) plan aligned with time so the next good call can warm start.
            self.t_plan = Some(t_now_s);
        }

        let u0 = self.us[0];
        let u0 = core::array::from_fn::<f64, NU, _>(|j| {
            let v = if u0[j].is_finite() {
                u0[j]
            } else if j == 0 {
                self.model.gravity_mps2
            } else {
                0.0
            };
            v.clamp(self.u_min[j], self.u_max[j])
        });
        let solve_time_s = start.elapsed().as_secs_f64();
        let solve_cpu_time_s = match (cpu_start, thread_cpu_time_s()) {
            (Some(a), Some(b)) => b - a,
            _ => f64::NAN,
        };
        self.times_s.push(solve_time_s);
        if !ok {
            self.failures += 1;
        }
        ControlOut {
            thrust_mps2: u0[0],
            rates_body_rad_s: [u0[1], u0[2], u0[3]],
            solve_time_s,
            ok,
            qp_iterations,
            qp_solve_time_s,
            linearise_time_s,
            solve_cpu_time_s,
        }
    }

    fn sample_refs(&mut self, reference: &dyn Fn(f64) -> RefPoint, t_now_s: f64) {
        let g = self.model.gravity_mps2;
        let (cmin, cmax) = (self.model.thrust_min_mps2, self.model.thrust_max_mps2);
        for k in 0..=self.n {
            let r = reference(t_now_s + k as f64 * self.cfg.step_s);
            let (c, q) = r.thrust_and_attitude(g);
            let fin = |a: &[f64]| a.iter().all(|v| v.is_finite());
            self.refs[k] = if fin(&r.pos_world) && fin(&r.vel_world) && fin(&q) && c.is_finite() {
                NodeRef { pos: r.pos_world, vel: r.vel_world, quat: q, thrust: c.clamp(cmin, cmax) }
            } else {
                // A non-finite reference point: track the previous node's (or hover in place).
                let prev = if k > 0 {
                    self.refs[k - 1]
                } else {
                    NodeRef {
                        pos: self.xs[0][0..3].try_into().unwrap_or([0.0; 3]),
                        vel: [0.0; 3],
                        quat: [1.0, 0.0, 0.0, 0.0],
                        thrust: g.clamp(cmin, cmax),
                    }
                };
                NodeRef { vel: [0.0; 3], ..prev }
            };
        }
    }

    /// Plan from the reference: states at the reference (rates 0), inputs at the reference thrust.
    fn cold_start(&mut self, xhat: &[f64; NX]) {
        self.xs[0] = *xhat;
        for k in 1..=self.n {
            let r = self.refs[k];
            self.xs[k] = [
                r.pos[0], r.pos[1], r.pos[2], r.quat[0], r.quat[1], r.quat[2], r.quat[3], r.vel[0], r.vel[1], r.vel[2],
                0.0, 0.0, 0.0,
            ];
        }
        for k in 0..self.n {
            self.us[k] = [self.refs[k].thrust, 0.0, 0.0, 0.0];
        }
    }

    /// Moves the plan forward by `delta_s` (linear interpolation between nodes; past the last
    /// node the last input is held and the model integrated).
    fn shift(&mut self, delta_s: f64) {
        let dt = self.cfg.step_s;
        let n = self.n;
        self.old_x.copy_from_slice(&self.xs);
        self.old_u.copy_from_slice(&self.us);
        let (old_x, old_u) = (&self.old_x, &self.old_u);
        for k in 0..=n {
            let s = delta_s / dt + k as f64;
            let i = s.floor() as usize;
            let w = s - i as f64;
            self.xs[k] = if i >= n {
                let extra = (s - n as f64) * dt;
                let sub = ((extra / dt * self.cfg.rk4_substeps as f64).ceil() as usize).max(1);
                self.model.discrete_step(&old_x[n], &old_u[n - 1], extra, sub)
            } else {
                let (a, b) = (&old_x[i], &old_x[i + 1]);
                let mut x: [f64; NX] = core::array::from_fn(|j| a[j] + w * (b[j] - a[j]));
                normalize_quat(&mut x);
                x
            };
            if k < n {
                self.us[k] = if i + 1 >= n {
                    old_u[n - 1]
                } else {
                    core::array::from_fn(|j| old_u[i][j] + w * (old_u[i + 1][j] - old_u[i][j]))
                };
            }
        }
    }

    /// Jacobians and defects about the current plan, into the QP stages.
    fn linearise(&mut self) {
        let (dt, sub) = (self.cfg.step_s, self.cfg.rk4_substeps);
        for k in 0..self.n {
            let (f, a, b) = self.model.discrete_jacobians(&self.xs[k], &self.us[k], dt, sub);
            let st = &mut self.qp.stages[k];
            st.a = a;
            st.b = b;
            st.d = core::array::from_fn(|i| f[i] - self.xs[k + 1][i]);
        }
    }

    /// One Gauss-Newton SQP iteration; returns the QP's interior-point iterations and the wall
    /// time spent in the QP solver, or `None` when the QP failed or produced a non-finite step.
    /// Adds the linearisation time to `lin_s`.
    fn sqp_iteration(&mut self, lin_s: &mut f64) -> Option<(u32, f64)> {
        let lin_start = Instant::now();
        self.linearise();
        self.fill_costs();
        *lin_s += lin_start.elapsed().as_secs_f64();
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let stages_finite = self.qp.stages.iter().all(|st| {
            st.a.iter().all(|r| finite(r))
                && st.b.iter().all(|r| finite(r))
                && finite(&st.d)
                && st.q_hess.iter().all(|r| finite(r))
                && finite(&st.q_grad)
                && finite(&st.r_diag)
                && finite(&st.r_grad)
                && finite(&st.lb)
                && finite(&st.ub)
        });
        if !stages_finite {
            return None;
        }
        let qp_start = Instant::now();
        let iterations = match self.clarabel.as_mut() {
            None => {
                let info = self.qp.solve(self.cfg.qp_max_iter, self.cfg.qp_tol);
                if !matches!(info.status, RiccatiStatus::Solved | RiccatiStatus::AlmostSolved) {
                    return None;
                }
                info.iterations
            }
            Some(c) => {
                assemble_csc(&self.qp.stages, c);
                c.solver.update_P(&c.p_csc.nzval).ok()?;
                c.solver.update_A(&c.a_csc.nzval).ok()?;
                c.solver.update_q(&c.q_vec).ok()?;
                c.solver.update_b(&c.b_vec).ok()?;
                c.solver.solve();
                let sol = &c.solver.solution;
                if !matches!(sol.status, SolverStatus::Solved | SolverStatus::AlmostSolved) || !finite(&sol.x) {
                    return None;
                }
                for k in 0..self.n {
                    let z = &sol.x[k * NZ..(k + 1) * NZ];
                    self.qp.u[k].copy_from_slice(&z[..NU]);
                    self.qp.x[k].copy_from_slice(&z[NU..]);
                }
                sol.iterations
            }
        };
        let qp_s = qp_start.elapsed().as_secs_f64();
        if !(self.qp.u.iter().all(|u| finite(u)) && self.qp.x.iter().all(|x| finite(x))) {
            return None;
        }
        for k in 0..self.n {
            for j in 0..NU {
                self.us[k][j] += self.qp.u[k][j];
            }
            for i in 0..NX {
                self.xs[k + 1][i] += self.qp.x[k][i];
            }
            normalize_quat(&mut self.xs[k + 1]);
        }
        Some((iterations, qp_s))
    }

    /// The cost blocks and input bounds of every stage about the current plan: stage `k` holds
    /// the input `δu_k` against the reference at node `k` and the state `δx_{k+1}` against the
    /// reference at node `k+1`. The state Hessian is diagonal except for one 4×4 quaternion block.
    fn fill_costs(&mut self) {
        let n = self.n;
        let w = &self.cfg.weights;
        let reg = self.cfg.hessian_reg;
        let wq = self.cfg.quat_norm_weight;
        let wu = [w.thrust, w.rate_cmd[0], w.rate_cmd[1], w.rate_cmd[2]];
        for k in 0..n {
            let st = &mut self.qp.stages[k];
            // Inputs u_k against the reference at node k, bounds relative to ū_k.
            let u = self.us[k];
            let uref = [self.refs[k].thrust, 0.0, 0.0, 0.0];
            for j in 0..NU {
                st.r_diag[j] = wu[j] + reg;
                st.r_grad[j] = wu[j] * (u[j] - uref[j]);
                st.lb[j] = self.u_min[j] - u[j];
                st.ub[j] = self.u_max[j] - u[j];
            }
            // State x_{k+1} against the reference at node k+1.
            let fac = if k + 1 == n { w.terminal_factor } else { 1.0 };
            let x = self.xs[k + 1];
            let r = self.refs[k + 1];
            st.q_hess = [[0.0; NX]; NX];
            for i in 0..3 {
                st.q_hess[i][i] = fac * w.pos[i] + reg;
                st.q_grad[i] = fac * w.pos[i] * (x[i] - r.pos[i]);
                st.q_hess[7 + i][7 + i] = fac * w.vel[i] + reg;
                st.q_grad[7 + i] = fac * w.vel[i] * (x[7 + i] - r.vel[i]);
                st.q_hess[10 + i][10 + i] = fac * w.rate[i] + reg;
                st.q_grad[10 + i] = fac * w.rate[i] * x[10 + i];
            }
            // Quaternion block: M (3×4) from the sign-aligned reference.
            let qb = [x[3], x[4], x[5], x[6]];
            let mut rq = r.quat;
            if rq[0] * qb[0] + rq[1] * qb[1] + rq[2] * qb[2] + rq[3] * qb[3] < 0.0 {
                rq = rq.map(|v| -v);
            }
            let (rw, rx, ry, rz) = (rq[0], rq[1], rq[2], rq[3]);
            // vec(q_ref* ⊗ q) = r_w q_v − q_w r_v − r_v × q_v
            let m = [[-rx, rw, rz, -ry], [-ry, -rz, rw, rx], [-rz, ry, -rx, rw]];
            let res: [f64; 3] = core::array::from_fn(|a| (0..4).map(|c| m[a][c] * qb[c]).sum());
            let norm_res = 0.5 * (qb.iter().map(|v| v * v).sum::<f64>() - 1.0);
            for c in 0..4 {
                for d in 0..4 {
                    let mut s = wq * qb[c] * qb[d];
                    for a in 0..3 {
                        s += fac * w.att[a] * m[a][c] * m[a][d];
                    }
                    st.q_hess[3 + c][3 + d] = s + if c == d { reg } else { 0.0 };
                }
                let mut gsum = wq * qb[c] * norm_res;
                for a in 0..3 {
                    gsum += fac * w.att[a] * m[a][c] * res[a];
                }
                st.q_grad[3 + c] = gsum;
            }
        }
    }
}

/// Fills clarabel's `P` (upper triangle), `A`, `q`, `b` from the stages, with the same sparsity on
/// every call (only values change). Decision vector `z = [δu_0, δx_1, δu_1, …, δx_N]`; rows: the
/// 13 N dynamics equalities, then per stage `δu ≤ ub` and `−δu ≤ −lb`.
fn assemble_csc(stages: &[Stage], c: &mut ClarabelQp) {
    let n = stages.len();
    let nvar = NZ * n;
    let neq = NX * n;
    let ncon = neq + 2 * NU * n;
    // Reuse the buffers of the previous call (no allocation once warm).
    let take = |m: &mut CscMatrix<f64>| {
        let (mut c, mut r, mut v) =
            (std::mem::take(&mut m.colptr), std::mem::take(&mut m.rowval), std::mem::take(&mut m.nzval));
        c.clear();
        r.clear();
        v.clear();
        (c, r, v)
    };
    let (mut pc, mut pr, mut pv) = take(&mut c.p_csc);
    let (mut ac, mut ar, mut av) = take(&mut c.a_csc);
    let q = &mut c.q_vec;
    q.clear();
    q.resize(nvar, 0.0);
    let b = &mut c.b_vec;
    b.clear();
    b.resize(ncon, 0.0);
    for (k, st) in stages.iter().enumerate() {
        let base = k * NZ;
        for j in 0..NU {
            pc.push(pr.len());
            pr.push(base + j);
            pv.push(st.r_diag[j]);
            q[base + j] = st.r_grad[j];
        }
        let xb = base + NU;
        for i in 0..NX {
            pc.push(pr.len());
            // The quaternion block (3..7) is dense; the rest of the state Hessian diagonal.
            let first = if (3..7).contains(&i) { 3 } else { i };
            for r in first..=i {
                pr.push(xb + r);
                pv.push(st.q_hess[r][i]);
            }
            q[xb + i] = st.q_grad[i];
        }
    }
    pc.push(pr.len());
    for k in 0..n {
        let st = &stages[k];
        for j in 0..NU {
            ac.push(ar.len());
            for r in 0..NX {
                if b_pattern(r, j) {
                    ar.push(NX * k + r);
                    av.push(-st.b[r][j]);
                }
            }
            ar.push(neq + 2 * NU * k + j);
            av.push(1.0);
            ar.push(neq + 2 * NU * k + NU + j);
            av.push(-1.0);
            b[neq + 2 * NU * k + j] = st.ub[j];
            b[neq + 2 * NU * k + NU + j] = -st.lb[j];
        }
        for i in 0..NX {
            ac.push(ar.len());
            ar.push(NX * k + i);
            av.push(1.0);
            if k + 1 < n {
                let an = &stages[k + 1].a;
                for r in 0..NX {
                    if a_pattern(r, i) {
                        ar.push(NX * (k + 1) + r);
                        av.push(-an[r][i]);
                    }
                }
            }
            b[NX * k + i] = st.d[i];
        }
    }
    ac.push(ar.len());
    c.p_csc = CscMatrix::new(nvar, nvar, pc, pr, pv);
    c.a_csc = CscMatrix::new(ncon, nvar, ac, ar, av);
}

/// A 1-variable solver used only while `Nmpc::new` builds the real one.
fn placeholder_solver() -> Result<DefaultSolver<f64>, MpcError> {
    let p = CscMatrix::new(1, 1, vec![0, 1], vec![0], vec![1.0]);
    let a = CscMatrix::new(1, 1, vec![0, 1], vec![0], vec![1.0]);
    let s = DefaultSettings::<f64> { verbose: false, ..DefaultSettings::<f64>::default() };
    DefaultSolver::new(&p, &[0.0], &a, &[1.0], &[SupportedConeT::NonnegativeConeT(1)], s)
        .map_err(|e| MpcError::QpSetup(e.to_string()))
}
