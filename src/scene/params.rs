//! pbrt-v3's ParamSet: typed look-ups that remember what was used, so that every parameter
//! nobody asked for can be reported with its location (typos surface at once).

use crate::diag::{Diagnostics, Error, FileLoc, Result};
use crate::geometry::{Rgb, Vec2, Vec3};
use crate::parse::{ParamValues, RawParam};
use std::sync::atomic::{AtomicBool, Ordering};
use std::path::Path;

/// Declared parameter types, with pbrt-v3's synonyms folded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParamType {
    Integer,
    Float,
    Point2,
    Vector2,
    Point3,
    Vector3,
    Normal,
    Bool,
    String,
    Texture,
    Rgb,
    Xyz,
    Blackbody,
    Spectrum,
}

impl ParamType {
    pub fn from_word(w: &str) -> Option<ParamType> {
        Some(match w {
            "integer" => ParamType::Integer,
            "float" => ParamType::Float,
            "point2" => ParamType::Point2,
            "vector2" => ParamType::Vector2,
            "point" | "point3" => ParamType::Point3,
            "vector" | "vector3" => ParamType::Vector3,
            "normal" | "normal3" => ParamType::Normal,
            "bool" => ParamType::Bool,
            "string" => ParamType::String,
            "texture" => ParamType::Texture,
            "rgb" | "color" => ParamType::Rgb,
            "xyz" => ParamType::Xyz,
            "blackbody" => ParamType::Blackbody,
            "spectrum" => ParamType::Spectrum,
            _ => return None,
        })
    }
    fn is_spectrum(self) -> bool {
        matches!(self, ParamType::Rgb | ParamType::Xyz | ParamType::Blackbody | ParamType::Spectrum)
    }
}

/// One typed parameter. `used` is atomic only so that a Scene holding a ParamSet is Sync.
#[derive(Debug)]
pub struct Param {
    pub ty: ParamType,
    pub name: String,
    pub values: ParamValues,
    pub loc: FileLoc,
    used: AtomicBool,
}

impl Clone for Param {
    fn clone(&self) -> Self {
        Param {
            ty: self.ty,
            name: self.name.clone(),
            values: self.values.clone(),
            loc: self.loc.clone(),
            used: AtomicBool::new(self.used.load(Ordering::Relaxed)),
        }
    }
}

impl Param {
    fn mark(&self) {
        self.used.store(true, Ordering::Relaxed);
    }
}

/// A parameter list with used-tracking. Look-ups take `&self`.
#[derive(Clone, Debug, Default)]
pub struct ParamSet {
    params: Vec<Param>,
    /// Location of the directive the parameters belong to.
    pub loc: Option<FileLoc>,
}

fn type_error(p: &Param, what: &str) -> Error {
    Error::at(&p.loc, format!("parameter \"{}\": {}", p.name, what))
}

impl ParamSet {
    /// Validates declared types and value kinds. Unknown types are a warning (pbrt-v3 skips
    /// such parameters); value-kind mismatches (numbers for a string, …) are errors. A later
    /// parameter of the same name replaces an earlier one, as in pbrt-v3.
    pub fn from_raw(raw: Vec<RawParam>, loc: Option<FileLoc>, diags: &mut Diagnostics) -> Result<ParamSet> {
        let mut params: Vec<Param> = Vec::with_capacity(raw.len());
        for r in raw {
            let Some(ty) = ParamType::from_word(&r.ty) else {
                diags.warn(Some(&r.loc), format!("unknown parameter type \"{}\" for \"{}\": ignored", r.ty, r.name))?;
                continue;
            };
            let ok = match (&r.values, ty) {
                (ParamValues::Numbers(_), ParamType::String | ParamType::Texture | ParamType::Bool) => false,
                (ParamValues::Strings(_), ParamType::String | ParamType::Texture | ParamType::Spectrum) => true,
                (ParamValues::Strings(_), _) => false,
                (ParamValues::Bools(_), ParamType::Bool) => true,
                (ParamValues::Bools(_), _) => false,
                (ParamValues::Numbers(_), _) => true,
            };
            if !ok {
                return Err(Error::at(&r.loc, format!("parameter \"{} {}\": values of the wrong kind", r.ty, r.name)));
            }
            let n = r.values.len();
            let per = match ty {
                ParamType::Point2 | ParamType::Vector2 => 2,
                ParamType::Point3 | ParamType::Vector3 | ParamType::Normal | ParamType::Rgb | ParamType::Xyz => 3,
                ParamType::Spectrum if matches!(r.values, ParamValues::Numbers(_)) => 2,
                _ => 1,
            };
            if n == 0 || n % per != 0 {
                return Err(Error::at(
                    &r.loc,
                    format!("parameter \"{} {}\": {} values, expected a non-zero multiple of {}", r.ty, r.name, n, per),
                ));
            }
            if let ParamValues::Numbers(v) = &r.values {
                if let Some(bad) = v.iter().find(|x| !x.is_finite()) {
                    return Err(Error::at(&r.loc, format!("parameter \"{}\": non-finite value {}", r.name, bad)));
                }
                if ty == ParamType::Integer {
                    if let Some(bad) = v.iter().find(|x| x.fract() != 0.0 || x.abs() > i32::MAX as f64) {
                        return Err(Error::at(&r.loc, format!("parameter \"integer {}\": {} is not an integer", r.name, bad)));
                    }
                }
            }
            params.retain(|p| p.name != r.name);
            params.push(Param { ty, name: r.name, values: r.values, loc: r.loc, used: AtomicBool::new(false) });
        }
        Ok(ParamSet { params, loc })
    }

    pub fn is_empty(&self) -> bool {
        self.params.is_empty()
    }

    /// Finds `name` with one of the accepted types and marks it used. A parameter with the
    /// right name but another type is an error (pbrt-v3 silently ignores it; a typo'd type
    /// is almost always a mistake, and silence would hide it).
    fn find(&self, name: &str, types: &[ParamType]) -> Result<Option<&Param>> {
        for p in self.params.iter().rev() {
            if p.name == name {
                if types.contains(&p.ty) {
                    p.mark();
                    return Ok(Some(p));
                }
                return Err(type_error(p, &format!("declared as {:?}, expected {:?}", p.ty, types)));
            }
        }
        Ok(None)
    }

    fn numbers<'a>(&self, p: &'a Param) -> Result<&'a [f64]> {
        match &p.values {
            ParamValues::Numbers(v) => Ok(v),
            _ => Err(type_error(p, "expected numbers")),
        }
    }

    fn single<'a>(&self, p: &'a Param, v: &'a [f64]) -> Result<f64> {
        if v.len() != 1 {
            return Err(type_error(p, &format!("expected 1 value, found {}", v.len())));
        }
        Ok(v[0])
    }

    pub fn float(&self, name: &str, default: f32) -> Result<f32> {
        Ok(self.float_opt(name)?.unwrap_or(default))
    }
    pub fn float_opt(&self, name: &str) -> Result<Option<f32>> {
        match self.find(name, &[ParamType::Float])? {
            Some(p) => Ok(Some(self.single(p, self.numbers(p)?)? as f32)),
            None => Ok(None),
        }
    }
    pub fn floats(&self, name: &str) -> Result<Option<&[f64]>> {
        self.all_numbers(name, ParamType::Float)
    }
    pub fn int(&self, name: &str, default: i32) -> Result<i32> {
        match self.find(name, &[ParamType::Integer])? {
            Some(p) => Ok(self.single(p, self.numbers(p)?)? as i32),
            None => Ok(default),
        }
    }
    /// All values of an integer parameter (e.g. `indices`), already checked to be integers.
    pub fn ints(&self, name: &str) -> Result<Option<&[f64]>> {
        self.all_numbers(name, ParamType::Integer)
    }
    fn all_numbers(&self, name: &str, ty: ParamType) -> Result<Option<&[f64]>> {
        match self.find(name, &[ty])? {
            Some(p) => Ok(Some(self.numbers(p)?)),
            None => Ok(None),
        }
    }
    pub fn bool(&self, name: &str, default: bool) -> Result<bool> {
        match self.find(name, &[ParamType::Bool])? {
            Some(p) => match &p.values {
                ParamValues::Bools(v) if v.len() == 1 => Ok(v[0]),
                _ => Err(type_error(p, "expected one bool")),
            },
            None => Ok(default),
        }
    }
    pub fn string(&self, name: &str, default: &str) -> Result<String> {
        Ok(self.string_opt(name)?.unwrap_or_else(|| default.to_string()))
    }
    pub fn string_opt(&self, name: &str) -> Result<Option<String>> {
        self.one_string(name, ParamType::String, "expected one string")
    }
    /// The name of a texture given as `"texture name" "texname"`.
    pub fn texture_name(&self, name: &str) -> Result<Option<String>> {
        self.one_string(name, ParamType::Texture, "expected one texture name")
    }
    fn one_string(&self, name: &str, ty: ParamType, expected: &str) -> Result<Option<String>> {
        match self.find(name, &[ty])? {
            Some(p) => match &p.values {
                ParamValues::Strings(v) if v.len() == 1 => Ok(Some(v[0].clone())),
                _ => Err(type_error(p, expected)),
            },
            None => Ok(None),
        }
    }
    fn vec3s(&self, name: &str, ty: ParamType) -> Result<Option<Vec<Vec3>>> {
        match self.find(name, &[ty])? {
            Some(p) => {
                let v = self.numbers(p)?;
                Ok(Some(v.chunks_exact(3).map(|c| Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32)).collect()))
            }
            None => Ok(None),
        }
    }
    pub fn point3s(&self, name: &str) -> Result<Option<Vec<Vec3>>> {
        self.vec3s(name, ParamType::Point3)
    }
    pub fn normals(&self, name: &str) -> Result<Option<Vec<Vec3>>> {
        self.vec3s(name, ParamType::Normal)
    }
    pub fn vector3s(&self, name: &str) -> Result<Option<Vec<Vec3>>> {
        self.vec3s(name, ParamType::Vector3)
    }
    pub fn point3(&self, name: &str, default: Vec3) -> Result<Vec3> {
        self.single_vec3(name, ParamType::Point3, default)
    }
    pub fn vector3(&self, name: &str, default: Vec3) -> Result<Vec3> {
        self.single_vec3(name, ParamType::Vector3, default)
    }
    fn single_vec3(&self, name: &str, ty: ParamType, default: Vec3) -> Result<Vec3> {
        match self.find(name, &[ty])? {
            Some(p) => {
                let v = self.numbers(p)?;
                if v.len() != 3 {
                    return Err(type_error(p, &format!("expected 3 values, found {}", v.len())));
                }
                Ok(Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32))
            }
            None => Ok(default),
        }
    }
    /// `point2`/`float` pairs, e.g. `uv`/`st` texture coordinates (pbrt-v3 accepts both).
    pub fn point2s(&self, name: &str) -> Result<Option<Vec<Vec2>>> {
        match self.find(name, &[ParamType::Point2, ParamType::Float, ParamType::Vector2])? {
            Some(p) => {
                let v = self.numbers(p)?;
                if v.len() % 2 != 0 {
                    return Err(type_error(p, "odd number of values for 2D points"));
                }
                Ok(Some(v.chunks_exact(2).map(|c| Vec2::new(c[0] as f32, c[1] as f32)).collect()))
            }
            None => Ok(None),
        }
    }

    /// A spectrum-valued parameter (`rgb`/`color`, `xyz`, `blackbody`, `spectrum`) as linear
    /// RGB, converted as pbrt-v3 does. `base_dir` resolves `.spd` file names.
    pub fn rgb_opt(&self, name: &str, base_dir: &Path) -> Result<Option<Rgb>> {
        let Some(p) = self
            .params
            .iter()
            .rev()
            .find(|p| p.name == name && p.ty.is_spectrum())
        else {
            // A same-named parameter of a non-spectrum type is an error, as elsewhere.
            if let Some(p) = self.params.iter().rev().find(|p| p.name == name) {
                if p.ty != ParamType::Texture {
                    return Err(type_error(p, "expected a spectrum (rgb, xyz, blackbody or spectrum)"));
                }
            }
            return Ok(None);
        };
        p.mark();
        let rgb = match (&p.values, p.ty) {
            (ParamValues::Numbers(v), ParamType::Rgb) => {
                if v.len() != 3 {
                    return Err(type_error(p, &format!("expected 3 values, found {}", v.len())));
                }
                Rgb::new(v[0] as f32, v[1] as f32, v[2] as f32)
            }
            (ParamValues::Numbers(v), ParamType::Xyz) => {
                if v.len() != 3 {
                    return Err(type_error(p, &format!("expected 3 values, found {}", v.len())));
                }
                super::spectrum::xyz_to_rgb(Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32))
            }
            (ParamValues::Numbers(v), ParamType::Blackbody) => super::spectrum::blackbody_param_to_rgb(v)
                .map_err(|m| type_error(p, &m))?,
            (ParamValues::Numbers(v), ParamType::Spectrum) => super::spectrum::sampled_to_rgb(v)
                .map_err(|m| type_error(p, &m))?,
            (ParamValues::Strings(v), ParamType::Spectrum) if v.len() == 1 => {
                let path = base_dir.join(&v[0]);
                super::spectrum::spd_file_to_rgb(&path).map_err(|m| type_error(p, &m))?
            }
            _ => return Err(type_error(p, "malformed spectrum value")),
        };
        Ok(Some(rgb))
    }

    /// The names of parameters of a spectrum or texture type `name`, for material inputs
    /// that may be either (`"rgb Kd"` or `"texture Kd"`). Returns whether `name` is a texture.
    pub fn is_texture(&self, name: &str) -> bool {
        self.params.iter().rev().find(|p| p.name == name).is_some_and(|p| p.ty == ParamType::Texture)
    }

    /// Marks the parameter `name` (any type) used: for parameters read and deliberately ignored.
    pub fn mark_used(&self, name: &str) {
        for p in self.params.iter().filter(|p| p.name == name) {
            p.mark();
        }
    }

    /// Whether a parameter `name` (any type) is present.
    pub fn has(&self, name: &str) -> bool {
        self.params.iter().any(|p| p.name == name)
    }

    /// Marks every parameter used (for shapes whose parameters are consumed elsewhere).
    pub fn mark_all_used(&self) {
        for p in &self.params {
            p.mark();
        }
    }

    /// Parameters that were never looked up, in file order.
    pub fn unused(&self) -> impl Iterator<Item = &Param> {
        self.params.iter().filter(|p| !p.used.load(Ordering::Relaxed))
    }

    /// Reports every unused parameter as a located warning ("parameter "x" unused").
    pub fn report_unused(&self, what: &str, diags: &mut Diagnostics) -> Result<()> {
        for p in self.unused() {
            diags.warn(Some(&p.loc), format!("{}: parameter \"{}\" unused", what, p.name))?;
        }
        Ok(())
    }

    /// Adds or replaces a parameter (for `--set NAME=VALUE` overrides of integrator parameters).
    pub fn set(&mut self, ty: ParamType, name: &str, values: ParamValues, loc: FileLoc) {
        self.params.retain(|p| p.name != name);
        self.params.push(Param { ty, name: name.to_string(), values, loc, used: AtomicBool::new(false) });
    }

    pub fn iter(&self) -> impl DoubleEndedIterator<Item = &Param> {
        self.params.iter()
    }
}
