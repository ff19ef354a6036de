//! Diagnostics shared by every stage: source locations, errors and warnings.
//!
//! Every message that comes from a scene file carries a [`FileLoc`] and prints as
//! `file:line:col: error: message`, followed by an excerpt of the offending line.

use std::fmt;
use std::sync::Arc;

/// A position in a scene file. Lines and columns count from 1, as editors do.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct FileLoc {
    pub file: Arc<str>,
    pub line: u32,
    pub col: u32,
}

impl FileLoc {
    pub fn new(file: Arc<str>, line: u32, col: u32) -> Self {
        FileLoc { file, line, col }
    }

    /// The source line with a caret under the column, read back from the file.
    /// Returns `None` when the file can no longer be read (it is only an aid).
    pub fn excerpt(&self) -> Option<String> {
        let text = crate::textfile::read(std::path::Path::new(&*self.file)).ok()?;
        excerpt_of(&text, self.line, self.col)
    }
}

/// The excerpt of `text` at `line:col`: the line itself (cut to 160 characters around
/// the column) and a caret line.
pub fn excerpt_of(text: &str, line: u32, col: u32) -> Option<String> {
    let l = text.lines().nth(line.checked_sub(1)? as usize)?;
    let chars: Vec<char> = l.chars().collect();
    let c = (col.max(1) as usize - 1).min(chars.len());
    let start = c.saturating_sub(80);
    let end = (c + 80).min(chars.len());
    let shown: String = chars[start..end].iter().map(|&ch| if ch == '\t' { ' ' } else { ch }).collect();
    let caret = " ".repeat(c - start) + "^";
    Some(format!("  {}\n  {}", shown, caret))
}

impl fmt::Display for FileLoc {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}:{}", self.file, self.line, self.col)
    }
}

/// An error that ends the current command. Printed as `loc: error: message` + excerpt.
#[derive(Clone, Debug)]
pub struct Error {
    pub loc: Option<FileLoc>,
    pub message: String,
    /// Pre-rendered excerpt; when `None` and `loc` is set, it is read from the file on display.
    pub excerpt: Option<String>,
}

impl Error {
    pub fn new(message: impl Into<String>) -> Self {
        Error { loc: None, message: message.into(), excerpt: None }
    }
    pub fn at(loc: &FileLoc, message: impl Into<String>) -> Self {
        Error { loc: Some(loc.clone()), message: message.into(), excerpt: None }
    }
    /// At `loc` where there is one, else unlocated.
    pub fn at_opt(loc: Option<&FileLoc>, message: impl Into<String>) -> Self {
        Error { loc: loc.cloned(), message: message.into(), excerpt: None }
    }
    pub fn with_excerpt(mut self, excerpt: String) -> Self {
        self.excerpt = Some(excerpt);
        self
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.loc {
            Some(loc) => {
                write!(f, "{}: error: {}", loc, self.message)?;
                let ex = self.excerpt.clone().or_else(|| loc.excerpt());
                if let Some(ex) = ex {
                    write!(f, "\n{}", ex)?;
                }
                Ok(())
            }
            None => write!(f, "error: {}", self.message),
        }
    }
}

impl std::error::Error for Error {}

impl From<std::io::Error> for Error {
    fn from(e: std::io::Error) -> Self {
        Error::new(e.to_string())
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

/// A problem that pbrt-v3 reports and then carries on from. Under `--strict` it becomes an [`Error`].
#[derive(Clone, Debug, PartialEq)]
pub struct Warning {
    pub loc: Option<FileLoc>,
    pub message: String,
    /// What makes two warnings "of one kind", so that repeats are reported once (see
    /// [`group_repeats`]). `None`: the message itself (the location is not part of it), so
    /// that "named material \"a\" unknown" and "... \"b\" ..." stay apart. Call sites whose
    /// message embeds figures that vary without changing what is wrong (counts of vertices,
    /// file names) pass a key: [`Diagnostics::warn_kind`].
    pub kind: Option<&'static str>,
}

impl Warning {
    pub fn new(loc: Option<FileLoc>, message: impl Into<String>) -> Self {
        Warning { loc, message: message.into(), kind: None }
    }

    /// What repeats are grouped by: the explicit key, or else the message.
    pub fn kind_key(&self) -> WarningKind<'_> {
        match self.kind {
            Some(k) => WarningKind::Key(k),
            None => WarningKind::Message(&self.message),
        }
    }
}

/// See [`Warning::kind_key`]. A key never equals a message.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum WarningKind<'a> {
    Key(&'static str),
    Message(&'a str),
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.loc {
            Some(loc) => write!(f, "{}: warning: {}", loc, self.message),
            None => write!(f, "warning: {}", self.message),
        }
    }
}

/// Collects warnings; in strict mode the first warning becomes an error instead.
#[derive(Debug, Default)]
pub struct Diagnostics {
    pub strict: bool,
    pub warnings: Vec<Warning>,
}

impl Diagnostics {
    pub fn new(strict: bool) -> Self {
        Diagnostics { strict, warnings: Vec::new() }
    }
    /// Records a warning, or fails with it under `--strict`. Its kind is its message.
    pub fn warn(&mut self, loc: Option<&FileLoc>, message: impl Into<String>) -> Result<()> {
        let message = message.into();
        if self.strict {
            return Err(Error { loc: loc.cloned(), message, excerpt: None });
        }
        self.warnings.push(Warning::new(loc.cloned(), message));
        Ok(())
    }

    /// [`Diagnostics::warn`] with an explicit kind key: repeats with this key are reported
    /// once, under the first one's message, whatever their own messages say.
    pub fn warn_kind(&mut self, loc: Option<&FileLoc>, kind: &'static str, message: impl Into<String>) -> Result<()> {
        self.warn(loc, message)?;
        if let Some(w) = self.warnings.last_mut() {
            w.kind = Some(kind);
        }
        Ok(())
    }

    /// The warnings with repeats of one kind merged: see [`group_repeats`].
    pub fn grouped(&self) -> Vec<Repeated<'_>> {
        group_repeats(&self.warnings)
    }
}

/// A warning kind as reported: its first occurrence and how many there were in all.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Repeated<'a> {
    pub first: &'a Warning,
    /// Occurrences of this kind, the first included (at least 1).
    pub count: usize,
}

impl fmt::Display for Repeated<'_> {
    /// The first warning, and `(and 9,999 more like it)` after it when there were repeats.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.first)?;
        if self.count > 1 {
            write!(f, " (and {} more like it)", thousands(self.count - 1))?;
        }
        Ok(())
    }
}

/// Every warning kind once (see [`Warning::kind_key`]), in the order of its first
/// occurrence, with its count. Warnings are collected in document order (the parser and
/// the builder merge their parallel parts in that order), so the first location of a kind
/// is its first in the document and the result does not depend on the thread count.
pub fn group_repeats(warnings: &[Warning]) -> Vec<Repeated<'_>> {
    let mut out: Vec<Repeated> = Vec::new();
    let mut index: std::collections::HashMap<WarningKind, usize> = std::collections::HashMap::new();
    for w in warnings {
        match index.entry(w.kind_key()) {
            std::collections::hash_map::Entry::Occupied(e) => out[*e.get()].count += 1,
            std::collections::hash_map::Entry::Vacant(e) => {
                e.insert(out.len());
                out.push(Repeated { first: w, count: 1 });
            }
        }
    }
    out
}

/// `n` with a comma between groups of three digits (9,999).
fn thousands(n: usize) -> String {
    let digits = n.to_string();
    let mut s = String::with_capacity(digits.len() + digits.len() / 3);
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            s.push(',');
        }
        s.push(c);
    }
    s
}
