//! A convex quadratic program solver for the MPC, in Rust alone:
//! `min 1/2 x'Px + q'x  subject to  l <= Ax <= u`.
//!
//! The method is OSQP's (Stellato et al., "OSQP: an operator splitting
//! solver for quadratic programs", 2020): ADMM on the problem scaled by Ruiz
//! equilibration, step size rho adapted to the ratio of the residuals,
//! a polishing step that solves the equality problem of the guessed active
//! set, and primal infeasibility certificates. Its linear system
//! `P + sigma I + A' diag(rho) A` is factorised as a band (Cholesky over the
//! bandwidth the sparsity pattern of `P` and `A` gives), so a receding-horizon
//! problem whose variables are ordered step by step costs `n b^2` to factor and
//! `n b` per iteration, with `b` a few steps' worth of variables.
//!
//! Set up once with the pattern and values of `P` and `A`; each solve may
//! change `q`, `l` and `u` and starts from the last iterate, or from a given
//! one ([`Qp::warm_start`]), or from zero ([`Qp::cold_start`]).

use std::vec::Vec;

/// Solver settings (OSQP's meaning and defaults, but fixed intervals for the
/// rho update and the termination check, so iteration counts do not depend on
/// the machine).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QpSettings {
    pub eps_abs: f64,
    pub eps_rel: f64,
    /// Tolerance of the primal infeasibility certificate.
    pub eps_prim_inf: f64,
    pub max_iter: usize,
    pub rho: f64,
    pub sigma: f64,
    /// Over-relaxation.
    pub alpha: f64,
    /// Iterations between rho updates (0: never).
    pub adaptive_rho_interval: usize,
    /// Iterations between termination checks.
    pub check_interval: usize,
    pub scaling_iterations: usize,
    pub polish: bool,
}

impl Default for QpSettings {
    fn default() -> Self {
        Self {
            eps_abs: 1e-3,
            eps_rel: 1e-3,
            eps_prim_inf: 1e-4,
            max_iter: 4000,
            rho: 0.1,
            sigma: 1e-6,
            alpha: 1.6,
            adaptive_rho_interval: 25,
            check_interval: 5,
            scaling_iterations: 10,
            polish: true,
        }
    }
}

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum QpStatus {
    /// Residuals within tolerance.
    Solved,
    /// The iteration limit came first; the iterate is returned as it is.
    MaxIterations,
    /// A certificate shows no `x` meets `l <= Ax <= u`.
    PrimalInfeasible,
}

/// One solve's result, unscaled.
#[derive(Clone, Debug, PartialEq)]
pub struct QpSolution {
    pub status: QpStatus,
    pub x: Vec<f64>,
    /// The constraints' multipliers (negative on an active lower bound).
    pub y: Vec<f64>,
    pub iterations: usize,
    /// The active-set solve replaced the ADMM iterate (exact on its bounds).
    pub polished: bool,
    pub prim_res: f64,
    pub dual_res: f64,
}

/// Why a problem cannot be set up.
#[derive(Clone, Debug, PartialEq)]
pub enum QpError {
    /// A triplet's index is outside the problem or a value is not finite.
    BadEntry(&'static str),
    /// Vectors of the wrong length.
    Dimension(&'static str),
    /// `l > u` somewhere, or a bound is NaN.
    BadBounds,
    /// The KKT matrix is not positive definite (P not convex).
    NotPositiveDefinite,
}

impl core::fmt::Display for QpError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::BadEntry(w) => write!(f, "QP: bad entry in {w}"),
            Self::Dimension(w) => write!(f, "QP: wrong length of {w}"),
            Self::BadBounds => write!(f, "QP: a lower bound above its upper bound, or NaN"),
            Self::NotPositiveDefinite => write!(f, "QP: the cost is not convex"),
        }
    }
}

/// A symmetric positive definite band matrix's Cholesky factor: row `i`
/// holds `L[i][i-b..=i]`.
#[derive(Clone, Debug)]
struct BandCholesky {
    n: usize,
    b: usize,
    l: Vec<f64>,
}

impl BandCholesky {
    fn at(&self, i: usize, j: usize) -> f64 {
        self.l[i * (self.b + 1) + self.b + j - i]
    }

    /// Factors the band matrix given the same way (lower half).
    fn factor(n: usize, b: usize, mut k: Vec<f64>) -> Result<Self, QpError> {
        let w = b + 1;
        for j in 0..n {
            let j0 = j.saturating_sub(b);
            let mut d = k[j * w + b];
            for t in j0..j {
                let v = k[j * w + b + t - j];
                d -= v * v;
            }
            if !(d > 0.0) {
                return Err(QpError::NotPositiveDefinite);
            }
            let d = d.sqrt();
            k[j * w + b] = d;
            for i in j + 1..n.min(j + w) {
                let mut s = k[i * w + b + j - i];
                for t in i.saturating_sub(b)..j {
                    s -= k[i * w + b + t - i] * k[j * w + b + t - j];
                }
                k[i * w + b + j - i] = s / d;
            }
        }
        Ok(Self { n, b, l: k })
    }

    fn solve(&self, r: &mut [f64]) {
        for i in 0..self.n {
            let mut s = r[i];
            for t in i.saturating_sub(self.b)..i {
                s -= self.at(i, t) * r[t];
            }
            r[i] = s / self.at(i, i);
        }
        for i in (0..self.n).rev() {
            let mut s = r[i];
            for t in i + 1..self.n.min(i + self.b + 1) {
                s -= self.at(t, i) * r[t];
            }
            r[i] = s / self.at(i, i);
        }
    }
}

/// A sparse matrix by rows.
#[derive(Clone, Debug)]
struct Rows {
    rows: Vec<Vec<(usize, f64)>>,
}

impl Rows {
    fn from_triplets(
        nrows: usize,
        ncols: usize,
        t: &[(usize, usize, f64)],
        what: &'static str,
    ) -> Result<Self, QpError> {
        let mut rows = vec![Vec::new(); nrows];
        for &(i, j, v) in t {
            if i >= nrows || j >= ncols || !v.is_finite() {
                return Err(QpError::BadEntry(what));
            }
            match rows[i].iter_mut().find(|(c, _)| *c == j) {
                Some(e) => e.1 += v,
                None => rows[i].push((j, v)),
            }
        }
        for r in &mut rows {
            r.retain(|&(_, v)| v != 0.0);
            r.sort_by_key(|&(c, _)| c);
        }
        Ok(Self { rows })
    }

    fn mul(&self, x: &[f64], out: &mut [f64]) {
        for (o, r) in out.iter_mut().zip(&self.rows) {
            *o = r.iter().map(|&(j, v)| v * x[j]).sum();
        }
    }

    fn mul_t(&self, y: &[f64], out: &mut [f64]) {
        out.iter_mut().for_each(|o| *o = 0.0);
        for (yi, r) in y.iter().zip(&self.rows) {
            for &(j, v) in r {
                out[j] += v * yi;
            }
        }
    }

    /// The largest |i - j| that `Rows' diag(w) Rows` can hold.
    fn gram_bandwidth(&self) -> usize {
        self.rows.iter().filter_map(|r| Some(r.last()?.0 - r.first()?.0)).max().unwrap_or(0)
    }

    fn scale(&mut self, left: &[f64], right: &[f64]) {
        for (i, r) in self.rows.iter_mut().enumerate() {
            for (j, v) in r.iter_mut() {
                *v *= left[i] * right[*j];
            }
        }
    }

    fn col_inf_norms(&self, out: &mut [f64]) {
        for r in &self.rows {
            for &(j, v) in r {
                out[j] = out[j].max(v.abs());
            }
        }
    }
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// Which bound a constraint rests on in the polishing step.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Active {
    Free,
    Lower,
    Upper,
}

/// Rows whose bounds are this close count as an equality (OSQP's rule); their
/// rho is [`EQ_RHO_FACTOR`] times the others'.
const EQ_TOL: f64 = 1e-4;
const EQ_RHO_FACTOR: f64 = 1e3;
const RHO_MIN: f64 = 1e-6;
const RHO_MAX: f64 = 1e6;
/// Bounds beyond this are infinite.
const INFTY: f64 = 1e30;
/// Regularisation and refinement steps of the polishing solve.
const POLISH_DELTA: f64 = 1e-6;
const POLISH_REFINE: usize = 3;

/// A problem's data: `n` variables, the upper triangle (or the whole) of P
/// and the entries of A as triplets (row, column, value), and one bound pair
/// per constraint row.
#[derive(Clone, Copy, Debug)]
pub struct QpData<'a> {
    pub n: usize,
    pub p: &'a [(usize, usize, f64)],
    pub q: &'a [f64],
    pub a: &'a [(usize, usize, f64)],
    pub l: &'a [f64],
    pub u: &'a [f64],
}

/// A QP, set up and factorised, ready to solve again and again.
#[derive(Clone, Debug)]
pub struct Qp {
    n: usize,
    m: usize,
    settings: QpSettings,
    /// Scaled P (full, by rows), A, q, l, u.
    p: Rows,
    a: Rows,
    q: Vec<f64>,
    l: Vec<f64>,
    u: Vec<f64>,
    /// Scaling: x = D x_s, constraints E A D, cost c.
    d: Vec<f64>,
    e: Vec<f64>,
    c: f64,
    band: usize,
    rho: f64,
    rho_vec: Vec<f64>,
    factor: BandCholesky,
    /// The ADMM iterate (scaled).
    x: Vec<f64>,
    z: Vec<f64>,
    y: Vec<f64>,
}

impl Qp {
    /// Sets the problem up: scaled, with its system factorised.
    pub fn new(data: &QpData<'_>, settings: QpSettings) -> Result<Self, QpError> {
        let QpData { n, p, q, a, l, u } = *data;
        let m = l.len();
        if q.len() != n {
            return Err(QpError::Dimension("q"));
        }
        if u.len() != m {
            return Err(QpError::Dimension("l, u"));
        }
        // P as given may be the upper triangle: make it whole.
        let mut full = Vec::with_capacity(2 * p.len());
        for &(i, j, v) in p {
            if i > j {
                continue;
            }
            full.push((i, j, v));
            if i != j {
                full.push((j, i, v));
            }
        }
        let mut p = Rows::from_triplets(n, n, &full, "P")?;
        let mut a = Rows::from_triplets(m, n, a, "A")?;
        let band = a.gram_bandwidth().max(
            p.rows.iter().enumerate().flat_map(|(i, r)| r.iter().map(move |&(j, _)| i.abs_diff(j))).max().unwrap_or(0),
        );
        // Ruiz equilibration of [P A'; A 0], then the cost's scale.
        let (mut d, mut e) = (vec![1.0; n], vec![1.0; m]);
        for _ in 0..settings.scaling_iterations {
            let mut col = vec![0.0; n];
            p.col_inf_norms(&mut col);
            a.col_inf_norms(&mut col);
            let row: Vec<f64> = a.rows.iter().map(|r| r.iter().fold(0.0f64, |s, &(_, v)| s.max(v.abs()))).collect();
            let dd: Vec<f64> = col.iter().map(|&c| scale_of(c)).collect();
            let de: Vec<f64> = row.iter().map(|&c| scale_of(c)).collect();
            p.scale(&dd, &dd);
            a.scale(&de, &dd);
            d.iter_mut().zip(&dd).for_each(|(x, s)| *x *= s);
            e.iter_mut().zip(&de).for_each(|(x, s)| *x *= s);
        }
        let mut col = vec![0.0; n];
        p.col_inf_norms(&mut col);
        let mean = if n > 0 { col.iter().sum::<f64>() / n as f64 } else { 0.0 };
        let qn = q.iter().zip(&d).fold(0.0f64, |s, (q, d)| s.max((q * d).abs()));
        let c = scale_of(mean.max(qn)).powi(2);
        p.scale(&vec![c; n], &vec![1.0; n]);
        let rho = settings.rho;
        let mut qp = Self {
            n,
            m,
            settings,
            p,
            a,
            q: vec![0.0; n],
            l: vec![0.0; m],
            u: vec![0.0; m],
            d,
            e,
            c,
            band,
            rho,
            rho_vec: vec![rho; m],
            factor: BandCholesky { n: 0, b: 0, l: Vec::new() },
            x: vec![0.0; n],
            z: vec![0.0; m],
            y: vec![0.0; m],
        };
        qp.update_lin_cost(q)?;
        qp.update_bounds(l, u)?;
        qp.refactor()?;
        Ok(qp)
    }

    /// The half-bandwidth of the factorised system.
    pub fn bandwidth(&self) -> usize {
        self.band
    }

    pub fn update_lin_cost(&mut self, q: &[f64]) -> Result<(), QpError> {
        if q.len() != self.n {
            return Err(QpError::Dimension("q"));
        }
        if q.iter().any(|v| !v.is_finite()) {
            return Err(QpError::BadEntry("q"));
        }
        for i in 0..self.n {
            self.q[i] = self.c * self.d[i] * q[i];
        }
        Ok(())
    }

    /// New bounds (`+-1e30` or beyond is unbounded). A row turning into an
    /// equality or out of one changes its rho, so the system is factorised
    /// again then.
    pub fn update_bounds(&mut self, l: &[f64], u: &[f64]) -> Result<(), QpError> {
        if l.len() != self.m || u.len() != self.m {
            return Err(QpError::Dimension("l, u"));
        }
        if l.iter().zip(u).any(|(l, u)| !(l <= u)) {
            return Err(QpError::BadBounds);
        }
        for i in 0..self.m {
            self.l[i] = if l[i] <= -INFTY { f64::NEG_INFINITY } else { self.e[i] * l[i] };
            self.u[i] = if u[i] >= INFTY { f64::INFINITY } else { self.e[i] * u[i] };
        }
        if self.rho_pattern_changed() {
            self.refactor()?;
        }
        Ok(())
    }

    /// The next solve starts from this primal and dual point (unscaled).
    pub fn warm_start(&mut self, x: &[f64], y: &[f64]) -> Result<(), QpError> {
        if x.len() != self.n || y.len() != self.m {
            return Err(QpError::Dimension("warm start"));
        }
        for i in 0..self.n {
            self.x[i] = x[i] / self.d[i];
        }
        for i in 0..self.m {
            self.y[i] = self.c * y[i] / self.e[i];
        }
        self.a.mul(&self.x, &mut self.z);
        Ok(())
    }

    /// The next solve starts from zero.
    pub fn cold_start(&mut self) {
        self.x.iter_mut().for_each(|v| *v = 0.0);
        self.z.iter_mut().for_each(|v| *v = 0.0);
        self.y.iter_mut().for_each(|v| *v = 0.0);
    }

    fn row_rho(&self, i: usize) -> f64 {
        let (l, u) = (self.l[i], self.u[i]);
        if l == f64::NEG_INFINITY && u == f64::INFINITY {
            RHO_MIN
        } else if (u - l) < EQ_TOL {
            (EQ_RHO_FACTOR * self.rho).min(RHO_MAX)
        } else {
            self.rho
        }
    }

    fn rho_pattern_changed(&self) -> bool {
        (0..self.m).any(|i| self.row_rho(i) != self.rho_vec[i])
    }

    /// The band of `P + sigma I + A' diag(w) A`, plus `extra` on the diagonal.
    fn kkt_band(&self, w: &[f64], diag: f64) -> Vec<f64> {
        let bw = self.band + 1;
        let mut k = vec![0.0; self.n * bw];
        let mut add = |i: usize, j: usize, v: f64| {
            // Lower half only: (i, j) with j <= i.
            if j <= i {
                k[i * bw + self.band + j - i] += v;
            }
        };
        for (i, r) in self.p.rows.iter().enumerate() {
            for &(j, v) in r {
                add(i, j, v);
            }
        }
        for i in 0..self.n {
            add(i, i, diag);
        }
        for (r, &wr) in self.a.rows.iter().zip(w) {
            if wr == 0.0 {
                continue;
            }
            for &(i, vi) in r {
                for &(j, vj) in r {
                    add(i, j, wr * vi * vj);
                }
            }
        }
        k
    }

    fn refactor(&mut self) -> Result<(), QpError> {
        self.rho_vec = (0..self.m).map(|i| self.row_rho(i)).collect();
        let k = self.kkt_band(&self.rho_vec, self.settings.sigma);
        self.factor = BandCholesky::factor(self.n, self.band, k)?;
        Ok(())
    }

    /// Unscaled residuals and the norms their tolerances scale with, of the
    /// scaled point (x, z, y): (prim, dual, prim_scale, dual_scale).
    fn residuals(&self, x: &[f64], z: &[f64], y: &[f64]) -> (f64, f64, f64, f64) {
        let (n, m) = (self.n, self.m);
        let mut ax = vec![0.0; m];
        self.a.mul(x, &mut ax);
        let mut px = vec![0.0; n];
        self.p.mul(x, &mut px);
        let mut aty = vec![0.0; n];
        self.a.mul_t(y, &mut aty);
        let ei = |v: &[f64]| (0..m).fold(0.0f64, |s, i| s.max((v[i] / self.e[i]).abs()));
        let di = |v: &[f64]| (0..n).fold(0.0f64, |s, i| s.max((v[i] / self.d[i]).abs())) / self.c;
        let r: Vec<f64> = (0..m).map(|i| ax[i] - z[i]).collect();
        let g: Vec<f64> = (0..n).map(|i| px[i] + self.q[i] + aty[i]).collect();
        (ei(&r), di(&g), ei(&ax).max(ei(z)), di(&px).max(di(&aty)).max(di(&self.q)))
    }

    /// rho from the ratio of the scaled residuals (OSQP's rule).
    fn adapt_rho(&mut self) -> Result<(), QpError> {
        let (n, m) = (self.n, self.m);
        let mut ax = vec![0.0; m];
        self.a.mul(&self.x, &mut ax);
        let mut px = vec![0.0; n];
        self.p.mul(&self.x, &mut px);
        let mut aty = vec![0.0; n];
        self.a.mul_t(&self.y, &mut aty);
        let prim = (0..m).fold(0.0f64, |s, i| s.max((ax[i] - self.z[i]).abs()));
        let dual = (0..n).fold(0.0f64, |s, i| s.max((px[i] + self.q[i] + aty[i]).abs()));
        let prim = prim / inf_norm(&ax).max(inf_norm(&self.z)).max(1e-30);
        let dual = dual / inf_norm(&px).max(inf_norm(&aty)).max(inf_norm(&self.q)).max(1e-30);
        let new = (self.rho * (prim / dual.max(1e-30)).sqrt()).clamp(RHO_MIN, RHO_MAX);
        if new > 5.0 * self.rho || new < 0.2 * self.rho {
            self.rho = new;
            self.refactor()?;
        }
        Ok(())
    }

    /// Solves from the current start; the iterate stays for the next solve.
    pub fn solve(&mut self) -> QpSolution {
        let (n, m, s) = (self.n, self.m, self.settings);
        let (mut xt, mut zt, mut rhs, mut tmp) = (vec![0.0; n], vec![0.0; m], vec![0.0; n], vec![0.0; m]);
        let mut dy = vec![0.0; m];
        let mut status = QpStatus::MaxIterations;
        let mut iterations = s.max_iter;
        for k in 1..=s.max_iter {
            // x~ = (P + sigma I + A' R A)^-1 (sigma x - q + A'(R z - y)).
            for i in 0..m {
                tmp[i] = self.rho_vec[i] * self.z[i] - self.y[i];
            }
            self.a.mul_t(&tmp, &mut rhs);
            for i in 0..n {
                rhs[i] += s.sigma * self.x[i] - self.q[i];
            }
            self.factor.solve(&mut rhs);
            xt.copy_from_slice(&rhs);
            self.a.mul(&xt, &mut zt);
            for i in 0..n {
                self.x[i] = s.alpha * xt[i] + (1.0 - s.alpha) * self.x[i];
            }
            for i in 0..m {
                let zr = s.alpha * zt[i] + (1.0 - s.alpha) * self.z[i];
                let z_new = (zr + self.y[i] / self.rho_vec[i]).clamp(self.l[i], self.u[i]);
                let y_new = self.y[i] + self.rho_vec[i] * (zr - z_new);
                dy[i] = y_new - self.y[i];
                self.y[i] = y_new;
                self.z[i] = z_new;
            }
            if k % s.check_interval.max(1) == 0 || k == s.max_iter {
                let (prim, dual, ps, ds) = self.residuals(&self.x, &self.z, &self.y);
                if prim <= s.eps_abs + s.eps_rel * ps && dual <= s.eps_abs + s.eps_rel * ds {
                    status = QpStatus::Solved;
                    iterations = k;
                    break;
                }
                if self.primal_infeasible(&dy) {
                    status = QpStatus::PrimalInfeasible;
                    iterations = k;
                    break;
                }
            }
            if s.adaptive_rho_interval > 0 && k % s.adaptive_rho_interval == 0 && self.adapt_rho().is_err() {
                break;
            }
        }
        let (mut x, mut y) = (self.x.clone(), self.y.clone());
        let (mut prim, mut dual, _, _) = self.residuals(&x, &self.z, &y);
        let mut polished = false;
        if s.polish
            && status == QpStatus::Solved
            && let Some((px, py, pp, pd)) = self.polish()
            && pp <= prim.max(1e-9)
            && pd <= dual.max(1e-9)
        {
            (x, y, prim, dual, polished) = (px, py, pp, pd, true);
        }
        QpSolution {
            status,
            x: (0..n).map(|i| self.d[i] * x[i]).collect(),
            y: (0..m).map(|i| self.e[i] * y[i] / self.c).collect(),
            iterations,
            polished,
            prim_res: prim,
            dual_res: dual,
        }
    }

    /// OSQP's certificate: the step of y is a ray A' dy = 0 with
    /// u' max(dy, 0) + l' min(dy, 0) < 0.
    fn primal_infeasible(&self, dy: &[f64]) -> bool {
        let norm = (0..self.m).fold(0.0f64, |s, i| s.max((self.e[i] * dy[i]).abs()));
        if norm < 1e-30 {
            return false;
        }
        let tol = self.settings.eps_prim_inf * norm;
        let mut atdy = vec![0.0; self.n];
        self.a.mul_t(dy, &mut atdy);
        if (0..self.n).fold(0.0f64, |s, i| s.max((atdy[i] / self.d[i]).abs())) > tol {
            return false;
        }
        let mut support = 0.0;
        for i in 0..self.m {
            if dy[i] > 0.0 {
                if self.u[i] == f64::INFINITY {
                    return false;
                }
                support += self.u[i] * dy[i];
            } else if dy[i] < 0.0 {
                if self.l[i] == f64::NEG_INFINITY {
                    return false;
                }
                support += self.l[i] * dy[i];
            }
        }
        support < -tol
    }

    /// The equality QP of the active set guessed from the iterate, solved in
    /// the regularised reduced form with refinement; `None` when its
    /// multipliers have the wrong sign (the guess was wrong).
    fn polish(&self) -> Option<(Vec<f64>, Vec<f64>, f64, f64)> {
        let (n, m) = (self.n, self.m);
        let active: Vec<Active> = (0..m)
            .map(|i| {
                if self.u[i] - self.l[i] < EQ_TOL || self.z[i] - self.l[i] < -self.y[i] {
                    Active::Lower
                } else if self.u[i] - self.z[i] < self.y[i] {
                    Active::Upper
                } else {
                    Active::Free
                }
            })
            .collect();
        let target: Vec<f64> = (0..m)
            .map(|i| match active[i] {
                Active::Lower => self.l[i],
                Active::Upper => self.u[i],
                Active::Free => 0.0,
            })
            .collect();
        let w: Vec<f64> = active.iter().map(|a| if *a == Active::Free { 0.0 } else { 1.0 / POLISH_DELTA }).collect();
        let factor = BandCholesky::factor(n, self.band, self.kkt_band(&w, POLISH_DELTA)).ok()?;
        // Refinement on the unregularised system [P A_act'; A_act 0].
        let (mut x, mut y) = (vec![0.0; n], vec![0.0; m]);
        let (mut ax, mut px, mut aty, mut r2) = (vec![0.0; m], vec![0.0; n], vec![0.0; n], vec![0.0; m]);
        for _ in 0..=POLISH_REFINE {
            self.a.mul(&x, &mut ax);
            self.p.mul(&x, &mut px);
            self.a.mul_t(&y, &mut aty);
            for i in 0..m {
                r2[i] = if active[i] == Active::Free { 0.0 } else { (target[i] - ax[i]) / POLISH_DELTA };
            }
            let mut rhs = vec![0.0; n];
            self.a.mul_t(&r2, &mut rhs);
            for i in 0..n {
                rhs[i] += -self.q[i] - px[i] - aty[i];
            }
            factor.solve(&mut rhs);
            let mut adx = vec![0.0; m];
            self.a.mul(&rhs, &mut adx);
            for i in 0..n {
                x[i] += rhs[i];
            }
            for i in 0..m {
                if active[i] != Active::Free {
                    y[i] += adx[i] / POLISH_DELTA - r2[i];
                }
            }
        }
        let tol = 1e-7 * inf_norm(&y).max(1.0);
        for i in 0..m {
            let bad = match active[i] {
                Active::Lower if self.u[i] - self.l[i] >= EQ_TOL => y[i] > tol,
                Active::Upper if self.u[i] - self.l[i] >= EQ_TOL => y[i] < -tol,
                _ => false,
            };
            if bad {
                return None;
            }
        }
        self.a.mul(&x, &mut ax);
        let z: Vec<f64> = (0..m).map(|i| ax[i].clamp(self.l[i], self.u[i])).collect();
        let (prim, dual, _, _) = self.residuals(&x, &z, &y);
        Some((x, y, prim, dual))
    }
}

/// Ruiz's factor for a norm: `1/sqrt(norm)`, bounded, 1 for an empty column.
fn scale_of(norm: f64) -> f64 {
    if norm < 1e-4 { 1.0 } else { (1.0 / norm.sqrt()).clamp(1e-4, 1e4) }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tight() -> QpSettings {
        QpSettings { eps_abs: 1e-8, eps_rel: 1e-8, ..QpSettings::default() }
    }

    /// min (x0 - 1)^2 + (x1 - 2)^2 s.t. x0 + x1 <= 1, 0 <= x <= 10: the
    /// projection of (1, 2) on the half-plane, (0, 1), with multiplier 2.
    fn projection() -> Qp {
        let p = [(0, 0, 2.0), (1, 1, 2.0)];
        let a = [(0, 0, 1.0), (0, 1, 1.0), (1, 0, 1.0), (2, 1, 1.0)];
        Qp::new(&QpData { n: 2, p: &p, q: &[-2.0, -4.0], a: &a, l: &[-1e30, 0.0, 0.0], u: &[1.0, 10.0, 10.0] }, tight())
            .unwrap()
    }

    #[test]
    fn a_projection_on_a_half_plane_lands_on_its_edge_with_the_kkt_multiplier() {
        let s = projection().solve();
        assert_eq!(s.status, QpStatus::Solved);
        assert!(s.polished);
        assert!((s.x[0] - 0.0).abs() < 1e-9 && (s.x[1] - 1.0).abs() < 1e-9, "{:?}", s.x);
        // Gradient (2 x - (2, 4)) = (-2, -2) is balanced by y0 (1, 1) and
        // the lower bound of x0 (y1 <= 0): y0 = 2 - ... both active at x0 = 0.
        let g0 = 2.0 * s.x[0] - 2.0 + s.y[0] + s.y[1];
        let g1 = 2.0 * s.x[1] - 4.0 + s.y[0] + s.y[2];
        assert!(g0.abs() < 1e-8 && g1.abs() < 1e-8, "stationarity {g0} {g1}");
        assert!(s.y[0] > 0.0, "the upper bound pushes down: {:?}", s.y);
    }

    #[test]
    fn without_polishing_the_admm_iterate_meets_the_tolerance_alone() {
        let mut qp = projection();
        qp.settings.polish = false;
        let s = qp.solve();
        assert_eq!(s.status, QpStatus::Solved);
        assert!(!s.polished);
        assert!((s.x[1] - 1.0).abs() < 1e-6 && s.x[0].abs() < 1e-6, "{:?}", s.x);
    }

    #[test]
    fn an_equality_is_held_and_the_unconstrained_minimum_is_exact() {
        // min x0^2 + x1^2 + x2^2 s.t. x0 + x1 + x2 = 3: (1, 1, 1).
        let p = [(0, 0, 2.0), (1, 1, 2.0), (2, 2, 2.0)];
        let a = [(0, 0, 1.0), (0, 1, 1.0), (0, 2, 1.0)];
        let s = Qp::new(&QpData { n: 3, p: &p, q: &[0.0; 3], a: &a, l: &[3.0], u: &[3.0] }, tight()).unwrap().solve();
        assert_eq!(s.status, QpStatus::Solved);
        for v in &s.x {
            assert!((v - 1.0).abs() < 1e-9, "{:?}", s.x);
        }
        assert!((s.y[0] + 2.0).abs() < 1e-8, "{:?}", s.y);
    }

    #[test]
    fn contradictory_bounds_are_reported_infeasible() {
        // x0 >= 1 and x0 <= 0 as two rows.
        let a = [(0, 0, 1.0), (1, 0, 1.0)];
        let mut qp =
            Qp::new(&QpData { n: 1, p: &[(0, 0, 1.0)], q: &[0.0], a: &a, l: &[1.0, -1e30], u: &[1e30, 0.0] }, tight())
                .unwrap();
        assert_eq!(qp.solve().status, QpStatus::PrimalInfeasible);
    }

    #[test]
    fn bad_problems_are_refused_with_what_is_wrong() {
        let a = [(0, 0, 1.0)];
        let one = QpData { n: 1, p: &[(0, 0, 1.0)], q: &[0.0], a: &a, l: &[0.0], u: &[1.0] };
        let refused = |d: QpData<'_>| Qp::new(&d, tight()).unwrap_err();
        assert_eq!(refused(QpData { l: &[1.0], u: &[0.0], ..one }), QpError::BadBounds);
        assert_eq!(refused(QpData { p: &[(0, 0, f64::NAN)], ..one }), QpError::BadEntry("P"));
        assert_eq!(refused(QpData { a: &[(0, 3, 1.0)], ..one }), QpError::BadEntry("A"));
        assert_eq!(refused(QpData { p: &[(0, 0, -1.0)], ..one }), QpError::NotPositiveDefinite);
        assert_eq!(refused(QpData { q: &[0.0, 1.0], ..one }), QpError::Dimension("q"));
        let mut qp = projection();
        assert_eq!(qp.update_bounds(&[0.0; 3], &[f64::NAN; 3]), Err(QpError::BadBounds));
        assert_eq!(qp.update_lin_cost(&[f64::INFINITY, 0.0]), Err(QpError::BadEntry("q")));
        // The refused updates left the problem as it was.
        assert!((qp.solve().x[1] - 1.0).abs() < 1e-9);
    }

    /// A chain x_{k+1} = x_k + u_k from x_0 = 5 to 0, |u| <= 1, ordered step by
    /// step: a band of half-width 2, and the minimum-effort plan is five unit
    /// steps down, then rest.
    fn chain(horizon: usize) -> Qp {
        let n = 2 * horizon; // [u_k, x_{k+1}] per step
        let mut p = Vec::new();
        let mut a = Vec::new();
        let (mut l, mut u) = (Vec::new(), Vec::new());
        for k in 0..horizon {
            p.push((2 * k, 2 * k, 0.01));
            p.push((2 * k + 1, 2 * k + 1, 1.0));
            // -x_{k+1} + x_k + u_k = 0 (x_0 = 5 in the bound).
            a.push((k, 2 * k + 1, -1.0));
            a.push((k, 2 * k, 1.0));
            if k > 0 {
                a.push((k, 2 * k - 1, 1.0));
            }
            let b = if k == 0 { -5.0 } else { 0.0 };
            l.push(b);
            u.push(b);
        }
        for k in 0..horizon {
            a.push((horizon + k, 2 * k, 1.0));
            l.push(-1.0);
            u.push(1.0);
        }
        let q = vec![0.0; n];
        let settings = QpSettings { eps_abs: 1e-6, eps_rel: 1e-6, ..QpSettings::default() };
        Qp::new(&QpData { n, p: &p, q: &q, a: &a, l: &l, u: &u }, settings).unwrap()
    }

    #[test]
    fn a_chain_ordered_step_by_step_is_factorised_as_a_narrow_band() {
        let mut qp = chain(12);
        assert_eq!(qp.bandwidth(), 2);
        let s = qp.solve();
        assert_eq!(s.status, QpStatus::Solved);
        // The state cost wants the fastest descent the bound allows.
        for k in 0..4 {
            assert!((s.x[2 * k] + 1.0).abs() < 1e-5, "u_{k} = {}", s.x[2 * k]);
        }
        assert!((s.x[2 * 4 + 1]).abs() < 0.05, "x_5 = {}", s.x[2 * 4 + 1]);
    }

    #[test]
    fn a_warm_start_at_the_solution_converges_at_the_first_check() {
        let mut qp = chain(12);
        let cold = qp.solve();
        qp.cold_start();
        let again = qp.solve();
        assert!(again.iterations > qp.settings.check_interval, "a cold start is a restart from zero");
        qp.warm_start(&cold.x, &cold.y).unwrap();
        let warm = qp.solve();
        assert_eq!(warm.status, QpStatus::Solved);
        assert!(warm.iterations < cold.iterations / 2, "warm {} cold {}", warm.iterations, cold.iterations);
        assert!(warm.iterations <= qp.settings.check_interval, "{}", warm.iterations);
    }

    #[test]
    fn the_band_factor_solves_as_a_dense_one_would() {
        // A tridiagonal SPD matrix, 2 on the diagonal, -1 beside it.
        let n = 6;
        let mut k = vec![0.0; n * 2];
        for i in 0..n {
            k[i * 2 + 1] = 2.0;
            if i > 0 {
                k[i * 2] = -1.0;
            }
        }
        let f = BandCholesky::factor(n, 1, k).unwrap();
        let mut r = vec![1.0; n];
        f.solve(&mut r);
        // Check K r = 1.
        for i in 0..n {
            let left = if i > 0 { r[i - 1] } else { 0.0 };
            let right = if i + 1 < n { r[i + 1] } else { 0.0 };
            assert!((2.0 * r[i] - left - right - 1.0).abs() < 1e-12);
        }
    }
}
