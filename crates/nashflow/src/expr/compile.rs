//! Name resolution: from the syntax tree to a [`Node`] tree, collecting every error with its
//! span (all errors of a formula are reported together).
//!
//! Names in a **cost** (game) formula: `x` / `x[k]` the owner's decision, `x_j` / `x_j[k]`
//! player j's decision (j a literal 1-based index or the variable bound by an enclosing
//! `sum(j, …)`), `N`, `i` (the owner, 1-based), a bound variable `j` itself (as a number), and the
//! parameters: `a` is the owner's value of a per-player parameter, `a_j` player j's.
//!
//! Names in a **drift** (dynamics) formula: `x`, `x1` … `x{n−1}` (`[k]` per component), `t`,
//! the parameters and the unknowns (per-player values resolve to the owning player).
//! Components are 1-based; a vector used without `[k]` when m > 1 is an error.

use super::parse::{Ast, AstKind, SyntaxError, parse};
use super::{Func, MAX_SUMS, Node, Who};
use std::ops::Range;

/// Where a formula lives, which fixes the names it may use.
#[derive(Debug, Clone, PartialEq)]
pub enum Context {
    /// A cost J_i of a game with `players` players and decisions in R^`dim`.
    Cost {
        /// N.
        players: usize,
        /// m.
        dim: usize,
    },
    /// A drift f_i of dynamics of order `order` in R^`dim`.
    Drift {
        /// N.
        players: usize,
        /// m.
        dim: usize,
        /// n.
        order: usize,
    },
}

/// Compiles `src` in `context` with the parameter names `params` (their index in the slice is
/// the index used by [`Node::Param`]); returns every error found.
pub fn compile(src: &str, context: &Context, params: &[String]) -> Result<Node, Vec<SyntaxError>> {
    let ast = parse(src).map_err(|e| vec![e])?;
    let mut c = Compiler {
        context,
        params,
        bound: Vec::new(),
        errors: Vec::new(),
    };
    let node = c.node(&ast);
    if c.errors.is_empty() {
        Ok(node)
    } else {
        Err(c.errors)
    }
}

struct Compiler<'a> {
    context: &'a Context,
    params: &'a [String],
    /// Names bound by enclosing sums, innermost last.
    bound: Vec<String>,
    errors: Vec<SyntaxError>,
}

impl Compiler<'_> {
    fn fail(&mut self, span: &Range<usize>, message: String) -> Node {
        self.errors.push(SyntaxError {
            span: span.clone(),
            message,
        });
        Node::Const(f64::NAN)
    }

    fn players(&self) -> usize {
        match self.context {
            Context::Cost { players, .. } | Context::Drift { players, .. } => *players,
        }
    }

    fn dim(&self) -> usize {
        match self.context {
            Context::Cost { dim, .. } | Context::Drift { dim, .. } => *dim,
        }
    }

    fn node(&mut self, ast: &Ast) -> Node {
        match &ast.kind {
            AstKind::Number(v) => Node::Const(*v),
            AstKind::Neg(a) => Node::Neg(Box::new(self.node(a))),
            AstKind::Binary(op, a, b) => {
                let l = Box::new(self.node(a));
                if *op == '^'
                    && let AstKind::Number(e) = b.kind
                    && e.fract() == 0.0
                    && e.abs() <= 64.0
                {
                    return Node::PowI(l, e as i32);
                }
                let r = Box::new(self.node(b));
                match op {
                    '+' => Node::Add(l, r),
                    '-' => Node::Sub(l, r),
                    '*' => Node::Mul(l, r),
                    '/' => Node::Div(l, r),
                    _ => Node::Pow(l, r),
                }
            }
            AstKind::Call(name, name_span, args) => self.call(name, name_span, args, &ast.span),
            AstKind::Name(name, index) => self.name(name, index.as_deref(), &ast.span),
        }
    }

    fn call(
        &mut self,
        name: &str,
        name_span: &Range<usize>,
        args: &[Ast],
        span: &Range<usize>,
    ) -> Node {
        let one = |f: Func, this: &mut Self| {
            if this.arity(name, 1, args, span) {
                Node::Call(f, Box::new(this.node(&args[0])))
            } else {
                Node::Const(f64::NAN)
            }
        };
        match name {
            "sin" => one(Func::Sin, self),
            "cos" => one(Func::Cos, self),
            "tan" => one(Func::Tan, self),
            "exp" => one(Func::Exp, self),
            "log" => one(Func::Log, self),
            "sqrt" => one(Func::Sqrt, self),
            "abs" => one(Func::Abs, self),
            "tanh" => one(Func::Tanh, self),
            "min" | "max" | "pow" => {
                if !self.arity(name, 2, args, span) {
                    return Node::Const(f64::NAN);
                }
                let (a, b) = (Box::new(self.node(&args[0])), Box::new(self.node(&args[1])));
                match name {
                    "min" => Node::Min(a, b),
                    "max" => Node::Max(a, b),
                    _ => match *b {
                        Node::Const(e) if e.fract() == 0.0 && e.abs() <= 64.0 => Node::PowI(a, e as i32),
                        b => Node::Pow(a, Box::new(b)),
                    },
                }
            }
            "sum" => self.sum(name_span, args, span),
            _ => self.fail(
                name_span,
                format!("unknown function `{name}` (known: sin, cos, tan, exp, log, sqrt, abs, tanh, min, max, pow, sum)"),
            ),
        }
    }

    /// Whether a call of `name` has `want` arguments; fails at `span` if not.
    fn arity(&mut self, name: &str, want: usize, args: &[Ast], span: &Range<usize>) -> bool {
        if args.len() == want {
            return true;
        }
        let plural = if want == 1 { "" } else { "s" };
        self.fail(
            span,
            format!("`{name}` takes {want} argument{plural}, got {}", args.len()),
        );
        false
    }

    /// `sum(j, body)` in a cost formula: j bound over the players while `body` compiles.
    fn sum(&mut self, name_span: &Range<usize>, args: &[Ast], span: &Range<usize>) -> Node {
        if !matches!(self.context, Context::Cost { .. }) {
            return self.fail(name_span, "`sum` is only available in cost formulas".into());
        }
        if !self.arity("sum", 2, args, span) {
            return Node::Const(f64::NAN);
        }
        let var = match &args[0].kind {
            AstKind::Name(v, None) if self.is_free(v) => v.clone(),
            _ => {
                return self.fail(
                    &args[0].span,
                    "the first argument of `sum` must be a new index name, e.g. sum(j, x_j)".into(),
                );
            }
        };
        if self.bound.len() >= MAX_SUMS {
            return self.fail(span, format!("more than {MAX_SUMS} nested sums"));
        }
        self.bound.push(var);
        let depth = self.bound.len() - 1;
        let body = self.node(&args[1]);
        self.bound.pop();
        Node::Sum(depth, Box::new(body))
    }

    /// A name can be bound by `sum` if it means nothing else.
    fn is_free(&self, v: &str) -> bool {
        !(v == "x"
            || v == "N"
            || v == "i"
            || v == "t"
            || self.params.iter().any(|p| p == v)
            || self.bound.iter().any(|b| b == v))
    }

    fn bound_depth(&self, v: &str) -> Option<usize> {
        self.bound.iter().rposition(|b| b == v)
    }

    /// The component of `[k]`, or 0 when m = 1 and there is no index.
    fn component(&mut self, what: &str, index: Option<&Ast>, span: &Range<usize>) -> Option<usize> {
        let m = self.dim();
        match index {
            None if m == 1 => Some(0),
            None => {
                self.fail(
                    span,
                    format!(
                        "`{what}` is a vector of dimension {m}: write `{what}[k]` with k in 1..={m}"
                    ),
                );
                None
            }
            Some(Ast {
                kind: AstKind::Number(k),
                span: ks,
            }) => {
                if k.fract() == 0.0 && *k >= 1.0 && *k <= m as f64 {
                    Some(*k as usize - 1)
                } else {
                    self.fail(
                        ks,
                        format!("component {k} is out of range: components are 1..={m}"),
                    );
                    None
                }
            }
            Some(other) => {
                self.fail(
                    &other.span,
                    "a component index must be a whole number, e.g. x[2]".into(),
                );
                None
            }
        }
    }

    /// `name` means a player here: a literal 1-based index or a bound variable.
    fn player(&mut self, suffix: &str, span: &Range<usize>) -> Option<Who> {
        if let Some(d) = self.bound_depth(suffix) {
            return Some(Who::Bound(d));
        }
        match suffix.parse::<usize>() {
            Ok(j) if j >= 1 && j <= self.players() => Some(Who::Fixed(j - 1)),
            Ok(j) => {
                self.fail(
                    span,
                    format!(
                        "player {j} is out of range: players are 1..={}",
                        self.players()
                    ),
                );
                None
            }
            Err(_) => {
                self.fail(
                    span,
                    format!("`{suffix}` is not a player number nor an index bound by `sum`"),
                );
                None
            }
        }
    }

    fn name(&mut self, name: &str, index: Option<&Ast>, span: &Range<usize>) -> Node {
        let cost = matches!(self.context, Context::Cost { .. });
        // exact names first
        if let Some(p) = self.params.iter().position(|p| p == name) {
            return Node::Param(p, Who::Owner);
        }
        if let Some(d) = self.bound_depth(name) {
            return Node::Index(Who::Bound(d));
        }
        match name {
            "N" => return Node::Players,
            "i" if cost => return Node::Index(Who::Owner),
            "t" if !cost => return Node::Time,
            "x" => {
                let k = self.component("x", index, span);
                return match (k, cost) {
                    (Some(k), true) => Node::Decision(Who::Owner, k),
                    (Some(k), false) => Node::State(0, k),
                    (None, _) => Node::Const(f64::NAN),
                };
            }
            _ => {}
        }
        if let Context::Drift { order, .. } = *self.context
            && let Some(l) = name.strip_prefix('x').and_then(|r| r.parse::<usize>().ok())
        {
            if l >= 1 && l < order {
                return match self.component(name, index, span) {
                    Some(k) => Node::State(l, k),
                    None => Node::Const(f64::NAN),
                };
            }
            return self.fail(
                span,
                format!(
                    "`{name}`: the derivatives of an order-{order} system are x1..x{}",
                    order - 1
                ),
            );
        }
        if cost && let Some((base, suffix)) = name.rsplit_once('_') {
            if base == "x" {
                let who = self.player(suffix, span);
                let k = self.component(name, index, span);
                return match (who, k) {
                    (Some(w), Some(k)) => Node::Decision(w, k),
                    _ => Node::Const(f64::NAN),
                };
            }
            if let Some(p) = self.params.iter().position(|p| p == base) {
                return match self.player(suffix, span) {
                    Some(w) => Node::Param(p, w),
                    None => Node::Const(f64::NAN),
                };
            }
        }
        let known = if cost {
            "x, x[k], x_j, x_j[k], N, i, the parameters and indices bound by sum"
        } else {
            "x, x1.., t, the parameters and the unknowns"
        };
        self.fail(span, format!("unknown name `{name}` (known here: {known})"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cost(src: &str) -> Result<Node, Vec<SyntaxError>> {
        compile(
            src,
            &Context::Cost { players: 3, dim: 1 },
            &["a".into(), "c".into()],
        )
    }

    #[test]
    fn names_resolve_and_errors_are_collected() {
        assert!(cost("x^4/4 + x^2 + c*x*(sum(j, x_j) - x) + a*x").is_ok());
        assert!(cost("sum(j, a_j * x_j) + x_2 + i + N").is_ok());
        let errs = cost("y + foo(x) + x_7").unwrap_err();
        assert_eq!(errs.len(), 3, "{errs:?}");
        assert_eq!(errs[0].span, 0..1);
        assert!(errs[1].message.contains("unknown function `foo`"));
        assert!(errs[2].message.contains("player 7 is out of range"));
        assert!(
            cost("sin(x, x)").unwrap_err()[0]
                .message
                .contains("takes 1 argument")
        );
        assert!(cost("sum(x, x)").is_err());
        let drift = compile(
            "-sin(x) + w*x1 + t",
            &Context::Drift {
                players: 3,
                dim: 1,
                order: 3,
            },
            &["w".into()],
        );
        assert!(drift.is_ok());
        let bad = compile(
            "x3",
            &Context::Drift {
                players: 3,
                dim: 1,
                order: 3,
            },
            &[],
        )
        .unwrap_err();
        assert!(bad[0].message.contains("x1..x2"), "{}", bad[0].message);
        let vec = compile("x", &Context::Cost { players: 2, dim: 2 }, &[]).unwrap_err();
        assert!(vec[0].message.contains("x[k]"));
    }
}
