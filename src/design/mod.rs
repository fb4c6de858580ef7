//! Design spaces: the `[sweep]` section of a study — swept parameters, samplers,
//! constraints — resolved into a list of candidate studies.
//!
//! ```toml
//! [sweep]
//! sampler = "factorial"        # factorial | lhs | sobol
//! samples = 256                # lhs / sobol: points drawn (before constraints)
//! seed = 7                     # lhs / sobol: same seed, same design
//! zip = [["p_high_mpa", "p_low_mpa"]]          # varied together (pairs), not crossed
//! constraints = ["orifice_angle_2_deg >= orifice_angle_1_deg + 30", "p_high_mpa > p_low_mpa"]
//! [sweep.parameters]
//! orifice_angle_1_deg = { min = 150, max = 270, steps = 9 }
//! orifice_angle_2_deg = { values = ["none", 180, 210, 240, 270] }   # "none": one row
//! rule = ["R1", "R2", "R4"]                    # a bare list is `values`
//! p_high_mpa = [6, 8, 10, 12]
//! p_low_mpa = [3, 4, 5, 5]
//! "bearing.clearance_m" = { min = 20e-6, max = 40e-6 }               # any settings path
//! ```
//!
//! **Parameters.** A key with a dot is a settings path into the study file
//! (`bearing.clearance_m`, `film.grid`, `integration.steps_per_cycle`, `machine.speed_rpm`,
//! `hybrid.land_ratio`…): each candidate is the study file with that value written at that
//! path, parsed and validated as a study of its own — so a swept value that is out of range
//! fails exactly as a hand-written one would, naming the sweep parameter. Keys without a dot
//! are aliases: `speed_rpm`, `clearance_m`, `viscosity_pa_s`, `radius_m`, `width_m`,
//! `land_ratio`, `orifice_diameter_m`, `orifice_length_m` (the same paths under machine,
//! bearing, hybrid); `aspect_ratio` (λ = L/D: sets `bearing.width_m = 2·radius_m·λ`); and the
//! design-level `orifice_angle_<k>_deg` (k = 1…9; row k of a single hybrid layout, `"none"`
//! omits the row), `rule` (a preset name, R1–R4, HRC…), `p_high_mpa`, `p_low_mpa` (its
//! pressures; given to every preset), which replace the file's `[hybrid]` layouts and rules.
//!
//! **Levels.** `{ values = [...] }` (numbers or strings), `{ min, max, steps }` (evenly
//! spaced, ends included; `log = true` for geometric spacing) or `{ min, max, step }`;
//! under lhs/sobol `{ min, max }` is continuous (`integer = true` rounds). Integral levels
//! are written as TOML integers, so integer settings can be swept.
//!
//! **Samplers.** `factorial`: every combination, first parameter slowest. `lhs`: Latin
//! hypercube (McKay et al. 1979): each dimension's n strata hold exactly one point, with
//! seeded random permutations and jitter. `sobol`: the Sobol' sequence with Joe & Kuo's
//! (2008, `new-joe-kuo-6.21201`) direction numbers for up to 32 dimensions, randomised by
//! a seeded digital shift (XOR), which keeps every (t, m, s)-net property of the first 2^m
//! points. Under lhs/sobol a discrete parameter (or a zip group) takes level
//! ⌊u·n⌋ of its n levels. Each parameter not in a zip group, and each zip group, is one
//! dimension/axis; zipped parameters must have the same number of levels.
//!
//! **Constraints** drop candidates before anything is built: comparisons (`< <= > >= ==
//! !=`) of arithmetic (`+ - * /`, parentheses) over parameter names, numbers, strings and
//! `none`, joined by `and`/`or`/`not`. A comparison involving an absent parameter
//! (`"none"`) holds — the constraint on a second row does not apply to one-row layouts —
//! except `== none` / `!= none`, which test absence.

use crate::study::{Study, StudyError};
use serde::Deserialize;
use std::sync::Arc;

/// Most points a sampler may produce (before constraints): a factorial over many
/// parameters grows quickly, and every kept point is a parsed study in memory.
pub const MAX_POINTS: usize = 1_000_000;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sampler {
    /// Default: the explicit grid is what a hand-made study meant.
    #[default]
    Factorial,
    Lhs,
    Sobol,
}

impl Sampler {
    pub fn as_str(&self) -> &'static str {
        match self {
            Sampler::Factorial => "factorial",
            Sampler::Lhs => "lhs",
            Sampler::Sobol => "sobol",
        }
    }
}

/// The `[sweep]` section as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSection {
    #[serde(default)]
    pub sampler: Sampler,
    /// Points drawn by lhs/sobol (required there; factorial takes all combinations).
    #[serde(default)]
    pub samples: Option<usize>,
    /// Seed of lhs permutations / the sobol shift. Default 0 (any fixed value is
    /// reproducible; 0 just names "not chosen").
    #[serde(default)]
    pub seed: u64,
    /// Parameter → levels (resolved in the order of the file).
    pub parameters: toml::Table,
    #[serde(default)]
    pub zip: Vec<Vec<String>>,
    #[serde(default)]
    pub constraints: Vec<String>,
}

/// One value of a parameter.
#[derive(Debug, Clone, PartialEq)]
pub enum Level {
    Num(f64),
    Int(i64),
    Str(String),
    Bool(bool),
    /// Absent (an orifice row that is not there).
    None,
}

impl Level {
    fn num(&self) -> Option<f64> {
        match self {
            Level::Num(v) => Some(*v),
            Level::Int(v) => Some(*v as f64),
            _ => None,
        }
    }
    fn to_toml(&self) -> Option<toml::Value> {
        Some(match self {
            Level::Num(v) => toml::Value::Float(*v),
            Level::Int(v) => toml::Value::Integer(*v),
            Level::Str(s) => toml::Value::String(s.clone()),
            Level::Bool(b) => toml::Value::Boolean(*b),
            Level::None => return None,
        })
    }
    /// An f64 as an integer level when it is one (so integer settings accept it).
    fn from_f64(v: f64) -> Level {
        if v.fract() == 0.0 && v.abs() < 1e15 { Level::Int(v as i64) } else { Level::Num(v) }
    }
}

impl std::fmt::Display for Level {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Level::Num(v) => write!(f, "{v}"),
            Level::Int(v) => write!(f, "{v}"),
            Level::Str(s) => write!(f, "\"{s}\""),
            Level::Bool(b) => write!(f, "{b}"),
            Level::None => write!(f, "\"none\""),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Target {
    Path(Vec<String>),
    AspectRatio,
    OrificeAngle(usize),
    Rule,
    PHigh,
    PLow,
}

#[derive(Debug, Clone, PartialEq)]
enum Levels {
    Discrete(Vec<Level>),
    Range { min: f64, max: f64, log: bool, integer: bool },
}

impl Levels {
    fn count(&self) -> Option<usize> {
        match self {
            Levels::Discrete(v) => Some(v.len()),
            Levels::Range { .. } => None,
        }
    }
}

/// A swept parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Param {
    /// As written in `[sweep.parameters]`.
    pub name: String,
    /// Its summary column (the last path segment, unit included; the whole path with `_`
    /// when two parameters share a last segment).
    pub column: String,
    /// True for parameters of the hybrid design (orifices, rule, pressures, `hybrid.*`):
    /// they do not change the machine, so candidates differing only in them share one
    /// conventional baseline.
    pub design_level: bool,
    /// Top-level study section it writes.
    pub section: String,
    /// Levels are strings (a string column) rather than numbers.
    pub categorical: bool,
    target: Target,
    levels: Levels,
    line: usize,
}

/// One kept point of the design.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// Index of the point in the sampler's output (before constraints).
    pub point: usize,
    /// One value per parameter (same order as [`ResolvedDesign::params`]).
    pub values: Vec<Level>,
    /// The candidate's own study (parsed and validated).
    pub study: Arc<Study>,
    /// Hash of the candidate's machine: its study without the hybrid design, names,
    /// output options and speed (a baseline runs once per machine and speed).
    pub machine_key: String,
}

/// A study's sweep, resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedDesign {
    pub sampler: Sampler,
    pub seed: u64,
    /// Points the sampler produced.
    pub points: usize,
    /// Points the constraints dropped.
    pub dropped: usize,
    pub params: Vec<Param>,
    pub candidates: Vec<Candidate>,
}

const SECTIONS: [&str; 6] = ["machine", "bearing", "film", "integration", "output", "hybrid"];
const ALIASES: [(&str, &str); 8] = [
    ("speed_rpm", "machine.speed_rpm"),
    ("clearance_m", "bearing.clearance_m"),
    ("viscosity_pa_s", "bearing.viscosity_pa_s"),
    ("radius_m", "bearing.radius_m"),
    ("width_m", "bearing.width_m"),
    ("land_ratio", "hybrid.land_ratio"),
    ("orifice_diameter_m", "hybrid.orifice_diameter_m"),
    ("orifice_length_m", "hybrid.orifice_length_m"),
];

/// Line (1-based) of the first line at or after the first `[sweep` header that contains
/// `needle` quoted or starts with `needle =` (the header's line if none does).
fn sweep_line(text: &str, needle: &str) -> usize {
    let start = text.lines().position(|l| l.trim_start().starts_with("[sweep")).unwrap_or(0);
    text.lines()
        .enumerate()
        .skip(start)
        .find(|(_, l)| is_key_line(l, needle) || l.contains(&format!("\"{needle}\"")))
        .map(|(i, _)| i + 1)
        .unwrap_or(start + 1)
}

/// Line (1-based) where the parameter `key` is assigned in the sweep (0 if not found).
fn param_line(text: &str, key: &str) -> usize {
    let start = text.lines().position(|l| l.trim_start().starts_with("[sweep")).unwrap_or(0);
    text.lines().enumerate().skip(start).find(|(_, l)| is_key_line(l, key)).map(|(i, _)| i + 1).unwrap_or(0)
}

fn is_key_line(l: &str, key: &str) -> bool {
    let t = l.trim_start();
    let rest = if let Some(r) = t.strip_prefix(&format!("\"{key}\"")).or_else(|| t.strip_prefix(&format!("'{key}'"))) {
        r
    } else if let Some(r) = t.strip_prefix(key) {
        r
    } else {
        return false;
    };
    rest.trim_start().starts_with('=')
}

/// FNV-1a of a text, hex (the hash `Study::hash` uses).
pub fn fnv_hex(text: &str) -> String {
    let mut h: u64 = 0xcbf29ce484222325;
    for b in text.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    format!("{h:016x}")
}

/// Machine key of a study tree: everything but the hybrid design, the names, the output
/// options, the sweep and the speed.
pub fn machine_key(tree: &toml::Table) -> String {
    let mut t = tree.clone();
    for k in ["study", "output", "hybrid", "sweep"] {
        t.remove(k);
    }
    if let Some(toml::Value::Table(m)) = t.get_mut("machine") {
        m.remove("speed_rpm");
    }
    fnv_hex(&toml::Value::Table(t).to_string())
}

// ---------------------------------------------------------------------------------------
// Random numbers and samplers

/// SplitMix64 (Steele, Lea & Flood 2014): tiny, seedable, statistically sound for
/// permutations and jitter.
#[derive(Debug, Clone)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e3779b97f4a7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1) with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform integer in 0..n (n > 0), by rejection (no modulo bias).
    pub fn below(&mut self, n: usize) -> usize {
        let n = n as u64;
        let zone = u64::MAX - u64::MAX % n;
        loop {
            let v = self.next_u64();
            if v < zone {
                return (v % n) as usize;
            }
        }
    }
}

/// Latin hypercube: `n` points in [0,1)^`dims`; in every dimension each stratum
/// [k/n, (k+1)/n) holds exactly one point.
pub fn latin_hypercube(n: usize, dims: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = SplitMix64::new(seed ^ 0x4c48_5300_0000_0000);
    let mut out = vec![vec![0.0; dims]; n];
    for d in 0..dims {
        // Fisher–Yates permutation of the strata.
        let mut perm: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            perm.swap(i, rng.below(i + 1));
        }
        for (i, p) in out.iter_mut().enumerate() {
            p[d] = (perm[i] as f64 + rng.next_f64()) / n as f64;
        }
    }
    out
}

/// Joe & Kuo (2008) `new-joe-kuo-6.21201`, dimensions 2–32: (s, a, m_1…m_s).
const JOE_KUO: [(u32, u32, &[u32]); 31] = [
    (1, 0, &[1]),
    (2, 1, &[1, 3]),
    (3, 1, &[1, 3, 1]),
    (3, 2, &[1, 1, 1]),
    (4, 1, &[1, 1, 3, 3]),
    (4, 4, &[1, 3, 5, 13]),
    (5, 2, &[1, 1, 5, 5, 17]),
    (5, 4, &[1, 1, 5, 5, 5]),
    (5, 7, &[1, 1, 7, 11, 19]),
    (5, 11, &[1, 1, 5, 1, 1]),
    (5, 13, &[1, 1, 1, 3, 11]),
    (5, 14, &[1, 3, 5, 5, 31]),
    (6, 1, &[1, 3, 3, 9, 7, 49]),
    (6, 13, &[1, 1, 1, 15, 21, 21]),
    (6, 16, &[1, 3, 1, 13, 27, 49]),
    (6, 19, &[1, 1, 1, 15, 7, 5]),
    (6, 22, &[1, 3, 1, 15, 13, 25]),
    (6, 25, &[1, 1, 5, 5, 19, 61]),
    (7, 1, &[1, 3, 7, 11, 23, 15, 103]),
    (7, 4, &[1, 3, 7, 13, 13, 15, 69]),
    (7, 7, &[1, 1, 3, 13, 7, 35, 63]),
    (7, 8, &[1, 3, 5, 9, 1, 25, 53]),
    (7, 14, &[1, 3, 1, 13, 9, 35, 107]),
    (7, 19, &[1, 3, 1, 5, 27, 61, 31]),
    (7, 21, &[1, 1, 5, 11, 19, 41, 61]),
    (7, 28, &[1, 3, 5, 3, 3, 13, 69]),
    (7, 31, &[1, 1, 7, 13, 1, 19, 1]),
    (7, 32, &[1, 3, 7, 5, 13, 19, 59]),
    (7, 37, &[1, 1, 3, 9, 25, 29, 41]),
    (7, 41, &[1, 3, 5, 13, 23, 1, 55]),
    (7, 42, &[1, 3, 7, 3, 13, 59, 17]),
];

/// Most Sobol' dimensions available (1 + the table's rows).
pub const SOBOL_MAX_DIMS: usize = 1 + JOE_KUO.len();

/// 32 direction numbers V_1…V_32 (scaled by 2^32) of Sobol' dimension `d` (0-based).
fn sobol_directions(d: usize) -> [u32; 32] {
    let mut v = [0u32; 32];
    if d == 0 {
        for (k, vk) in v.iter_mut().enumerate() {
            *vk = 1u32 << (31 - k);
        }
        return v;
    }
    let (s, a, m) = JOE_KUO[d - 1];
    let s = s as usize;
    for k in 0..32 {
        if k < s {
            v[k] = m[k] << (31 - k);
        } else {
            let mut x = v[k - s] ^ (v[k - s] >> s);
            for l in 1..s {
                if (a >> (s - 1 - l)) & 1 == 1 {
                    x ^= v[k - l];
                }
            }
            v[k] = x;
        }
    }
    v
}

/// The first `n` points of the `dims`-dimensional Sobol' sequence (Gray-code order,
/// Antonov–Saleev), each coordinate XOR-shifted by a seeded random 32-bit word (a digital
/// shift: points stay a (t, m, s)-net in base 2, the design varies with the seed).
/// `dims` ≤ [`SOBOL_MAX_DIMS`].
pub fn sobol(n: usize, dims: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = SplitMix64::new(seed ^ 0x534f_424f_4c00_0000);
    let shift: Vec<u32> = (0..dims).map(|_| (rng.next_u64() >> 32) as u32).collect();
    sobol_words(n, dims).into_iter().map(|x| x.iter().zip(&shift).map(|(xd, sd)| (xd ^ sd) as f64 / 4294967296.0).collect()).collect()
}

/// The unshifted Sobol' points (Joe & Kuo's `sobol.cc` output, starting at the origin).
pub fn sobol_raw(n: usize, dims: usize) -> Vec<Vec<f64>> {
    sobol_words(n, dims).into_iter().map(|x| x.iter().map(|&xd| xd as f64 / 4294967296.0).collect()).collect()
}

fn sobol_words(n: usize, dims: usize) -> Vec<Vec<u32>> {
    assert!(dims <= SOBOL_MAX_DIMS, "sobol: at most {SOBOL_MAX_DIMS} dimensions");
    let dirs: Vec<[u32; 32]> = (0..dims).map(sobol_directions).collect();
    let mut x = vec![0u32; dims];
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        if i > 0 {
            // Rightmost zero bit of i − 1 picks the direction number.
            let c = (!(i - 1)).trailing_zeros() as usize;
            for (xd, vd) in x.iter_mut().zip(&dirs) {
                *xd ^= vd[c.min(31)];
            }
        }
        out.push(x.clone());
    }
    out
}

// ---------------------------------------------------------------------------------------
// Constraints

#[derive(Debug, Clone, PartialEq)]
enum Expr {
    Num(f64),
    Str(String),
    None,
    Var(usize),
    Neg(Box<Expr>),
    Bin(char, Box<Expr>, Box<Expr>),
    Cmp(&'static str, Box<Expr>, Box<Expr>),
    And(Box<Expr>, Box<Expr>),
    Or(Box<Expr>, Box<Expr>),
    Not(Box<Expr>),
}

#[derive(Debug, Clone, PartialEq)]
enum Val {
    Num(f64),
    Str(String),
    None,
    Bool(bool),
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Num(f64),
    Str(String),
    Ident(String),
    Op(&'static str),
}

fn lex(s: &str) -> Result<Vec<(Tok, usize)>, String> {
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
            out.push((Tok::Num(t.parse().map_err(|_| format!("bad number '{t}' at column {col}"))?), col));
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
                return Err(format!("unterminated string at column {col}"));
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
                        _ => return Err(format!("unexpected '{c}' at column {col}")),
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

struct Parser<'a> {
    toks: Vec<(Tok, usize)>,
    pos: usize,
    names: &'a [String],
    len: usize,
}

impl Parser<'_> {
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
    fn or(&mut self) -> Result<Expr, String> {
        let mut l = self.and()?;
        while self.peek_op() == Some("or") {
            self.pos += 1;
            l = Expr::Or(Box::new(l), Box::new(self.and()?));
        }
        Ok(l)
    }
    fn and(&mut self) -> Result<Expr, String> {
        let mut l = self.not()?;
        while self.peek_op() == Some("and") {
            self.pos += 1;
            l = Expr::And(Box::new(l), Box::new(self.not()?));
        }
        Ok(l)
    }
    fn not(&mut self) -> Result<Expr, String> {
        if self.peek_op() == Some("not") {
            self.pos += 1;
            return Ok(Expr::Not(Box::new(self.not()?)));
        }
        self.cmp()
    }
    fn cmp(&mut self) -> Result<Expr, String> {
        let l = self.sum()?;
        if let Some(op @ ("<" | "<=" | ">" | ">=" | "==" | "!=")) = self.peek_op() {
            self.pos += 1;
            let r = self.sum()?;
            return Ok(Expr::Cmp(op, Box::new(l), Box::new(r)));
        }
        Ok(l)
    }
    fn sum(&mut self) -> Result<Expr, String> {
        let mut l = self.prod()?;
        while let Some(op @ ("+" | "-")) = self.peek_op() {
            self.pos += 1;
            l = Expr::Bin(op.chars().next().unwrap(), Box::new(l), Box::new(self.prod()?));
        }
        Ok(l)
    }
    fn prod(&mut self) -> Result<Expr, String> {
        let mut l = self.unary()?;
        while let Some(op @ ("*" | "/")) = self.peek_op() {
            self.pos += 1;
            l = Expr::Bin(op.chars().next().unwrap(), Box::new(l), Box::new(self.unary()?));
        }
        Ok(l)
    }
    fn unary(&mut self) -> Result<Expr, String> {
        if self.peek_op() == Some("-") {
            self.pos += 1;
            return Ok(Expr::Neg(Box::new(self.unary()?)));
        }
        self.atom()
    }
    fn atom(&mut self) -> Result<Expr, String> {
        let col = self.col();
        let Some((t, _)) = self.toks.get(self.pos).cloned() else {
            return Err(format!("expected a value at column {col} (end of expression)"));
        };
        self.pos += 1;
        match t {
            Tok::Num(v) => Ok(Expr::Num(v)),
            Tok::Str(s) => Ok(Expr::Str(s)),
            Tok::Ident(w) if w == "none" => Ok(Expr::None),
            Tok::Ident(w) if !matches!(w.as_str(), "and" | "or" | "not") => match self.names.iter().position(|n| *n == w) {
                Some(i) => Ok(Expr::Var(i)),
                None => Err(format!("unknown parameter '{w}' at column {col} (parameters: {})", self.names.join(", "))),
            },
            Tok::Op("(") => {
                let e = self.or()?;
                if self.peek_op() != Some(")") {
                    return Err(format!("expected ')' at column {}", self.col()));
                }
                self.pos += 1;
                Ok(e)
            }
            _ => Err(format!("expected a value at column {col}")),
        }
    }
}

/// A parsed constraint over the sweep's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Constraint {
    pub text: String,
    expr: Expr,
}

impl Constraint {
    /// Parses `text`; `names` are the parameters it may use (by position).
    pub fn parse(text: &str, names: &[String]) -> Result<Constraint, String> {
        let toks = lex(text)?;
        let mut p = Parser { toks, pos: 0, names, len: text.chars().count() };
        let expr = p.or()?;
        if p.pos != p.toks.len() {
            return Err(format!("unexpected text at column {}", p.col()));
        }
        if !matches!(expr, Expr::Cmp(..) | Expr::And(..) | Expr::Or(..) | Expr::Not(..)) {
            return Err("expected a comparison (<, <=, >, >=, ==, !=), e.g. \"p_high_mpa > p_low_mpa\"".into());
        }
        Ok(Constraint { text: text.to_string(), expr })
    }

    /// Whether the point `values` satisfies the constraint.
    pub fn holds(&self, values: &[Level]) -> Result<bool, String> {
        match eval(&self.expr, values)? {
            Val::Bool(b) => Ok(b),
            v => Err(format!("evaluates to {v:?}, not true/false")),
        }
    }
}

fn eval(e: &Expr, x: &[Level]) -> Result<Val, String> {
    let b = |v: Val| match v {
        Val::Bool(b) => Ok(b),
        v => Err(format!("{v:?} is not true/false")),
    };
    Ok(match e {
        Expr::Num(v) => Val::Num(*v),
        Expr::Str(s) => Val::Str(s.clone()),
        Expr::None => Val::None,
        Expr::Var(i) => match &x[*i] {
            Level::None => Val::None,
            Level::Str(s) => Val::Str(s.clone()),
            Level::Bool(v) => Val::Bool(*v),
            l => Val::Num(l.num().expect("numeric level")),
        },
        Expr::Neg(a) => match eval(a, x)? {
            Val::Num(v) => Val::Num(-v),
            Val::None => Val::None,
            v => return Err(format!("cannot negate {v:?}")),
        },
        Expr::Bin(op, a, c) => match (eval(a, x)?, eval(c, x)?) {
            (Val::Num(p), Val::Num(q)) => Val::Num(match op {
                '+' => p + q,
                '-' => p - q,
                '*' => p * q,
                _ => p / q,
            }),
            (Val::None, _) | (_, Val::None) => Val::None,
            (p, q) => return Err(format!("cannot compute {p:?} {op} {q:?}")),
        },
        Expr::Cmp(op, a, c) => {
            let (p, q) = (eval(a, x)?, eval(c, x)?);
            Val::Bool(match (op, &p, &q) {
                (&"==", _, _) => p == q,
                (&"!=", _, _) => p != q,
                // An absent parameter satisfies every ordering: the constraint does not apply.
                (_, Val::None, _) | (_, _, Val::None) => true,
                (_, Val::Num(p), Val::Num(q)) => match *op {
                    "<" => p < q,
                    "<=" => p <= q,
                    ">" => p > q,
                    _ => p >= q,
                },
                _ => return Err(format!("cannot order {p:?} {op} {q:?}")),
            })
        }
        Expr::And(a, c) => Val::Bool(b(eval(a, x)?)? && b(eval(c, x)?)?),
        Expr::Or(a, c) => Val::Bool(b(eval(a, x)?)? || b(eval(c, x)?)?),
        Expr::Not(a) => Val::Bool(!b(eval(a, x)?)?),
    })
}

// ---------------------------------------------------------------------------------------
// Resolution

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ParamSpec {
    values: Option<Vec<toml::Value>>,
    min: Option<f64>,
    max: Option<f64>,
    steps: Option<usize>,
    step: Option<f64>,
    #[serde(default)]
    log: bool,
    #[serde(default)]
    integer: bool,
}

struct Ctx<'a> {
    text: &'a str,
    file: &'a str,
}

impl Ctx<'_> {
    fn err(&self, line: usize, field: &str, message: String) -> StudyError {
        StudyError::Sweep { file: self.file.to_string(), line, field: field.to_string(), message }
    }
    fn range(&self, line: usize, field: &str, value: String, allowed: String) -> StudyError {
        StudyError::Range { file: self.file.to_string(), line, field: field.to_string(), value, allowed }
    }
}

fn parse_param(ctx: &Ctx, name: &str, spec: &toml::Value, sampler: Sampler) -> Result<Param, StudyError> {
    let line = param_line(ctx.text, name);
    let field = format!("sweep.parameters.{name}");
    let target = if let Some(k) = name.strip_prefix("orifice_angle_").and_then(|r| r.strip_suffix("_deg")).and_then(|k| k.parse::<usize>().ok()) {
        if !(1..=9).contains(&k) {
            return Err(ctx.range(line, &field, name.into(), "orifice_angle_<k>_deg with 1 ≤ k ≤ 9".into()));
        }
        Target::OrificeAngle(k)
    } else {
        match name {
            "aspect_ratio" => Target::AspectRatio,
            "rule" => Target::Rule,
            "p_high_mpa" => Target::PHigh,
            "p_low_mpa" => Target::PLow,
            _ => {
                let path = ALIASES.iter().find(|a| a.0 == name).map(|a| a.1).unwrap_or(name);
                let segs: Vec<String> = path.split('.').map(str::to_string).collect();
                if segs.len() < 2 || !SECTIONS.contains(&segs[0].as_str()) || segs.iter().any(|s| s.is_empty()) {
                    return Err(ctx.err(
                        line,
                        &field,
                        format!(
                            "unknown sweep parameter '{name}': use a settings path starting with {} (e.g. bearing.clearance_m), or one of {}, aspect_ratio, orifice_angle_<k>_deg, rule, p_high_mpa, p_low_mpa",
                            SECTIONS.join(".|") + ".",
                            ALIASES.iter().map(|a| a.0).collect::<Vec<_>>().join(", ")
                        ),
                    ));
                }
                Target::Path(segs)
            }
        }
    };
    let section = match &target {
        Target::Path(p) => p[0].clone(),
        Target::AspectRatio => "bearing".into(),
        _ => "hybrid".into(),
    };
    let spec: ParamSpec = match spec {
        toml::Value::Array(a) => ParamSpec { values: Some(a.clone()), min: None, max: None, steps: None, step: None, log: false, integer: false },
        v => v.clone().try_into().map_err(|e: toml::de::Error| ctx.err(line, &field, format!("expected {{ values = [...] }}, {{ min, max, steps }}, {{ min, max, step }} or {{ min, max }}: {}", e.message())))?,
    };
    let angle = matches!(target, Target::OrificeAngle(_));
    let levels = if let Some(vals) = &spec.values {
        if spec.min.is_some() || spec.max.is_some() || spec.steps.is_some() || spec.step.is_some() {
            return Err(ctx.err(line, &field, "give either values or min/max, not both".into()));
        }
        if vals.is_empty() {
            return Err(ctx.range(line, &field, "[]".into(), "at least one value".into()));
        }
        let mut out = vec![];
        for v in vals {
            out.push(match v {
                toml::Value::Integer(i) => Level::Int(*i),
                toml::Value::Float(f) => Level::Num(*f),
                toml::Value::String(s) if angle && s == "none" => Level::None,
                toml::Value::String(s) => Level::Str(s.clone()),
                toml::Value::Boolean(b) => Level::Bool(*b),
                other => return Err(ctx.range(line, &field, other.to_string(), "numbers, strings or booleans".into())),
            });
        }
        Levels::Discrete(out)
    } else {
        let (Some(min), Some(max)) = (spec.min, spec.max) else {
            return Err(ctx.err(line, &field, "needs values = [...] or both min and max".into()));
        };
        if !(min.is_finite() && max.is_finite() && max >= min) {
            return Err(ctx.range(line, &field, format!("{{ min = {min}, max = {max} }}"), "finite min ≤ max".into()));
        }
        if spec.log && !(min > 0.0) {
            return Err(ctx.range(line, &field, format!("{{ min = {min} }}"), "min > 0 with log = true".into()));
        }
        let map = |t: f64| if spec.log { min * (max / min).powf(t) } else { min + t * (max - min) };
        let fix = |v: f64| if spec.integer { Level::Int(v.round() as i64) } else { Level::from_f64(v) };
        match (spec.steps, spec.step) {
            (Some(_), Some(_)) => return Err(ctx.err(line, &field, "give steps or step, not both".into())),
            (Some(n), None) => {
                if !(1..=100_000).contains(&n) || (n == 1 && max != min) {
                    return Err(ctx.range(line, &field, format!("steps = {n}"), "2 ≤ steps ≤ 100000 (1 only when min = max)".into()));
                }
                // Round generated levels to 12 significant digits so 0.1 + 2·0.05 reads 0.2.
                Levels::Discrete((0..n).map(|i| fix(round_sig(map(if n == 1 { 0.0 } else { i as f64 / (n - 1) as f64 })))).collect())
            }
            (None, Some(st)) => {
                if spec.log || !(st > 0.0) || (max - min) / st > 100_000.0 {
                    return Err(ctx.range(line, &field, format!("step = {st}"), "step > 0, at most 100000 levels, not with log".into()));
                }
                let n = ((max - min) / st * (1.0 + 1e-12)).floor() as usize + 1;
                Levels::Discrete((0..n).map(|i| fix(round_sig(min + i as f64 * st))).collect())
            }
            (None, None) => {
                if sampler == Sampler::Factorial {
                    return Err(ctx.err(line, &field, "a factorial sweep needs discrete levels: add steps = N or step = Δ (or use sampler = \"lhs\"/\"sobol\")".into()));
                }
                Levels::Range { min, max, log: spec.log, integer: spec.integer }
            }
        }
    };
    let categorical = match &levels {
        Levels::Discrete(v) => v.iter().any(|l| matches!(l, Level::Str(_) | Level::Bool(_))),
        Levels::Range { .. } => false,
    };
    let design_level = section == "hybrid";
    Ok(Param { name: name.to_string(), column: String::new(), design_level, section, categorical, target, levels, line })
}

fn round_sig(v: f64) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    let e = 11 - v.abs().log10().floor() as i32;
    let s = 10f64.powi(e);
    if s.is_finite() && s > 0.0 { (v * s).round() / s } else { v }
}

/// Writes `v` at `path` (creating tables on the way).
fn set_path(tree: &mut toml::Table, path: &[String], v: toml::Value) -> Result<(), String> {
    let mut t = tree;
    for (i, seg) in path[..path.len() - 1].iter().enumerate() {
        let e = t.entry(seg.clone()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = match e {
            toml::Value::Table(t) => t,
            _ => return Err(format!("{} is not a table", path[..=i].join("."))),
        };
    }
    t.insert(path[path.len() - 1].clone(), v);
    Ok(())
}

fn num_at(tree: &toml::Table, sec: &str, key: &str) -> Option<f64> {
    match tree.get(sec)?.get(key)? {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// The study tree of one point: the file's tree with the point's values written in.
fn apply(base: &toml::Table, params: &[Param], values: &[Level]) -> Result<toml::Table, (usize, String)> {
    let mut t = base.clone();
    t.remove("sweep");
    for (i, (p, v)) in params.iter().zip(values).enumerate() {
        if let Target::Path(path) = &p.target {
            let tv = v.to_toml().ok_or((i, "\"none\" is only for orifice_angle_<k>_deg".to_string()))?;
            set_path(&mut t, path, tv).map_err(|m| (i, m))?;
        }
    }
    for (i, (p, v)) in params.iter().zip(values).enumerate() {
        if p.target == Target::AspectRatio {
            let lambda = v.num().ok_or((i, format!("aspect_ratio = {v} is not a number")))?;
            let r = num_at(&t, "bearing", "radius_m").ok_or((i, "aspect_ratio needs bearing.radius_m".to_string()))?;
            set_path(&mut t, &["bearing".to_string(), "width_m".to_string()], toml::Value::Float(2.0 * r * lambda)).map_err(|m| (i, m))?;
        }
    }
    let design: Vec<usize> = (0..params.len()).filter(|&i| !matches!(params[i].target, Target::Path(_) | Target::AspectRatio)).collect();
    if design.is_empty() {
        return Ok(t);
    }
    let Some(toml::Value::Table(h)) = t.get_mut("hybrid") else {
        return Err((design[0], "design parameters need a [hybrid] section (land_ratio, orifice_diameter_m, orifice_length_m)".into()));
    };
    let mut angles: Vec<(usize, f64)> = vec![];
    let (mut rule, mut hi, mut lo, mut has_rule_params, mut has_angles) = (None, None, None, false, false);
    for &i in &design {
        let v = &values[i];
        let num = |v: &Level| v.num().ok_or((i, format!("{} = {v} is not a number", params[i].name)));
        match params[i].target {
            Target::OrificeAngle(k) => {
                has_angles = true;
                if *v != Level::None {
                    angles.push((k, num(v)?));
                }
            }
            Target::Rule => {
                has_rule_params = true;
                match v {
                    Level::Str(s) => rule = Some(s.clone()),
                    _ => return Err((i, format!("rule = {v}: expected a preset name (R1, R2, R3, R4, HRC, …)"))),
                }
            }
            Target::PHigh => {
                has_rule_params = true;
                hi = Some(num(v)?)
            }
            Target::PLow => {
                has_rule_params = true;
                lo = Some(num(v)?)
            }
            _ => {}
        }
    }
    if has_angles {
        angles.sort_by_key(|a| a.0);
        if angles.is_empty() {
            let i = design.iter().copied().find(|&i| matches!(params[i].target, Target::OrificeAngle(_))).unwrap_or(0);
            return Err((i, "every orifice_angle_<k>_deg is \"none\": a candidate needs at least one row (constrain it away, e.g. \"orifice_angle_1_deg != none\")".into()));
        }
        let name = angles.iter().map(|a| round_sig(a.1).to_string()).collect::<Vec<_>>().join("+");
        let mut l = toml::Table::new();
        l.insert("name".into(), toml::Value::String(name));
        l.insert("angles_deg".into(), toml::Value::Array(angles.iter().map(|a| toml::Value::Float(a.1)).collect()));
        h.insert("layouts".into(), toml::Value::Array(vec![toml::Value::Table(l)]));
        h.remove("cases");
    }
    if has_rule_params {
        let Some(name) = rule else {
            let i = design.iter().copied().find(|&i| matches!(params[i].target, Target::PHigh | Target::PLow)).unwrap_or(0);
            return Err((i, "p_high_mpa / p_low_mpa are swept without rule: add rule = { values = [\"R1\"] } (or the presets wanted)".into()));
        };
        let mut r = toml::Table::new();
        r.insert("kind".into(), toml::Value::String("preset".into()));
        r.insert("name".into(), toml::Value::String(name));
        if let Some(v) = hi {
            r.insert("p_high_mpa".into(), toml::Value::Float(v));
        }
        if let Some(v) = lo {
            r.insert("p_low_mpa".into(), toml::Value::Float(v));
        }
        h.insert("rules".into(), toml::Value::Array(vec![toml::Value::Table(r)]));
        h.remove("rule_grid");
        h.remove("cases");
    }
    Ok(t)
}

/// Points of the design (one level per parameter), before constraints.
fn sample(sw: &SweepSection, params: &[Param], axes: &[Vec<usize>], ctx: &Ctx) -> Result<Vec<Vec<Level>>, StudyError> {
    let level_at = |p: &Param, u: f64| -> Level {
        match &p.levels {
            Levels::Discrete(v) => v[((u * v.len() as f64) as usize).min(v.len() - 1)].clone(),
            Levels::Range { min, max, log, integer } => {
                let x = if *log { min * (max / min).powf(u) } else { min + u * (max - min) };
                if *integer { Level::Int(x.round() as i64) } else { Level::Num(x) }
            }
        }
    };
    let line = sweep_line(ctx.text, "sampler");
    match sw.sampler {
        Sampler::Factorial => {
            if sw.samples.is_some() {
                return Err(ctx.err(sweep_line(ctx.text, "samples"), "sweep.samples", "samples is for lhs/sobol; a factorial sweep takes every combination".into()));
            }
            let counts: Vec<usize> = axes.iter().map(|a| params[a[0]].levels.count().expect("factorial levels are discrete")).collect();
            let total = counts.iter().try_fold(1usize, |acc, &n| acc.checked_mul(n).filter(|&t| t <= MAX_POINTS));
            let Some(total) = total else {
                return Err(ctx.range(line, "sweep.parameters", format!("{} combinations", counts.iter().map(|n| n.to_string()).collect::<Vec<_>>().join("×")), format!("at most {MAX_POINTS} points")));
            };
            let mut out = Vec::with_capacity(total);
            let mut idx = vec![0usize; axes.len()];
            for _ in 0..total {
                let mut pt = vec![Level::None; params.len()];
                for (a, ax) in axes.iter().enumerate() {
                    for &p in ax {
                        let Levels::Discrete(v) = &params[p].levels else { unreachable!() };
                        pt[p] = v[idx[a]].clone();
                    }
                }
                out.push(pt);
                // Odometer: the last axis runs fastest.
                for a in (0..axes.len()).rev() {
                    idx[a] += 1;
                    if idx[a] < counts[a] {
                        break;
                    }
                    idx[a] = 0;
                }
            }
            Ok(out)
        }
        s => {
            let sl = sweep_line(ctx.text, "samples");
            let n = sw.samples.ok_or_else(|| ctx.err(line, "sweep.samples", format!("sampler = \"{}\" needs samples = N", s.as_str())))?;
            if !(1..=MAX_POINTS).contains(&n) {
                return Err(ctx.range(sl, "sweep.samples", n.to_string(), format!("1 ≤ samples ≤ {MAX_POINTS}")));
            }
            let u = if s == Sampler::Lhs {
                latin_hypercube(n, axes.len(), sw.seed)
            } else {
                if axes.len() > SOBOL_MAX_DIMS {
                    return Err(ctx.range(line, "sweep.parameters", format!("{} dimensions", axes.len()), format!("at most {SOBOL_MAX_DIMS} for sobol (zip parameters or use lhs)")));
                }
                sobol(n, axes.len(), sw.seed)
            };
            Ok(u.iter()
                .map(|row| {
                    let mut pt = vec![Level::None; params.len()];
                    for (a, ax) in axes.iter().enumerate() {
                        for &p in ax {
                            pt[p] = level_at(&params[p], row[a]);
                        }
                    }
                    pt
                })
                .collect())
        }
    }
}

/// The study field a validation error names, for the parameter that writes it.
fn writes_field(p: &Param, field: &str) -> bool {
    match &p.target {
        Target::Path(path) => field == path.join("."),
        Target::AspectRatio => field == "bearing.width_m",
        Target::OrificeAngle(_) => field == "angles_deg",
        _ => false,
    }
}

/// Resolves the `[sweep]` of a study parsed from `text` (`base` is that study, already
/// validated): samples, constrains, and parses + validates every kept candidate.
pub fn resolve(base: &Study, text: &str, file: &str) -> Result<ResolvedDesign, StudyError> {
    let ctx = Ctx { text, file };
    let sw = base.sweep.as_ref().expect("resolve needs a [sweep]");
    let tree: toml::Table = toml::from_str(text).map_err(|e| StudyError::Parse { file: file.into(), message: e.to_string() })?;
    if sw.parameters.is_empty() {
        return Err(ctx.err(sweep_line(text, "parameters"), "sweep.parameters", "no parameters: add e.g. \"bearing.clearance_m\" = { values = [20e-6, 30e-6] }".into()));
    }
    // File order (the table's own order is alphabetical): the factorial's first parameter
    // varies slowest, and each parameter's dimension under lhs/sobol follows the file.
    let mut named: Vec<(&String, &toml::Value)> = sw.parameters.iter().collect();
    named.sort_by_key(|(name, _)| param_line(text, name));
    let mut params = vec![];
    for (name, spec) in named {
        params.push(parse_param(&ctx, name, spec, sw.sampler)?);
    }
    // Columns: last path segment unless two parameters share it.
    let last = |p: &Param| match &p.target {
        Target::Path(s) => s.last().cloned().unwrap_or_default(),
        _ => p.name.clone(),
    };
    let lasts: Vec<String> = params.iter().map(last).collect();
    for (i, p) in params.iter_mut().enumerate() {
        let dup = lasts.iter().filter(|l| **l == lasts[i]).count() > 1;
        p.column = if dup { p.name.replace('.', "_") } else { lasts[i].clone() };
    }
    for (i, p) in params.iter().enumerate() {
        if let Some(j) = params[..i].iter().position(|q| q.target == p.target) {
            return Err(ctx.err(p.line, &format!("sweep.parameters.{}", p.name), format!("sets the same setting as {}", params[j].name)));
        }
    }
    // Axes: zip groups, then every other parameter on its own, in parameter order.
    let names: Vec<String> = params.iter().map(|p| p.name.clone()).collect();
    let mut group_of: Vec<Option<usize>> = vec![None; params.len()];
    for (g, z) in sw.zip.iter().enumerate() {
        let zl = sweep_line(text, "zip");
        let field = format!("sweep.zip[{g}]");
        if z.len() < 2 {
            return Err(ctx.err(zl, &field, "a zip group needs at least two parameters".into()));
        }
        let mut n = None;
        for name in z {
            let Some(i) = names.iter().position(|x| x == name) else {
                return Err(ctx.err(zl, &field, format!("unknown parameter '{name}' (parameters: {})", names.join(", "))));
            };
            if group_of[i].is_some() {
                return Err(ctx.err(zl, &field, format!("'{name}' is in two zip groups")));
            }
            let Some(c) = params[i].levels.count() else {
                return Err(ctx.err(zl, &field, format!("'{name}' has a continuous range; zipped parameters need discrete levels (values or steps)")));
            };
            if n.is_some_and(|n| n != c) {
                return Err(ctx.range(zl, &field, format!("{} levels of {name}", c), format!("{} levels, as the group's first parameter {}", n.unwrap(), z[0])));
            }
            n = Some(c);
            group_of[i] = Some(g);
        }
    }
    let mut axes: Vec<Vec<usize>> = vec![];
    let mut seen = vec![false; sw.zip.len()];
    for i in 0..params.len() {
        match group_of[i] {
            None => axes.push(vec![i]),
            Some(g) if !seen[g] => {
                seen[g] = true;
                axes.push((0..params.len()).filter(|&j| group_of[j] == Some(g)).collect());
            }
            _ => {}
        }
    }
    let constraints: Vec<Constraint> = sw
        .constraints
        .iter()
        .enumerate()
        .map(|(k, c)| Constraint::parse(c, &names).map_err(|m| ctx.err(sweep_line(text, c), &format!("sweep.constraints[{k}] = \"{c}\""), m)))
        .collect::<Result<_, _>>()?;
    // Each setting path on its own: an unknown field or a wrong type names its parameter.
    for p in &params {
        if let Target::Path(path) = &p.target {
            let probe = match &p.levels {
                Levels::Discrete(v) => v.clone(),
                Levels::Range { min, max, .. } => vec![Level::Num(*min), Level::Num(*max)],
            };
            for v in probe {
                let mut t = tree.clone();
                t.remove("sweep");
                let Some(tv) = v.to_toml() else { continue };
                set_path(&mut t, path, tv).map_err(|m| ctx.err(p.line, &format!("sweep.parameters.{}", p.name), m))?;
                let r: Result<Study, toml::de::Error> = toml::Value::Table(t).try_into();
                r.map_err(|e| ctx.err(p.line, &format!("sweep.parameters.{}", p.name), format!("{} = {v}: {}", path.join("."), e.message())))?;
            }
        }
    }
    let points = sample(sw, &params, &axes, &ctx)?;
    let n_points = points.len();
    let mut kept = vec![];
    for (k, pt) in points.into_iter().enumerate() {
        let mut ok = true;
        for (ci, c) in constraints.iter().enumerate() {
            if !c.holds(&pt).map_err(|m| ctx.err(sweep_line(text, &c.text), &format!("sweep.constraints[{ci}] = \"{}\"", c.text), format!("{m} at point {k}")))? {
                ok = false;
                break;
            }
        }
        if ok {
            kept.push((k, pt));
        }
    }
    let dropped = n_points - kept.len();
    let describe = |pt: &[Level]| params.iter().zip(pt).map(|(p, v)| format!("{} = {v}", p.name)).collect::<Vec<_>>().join(", ");
    let mut candidates = Vec::with_capacity(kept.len());
    for (k, pt) in kept {
        let t = apply(&tree, &params, &pt).map_err(|(i, m)| ctx.err(params[i].line, &format!("sweep.parameters.{}", params[i].name), format!("point {k} ({}): {m}", describe(&pt))))?;
        let key = machine_key(&t);
        let mut s: Study = toml::Value::Table(t)
            .try_into()
            .map_err(|e: toml::de::Error| ctx.err(sweep_line(text, "parameters"), "sweep", format!("point {k} ({}): {}", describe(&pt), e.message())))?;
        s.validate(text, file).map_err(|e| match e {
            StudyError::Range { field, value, allowed, line, .. } => match params.iter().position(|p| writes_field(p, &field)) {
                Some(i) => {
                    let written = params[i].target != Target::AspectRatio && !matches!(params[i].target, Target::OrificeAngle(_));
                    let allowed = if written { allowed } else { format!("{allowed} ({field} = {value})") };
                    let shown = if written { value } else { format!("{}", pt[i]) };
                    ctx.range(params[i].line, &format!("sweep.parameters.{}", params[i].name), shown, format!("{allowed} [point {k}]"))
                }
                None => ctx.range(line, &field, value, format!("{allowed} [sweep point {k}: {}]", describe(&pt))),
            },
            StudyError::Parse { message, .. } => ctx.err(sweep_line(text, "parameters"), "sweep", format!("point {k} ({}): {message}", describe(&pt))),
            other => other,
        })?;
        let designs_swept = params.iter().any(|p| matches!(p.target, Target::OrificeAngle(_) | Target::Rule));
        if designs_swept && s.designs().iter().all(|d| d.rows.is_empty()) {
            return Err(ctx.err(
                sweep_line(text, "parameters"),
                "sweep",
                format!("point {k} ({}) has no hybrid design: sweep both the rows (orifice_angle_<k>_deg or hybrid.layouts) and the rule (rule or hybrid.rules)", describe(&pt)),
            ));
        }
        s.source = base.source.clone();
        candidates.push(Candidate { point: k, values: pt, study: Arc::new(s), machine_key: key });
    }
    Ok(ResolvedDesign { sampler: sw.sampler, seed: sw.seed, points: n_points, dropped, params, candidates })
}

impl ResolvedDesign {
    /// The summary columns of a candidate: every parameter, numeric ones as f64 (NaN where
    /// absent), categorical ones as text. `machine_only`: design-level parameters blank
    /// (NaN / "none"), as for a conventional baseline.
    pub fn columns(&self, c: &Candidate, machine_only: bool) -> Vec<(String, crate::results::Value)> {
        use crate::results::Value;
        self.params
            .iter()
            .zip(&c.values)
            .map(|(p, v)| {
                let blank = machine_only && p.design_level;
                let cell = if p.categorical {
                    Value::Str(if blank || *v == Level::None { "none".into() } else { v.to_string().trim_matches('"').to_string() })
                } else {
                    Value::F64(if blank { f64::NAN } else { v.num().unwrap_or(f64::NAN) })
                };
                (p.column.clone(), cell)
            })
            .collect()
    }

    /// The candidate's study as run: sections the sweep does not write come from `study`
    /// (so in-memory overrides such as `--backend` apply); a written `[film]` keeps
    /// `study`'s backend and solver unless those are swept themselves.
    pub fn candidate_study(&self, study: &Study, c: &Candidate) -> Study {
        let mut s = (*c.study).clone();
        let touched = |sec: &str| self.params.iter().any(|p| p.section == sec);
        let swept = |path: &str| self.params.iter().any(|p| matches!(&p.target, Target::Path(x) if x.join(".") == path));
        s.study = study.study.clone();
        if !touched("machine") {
            s.machine = study.machine.clone();
        }
        if !touched("bearing") {
            s.bearing = study.bearing.clone();
        }
        if !touched("film") {
            s.film = study.film.clone();
        } else {
            if !swept("film.backend") {
                s.film.backend = study.film.backend;
            }
            if !swept("film.solver") {
                s.film.solver = study.film.solver;
            }
        }
        if !touched("integration") {
            s.integration = study.integration.clone();
        }
        if !touched("output") {
            s.output = study.output.clone();
        }
        if !touched("hybrid") {
            s.hybrid = study.hybrid.clone();
        }
        s.sweep = None;
        s.design = None;
        s.source = study.source.clone();
        s
    }

    /// "2220 candidates (3180 dropped by constraints)".
    pub fn count_line(&self) -> String {
        format!("{} candidate{} ({} dropped by constraints)", self.candidates.len(), if self.candidates.len() == 1 { "" } else { "s" }, self.dropped)
    }
}

/// What `plan` found and wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct PlanReport {
    /// Cases with a hybrid design (or every case of a study without `[hybrid]`).
    pub candidates: usize,
    /// Conventional baselines (one per machine and speed).
    pub baselines: usize,
    pub dropped: usize,
    pub cases: usize,
    pub path: std::path::PathBuf,
    pub study_hash: String,
    pub seed: Option<u64>,
}

impl std::fmt::Display for PlanReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} candidates ({} dropped by constraints), {} conventional baseline{}: {} cases", self.candidates, self.dropped, self.baselines, if self.baselines == 1 { "" } else { "s" }, self.cases)
    }
}

/// Counts of a study's cases: (candidates, baselines, dropped).
pub fn counts(study: &Study) -> (usize, usize, usize) {
    let cases = crate::runner::cases(study);
    let baselines = if study.hybrid.is_some() { cases.iter().filter(|c| c.design.rows.is_empty()).count() } else { 0 };
    (cases.len() - baselines, baselines, study.design.as_ref().map_or(0, |d| d.dropped))
}

/// Writes the resolved design — one row per case as `run` would number them, with every
/// parameter — to `<out>/design.parquet` (metadata: study name, hash, sampler, seed,
/// counts), without running anything.
pub fn write_plan(study: &Study, out: &std::path::Path) -> Result<PlanReport, crate::results::ResultsError> {
    use crate::results::{to_frame, write_parquet, ResultsError};
    let cases = crate::runner::cases(study);
    let rows: Vec<crate::results::Row> = cases
        .iter()
        .map(|c| {
            let mut r = crate::runner::design_row(study, c);
            r.set("kind", if study.hybrid.is_some() && c.design.rows.is_empty() { "baseline" } else { "candidate" });
            r
        })
        .collect();
    let (candidates, baselines, dropped) = counts(study);
    let d = study.design.as_deref();
    let meta = vec![
        ("oilfilm_version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
        ("study_name".to_string(), study.study.name.clone()),
        ("study_hash".to_string(), study.hash()),
        ("sampler".to_string(), d.map_or("none", |d| d.sampler.as_str()).to_string()),
        ("seed".to_string(), d.map(|d| d.seed.to_string()).unwrap_or_default()),
        ("points".to_string(), d.map_or(cases.len(), |d| d.points).to_string()),
        ("candidates".to_string(), candidates.to_string()),
        ("dropped".to_string(), dropped.to_string()),
        ("baselines".to_string(), baselines.to_string()),
        ("study_toml".to_string(), study.source.as_ref().map(|s| s.1.clone()).unwrap_or_default()),
    ];
    std::fs::create_dir_all(out).map_err(|source| ResultsError::Io { path: out.to_path_buf(), source })?;
    let path = out.join("design.parquet");
    write_parquet(&path, &mut to_frame(&rows)?, &meta)?;
    Ok(PlanReport { candidates, baselines, dropped, cases: cases.len(), path, study_hash: study.hash(), seed: d.map(|d| d.seed) })
}
