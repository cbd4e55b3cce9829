//! diffsol's methods (`tsit45`, `bdf`, `esdirk34`, `tr_bdf2`) behind our [`Integrator`]
//! trait.
//!
//! The system reaches diffsol as a `&dyn` [`Field`] and the caller's body as a `&mut dyn
//! FnMut`, so that diffsol's solvers are compiled once, not once for every system type and
//! every caller: generic over both, they were most of the code of a crate that integrates
//! many systems (`bench/README.md`, "Build time"). The cost is one indirect call per
//! evaluation of the right-hand side or its Jacobian-vector product.

use super::{Integrator, Method, OdeSystem, SolveError, SolverConfig, SolverStats};
use diffsol::{
    FaerSparseLU, FaerSparseMat, NonLinearOp, OdeBuilder, OdeEquations, OdeSolverMethod,
    OdeSolverStopReason, Vector, VectorCommon,
};
use std::cell::Cell;
use std::marker::PhantomData;

/// What diffsol evaluates of a system: g(t, y) and (∂g/∂y)·v, without the preconditioner
/// (an object-safe view of [`OdeSystem`]).
pub(super) trait Field {
    /// The number of states.
    fn states(&self) -> usize;
    /// g(t, y) into `out`.
    fn rhs(&self, t: f64, y: &[f64], out: &mut [f64]);
    /// (∂g/∂y)(t, y)·v into `out`.
    fn jvp(&self, t: f64, y: &[f64], v: &[f64], out: &mut [f64]);
}

impl<S: OdeSystem + ?Sized> Field for S {
    fn states(&self) -> usize {
        self.len()
    }
    fn rhs(&self, t: f64, y: &[f64], out: &mut [f64]) {
        self.rhs_into(t, y, out);
    }
    fn jvp(&self, t: f64, y: &[f64], v: &[f64], out: &mut [f64]) {
        self.jvp_into(t, y, v, out);
    }
}

/// Builds diffsol's `config.method` for `system` from `y0` at t = 0 (first step `h0`, or
/// diffsol's estimate) and hands it to `body`, once, unless the set-up fails.
pub(super) fn run(
    system: &dyn Field,
    y0: &[f64],
    config: &SolverConfig,
    h0: Option<f64>,
    body: &mut dyn FnMut(&mut dyn Integrator),
) -> Result<(), SolveError> {
    let nstates = system.states();
    let rhs_count = Cell::new(0usize);
    let jvp_count = Cell::new(0usize);
    let setup = |e: diffsol::DiffsolError| SolveError::Setup {
        method: config.method,
        message: e.to_string(),
    };
    let builder = OdeBuilder::<FaerSparseMat<f64>>::new().t0(0.0);
    let builder = match h0 {
        Some(h) => builder.h0(h),
        None => builder,
    };
    let mut problem = builder
        .rtol(config.rtol)
        .atol(config.atol.iter().copied())
        .rhs_implicit(
            |y: &[f64], _p: &[f64], t: f64, out: &mut [f64]| {
                rhs_count.set(rhs_count.get() + 1);
                system.rhs(t, y, out);
            },
            |y: &[f64], _p: &[f64], t: f64, v: &[f64], out: &mut [f64]| {
                jvp_count.set(jvp_count.get() + 1);
                system.jvp(t, y, v, out);
            },
        )
        .init(
            |_p: &[f64], _t: f64, y: &mut [f64]| y.copy_from_slice(y0),
            nstates,
        )
        .build()
        .map_err(setup)?;
    problem.ode_options.max_number_timesteps = config.max_steps;
    let counters = Counters {
        rhs: &rhs_count,
        jvp: &jvp_count,
    };
    macro_rules! run {
        ($solver:expr) => {{
            let solver = $solver.map_err(setup)?;
            let mut integ = Diffsol {
                solver,
                method: config.method,
                counters,
                _eqn: PhantomData,
            };
            body(&mut integ);
            Ok(())
        }};
    }
    match config.method {
        Method::Tsit45 => run!(problem.tsit45()),
        Method::Bdf => run!(problem.bdf::<FaerSparseLU<f64>>()),
        Method::Esdirk34 => run!(problem.esdirk34::<FaerSparseLU<f64>>()),
        Method::TrBdf2 => run!(problem.tr_bdf2::<FaerSparseLU<f64>>()),
        Method::Dopri5 | Method::TrBdf2Krylov | Method::BdfKrylov => {
            unreachable!("with_integrator_from runs our own methods")
        }
    }
}

#[derive(Clone, Copy)]
struct Counters<'c> {
    rhs: &'c Cell<usize>,
    jvp: &'c Cell<usize>,
}

/// Any diffsol method behind our [`Integrator`] trait.
struct Diffsol<'a, 'c, Eqn, S> {
    solver: S,
    method: Method,
    counters: Counters<'c>,
    _eqn: PhantomData<&'a Eqn>,
}

impl<'a, 'c, Eqn, S> Integrator for Diffsol<'a, 'c, Eqn, S>
where
    Eqn: OdeEquations<T = f64, V = diffsol::FaerVec<f64>> + 'a,
    S: OdeSolverMethod<'a, Eqn>,
{
    fn method(&self) -> Method {
        self.method
    }

    fn t(&self) -> f64 {
        self.solver.state().t
    }

    fn state(&self) -> &[f64] {
        self.solver.state().y.inner().col_as_slice(0)
    }

    fn step(&mut self) -> Result<(), SolveError> {
        match self.solver.step() {
            Ok(OdeSolverStopReason::InternalTimestep | OdeSolverStopReason::TstopReached) => Ok(()),
            Ok(OdeSolverStopReason::RootFound(..)) => Ok(()),
            Err(diffsol::DiffsolError::OdeSolverError(
                diffsol::error::OdeSolverError::StepSizeTooSmall { time },
            )) => Err(SolveError::StepSizeTooSmall {
                method: self.method,
                t: time,
                h: self.solver.state().h,
            }),
            Err(diffsol::DiffsolError::OdeSolverError(
                diffsol::error::OdeSolverError::TooManyTimesteps { time, num_steps },
            )) => Err(SolveError::StepLimit {
                method: self.method,
                t: time,
                steps: num_steps,
            }),
            Err(e) => Err(SolveError::Step {
                method: self.method,
                t: self.t(),
                message: e.to_string(),
            }),
        }
    }

    fn set_stop_time(&mut self, t: f64) -> Result<(), SolveError> {
        self.solver.set_stop_time(t).map_err(|e| SolveError::Step {
            method: self.method,
            t: self.t(),
            message: e.to_string(),
        })
    }

    fn interpolate_into(&self, t: f64, out: &mut [f64]) -> Result<(), SolveError> {
        let y = self.solver.interpolate(t).map_err(|e| SolveError::Step {
            method: self.method,
            t,
            message: e.to_string(),
        })?;
        out.copy_from_slice(y.inner().col_as_slice(0));
        Ok(())
    }

    fn restart(&mut self, y: &[f64]) -> Result<(), SolveError> {
        let t = self.t();
        let rhs = self.solver.problem().eqn.rhs();
        let state = self.solver.state_mut();
        state.y.inner_mut().col_as_slice_mut(0).copy_from_slice(y);
        // dy seeds the first stage (explicit RK's FSAL) and BDF's difference table; marking
        // the state modified makes the next step reinitialise from (t, y, dy)
        rhs.call_inplace(state.y, t, state.dy);
        Ok(())
    }

    fn proposed_step(&self) -> f64 {
        self.solver.state().h
    }

    fn stats(&self) -> SolverStats {
        let s = self.solver.get_statistics();
        SolverStats {
            steps: s.number_of_steps,
            rejected_steps: s.number_of_error_test_failures + s.number_of_nonlinear_solver_fails,
            rhs_evaluations: self.counters.rhs.get(),
            jacobian_evaluations: s.number_of_linear_solver_setups,
            jvp_evaluations: self.counters.jvp.get(),
        }
    }
}
