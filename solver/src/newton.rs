//! The active-set Newton step near a solution.
//!
//! The conic subproblem's Hessian carries the objective's curvature only
//! (the exact Lagrangian Hessian is indefinite at many solutions and cannot
//! be given to Clarabel), so the SQP converges linearly there. On the cones
//! the last subproblem held, the equality-constrained subproblem needs no
//! convexity of its own Hessian, only of the reduced one:
//!
//! ```text
//! [ W    Aᵀ ] [ d ]   [ −∇f ]       W = ∇²f + Σ λᵢ ∇²cᵢ + Σ μⱼ ∇²(‖vⱼ‖ − tⱼ),
//! [ A    0  ] [ ν ] = [ −r  ],      A = [J_E; ∇(‖vⱼ‖ − tⱼ)ᵀ],  r = [c_E; ‖vⱼ‖ − tⱼ],
//! ```
//!
//! with each held cone linearised and its curvature `μ (I − n nᵀ)/‖v‖`
//! (`n = v/‖v‖`) in `W`: the Newton step of the KKT conditions for that
//! active set, whose new multipliers `ν = (λ, μ)` come with it. Held
//! inequality rows `g ≤ 0` join `A` as equalities `g = 0` with their
//! multipliers in `μ`: what is held is a list of *items*, the inequality
//! rows first (`0..m_ineq`), then the cones (`m_ineq + c`).
//!
//! `W` is indefinite, and an `LDLᵀ` that does not pivot (QDLDL) meets zero
//! pivots on this matrix. The system is therefore solved in its
//! augmented-Lagrangian form, which has the same solution:
//!
//! ```text
//! [ W + ρAᵀA   Aᵀ  ] [ d ]   [ −∇f − ρAᵀr ]
//! [ A         −εI  ] [ ν ] = [ −r         ]      (ε = 1e-9, refined to ε = 0)
//! ```
//!
//! For `ρ` large enough `W + ρAᵀA` is positive definite exactly when `W` is
//! on the null space of `A` (Debreu's lemma), the matrix is then
//! quasi-definite and QDLDL factorises it stably in any order. The
//! factorisation is accepted only with `n` positive pivots and none
//! regularised (by Sylvester's law of inertia the reduced Hessian is then
//! positive definite: the step is a minimiser's, not a saddle's); else
//! `ρ` is raised a hundredfold, at most twice and only while the count of
//! regularised pivots at least halves (an indefinite reduced Hessian keeps
//! its count whatever `ρ` is), and then the step is refused. The
//! pattern spans every cone (a cone not held has zero coefficients and the
//! diagonal −1, so its multiplier is zero), so that one symbolic
//! factorisation (AMD) serves the whole solve. Why not a sparse LU with
//! partial pivoting: it needs a new symbolic factorisation whenever the
//! held set changes, and each numeric one costs several times this
//! quasi-definite LDLᵀ and its iterative refinement.
//!
//! The solve is refined on the unregularised matrix; where that refinement
//! diverges (an ill-conditioned matrix factorised without pivoting, its
//! factors accurate to 1e-3 only), GMRES preconditioned by the same
//! factors finishes it ([`crate::krylov`]).
//!
//! Where the held rows are linearly dependent the multipliers are not
//! unique; along a one-dimensional null space they are moved to the
//! nearest nonnegative ones (`nonnegative_along_null_direction`). A step
//! whose cone multipliers are still negative says the active set is wrong
//! and is not returned; the caller goes back to the conic subproblem.

use std::thread::JoinHandle;

use clarabel::algebra::CscMatrix;
use clarabel::qdldl::{QDLDLFactorisation, QDLDLSettingsBuilder};

use crate::krylov;
use crate::nlp::{ConeInstance, Evaluation, Nlp};
use crate::sparse::Pattern;
use crate::transcription::unit_random;

/// Dual regularisation `ε` of the factorised matrix (scaled units); the
/// solution is refined to the unregularised system.
const DUAL_REGULARISATION: f64 = 1e-9;
/// First augmented-Lagrangian weight `ρ` (scaled units).
const RHO_START: f64 = 1.0;
/// Factor on `ρ` after a factorisation without the inertia of a minimum.
const RHO_INCREASE: f64 = 100.0;
/// Factorisations tried per step, at most (`ρ`, `100ρ`, `10⁴ρ`).
const RHO_TRIES: usize = 3;
/// Iterative refinement: at most this many corrections …
const REFINE_MAX: usize = 10;
/// … until the residual is this small relative to the right-hand side …
const REFINE_TOL: f64 = 1e-14;
/// … and a solve left above this is refused.
const REFINE_ACCEPT: f64 = 1e-10;
/// GMRES after a refinement that does not reach [`REFINE_ACCEPT`]: the
/// Krylov basis per cycle and the cycles, at most.
const GMRES_RESTART: (usize, usize) = (40, 3);
/// Inverse iterations for the KKT matrix's null direction …
const NULL_ITERATIONS: usize = 3;
/// … whose primal part (`‖v‖∞ = 1`) must be below this (2e-6 on the
/// minimum-time problem, whose `A` has the singular value 1.6e-8).
const NULL_PRIMAL_TOL: f64 = 1e-4;

/// A Newton step and the multipliers it comes with.
pub(crate) struct NewtonStep {
    /// The step (scaled variables).
    pub(crate) d: Vec<f64>,
    /// Equality multipliers (`L = f + λᵀc`).
    pub(crate) lambda: Vec<f64>,
    /// The held items' multipliers (inequality rows, then cones), in the
    /// order of the `held` argument.
    pub(crate) mu: Vec<f64>,
}

/// Why no Newton step was returned.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum NewtonFailure {
    /// A held cone at its tip (no gradient).
    Unsupported,
    /// No `ρ` tried gave a factorisation with the inertia of a minimum (the
    /// reduced Hessian is not positive definite on this active set), or the
    /// result is not finite or not accurate.
    Indefinite,
    /// These positions of `held` got these negative multipliers: the
    /// active set holds rows or cones the solution does not.
    NegativeMultipliers(Vec<(usize, f64)>),
}

/// The augmented KKT pattern over all cones and its symbolic factorisation,
/// built from the first step's triplets (their order does not depend on
/// the held set).
struct Structure {
    /// Upper triangle of the `(n + m_eq + m_ineq + cones)²` matrix.
    pattern: Pattern,
    /// Stored position of each diagonal entry.
    diagonal: Vec<usize>,
    /// Every stored position (QDLDL's value updates take a list).
    positions: Vec<usize>,
    factor: QDLDLFactorisation<f64>,
}

/// Newton steps on one symbolic factorisation for the whole solve.
pub(crate) struct NewtonSolver {
    structure: Option<Structure>,
    /// The structure being built on another thread
    /// ([`NewtonSolver::prepare`]).
    pending: Option<JoinHandle<Result<Structure, NewtonFailure>>>,
    /// Positions in the Jacobian's values of each constraint row's entries.
    eq_rows: Option<Vec<Vec<usize>>>,
    rho: f64,
    /// The exact Hessian's values at the last `(y, λ)`: a step retried with
    /// fewer cones (negative multipliers) is at the same point.
    hessian: Option<(Vec<f64>, Vec<f64>, Vec<f64>)>,
    /// Scaled stationarity a move of the multipliers along a near-null
    /// direction may cost: half the SQP's KKT tolerance.
    stationarity_budget: f64,
}

impl NewtonSolver {
    /// Newton steps for an SQP with KKT tolerance `tolerance`.
    pub(crate) fn new(tolerance: f64) -> Self {
        Self {
            structure: None,
            pending: None,
            eq_rows: None,
            rho: RHO_START,
            hessian: None,
            stationarity_budget: 0.5 * tolerance,
        }
    }
}

/// The matrix's entries in a fixed order (the same for every call on one
/// transcription, whatever the held set): `base` values, and the `AᵀA`
/// entries `gram` (to be multiplied by `ρ`), on the same triplets. Without
/// a pattern (the first assembly) they are kept as triplets, to build it;
/// with one they are summed straight into its stored entries through its
/// map, in the same order (the same sums as [`Pattern::fill`], without
/// storing the triplets, of which the `AᵀA` products are most).
struct Triplets<'p> {
    /// The pattern's triplet-to-entry map, and the next triplet's index.
    map: Option<(&'p [usize], usize)>,
    /// Triplet rows and columns (only without a pattern).
    rows: Vec<usize>,
    cols: Vec<usize>,
    /// Per triplet without a pattern, per stored entry with one.
    base: Vec<f64>,
    gram: Vec<f64>,
    a_entries: Vec<(usize, usize, f64)>,
}

impl<'p> Triplets<'p> {
    /// Empty triplets, summed into `pattern`'s entries if there is one.
    fn new(pattern: Option<&'p Pattern>) -> Self {
        let nnz = pattern.map_or(0, Pattern::nnz);
        Self {
            map: pattern.map(|p| (p.map.as_slice(), 0)),
            rows: Vec::new(),
            cols: Vec::new(),
            base: vec![0.0; nnz],
            gram: vec![0.0; nnz],
            a_entries: Vec::new(),
        }
    }

    fn push(&mut self, r: usize, c: usize, base: f64, gram: f64) {
        match &mut self.map {
            Some((map, next)) => {
                let p = map[*next];
                *next += 1;
                self.base[p] += base;
                self.gram[p] += gram;
            }
            None => {
                let (r, c) = if r <= c { (r, c) } else { (c, r) };
                self.rows.push(r);
                self.cols.push(c);
                self.base.push(base);
                self.gram.push(gram);
            }
        }
    }

    /// One row `a` of `A` (entries `(column, value)`, duplicates allowed)
    /// at KKT row `row`: its `Aᵀ` block and its `aaᵀ` in `AᵀA`.
    fn constraint_row(&mut self, row: usize, a: &[(usize, f64)]) {
        for &(c, v) in a {
            self.push(c, row, v, 0.0);
            self.a_entries.push((c, row, v));
        }
        // Every ordered pair with the first column not after the second:
        // distinct columns once, a repeated column's cross terms twice.
        for &(c1, v1) in a {
            for &(c2, v2) in a {
                if c1 <= c2 {
                    self.push(c1, c2, 0.0, v1 * v2);
                }
            }
        }
    }
}

impl NewtonSolver {
    /// Start building the matrix's structure on another thread (once), for
    /// the transcription at `y` (evaluation `ev`): the pattern of one
    /// assembly (its order does not depend on the values or the held set),
    /// its ordering and its symbolic factorisation. Why: the first Newton
    /// step would wait for them, and the conic iterations before it leave
    /// the second core idle.
    pub(crate) fn prepare<P: Nlp>(&mut self, tr: &P, ev: &Evaluation, y: &[f64]) {
        let dims = tr.dims();
        if self.structure.is_some() || self.pending.is_some() {
            return;
        }
        let (n, m, m_ineq) = (dims.n, dims.m_eq, dims.m_ineq);
        let size = n + m + m_ineq + tr.cones().len();
        let (hess_rows, hess_cols) = tr.exact_hessian_pattern();
        let (hess_rows, hess_cols) = (hess_rows.to_vec(), hess_cols.to_vec());
        let cones = tr.cones().to_vec();
        let jac_cols = tr.jacobian_pattern().1.to_vec();
        let (constraints, jacobian) = (ev.constraints.clone(), ev.jacobian.clone());
        let y = y.to_vec();
        let eq_rows = self
            .eq_rows
            .get_or_insert_with(|| equality_rows(tr))
            .clone();
        self.pending = Some(std::thread::spawn(move || {
            let inputs = Inputs {
                n,
                m_eq: m,
                m_ineq,
                cones: &cones,
                hess_rows: &hess_rows,
                hess_cols: &hess_cols,
                jac_cols: &jac_cols,
                constraints: &constraints,
                jacobian: &jacobian,
            };
            let zeros = vec![0.0; hess_rows.len()];
            let (trip, _) = assemble(Triplets::new(None), &inputs, &y, &zeros, &[], &[], &eq_rows)?;
            Structure::new(Pattern::new(size, size, &trip.rows, &trip.cols), n)
        }));
    }

    /// The Newton step at `y` for the equality rows and the items `held`
    /// (ascending: inequality rows `0..m_ineq`, then cones `m_ineq + c`),
    /// with the multipliers `lambda` (constraint rows) of the last step in
    /// the Hessian and `mu` of the held items.
    pub(crate) fn step<P: Nlp>(
        &mut self,
        tr: &mut P,
        ev: &Evaluation,
        y: &[f64],
        lambda: &[f64],
        held: &[usize],
        mu: &[f64],
    ) -> Result<NewtonStep, NewtonFailure> {
        let dims = tr.dims();
        let (n, m, nc) = (dims.n, dims.m_eq, dims.m_ineq + tr.cones().len());
        let fresh = self
            .hessian
            .as_ref()
            .is_some_and(|(hy, hl, _)| hy.as_slice() == y && hl.as_slice() == lambda);
        if !fresh {
            self.hessian = Some((y.to_vec(), lambda.to_vec(), tr.exact_hessian(y, lambda)));
        }
        let hv = &self.hessian.as_ref().ok_or(NewtonFailure::Indefinite)?.2;
        let eq_rows = self.eq_rows.get_or_insert_with(|| equality_rows(tr));
        if self.structure.is_none()
            && let Some(handle) = self.pending.take()
        {
            self.structure = handle.join().ok().and_then(Result::ok);
        }
        let pattern = self.structure.as_ref().map(|st| &st.pattern);
        let inputs = Inputs::of(tr, ev);
        let (trip, b2) = assemble(Triplets::new(pattern), &inputs, y, hv, held, mu, eq_rows)?;
        let Triplets {
            rows,
            cols,
            base,
            gram,
            a_entries,
            ..
        } = trip;
        let (base, gram) = if self.structure.is_none() {
            let size = n + m + nc;
            let pattern = Pattern::new(size, size, &rows, &cols);
            let mut stored_base = vec![0.0; pattern.nnz()];
            let mut stored_gram = vec![0.0; pattern.nnz()];
            pattern.fill(&base, &mut stored_base);
            pattern.fill(&gram, &mut stored_gram);
            self.structure = Some(Structure::new(pattern, n)?);
            (stored_base, stored_gram)
        } else {
            (base, gram)
        };
        let st = self.structure.as_mut().ok_or(NewtonFailure::Indefinite)?;
        let shifted = shifted_rows(n, m, held, nc);
        let b1: Vec<f64> = ev.gradient.iter().map(|g| -g).collect();
        let system = System {
            base: &base,
            gram: &gram,
            shifted: &shifted,
            a_entries: &a_entries,
            b1: &b1,
            b2: &b2,
        };
        let (mut x, rho, values) =
            solve_augmented(st, &system, self.rho).ok_or(NewtonFailure::Indefinite)?;
        self.rho = rho;
        let held_rows: Vec<usize> = held.iter().map(|&c| n + m + c).collect();
        if held_rows.iter().any(|&r| x[r] < 0.0) {
            let rhs = augmented_rhs(n, &b1, &b2, &a_entries, rho);
            let budget = self.stationarity_budget;
            nonnegative_along_null_direction(st, &values, &held_rows, n, &rhs, budget, &mut x);
        }
        let mu_new: Vec<f64> = held_rows.iter().map(|&r| x[r]).collect();
        let negative: Vec<(usize, f64)> = mu_new
            .iter()
            .enumerate()
            .filter(|p| *p.1 < 0.0)
            .map(|(j, &m)| (j, m))
            .collect();
        if !negative.is_empty() {
            return Err(NewtonFailure::NegativeMultipliers(negative));
        }
        Ok(NewtonStep {
            d: x[..n].to_vec(),
            lambda: x[n..n + m].to_vec(),
            mu: mu_new,
        })
    }
}

/// Where the active set's rows are linearly dependent (the KKT matrix is
/// singular: LICQ fails), the multipliers are not unique, and the
/// regularised solve returns the ones of least norm, which may be negative
/// where nonnegative ones exist. If the null space is one direction `v`
/// (`Aᵀv = 0`, found by inverse iteration with the regularised factors,
/// which magnify it by `1/ε`), move `x` along it to the nonnegative
/// held-cone multipliers (rows `held_rows`) nearest to it, if there are any
/// and the move costs at most `budget` in stationarity. Why:
/// the planar minimum-time problem (`solver/tests/min_time_cone.rs`) holds
/// its 12 cones with 64 equalities on 85 variables with one dependency
/// (the smallest singular value of `A` is 1.6e-8); its least-norm cone
/// multipliers are negative on 8 of the 12 nodes, nonnegative ones exist.
fn nonnegative_along_null_direction(
    st: &mut Structure,
    values: &[f64],
    held_rows: &[usize],
    n: usize,
    rhs: &[f64],
    budget: f64,
    x: &mut [f64],
) {
    let size = st.pattern.ncols;
    // Inverse iteration from a fixed vector on the dual rows: each solve
    // magnifies the null direction by 1/ε over the others.
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut v: Vec<f64> = (0..size)
        .map(|i| if i < n { 0.0 } else { probe(&mut state) })
        .collect();
    for _ in 0..NULL_ITERATIONS {
        st.factor.solve(&mut v);
        let scale = max_abs(&v);
        if !scale.is_finite() || scale == 0.0 {
            return;
        }
        v.iter_mut().for_each(|a| *a /= scale);
    }
    // A null direction has no primal part (the reduced Hessian is
    // positive definite); a near-null one (`A` nearly rank-deficient) a
    // small one.
    let primal = max_abs(&v[..n]);
    if primal > NULL_PRIMAL_TOL {
        return;
    }
    // The interval of t with x_r + t v_r ≥ 0 on every held row.
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    for &r in held_rows {
        if v[r] > 0.0 {
            lo = lo.max(-x[r] / v[r]);
        } else if v[r] < 0.0 {
            hi = hi.min(-x[r] / v[r]);
        } else if x[r] < 0.0 {
            return;
        }
    }
    if lo > hi {
        return;
    }
    let t = if lo > 0.0 { lo } else { hi.min(0.0) };
    // The multipliers only (the step itself is unique), and only if the
    // move costs at most `budget` in stationarity (the primal rows'
    // residual, scaled as the SQP's convergence test scales it) and
    // nothing in the constraint rows: along a direction that is only
    // nearly null the multipliers' sign is bought with stationarity, and
    // the iteration would stall on steps of rounding size.
    let mut moved = x.to_vec();
    moved[n..]
        .iter_mut()
        .zip(&v[n..])
        .for_each(|(a, b)| *a += t * b);
    let mut residual = vec![0.0; size];
    symmetric_residual(&st.pattern, values, &moved, rhs, &mut residual);
    let scale = max_abs(rhs).max(f64::MIN_POSITIVE);
    let multiplier_scale = max_abs(&moved[n..]).max(100.0) / 100.0;
    let stationarity = max_abs(&residual[..n]) / multiplier_scale;
    let feasibility = max_abs(&residual[n..]);
    if stationarity <= budget && feasibility <= REFINE_ACCEPT * scale {
        x.copy_from_slice(&moved);
    }
}

/// Deterministic pseudo-random numbers in ±[0.5, 1].
fn probe(state: &mut u64) -> f64 {
    let u = unit_random(state);
    if u < 0.5 { -0.5 - u } else { u }
}

/// Rows whose diagonal carries `−ε`: the equality rows and the held items
/// (an item not held has the exact diagonal −1).
fn shifted_rows(n: usize, m: usize, held: &[usize], items: usize) -> Vec<bool> {
    let mut shifted = vec![false; n + m + items];
    shifted[n..n + m].iter_mut().for_each(|s| *s = true);
    for &c in held {
        shifted[n + m + c] = true;
    }
    shifted
}

/// Positions in the Jacobian's values of each constraint row's entries
/// (equalities, then inequalities).
fn equality_rows<P: Nlp>(tr: &P) -> Vec<Vec<usize>> {
    let mut eq_rows = vec![Vec::new(); tr.dims().rows()];
    for (k, &r) in tr.jacobian_pattern().0.iter().enumerate() {
        eq_rows[r].push(k);
    }
    eq_rows
}

impl Structure {
    /// The symbolic factorisation (AMD) of an upper-triangle pattern that
    /// holds every diagonal entry, the first `n` rows primal (positive
    /// pivots expected), the others dual (negative).
    fn new(pattern: Pattern, n: usize) -> Result<Self, NewtonFailure> {
        let size = pattern.ncols;
        // Pattern's columns hold sorted, distinct rows of the upper
        // triangle, and every diagonal entry is pushed: each column ends
        // at it.
        let diagonal: Vec<usize> = (0..size).map(|c| pattern.colptr[c + 1] - 1).collect();
        if diagonal
            .iter()
            .enumerate()
            .any(|(c, &k)| pattern.rowval.get(k) != Some(&c))
        {
            return Err(NewtonFailure::Indefinite);
        }
        let factor = quasi_definite_factor(&pattern, n).ok_or(NewtonFailure::Indefinite)?;
        Ok(Self {
            positions: (0..pattern.nnz()).collect(),
            pattern,
            diagonal,
            factor,
        })
    }
}

/// The symbolic QDLDL factorisation (AMD) of an upper-triangle pattern
/// whose first `n` pivots are expected positive and the others negative
/// (a quasi-definite matrix); `None` if QDLDL refuses the pattern.
pub(crate) fn quasi_definite_factor(
    pattern: &Pattern,
    n: usize,
) -> Option<QDLDLFactorisation<f64>> {
    let size = pattern.ncols;
    let matrix = CscMatrix::new(
        size,
        size,
        pattern.colptr.clone(),
        pattern.rowval.clone(),
        vec![1.0; pattern.nnz()],
    );
    let signs: Vec<i8> = (0..size).map(|i| if i < n { 1 } else { -1 }).collect();
    let settings = QDLDLSettingsBuilder::default()
        .logical(true)
        .Dsigns(signs)
        .build()
        .ok()?;
    QDLDLFactorisation::new(&matrix, Some(settings)).ok()
}

/// One augmented system: stored values `base + ρ gram` on the structure's
/// pattern (upper triangle, unregularised), the rows whose diagonal gets
/// `−ε` in the factorisation, the rows of `A` as `(column, KKT row, value)`,
/// and the right-hand side `(b₁, b₂)` of the unaugmented system.
struct System<'a> {
    base: &'a [f64],
    gram: &'a [f64],
    shifted: &'a [bool],
    a_entries: &'a [(usize, usize, f64)],
    b1: &'a [f64],
    b2: &'a [f64],
}

/// Solve `system` for `ρ = rho, 100 rho, 10⁴ rho` until a factorisation has
/// the inertia of a minimum (`n = b₁.len()` positive pivots, none
/// regularised) and the refined solution is accurate: the solution, its
/// `ρ` and the stored values it factorised; `None` if no `ρ` did.
fn solve_augmented(
    st: &mut Structure,
    system: &System<'_>,
    rho: f64,
) -> Option<(Vec<f64>, f64, Vec<f64>)> {
    let n = system.b1.len();
    let mut rho = rho;
    let mut last_regularised = usize::MAX;
    for _ in 0..RHO_TRIES {
        let values: Vec<f64> = system
            .base
            .iter()
            .zip(system.gram)
            .map(|(b, g)| b + rho * g)
            .collect();
        let mut regularised = values.clone();
        for (i, &s) in system.shifted.iter().enumerate() {
            if s {
                regularised[st.diagonal[i]] -= DUAL_REGULARISATION;
            }
        }
        st.factor.update_values(&st.positions, &regularised);
        let minimum = st.factor.refactor().is_ok()
            && st.factor.regularize_count() == 0
            && st.factor.positive_inertia() == n;
        if minimum {
            let rhs = augmented_rhs(n, system.b1, system.b2, system.a_entries, rho);
            let refinement = (REFINE_MAX + 1, REFINE_ACCEPT);
            if let Some(x) = refined_solve(&mut st.factor, (&st.pattern, &values), rhs, refinement)
            {
                return Some((x, rho, values));
            }
        }
        // A larger ρ removes wrong-signed pivots that come from `W + ρAᵀA`
        // not being definite yet; those from an indefinite reduced Hessian
        // stay whatever ρ is. Stop unless the count at least halved: each
        // try costs a factorisation, dense on long segments.
        let count = st.factor.regularize_count();
        if count > 0 && 2 * count > last_regularised {
            return None;
        }
        last_regularised = count;
        rho *= RHO_INCREASE;
    }
    None
}

/// `(b₁ + ρ Aᵀ b₂, b₂)`.
fn augmented_rhs(
    n: usize,
    b1: &[f64],
    b2: &[f64],
    a_entries: &[(usize, usize, f64)],
    rho: f64,
) -> Vec<f64> {
    let mut rhs = b1.to_vec();
    for &(c, row, a) in a_entries {
        rhs[c] += rho * a * b2[row - n];
    }
    rhs.extend_from_slice(b2);
    rhs
}

/// Solve with the factors, refined on the unregularised matrix (`values`,
/// upper triangle on `pattern`) in at most `passes` residual evaluations
/// (to [`REFINE_TOL`]), then GMRES preconditioned by the factors where the
/// best iterate is above `accept` (relative); `None` unless finite and
/// accurate to `accept`.
pub(crate) fn refined_solve(
    factor: &mut QDLDLFactorisation<f64>,
    (pattern, values): (&Pattern, &[f64]),
    rhs: Vec<f64>,
    (passes, accept): (usize, f64),
) -> Option<Vec<f64>> {
    let scale = max_abs(&rhs).max(f64::MIN_POSITIVE);
    let mut x = rhs.clone();
    factor.solve(&mut x);
    let mut residual = vec![0.0; x.len()];
    let mut best = (f64::INFINITY, x.clone());
    for _ in 0..passes {
        symmetric_residual(pattern, values, &x, &rhs, &mut residual);
        let err = max_abs(&residual);
        if !err.is_finite() {
            break;
        }
        if err < best.0 {
            best = (err, x.clone());
        }
        if err <= REFINE_TOL * scale {
            return Some(x);
        }
        if err > 10.0 * best.0 {
            // Diverging: the factors are too far from the matrix.
            break;
        }
        factor.solve(&mut residual);
        x.iter_mut().zip(&residual).for_each(|(a, e)| *a += e);
    }
    if best.0 <= accept * scale {
        return Some(best.1);
    }
    // GMRES with the factors as preconditioner, from the best iterate.
    let apply = |v: &[f64], out: &mut [f64]| symmetric_product(pattern, values, v, out);
    krylov::gmres(
        apply,
        |v| factor.solve(v),
        &rhs,
        best.1,
        GMRES_RESTART,
        accept * scale,
    )
}

/// `max |vᵢ|`, NaN if any entry is NaN.
fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(
        0.0f64,
        |a, x| if x.is_nan() { f64::NAN } else { a.max(x.abs()) },
    )
}

/// `out = b − M x` for the symmetric `M` stored as its upper triangle.
fn symmetric_residual(pattern: &Pattern, values: &[f64], x: &[f64], b: &[f64], out: &mut [f64]) {
    out.copy_from_slice(b);
    accumulate_product(pattern, values, x, -1.0, out);
}

/// `out = M x` for the symmetric `M` stored as its upper triangle.
fn symmetric_product(pattern: &Pattern, values: &[f64], x: &[f64], out: &mut [f64]) {
    out.fill(0.0);
    accumulate_product(pattern, values, x, 1.0, out);
}

/// `out += sign · M x` (`sign` ±1): each column's entries scatter into
/// `out` and gather, for the mirrored lower triangle, into one sum added to
/// `out[c]` (one pass over the column, no repeated store to `out[c]`).
fn accumulate_product(pattern: &Pattern, values: &[f64], x: &[f64], sign: f64, out: &mut [f64]) {
    for c in 0..pattern.ncols {
        let (lo, hi) = (pattern.colptr[c], pattern.colptr[c + 1]);
        let xc = sign * x[c];
        let mut gathered = 0.0;
        for (&r, &v) in pattern.rowval[lo..hi].iter().zip(&values[lo..hi]) {
            out[r] += v * xc;
            if r != c {
                gathered += v * x[r];
            }
        }
        out[c] += sign * gathered;
    }
}

/// What the assembly reads from the transcription and its evaluation.
struct Inputs<'a> {
    n: usize,
    m_eq: usize,
    m_ineq: usize,
    cones: &'a [ConeInstance],
    /// The exact Hessian's triplets.
    hess_rows: &'a [usize],
    hess_cols: &'a [usize],
    jac_cols: &'a [usize],
    /// Constraint values and Jacobian values at the point.
    constraints: &'a [f64],
    jacobian: &'a [f64],
}

impl<'a> Inputs<'a> {
    fn of<P: Nlp>(tr: &'a P, ev: &'a Evaluation) -> Self {
        let (hess_rows, hess_cols) = tr.exact_hessian_pattern();
        let dims = tr.dims();
        Self {
            n: dims.n,
            m_eq: dims.m_eq,
            m_ineq: dims.m_ineq,
            cones: tr.cones(),
            hess_rows,
            hess_cols,
            jac_cols: tr.jacobian_pattern().1,
            constraints: &ev.constraints,
            jacobian: &ev.jacobian,
        }
    }
}

/// The matrix's entries, into `trip`, for the exact Hessian's values
/// `hessian` and the held items `held` (ascending: inequality rows, then
/// cones) with multipliers `mu`, and `b₂ = −(c_E, g on held rows, ‖v‖ − t
/// on held cones, 0 on others)`. An item not held has its entries at zero
/// (the same triplets whatever is held) and the diagonal −1.
#[allow(clippy::too_many_arguments)]
fn assemble<'p>(
    mut trip: Triplets<'p>,
    tr: &Inputs<'_>,
    y: &[f64],
    hessian: &[f64],
    held: &[usize],
    mu: &[f64],
    rows: &[Vec<usize>],
) -> Result<(Triplets<'p>, Vec<f64>), NewtonFailure> {
    let (n, m, mi) = (tr.n, tr.m_eq, tr.m_ineq);
    let items = mi + tr.cones.len();
    for ((&r, &c), &v) in tr.hess_rows.iter().zip(tr.hess_cols).zip(hessian) {
        trip.push(r, c, v, 0.0);
    }
    let mut mu_of = vec![None; items];
    for (&c, &m_c) in held.iter().zip(mu) {
        mu_of[c] = Some(m_c);
    }
    let mut b2: Vec<f64> = tr.constraints[..m].iter().map(|c| -c).collect();
    b2.resize(m + items, 0.0);
    let mut row: Vec<(usize, f64)> = Vec::new();
    for (r, ks) in rows.iter().enumerate() {
        let on = if r < m || mu_of[r - m].is_some() {
            1.0
        } else {
            0.0
        };
        row.clear();
        row.extend(ks.iter().map(|&k| (tr.jac_cols[k], on * tr.jacobian[k])));
        trip.constraint_row(n + r, &row);
        if r >= m && on > 0.0 {
            b2[r] = -tr.constraints[r];
        }
    }
    for (c, inst) in tr.cones.iter().enumerate() {
        let item = mi + c;
        let (cv, norm) = inst.values(y);
        let at_tip = norm <= f64::EPSILON * cv[0].abs().max(1.0);
        let held_mu = mu_of[item];
        if held_mu.is_some() && at_tip {
            return Err(NewtonFailure::Unsupported);
        }
        // Gradient of ‖v‖ − t: Σ nᵢ aᵢ − a₀ (zero for a cone not held), and
        // the curvature (zeros for a cone not held: the same entries).
        let nv: Vec<f64> = match held_mu {
            Some(_) => cv[1..].iter().map(|v| v / norm).collect(),
            None => vec![0.0; cv.len() - 1],
        };
        let on = if held_mu.is_some() { 1.0 } else { 0.0 };
        row.clear();
        row.extend(inst.rows[0].iter().map(|&(col, a)| (col, -on * a)));
        for (i, ai) in inst.rows[1..].iter().enumerate() {
            row.extend(ai.iter().map(|&(col, a)| (col, nv[i] * a)));
        }
        trip.constraint_row(n + m + item, &row);
        // Both orders are visited: one triangle each.
        inst.curvature(y, held_mu.unwrap_or(0.0), |c1, c2, v| {
            if c1 <= c2 {
                trip.push(c1, c2, v, 0.0);
            }
        });
        if held_mu.is_some() {
            b2[m + item] = -(norm - cv[0]);
        }
    }
    for i in 0..n + m + items {
        let unheld = i >= n + m && mu_of[i - n - m].is_none();
        trip.push(i, i, if unheld { -1.0 } else { 0.0 }, 0.0);
    }
    Ok((trip, b2))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The augmented solve of `[W aᵀ; a 0] x = b` for `W = diag(w₁, w₂)`,
    /// `a = (0, 1)`: the structure, then the solution (or `None`) and `ρ`.
    fn solve_2x2(w: [f64; 2], b: [f64; 3]) -> Option<(Vec<f64>, f64)> {
        // Upper triangle: W's diagonal, a's entry (1, 2), the dual diagonal.
        let rows = [0, 1, 1, 2];
        let cols = [0, 1, 2, 2];
        let pattern = Pattern::new(3, 3, &rows, &cols);
        let mut st = Structure::new(pattern, 2).ok()?;
        let a_entries = [(1, 2, 1.0)];
        let mut tri = Triplets::new(None);
        tri.push(0, 0, w[0], 0.0);
        tri.push(1, 1, w[1], 1.0); // aᵀa
        tri.push(1, 2, 1.0, 0.0);
        tri.push(2, 2, 0.0, 0.0);
        let mut base = vec![0.0; st.pattern.nnz()];
        let mut gram = vec![0.0; st.pattern.nnz()];
        st.pattern.fill(&tri.base, &mut base);
        st.pattern.fill(&tri.gram, &mut gram);
        let system = System {
            base: &base,
            gram: &gram,
            shifted: &[false, false, true],
            a_entries: &a_entries,
            b1: &b[..2],
            b2: &b[2..],
        };
        solve_augmented(&mut st, &system, RHO_START).map(|(x, rho, _)| (x, rho))
    }

    #[test]
    fn indefinite_w_positive_on_the_null_space_is_solved_exactly() {
        // W = diag(2, −1): indefinite, but 2 > 0 on a's null space x₂ = 0.
        // Exact solution of 2x₁ = 3, −x₂ + ν = 1, x₂ = 0.5: (1.5, 0.5, 1.5).
        let (x, rho) = solve_2x2([2.0, -1.0], [3.0, 1.0, 0.5]).expect("a minimum's inertia");
        for (got, want) in x.iter().zip([1.5, 0.5, 1.5]) {
            assert!((got - want).abs() <= 1e-13, "{x:?}");
        }
        // ρ = 1 leaves W + ρaᵀa = diag(2, 0) singular: it must have been raised.
        assert!(rho > RHO_START, "{rho}");
    }

    #[test]
    fn negative_curvature_on_the_null_space_is_refused() {
        // W = diag(−2, 1): the reduced Hessian is −2, a saddle of the
        // equality-constrained model, which no ρ makes a minimum.
        assert!(solve_2x2([-2.0, 1.0], [3.0, 1.0, 0.5]).is_none());
    }
}
