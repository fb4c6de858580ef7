//! Expressions: the one lexer and parser behind the sweep's `constraints` and
//! `oilfilm rank --filter`. Text becomes an [`Expr`] tree; the two users give it meaning
//! ([`Expr::eval`] on plain values for the constraints, a polars expression for the filter).
//! This module is a leaf: it knows nothing of studies, designs or tables.
//!
//! # Grammar
//!
//! Lowest precedence first; `{ }` repeats, `[ ]` is optional, binary operators associate
//! to the left, a comparison does not chain (`a < b < c` is an error).
//!
//! ```text
//! expr   = or
//! or     = and { ("or" | "||") and }
//! and    = not { ("and" | "&&") not }
//! not    = ("not" | "!") not | cmp
//! cmp    = sum [ ("<" | "<=" | ">" | ">=" | "==" | "!=") sum ]
//! sum    = prod { ("+" | "-") prod }
//! prod   = unary { ("*" | "/") unary }
//! unary  = "-" unary | atom
//! atom   = number | string | "none" | ident | "(" expr ")"
//!
//! number = digits with '.', 'e'/'E' and a sign after the exponent: 30, 2.5, .5, 20e-6
//! string = '"' any '"' | "'" any "'"            (no escapes)
//! ident  = (letter | "_") { letter | digit | "_" | "." }
//!          other than the keywords and, or, not, none   (e.g. bearing.clearance_m)
//! ```
//!
//! Whitespace separates tokens and is otherwise ignored. `not` binds looser than a
//! comparison: `not a == none` is `not (a == none)`. Positions in errors are 1-based
//! character columns of the text; the end of the text is its length + 1.

use std::fmt;

/// A comparison operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CmpOp {
    /// `<`
    Lt,
    /// `<=`
    Le,
    /// `>`
    Gt,
    /// `>=`
    Ge,
    /// `==`
    Eq,
    /// `!=`
    Ne,
}

impl CmpOp {
    /// The operator as written (`"<="`, …).
    pub fn as_str(&self) -> &'static str {
        match self {
            CmpOp::Lt => "<",
            CmpOp::Le => "<=",
            CmpOp::Gt => ">",
            CmpOp::Ge => ">=",
            CmpOp::Eq => "==",
            CmpOp::Ne => "!=",
        }
    }
    fn from_op(op: &str) -> Option<CmpOp> {
        Some(match op {
            "<" => CmpOp::Lt,
            "<=" => CmpOp::Le,
            ">" => CmpOp::Gt,
            ">=" => CmpOp::Ge,
            "==" => CmpOp::Eq,
            "!=" => CmpOp::Ne,
            _ => return None,
        })
    }
}

impl fmt::Display for CmpOp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// An arithmetic operator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArithOp {
    /// `+`
    Add,
    /// `-`
    Sub,
    /// `*`
    Mul,
    /// `/`
    Div,
}

impl ArithOp {
    /// The operator as written (`'+'`, …).
    pub fn as_char(&self) -> char {
        match self {
            ArithOp::Add => '+',
            ArithOp::Sub => '-',
            ArithOp::Mul => '*',
            ArithOp::Div => '/',
        }
    }
}

impl fmt::Display for ArithOp {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.as_char())
    }
}

/// A parsed expression: what it is ([`ExprKind`]) and where it starts in the text.
///
/// `V` is what an identifier became while parsing: its name by default ([`parse`]), or
/// whatever the caller's resolver made of it ([`parse_with`], e.g. a parameter index).
#[derive(Debug, Clone, PartialEq)]
pub struct Expr<V = String> {
    /// The node.
    pub kind: ExprKind<V>,
    /// 1-based character column of the node's first token (of its left operand for a
    /// binary node).
    pub col: usize,
}

/// The nodes of an [`Expr`].
#[derive(Debug, Clone, PartialEq)]
pub enum ExprKind<V = String> {
    /// A number literal.
    Num(f64),
    /// A quoted string literal (quotes removed).
    Str(String),
    /// The keyword `none` (an absent value).
    None,
    /// An identifier, as the resolver returned it.
    Ident(V),
    /// `-x`.
    Neg(Box<Expr<V>>),
    /// `a + b`, `a - b`, `a * b`, `a / b`.
    Arith(ArithOp, Box<Expr<V>>, Box<Expr<V>>),
    /// `a < b`, …, `a != b`.
    Cmp(CmpOp, Box<Expr<V>>, Box<Expr<V>>),
    /// `a and b` (`&&`).
    And(Box<Expr<V>>, Box<Expr<V>>),
    /// `a or b` (`||`).
    Or(Box<Expr<V>>, Box<Expr<V>>),
    /// `not a` (`!a`).
    Not(Box<Expr<V>>),
}

impl<V> Expr<V> {
    /// True for a node whose value is true/false by its form: a comparison, `and`, `or` or
    /// `not` (what a constraint or a filter must be at its top).
    pub fn is_boolean(&self) -> bool {
        matches!(self.kind, ExprKind::Cmp(..) | ExprKind::And(..) | ExprKind::Or(..) | ExprKind::Not(..))
    }
}

/// A syntax error: where, and what was expected or found there.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParseError {
    /// 1-based character column of the error (text length + 1 at the end).
    pub col: usize,
    /// The whole message, column included ("expected a value at column 5 (end of
    /// expression)").
    pub message: String,
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for ParseError {}

fn error(col: usize, message: String) -> ParseError {
    ParseError { col, message }
}

/// Parses `text`; identifiers stay names.
pub fn parse(text: &str) -> Result<Expr, ParseError> {
    parse_with(text, |name, _| Ok(name.to_string()))
}

/// Parses `text`, handing every identifier (name, column) to `resolve` as it is met, left
/// to right; its error message becomes the parse error at that column.
pub fn parse_with<V>(text: &str, resolve: impl FnMut(&str, usize) -> Result<V, String>) -> Result<Expr<V>, ParseError> {
    let toks = lex(text)?;
    let mut p = Parser { toks, pos: 0, len: text.chars().count(), resolve };
    let e = p.or()?;
    if p.pos != p.toks.len() {
        let col = p.col();
        return Err(error(col, format!("unexpected text at column {col}")));
    }
    Ok(e)
}

// ---------------------------------------------------------------------------------------
// Lexer

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Num(f64),
    Str(String),
    Ident(String),
    Op(&'static str),
}

fn lex(s: &str) -> Result<Vec<(Tok, usize)>, ParseError> {
    let b: Vec<char> = s.chars().collect();
    let mut i = 0;
    let mut out = vec![];
    while i < b.len() {
        let c = b[i];
        let col = i + 1;
        if c.is_whitespace() {
            i += 1;
        } else if c.is_ascii_digit() || (c == '.' && b.get(i + 1).is_some_and(|d| d.is_ascii_digit())) {
            let st = i;
            while i < b.len() && (b[i].is_ascii_digit() || b[i] == '.' || b[i] == 'e' || b[i] == 'E' || ((b[i] == '-' || b[i] == '+') && matches!(b[i - 1], 'e' | 'E'))) {
                i += 1;
            }
            let t: String = b[st..i].iter().collect();
            out.push((Tok::Num(t.parse().map_err(|_| error(col, format!("bad number '{t}' at column {col}")))?), col));
        } else if c.is_alphabetic() || c == '_' {
            let st = i;
            while i < b.len() && (b[i].is_alphanumeric() || b[i] == '_' || b[i] == '.') {
                i += 1;
            }
            out.push((Tok::Ident(b[st..i].iter().collect()), col));
        } else if c == '"' || c == '\'' {
            let st = i + 1;
            i += 1;
            while i < b.len() && b[i] != c {
                i += 1;
            }
            if i >= b.len() {
                return Err(error(col, format!("unterminated string at column {col}")));
            }
            out.push((Tok::Str(b[st..i].iter().collect()), col));
            i += 1;
        } else {
            let two: String = b[i..(i + 2).min(b.len())].iter().collect();
            let (op, len): (&'static str, usize) = match two.as_str() {
                "<=" => ("<=", 2),
                ">=" => (">=", 2),
                "==" => ("==", 2),
                "!=" => ("!=", 2),
                "&&" => ("and", 2),
                "||" => ("or", 2),
                _ => (
                    match c {
                        '<' => "<",
                        '>' => ">",
                        '+' => "+",
                        '-' => "-",
                        '*' => "*",
                        '/' => "/",
                        '(' => "(",
                        ')' => ")",
                        '!' => "not",
                        _ => return Err(error(col, format!("unexpected '{c}' at column {col}"))),
                    },
                    1,
                ),
            };
            i += len;
            out.push((Tok::Op(op), col));
        }
    }
    Ok(out)
}

// ---------------------------------------------------------------------------------------
// Parser (recursive descent, one function per grammar rule)

struct Parser<F> {
    toks: Vec<(Tok, usize)>,
    pos: usize,
    len: usize,
    resolve: F,
}

impl<V, F: FnMut(&str, usize) -> Result<V, String>> Parser<F> {
    fn peek_op(&self) -> Option<&'static str> {
        match self.toks.get(self.pos) {
            Some((Tok::Op(o), _)) => Some(*o),
            Some((Tok::Ident(w), _)) if w == "and" => Some("and"),
            Some((Tok::Ident(w), _)) if w == "or" => Some("or"),
            Some((Tok::Ident(w), _)) if w == "not" => Some("not"),
            _ => None,
        }
    }
    fn col(&self) -> usize {
        self.toks.get(self.pos).map(|t| t.1).unwrap_or(self.len + 1)
    }
    fn or(&mut self) -> Result<Expr<V>, ParseError> {
        let mut l = self.and()?;
        while self.peek_op() == Some("or") {
            self.pos += 1;
            let col = l.col;
            l = Expr { kind: ExprKind::Or(Box::new(l), Box::new(self.and()?)), col };
        }
        Ok(l)
    }
    fn and(&mut self) -> Result<Expr<V>, ParseError> {
        let mut l = self.not()?;
        while self.peek_op() == Some("and") {
            self.pos += 1;
            let col = l.col;
            l = Expr { kind: ExprKind::And(Box::new(l), Box::new(self.not()?)), col };
        }
        Ok(l)
    }
    fn not(&mut self) -> Result<Expr<V>, ParseError> {
        if self.peek_op() == Some("not") {
            let col = self.col();
            self.pos += 1;
            return Ok(Expr { kind: ExprKind::Not(Box::new(self.not()?)), col });
        }
        self.cmp()
    }
    fn cmp(&mut self) -> Result<Expr<V>, ParseError> {
        let l = self.sum()?;
        if let Some(op) = self.peek_op().and_then(CmpOp::from_op) {
            self.pos += 1;
            let r = self.sum()?;
            let col = l.col;
            return Ok(Expr { kind: ExprKind::Cmp(op, Box::new(l), Box::new(r)), col });
        }
        Ok(l)
    }
    fn sum(&mut self) -> Result<Expr<V>, ParseError> {
        let mut l = self.prod()?;
        while let Some(op @ ("+" | "-")) = self.peek_op() {
            self.pos += 1;
            let op = if op == "+" { ArithOp::Add } else { ArithOp::Sub };
            let col = l.col;
            l = Expr { kind: ExprKind::Arith(op, Box::new(l), Box::new(self.prod()?)), col };
        }
        Ok(l)
    }
    fn prod(&mut self) -> Result<Expr<V>, ParseError> {
        let mut l = self.unary()?;
        while let Some(op @ ("*" | "/")) = self.peek_op() {
            self.pos += 1;
            let op = if op == "*" { ArithOp::Mul } else { ArithOp::Div };
            let col = l.col;
            l = Expr { kind: ExprKind::Arith(op, Box::new(l), Box::new(self.unary()?)), col };
        }
        Ok(l)
    }
    fn unary(&mut self) -> Result<Expr<V>, ParseError> {
        if self.peek_op() == Some("-") {
            let col = self.col();
            self.pos += 1;
            return Ok(Expr { kind: ExprKind::Neg(Box::new(self.unary()?)), col });
        }
        self.atom()
    }
    fn atom(&mut self) -> Result<Expr<V>, ParseError> {
        let col = self.col();
        let Some((t, _)) = self.toks.get(self.pos).cloned() else {
            return Err(error(col, format!("expected a value at column {col} (end of expression)")));
        };
        self.pos += 1;
        let kind = match t {
            Tok::Num(v) => ExprKind::Num(v),
            Tok::Str(s) => ExprKind::Str(s),
            Tok::Ident(w) if w == "none" => ExprKind::None,
            Tok::Ident(w) if !matches!(w.as_str(), "and" | "or" | "not") => ExprKind::Ident((self.resolve)(&w, col).map_err(|m| error(col, m))?),
            Tok::Op("(") => {
                let e = self.or()?;
                if self.peek_op() != Some(")") {
                    let at = self.col();
                    return Err(error(at, format!("expected ')' at column {at}")));
                }
                self.pos += 1;
                return Ok(Expr { kind: e.kind, col });
            }
            _ => return Err(error(col, format!("expected a value at column {col}"))),
        };
        Ok(Expr { kind, col })
    }
}

// ---------------------------------------------------------------------------------------
// Evaluation on plain values

/// A value of an expression evaluated by [`Expr::eval`].
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// A number (units those of the variables it came from).
    Num(f64),
    /// Text.
    Str(String),
    /// Absent (`none`; e.g. an orifice row that is not there).
    None,
    /// True or false.
    Bool(bool),
}

impl<V> Expr<V> {
    /// Evaluates the expression, `var` giving each identifier's value.
    ///
    /// Arithmetic takes numbers; with an absent operand it is absent. `==` and `!=`
    /// compare any two values (`x == none` tests absence). An ordering (`< <= > >=`) with
    /// an absent operand holds — the comparison does not apply — and otherwise needs two
    /// numbers. `and` / `or` short-circuit left to right and take true/false.
    pub fn eval(&self, var: &impl Fn(&V) -> Value) -> Result<Value, String> {
        let b = |v: Value| match v {
            Value::Bool(b) => Ok(b),
            v => Err(format!("{v:?} is not true/false")),
        };
        Ok(match &self.kind {
            ExprKind::Num(v) => Value::Num(*v),
            ExprKind::Str(s) => Value::Str(s.clone()),
            ExprKind::None => Value::None,
            ExprKind::Ident(v) => var(v),
            ExprKind::Neg(a) => match a.eval(var)? {
                Value::Num(v) => Value::Num(-v),
                Value::None => Value::None,
                v => return Err(format!("cannot negate {v:?}")),
            },
            ExprKind::Arith(op, a, c) => match (a.eval(var)?, c.eval(var)?) {
                (Value::Num(p), Value::Num(q)) => Value::Num(match op {
                    ArithOp::Add => p + q,
                    ArithOp::Sub => p - q,
                    ArithOp::Mul => p * q,
                    ArithOp::Div => p / q,
                }),
                (Value::None, _) | (_, Value::None) => Value::None,
                (p, q) => return Err(format!("cannot compute {p:?} {op} {q:?}")),
            },
            ExprKind::Cmp(op, a, c) => {
                let (p, q) = (a.eval(var)?, c.eval(var)?);
                Value::Bool(match (op, &p, &q) {
                    (CmpOp::Eq, _, _) => p == q,
                    (CmpOp::Ne, _, _) => p != q,
                    // An absent operand satisfies every ordering: the comparison does not apply.
                    (_, Value::None, _) | (_, _, Value::None) => true,
                    (_, Value::Num(p), Value::Num(q)) => match op {
                        CmpOp::Lt => p < q,
                        CmpOp::Le => p <= q,
                        CmpOp::Gt => p > q,
                        _ => p >= q,
                    },
                    _ => return Err(format!("cannot order {p:?} {op} {q:?}")),
                })
            }
            ExprKind::And(a, c) => Value::Bool(b(a.eval(var)?)? && b(c.eval(var)?)?),
            ExprKind::Or(a, c) => Value::Bool(b(a.eval(var)?)? || b(c.eval(var)?)?),
            ExprKind::Not(a) => Value::Bool(!b(a.eval(var)?)?),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Fully parenthesised form of a tree, to check precedence and associativity.
    fn show(e: &Expr) -> String {
        match &e.kind {
            ExprKind::Num(v) => format!("{v}"),
            ExprKind::Str(s) => format!("{s:?}"),
            ExprKind::None => "none".into(),
            ExprKind::Ident(n) => n.clone(),
            ExprKind::Neg(a) => format!("(-{})", show(a)),
            ExprKind::Arith(op, a, b) => format!("({} {op} {})", show(a), show(b)),
            ExprKind::Cmp(op, a, b) => format!("({} {op} {})", show(a), show(b)),
            ExprKind::And(a, b) => format!("({} and {})", show(a), show(b)),
            ExprKind::Or(a, b) => format!("({} or {})", show(a), show(b)),
            ExprKind::Not(a) => format!("(not {})", show(a)),
        }
    }

    fn num(text: &str) -> f64 {
        match parse(text).unwrap().eval(&|_: &String| Value::None).unwrap() {
            Value::Num(v) => v,
            v => panic!("{text}: {v:?}"),
        }
    }

    #[test]
    fn expr_precedence_and_associativity() {
        for (text, tree) in [
            ("a or b and c", "(a or (b and c))"),
            ("a and b or c", "((a and b) or c)"),
            ("not a == b", "(not (a == b))"),
            ("not not a", "(not (not a))"),
            ("! a && b || c", "(((not a) and b) or c)"),
            ("a + b * c < d - e / f", "((a + (b * c)) < (d - (e / f)))"),
            ("a - b - c", "((a - b) - c)"),
            ("a / b / c", "((a / b) / c)"),
            ("-a * 2", "((-a) * 2)"),
            ("- -a", "(-(-a))"),
            ("(a or b) and c", "((a or b) and c)"),
            ("x.y_1 != 'R1' and z == \"q r\"", "((x.y_1 != \"R1\") and (z == \"q r\"))"),
            ("a >= none", "(a >= none)"),
            ("n < 20e-6 and m > .5 and k <= 1E+3", "(((n < 0.00002) and (m > 0.5)) and (k <= 1000))"),
        ] {
            assert_eq!(show(&parse(text).unwrap()), tree, "{text}");
        }
        assert_eq!(num("1 + 2 * 3"), 7.0);
        assert_eq!(num("(1 + 2) * 3"), 9.0);
        assert_eq!(num("8 / 4 / 2"), 1.0);
        assert_eq!(num("10 - 4 - 3"), 3.0);
        assert_eq!(num("-2 * -3"), 6.0);
    }

    #[test]
    fn expr_errors_give_column_and_what_was_expected() {
        for (text, col, msg) in [
            ("a >", 4, "expected a value at column 4 (end of expression)"),
            ("a > 1)", 6, "unexpected text at column 6"),
            ("a ? 2", 3, "unexpected '?' at column 3"),
            ("(a > 1", 7, "expected ')' at column 7"),
            ("a == 'x", 6, "unterminated string at column 6"),
            ("a > 1e", 5, "bad number '1e' at column 5"),
            ("a < b < c", 7, "unexpected text at column 7"),
            ("a > and", 5, "expected a value at column 5"),
            ("", 1, "expected a value at column 1 (end of expression)"),
        ] {
            let e = parse(text).unwrap_err();
            assert_eq!((e.col, e.message.as_str()), (col, msg), "{text}");
        }
        // The resolver's verdict is the error at the identifier, met left to right.
        let e = parse_with("a > 1 and bb < 2 and ccc", |n, _| if n.len() == 1 { Ok(()) } else { Err(format!("unknown '{n}'")) }).unwrap_err();
        assert_eq!((e.col, e.message.as_str()), (11, "unknown 'bb'"));
        let mut cols = vec![];
        parse_with("a+ b *(c)", |_, c| {
            cols.push(c);
            Ok(())
        })
        .unwrap();
        assert_eq!(cols, vec![1, 4, 8]);
        assert_eq!(parse("x > 1 or y").unwrap().col, 1);
        let ExprKind::And(_, r) = parse("x > 1 and  y < 2").unwrap().kind else { panic!() };
        assert_eq!(r.col, 12);
    }

    #[test]
    fn expr_eval_absent_values_and_type_errors() {
        let var = |n: &String| match n.as_str() {
            "a" => Value::Num(150.0),
            "s" => Value::Str("R1".into()),
            "t" => Value::Bool(true),
            _ => Value::None,
        };
        let ev = |t: &str| parse(t).unwrap().eval(&var);
        assert_eq!(ev("gone > a + 30"), Ok(Value::Bool(true)), "an absent operand satisfies an ordering");
        assert_eq!(ev("gone + 1"), Ok(Value::None));
        assert_eq!(ev("gone == none"), Ok(Value::Bool(true)));
        assert_eq!(ev("a != none and s == 'R1' and t"), Ok(Value::Bool(true)));
        assert_eq!(ev("s == 1"), Ok(Value::Bool(false)));
        assert_eq!(ev("s < 1"), Err("cannot order Str(\"R1\") < Num(1.0)".into()));
        assert_eq!(ev("s * 2"), Err("cannot compute Str(\"R1\") * Num(2.0)".into()));
        assert_eq!(ev("-s"), Err("cannot negate Str(\"R1\")".into()));
        assert_eq!(ev("a and t"), Err("Num(150.0) is not true/false".into()));
        // Short-circuit: the right side is not evaluated (nor its error raised).
        assert_eq!(ev("a < 0 and s < 1"), Ok(Value::Bool(false)));
        assert_eq!(ev("a > 0 or s < 1"), Ok(Value::Bool(true)));
        assert!(parse("a > 1").unwrap().is_boolean() && parse("not a").unwrap().is_boolean() && !parse("(a + 1)").unwrap().is_boolean());
    }
}
