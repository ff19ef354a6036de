//! pbrt-v3 scene-file reader: text in, located directives out.
//!
//! This module knows the *syntax* of pbrt-v3 files (tokens, directives, parameter lists,
//! `Include`, gzip) and nothing of what the directives mean: the scene builder in
//! [`crate::scene`] gives them their semantics. Every directive and parameter carries the
//! [`FileLoc`] where it starts.

use crate::diag::FileLoc;

pub mod tokenizer;
pub mod parser;

pub use parser::{parse_file, parse_file_runs, parse_str, read_source, Directives, ParseOptions};

/// Values of one parameter as written; the builder checks them against the declared type.
#[derive(Clone, Debug, PartialEq)]
pub enum ParamValues {
    /// All numbers, for `integer`, `float`, `point*`, `vector*`, `normal`, `rgb`/`color`,
    /// `xyz`, `blackbody` and inline `spectrum` values. Kept as f64 so that integer
    /// parameters can be checked exactly.
    Numbers(Vec<f64>),
    /// For `string`, `texture`, and `spectrum` given as an `.spd` file name.
    Strings(Vec<String>),
    /// For `bool` (pbrt-v3 writes them as `"true"`/`"false"` strings or bare `true`/`false`).
    Bools(Vec<bool>),
}

impl ParamValues {
    pub fn len(&self) -> usize {
        match self {
            ParamValues::Numbers(v) => v.len(),
            ParamValues::Strings(v) => v.len(),
            ParamValues::Bools(v) => v.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One `"type name" [values]` parameter as written in the file.
#[derive(Clone, Debug, PartialEq)]
pub struct RawParam {
    /// The declared type word, e.g. `"float"`, `"point3"`, `"color"` (not yet validated).
    pub ty: String,
    pub name: String,
    pub values: ParamValues,
    pub loc: FileLoc,
}

/// A directive with its parameters. Transform arguments are given as written.
///
/// The payloads of more than 48 bytes are boxed (they are rare, or, for the matrices, the
/// box costs less than carrying them inline in every directive): San Miguel has 220,000
/// directives, and their size is memory written by the parser and read by the builder.
#[derive(Clone, Debug, PartialEq)]
pub enum DirectiveKind {
    AttributeBegin,
    AttributeEnd,
    TransformBegin,
    TransformEnd,
    Identity,
    Translate([f64; 3]),
    Scale([f64; 3]),
    /// angle in degrees, then axis.
    Rotate([f64; 4]),
    /// eye, look, up.
    LookAt(Box<[f64; 9]>),
    CoordinateSystem(String),
    CoordSysTransform(String),
    /// 16 numbers in pbrt's order (the transpose of a row-major matrix).
    Transform(Box<[f64; 16]>),
    ConcatTransform(Box<[f64; 16]>),
    /// `"StartTime"`, `"EndTime"` or `"All"`.
    ActiveTransform(String),
    TransformTimes(f64, f64),
    ReverseOrientation,
    WorldBegin,
    WorldEnd,
    ObjectBegin(String),
    ObjectEnd,
    ObjectInstance(String),
    /// `Camera`, `Film`, `Sampler`, `PixelFilter`, `Integrator`, `Accelerator`, `Shape`,
    /// `Material`, `LightSource`, `AreaLightSource`, `MakeNamedMedium`: a type name and parameters.
    Entity { directive: EntityDirective, type_name: String, params: Vec<RawParam> },
    MakeNamedMaterial { name: String, params: Vec<RawParam> },
    NamedMaterial(String),
    Texture(Box<TextureDirective>),
    MediumInterface { inside: String, outside: String },
}

/// `Texture "name" "float|spectrum|color" "class" params`.
#[derive(Clone, Debug, PartialEq)]
pub struct TextureDirective {
    pub name: String,
    pub value_type: String,
    pub class: String,
    pub params: Vec<RawParam>,
}

/// The directives of the form `Name "type" params...`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum EntityDirective {
    Camera,
    Film,
    Sampler,
    PixelFilter,
    Integrator,
    Accelerator,
    Shape,
    Material,
    LightSource,
    AreaLightSource,
    MakeNamedMedium,
}

impl EntityDirective {
    pub fn name(self) -> &'static str {
        match self {
            EntityDirective::Camera => "Camera",
            EntityDirective::Film => "Film",
            EntityDirective::Sampler => "Sampler",
            EntityDirective::PixelFilter => "PixelFilter",
            EntityDirective::Integrator => "Integrator",
            EntityDirective::Accelerator => "Accelerator",
            EntityDirective::Shape => "Shape",
            EntityDirective::Material => "Material",
            EntityDirective::LightSource => "LightSource",
            EntityDirective::AreaLightSource => "AreaLightSource",
            EntityDirective::MakeNamedMedium => "MakeNamedMedium",
        }
    }
}

/// A directive and where it starts. `Include` never appears: the parser follows it and
/// emits the included file's directives in its place, each with its own location.
#[derive(Clone, Debug, PartialEq)]
pub struct Directive {
    pub kind: DirectiveKind,
    pub loc: FileLoc,
}
