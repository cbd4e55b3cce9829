//! Formulas in scenario files: costs J_i and drifts f_i written as text, parsed once at load
//! time into a resolved tree, and evaluated without allocation over any number type of
//! `num-dual` (f64, `Dual64` for gradients and directional derivatives, `HyperDual64` for the
//! second derivatives the Jacobian of F needs). No derivative is ever written by hand.
//!
//! The language: numbers, `+ − * / ^`, parentheses, the functions sin, cos, tan, exp, log,
//! sqrt, abs, tanh (one argument), min, max, pow (two), and `sum(j, expr)` over all players
//! with a bound index j. Names depend on where the formula is (see [`compile`]).

pub mod compile;
pub mod parse;

use num_dual::DualNum;

/// Largest nesting of `sum(…)`.
pub const MAX_SUMS: usize = 8;

/// Which player a reference means.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Who {
    /// The formula's owner i.
    Owner,
    /// A literal player (0-based).
    Fixed(usize),
    /// The index bound by the `sum` at this nesting depth.
    Bound(usize),
}

/// One-argument functions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Func {
    /// sin.
    Sin,
    /// cos.
    Cos,
    /// tan.
    Tan,
    /// exp.
    Exp,
    /// natural log.
    Log,
    /// sqrt.
    Sqrt,
    /// abs.
    Abs,
    /// tanh.
    Tanh,
}

/// A resolved formula tree.
#[derive(Debug, Clone, PartialEq)]
pub enum Node {
    /// A constant.
    Const(f64),
    /// Component k of the decision of a player (games) — `x`, `x[k]`, `x_j[k]`.
    Decision(Who, usize),
    /// Component k of x^(l) of the owner (dynamics) — `x`, `x1[k]`, …
    State(usize, usize),
    /// Time t (dynamics).
    Time,
    /// Parameter `p` (index into the parameter table) of a player.
    Param(usize, Who),
    /// N.
    Players,
    /// 1-based index of a player (`i`, or a bound `j` used as a number).
    Index(Who),
    /// −a.
    Neg(Box<Node>),
    /// a + b.
    Add(Box<Node>, Box<Node>),
    /// a − b.
    Sub(Box<Node>, Box<Node>),
    /// a · b.
    Mul(Box<Node>, Box<Node>),
    /// a / b.
    Div(Box<Node>, Box<Node>),
    /// a^n with a constant integer n.
    PowI(Box<Node>, i32),
    /// a^b in general, as exp(b·ln a).
    Pow(Box<Node>, Box<Node>),
    /// f(a).
    Call(Func, Box<Node>),
    /// min(a, b) (by real part).
    Min(Box<Node>, Box<Node>),
    /// max(a, b) (by real part).
    Max(Box<Node>, Box<Node>),
    /// Σ over all players of the body, binding the index at this depth.
    Sum(usize, Box<Node>),
}

/// What a formula reads while it is evaluated.
pub trait Env<D> {
    /// Component k of player j's decision (games).
    fn decision(&self, player: usize, k: usize) -> D;
    /// Component k of x^(l) (dynamics).
    fn state(&self, level: usize, k: usize) -> D;
    /// t.
    fn time(&self) -> D;
}

/// Parameter values: one value for everyone, or one per player.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamValue {
    /// The same value for every player.
    Scalar(f64),
    /// Player i's value at index i.
    PerPlayer(Vec<f64>),
}

impl ParamValue {
    fn of(&self, player: usize) -> f64 {
        match self {
            ParamValue::Scalar(v) => *v,
            ParamValue::PerPlayer(v) => v[player],
        }
    }
}

/// Evaluation context fixed for a formula: the owner, N and the parameter table.
pub struct Frame<'a> {
    /// The owner (0-based).
    pub owner: usize,
    /// N.
    pub players: usize,
    /// Parameter values, indexed as compiled.
    pub params: &'a [ParamValue],
}

impl Node {
    /// Evaluates the tree; `bound` holds the indices of enclosing sums.
    pub fn eval<D: DualNum<Primitive = f64> + Copy, E: Env<D>>(
        &self,
        env: &E,
        frame: &Frame<'_>,
        bound: &mut [usize; MAX_SUMS],
    ) -> D {
        let who = |w: Who, bound: &[usize; MAX_SUMS]| match w {
            Who::Owner => frame.owner,
            Who::Fixed(j) => j,
            Who::Bound(d) => bound[d],
        };
        match self {
            Node::Const(c) => D::from(*c),
            Node::Decision(w, k) => env.decision(who(*w, bound), *k),
            Node::State(l, k) => env.state(*l, *k),
            Node::Time => env.time(),
            Node::Param(p, w) => D::from(frame.params[*p].of(who(*w, bound))),
            Node::Players => D::from(frame.players as f64),
            Node::Index(w) => D::from((who(*w, bound) + 1) as f64),
            Node::Neg(a) => -a.eval(env, frame, bound),
            Node::Add(a, b) => a.eval(env, frame, bound) + b.eval(env, frame, bound),
            Node::Sub(a, b) => a.eval(env, frame, bound) - b.eval(env, frame, bound),
            Node::Mul(a, b) => a.eval(env, frame, bound) * b.eval(env, frame, bound),
            Node::Div(a, b) => a.eval(env, frame, bound) / b.eval(env, frame, bound),
            Node::PowI(a, n) => a.eval(env, frame, bound).powi(*n),
            Node::Pow(a, b) => {
                let (a, b) = (a.eval(env, frame, bound), b.eval(env, frame, bound));
                (b * a.ln()).exp()
            }
            Node::Call(f, a) => {
                let a = a.eval(env, frame, bound);
                match f {
                    Func::Sin => a.sin(),
                    Func::Cos => a.cos(),
                    Func::Tan => a.tan(),
                    Func::Exp => a.exp(),
                    Func::Log => a.ln(),
                    Func::Sqrt => a.sqrt(),
                    Func::Abs => a.abs(),
                    Func::Tanh => a.tanh(),
                }
            }
            Node::Min(a, b) => {
                let (a, b) = (a.eval(env, frame, bound), b.eval(env, frame, bound));
                if b.re() < a.re() { b } else { a }
            }
            Node::Max(a, b) => {
                let (a, b) = (a.eval(env, frame, bound), b.eval(env, frame, bound));
                if b.re() > a.re() { b } else { a }
            }
            Node::Sum(depth, body) => {
                let mut total = D::from(0.0);
                for j in 0..frame.players {
                    bound[*depth] = j;
                    total += body.eval(env, frame, bound);
                }
                total
            }
        }
    }
}
