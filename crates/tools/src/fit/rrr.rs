//! Lock's tensor-on-tensor regression `rrr` (CP rank R, ridge λ, alternating least squares)
//! and the contracted product `ctprod`, ported from the R package `MultiwayRegression`.
//!
//! Input → output: predictors `X` (N × P_1 × … × P_L) and responses `Y` (N × Q_1 × … × Q_M),
//! both column-major as in R (first index fastest; sample index `n` fastest of all) →
//! CP factors U_1..U_L, V_1..V_M, the coefficient array `B` (P × Q unfolding `Bmat`,
//! column-major) and the SSE / objective after every ALS sub-step.
//!
//! Called by [`crate::fit::collection`] (one fit per model of the dense collection), by the
//! Gibbs sampler in [`crate::fit::bayes`], by the golden tests and the `fit/rrr_case_a` bench.
//!
//! # What it computes (see `refs/lock/ALGORITHM.md`)
//! * Objective F = SSE + λ‖B‖²_F (no ½, no 1/N); no intercept, no centring.
//! * One sweep updates U_1, …, U_L, then V_1, …, V_M, each an exact block minimiser of F
//!   (a ridge-type linear solve), and records SSE and F after each sub-step.
//! * Stop after sweep j ≥ 2 as soon as |F_j − F_{j−1}| / F_j ≤ `conv_thresh`, F_j being the
//!   objective after the last V step. R has no iteration limit; [`RrrSettings::max_sweeps`] is an
//!   added guard ([`RrrFit::converged`] says whether the rule fired).
//! * Optional annealing (R's `annealIter`): λ_j = 100·(A − j)/A + λ for sweeps j ≤ A.
//! * Start: given factors, or iid N(0,1) draws (seeded ChaCha8; R's Mersenne-Twister draws
//!   cannot be reproduced, the golden test loads R's starting factors instead).
//! * Unlike R, L = 1 works (the Khatri–Rao product of no factors is a row of ones).
//!
//! # Two paths with the same answers
//! * [`RrrPath::Naive`] forms the design matrices as ALGORITHM.md describes them: `X_red`, the
//!   NQ × P_l·R matrix `C`, `H` and `D`, and takes `CᵀC`, `Cᵀy`, `DᵀD`, `HᵀH` by matrix products.
//!   Cost per U update O(N·Q·(P_l·R)²); memory O(N·Q·P_l·R) (7.5 MB for case A).
//! * [`RrrPath::Fast`] uses that every normal equation depends on the data only through the
//!   moments XᵀX (P × P), XᵀY (P × Q) and ‖Y‖² ([`Moments`], computed once per fit in
//!   O(N·P·(P+Q))). With the selector K_l (P × P_l·R, K\[(p,a),(p,r)\] = G\[a,r\]) one has
//!   X_red = Xmat·K_l, so `X_redᵀX_red = K_lᵀ(XᵀX)K_l` and `Cᵀy[(p,r)] = (K_lᵀ XᵀY W_V)[(p,r),r]`;
//!   `DᵀD = (W_UᵀXᵀXW_U) ⊙ ⊙_{k≠m}V_kᵀV_k`; `Y_(m)D` comes from `W_UᵀXᵀY`; and
//!   `SSE = ‖Y‖² − 2·tr(W_UᵀXᵀYW_V) + Σ (W_UᵀXᵀXW_U) ⊙ (W_VᵀW_V)`. No update touches N.
//!   Cost per U update O(P²·P_l·R + (P_l·R)³), independent of N.
//!
//! Both paths solve the symmetric positive definite systems by Cholesky (faer `llt`), falling
//! back to partial-pivot LU when the matrix is not numerically positive definite. R inverts
//! with LU; any correct solve reproduces its trace to ~1e-13.
//!
//! # Allocation
//! Offline code: every update allocates its small matrices. Matrix products run sequentially
//! (`Par::Seq`): the dense collection parallelises over models instead.

use faer::linalg::matmul::matmul;
use faer::prelude::*;
use faer::{Accum, Mat, MatRef, Par};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

/// Which implementation of the ALS updates to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RrrPath {
    /// Forms the design matrices as Lock's R code does (slow; the faithful reference).
    Naive,
    /// Normal equations from the data moments XᵀX, XᵀY, ‖Y‖² (same answers, no N in updates).
    #[default]
    Fast,
}

/// Settings of one `rrr` fit.
#[derive(Debug, Clone, PartialEq)]
pub struct RrrSettings {
    /// CP rank R (≥ 1).
    pub rank: usize,
    /// Ridge penalty λ (≥ 0).
    pub lambda: f64,
    /// Relative stopping threshold (R's `convThresh`, default 1e-5).
    pub conv_thresh: f64,
    /// Guard on the number of sweeps (R has none). A fit that hits it has `converged = false`.
    pub max_sweeps: usize,
    /// R's `annealIter` (0 = no annealing, R's default).
    pub anneal_iter: usize,
    /// Naive or moment-based updates.
    pub path: RrrPath,
}

impl Default for RrrSettings {
    fn default() -> Self {
        Self { rank: 13, lambda: 50.0, conv_thresh: 1e-5, max_sweeps: 10_000, anneal_iter: 0, path: RrrPath::Fast }
    }
}

/// CP factors: `u[l]` is P_l × R, `v[m]` is Q_m × R (unnormalised, as R returns them).
#[derive(Debug, Clone, PartialEq)]
pub struct Factors {
    /// Predictor-mode factors U_1..U_L.
    pub u: Vec<Mat<f64>>,
    /// Response-mode factors V_1..V_M.
    pub v: Vec<Mat<f64>>,
}

impl Factors {
    /// iid N(0,1) factors, drawn U_1..U_L then V_1..V_M, each column-major, from a ChaCha8
    /// stream seeded with `seed` (the order R's `rrr` draws them in; the generator differs).
    pub fn random(p_dims: &[usize], q_dims: &[usize], rank: usize, seed: u64) -> Self {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut draw = |rows: usize| {
            let mut m = Mat::<f64>::zeros(rows, rank);
            for r in 0..rank {
                for i in 0..rows {
                    m[(i, r)] = StandardNormal.sample(&mut rng);
                }
            }
            m
        };
        let u = p_dims.iter().map(|&p| draw(p)).collect();
        let v = q_dims.iter().map(|&q| draw(q)).collect();
        Self { u, v }
    }

    /// The CP rank (column count; 0 for no factors).
    pub fn rank(&self) -> usize {
        self.u.first().or(self.v.first()).map_or(0, |m| m.ncols())
    }

    /// W_U = KR(U_1..U_L), P × R.
    pub fn w_u(&self) -> Mat<f64> {
        khatri_rao(&self.u.iter().collect::<Vec<_>>(), self.rank())
    }

    /// W_V = KR(V_1..V_M), Q × R.
    pub fn w_v(&self) -> Mat<f64> {
        khatri_rao(&self.v.iter().collect::<Vec<_>>(), self.rank())
    }

    /// The unfolded coefficients `Bmat = W_U W_Vᵀ` (P × Q), column-major: `b[p + P q]`.
    pub fn coefficients(&self) -> Vec<f64> {
        let b = mm(self.w_u().as_ref(), self.w_v().transpose());
        to_vec(b.as_ref())
    }

    fn check(&self, p_dims: &[usize], q_dims: &[usize], rank: usize) -> Result<(), RrrError> {
        let ok = self.u.len() == p_dims.len()
            && self.v.len() == q_dims.len()
            && self.u.iter().zip(p_dims).all(|(m, &p)| m.nrows() == p && m.ncols() == rank)
            && self.v.iter().zip(q_dims).all(|(m, &q)| m.nrows() == q && m.ncols() == rank);
        if !ok {
            return Err(RrrError::Shape(format!(
                "initial factors do not match P = {p_dims:?}, Q = {q_dims:?}, R = {rank}: U dims {:?}, V dims {:?}",
                self.u.iter().map(|m| (m.nrows(), m.ncols())).collect::<Vec<_>>(),
                self.v.iter().map(|m| (m.nrows(), m.ncols())).collect::<Vec<_>>()
            )));
        }
        if !self.u.iter().chain(&self.v).all(|m| all_finite(m.as_ref())) {
            return Err(RrrError::NonFinite("initial factors".into()));
        }
        Ok(())
    }
}

/// How to start the ALS.
#[derive(Debug, Clone, PartialEq)]
pub enum RrrInit {
    /// iid N(0,1) factors from [`Factors::random`] with this seed.
    Seeded(u64),
    /// These factors (R's recorded start, or a neighbouring model's solution).
    Factors(Factors),
}

/// A regression problem: N samples of X (P_1 × … × P_L) and Y (Q_1 × … × Q_M).
#[derive(Debug, Clone, Copy)]
pub struct Problem<'a> {
    /// Samples N.
    pub n: usize,
    /// Predictor mode sizes P_1..P_L.
    pub p_dims: &'a [usize],
    /// Response mode sizes Q_1..Q_M.
    pub q_dims: &'a [usize],
    /// `Xmat` (N × P) column-major: `x[n + N p]`.
    pub x: &'a [f64],
    /// `Ymat` (N × Q) column-major: `y[n + N q]` (= vec(Y)).
    pub y: &'a [f64],
}

impl<'a> Problem<'a> {
    /// Checks sizes and finiteness.
    pub fn new(n: usize, p_dims: &'a [usize], q_dims: &'a [usize], x: &'a [f64], y: &'a [f64]) -> Result<Self, RrrError> {
        let p: usize = p_dims.iter().product();
        let q: usize = q_dims.iter().product();
        if n == 0 || p_dims.is_empty() || q_dims.is_empty() || p == 0 || q == 0 {
            return Err(RrrError::Shape(format!("need N ≥ 1 and non-empty modes, got N = {n}, P = {p_dims:?}, Q = {q_dims:?}")));
        }
        if x.len() != n * p || y.len() != n * q {
            return Err(RrrError::Shape(format!(
                "X has {} entries (want N·P = {}), Y has {} (want N·Q = {})",
                x.len(),
                n * p,
                y.len(),
                n * q
            )));
        }
        if !x.iter().chain(y).all(|v| v.is_finite()) {
            return Err(RrrError::NonFinite("X or Y".into()));
        }
        Ok(Self { n, p_dims, q_dims, x, y })
    }

    fn x_mat(&self) -> MatRef<'a, f64> {
        MatRef::from_column_major_slice(self.x, self.n, self.x.len() / self.n)
    }

    fn y_mat(&self) -> MatRef<'a, f64> {
        MatRef::from_column_major_slice(self.y, self.n, self.y.len() / self.n)
    }
}

/// The data moments the fast path needs: XᵀX, XᵀY, ‖Y‖², with the mode sizes.
#[derive(Debug, Clone, PartialEq)]
pub struct Moments {
    /// Predictor mode sizes.
    pub p_dims: Vec<usize>,
    /// Response mode sizes.
    pub q_dims: Vec<usize>,
    /// Samples the moments sum over.
    pub n: usize,
    /// XᵀX, P × P.
    pub xtx: Mat<f64>,
    /// XᵀY, P × Q.
    pub xty: Mat<f64>,
    /// ‖Y‖²_F.
    pub yty: f64,
}

impl Moments {
    /// Moments of a problem. O(N·P·(P + Q)).
    pub fn from_problem(pr: &Problem<'_>) -> Self {
        let x = pr.x_mat();
        let y = pr.y_mat();
        let xtx = mm(x.transpose(), x);
        let xty = mm(x.transpose(), y);
        let yty = pr.y.iter().map(|v| v * v).sum();
        Self { p_dims: pr.p_dims.to_vec(), q_dims: pr.q_dims.to_vec(), n: pr.n, xtx, xty, yty }
    }
}

/// The result of one fit.
#[derive(Debug, Clone, PartialEq)]
pub struct RrrFit {
    /// Final factors (unnormalised).
    pub factors: Factors,
    /// `Bmat` (P × Q) column-major: `b[p + P q]`.
    pub b: Vec<f64>,
    /// SSE after every sub-step ((L+M) per sweep).
    pub sse: Vec<f64>,
    /// Objective SSE + λ_j‖B‖² after every sub-step.
    pub objective: Vec<f64>,
    /// Sweeps run.
    pub sweeps: usize,
    /// True when the relative stopping rule fired (false: `max_sweeps` reached).
    pub converged: bool,
}

impl RrrFit {
    /// Objective after the last sub-step.
    pub fn final_objective(&self) -> f64 {
        self.objective.last().copied().unwrap_or(f64::NAN)
    }

    /// SSE after the last sub-step.
    pub fn final_sse(&self) -> f64 {
        self.sse.last().copied().unwrap_or(f64::NAN)
    }
}

/// What can go wrong in a fit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RrrError {
    /// Inconsistent sizes; the text names them.
    #[error("rrr: {0}")]
    Shape(String),
    /// Non-finite input (named).
    #[error("rrr: non-finite values in {0}")]
    NonFinite(String),
    /// Invalid settings (named).
    #[error("rrr: invalid setting: {0}")]
    Settings(String),
    /// A block system could not be solved.
    #[error("rrr: singular normal equations in sweep {sweep}, sub-step {substep} (λ = {lambda})")]
    Singular {
        /// Sweep (1-based).
        sweep: usize,
        /// Sub-step name (U1.., V1..).
        substep: String,
        /// λ in effect.
        lambda: f64,
    },
}

// ───────────────────────────── small dense helpers ─────────────────────────────

pub(crate) fn mm(a: MatRef<'_, f64>, b: MatRef<'_, f64>) -> Mat<f64> {
    let mut c = Mat::<f64>::zeros(a.nrows(), b.ncols());
    matmul(c.as_mut(), Accum::Replace, a, b, 1.0, Par::Seq);
    c
}

pub(crate) fn to_vec(m: MatRef<'_, f64>) -> Vec<f64> {
    let mut out = Vec::with_capacity(m.nrows() * m.ncols());
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            out.push(m[(i, j)]);
        }
    }
    out
}

fn all_finite(m: MatRef<'_, f64>) -> bool {
    (0..m.ncols()).all(|j| (0..m.nrows()).all(|i| m[(i, j)].is_finite()))
}

/// Vec-outer Khatri–Rao product: column r = vec(a_1r ∘ … ∘ a_Kr), first factor fastest.
/// With no factors it is a 1 × R row of ones.
pub(crate) fn khatri_rao(mats: &[&Mat<f64>], rank: usize) -> Mat<f64> {
    let rows: usize = mats.iter().map(|m| m.nrows()).product();
    let mut out = Mat::<f64>::zeros(rows, rank);
    let mut cur = Vec::with_capacity(rows);
    let mut next = Vec::with_capacity(rows);
    for r in 0..rank {
        cur.clear();
        cur.push(1.0);
        for m in mats {
            next.clear();
            for &a in m.col_as_slice(r) {
                next.extend(cur.iter().map(|c| c * a));
            }
            std::mem::swap(&mut cur, &mut next);
        }
        out.col_as_slice_mut(r).copy_from_slice(&cur);
    }
    out
}

/// For every column-major linear index over `dims`: (index along `mode`, column-major linear
/// index over the remaining modes in their original order).
pub(crate) fn split_index(dims: &[usize], mode: usize) -> Vec<(usize, usize)> {
    let total: usize = dims.iter().product();
    let mut out = Vec::with_capacity(total);
    for i in 0..total {
        let mut rem = i;
        let mut own = 0;
        let mut rest = 0;
        let mut stride = 1;
        for (k, &d) in dims.iter().enumerate() {
            let digit = rem % d;
            rem /= d;
            if k == mode {
                own = digit;
            } else {
                rest += digit * stride;
                stride *= d;
            }
        }
        out.push((own, rest));
    }
    out
}

/// Gram matrix AᵀA.
pub(crate) fn gram(a: &Mat<f64>) -> Mat<f64> {
    mm(a.transpose(), a.as_ref())
}

/// Hadamard product of the Gram matrices of `mats` (R × R ones when empty).
pub(crate) fn hadamard_grams<'m>(mats: impl Iterator<Item = &'m Mat<f64>>, rank: usize) -> Mat<f64> {
    let mut out = Mat::<f64>::from_fn(rank, rank, |_, _| 1.0);
    for m in mats {
        let g = gram(m);
        for j in 0..rank {
            for i in 0..rank {
                out[(i, j)] *= g[(i, j)];
            }
        }
    }
    out
}

/// Cholesky factor L (lower triangle; A = LLᵀ) by faer's `llt`, sequentially (the collection
/// parallelises over models), or `None` when A is not numerically positive definite.
pub(crate) fn cholesky_seq(a: &Mat<f64>) -> Option<Mat<f64>> {
    use faer::dyn_stack::{MemBuffer, MemStack};
    use faer::linalg::cholesky::llt;
    let n = a.nrows();
    let mut l = a.clone();
    let mut buf = MemBuffer::new(llt::factor::cholesky_in_place_scratch::<f64>(n, Par::Seq, Default::default()));
    let stack = MemStack::new(&mut buf);
    llt::factor::cholesky_in_place(l.as_mut(), Default::default(), Par::Seq, stack, Default::default()).ok()?;
    Some(l)
}

/// Solves L Lᵀ x = rhs with a factor from [`cholesky_seq`].
pub(crate) fn cholesky_solve(l: &Mat<f64>, rhs: &Mat<f64>) -> Mat<f64> {
    let mut x = rhs.clone();
    faer::linalg::triangular_solve::solve_lower_triangular_in_place(l.as_ref(), x.as_mut(), Par::Seq);
    faer::linalg::triangular_solve::solve_upper_triangular_in_place(l.transpose(), x.as_mut(), Par::Seq);
    x
}

/// Solves the symmetric system A x = rhs (Cholesky; LU when A is not positive definite).
pub(crate) fn solve_sym(a: &Mat<f64>, rhs: &Mat<f64>) -> Option<Mat<f64>> {
    let x = match cholesky_seq(a) {
        Some(l) => cholesky_solve(&l, rhs),
        None => a.partial_piv_lu().solve(rhs),
    };
    all_finite(x.as_ref()).then_some(x)
}

// ───────────────────────────── the two engines ─────────────────────────────

/// A normal-equation system for one block: `a · x = rhs`.
pub(crate) struct Normal {
    /// The symmetric system matrix (CᵀC + λΩ or DᵀD + λHᵀH).
    pub a: Mat<f64>,
    /// Right-hand side: Cᵀy (P_l·R × 1) or (Y_(m)D)ᵀ (R × Q_m).
    pub rhs: Mat<f64>,
}

/// The ALS building blocks, implemented naively or from moments.
pub(crate) trait Engine {
    fn p_dims(&self) -> &[usize];
    fn q_dims(&self) -> &[usize];
    /// Number of response entries N·Q (for the Gibbs sampler's σ² draw).
    fn nq(&self) -> usize;
    /// Normal equations of U_l (unknown vec(U_l), p fastest then r).
    fn normal_u(&self, f: &Factors, l: usize, lambda: f64) -> Normal;
    /// Normal equations of V_m (unknown V_mᵀ, R × Q_m).
    fn normal_v(&self, f: &Factors, m: usize, lambda: f64) -> Normal;
    /// (SSE, ‖B‖²_F) of the current factors.
    fn sse_norm(&self, f: &Factors) -> (f64, f64);
}

/// Penalty matrix Ω_l = ((W_VᵀW_V) ⊙ (GᵀG)) ⊗ I_{P_l}, added times λ to `a`.
fn add_penalty_u(a: &mut Mat<f64>, f: &Factors, l: usize, lambda: f64) {
    let rank = f.rank();
    let pl = f.u[l].nrows();
    let wv = hadamard_grams(f.v.iter(), rank);
    let gg = hadamard_grams(f.u.iter().enumerate().filter(|(k, _)| *k != l).map(|(_, m)| m), rank);
    for s in 0..rank {
        for r in 0..rank {
            let w = lambda * wv[(r, s)] * gg[(r, s)];
            for p in 0..pl {
                a[(p + pl * r, p + pl * s)] += w;
            }
        }
    }
}

/// The naive engine: design matrices formed explicitly.
pub(crate) struct NaiveEngine<'a> {
    pr: Problem<'a>,
}

impl<'a> NaiveEngine<'a> {
    pub(crate) fn new(pr: Problem<'a>) -> Self {
        Self { pr }
    }
}

impl Engine for NaiveEngine<'_> {
    fn p_dims(&self) -> &[usize] {
        self.pr.p_dims
    }
    fn q_dims(&self) -> &[usize] {
        self.pr.q_dims
    }
    fn nq(&self) -> usize {
        self.pr.y.len()
    }

    fn normal_u(&self, f: &Factors, l: usize, lambda: f64) -> Normal {
        let rank = f.rank();
        let n = self.pr.n;
        let pl = self.pr.p_dims[l];
        let x = self.pr.x_mat();
        let others: Vec<&Mat<f64>> = f.u.iter().enumerate().filter(|(k, _)| *k != l).map(|(_, m)| m).collect();
        let g = khatri_rao(&others, rank);
        let split = split_index(self.pr.p_dims, l);
        // X_red[n, p + P_l r] = Σ_a X_n^{(l)}[p, a] G[a, r]
        let mut xred = Mat::<f64>::zeros(n, pl * rank);
        for (i, &(p, a)) in split.iter().enumerate() {
            for r in 0..rank {
                let gar = g[(a, r)];
                let col = p + pl * r;
                for s in 0..n {
                    xred[(s, col)] += x[(s, i)] * gar;
                }
            }
        }
        let wv = f.w_v();
        let q = wv.nrows();
        // C[(n, q), (p, r)] = W_V[q, r] · Z_n[p, r]
        let mut c = Mat::<f64>::zeros(n * q, pl * rank);
        for r in 0..rank {
            for p in 0..pl {
                let col = p + pl * r;
                for qq in 0..q {
                    let w = wv[(qq, r)];
                    for s in 0..n {
                        c[(s + n * qq, col)] = w * xred[(s, col)];
                    }
                }
            }
        }
        let yvec = MatRef::from_column_major_slice(self.pr.y, n * q, 1);
        let mut a = mm(c.transpose(), c.as_ref());
        let rhs = mm(c.transpose(), yvec);
        add_penalty_u(&mut a, f, l, lambda);
        Normal { a, rhs }
    }

    fn normal_v(&self, f: &Factors, m: usize, lambda: f64) -> Normal {
        let rank = f.rank();
        let n = self.pr.n;
        let x = self.pr.x_mat();
        let y = self.pr.y_mat();
        let p: usize = self.pr.p_dims.iter().product();
        let qm = self.pr.q_dims[m];
        let q_rest: usize = self.pr.q_dims.iter().enumerate().filter(|(k, _)| *k != m).map(|(_, d)| d).product();
        // H = KR(U_1..U_L, V_k≠m), P·Q_{-m} × R
        let mut all: Vec<&Mat<f64>> = f.u.iter().collect();
        all.extend(f.v.iter().enumerate().filter(|(k, _)| *k != m).map(|(_, v)| v));
        let h = khatri_rao(&all, rank);
        // D column r = vec(Xmat · reshape(H[:, r], P, Q_{-m}))
        let mut d = Mat::<f64>::zeros(n * q_rest, rank);
        for r in 0..rank {
            let hr = Mat::<f64>::from_fn(p, q_rest, |i, j| h[(i + p * j, r)]);
            let xr = mm(x, hr.as_ref());
            for j in 0..q_rest {
                for s in 0..n {
                    d[(s + n * j, r)] = xr[(s, j)];
                }
            }
        }
        // Y_(m)[q_m, n + N·rest]
        let split = split_index(self.pr.q_dims, m);
        let mut ym = Mat::<f64>::zeros(qm, n * q_rest);
        for (qi, &(own, rest)) in split.iter().enumerate() {
            for s in 0..n {
                ym[(own, s + n * rest)] = y[(s, qi)];
            }
        }
        let mut a = mm(d.transpose(), d.as_ref());
        let hth = mm(h.transpose(), h.as_ref());
        for j in 0..rank {
            for i in 0..rank {
                a[(i, j)] += lambda * hth[(i, j)];
            }
        }
        let ymd = mm(ym.as_ref(), d.as_ref());
        let rhs = ymd.transpose().to_owned();
        Normal { a, rhs }
    }

    fn sse_norm(&self, f: &Factors) -> (f64, f64) {
        let wu = f.w_u();
        let wv = f.w_v();
        let b = mm(wu.as_ref(), wv.transpose());
        let fitted = mm(self.pr.x_mat(), b.as_ref());
        let y = self.pr.y_mat();
        let mut sse = 0.0;
        for j in 0..y.ncols() {
            for i in 0..y.nrows() {
                let e = y[(i, j)] - fitted[(i, j)];
                sse += e * e;
            }
        }
        let mut nb = 0.0;
        for j in 0..b.ncols() {
            for i in 0..b.nrows() {
                nb += b[(i, j)] * b[(i, j)];
            }
        }
        (sse, nb)
    }
}

/// The fast engine: everything from XᵀX, XᵀY and ‖Y‖².
///
/// For each predictor mode l it keeps XᵀX and XᵀY with their predictor index permuted to
/// (p_l, rest) order (p_l fastest), so that the U_l normal equations are built from contiguous
/// slices.
pub(crate) struct FastEngine<'a> {
    mo: &'a Moments,
    q_split: Vec<Vec<(usize, usize)>>,
    /// Per mode l: XᵀX with rows and columns in (p_l, rest) order.
    xtx_perm: Vec<Mat<f64>>,
    /// Per mode l: XᵀY with rows in (p_l, rest) order.
    xty_perm: Vec<Mat<f64>>,
}

impl<'a> FastEngine<'a> {
    pub(crate) fn new(mo: &'a Moments) -> Self {
        let q_split = (0..mo.q_dims.len()).map(|m| split_index(&mo.q_dims, m)).collect();
        let mut xtx_perm = Vec::new();
        let mut xty_perm = Vec::new();
        for l in 0..mo.p_dims.len() {
            let pl = mo.p_dims[l];
            // perm[i] = position of original index i in (p_l, rest) order
            let perm: Vec<usize> = split_index(&mo.p_dims, l).iter().map(|&(p, a)| p + pl * a).collect();
            let p = perm.len();
            let mut xx = Mat::<f64>::zeros(p, p);
            let mut xy = Mat::<f64>::zeros(p, mo.xty.ncols());
            for j in 0..p {
                for i in 0..p {
                    xx[(perm[i], perm[j])] = mo.xtx[(i, j)];
                }
            }
            for j in 0..mo.xty.ncols() {
                for i in 0..p {
                    xy[(perm[i], j)] = mo.xty[(i, j)];
                }
            }
            xtx_perm.push(xx);
            xty_perm.push(xy);
        }
        Self { mo, q_split, xtx_perm, xty_perm }
    }
}

impl Engine for FastEngine<'_> {
    fn p_dims(&self) -> &[usize] {
        &self.mo.p_dims
    }
    fn q_dims(&self) -> &[usize] {
        &self.mo.q_dims
    }
    fn nq(&self) -> usize {
        self.mo.n * self.mo.xty.ncols()
    }

    fn normal_u(&self, f: &Factors, l: usize, lambda: f64) -> Normal {
        let rank = f.rank();
        let pl = self.mo.p_dims[l];
        let p = self.mo.xtx.nrows();
        let prest = p / pl;
        let others: Vec<&Mat<f64>> = f.u.iter().enumerate().filter(|(k, _)| *k != l).map(|(_, m)| m).collect();
        let g = khatri_rao(&others, rank); // P_{-l} × R
        let xx = &self.xtx_perm[l];
        let wv = f.w_v();
        let wtw = gram(&wv);
        // X_redᵀX_red[(p,r),(p',s)] = Σ_{a,b} G[a,r] G[b,s] XᵀX[(p,a),(p',b)] (= K_lᵀ XᵀX K_l with
        // the sparse selector K_l[(p,a),(p,r)] = G[a,r]); CᵀC multiplies it by (W_VᵀW_V)[r,s].
        let mut a = Mat::<f64>::zeros(pl * rank, pl * rank);
        let mut tcol = vec![0.0; p];
        for s_ in 0..rank {
            for pp2 in 0..pl {
                // T[:, (p', s)] = Σ_b G[b,s] XᵀX[:, (p', b)]
                tcol.iter_mut().for_each(|x| *x = 0.0);
                for b in 0..prest {
                    let gbs = g[(b, s_)];
                    for (t, x) in tcol.iter_mut().zip(xx.col_as_slice(pp2 + pl * b)) {
                        *t += gbs * x;
                    }
                }
                let c = pp2 + pl * s_;
                let acol = a.col_as_slice_mut(c);
                for r in 0..rank {
                    let w = wtw[(r, s_)];
                    let dst = &mut acol[pl * r..pl * (r + 1)];
                    for a_ in 0..prest {
                        let coef = w * g[(a_, r)];
                        for (d, t) in dst.iter_mut().zip(&tcol[pl * a_..pl * (a_ + 1)]) {
                            *d += coef * t;
                        }
                    }
                }
            }
        }
        add_penalty_u(&mut a, f, l, lambda);
        // Cᵀy[(p, r)] = Σ_a G[a, r] (XᵀY W_V)[(p, a), r]
        let xyw = mm(self.xty_perm[l].as_ref(), wv.as_ref());
        let mut rhs = Mat::<f64>::zeros(pl * rank, 1);
        {
            let out = rhs.col_as_slice_mut(0);
            for r in 0..rank {
                let src = xyw.col_as_slice(r);
                for a_ in 0..prest {
                    let gar = g[(a_, r)];
                    for (d, x) in out[pl * r..pl * (r + 1)].iter_mut().zip(&src[pl * a_..pl * (a_ + 1)]) {
                        *d += gar * x;
                    }
                }
            }
        }
        Normal { a, rhs }
    }

    fn normal_v(&self, f: &Factors, m: usize, lambda: f64) -> Normal {
        let rank = f.rank();
        let qm = self.mo.q_dims[m];
        let wu = f.w_u();
        let xw = mm(self.mo.xtx.as_ref(), wu.as_ref());
        let auu = mm(wu.transpose(), xw.as_ref());
        let vg = hadamard_grams(f.v.iter().enumerate().filter(|(k, _)| *k != m).map(|(_, v)| v), rank);
        let ug = gram(&wu);
        let mut a = Mat::<f64>::zeros(rank, rank);
        for j in 0..rank {
            for i in 0..rank {
                a[(i, j)] = auu[(i, j)] * vg[(i, j)] + lambda * ug[(i, j)] * vg[(i, j)];
            }
        }
        let others: Vec<&Mat<f64>> = f.v.iter().enumerate().filter(|(k, _)| *k != m).map(|(_, v)| v).collect();
        let krv = khatri_rao(&others, rank);
        let bq = mm(wu.transpose(), self.mo.xty.as_ref()); // R × Q
        let mut rhs = Mat::<f64>::zeros(rank, qm);
        for (qi, &(own, rest)) in self.q_split[m].iter().enumerate() {
            for r in 0..rank {
                rhs[(r, own)] += krv[(rest, r)] * bq[(r, qi)];
            }
        }
        Normal { a, rhs }
    }

    fn sse_norm(&self, f: &Factors) -> (f64, f64) {
        let rank = f.rank();
        let wu = f.w_u();
        let wv = f.w_v();
        let xw = mm(self.mo.xtx.as_ref(), wu.as_ref());
        let auu = mm(wu.transpose(), xw.as_ref());
        let xyw = mm(self.mo.xty.as_ref(), wv.as_ref()); // P × R
        let vv = gram(&wv);
        let uu = gram(&wu);
        let mut cross = 0.0;
        for r in 0..rank {
            for i in 0..wu.nrows() {
                cross += wu[(i, r)] * xyw[(i, r)];
            }
        }
        let mut quad = 0.0;
        let mut nb = 0.0;
        for j in 0..rank {
            for i in 0..rank {
                quad += auu[(i, j)] * vv[(i, j)];
                nb += uu[(i, j)] * vv[(i, j)];
            }
        }
        ((self.mo.yty - 2.0 * cross + quad).max(0.0), nb)
    }
}

// ───────────────────────────── the ALS driver ─────────────────────────────

fn check_settings(s: &RrrSettings) -> Result<(), RrrError> {
    if s.rank == 0 {
        return Err(RrrError::Settings("rank must be ≥ 1".into()));
    }
    if !(s.lambda.is_finite() && s.lambda >= 0.0) {
        return Err(RrrError::Settings(format!("lambda must be finite and ≥ 0, got {}", s.lambda)));
    }
    if !(s.conv_thresh.is_finite() && s.conv_thresh >= 0.0) {
        return Err(RrrError::Settings(format!("conv_thresh must be finite and ≥ 0, got {}", s.conv_thresh)));
    }
    if s.max_sweeps < 2 {
        return Err(RrrError::Settings(format!("max_sweeps must be ≥ 2, got {}", s.max_sweeps)));
    }
    Ok(())
}

pub(crate) fn substep_name(l_modes: usize, k: usize) -> String {
    if k < l_modes { format!("U{}", k + 1) } else { format!("V{}", k - l_modes + 1) }
}

/// Writes a solved U_l (vec, p fastest) into the factors.
pub(crate) fn set_u(f: &mut Factors, l: usize, x: &Mat<f64>) {
    let pl = f.u[l].nrows();
    for r in 0..f.rank() {
        for p in 0..pl {
            f.u[l][(p, r)] = x[(p + pl * r, 0)];
        }
    }
}

/// Writes a solved V_mᵀ (R × Q_m) into the factors.
pub(crate) fn set_v(f: &mut Factors, m: usize, xt: &Mat<f64>) {
    for r in 0..f.rank() {
        for q in 0..f.v[m].nrows() {
            f.v[m][(q, r)] = xt[(r, q)];
        }
    }
}

fn run_als(e: &dyn Engine, s: &RrrSettings, init: RrrInit) -> Result<RrrFit, RrrError> {
    check_settings(s)?;
    let (lm, mm_) = (e.p_dims().len(), e.q_dims().len());
    let mut f = match init {
        RrrInit::Seeded(seed) => Factors::random(e.p_dims(), e.q_dims(), s.rank, seed),
        RrrInit::Factors(f) => {
            f.check(e.p_dims(), e.q_dims(), s.rank)?;
            f
        }
    };
    let mut sse_trace = Vec::new();
    let mut obj_trace = Vec::new();
    let mut prev = f64::NAN;
    let mut converged = false;
    let mut sweeps = 0;
    for j in 1..=s.max_sweeps {
        sweeps = j;
        let lam = if s.anneal_iter > 0 && j <= s.anneal_iter {
            100.0 * (s.anneal_iter - j) as f64 / s.anneal_iter as f64 + s.lambda
        } else {
            s.lambda
        };
        for k in 0..lm + mm_ {
            let singular = || RrrError::Singular { sweep: j, substep: substep_name(lm, k), lambda: lam };
            if k < lm {
                let ne = e.normal_u(&f, k, lam);
                let x = solve_sym(&ne.a, &ne.rhs).ok_or_else(singular)?;
                set_u(&mut f, k, &x);
            } else {
                let ne = e.normal_v(&f, k - lm, lam);
                let x = solve_sym(&ne.a, &ne.rhs).ok_or_else(singular)?;
                set_v(&mut f, k - lm, &x);
            }
            let (sse, nb) = e.sse_norm(&f);
            sse_trace.push(sse);
            obj_trace.push(sse + lam * nb);
        }
        let fj = obj_trace.last().copied().unwrap_or(f64::NAN);
        if !fj.is_finite() {
            return Err(RrrError::NonFinite(format!("objective in sweep {j}")));
        }
        if j >= 2 && (fj - prev).abs() / fj <= s.conv_thresh {
            converged = true;
            break;
        }
        prev = fj;
    }
    let b = f.coefficients();
    Ok(RrrFit { factors: f, b, sse: sse_trace, objective: obj_trace, sweeps, converged })
}

/// Fits Lock's `rrr` on a problem, by the path `settings.path` selects.
///
/// # Errors
/// Bad settings or factor shapes, non-finite data, or a singular block system (λ = 0 with a
/// rank-deficient design), each named.
pub fn fit_rrr(pr: &Problem<'_>, settings: &RrrSettings, init: RrrInit) -> Result<RrrFit, RrrError> {
    match settings.path {
        RrrPath::Naive => run_als(&NaiveEngine::new(*pr), settings, init),
        RrrPath::Fast => {
            let mo = Moments::from_problem(pr);
            run_als(&FastEngine::new(&mo), settings, init)
        }
    }
}

/// Fits `rrr` from precomputed moments (always the fast path; `settings.path` is ignored).
///
/// # Errors
/// As [`fit_rrr`].
pub fn fit_rrr_moments(mo: &Moments, settings: &RrrSettings, init: RrrInit) -> Result<RrrFit, RrrError> {
    let p: usize = mo.p_dims.iter().product();
    let q: usize = mo.q_dims.iter().product();
    if mo.xtx.nrows() != p || mo.xtx.ncols() != p || mo.xty.nrows() != p || mo.xty.ncols() != q {
        return Err(RrrError::Shape(format!(
            "moments: XᵀX is {}×{}, XᵀY {}×{}, want P = {p}, Q = {q}",
            mo.xtx.nrows(),
            mo.xtx.ncols(),
            mo.xty.nrows(),
            mo.xty.ncols()
        )));
    }
    run_als(&FastEngine::new(mo), settings, init)
}

/// Lock's `ctprod(A, B, K)`: contracts the last `k` modes of A with the first `k` modes of B
/// (column-major arrays). Returns the product and its dimensions
/// `(a_1..a_{la−K}, b_{K+1}..b_{lb})`.
///
/// # Errors
/// When `k` exceeds either order, the data lengths disagree with the dimensions, or the
/// contracted sizes differ.
pub fn ctprod(a: &[f64], a_dims: &[usize], b: &[f64], b_dims: &[usize], k: usize) -> Result<(Vec<f64>, Vec<usize>), RrrError> {
    if k > a_dims.len() || k > b_dims.len() {
        return Err(RrrError::Shape(format!("ctprod: K = {k} exceeds the orders of A ({a_dims:?}) or B ({b_dims:?})")));
    }
    let rows: usize = a_dims[..a_dims.len() - k].iter().product();
    let inner_a: usize = a_dims[a_dims.len() - k..].iter().product();
    let inner_b: usize = b_dims[..k].iter().product();
    let cols: usize = b_dims[k..].iter().product();
    if a.len() != rows * inner_a || b.len() != inner_b * cols {
        return Err(RrrError::Shape(format!(
            "ctprod: data lengths {} and {} do not match dimensions {a_dims:?} and {b_dims:?}",
            a.len(),
            b.len()
        )));
    }
    if inner_a != inner_b {
        return Err(RrrError::Shape(format!(
            "ctprod: contracted sizes differ: {inner_a} (last {k} modes of A) vs {inner_b} (first {k} of B)"
        )));
    }
    let am = MatRef::from_column_major_slice(a, rows, inner_a);
    let bm = MatRef::from_column_major_slice(b, inner_b, cols);
    let c = mm(am, bm);
    let mut dims: Vec<usize> = a_dims[..a_dims.len() - k].to_vec();
    dims.extend_from_slice(&b_dims[k..]);
    Ok((to_vec(c.as_ref()), dims))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use rand::Rng;

    /// A random problem with a low-rank truth plus noise (not case A; any L, M).
    pub(crate) fn synthetic(n: usize, p_dims: &[usize], q_dims: &[usize], seed: u64) -> (Vec<f64>, Vec<f64>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let p: usize = p_dims.iter().product();
        let q: usize = q_dims.iter().product();
        let x: Vec<f64> = (0..n * p).map(|_| StandardNormal.sample(&mut rng)).collect();
        let truth = Factors::random(p_dims, q_dims, 2, seed + 1000).coefficients();
        let (mut y, _) = ctprod(&x, &[n, p], &truth, &[p, q], 1).unwrap();
        for v in &mut y {
            *v += 0.5 * rng.random::<f64>() - 0.25;
        }
        (x, y)
    }

    #[test]
    fn khatri_rao_is_first_index_fastest() {
        let a = Mat::<f64>::from_fn(2, 1, |i, _| [1.0, 2.0][i]);
        let b = Mat::<f64>::from_fn(3, 1, |i, _| [10.0, 20.0, 30.0][i]);
        let k = khatri_rao(&[&a, &b], 1);
        let got: Vec<f64> = (0..6).map(|i| k[(i, 0)]).collect();
        assert_eq!(got, vec![10.0, 20.0, 20.0, 40.0, 30.0, 60.0]);
        assert_eq!(khatri_rao(&[], 2).nrows(), 1);
    }

    #[test]
    fn split_index_keeps_remaining_modes_in_order() {
        // dims (2, 3, 4), mode 1: linear i = a + 2 b + 6 c → (b, a + 2 c)
        let s = split_index(&[2, 3, 4], 1);
        assert_eq!(s[1 + 2 * 2 + 6 * 3], (2, 1 + 2 * 3));
    }

    #[test]
    fn ctprod_contracts_last_modes_of_a_with_first_of_b() {
        // A: 2 × (3 × 2), B: (3 × 2) × 2; brute force
        let a: Vec<f64> = (0..12).map(|i| i as f64 * 0.5 - 1.0).collect();
        let b: Vec<f64> = (0..12).map(|i| (i as f64).sin()).collect();
        let (c, dims) = ctprod(&a, &[2, 3, 2], &b, &[3, 2, 2], 2).unwrap();
        assert_eq!(dims, vec![2, 2]);
        for i in 0..2 {
            for j in 0..2 {
                let mut s = 0.0;
                for k1 in 0..3 {
                    for k2 in 0..2 {
                        s += a[i + 2 * (k1 + 3 * k2)] * b[k1 + 3 * k2 + 6 * j];
                    }
                }
                assert!((c[i + 2 * j] - s).abs() < 1e-14);
            }
        }
        // only the products of the contracted sizes matter (as in R); these differ: 6 vs 12
        assert!(ctprod(&a, &[2, 3, 2], &b, &[3, 4, 1], 2).is_err());
        assert!(ctprod(&a, &[2, 3, 2], &b, &[3, 2, 2], 4).is_err());
    }

    fn agree(n: usize, p_dims: &[usize], q_dims: &[usize], rank: usize, lambda: f64) {
        let (x, y) = synthetic(n, p_dims, q_dims, 7);
        let pr = Problem::new(n, p_dims, q_dims, &x, &y).unwrap();
        let mut s = RrrSettings { rank, lambda, max_sweeps: 40, path: RrrPath::Naive, ..Default::default() };
        let naive = fit_rrr(&pr, &s, RrrInit::Seeded(3)).unwrap();
        s.path = RrrPath::Fast;
        let fast = fit_rrr(&pr, &s, RrrInit::Seeded(3)).unwrap();
        assert_eq!(naive.objective.len(), fast.objective.len());
        assert_eq!(naive.objective.len() % (p_dims.len() + q_dims.len()), 0);
        for (i, (a, b)) in naive.objective.iter().zip(&fast.objective).enumerate() {
            assert!((a - b).abs() <= 1e-9 * a.abs(), "step {i}: naive {a} fast {b}");
        }
        // the objective never increases (exact block minimisation)
        for w in fast.objective.windows(2) {
            assert!(w[1] <= w[0] * (1.0 + 1e-12), "objective rose: {} → {}", w[0], w[1]);
        }
    }

    #[test]
    fn naive_and_fast_paths_agree_for_two_by_two_modes() {
        agree(50, &[4, 3], &[5, 2], 3, 2.0);
    }

    #[test]
    fn naive_and_fast_paths_agree_for_one_and_three_modes() {
        agree(40, &[6], &[3, 2, 2], 2, 1.0);
        agree(30, &[2, 3, 2], &[4], 2, 0.5);
    }

    #[test]
    fn block_update_is_an_exact_minimiser() {
        // perturbing the solved U_1 in any direction must not lower the objective
        let (x, y) = synthetic(30, &[3, 2], &[2, 2], 11);
        let pr = Problem::new(30, &[3, 2], &[2, 2], &x, &y).unwrap();
        let s = RrrSettings { rank: 2, lambda: 1.5, max_sweeps: 2, ..Default::default() };
        let fit = fit_rrr(&pr, &s, RrrInit::Seeded(1)).unwrap();
        let mo = Moments::from_problem(&pr);
        let e = FastEngine::new(&mo);
        let mut f = fit.factors.clone();
        let ne = e.normal_u(&f, 0, s.lambda);
        let sol = solve_sym(&ne.a, &ne.rhs).unwrap();
        set_u(&mut f, 0, &sol);
        let (s0, n0) = e.sse_norm(&f);
        let base = s0 + s.lambda * n0;
        for k in 0..6 {
            let mut g = f.clone();
            g.u[0][(k % 3, k / 3)] += 1e-3;
            let (s1, n1) = e.sse_norm(&g);
            assert!(s1 + s.lambda * n1 >= base - 1e-9, "perturbation {k} lowered the objective");
        }
    }

    #[test]
    fn bad_shapes_and_settings_are_named_errors() {
        let x = vec![0.0; 10];
        assert!(matches!(Problem::new(5, &[2], &[2], &x, &x[..9]), Err(RrrError::Shape(_))));
        let pr = Problem::new(5, &[2], &[2], &x, &x).unwrap();
        let s = RrrSettings { rank: 0, ..Default::default() };
        assert!(matches!(fit_rrr(&pr, &s, RrrInit::Seeded(1)), Err(RrrError::Settings(_))));
        let s = RrrSettings { rank: 2, ..Default::default() };
        let wrong = Factors::random(&[3], &[2], 2, 1);
        assert!(matches!(fit_rrr(&pr, &s, RrrInit::Factors(wrong)), Err(RrrError::Shape(_))));
        let nan = vec![f64::NAN; 10];
        assert!(matches!(Problem::new(5, &[2], &[2], &nan, &x), Err(RrrError::NonFinite(_))));
    }

    #[test]
    fn zero_data_without_penalty_is_a_singular_error() {
        let x = vec![0.0; 12];
        let pr = Problem::new(6, &[2], &[2], &x, &x).unwrap();
        let s = RrrSettings { rank: 1, lambda: 0.0, ..Default::default() };
        let r = fit_rrr(&pr, &s, RrrInit::Seeded(1));
        assert!(matches!(r, Err(RrrError::Singular { sweep: 1, .. })), "{r:?}");
    }
}
