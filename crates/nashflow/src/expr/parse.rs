//! Lexer and recursive-descent parser of the formula language, to an AST with byte spans.
//!
//! Grammar (usual precedence; `^` binds tighter than unary minus and is right-associative):
//! ```text
//! expr   := term (("+" | "-") term)*
//! term   := unary (("*" | "/") unary)*
//! unary  := "-" unary | power
//! power  := atom ("^" unary)?
//! atom   := number | name index? | name "(" expr ("," expr)* ")" | "(" expr ")"
//! index  := "[" expr "]"
//! ```
//! Nesting deeper than [`MAX_DEPTH`] is an error (no unbounded recursion on hostile input).

use std::ops::Range;

/// Deepest nesting of parentheses, calls and operators accepted.
pub const MAX_DEPTH: usize = 200;

/// A syntax error at a byte span of the formula.
#[derive(Debug, Clone, PartialEq)]
pub struct SyntaxError {
    /// Byte range in the formula.
    pub span: Range<usize>,
    /// What is wrong.
    pub message: String,
}

/// A node of the syntax tree.
#[derive(Debug, Clone, PartialEq)]
pub struct Ast {
    /// What it is.
    pub kind: AstKind,
    /// Where it is (bytes of the formula).
    pub span: Range<usize>,
}

/// The kinds of syntax nodes.
#[derive(Debug, Clone, PartialEq)]
pub enum AstKind {
    /// A literal.
    Number(f64),
    /// A name, with an optional `[index]`.
    Name(String, Option<Box<Ast>>),
    /// A call `f(a, b, …)`.
    Call(String, Range<usize>, Vec<Ast>),
    /// `-a`.
    Neg(Box<Ast>),
    /// `a op b`.
    Binary(char, Box<Ast>, Box<Ast>),
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Num(f64),
    Name(String),
    Sym(char),
    End,
}

struct Parser<'a> {
    src: &'a str,
    toks: Vec<(Tok, Range<usize>)>,
    pos: usize,
    depth: usize,
}

fn lex(src: &str) -> Result<Vec<(Tok, Range<usize>)>, SyntaxError> {
    let bytes = src.as_bytes();
    let mut toks = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let c = bytes[i];
        if c.is_ascii_whitespace() {
            i += 1;
        } else if c.is_ascii_digit()
            || (c == b'.' && bytes.get(i + 1).is_some_and(u8::is_ascii_digit))
        {
            let start = i;
            while i < bytes.len() && (bytes[i].is_ascii_digit() || bytes[i] == b'.') {
                i += 1;
            }
            if i < bytes.len() && (bytes[i] == b'e' || bytes[i] == b'E') {
                let save = i;
                i += 1;
                if i < bytes.len() && (bytes[i] == b'+' || bytes[i] == b'-') {
                    i += 1;
                }
                if i < bytes.len() && bytes[i].is_ascii_digit() {
                    while i < bytes.len() && bytes[i].is_ascii_digit() {
                        i += 1;
                    }
                } else {
                    i = save;
                }
            }
            let text = &src[start..i];
            let v: f64 = text.parse().map_err(|_| SyntaxError {
                span: start..i,
                message: format!("`{text}` is not a number"),
            })?;
            toks.push((Tok::Num(v), start..i));
        } else if c.is_ascii_alphabetic() || c == b'_' {
            let start = i;
            while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'_') {
                i += 1;
            }
            toks.push((Tok::Name(src[start..i].to_owned()), start..i));
        } else if b"+-*/^(),[]".contains(&c) {
            toks.push((Tok::Sym(c as char), i..i + 1));
            i += 1;
        } else {
            let ch = src[i..].chars().next().unwrap_or('?');
            return Err(SyntaxError {
                span: i..i + ch.len_utf8(),
                message: format!("unexpected character `{ch}`"),
            });
        }
    }
    toks.push((Tok::End, src.len()..src.len()));
    Ok(toks)
}

/// Parses a formula.
pub fn parse(src: &str) -> Result<Ast, SyntaxError> {
    let toks = lex(src)?;
    let mut p = Parser {
        src,
        toks,
        pos: 0,
        depth: 0,
    };
    let e = p.expr()?;
    match p.peek() {
        (Tok::End, _) => Ok(e),
        (t, span) => Err(SyntaxError {
            span: span.clone(),
            message: format!(
                "unexpected {} after a complete expression",
                describe(t, p.src, span)
            ),
        }),
    }
}

fn describe(t: &Tok, src: &str, span: &Range<usize>) -> String {
    match t {
        Tok::End => "end of formula".into(),
        _ => format!("`{}`", &src[span.clone()]),
    }
}

impl Parser<'_> {
    fn peek(&self) -> &(Tok, Range<usize>) {
        &self.toks[self.pos]
    }

    fn bump(&mut self) -> (Tok, Range<usize>) {
        let t = self.toks[self.pos].clone();
        if self.pos + 1 < self.toks.len() {
            self.pos += 1;
        }
        t
    }

    fn enter(&mut self, span: &Range<usize>) -> Result<(), SyntaxError> {
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            return Err(SyntaxError {
                span: span.clone(),
                message: format!("formula nested deeper than {MAX_DEPTH} levels"),
            });
        }
        Ok(())
    }

    fn expect(&mut self, sym: char) -> Result<Range<usize>, SyntaxError> {
        let (t, span) = self.bump();
        if t == Tok::Sym(sym) {
            Ok(span)
        } else {
            Err(SyntaxError {
                message: format!("expected `{sym}`, found {}", describe(&t, self.src, &span)),
                span,
            })
        }
    }

    fn expr(&mut self) -> Result<Ast, SyntaxError> {
        let span = self.peek().1.clone();
        self.enter(&span)?;
        let mut lhs = self.term()?;
        while let (Tok::Sym(op @ ('+' | '-')), _) = self.peek().clone() {
            self.bump();
            let rhs = self.term()?;
            let span = lhs.span.start..rhs.span.end;
            lhs = Ast {
                kind: AstKind::Binary(op, Box::new(lhs), Box::new(rhs)),
                span,
            };
        }
        self.depth -= 1;
        Ok(lhs)
    }

    fn term(&mut self) -> Result<Ast, SyntaxError> {
        let mut lhs = self.unary()?;
        while let (Tok::Sym(op @ ('*' | '/')), _) = self.peek().clone() {
            self.bump();
            let rhs = self.unary()?;
            let span = lhs.span.start..rhs.span.end;
            lhs = Ast {
                kind: AstKind::Binary(op, Box::new(lhs), Box::new(rhs)),
                span,
            };
        }
        Ok(lhs)
    }

    fn unary(&mut self) -> Result<Ast, SyntaxError> {
        if let (Tok::Sym('-'), span) = self.peek().clone() {
            self.bump();
            self.enter(&span)?;
            let inner = self.unary()?;
            self.depth -= 1;
            let span = span.start..inner.span.end;
            return Ok(Ast {
                kind: AstKind::Neg(Box::new(inner)),
                span,
            });
        }
        self.power()
    }

    fn power(&mut self) -> Result<Ast, SyntaxError> {
        let base = self.atom()?;
        if let (Tok::Sym('^'), span) = self.peek().clone() {
            self.bump();
            self.enter(&span)?;
            let exp = self.unary()?;
            self.depth -= 1;
            let span = base.span.start..exp.span.end;
            return Ok(Ast {
                kind: AstKind::Binary('^', Box::new(base), Box::new(exp)),
                span,
            });
        }
        Ok(base)
    }

    fn atom(&mut self) -> Result<Ast, SyntaxError> {
        let (t, span) = self.bump();
        match t {
            Tok::Num(v) => Ok(Ast {
                kind: AstKind::Number(v),
                span,
            }),
            Tok::Sym('(') => {
                let e = self.expr()?;
                let close = self.expect(')')?;
                Ok(Ast {
                    kind: e.kind,
                    span: span.start..close.end,
                })
            }
            Tok::Name(name) => match self.peek().0 {
                Tok::Sym('(') => {
                    self.bump();
                    let mut args = vec![self.expr()?];
                    while let (Tok::Sym(','), _) = self.peek() {
                        self.bump();
                        args.push(self.expr()?);
                    }
                    let close = self.expect(')')?;
                    Ok(Ast {
                        kind: AstKind::Call(name, span.clone(), args),
                        span: span.start..close.end,
                    })
                }
                Tok::Sym('[') => {
                    self.bump();
                    let idx = self.expr()?;
                    let close = self.expect(']')?;
                    Ok(Ast {
                        kind: AstKind::Name(name, Some(Box::new(idx))),
                        span: span.start..close.end,
                    })
                }
                _ => Ok(Ast {
                    kind: AstKind::Name(name, None),
                    span,
                }),
            },
            other => Err(SyntaxError {
                message: format!(
                    "expected a number, a name or `(`, found {}",
                    describe(&other, self.src, &span)
                ),
                span,
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn precedence_and_spans() {
        let a = parse("1 + 2*x^2").unwrap();
        match a.kind {
            AstKind::Binary('+', _, rhs) => match rhs.kind {
                AstKind::Binary('*', _, pow) => {
                    assert!(matches!(pow.kind, AstKind::Binary('^', ..)))
                }
                k => panic!("{k:?}"),
            },
            k => panic!("{k:?}"),
        }
        let e = parse("x + * 2").unwrap_err();
        assert_eq!(e.span, 4..5);
        let e = parse("sin(x").unwrap_err();
        assert!(e.message.contains("expected `)`"), "{}", e.message);
        let e = parse("x $ 2").unwrap_err();
        assert_eq!(e.span, 2..3);
        let deep = "(".repeat(500) + "x" + &")".repeat(500);
        assert!(parse(&deep).unwrap_err().message.contains("nested"));
        assert!(parse("-x^2").is_ok() && parse("2e-3*x_1[2]").is_ok());
    }
}
