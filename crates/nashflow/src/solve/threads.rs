//! The solver's choice of threads: a system that can split one evaluation across rayon's
//! threads says how large its evaluations are ([`OdeSystem::work`]), and the integrators
//! evaluate it through [`Threaded`], split from [`SolverConfig::parallel_from`] on and in
//! the calling thread below it. The model states what can be split; when it pays is the
//! solver's configuration.

use super::{OdeSystem, Preconditioner, SolverConfig};

/// From this much work on ([`OdeSystem::work`]; for the closed loop, N²·m estimate
/// entries), one evaluation is split across threads by default (why this much:
/// `bench/README.md`).
pub const PARALLEL_WORK: usize = 1 << 15;

/// `system` as the integrators evaluate it: split across rayon's threads when its work
/// reaches the configuration's threshold, in the calling thread otherwise.
///
/// # Examples
///
/// ```
/// use nashflow::solve::{OdeSystem, SolverConfig, Threaded, Unpreconditioned};
///
/// struct Decay;
/// impl OdeSystem for Decay {
///     type Preconditioner = Unpreconditioned;
///     fn len(&self) -> usize { 1 }
///     fn rhs_into(&self, _: f64, y: &[f64], out: &mut [f64]) { out[0] = -y[0]; }
///     fn jvp_into(&self, _: f64, _: &[f64], v: &[f64], out: &mut [f64]) { out[0] = -v[0]; }
///     fn preconditioner(&self) -> Unpreconditioned { Unpreconditioned }
/// }
/// let threaded = Threaded::new(&Decay, &SolverConfig::default());
/// assert!(!threaded.splits()); // no work to split
/// let mut out = [0.0];
/// threaded.rhs_into(0.0, &[2.0], &mut out);
/// assert_eq!(out, [-2.0]);
/// ```
pub struct Threaded<'s, S: ?Sized> {
    system: &'s S,
    split: bool,
}

impl<S: ?Sized> Clone for Threaded<'_, S> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<S: ?Sized> Copy for Threaded<'_, S> {}

impl<'s, S: OdeSystem + ?Sized> Threaded<'s, S> {
    /// `system` evaluated as `config` says.
    pub fn new(system: &'s S, config: &SolverConfig) -> Self {
        let work = system.work();
        Threaded {
            system,
            split: work > 0 && work >= config.parallel_from,
        }
    }

    /// Whether its evaluations are split across threads.
    pub fn splits(&self) -> bool {
        self.split
    }

    /// The system itself.
    pub fn system(&self) -> &'s S {
        self.system
    }
}

impl<S: OdeSystem + ?Sized> OdeSystem for Threaded<'_, S> {
    type Preconditioner = Forwarded<S::Preconditioner>;

    fn len(&self) -> usize {
        self.system.len()
    }

    #[inline]
    fn rhs_into(&self, t: f64, y: &[f64], out: &mut [f64]) {
        match self.split {
            true => self.system.rhs_split_into(t, y, out),
            false => self.system.rhs_into(t, y, out),
        }
    }

    #[inline]
    fn jvp_into(&self, t: f64, y: &[f64], v: &[f64], out: &mut [f64]) {
        match self.split {
            true => self.system.jvp_split_into(t, y, v, out),
            false => self.system.jvp_into(t, y, v, out),
        }
    }

    fn preconditioner(&self) -> Self::Preconditioner {
        Forwarded(self.system.preconditioner())
    }
}

/// The system's own preconditioner, reading the system behind [`Threaded`].
pub struct Forwarded<P>(P);

impl<'s, S: OdeSystem + ?Sized> Preconditioner<Threaded<'s, S>> for Forwarded<S::Preconditioner> {
    fn prepare(&mut self, system: &Threaded<'s, S>, t: f64, y: &[f64], refresh: bool) {
        self.0.prepare(system.system, t, y, refresh);
    }

    fn apply(&mut self, system: &Threaded<'s, S>, c: f64, v: &mut [f64]) {
        self.0.apply(system.system, c, v);
    }
}
