//! Time integration: our own small [`Integrator`] trait over diffsol (pinned `=0.19.0`, used
//! nowhere else in the workspace) and over two integrators of our own that scale.
//!
//! Methods:
//! - `dopri5` (ours, module `dopri5`): explicit Dormand–Prince 5(4) with fused stage arithmetic;
//!   no Jacobian, nine state vectors: the default for non-stiff problems at every size;
//! - `bdf_krylov` (ours, module `bdf_krylov`): variable-order (1–5) NDF/BDF with matrix-free
//!   Newton–GMRES on the exact Jacobian-vector product, preconditioned by the system's
//!   [`OdeSystem::Preconditioner`] (for the closed loop, player and observer blocks solved
//!   exactly for the c their inverses were last formed for, and a Gauss–Seidel sweep of the
//!   estimator block): the default for stiff problems of
//!   [`KRYLOV_STATES`] states or more, where a sparse LU of the Jacobian already costs more
//!   than the Krylov iterations (every player's gradient reads all N of its estimates);
//! - `tr_bdf2_krylov` (ours, module `krylov`): L-stable TR-BDF2 on the same Newton–GMRES (order 2:
//!   more steps than `bdf_krylov` on long horizons, one-step so it restarts cheaply);
//! - diffsol's explicit Tsitouras 5(4) `tsit45`, and its stiff `bdf` (variable-order NDF/BDF),
//!   `esdirk34` and `tr_bdf2` (module `diffsol_methods`, which hands diffsol the system as a
//!   `&dyn`). diffsol detects the Jacobian's sparsity from the exact JVP once (one JVP per
//!   state, even for `tsit45`) and assembles a sparse Jacobian (faer sparse LU) by graph
//!   colouring: no finite differences. Best for small stiff problems.
//!
//! The integrator does not own the problem; it is created inside [`with_integrator`], which
//! scopes diffsol's borrowed problem.

mod adaptive;
mod bdf_krylov;
mod diffsol_methods;
mod dopri5;
mod gmres;
mod krylov;
mod newton_krylov;
pub(crate) mod stage;
mod threads;

pub use threads::{Forwarded, PARALLEL_WORK, Threaded};

use std::str::FromStr;

/// A first-order ODE system dy/dt = g(t, y) with an exact Jacobian-vector product: a pure
/// right-hand side. What the Krylov methods need beyond it, a preconditioner, the system
/// builds and the integrator owns.
pub trait OdeSystem {
    /// The system's preconditioner of I − c·J for the Krylov methods
    /// ([`Unpreconditioned`] for none).
    type Preconditioner: Preconditioner<Self>;

    /// The number of states.
    fn len(&self) -> usize;

    /// True when there are no states.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// g(t, y) into `out`.
    fn rhs_into(&self, t: f64, y: &[f64], out: &mut [f64]);

    /// (∂g/∂y)(t, y)·v into `out`.
    fn jvp_into(&self, t: f64, y: &[f64], v: &[f64], out: &mut [f64]);

    /// A fresh preconditioner, which the integrator owns for the run.
    fn preconditioner(&self) -> Self::Preconditioner;

    /// The size of one evaluation, for the solver's thread threshold
    /// ([`SolverConfig::parallel_from`]): a system that can split an evaluation across
    /// threads says how large it is (the closed loop: its N²·m estimate entries); 0, the
    /// default, for one that cannot.
    fn work(&self) -> usize {
        0
    }

    /// [`OdeSystem::rhs_into`] split across rayon's threads (by default in this thread);
    /// the integrators call it through [`Threaded`].
    fn rhs_split_into(&self, t: f64, y: &[f64], out: &mut [f64]) {
        self.rhs_into(t, y, out);
    }

    /// [`OdeSystem::jvp_into`] split across rayon's threads (by default in this thread).
    fn jvp_split_into(&self, t: f64, y: &[f64], v: &[f64], out: &mut [f64]) {
        self.jvp_into(t, y, v, out);
    }
}

/// An approximation of (I − c·J)⁻¹ for the Krylov methods, owned by the integrator and set
/// up from its system.
pub trait Preconditioner<S: ?Sized> {
    /// Reads what it needs of the Jacobian of `system` at (t, y) when `refresh` is set or
    /// nothing has been read yet, and keeps what it has otherwise (the solvers refresh every
    /// few steps and after a failed Newton iteration, as CVODE's preconditioner setup does).
    fn prepare(&mut self, system: &S, t: f64, y: &[f64], refresh: bool);

    /// Replaces v by an approximation of (I − c·J)⁻¹·v.
    fn apply(&mut self, system: &S, c: f64, v: &mut [f64]);
}

/// No preconditioning: v is left as it is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Unpreconditioned;

impl<S: ?Sized> Preconditioner<S> for Unpreconditioned {
    fn prepare(&mut self, _: &S, _: f64, _: &[f64], _: bool) {}
    fn apply(&mut self, _: &S, _: f64, _: &mut [f64]) {}
}

/// An integration method.
///
/// # Examples
///
/// ```
/// use nashflow::solve::Method;
///
/// let m: Method = "bdf_krylov".parse()?;
/// assert!(m.is_stiff() && m.name() == "bdf_krylov");
/// assert!("rk4".parse::<Method>().is_err());
/// # Ok::<(), String>(())
/// ```
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Method {
    /// Explicit Dormand–Prince 5(4), ours: fused stages, no Jacobian, any size.
    Dopri5,
    /// TR-BDF2 with matrix-free Newton–Krylov (GMRES), ours.
    TrBdf2Krylov,
    /// Variable-order NDF/BDF (1–5) with matrix-free Newton–Krylov (GMRES), ours: stiff
    /// problems at scale.
    BdfKrylov,
    /// Explicit Tsitouras 5(4) (diffsol), for non-stiff problems.
    Tsit45,
    /// Variable-order BDF (NDF), for stiff problems.
    Bdf,
    /// ESDIRK 3(4), L-stable, for moderately stiff problems.
    Esdirk34,
    /// TR-BDF2, for moderately stiff problems.
    TrBdf2,
}

impl Method {
    /// All methods.
    pub const ALL: [Method; 7] = [
        Method::Dopri5,
        Method::BdfKrylov,
        Method::TrBdf2Krylov,
        Method::Tsit45,
        Method::Bdf,
        Method::Esdirk34,
        Method::TrBdf2,
    ];

    /// The name used in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            Method::Dopri5 => "dopri5",
            Method::TrBdf2Krylov => "tr_bdf2_krylov",
            Method::BdfKrylov => "bdf_krylov",
            Method::Tsit45 => "tsit45",
            Method::Bdf => "bdf",
            Method::Esdirk34 => "esdirk34",
            Method::TrBdf2 => "tr_bdf2",
        }
    }

    /// Whether the method is implicit (uses the Jacobian).
    pub fn is_stiff(self) -> bool {
        !matches!(self, Method::Tsit45 | Method::Dopri5)
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Method::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| {
                format!("unknown solver `{s}`: expected auto, dopri5, bdf_krylov, tr_bdf2_krylov, tsit45, bdf, esdirk34 or tr_bdf2")
            })
    }
}

/// Tolerances and method of one integration.
#[derive(Clone, Debug, PartialEq)]
pub struct SolverConfig {
    /// The method.
    pub method: Method,
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance, one value for every state or one per state.
    pub atol: Vec<f64>,
    /// Cap on accepted steps; the run fails with a clear reason beyond it.
    pub max_steps: usize,
    /// Evaluations of at least this much work ([`OdeSystem::work`]) are split across
    /// rayon's threads ([`Threaded`]); `usize::MAX` keeps every evaluation in one thread.
    pub parallel_from: usize,
}

impl Default for SolverConfig {
    /// dopri5, rtol 1e-8, atol 1e-10 (the scenario file's defaults), at most 10⁷ steps,
    /// evaluations split across threads from [`PARALLEL_WORK`] on.
    fn default() -> Self {
        SolverConfig {
            method: Method::Dopri5,
            rtol: 1e-8,
            atol: vec![1e-10],
            max_steps: 10_000_000,
            parallel_from: PARALLEL_WORK,
        }
    }
}

/// Counters of one integration.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SolverStats {
    /// Accepted steps.
    pub steps: usize,
    /// Steps rejected by the error test or by a failed Newton iteration.
    pub rejected_steps: usize,
    /// Right-hand-side evaluations.
    pub rhs_evaluations: usize,
    /// Jacobian (and LU) setups of the stiff methods.
    pub jacobian_evaluations: usize,
    /// Jacobian-vector products (used to assemble the Jacobians).
    pub jvp_evaluations: usize,
}

/// An integration failure.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SolveError {
    /// diffsol refused to set the problem up.
    #[error("could not set up the {method} solver: {message}")]
    Setup {
        /// The method.
        method: Method,
        /// diffsol's message.
        message: String,
    },
    /// The step size collapsed.
    #[error("the {method} solver's step size collapsed to h = {h:e} at t = {t}")]
    StepSizeTooSmall {
        /// The method.
        method: Method,
        /// Time reached.
        t: f64,
        /// The last step size.
        h: f64,
    },
    /// The step cap (`simulation.max_steps`) was reached before the end.
    #[error("the {method} solver reached its cap of {steps} steps at t = {t}")]
    StepLimit {
        /// The method.
        method: Method,
        /// Time reached.
        t: f64,
        /// The cap.
        steps: usize,
    },
    /// A step failed otherwise.
    #[error("the {method} solver failed at t = {t}: {message}")]
    Step {
        /// The method.
        method: Method,
        /// Time reached.
        t: f64,
        /// diffsol's message.
        message: String,
    },
}

/// A stepping integrator, as the simulator drives it.
pub trait Integrator {
    /// The method.
    fn method(&self) -> Method;
    /// The current internal time.
    fn t(&self) -> f64;
    /// The current internal state.
    fn state(&self) -> &[f64];
    /// Takes one adaptive step, never past the stop time.
    fn step(&mut self) -> Result<(), SolveError>;
    /// Sets a time the next steps stop exactly at (must be after [`Integrator::t`]).
    fn set_stop_time(&mut self, t: f64) -> Result<(), SolveError>;
    /// The dense-output state at `t` within the last step, into `out`.
    fn interpolate_into(&self, t: f64, out: &mut [f64]) -> Result<(), SolveError>;
    /// The counters so far.
    fn stats(&self) -> SolverStats;
    /// The step size the method would try next.
    fn proposed_step(&self) -> f64;
    /// Continues from `y` at the current time, where the state and the system's right-hand
    /// side may jump (a hybrid system's event): the step history and the dense output are
    /// discarded (no interpolation across the jump), the proposed step size is kept, and the
    /// stop time stays set.
    fn restart(&mut self, y: &[f64]) -> Result<(), SolveError>;
}

/// Estimates the spectral radius of the Jacobian of `system` at `y` by 40 steps of power
/// iteration on the exact JVP from a fixed start vector (deterministic), threaded as by
/// default ([`PARALLEL_WORK`]).
pub fn spectral_radius_estimate<S: OdeSystem>(system: &S, y: &[f64]) -> f64 {
    let system = Threaded::new(system, &SolverConfig::default());
    let n = system.len();
    let mut v: Vec<f64> = (0..n)
        .map(|i| 1.0 + ((i * 7919) % 13) as f64 / 13.0)
        .collect();
    let mut w = vec![0.0; n];
    let norm = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt();
    let mut rho = 0.0;
    for _ in 0..40 {
        let nv = norm(&v);
        if nv == 0.0 || !nv.is_finite() {
            break;
        }
        v.iter_mut().for_each(|a| *a /= nv);
        system.jvp_into(0.0, y, &v, &mut w);
        rho = norm(&w);
        std::mem::swap(&mut v, &mut w);
    }
    rho
}

/// ρ·t_end above which `auto` treats a problem as stiff: BDF's steps are set by accuracy
/// alone, dopri5's by stability, and the crossover was measured on the ring family
/// (`bench/README.md`).
pub const STIFF_RHO_T: f64 = 4e3;

/// From this many states on, `auto` gives stiff problems `bdf_krylov` instead of `bdf`
/// (measured on the shipped scenarios: `bench/README.md`).
pub const KRYLOV_STATES: usize = 200;

/// `solver = "auto"`: an explicit method needs about ρ·t_end/3.3 steps for stability alone
/// (ρ the spectral radius of the Jacobian, 3.3 the real stability limit of dopri5); above
/// [`STIFF_RHO_T`]/3.3 ≈ 1200 such steps the problem counts as stiff and gets BDF (or
/// `bdf_krylov` from [`KRYLOV_STATES`] states on), else dopri5.
pub fn choose_method<S: OdeSystem>(system: &S, y0: &[f64], t_end: f64) -> Method {
    method_for(spectral_radius_estimate(system, y0), system.len(), t_end)
}

/// [`choose_method`] for a system of `states` states whose Jacobian has spectral radius
/// `rho`.
pub fn method_for(rho: f64, states: usize, t_end: f64) -> Method {
    if rho * t_end <= STIFF_RHO_T {
        Method::Dopri5
    } else if states >= KRYLOV_STATES {
        Method::BdfKrylov
    } else {
        Method::Bdf
    }
}

/// ρ·(time between events) up to which `auto` keeps an explicit method for a hybrid run
/// whatever the horizon: every event restarts the integrator, an implicit method then
/// climbs back from its first order at every event, and dopri5's ρ·spacing/3.3 steps per
/// event stay cheaper up to about this many (the crossover against `bdf` measured on
/// Example 2's output law with messages, at the default tolerances; at tighter ones dopri5
/// stays cheaper further: `bench/README.md`).
pub const EVENT_RHO_SPACING: f64 = 1000.0;

/// `auto` for a hybrid run whose events come every `spacing` (at least): dopri5 when
/// ρ·spacing ≤ [`EVENT_RHO_SPACING`], else as [`choose_method`].
pub fn choose_method_between_events<S: OdeSystem>(
    system: &S,
    y0: &[f64],
    t_end: f64,
    spacing: f64,
) -> Method {
    if spectral_radius_estimate(system, y0) * spacing.min(t_end) <= EVENT_RHO_SPACING {
        Method::Dopri5
    } else {
        choose_method(system, y0, t_end)
    }
}

/// Builds the integrator for `system` from `y0` at t = 0 and hands it to `body`; the
/// integrator evaluates `system` threaded as `config` says ([`Threaded`]).
pub fn with_integrator<S: OdeSystem, R>(
    system: &S,
    y0: &[f64],
    config: &SolverConfig,
    body: impl FnOnce(&mut dyn Integrator) -> R,
) -> Result<R, SolveError> {
    with_integrator_from(system, y0, config, None, body)
}

/// What an integrator keeps from one start to the next for a caller that restarts it at every
/// event ([`with_integrator_in`]): `dopri5`'s vectors (the other methods start afresh).
#[derive(Clone, Debug, Default)]
pub struct Workspace {
    dopri5: dopri5::Buffers,
}

/// [`with_integrator_from`] in `workspace`: a `dopri5` run takes its storage from it and gives
/// it back when `body` returns, so that restarting at every event allocates nothing.
///
/// # Errors
/// As [`with_integrator_from`].
pub fn with_integrator_in<S: OdeSystem, R>(
    system: &S,
    y0: &[f64],
    config: &SolverConfig,
    h0: Option<f64>,
    workspace: &mut Workspace,
    body: impl FnOnce(&mut dyn Integrator) -> R,
) -> Result<R, SolveError> {
    if config.method != Method::Dopri5 {
        return with_integrator_from(system, y0, config, h0, body);
    }
    let buffers = std::mem::take(&mut workspace.dopri5);
    let system = Threaded::new(system, config);
    let mut integ = dopri5::Dopri5::start_in(&system, y0, config, h0, buffers);
    let out = body(&mut integ);
    workspace.dopri5 = integ.into_stepper().into_buffers();
    Ok(out)
}

/// [`with_integrator`] with a first step `h0` (the method's own estimate if none): a run
/// that starts an integrator afresh at every event continues with the step size the last one
/// proposed ([`Integrator::proposed_step`]).
pub fn with_integrator_from<S: OdeSystem, R>(
    system: &S,
    y0: &[f64],
    config: &SolverConfig,
    h0: Option<f64>,
    body: impl FnOnce(&mut dyn Integrator) -> R,
) -> Result<R, SolveError> {
    let system = &Threaded::new(system, config);
    match config.method {
        Method::Dopri5 => return Ok(body(&mut dopri5::Dopri5::start(system, y0, config, h0))),
        Method::TrBdf2Krylov => {
            return Ok(body(&mut krylov::TrBdf2Krylov::start(
                system, y0, config, h0,
            )));
        }
        Method::BdfKrylov => {
            return Ok(body(&mut bdf_krylov::BdfKrylov::start(
                system, y0, config, h0,
            )));
        }
        _ => {}
    }
    let mut body = Some(body);
    let mut out = None;
    diffsol_methods::run(system, y0, config, h0, &mut |integ| {
        out = body.take().map(|body| body(integ));
    })?;
    Ok(out.expect("diffsol_methods::run hands its integrator to the body once when it succeeds"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;

    /// y' = A y with A = [[-1, 10], [-10, -1]] (decaying oscillation) plus a stiff mode -1000.
    pub(super) struct Linear;
    impl OdeSystem for Linear {
        type Preconditioner = Unpreconditioned;
        fn preconditioner(&self) -> Unpreconditioned {
            Unpreconditioned
        }
        fn len(&self) -> usize {
            3
        }
        fn rhs_into(&self, _t: f64, y: &[f64], out: &mut [f64]) {
            out[0] = -y[0] + 10.0 * y[1];
            out[1] = -10.0 * y[0] - y[1];
            out[2] = -1000.0 * (y[2] - y[0]);
        }
        fn jvp_into(&self, t: f64, _y: &[f64], v: &[f64], out: &mut [f64]) {
            self.rhs_into(t, v, out);
        }
    }

    #[test]
    fn a_reused_workspace_gives_the_same_run_as_a_fresh_start() {
        let config = SolverConfig {
            method: Method::Dopri5,
            ..SolverConfig::default()
        };
        let run = |y0: &[f64], workspace: Option<&mut Workspace>| {
            let body = |integ: &mut dyn Integrator| {
                integ.set_stop_time(0.5).unwrap();
                while integ.t() < 0.5 {
                    integ.step().unwrap();
                }
                (integ.state().to_vec(), integ.stats().steps)
            };
            match workspace {
                Some(w) => with_integrator_in(&Linear, y0, &config, Some(1e-3), w, body),
                None => with_integrator_from(&Linear, y0, &config, Some(1e-3), body),
            }
            .unwrap()
        };
        let mut workspace = Workspace::default();
        let first = run(&[1.0, 0.0, 0.5], Some(&mut workspace));
        // the second run starts in the first one's vectors, from another state
        let second = run(&[-2.0, 3.0, 0.0], Some(&mut workspace));
        assert_eq!(first, run(&[1.0, 0.0, 0.5], None));
        assert_eq!(second, run(&[-2.0, 3.0, 0.0], None));
        assert_ne!(first.0, second.0);
    }

    #[test]
    fn every_method_matches_the_closed_form() {
        for method in Method::ALL {
            let config = SolverConfig {
                method,
                rtol: 1e-8,
                atol: vec![1e-10],
                max_steps: 100_000,
                ..SolverConfig::default()
            };
            let (t_end, y) = with_integrator(&Linear, &[1.0, 0.0, 0.0], &config, |integ| {
                integ.set_stop_time(2.0).unwrap();
                while integ.t() < 2.0 {
                    integ.step().unwrap();
                }
                let s = integ.stats();
                assert!(s.steps > 0 && s.rhs_evaluations > 0);
                if method.is_stiff() {
                    assert!(
                        s.jacobian_evaluations + s.jvp_evaluations > 0,
                        "{method}: {s:?}"
                    );
                }
                (integ.t(), integ.state().to_vec())
            })
            .unwrap();
            assert_eq!(t_end, 2.0);
            let e = (-2.0f64).exp();
            let (y0, y1) = (e * (20.0f64).cos(), -e * (20.0f64).sin());
            let err = ((y[0] - y0).powi(2) + (y[1] - y1).powi(2)).sqrt();
            assert!(err < 1e-5, "{method}: error {err}");
        }
    }

    /// y' = −y + c, with c set from outside (a hybrid system's held input).
    struct Held(Cell<f64>);
    impl OdeSystem for Held {
        type Preconditioner = Unpreconditioned;
        fn preconditioner(&self) -> Unpreconditioned {
            Unpreconditioned
        }
        fn len(&self) -> usize {
            1
        }
        fn rhs_into(&self, _t: f64, y: &[f64], out: &mut [f64]) {
            out[0] = -y[0] + self.0.get();
        }
        fn jvp_into(&self, _t: f64, _y: &[f64], v: &[f64], out: &mut [f64]) {
            out[0] = -v[0];
        }
    }

    /// At t = 1 the input steps from 0 to 1 and the state jumps by 0.5: every method,
    /// restarted there, matches the closed form after the event.
    #[test]
    fn every_method_restarts_at_an_event() {
        for method in Method::ALL {
            let config = SolverConfig {
                method,
                rtol: 1e-9,
                atol: vec![1e-12],
                max_steps: 100_000,
                ..SolverConfig::default()
            };
            let system = Held(Cell::new(0.0));
            let y = with_integrator(&system, &[1.0], &config, |integ| {
                integ.set_stop_time(1.0).unwrap();
                while integ.t() < 1.0 {
                    integ.step().unwrap();
                }
                let before = integ.state()[0];
                assert!(
                    (before - (-1.0f64).exp()).abs() < 1e-7,
                    "{method}: {before}"
                );
                system.0.set(1.0);
                integ.restart(&[before + 0.5]).unwrap();
                let mut at = [0.0];
                integ.interpolate_into(1.0, &mut at).unwrap();
                assert_eq!(at[0], before + 0.5, "{method}");
                integ.set_stop_time(2.0).unwrap();
                integ.step().unwrap();
                // ours refuse to look back across the event (diffsol's BDF would extrapolate
                // its new history: the simulator never asks)
                let ours = matches!(
                    method,
                    Method::Dopri5 | Method::BdfKrylov | Method::TrBdf2Krylov
                );
                assert!(
                    !ours || integ.interpolate_into(0.999, &mut at).is_err(),
                    "{method}"
                );
                while integ.t() < 2.0 {
                    integ.step().unwrap();
                }
                integ.state()[0]
            })
            .unwrap();
            let y1 = (-1.0f64).exp() + 0.5;
            let exact = 1.0 + (y1 - 1.0) * (-1.0f64).exp();
            assert!((y - exact).abs() < 1e-7, "{method}: {y} vs {exact}");
        }
    }

    /// Our own methods: the global error follows the tolerance (their orders), the dense
    /// output matches the closed form inside a step, and the stop time is hit exactly.
    /// The non-stiff part of [`Linear`]: accuracy, not stability, sets the step.
    struct Oscillator;
    impl OdeSystem for Oscillator {
        type Preconditioner = Unpreconditioned;
        fn preconditioner(&self) -> Unpreconditioned {
            Unpreconditioned
        }
        fn len(&self) -> usize {
            2
        }
        fn rhs_into(&self, _t: f64, y: &[f64], out: &mut [f64]) {
            out[0] = -y[0] + 10.0 * y[1];
            out[1] = -10.0 * y[0] - y[1];
        }
        fn jvp_into(&self, t: f64, _y: &[f64], v: &[f64], out: &mut [f64]) {
            self.rhs_into(t, v, out);
        }
    }

    #[test]
    fn own_methods_converge_with_the_tolerance_and_interpolate() {
        for method in [Method::Dopri5, Method::TrBdf2Krylov, Method::BdfKrylov] {
            let mut errors = Vec::new();
            for rtol in [1e-5, 1e-7, 1e-9] {
                let config = SolverConfig {
                    method,
                    rtol,
                    atol: vec![rtol * 1e-2],
                    max_steps: 1_000_000,
                    ..SolverConfig::default()
                };
                let (err, interp_err, steps) =
                    with_integrator(&Oscillator, &[1.0, 0.0], &config, |integ| {
                        integ.set_stop_time(2.0).unwrap();
                        let mut interp_err: f64 = 0.0;
                        let mut out = [0.0; 2];
                        while integ.t() < 2.0 {
                            let t0 = integ.t();
                            integ.step().unwrap();
                            let tm = 0.5 * (t0 + integ.t());
                            integ.interpolate_into(tm, &mut out).unwrap();
                            let e = (-tm).exp();
                            interp_err = interp_err.max((out[0] - e * (10.0 * tm).cos()).abs());
                        }
                        assert_eq!(integ.t(), 2.0);
                        let y = integ.state();
                        let e = (-2.0f64).exp();
                        let err = (y[0] - e * (20.0f64).cos()).abs();
                        (err, interp_err, integ.stats().steps)
                    })
                    .unwrap();
                assert!(
                    interp_err < 100.0 * rtol.sqrt(),
                    "{method} {rtol}: {interp_err}"
                );
                errors.push((err, steps));
            }
            for w in errors.windows(2) {
                assert!(w[1].1 > w[0].1, "{method}: {errors:?}");
                // one-step methods: each 100× tighter tolerance lowers the error ≥ 20×
                if method != Method::BdfKrylov {
                    assert!(w[1].0 < w[0].0 / 20.0, "{method}: {errors:?}");
                }
            }
            // BDF's global error stays within a small multiple of rtol
            for ((err, _), rtol) in errors.iter().zip([1e-5, 1e-7, 1e-9]) {
                assert!(
                    method != Method::BdfKrylov || *err < 50.0 * rtol,
                    "{errors:?}"
                );
            }
            assert!(errors[2].0 < 1e-6, "{method}: {errors:?}");
        }
    }
}
