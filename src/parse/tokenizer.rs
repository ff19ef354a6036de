//! Tokenizer for pbrt-v3 files.
//!
//! Token syntax follows pbrt-v3's `Tokenizer::Next`: whitespace is ` \t\r\n`; `#` starts a
//! comment to the end of the line; `[` and `]` are tokens of their own; `"..."` is a string
//! (no newline inside, escapes `\b \f \n \r \t \\ \' \"`); anything else runs up to the next
//! whitespace, quote or bracket and is a *bare* token (a directive name, a number, or a bare
//! `true`/`false`). The scanners for bare tokens, comments and string runs are nom parsers
//! over bytes; the whitespace loop is written by hand because it also counts lines.
//!
//! Locations are cheap: each token records its byte offset, its line number and the offset
//! of its line start (all tracked while skipping whitespace, the only place a newline can
//! be). The column is only computed when a [`FileLoc`] is asked for.

use crate::diag::{excerpt_of, Error, FileLoc, Result};
use nom::bytes::complete::{take_till, take_while1};
use nom::IResult;
use std::borrow::Cow;
use std::cell::Cell;
use std::sync::Arc;

/// What a token is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TokenKind {
    /// A directive name, number or bare bool, as written.
    Bare,
    /// A quoted string; `text` holds its content with escapes decoded.
    Str,
    /// `[`
    Open,
    /// `]`
    Close,
}

/// Where a token starts: byte offset, 1-based line and the byte offset of that line's start.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Pos {
    pub offset: usize,
    pub line: u32,
    pub line_start: usize,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Token<'a> {
    pub kind: TokenKind,
    pub text: Cow<'a, str>,
    pub pos: Pos,
}

/// Streams tokens out of one file's text.
pub struct Tokenizer<'a> {
    text: &'a str,
    pos: usize,
    line: u32,
    line_start: usize,
    file: Arc<str>,
    /// (line_start, offset, col) of the last column computed: columns of tokens on one long
    /// line are then counted incrementally, so locating every token stays linear.
    col_cache: Cell<(usize, usize, u32)>,
}

fn is_bare_byte(b: u8) -> bool {
    !matches!(b, b' ' | b'\n' | b'\t' | b'\r' | b'"' | b'[' | b']')
}

fn bare(input: &[u8]) -> IResult<&[u8], &[u8]> {
    take_while1(is_bare_byte)(input)
}

fn comment_body(input: &[u8]) -> IResult<&[u8], &[u8]> {
    take_till(|b| b == b'\n' || b == b'\r')(input)
}

/// The plain run of a string up to a quote, backslash or newline.
fn string_run(input: &[u8]) -> IResult<&[u8], &[u8]> {
    take_till(|b| b == b'"' || b == b'\\' || b == b'\n')(input)
}

impl<'a> Tokenizer<'a> {
    pub fn new(text: &'a str, file: Arc<str>) -> Self {
        Tokenizer { text, pos: 0, line: 1, line_start: 0, file, col_cache: Cell::new((usize::MAX, 0, 1)) }
    }

    pub fn text(&self) -> &'a str {
        self.text
    }

    pub fn file(&self) -> &Arc<str> {
        &self.file
    }

    /// The location of a position returned in a token of this tokenizer.
    pub fn loc(&self, p: Pos) -> FileLoc {
        FileLoc::new(self.file.clone(), p.line, self.col(p))
    }

    /// Column in characters (as `diag::excerpt_of` counts them), 1-based.
    fn col(&self, p: Pos) -> u32 {
        let (ls, off, col) = self.col_cache.get();
        let (from, base) = if ls == p.line_start && off <= p.offset { (off, col) } else { (p.line_start, 1) };
        let bytes = &self.text.as_bytes()[from..p.offset];
        // Count UTF-8 lead bytes: one per character.
        let n = bytes.iter().filter(|&&b| (b & 0xC0) != 0x80).count() as u32;
        let c = base.saturating_add(n);
        self.col_cache.set((p.line_start, p.offset, c));
        c
    }

    /// The excerpt (line and caret) at `p`, from the text at hand.
    pub fn excerpt(&self, p: Pos) -> Option<String> {
        excerpt_window(self.text, p.line_start, p.offset)
    }

    /// A located error with the excerpt taken from the text at hand.
    pub fn error(&self, p: Pos, msg: impl Into<String>) -> Error {
        let loc = self.loc(p);
        let ex = self.excerpt(p);
        let e = Error::at(&loc, msg);
        match ex {
            Some(ex) => e.with_excerpt(ex),
            None => e,
        }
    }

    fn here(&self) -> Pos {
        Pos { offset: self.pos, line: self.line, line_start: self.line_start }
    }

    /// Skips whitespace and comments, counting lines.
    #[inline]
    fn skip_space(&mut self) {
        let bytes = self.text.as_bytes();
        // Locals, so the loop keeps its state in registers.
        let (mut pos, mut line, mut line_start) = (self.pos, self.line, self.line_start);
        while let Some(&b) = bytes.get(pos) {
            match b {
                b' ' | b'\t' | b'\r' => pos += 1,
                b'\n' => {
                    pos += 1;
                    line = line.saturating_add(1);
                    line_start = pos;
                }
                b'#' => {
                    let rest = &bytes[pos..];
                    let after = comment_body(rest).map_or(0, |(after, _)| after.len());
                    pos = bytes.len() - after;
                }
                _ => break,
            }
        }
        (self.pos, self.line, self.line_start) = (pos, line, line_start);
    }

    /// The next token, `None` at the end of the text.
    #[inline]
    pub fn next_token(&mut self) -> Result<Option<Token<'a>>> {
        self.skip_space();
        let bytes = self.text.as_bytes();
        let Some(&b) = bytes.get(self.pos) else { return Ok(None) };
        let pos = self.here();
        match b {
            b'[' => {
                self.pos += 1;
                Ok(Some(Token { kind: TokenKind::Open, text: Cow::Borrowed("["), pos }))
            }
            b']' => {
                self.pos += 1;
                Ok(Some(Token { kind: TokenKind::Close, text: Cow::Borrowed("]"), pos }))
            }
            b'"' => self.string(pos).map(Some),
            _ => {
                let rest = &bytes[self.pos..];
                // `b` is a bare byte, so take_while1 cannot fail here.
                let len = match bare(rest) {
                    Ok((_, tok)) => tok.len(),
                    Err(_) => 1,
                };
                let start = self.pos;
                self.pos += len;
                // Delimiters are ASCII, so both ends fall on character boundaries.
                Ok(Some(Token { kind: TokenKind::Bare, text: Cow::Borrowed(&self.text[start..self.pos]), pos }))
            }
        }
    }

    /// Fast path for number lists: when the next token is a bare token that is a finite
    /// number, consumes it and returns its value, without building a [`Token`]. Anything
    /// else (including a malformed number) is left for [`Self::next_token`] to report.
    #[inline]
    pub fn try_number(&mut self) -> Option<f64> {
        self.skip_space();
        let bytes = self.text.as_bytes();
        if !matches!(bytes.get(self.pos), Some(b'0'..=b'9' | b'+' | b'-' | b'.')) {
            return None;
        }
        let rest = &bytes[self.pos..];
        // Parse and delimit in one pass when the fast path applies.
        if let Some((v, len)) = fast_decimal(rest) {
            if rest.get(len).is_none_or(|&c| !is_bare_byte(c)) {
                self.pos += len;
                return Some(v);
            }
        }
        let len = match bare(rest) {
            Ok((_, tok)) => tok.len(),
            Err(_) => return None,
        };
        let v = parse_number(&self.text[self.pos..self.pos + len])?;
        self.pos += len;
        Some(v)
    }

    fn string(&mut self, open: Pos) -> Result<Token<'a>> {
        let bytes = self.text.as_bytes();
        let start = self.pos + 1;
        let mut i = start;
        let mut owned: Option<String> = None;
        loop {
            let rest = &bytes[i..];
            let run = match string_run(rest) {
                Ok((_, run)) => run.len(),
                Err(_) => rest.len(),
            };
            let run_end = i + run;
            match bytes.get(run_end) {
                Some(b'"') => {
                    self.pos = run_end + 1;
                    let text = match owned {
                        Some(mut s) => {
                            s.push_str(&self.text[i..run_end]);
                            Cow::Owned(s)
                        }
                        None => Cow::Borrowed(&self.text[start..run_end]),
                    };
                    return Ok(Token { kind: TokenKind::Str, text, pos: open });
                }
                Some(b'\\') => {
                    let s = owned.get_or_insert_with(String::new);
                    s.push_str(&self.text[i..run_end]);
                    let c = match bytes.get(run_end + 1) {
                        Some(b'b') => '\u{8}',
                        Some(b'f') => '\u{c}',
                        Some(b'n') => '\n',
                        Some(b'r') => '\r',
                        Some(b't') => '\t',
                        Some(b'\\') => '\\',
                        Some(b'\'') => '\'',
                        Some(b'"') => '"',
                        Some(b'\n') | None => return Err(self.error(open, "unterminated string")),
                        Some(_) => {
                            let bs = Pos { offset: run_end, ..open };
                            let ch = self.text[run_end + 1..].chars().next().unwrap_or('?');
                            return Err(self.error(bs, format!("unknown escape sequence `\\{}` in string", ch)));
                        }
                    };
                    s.push(c);
                    i = run_end + 2;
                }
                // A newline or the end of the text: pbrt-v3 does not allow multi-line strings.
                _ => return Err(self.error(open, "unterminated string")),
            }
        }
    }
}

/// `diag::excerpt_of` applied to a window of a few hundred bytes around `offset` (on the line
/// starting at `line_start`) rather than the whole line: the excerpt shows 80 characters
/// either side, and a hostile multi-gigabyte line must not be copied to show them.
pub(super) fn excerpt_window(text: &str, line_start: usize, offset: usize) -> Option<String> {
    const REACH: usize = 400; // > 80 characters of up to 4 bytes
    let offset = offset.min(text.len());
    let mut lo = offset.saturating_sub(REACH).max(line_start.min(offset));
    while !text.is_char_boundary(lo) {
        lo += 1;
    }
    let mut hi = (offset + REACH).min(text.len());
    while !text.is_char_boundary(hi) {
        hi -= 1;
    }
    let tail = &text[offset..hi];
    let end = offset + tail.find('\n').unwrap_or(tail.len());
    let window = text[lo..end].trim_end_matches('\r');
    let col = text[lo..offset].chars().count() as u32 + 1;
    excerpt_of(window, 1, col)
}

/// Powers of ten exactly representable as f64 (Clinger's fast path).
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18,
    1e19, 1e20, 1e21, 1e22,
];

/// Parses a number as pbrt-v3 writes them (`12`, `-3.5`, `.5`, `+1e-3`, `2.`), whole token only.
/// `None` for anything else, including NaN and infinities (also from overflow, `1e999`).
///
/// Plain decimals with at most 19 digits and 22 fraction digits take Clinger's fast path (one
/// exact integer conversion and one correctly rounded division, so the result is exactly
/// what a correct parser gives); the rest goes to std's correctly rounded parser.
#[inline]
fn parse_number(s: &str) -> Option<f64> {
    let b = s.as_bytes();
    if let Some((v, len)) = fast_decimal(b) {
        if len == b.len() {
            return Some(v);
        }
    }
    // Exponents, long mantissas, or junk: std decides. It also takes "inf"/"nan"/"infinity",
    // which pbrt-v3 files must not contain, hence the alphabet check first.
    if b.is_empty() || !b.iter().all(|c| matches!(c, b'0'..=b'9' | b'+' | b'-' | b'.' | b'e' | b'E')) {
        return None;
    }
    let v: f64 = s.parse().ok()?;
    v.is_finite().then_some(v)
}

/// Clinger's fast path over a prefix of `b`: `(value, length)` of a leading plain decimal
/// (`[+-]digits[.digits]`) with at most 19 digits, below 2^53 and at most 22 fraction
/// digits; `None` when the prefix is not one (the caller then takes the slow path).
#[inline(always)]
fn fast_decimal(b: &[u8]) -> Option<(f64, usize)> {
    let mut i = 0;
    let neg = match b.first()? {
        b'-' => {
            i = 1;
            true
        }
        b'+' => {
            i = 1;
            false
        }
        _ => false,
    };
    let mut mant: u64 = 0;
    let mut ndig = accumulate_digits(b, &mut i, &mut mant);
    let mut frac = 0u32;
    if b.get(i) == Some(&b'.') {
        i += 1;
        frac = accumulate_digits(b, &mut i, &mut mant);
        ndig += frac;
    }
    if ndig == 0 || ndig > 19 || mant >= (1u64 << 53) || frac > 22 {
        return None;
    }
    // Both operands are exact, so one correctly rounded division gives the nearest double.
    let v = mant as f64 / POW10[frac as usize];
    Some((if neg { -v } else { v }, i))
}

/// Appends the decimal digits at `b[*i..]` to `mant` (wrapping: callers reject more than 19
/// digits), advances `*i` past them and returns how many there were.
#[inline(always)]
fn accumulate_digits(b: &[u8], i: &mut usize, mant: &mut u64) -> u32 {
    let mut n = 0u32;
    while let Some(&c) = b.get(*i) {
        let d = c.wrapping_sub(b'0');
        if d > 9 {
            break;
        }
        *mant = mant.wrapping_mul(10).wrapping_add(d as u64);
        n += 1;
        *i += 1;
    }
    n
}

/// What a bare token is.
#[derive(Clone, Debug, PartialEq)]
pub enum Bare {
    Number(f64),
    Bool(bool),
    /// Looks like a number but is not a finite one; the message says why.
    BadNumber(String),
    /// A directive name (or anything else).
    Ident,
}

/// Classifies a bare token.
#[inline]
pub fn classify_bare(s: &str) -> Bare {
    let first = s.as_bytes()[0];
    if matches!(first, b'0'..=b'9' | b'+' | b'-' | b'.') {
        if let Some(v) = parse_number(s) {
            return Bare::Number(v);
        }
        return bad_number(s);
    }
    match s {
        "true" => Bare::Bool(true),
        "false" => Bare::Bool(false),
        _ if is_nan_or_inf(s) => bad_number(s),
        _ => Bare::Ident,
    }
}

fn is_nan_or_inf(s: &str) -> bool {
    let u = s.trim_start_matches(['+', '-']);
    ["nan", "inf", "infinity"].iter().any(|w| u.eq_ignore_ascii_case(w))
}

/// Why a number-like token is not a finite number.
#[cold]
fn bad_number(s: &str) -> Bare {
    if is_nan_or_inf(s) {
        Bare::BadNumber(format!("`{}`: NaN and infinite values are not allowed", s))
    } else if s.parse::<f64>().is_ok_and(|v| !v.is_finite()) {
        Bare::BadNumber(format!("`{}`: number out of range (overflows to infinity)", s))
    } else {
        Bare::BadNumber(format!("`{}`: invalid number", s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toks(s: &str) -> Vec<(TokenKind, String, u32, u32)> {
        let mut t = Tokenizer::new(s, Arc::from("t.pbrt"));
        let mut v = Vec::new();
        while let Some(tok) = t.next_token().unwrap() {
            let loc = t.loc(tok.pos);
            v.push((tok.kind, tok.text.into_owned(), loc.line, loc.col));
        }
        v
    }

    #[test]
    fn tokens_and_locations() {
        let v = toks("Shape \"sphere\" # c [ ]\n  \"float r\" [1.5 -2]\r\n#x\nWorldEnd");
        use TokenKind::*;
        let want = vec![
            (Bare, "Shape".to_string(), 1, 1),
            (Str, "sphere".to_string(), 1, 7),
            (Str, "float r".to_string(), 2, 3),
            (Open, "[".to_string(), 2, 13),
            (Bare, "1.5".to_string(), 2, 14),
            (Bare, "-2".to_string(), 2, 18),
            (Close, "]".to_string(), 2, 20),
            (Bare, "WorldEnd".to_string(), 4, 1),
        ];
        assert_eq!(v, want);
    }

    #[test]
    fn bare_tokens_stop_at_quotes_and_brackets() {
        let v = toks("a\"b\"[c]d#e");
        let texts: Vec<_> = v.iter().map(|t| t.1.as_str()).collect();
        // pbrt-v3 does not end a bare token at '#'.
        assert_eq!(texts, ["a", "b", "[", "c", "]", "d#e"]);
    }

    #[test]
    fn columns_count_characters() {
        let v = toks("\"é\" x");
        assert_eq!(v[1].3, 5);
    }

    #[test]
    fn windowed_excerpt_matches_whole_line() {
        let line = format!("{}é{}", "x".repeat(1000), "y".repeat(1000));
        let text = format!("a\n{}\r\nb", line);
        for col in [1u32, 50, 999, 1001, 1002, 1500, 2001] {
            let off = 2 + line.char_indices().nth(col as usize - 1).unwrap().0;
            assert_eq!(excerpt_window(&text, 2, off), excerpt_of(&text, 2, col), "col {}", col);
        }
    }

    #[test]
    fn escapes() {
        let v = toks(r#""a\b\f\n\r\t\\\'\"z""#);
        assert_eq!(v[0].1, "a\u{8}\u{c}\n\r\t\\'\"z");
    }

    #[test]
    fn string_errors() {
        let mut t = Tokenizer::new("x \"abc\ndef\"", Arc::from("t"));
        t.next_token().unwrap();
        let e = t.next_token().unwrap_err();
        assert_eq!(e.loc.as_ref().map(|l| (l.line, l.col)), Some((1, 3)));
        assert!(e.message.contains("unterminated"));
        let mut t = Tokenizer::new("  \"a\\q\"", Arc::from("t"));
        let e = t.next_token().unwrap_err();
        assert_eq!(e.loc.as_ref().map(|l| l.col), Some(5));
        let mut t = Tokenizer::new("\"a\\", Arc::from("t"));
        assert!(t.next_token().is_err());
    }

    #[test]
    fn numbers() {
        for (s, v) in [
            ("0", 0.0),
            ("12", 12.0),
            ("-3.25", -3.25),
            (".5", 0.5),
            ("+7", 7.0),
            ("2.", 2.0),
            ("1e3", 1000.0),
            ("-1.5E-2", -0.015),
            ("1e+006", 1e6),
            ("0.1", 0.1),
            ("13.6846", 13.6846),
            ("123456789012345678901234", 123456789012345678901234.0),
            ("1e-999", 0.0),
        ] {
            assert_eq!(parse_number(s), Some(v), "{}", s);
        }
        for s in ["", "-", ".", "e5", "1.2.3", "1x", "nan", "inf", "-inf", "1e999", "0x10", "1e", "--1"] {
            assert_eq!(parse_number(s), None, "{}", s);
        }
    }

    #[test]
    fn try_number_delimits_like_next_token() {
        let mut t = Tokenizer::new(" 1.5]-2e3\n\"x\" 1.5abc .5", Arc::from("t"));
        assert_eq!(t.try_number(), Some(1.5));
        assert_eq!(t.try_number(), None);
        assert_eq!(t.next_token().unwrap().unwrap().kind, TokenKind::Close);
        assert_eq!(t.try_number(), Some(-2000.0));
        assert_eq!(t.try_number(), None);
        let s = t.next_token().unwrap().unwrap();
        assert_eq!((s.kind, s.pos.line), (TokenKind::Str, 2));
        assert_eq!(t.try_number(), None);
        assert_eq!(t.next_token().unwrap().unwrap().text, "1.5abc");
        assert_eq!(t.try_number(), Some(0.5));
        assert_eq!(t.next_token().unwrap(), None);
    }

    #[test]
    fn fast_path_matches_std() {
        // The fast path must be bit-exact with a correctly rounded parser: 7-digit fractions,
        // and integer and fraction parts of 0..=12 digits with signs and a delimiter after.
        let mut x: u64 = 0x9E3779B97F4A7C15;
        let digits = |n: u64, seed: u64| (0..n).map(|k| char::from(b'0' + ((seed >> (4 * k)) % 10) as u8)).collect::<String>();
        for _ in 0..20000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let s = format!("{}.{:07}", x % 100000, (x >> 20) % 10000000);
            assert_eq!(parse_number(&s), Some(s.parse::<f64>().unwrap()), "{}", s);

            let (ni, nf) = (x % 13, (x >> 8) % 13);
            let sign = ["", "-", "+"][((x >> 16) % 3) as usize];
            let mut s = format!("{}{}", sign, digits(ni, x.rotate_left(7)));
            if nf > 0 || ni == 0 {
                s = format!("{}.{}", s, digits(nf.max(1), x.rotate_left(29)));
            }
            assert_eq!(parse_number(&s), Some(s.parse::<f64>().unwrap()), "{}", s);
            let text = format!("{} ]", s);
            let mut t = Tokenizer::new(&text, Arc::from("t"));
            assert_eq!(t.try_number(), Some(s.parse::<f64>().unwrap()), "{}", s);
        }
    }

    #[test]
    fn classify() {
        assert_eq!(classify_bare("true"), Bare::Bool(true));
        assert_eq!(classify_bare("-2"), Bare::Number(-2.0));
        assert_eq!(classify_bare("Shape"), Bare::Ident);
        assert!(matches!(classify_bare("NaN"), Bare::BadNumber(_)));
        assert!(matches!(classify_bare("-inf"), Bare::BadNumber(_)));
        assert!(matches!(classify_bare("1e999"), Bare::BadNumber(m) if m.contains("overflow")));
        assert!(matches!(classify_bare("1..2"), Bare::BadNumber(m) if m.contains("invalid")));
    }
}
