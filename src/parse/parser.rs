//! Directive parser for pbrt-v3 files, with Include and gzip.
//!
//! A recursive-descent reader over the token stream of [`super::tokenizer`], one token of
//! look-ahead. Syntax follows pbrt-v3's `parse()` (core/parser.cpp) with these deliberate
//! differences: unknown directives are warned about and skipped (pbrt-v3 exits),
//! `Transform`/`ConcatTransform` also take 16 unbracketed numbers, bare `true`/`false` are
//! accepted as bool values, and numbers must be whole finite tokens (pbrt-v3's strtod takes
//! prefixes and lets `inf`/`nan` through).

use super::tokenizer::{classify_bare, excerpt_window, Bare, Pos, Token, TokenKind, Tokenizer};
use super::{Directive, DirectiveKind, EntityDirective, ParamValues, RawParam, TextureDirective};
use crate::diag::{Diagnostics, Error, FileLoc, Result, Warning};
use crate::parallel::par_concat_vecs;
use crate::textfile::ReadError;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;

/// Options of the reader.
#[derive(Clone, Debug)]
pub struct ParseOptions {
    /// Deepest Include nesting accepted (cycles are detected separately).
    pub max_include_depth: usize,
    /// Most bytes of scene text read over all files, Includes counted every time they are
    /// followed: a file that includes another many times over, nested, would otherwise
    /// expand without bound.
    pub max_total_bytes: u64,
    /// Parse the Included files of a file on several threads (rayon). The result (directives,
    /// warnings, the error) is the same as with `false`, which follows Includes one by one.
    pub parallel: bool,
}

impl Default for ParseOptions {
    fn default() -> Self {
        ParseOptions { max_include_depth: 64, max_total_bytes: 16 << 30, parallel: true }
    }
}

/// Files nested deeper than this (the main file is level 1) follow their Includes in line
/// on the current thread: the big files of real scenes hang off the first levels, and
/// deferring deeper would only add splicing work.
const PARALLEL_LEVELS: usize = 3;

/// Most directives in one run of a [`Directives`]: a full run is closed and a new one begun,
/// so a big file never reallocates (and copies) its directives as it grows.
const RUN_CAPACITY: usize = 4096;

/// Directives in document order, held as the runs they were parsed in. The directives of an
/// Include parsed on another thread are handed over as runs and put in place without copying
/// them (one contiguous vector would cost a copy of every directive, and the page faults of
/// the fresh memory, a large part of the parse of a big scene).
#[derive(Debug, Default)]
pub struct Directives {
    runs: Vec<Vec<Directive>>,
}

impl Directives {
    pub fn len(&self) -> usize {
        self.runs.iter().map(Vec::len).sum()
    }
    pub fn is_empty(&self) -> bool {
        self.runs.iter().all(Vec::is_empty)
    }
    /// The runs, in order; none is empty.
    pub fn runs(&self) -> &[Vec<Directive>] {
        &self.runs
    }
    /// One vector (moves the directives unless there is a single run).
    pub fn into_vec(self) -> Vec<Directive> {
        par_concat_vecs(self.runs)
    }
}

impl IntoIterator for Directives {
    type Item = Directive;
    type IntoIter = std::iter::Flatten<std::vec::IntoIter<Vec<Directive>>>;
    fn into_iter(self) -> Self::IntoIter {
        self.runs.into_iter().flatten()
    }
}

/// Parses a scene file and everything it includes, in order. Relative Include paths resolve
/// like pbrt-v3 (against the main file's directory), falling back to the including file's.
pub fn parse_file(path: &Path, opts: &ParseOptions, diags: &mut Diagnostics) -> Result<Vec<Directive>> {
    parse_file_runs(path, opts, diags).map(Directives::into_vec)
}

/// [`parse_file`] without gathering the directives into one vector.
pub fn parse_file_runs(path: &Path, opts: &ParseOptions, diags: &mut Diagnostics) -> Result<Directives> {
    let text = read_source(path)?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let name: Arc<str> = Arc::from(path.to_string_lossy().as_ref());
    parse_main(&text, name, identity(path), &dir, opts, diags)
}

/// Parses text that claims to come from `file_name`; Includes resolve against `base_dir`.
pub fn parse_str(text: &str, file_name: &str, base_dir: &Path, opts: &ParseOptions, diags: &mut Diagnostics) -> Result<Vec<Directive>> {
    let name: Arc<str> = Arc::from(file_name);
    parse_main(text, name, identity(&base_dir.join(file_name)), base_dir, opts, diags).map(Directives::into_vec)
}

/// Parses the main file's text, in parallel when asked, and appends the warnings to `diags`
/// in document order (also those before an error, as a sequential reader would have left them).
fn parse_main(text: &str, name: Arc<str>, id: PathBuf, dir: &Path, opts: &ParseOptions, diags: &mut Diagnostics) -> Result<Directives> {
    let run = |parallel: bool| {
        let shared = Shared::new(opts, diags.strict, dir.to_path_buf(), parallel);
        let mut ctx = Ctx::new(&shared, vec![(id.clone(), name.clone())], Vec::new());
        let r = shared.add_bytes(text.len(), None).and_then(|()| ctx.parse_text(text, name.clone(), dir));
        (r, ctx.take_runs(), ctx.diags.warnings, shared.exceeded.load(Ordering::Relaxed))
    };
    let (mut r, mut out, mut warnings, exceeded) = run(opts.parallel);
    if opts.parallel && exceeded {
        // Which parallel branch crossed the byte limit depends on timing (and branches after
        // the first error in document order may have been read): redo it in order, so the
        // error and its location are those of the sequential reader.
        (r, out, warnings, _) = run(false);
    }
    diags.warnings.append(&mut warnings);
    r.map(|()| Directives { runs: out })
}

/// Reads a scene file as text ([`crate::textfile::read`]: gzip decompressed, at most
/// [`crate::textfile::MAX_BYTES`]); text that is not UTF-8 is an error at the first bad byte.
pub fn read_source(path: &Path) -> Result<String> {
    crate::textfile::read(path).map_err(|e| match e {
        ReadError::Io(message) => Error::new(message),
        ReadError::NotUtf8(e) => not_utf8(path, e),
    })
}

/// The error at the first byte of `e` that is not UTF-8, with an excerpt around it.
fn not_utf8(path: &Path, e: std::string::FromUtf8Error) -> Error {
    let good = e.utf8_error().valid_up_to();
    let bytes = e.as_bytes();
    let valid = std::str::from_utf8(&bytes[..good]).unwrap_or("");
    let line = valid.matches('\n').count() as u32 + 1;
    let line_start = valid.rfind('\n').map_or(0, |i| i + 1);
    let col = valid[line_start..].chars().count() as u32 + 1;
    let loc = FileLoc::new(Arc::from(path.to_string_lossy().as_ref()), line, col);
    let err = Error::at(&loc, format!("not valid UTF-8 text (byte 0x{:02x})", bytes[good]));
    // Only a window around the bad byte is decoded for the excerpt.
    let mut lo = good.saturating_sub(400).max(line_start);
    while !valid.is_char_boundary(lo) {
        lo += 1;
    }
    let hi = (good + 400).min(bytes.len());
    let window = format!("{}{}", &valid[lo..], String::from_utf8_lossy(&bytes[good..hi]));
    match excerpt_window(&window, 0, good - lo) {
        Some(ex) => err.with_excerpt(ex),
        None => err,
    }
}

/// The key under which a file sits on the Include stack: its canonical path when it exists.
fn identity(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf())
}

/// What every file of one parse shares, across threads.
struct Shared<'o> {
    opts: &'o ParseOptions,
    strict: bool,
    /// Directory of the main file: where pbrt-v3 resolves every relative path.
    main_dir: PathBuf,
    /// Follow Includes on several threads (at the first [`PARALLEL_LEVELS`] levels).
    parallel: bool,
    /// Bytes of scene text read so far, over all threads.
    total_bytes: AtomicU64,
    /// Set once `total_bytes` went over the limit: every context then stops at its next
    /// directive, so parallel branches do not go on reading.
    exceeded: AtomicBool,
}

impl<'o> Shared<'o> {
    fn new(opts: &'o ParseOptions, strict: bool, main_dir: PathBuf, parallel: bool) -> Self {
        Shared { opts, strict, main_dir, parallel, total_bytes: AtomicU64::new(0), exceeded: AtomicBool::new(false) }
    }

    /// Counts `n` more bytes read; fails (at the Include at `at`) once over the limit.
    fn add_bytes(&self, n: usize, at: Option<&FileLoc>) -> Result<()> {
        let total = self.total_bytes.fetch_add(n as u64, Ordering::Relaxed).saturating_add(n as u64);
        if total > self.opts.max_total_bytes {
            self.exceeded.store(true, Ordering::Relaxed);
            let msg = format!("scene text exceeds {} bytes over all Included files", self.opts.max_total_bytes);
            return Err(Error::at_opt(at, msg));
        }
        Ok(())
    }
}

/// An Include whose file was found and checked (cycle, depth) where it was met, but whose
/// content is parsed after the rest of the including file, in parallel with its siblings.
struct Pending {
    path: PathBuf,
    id: PathBuf,
    name: Arc<str>,
    loc: FileLoc,
    pos: Pos,
    /// The number of the includer's closed directive runs and the length of its warning
    /// list when the Include was met: where the child's runs and warnings are put.
    out_at: usize,
    warn_at: usize,
    /// The file's size in bytes: the biggest files are parsed first.
    bytes: u64,
}

/// The deferred Includes of one file, parsed together: once one fails, those after it are
/// not needed (the sequential reader never gets to them), so they stop early. Without this an
/// error in the first Include would leave a huge later one running to the byte limit.
struct Siblings {
    /// Index of the first failed sibling so far (`usize::MAX`: none).
    first_failed: AtomicUsize,
}

/// A file found for an Include.
struct Resolved {
    path: PathBuf,
    id: PathBuf,
    name: Arc<str>,
}

/// The state of reading one file (and, when not deferring, the files it includes in line).
struct Ctx<'s, 'o> {
    shared: &'s Shared<'o>,
    /// Files being parsed, outermost first (identity, name as shown): this file's ancestors.
    stack: Vec<(PathBuf, Arc<str>)>,
    /// The sibling groups this file is in (its own and its ancestors'), with its (or that
    /// ancestor's) index in each: it stops once an earlier sibling in any of them failed.
    groups: Vec<(&'s Siblings, usize)>,
    /// Defer this file's Includes (see [`Pending`]) instead of following them in line.
    defer: bool,
    pending: Vec<Pending>,
    /// Directives so far, in document order (after an error: those before it): the closed
    /// runs, then the one being filled.
    runs: Vec<Vec<Directive>>,
    out: Vec<Directive>,
    /// Warnings so far, in document order; its own, so that parallel files do not interleave.
    diags: Diagnostics,
}

/// The directive names of `Name "type" params...`.
fn entity(name: &str) -> Option<EntityDirective> {
    use EntityDirective::*;
    Some(match name {
        "Camera" => Camera,
        "Film" => Film,
        "Sampler" => Sampler,
        "PixelFilter" => PixelFilter,
        "Integrator" => Integrator,
        "Accelerator" => Accelerator,
        "Shape" => Shape,
        "Material" => Material,
        "LightSource" => LightSource,
        "AreaLightSource" => AreaLightSource,
        "MakeNamedMedium" => MakeNamedMedium,
        _ => return None,
    })
}

/// One file's tokens with one token of look-ahead.
struct Src<'a> {
    tk: Tokenizer<'a>,
    peeked: Option<Token<'a>>,
}

impl<'a> Src<'a> {
    fn next(&mut self) -> Result<Option<Token<'a>>> {
        match self.peeked.take() {
            Some(t) => Ok(Some(t)),
            None => self.tk.next_token(),
        }
    }
    fn peek(&mut self) -> Result<Option<&Token<'a>>> {
        if self.peeked.is_none() {
            self.peeked = self.tk.next_token()?;
        }
        Ok(self.peeked.as_ref())
    }
    fn err(&self, p: Pos, msg: impl Into<String>) -> Error {
        self.tk.error(p, msg)
    }
    fn loc(&self, p: Pos) -> FileLoc {
        self.tk.loc(p)
    }
    /// The next token if it is a bare number, with a located error for a bad number.
    fn number(&mut self) -> Result<Option<f64>> {
        if self.peeked.is_none() {
            if let Some(v) = self.tk.try_number() {
                return Ok(Some(v));
            }
        }
        let Some(t) = self.peek()? else { return Ok(None) };
        if t.kind != TokenKind::Bare {
            return Ok(None);
        }
        match classify_bare(&t.text) {
            Bare::Number(v) => {
                self.peeked = None;
                Ok(Some(v))
            }
            Bare::BadNumber(m) => {
                let pos = t.pos;
                Err(self.err(pos, m))
            }
            _ => Ok(None),
        }
    }
}

/// Accumulated values of one parameter.
enum Acc {
    Empty,
    Num(Vec<f64>),
    Str(Vec<String>),
    Bool(Vec<bool>),
}

impl<'s, 'o> Ctx<'s, 'o> {
    fn new(shared: &'s Shared<'o>, stack: Vec<(PathBuf, Arc<str>)>, groups: Vec<(&'s Siblings, usize)>) -> Self {
        let defer = shared.parallel && stack.len() <= PARALLEL_LEVELS;
        Ctx { shared, stack, groups, defer, pending: Vec::new(), runs: Vec::new(), out: Vec::new(), diags: Diagnostics::new(shared.strict) }
    }

    fn push(&mut self, d: Directive) {
        if self.out.len() == RUN_CAPACITY {
            self.close_run();
            self.out = Vec::with_capacity(RUN_CAPACITY);
        }
        self.out.push(d);
    }

    /// Ends the run being filled (if it has any directive).
    fn close_run(&mut self) {
        if !self.out.is_empty() {
            self.runs.push(std::mem::take(&mut self.out));
        }
    }

    /// Every directive so far, as runs.
    fn take_runs(&mut self) -> Vec<Vec<Directive>> {
        self.close_run();
        std::mem::take(&mut self.runs)
    }

    /// Parses one file's text (the top of `stack`). When deferring, its Includes are parsed
    /// after its own text, and `out`/`diags` end up as if they had been followed in line.
    fn parse_text(&mut self, text: &str, file: Arc<str>, file_dir: &Path) -> Result<()> {
        let r = self.parse_body(text, file, file_dir);
        if self.pending.is_empty() {
            return r;
        }
        self.finish_pending(text, r)
    }

    /// Parses the deferred Includes, in parallel where there are several, and splices their
    /// directives and warnings in at the places they were met. The error reported is the
    /// first in document order: one inside an Include wins over `own` (this file's error, if
    /// any), which can only lie after every pending Include since parsing stopped there.
    fn finish_pending(&mut self, text: &str, own: Result<()>) -> Result<()> {
        let pending = std::mem::take(&mut self.pending);
        let siblings = Siblings { first_failed: AtomicUsize::new(usize::MAX) };
        let (shared, stack, groups) = (self.shared, &self.stack, &self.groups);
        let run = |(i, p): (usize, &Pending)| {
            let mut child_groups = Vec::with_capacity(groups.len() + 1);
            child_groups.extend_from_slice(groups);
            child_groups.push((&siblings, i));
            let parsed = parse_pending(shared, stack, child_groups, p, text);
            if parsed.err.is_some() {
                siblings.first_failed.fetch_min(i, Ordering::Relaxed);
            }
            parsed
        };
        let children: Vec<Parsed> = if pending.len() >= 2 {
            largest_first(&pending, run)
        } else {
            pending.iter().enumerate().map(run).collect()
        };
        // Nothing after a failed Include counts: the sequential reader stops there.
        let failed = children.iter().position(|c| c.err.is_some());
        let used = failed.map_or(children.len(), |f| f + 1);
        let pending = &pending[..used];
        let own_out = self.take_runs();
        let own_warn = std::mem::take(&mut self.diags.warnings);
        let (own_out_end, own_warn_end) = match failed {
            Some(f) => (pending[f].out_at, pending[f].warn_at),
            None => (own_out.len(), own_warn.len()),
        };
        let mut child_out = Vec::with_capacity(used);
        let mut child_warn = Vec::with_capacity(used);
        let mut err = None;
        for c in children.into_iter().take(used) {
            child_out.push(c.runs);
            child_warn.push(c.warnings);
            err = err.or(c.err);
        }
        let out_at: Vec<usize> = pending.iter().map(|p| p.out_at).collect();
        let warn_at: Vec<usize> = pending.iter().map(|p| p.warn_at).collect();
        // Runs are moved, not their directives: a child's runs go between its includer's.
        self.runs = interleave(own_out, own_out_end, &out_at, child_out);
        self.diags.warnings = splice(own_warn, own_warn_end, &warn_at, child_warn);
        match err {
            Some(e) => Err(e),
            None => own,
        }
    }

    /// This file's own directives; Includes are followed in line or deferred.
    fn parse_body(&mut self, text: &str, file: Arc<str>, file_dir: &Path) -> Result<()> {
        let mut s = Src { tk: Tokenizer::new(text, file), peeked: None };
        // The last fixed-arity numeric directive, to explain a stray number after it.
        let mut last_fixed: Option<(&'static str, usize)> = None;
        while let Some(tok) = s.next()? {
            if let Some(e) = self.stopped() {
                return Err(e);
            }
            let pos = tok.pos;
            match tok.kind {
                TokenKind::Bare => {}
                TokenKind::Str => {
                    return Err(s.err(pos, format!("unexpected string \"{}\": expected a directive", tok.text)));
                }
                TokenKind::Open | TokenKind::Close => {
                    return Err(s.err(pos, format!("unexpected '{}': expected a directive", tok.text)));
                }
            }
            let name: &str = &tok.text;
            let loc = s.loc(pos);
            let prev_fixed = last_fixed.take();
            let kind = match name {
                "AttributeBegin" => DirectiveKind::AttributeBegin,
                "AttributeEnd" => DirectiveKind::AttributeEnd,
                "TransformBegin" => DirectiveKind::TransformBegin,
                "TransformEnd" => DirectiveKind::TransformEnd,
                "Identity" => DirectiveKind::Identity,
                "ReverseOrientation" => DirectiveKind::ReverseOrientation,
                "WorldBegin" => DirectiveKind::WorldBegin,
                "WorldEnd" => DirectiveKind::WorldEnd,
                "ObjectEnd" => DirectiveKind::ObjectEnd,
                "Translate" => {
                    last_fixed = Some(("Translate", 3));
                    DirectiveKind::Translate(fixed(&mut s, pos, "Translate")?)
                }
                "Scale" => {
                    last_fixed = Some(("Scale", 3));
                    DirectiveKind::Scale(fixed(&mut s, pos, "Scale")?)
                }
                "Rotate" => {
                    last_fixed = Some(("Rotate", 4));
                    DirectiveKind::Rotate(fixed(&mut s, pos, "Rotate")?)
                }
                "LookAt" => {
                    last_fixed = Some(("LookAt", 9));
                    DirectiveKind::LookAt(Box::new(fixed(&mut s, pos, "LookAt")?))
                }
                "TransformTimes" => {
                    last_fixed = Some(("TransformTimes", 2));
                    let [a, b] = fixed(&mut s, pos, "TransformTimes")?;
                    DirectiveKind::TransformTimes(a, b)
                }
                "Transform" => {
                    last_fixed = Some(("Transform", 16));
                    DirectiveKind::Transform(Box::new(matrix(&mut s, pos, "Transform")?))
                }
                "ConcatTransform" => {
                    last_fixed = Some(("ConcatTransform", 16));
                    DirectiveKind::ConcatTransform(Box::new(matrix(&mut s, pos, "ConcatTransform")?))
                }
                "CoordinateSystem" => DirectiveKind::CoordinateSystem(string_arg(&mut s, pos, name, "name")?),
                "CoordSysTransform" => DirectiveKind::CoordSysTransform(string_arg(&mut s, pos, name, "name")?),
                "NamedMaterial" => DirectiveKind::NamedMaterial(string_arg(&mut s, pos, name, "material name")?),
                "ObjectBegin" => DirectiveKind::ObjectBegin(string_arg(&mut s, pos, name, "object name")?),
                "ObjectInstance" => DirectiveKind::ObjectInstance(string_arg(&mut s, pos, name, "object name")?),
                "ActiveTransform" => {
                    let which = match s.next()? {
                        Some(t) if matches!(t.kind, TokenKind::Bare | TokenKind::Str) && matches!(&*t.text, "StartTime" | "EndTime" | "All") => {
                            t.text.into_owned()
                        }
                        Some(t) => {
                            return Err(s.err(t.pos, format!("ActiveTransform takes StartTime, EndTime or All, not `{}`", t.text)))
                        }
                        None => return Err(s.err(pos, "ActiveTransform needs StartTime, EndTime or All")),
                    };
                    DirectiveKind::ActiveTransform(which)
                }
                "MediumInterface" => {
                    let inside = string_arg(&mut s, pos, name, "medium name")?;
                    let outside = match s.peek()? {
                        Some(t) if t.kind == TokenKind::Str => {
                            let t = s.next()?.expect("peeked");
                            t.text.into_owned()
                        }
                        _ => inside.clone(),
                    };
                    DirectiveKind::MediumInterface { inside, outside }
                }
                "MakeNamedMaterial" => {
                    let name = string_arg(&mut s, pos, name, "material name")?;
                    DirectiveKind::MakeNamedMaterial { name, params: params(&mut s)? }
                }
                "Texture" => {
                    let tname = string_arg(&mut s, pos, name, "texture name")?;
                    let value_type = string_arg(&mut s, pos, name, "texture type (\"float\" or \"spectrum\")")?;
                    let class = string_arg(&mut s, pos, name, "texture class")?;
                    DirectiveKind::Texture(Box::new(TextureDirective { name: tname, value_type, class, params: params(&mut s)? }))
                }
                "Include" => {
                    let file = string_arg(&mut s, pos, name, "file name")?;
                    self.include(&file, pos, &loc, file_dir, &s)?;
                    continue;
                }
                _ => match entity(name) {
                    Some(directive) => {
                        let type_name = string_arg(&mut s, pos, name, "type name")?;
                        DirectiveKind::Entity { directive, type_name, params: params(&mut s)? }
                    }
                    None => {
                        // Known names are matched first: only strays get classified.
                        match classify_bare(name) {
                            Bare::Ident => {}
                            Bare::BadNumber(m) => return Err(s.err(pos, m)),
                            Bare::Number(_) => {
                                let msg = match prev_fixed {
                                    Some((d, n)) => format!("unexpected number `{}`: {} takes exactly {} numbers", name, d, n),
                                    None => format!("unexpected number `{}`: expected a directive", name),
                                };
                                return Err(s.err(pos, msg));
                            }
                            Bare::Bool(_) => return Err(s.err(pos, format!("unexpected `{}`: expected a directive", name))),
                        }
                        self.diags.warn(Some(&loc), format!("unknown directive `{}`", name))?;
                        skip_arguments(&mut s)?;
                        continue;
                    }
                },
            };
            self.push(Directive { kind, loc });
        }
        Ok(())
    }

    /// Whether to stop: another branch crossed the byte limit (the parse is then redone in
    /// order), or an earlier sibling failed (its error comes first). The error returned here
    /// is never the one reported.
    fn stopped(&self) -> Option<Error> {
        if self.shared.exceeded.load(Ordering::Relaxed) {
            return Some(Error::new("parse stopped: scene text over the byte limit"));
        }
        if self.groups.iter().any(|(g, i)| g.first_failed.load(Ordering::Relaxed) < *i) {
            return Some(Error::new("parse stopped: an earlier Include failed"));
        }
        None
    }

    /// Follows an Include in line, or defers it (see [`Pending`]) after checking it as the
    /// sequential reader does: the file is found, is not an ancestor, is not too deep.
    fn include(&mut self, file: &str, pos: Pos, loc: &FileLoc, file_dir: &Path, s: &Src) -> Result<()> {
        let at = |msg: String| located(loc, pos, s.tk.text(), msg);
        let r = self.resolve(file, file_dir).map_err(at)?;
        if self.defer {
            let bytes = std::fs::metadata(&r.path).map_or(0, |m| m.len());
            self.close_run();
            self.pending.push(Pending {
                path: r.path,
                id: r.id,
                name: r.name,
                loc: loc.clone(),
                pos,
                out_at: self.runs.len(),
                warn_at: self.diags.warnings.len(),
                bytes,
            });
            return Ok(());
        }
        let (text, dir) = read_include(self.shared, &r.path, loc, pos, s.tk.text())?;
        self.stack.push((r.id, r.name.clone()));
        let res = self.parse_text(&text, r.name, &dir);
        self.stack.pop();
        res
    }

    /// Finds an Include's file: pbrt-v3 resolves against the main file's directory; where no
    /// such file exists, the including file's directory is tried (pbrt-v4's rule). The error
    /// message is placed at the Include by the caller.
    fn resolve(&self, file: &str, file_dir: &Path) -> Result<Resolved, String> {
        let p = Path::new(file);
        let path = if p.is_absolute() {
            // Regular files only: a device such as /dev/zero would read without end.
            if !p.is_file() {
                return Err(format!("cannot find Include file \"{}\" (or it is not a regular file)", file));
            }
            p.to_path_buf()
        } else {
            let main = self.shared.main_dir.join(p);
            let local = file_dir.join(p);
            if main.is_file() {
                main
            } else if local.is_file() {
                local
            } else if main == local {
                return Err(format!("cannot find Include file \"{}\" (looked for {})", file, main.display()));
            } else {
                return Err(format!("cannot find Include file \"{}\" (looked for {} and {})", file, main.display(), local.display()));
            }
        };
        let id = identity(&path);
        let name: Arc<str> = Arc::from(path.to_string_lossy().as_ref());
        if self.stack.iter().any(|(i, _)| *i == id) {
            let chain: Vec<&str> = self.stack.iter().map(|(_, n)| &**n).chain(std::iter::once(&*name)).collect();
            return Err(format!("Include cycle: {}", chain.join(" -> ")));
        }
        if self.stack.len() > self.shared.opts.max_include_depth {
            return Err(format!("Includes nested deeper than {} files", self.shared.opts.max_include_depth));
        }
        Ok(Resolved { path, id, name })
    }
}

/// `run` over every pending Include, its results in document order.
///
/// One worker (this thread) takes the files in document order, as the sequential reader
/// would: the first unfinished Include is then always being parsed, so an error in it stops
/// the later ones early (see [`Siblings`]) even on one thread. The workers on the other rayon
/// threads take the biggest file not yet taken: rayon's halving of the list could put the
/// biggest files all on one thread (on San Miguel it did).
fn largest_first<F>(pending: &[Pending], run: F) -> Vec<Parsed>
where
    F: Fn((usize, &Pending)) -> Parsed + Sync,
{
    let n = pending.len();
    let mut by_size: Vec<usize> = (0..n).collect();
    // Stable: equal sizes keep document order.
    by_size.sort_by_key(|&i| std::cmp::Reverse(pending[i].bytes));
    let taken: Vec<AtomicBool> = (0..n).map(|_| AtomicBool::new(false)).collect();
    let slots: Vec<std::sync::Mutex<Option<Parsed>>> = (0..n).map(|_| std::sync::Mutex::new(None)).collect();
    // Claimed files stay claimed, so each worker's cursor only moves forward.
    let work = |order: &[usize]| {
        for &i in order {
            if !taken[i].swap(true, Ordering::Relaxed) {
                let parsed = run((i, &pending[i]));
                *slots[i].lock().unwrap_or_else(|e| e.into_inner()) = Some(parsed);
            }
        }
    };
    let in_order: Vec<usize> = (0..n).collect();
    rayon::scope(|sc| {
        for _ in 1..rayon::current_num_threads().min(n) {
            sc.spawn(|_| work(&by_size));
        }
        work(&in_order);
    });
    slots
        .into_iter()
        .map(|m| m.into_inner().unwrap_or_else(|e| e.into_inner()).expect("every pending Include was parsed"))
        .collect()
}

/// The runs `own[..own_end]` with the runs of `children[i]` inserted before `own[at[i]]`.
fn interleave<T>(own: Vec<Vec<T>>, own_end: usize, at: &[usize], children: Vec<Vec<Vec<T>>>) -> Vec<Vec<T>> {
    assert!(own_end <= own.len());
    let mut out = Vec::with_capacity(own_end + children.iter().map(Vec::len).sum::<usize>());
    let mut own = own.into_iter();
    let mut done = 0;
    for (&at, child) in at.iter().zip(children) {
        out.extend(own.by_ref().take(at - done));
        out.extend(child);
        done = at;
    }
    out.extend(own.take(own_end - done));
    out
}

/// `own[..own_end]` with `children[i]` inserted before `own[at[i]]` (`at` non-decreasing),
/// in one vector.
fn splice<T: Send>(mut own: Vec<T>, own_end: usize, at: &[usize], children: Vec<Vec<T>>) -> Vec<T> {
    assert!(own_end <= own.len());
    own.truncate(own_end);
    let inserts: Vec<(usize, Vec<T>)> = at.iter().copied().zip(children).collect();
    // `own` cut at the insertion points, from the back: each item is moved out once.
    let mut segments = Vec::with_capacity(inserts.len() + 1);
    for &(at, _) in inserts.iter().rev() {
        segments.push(own.split_off(at));
    }
    segments.push(own);
    let mut parts = Vec::with_capacity(2 * inserts.len() + 1);
    for (_, child) in inserts {
        parts.push(segments.pop().unwrap_or_default());
        parts.push(child);
    }
    parts.extend(segments.pop());
    par_concat_vecs(parts)
}

/// An error at the Include at `pos` of `text`, with its excerpt.
fn located(loc: &FileLoc, pos: Pos, text: &str, msg: String) -> Error {
    let e = Error::at(loc, msg);
    match excerpt_window(text, pos.line_start, pos.offset) {
        Some(ex) => e.with_excerpt(ex),
        None => e,
    }
}

/// Reads an Include's file (the Include at `pos` of `includer`) and counts its bytes.
fn read_include(shared: &Shared, path: &Path, loc: &FileLoc, pos: Pos, includer: &str) -> Result<(String, PathBuf)> {
    let text = read_source(path).map_err(|e| located(loc, pos, includer, format!("cannot read Include file: {}", e.message)))?;
    shared.add_bytes(text.len(), Some(loc))?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    Ok((text, dir))
}

/// One deferred Include, parsed: its directives and warnings up to its first error, if any.
struct Parsed {
    runs: Vec<Vec<Directive>>,
    warnings: Vec<Warning>,
    err: Option<Error>,
}

/// Parses a deferred Include of the file whose ancestors-and-self are `stack` and whose text
/// is `includer`, in a context of its own (it may run on any thread).
fn parse_pending<'s>(
    shared: &'s Shared,
    stack: &[(PathBuf, Arc<str>)],
    groups: Vec<(&'s Siblings, usize)>,
    p: &Pending,
    includer: &str,
) -> Parsed {
    let mut chain = Vec::with_capacity(stack.len() + 1);
    chain.extend_from_slice(stack);
    chain.push((p.id.clone(), p.name.clone()));
    let mut ctx = Ctx::new(shared, chain, groups);
    if let Some(e) = ctx.stopped() {
        return Parsed { runs: Vec::new(), warnings: Vec::new(), err: Some(e) };
    }
    let (text, dir) = match read_include(shared, &p.path, &p.loc, p.pos, includer) {
        Ok(t) => t,
        Err(e) => return Parsed { runs: Vec::new(), warnings: Vec::new(), err: Some(e) },
    };
    let r = ctx.parse_text(&text, p.name.clone(), &dir);
    Parsed { runs: ctx.take_runs(), warnings: ctx.diags.warnings, err: r.err() }
}

/// Exactly `N` bare numbers after the directive at `at`.
fn fixed<const N: usize>(s: &mut Src, at: Pos, name: &str) -> Result<[f64; N]> {
    let mut v = [0.0; N];
    for (i, slot) in v.iter_mut().enumerate() {
        match s.number()? {
            Some(x) => *slot = x,
            None => {
                let found = match s.peek()? {
                    Some(t) => format!("`{}`", t.text),
                    None => "the end of the file".to_string(),
                };
                return Err(s.err(at, format!("{} takes {} numbers, found {} before {}", name, N, i, found)));
            }
        }
    }
    Ok(v)
}

/// 16 numbers, in brackets or not.
fn matrix(s: &mut Src, at: Pos, name: &str) -> Result<[f64; 16]> {
    let open = match s.peek()? {
        Some(t) if t.kind == TokenKind::Open => t.pos,
        _ => return fixed::<16>(s, at, name),
    };
    s.next()?;
    let mut m = [0.0; 16];
    let mut n = 0usize;
    loop {
        if let Some(x) = s.number()? {
            if n < 16 {
                m[n] = x;
            }
            n += 1;
            continue;
        }
        match s.next()? {
            Some(t) if t.kind == TokenKind::Close => break,
            Some(t) => return Err(s.err(t.pos, format!("expected a number or ']' in {} matrix, found `{}`", name, t.text))),
            None => return Err(s.err(open, format!("unterminated '[' in {}", name))),
        }
    }
    if n != 16 {
        return Err(s.err(at, format!("{} takes 16 numbers, found {}", name, n)));
    }
    Ok(m)
}

/// One quoted string argument of the directive at `at`.
fn string_arg(s: &mut Src, at: Pos, name: &str, what: &str) -> Result<String> {
    match s.peek()? {
        Some(t) if t.kind == TokenKind::Str => Ok(s.next()?.expect("peeked").text.into_owned()),
        Some(t) => {
            let msg = format!("{} needs a quoted {}, found `{}`", name, what, t.text);
            Err(s.err(at, msg))
        }
        None => Err(s.err(at, format!("{} needs a quoted {}, found the end of the file", name, what))),
    }
}

/// Tokens up to the next directive-like bare word, for an unknown directive.
fn skip_arguments(s: &mut Src) -> Result<()> {
    loop {
        match s.peek()? {
            None => return Ok(()),
            Some(t) if t.kind == TokenKind::Bare && classify_bare(&t.text) == Bare::Ident => return Ok(()),
            Some(_) => {
                s.next()?;
            }
        }
    }
}

/// `"type name" value` or `"type name" [ values ]`, repeated while a quoted string follows.
fn params(s: &mut Src) -> Result<Vec<RawParam>> {
    let mut out = Vec::new();
    while let Some(t) = s.peek()? {
        if t.kind != TokenKind::Str {
            break;
        }
        let decl = s.next()?.expect("peeked");
        let mut words = decl.text.split([' ', '\t']).filter(|w| !w.is_empty());
        let (ty, name) = match (words.next(), words.next(), words.next()) {
            (Some(ty), Some(name), None) => (ty.to_string(), name.to_string()),
            _ => {
                return Err(s.err(decl.pos, format!("parameter declaration \"{}\" is not of the form \"type name\"", decl.text)));
            }
        };
        let loc = s.loc(decl.pos);
        let is_bool = ty == "bool";
        let mut acc = Acc::Empty;
        match s.next()? {
            None => return Err(s.err(decl.pos, format!("parameter \"{}\" has no value", decl.text))),
            Some(v) if v.kind == TokenKind::Open => {
                let open = v.pos;
                loop {
                    // Number lists dominate real scenes: take them without building tokens.
                    if let Acc::Empty | Acc::Num(_) = acc {
                        if s.peeked.is_none() {
                            if let Some(x) = s.tk.try_number() {
                                match &mut acc {
                                    Acc::Num(v) => v.push(x),
                                    _ => acc = Acc::Num(vec![x]),
                                }
                                continue;
                            }
                        }
                    }
                    match s.next()? {
                        None => return Err(s.err(open, format!("unterminated '[' in the values of \"{}\"", decl.text))),
                        Some(v) if v.kind == TokenKind::Close => break,
                        Some(v) if v.kind == TokenKind::Open => {
                            return Err(s.err(v.pos, format!("unexpected '[' in the values of \"{}\"", decl.text)))
                        }
                        Some(v) => add_value(s, &mut acc, v, &decl.text, is_bool, true)?,
                    }
                }
            }
            Some(v) if v.kind == TokenKind::Close => {
                return Err(s.err(v.pos, format!("unexpected ']' after parameter \"{}\"", decl.text)))
            }
            Some(v) => add_value(s, &mut acc, v, &decl.text, is_bool, false)?,
        }
        let values = match acc {
            Acc::Num(v) => ParamValues::Numbers(v),
            Acc::Bool(v) => ParamValues::Bools(v),
            Acc::Str(v) if is_bool && v.iter().all(|x| x == "true" || x == "false") => {
                ParamValues::Bools(v.iter().map(|x| x == "true").collect())
            }
            Acc::Str(v) => ParamValues::Strings(v),
            Acc::Empty => match ty.as_str() {
                "bool" => ParamValues::Bools(Vec::new()),
                "string" | "texture" => ParamValues::Strings(Vec::new()),
                _ => ParamValues::Numbers(Vec::new()),
            },
        };
        out.push(RawParam { ty, name, values, loc });
    }
    Ok(out)
}

fn add_value(s: &Src, acc: &mut Acc, v: Token, decl: &str, is_bool: bool, in_list: bool) -> Result<()> {
    let mixed = |s: &Src, pos| Err(s.err(pos, format!("mixed value kinds (numbers, strings, bools) in the values of \"{}\"", decl)));
    match v.kind {
        TokenKind::Str => match acc {
            Acc::Empty => *acc = Acc::Str(vec![v.text.into_owned()]),
            Acc::Str(x) => x.push(v.text.into_owned()),
            // A bool parameter may mix "true" and true.
            Acc::Bool(x) if is_bool && (v.text == "true" || v.text == "false") => x.push(v.text == "true"),
            _ => return mixed(s, v.pos),
        },
        _ => match classify_bare(&v.text) {
            Bare::Number(n) => match acc {
                Acc::Empty => *acc = Acc::Num(vec![n]),
                Acc::Num(x) => x.push(n),
                _ => return mixed(s, v.pos),
            },
            Bare::Bool(b) => match acc {
                Acc::Empty => *acc = Acc::Bool(vec![b]),
                Acc::Bool(x) => x.push(b),
                Acc::Str(x) if is_bool => x.push(v.text.into_owned()),
                _ => return mixed(s, v.pos),
            },
            Bare::BadNumber(m) => return Err(s.err(v.pos, m)),
            Bare::Ident => {
                let hint = if in_list { " (missing ']'?)" } else { "" };
                let msg = format!("expected a value for \"{}\" (number, quoted string or bool), found `{}`{}", decl, v.text, hint);
                return Err(s.err(v.pos, msg));
            }
        },
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Vec<Directive>> {
        let mut d = Diagnostics::new(false);
        parse_str(text, "t.pbrt", Path::new("/nonexistent-dir"), &ParseOptions::default(), &mut d)
    }

    /// Children go before `own[at[i]]`, in order (several at one point too); `own` past
    /// `own_end` is dropped.
    #[test]
    fn splice_inserts_in_order() {
        let own: Vec<u32> = (0..10).collect();
        let children = vec![vec![100, 101], vec![], vec![200], vec![300]];
        assert_eq!(splice(own.clone(), 8, &[0, 3, 3, 8], children), [100, 101, 0, 1, 2, 200, 3, 4, 5, 6, 7, 300]);
        assert_eq!(splice(own.clone(), 10, &[], Vec::new()), own);
        assert_eq!(splice(own, 2, &[1], vec![vec![9]]), [0, 9, 1]);
    }

    #[test]
    fn locations_of_directives_and_params() {
        let ds = parse("WorldBegin\n  Shape \"sphere\"  \"float radius\" 2\n\t\"bool b\" \"true\"").unwrap();
        assert_eq!((ds[0].loc.line, ds[0].loc.col), (1, 1));
        assert_eq!((ds[1].loc.line, ds[1].loc.col), (2, 3));
        let DirectiveKind::Entity { params, .. } = &ds[1].kind else { panic!("not an entity") };
        assert_eq!((params[0].loc.line, params[0].loc.col), (2, 19));
        assert_eq!(params[0].values, ParamValues::Numbers(vec![2.0]));
        assert_eq!((params[1].loc.line, params[1].loc.col), (3, 2));
        assert_eq!(params[1].values, ParamValues::Bools(vec![true]));
    }

    #[test]
    fn value_kinds() {
        let ds = parse("Shape \"x\" \"bool a\" [true \"false\"] \"string s\" [] \"bool c\" \"maybe\" \"foo bar\" [1]").unwrap();
        let DirectiveKind::Entity { params, .. } = &ds[0].kind else { panic!() };
        assert_eq!(params[0].values, ParamValues::Bools(vec![true, false]));
        assert_eq!(params[1].values, ParamValues::Strings(vec![]));
        // Not a bool word: kept as written, the builder reports it.
        assert_eq!(params[2].values, ParamValues::Strings(vec!["maybe".into()]));
        assert_eq!((params[3].ty.as_str(), params[3].name.as_str()), ("foo", "bar"));
        assert!(parse("Shape \"x\" \"float a\" [1 \"b\"]").unwrap_err().message.contains("mixed"));
        assert!(parse("Shape \"x\" \"float a\" [1 true]").unwrap_err().message.contains("mixed"));
    }

    #[test]
    fn transforms() {
        let m: Vec<String> = (0..16).map(|i| i.to_string()).collect();
        let b = parse(&format!("Transform [{}]", m.join(" "))).unwrap();
        let u = parse(&format!("ConcatTransform {}", m.join(" "))).unwrap();
        let want: [f64; 16] = std::array::from_fn(|i| i as f64);
        assert_eq!(b[0].kind, DirectiveKind::Transform(Box::new(want)));
        assert_eq!(u[0].kind, DirectiveKind::ConcatTransform(Box::new(want)));
        assert!(parse(&format!("Transform [{}]", m[..15].join(" "))).is_err());
        assert!(parse("Translate 1 2 3 4").unwrap_err().message.contains("exactly 3"));
    }

    #[test]
    fn medium_interface_and_active_transform() {
        let ds = parse("MediumInterface \"a\" \"b\" MediumInterface \"c\" ActiveTransform EndTime").unwrap();
        assert_eq!(ds[0].kind, DirectiveKind::MediumInterface { inside: "a".into(), outside: "b".into() });
        assert_eq!(ds[1].kind, DirectiveKind::MediumInterface { inside: "c".into(), outside: "c".into() });
        assert_eq!(ds[2].kind, DirectiveKind::ActiveTransform("EndTime".into()));
    }

    #[test]
    fn runs_fill_up_in_order_and_are_never_empty() {
        let n = 2 * RUN_CAPACITY + 5;
        let text = "Identity\n".repeat(n);
        let mut d = Diagnostics::new(false);
        let ds = parse_main(&text, Arc::from("t"), PathBuf::from("t"), Path::new("."), &ParseOptions::default(), &mut d).unwrap();
        let lens: Vec<usize> = ds.runs().iter().map(Vec::len).collect();
        assert_eq!(lens, [RUN_CAPACITY, RUN_CAPACITY, 5]);
        assert_eq!(ds.len(), n);
        let lines: Vec<u32> = ds.into_iter().map(|d| d.loc.line).collect();
        assert_eq!(lines, (1..=n as u32).collect::<Vec<_>>());
        let empty = parse_main("", Arc::from("t"), PathBuf::from("t"), Path::new("."), &ParseOptions::default(), &mut d).unwrap();
        assert!(empty.is_empty() && empty.runs().is_empty());
    }

    #[test]
    fn unknown_directive_warns_and_skips() {
        let mut d = Diagnostics::new(false);
        let ds = parse_str("Foo \"a\" [1 2] 3 WorldBegin", "t", Path::new("."), &ParseOptions::default(), &mut d).unwrap();
        assert_eq!(ds.len(), 1);
        assert_eq!(d.warnings.len(), 1);
        let mut d = Diagnostics::new(true);
        assert!(parse_str("Foo", "t", Path::new("."), &ParseOptions::default(), &mut d).is_err());
    }
}
