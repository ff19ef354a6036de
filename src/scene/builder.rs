//! pbrt-v3 semantics over parsed directives: graphics state, CTM stack, named coordinate
//! systems, materials, textures, lights, object instancing (api.cpp's behaviour).
//!
//! Shapes are collected as jobs while the directives are walked and created in parallel at the
//! end (rayon, results in job order, so the output does not depend on the thread count).
//! Instances are then expanded to world-space meshes: one mesh per object shape and
//! handedness, holding all its instances.

use super::lights::{make_area_light, make_light, AreaLightDesc};
use super::materials::{make_material, MaterialEnv};
use super::shapes::{create_shape, ShapeContext, ShapeMesh};
use super::textures::{float_param_opt, make_texture, spectrum_param_opt, NamedTextures, TextureStore};
use super::*;
use crate::diag::{Diagnostics, Error, FileLoc, Result, Warning};
use crate::geometry::{swaps_handedness, Mat3, Mat4, Rgb, Vec3};
use crate::parse::{Directive, DirectiveKind, EntityDirective, ParseOptions, RawParam};
use crate::stats::StageTimer;
use rayon::prelude::*;
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::sync::Arc;

#[derive(Clone, Debug, Default)]
pub struct LoadOptions {
    /// Turn every warning into an error.
    pub strict: bool,
}

/// Parses and builds the scene at `path`, recording the parse and build stage timings.
pub fn load_scene(path: &Path, opts: &LoadOptions) -> Result<Scene> {
    let mut diags = Diagnostics::new(opts.strict);
    let t = StageTimer::start("parse");
    let directives = crate::parse::parse_file_runs(path, &ParseOptions::default(), &mut diags)?;
    let parse_timing = t.finish();
    let t = StageTimer::start("build");
    let base_dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let base_dir = if base_dir.as_os_str().is_empty() { PathBuf::from(".") } else { base_dir };
    let mut scene = build_scene(directives, &base_dir, diags)?;
    scene.timings.push(parse_timing);
    scene.timings.push(t.finish());
    Ok(scene)
}

/// Builds a scene from directives (already parsed); `base_dir` is the main file's directory,
/// against which relative file names resolve first (pbrt-v3's rule).
pub fn build_scene(directives: impl IntoIterator<Item = Directive>, base_dir: &Path, diags: Diagnostics) -> Result<Scene> {
    let mut b = Builder::new(base_dir, diags);
    for d in directives {
        b.directive(d)?;
    }
    b.finish()
}

/// Where we are in the file (pbrt-v3's APIState).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Block {
    Options,
    World,
    AfterWorld,
}

/// The attribute-scoped part of pbrt-v3's GraphicsState.
#[derive(Clone, Debug)]
struct GState {
    /// `None`: the interface material (`Material ""` / `"none"`).
    material: Option<MaterialId>,
    area_light: Option<Rc<AreaLightDesc>>,
    reverse_orientation: bool,
    textures: Rc<NamedTextures>,
    named_materials: Rc<HashMap<String, Option<MaterialId>>>,
}

/// A Shape directive waiting to be created.
struct ShapeJob {
    name: String,
    params: ParamSet,
    ctx: ShapeContext,
    material: Option<MaterialId>,
    area_light: Option<Rc<AreaLightDesc>>,
    alpha: Option<TexRef<f32>>,
    in_object: bool,
    /// Number of builder warnings before this shape: its own warnings go there.
    warn_pos: usize,
}

/// The part of a job the parallel stage needs (Rc-free, so it can cross threads).
struct JobInput {
    name: String,
    params: ParamSet,
    ctx: ShapeContext,
}

struct Entity {
    name: String,
    params: ParamSet,
    loc: FileLoc,
}

struct Builder {
    diags: Diagnostics,
    base_dir: PathBuf,
    block: Block,
    /// pbrt-v3's curTransform[0..2] (start and end time) and activeTransformBits.
    ctm: [Mat4; 2],
    active: [bool; 2],
    gs: GState,
    gs_stack: Vec<GState>,
    tr_stack: Vec<([Mat4; 2], [bool; 2])>,
    named_coords: HashMap<String, [Mat4; 2]>,
    camera: Option<(Entity, Mat4)>,
    film: Option<Entity>,
    sampler: Option<Entity>,
    filter: Option<Entity>,
    integrator: Option<Entity>,
    store: TextureStore,
    materials: Vec<Material>,
    reduced_warned: HashSet<String>,
    once_warned: HashSet<&'static str>,
    lights: Vec<Light>,
    jobs: Vec<ShapeJob>,
    /// Object definitions: the jobs created inside each; `object_names` maps to the latest.
    objects: Vec<Vec<usize>>,
    object_names: HashMap<String, usize>,
    current_object: Option<usize>,
    instances: Vec<(usize, Mat4)>,
    /// Directory of each source file (for the second search directory), by file name.
    file_dirs: HashMap<Arc<str>, PathBuf>,
    /// Location of the last directive (end-of-input messages point there).
    last_loc: Option<FileLoc>,
}

fn mat_from_pbrt(m: &[f64; 16]) -> Mat4 {
    // pbrt-v3 transposes the 16 numbers as written: they are the matrix's columns.
    let mut a = [0f32; 16];
    for (d, s) in a.iter_mut().zip(m) {
        *d = *s as f32;
    }
    Mat4::from_cols_array(&a)
}

/// pbrt-v3's LookAt: the world-to-camera transform of a camera at `eye` looking at `look`.
/// Returns `None` when `up` and the view direction are parallel (pbrt-v3 errors and uses identity).
fn look_at(eye: Vec3, look: Vec3, up: Vec3) -> Option<Mat4> {
    let dir = (look - eye).normalize_or_zero();
    let right = up.normalize_or_zero().cross(dir);
    if dir == Vec3::ZERO || right.length() == 0.0 {
        return None;
    }
    let right = right.normalize();
    let new_up = dir.cross(right);
    let camera_to_world = Mat4::from_cols(right.extend(0.0), new_up.extend(0.0), dir.extend(0.0), eye.extend(1.0));
    Some(camera_to_world.inverse())
}

/// One world-space mesh holding `instances` (all of one handedness, `flip`) of the
/// object-space `src`, instance after instance. Each instance's vertices are transformed
/// independently, in parallel chunks, with the same arithmetic as a serial loop, so the
/// result does not depend on the thread count.
fn expand_instances(src: &Mesh, instances: &[Mat4], flip: bool) -> Mesh {
    use crate::parallel::par_concat;
    let k = instances.len();
    let p = par_concat(k, |_| src.p.len(), |i| src.p.iter().map(move |&q| instances[i].transform_point3(q)));
    let n = src.n.as_ref().map(|sn| {
        par_concat(k, |_| sn.len(), |i| {
            let nm = Mat3::from_mat4(instances[i]).inverse().transpose();
            sn.iter().map(move |&v| (nm * v).normalize_or_zero())
        })
    });
    let uv = src.uv.as_ref().map(|su| par_concat(k, |_| su.len(), |_| su.iter().copied()));
    let np = src.p.len() as u32;
    let indices = par_concat(k, |_| src.indices.len(), |i| {
        let base = i as u32 * np;
        src.indices.iter().map(move |t| t.map(|x| x + base))
    });
    Mesh {
        p,
        n,
        uv,
        indices,
        material: src.material,
        alpha: src.alpha,
        flip_normal: src.flip_normal ^ flip,
        loc: src.loc.clone(),
        ..Default::default()
    }
}

/// Directives allowed only inside WorldBegin/WorldEnd, and only outside (pbrt-v3's
/// VERIFY_WORLD / VERIFY_OPTIONS).
fn world_only(k: &DirectiveKind) -> bool {
    use DirectiveKind::*;
    match k {
        AttributeBegin | AttributeEnd | TransformBegin | TransformEnd | ReverseOrientation | WorldEnd | ObjectBegin(_)
        | ObjectEnd | ObjectInstance(_) | MakeNamedMaterial { .. } | NamedMaterial(_) | Texture(_) => true,
        Entity { directive, .. } => matches!(
            directive,
            EntityDirective::Shape | EntityDirective::Material | EntityDirective::LightSource | EntityDirective::AreaLightSource
        ),
        _ => false,
    }
}

fn options_only(k: &DirectiveKind) -> bool {
    use DirectiveKind::*;
    match k {
        WorldBegin | TransformTimes(..) => true,
        Entity { directive, .. } => matches!(
            directive,
            EntityDirective::Camera
                | EntityDirective::Film
                | EntityDirective::Sampler
                | EntityDirective::PixelFilter
                | EntityDirective::Integrator
                | EntityDirective::Accelerator
        ),
        _ => false,
    }
}

fn directive_name(k: &DirectiveKind) -> String {
    use DirectiveKind::*;
    match k {
        Entity { directive, .. } => directive.name().to_string(),
        MakeNamedMaterial { .. } => "MakeNamedMaterial".into(),
        Texture(_) => "Texture".into(),
        MediumInterface { .. } => "MediumInterface".into(),
        other => {
            let s = format!("{:?}", other);
            s.split(['(', ' ', '{']).next().unwrap_or("").to_string()
        }
    }
}

impl Builder {
    fn new(base_dir: &Path, diags: Diagnostics) -> Self {
        let default_material = Material { name: "matte".into(), kd: TexRef::Constant(Rgb::splat(0.5)), bump: None, black: false };
        Builder {
            diags,
            base_dir: base_dir.to_path_buf(),
            block: Block::Options,
            ctm: [Mat4::IDENTITY; 2],
            active: [true; 2],
            gs: GState {
                material: Some(0),
                area_light: None,
                reverse_orientation: false,
                textures: Rc::new(NamedTextures::default()),
                named_materials: Rc::new(HashMap::new()),
            },
            gs_stack: Vec::new(),
            tr_stack: Vec::new(),
            named_coords: HashMap::new(),
            camera: None,
            film: None,
            sampler: None,
            filter: None,
            integrator: None,
            store: TextureStore::new(vec![base_dir.to_path_buf()]),
            materials: vec![default_material],
            reduced_warned: HashSet::new(),
            once_warned: HashSet::new(),
            lights: Vec::new(),
            jobs: Vec::new(),
            objects: Vec::new(),
            object_names: HashMap::new(),
            current_object: None,
            instances: Vec::new(),
            file_dirs: HashMap::new(),
            last_loc: None,
        }
    }

    fn warn(&mut self, loc: &FileLoc, msg: impl Into<String>) -> Result<()> {
        self.diags.warn(Some(loc), msg)
    }

    fn warn_once(&mut self, key: &'static str, loc: &FileLoc, msg: impl Into<String>) -> Result<()> {
        if self.once_warned.insert(key) {
            self.warn(loc, msg)?;
        }
        Ok(())
    }

    /// Applies `f` to the active CTMs (pbrt-v3's FOR_ACTIVE_TRANSFORMS).
    fn for_active(&mut self, f: impl Fn(Mat4) -> Mat4) {
        for i in 0..2 {
            if self.active[i] {
                self.ctm[i] = f(self.ctm[i]);
            }
        }
    }

    /// The start-time CTM, warning once when the end-time one differs (no motion blur).
    fn ctm_start(&mut self, loc: &FileLoc) -> Result<Mat4> {
        if self.ctm[0] != self.ctm[1] {
            self.warn_once("motion", loc, "animated transforms (motion blur) not supported: the start transform is used")?;
        }
        Ok(self.ctm[0])
    }

    fn params(&mut self, raw: Vec<RawParam>, loc: &FileLoc) -> Result<ParamSet> {
        ParamSet::from_raw(raw, Some(loc.clone()), &mut self.diags)
    }

    fn search_dirs(&mut self, loc: &FileLoc) -> Vec<PathBuf> {
        let dir = self
            .file_dirs
            .entry(loc.file.clone())
            .or_insert_with(|| Path::new(&*loc.file).parent().map(Path::to_path_buf).unwrap_or_default())
            .clone();
        let mut dirs = vec![self.base_dir.clone()];
        if !dir.as_os_str().is_empty() && dir != self.base_dir {
            dirs.push(dir);
        }
        dirs
    }

    fn directive(&mut self, d: Directive) -> Result<()> {
        let loc = d.loc;
        // Only the position changes within a file: no reference-count traffic per directive.
        match &mut self.last_loc {
            Some(last) if Arc::ptr_eq(&last.file, &loc.file) => (last.line, last.col) = (loc.line, loc.col),
            last => *last = Some(loc.clone()),
        }
        if self.block == Block::AfterWorld {
            return self.warn(&loc, format!("{} after WorldEnd: ignored", directive_name(&d.kind)));
        }
        if self.block == Block::Options && world_only(&d.kind) {
            return self.warn(&loc, format!("{} not allowed before WorldBegin: ignored", directive_name(&d.kind)));
        }
        if self.block == Block::World && options_only(&d.kind) {
            let what = if d.kind == DirectiveKind::WorldBegin { "nested WorldBegin".to_string() } else { format!("{} not allowed inside the world block", directive_name(&d.kind)) };
            return self.warn(&loc, format!("{}: ignored", what));
        }
        use DirectiveKind as K;
        match d.kind {
            K::Identity => self.for_active(|_| Mat4::IDENTITY),
            K::Translate(v) => {
                let t = Mat4::from_translation(Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32));
                self.for_active(|m| m * t)
            }
            K::Scale(v) => {
                let s = Mat4::from_scale(Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32));
                self.for_active(|m| m * s)
            }
            K::Rotate(v) => {
                let axis = Vec3::new(v[1] as f32, v[2] as f32, v[3] as f32);
                if axis.length_squared() == 0.0 {
                    return self.warn(&loc, "Rotate about a zero axis: ignored");
                }
                let r = Mat4::from_axis_angle(axis.normalize(), (v[0] as f32).to_radians());
                self.for_active(|m| m * r)
            }
            K::LookAt(v) => {
                let f = |i: usize| Vec3::new(v[i] as f32, v[i + 1] as f32, v[i + 2] as f32);
                match look_at(f(0), f(3), f(6)) {
                    Some(la) => self.for_active(|m| m * la),
                    None => return self.warn(&loc, "LookAt: \"up\" vector and viewing direction are parallel: ignored"),
                }
            }
            K::Transform(m) => {
                let t = mat_from_pbrt(&m);
                self.for_active(|_| t)
            }
            K::ConcatTransform(m) => {
                let t = mat_from_pbrt(&m);
                self.for_active(|c| c * t)
            }
            K::CoordinateSystem(name) => {
                self.named_coords.insert(name, self.ctm);
            }
            K::CoordSysTransform(name) => match self.named_coords.get(&name) {
                Some(m) => self.ctm = *m,
                None => return self.warn(&loc, format!("couldn't find named coordinate system \"{}\"", name)),
            },
            K::ActiveTransform(which) => {
                self.active = match which.as_str() {
                    "StartTime" => [true, false],
                    "EndTime" => [false, true],
                    "All" => [true, true],
                    other => return self.warn(&loc, format!("ActiveTransform \"{}\" unknown: ignored", other)),
                }
            }
            K::TransformTimes(..) => {}
            K::ReverseOrientation => self.gs.reverse_orientation = !self.gs.reverse_orientation,
            K::AttributeBegin => {
                self.gs_stack.push(self.gs.clone());
                self.tr_stack.push((self.ctm, self.active));
            }
            K::AttributeEnd => self.attribute_end(&loc)?,
            K::TransformBegin => self.tr_stack.push((self.ctm, self.active)),
            K::TransformEnd => match self.tr_stack.pop() {
                Some((m, a)) => {
                    self.ctm = m;
                    self.active = a;
                }
                None => return self.warn(&loc, "unmatched TransformEnd: ignored"),
            },
            K::WorldBegin => {
                self.block = Block::World;
                self.ctm = [Mat4::IDENTITY; 2];
                self.active = [true; 2];
                self.named_coords.insert("world".into(), self.ctm);
            }
            K::WorldEnd => {
                self.close_world(&loc)?;
                self.block = Block::AfterWorld;
            }
            K::ObjectBegin(name) => {
                self.gs_stack.push(self.gs.clone());
                self.tr_stack.push((self.ctm, self.active));
                if self.current_object.is_some() {
                    self.warn(&loc, "ObjectBegin inside an object definition")?;
                }
                self.objects.push(Vec::new());
                self.object_names.insert(name, self.objects.len() - 1);
                self.current_object = Some(self.objects.len() - 1);
            }
            K::ObjectEnd => {
                if self.current_object.is_none() {
                    self.warn(&loc, "ObjectEnd outside of an object definition")?;
                }
                self.current_object = None;
                self.attribute_end(&loc)?;
            }
            K::ObjectInstance(name) => {
                if self.current_object.is_some() {
                    return self.warn(&loc, "ObjectInstance inside an object definition: ignored");
                }
                let Some(&obj) = self.object_names.get(&name) else {
                    return self.warn(&loc, format!("unable to find object named \"{}\": instance ignored", name));
                };
                let m = self.ctm_start(&loc)?;
                self.instances.push((obj, m));
            }
            K::MakeNamedMaterial { name, params } => {
                let params = self.params(params, &loc)?;
                let ty = params.string("type", "")?;
                if ty.is_empty() && !params.has("type") {
                    params.mark_all_used();
                    return self.warn(&loc, format!("MakeNamedMaterial \"{}\": no \"string type\" given: ignored", name));
                }
                let m = self.material(&ty, &name, &params, &loc)?;
                params.report_unused(&format!("material \"{}\"", name), &mut self.diags)?;
                if self.gs.named_materials.contains_key(&name) {
                    self.warn(&loc, format!("named material \"{}\" redefined", name))?;
                }
                Rc::make_mut(&mut self.gs.named_materials).insert(name, m);
            }
            K::NamedMaterial(name) => match self.gs.named_materials.get(&name) {
                Some(m) => self.gs.material = *m,
                None => return self.warn(&loc, format!("named material \"{}\" unknown: the current material stays", name)),
            },
            K::Texture(t) => {
                let crate::parse::TextureDirective { name, value_type, class, params } = *t;
                let params = self.params(params, &loc)?;
                self.texture(name, &value_type, &class, &params, &loc)?;
            }
            K::MediumInterface { .. } => {
                self.warn_once("media", &loc, "participating media not supported: ignored")?;
            }
            K::Entity { directive, type_name, params } => {
                let params = self.params(params, &loc)?;
                self.entity(directive, type_name, params, loc)?;
            }
        }
        Ok(())
    }

    fn attribute_end(&mut self, loc: &FileLoc) -> Result<()> {
        match self.gs_stack.pop() {
            Some(gs) => {
                self.gs = gs;
                if let Some((m, a)) = self.tr_stack.pop() {
                    self.ctm = m;
                    self.active = a;
                }
                Ok(())
            }
            None => self.warn(loc, "unmatched AttributeEnd: ignored"),
        }
    }

    fn close_world(&mut self, loc: &FileLoc) -> Result<()> {
        if self.current_object.is_some() {
            self.warn(loc, "missing ObjectEnd")?;
            self.current_object = None;
        }
        while self.gs_stack.pop().is_some() {
            self.tr_stack.pop();
            self.warn(loc, "missing AttributeEnd")?;
        }
        while self.tr_stack.pop().is_some() {
            self.warn(loc, "missing TransformEnd")?;
        }
        Ok(())
    }

    fn material(&mut self, ty: &str, name: &str, params: &ParamSet, loc: &FileLoc) -> Result<Option<MaterialId>> {
        let mut env = MaterialEnv {
            named_textures: &self.gs.textures,
            named_materials: &self.gs.named_materials,
            materials: &self.materials,
            store: &mut self.store,
            reduced_warned: &mut self.reduced_warned,
            base_dir: &self.base_dir,
        };
        match make_material(ty, name, params, &mut env, loc, &mut self.diags)? {
            Some(m) => {
                self.materials.push(m);
                Ok(Some((self.materials.len() - 1) as MaterialId))
            }
            None => {
                self.warn(loc, format!("material \"{}\" is an interface (no surface): shapes using it are not rendered", ty))?;
                Ok(None)
            }
        }
    }

    fn texture(&mut self, name: String, value_type: &str, class: &str, params: &ParamSet, loc: &FileLoc) -> Result<()> {
        let what = format!("texture \"{}\"", name);
        match value_type {
            "float" => {
                if let Some(t) = make_texture::<f32>(class, params, &self.gs.textures, &mut self.store, loc, &mut self.diags)? {
                    if self.gs.textures.float.contains_key(&name) {
                        self.warn(loc, format!("texture \"{}\" being redefined", name))?;
                    }
                    let id = self.store.add_float(t);
                    Rc::make_mut(&mut self.gs.textures).float.insert(name, id);
                }
            }
            "spectrum" | "color" => {
                if let Some(t) = make_texture::<Rgb>(class, params, &self.gs.textures, &mut self.store, loc, &mut self.diags)? {
                    if self.gs.textures.spectrum.contains_key(&name) {
                        self.warn(loc, format!("texture \"{}\" being redefined", name))?;
                    }
                    let id = self.store.add_spectrum(t);
                    Rc::make_mut(&mut self.gs.textures).spectrum.insert(name, id);
                }
            }
            other => {
                params.mark_all_used();
                self.warn(loc, format!("texture type \"{}\" unknown (expected float, spectrum or color): ignored", other))?;
            }
        }
        params.report_unused(&what, &mut self.diags)
    }

    fn entity(&mut self, directive: EntityDirective, type_name: String, params: ParamSet, loc: FileLoc) -> Result<()> {
        match directive {
            EntityDirective::Camera => {
                let camera_from_world = self.ctm_start(&loc)?;
                let camera_to_world = camera_from_world.inverse();
                // pbrt-v3: namedCoordinateSystems["camera"] = Inverse(cameraFromWorld).
                self.named_coords.insert("camera".into(), [camera_to_world, self.ctm[1].inverse()]);
                self.camera = Some((Entity { name: type_name, params, loc }, camera_to_world));
            }
            EntityDirective::Film => self.film = Some(Entity { name: type_name, params, loc }),
            EntityDirective::Sampler => self.sampler = Some(Entity { name: type_name, params, loc }),
            EntityDirective::PixelFilter => self.filter = Some(Entity { name: type_name, params, loc }),
            EntityDirective::Integrator => self.integrator = Some(Entity { name: type_name, params, loc }),
            EntityDirective::Accelerator => params.mark_all_used(), // we always build our own BVH
            EntityDirective::MakeNamedMedium => {
                params.mark_all_used();
                self.warn_once("media", &loc, "participating media not supported: ignored")?;
            }
            EntityDirective::Material => {
                let m = self.material(&type_name, &type_name, &params, &loc)?;
                params.report_unused(&format!("material \"{}\"", type_name), &mut self.diags)?;
                self.gs.material = m;
            }
            EntityDirective::LightSource => {
                let m = self.ctm_start(&loc)?;
                if let Some(l) = make_light(&type_name, &params, m, &mut self.store, &loc, &mut self.diags)? {
                    self.lights.push(l);
                }
            }
            EntityDirective::AreaLightSource => {
                self.gs.area_light = make_area_light(&type_name, &params, &self.base_dir, &loc, &mut self.diags)?.map(Rc::new);
            }
            EntityDirective::Shape => self.shape(type_name, params, loc)?,
        }
        Ok(())
    }

    fn shape(&mut self, name: String, params: ParamSet, loc: FileLoc) -> Result<()> {
        let object_to_world = self.ctm_start(&loc)?;
        // pbrt-v3: "float alpha" 0 or "texture alpha" cuts the surface out.
        let alpha = match float_param_opt(&params, "alpha", &self.gs.textures, &mut self.diags)? {
            Some(TexRef::Constant(a)) if a != 0.0 => None,
            a => a,
        };
        params.mark_used("shadowalpha");
        // pbrt-v3's GetMaterialForShape: material parameters given on the shape override the
        // current material's. We honour Kd and bumpmap (the inputs our materials have).
        let mut material = self.gs.material;
        if let Some(base) = material.filter(|_| params.has("Kd") || params.has("bumpmap")) {
            let kd = spectrum_param_opt(&params, "Kd", &self.gs.textures, &self.base_dir, &mut self.diags)?;
            let bump = float_param_opt(&params, "bumpmap", &self.gs.textures, &mut self.diags)?;
            let mut m = self.materials[base as usize].clone();
            if let Some(kd) = kd {
                m.kd = kd;
            }
            if let Some(TexRef::Id(b)) = bump {
                m.bump = Some(b);
            }
            self.materials.push(m);
            material = Some((self.materials.len() - 1) as MaterialId);
        }
        let area_light = self.gs.area_light.clone();
        if area_light.is_some() && self.current_object.is_some() {
            self.warn_once("instanced-area", &loc, "area lights not supported with object instancing: emission dropped")?;
        }
        let ctx = ShapeContext {
            object_to_world,
            reverse_orientation: self.gs.reverse_orientation,
            search_dirs: self.search_dirs(&loc),
            loc,
        };
        let idx = self.jobs.len();
        self.jobs.push(ShapeJob {
            name,
            params,
            ctx,
            material,
            area_light: if self.current_object.is_some() { None } else { area_light },
            alpha,
            in_object: self.current_object.is_some(),
            warn_pos: self.diags.warnings.len(),
        });
        if let Some(o) = self.current_object {
            self.objects[o].push(idx);
        }
        Ok(())
    }

    fn finish(mut self) -> Result<Scene> {
        let end_loc = self.last_loc.clone();
        match self.block {
            Block::Options => self.diags.warn(end_loc.as_ref(), "no WorldBegin: the scene is empty")?,
            Block::World => {
                self.diags.warn(end_loc.as_ref(), "missing WorldEnd")?;
                if let Some(l) = end_loc {
                    self.close_world(&l)?;
                }
            }
            Block::AfterWorld => {}
        }
        let camera = self.camera_desc()?;
        let film = self.film_desc()?;
        let sampler = self.sampler_desc()?;
        let filter = self.filter_desc()?;
        let integrator = match self.integrator.take() {
            Some(e) => IntegratorDesc { name: e.name, params: e.params, loc: Some(e.loc) },
            None => IntegratorDesc { name: "path".into(), params: ParamSet::default(), loc: None },
        };

        // Create every shape in parallel; results and their warnings stay in job order.
        let strict = self.diags.strict;
        let jobs = std::mem::take(&mut self.jobs);
        let mut meta = Vec::with_capacity(jobs.len());
        let mut inputs = Vec::with_capacity(jobs.len());
        for j in jobs {
            inputs.push(JobInput { name: j.name, params: j.params, ctx: j.ctx });
            meta.push((j.material, j.area_light, j.alpha, j.in_object, j.warn_pos));
        }
        let results: Vec<(Result<Option<ShapeMesh>>, Vec<Warning>)> = inputs
            .into_par_iter()
            .map(|job| {
                let mut d = Diagnostics::new(strict);
                let r = create_shape(&job.name, &job.params, &job.ctx, &mut d).and_then(|m| {
                    job.params.report_unused(&format!("shape \"{}\"", job.name), &mut d)?;
                    Ok(m)
                });
                (r, d.warnings)
            })
            .collect();

        let mut counts = SceneCounts::default();
        let mut warnings = Vec::with_capacity(self.diags.warnings.len());
        let mut walk_warnings = std::mem::take(&mut self.diags.warnings).into_iter();
        let mut taken = 0usize;
        let mut meshes: Vec<Mesh> = Vec::new();
        let mut area_lights: Vec<AreaLight> = Vec::new();
        let mut object_meshes: Vec<Option<ShapeMesh>> = Vec::with_capacity(results.len());
        for ((r, w), (material, area, alpha, in_object, warn_pos)) in results.into_iter().zip(meta) {
            warnings.extend(walk_warnings.by_ref().take(warn_pos - taken));
            taken = warn_pos;
            warnings.extend(w);
            let sm = r?;
            let Some(mut sm) = sm else {
                object_meshes.push(None);
                continue;
            };
            counts.mesh_triangles += sm.triangles_read;
            counts.degenerate_triangles += sm.degenerate;
            // Shapes with the interface material, or cut out entirely by alpha 0, are dropped.
            let keep = match (material, alpha) {
                (None, _) | (_, Some(TexRef::Constant(_))) => false,
                _ => !sm.mesh.indices.is_empty(),
            };
            if !keep {
                object_meshes.push(None);
                continue;
            }
            sm.mesh.material = material.unwrap_or(0);
            sm.mesh.alpha = match alpha {
                Some(TexRef::Id(id)) => Some(id),
                _ => None,
            };
            if in_object {
                object_meshes.push(Some(sm));
                continue;
            }
            object_meshes.push(None);
            if let Some(a) = area {
                counts.lights += if sm.is_quadric { 1 } else { sm.mesh.indices.len() as u64 };
                sm.mesh.area_light = Some(area_lights.len() as u32);
                area_lights.push(AreaLight { l: a.l, two_sided: a.two_sided, mesh: meshes.len() as u32, loc: Some(a.loc.clone()) });
            }
            meshes.push(sm.mesh);
        }
        warnings.extend(walk_warnings);

        // Expand instances: one world-space mesh per (object shape, handedness of the instance).
        counts.objects = self.objects.len() as u64;
        counts.instances = self.instances.len() as u64;
        // The instances of each object by handedness, in file order (computed once, not
        // once per object shape).
        let mut by_object: Vec<[Vec<Mat4>; 2]> = vec![[Vec::new(), Vec::new()]; self.objects.len()];
        for (o, m) in &self.instances {
            by_object[*o][swaps_handedness(m) as usize].push(*m);
        }
        for (obj, shape_jobs) in self.objects.iter().enumerate() {
            for &j in shape_jobs {
                let Some(sm) = &object_meshes[j] else { continue };
                for flip in [false, true] {
                    let instances = &by_object[obj][flip as usize];
                    // Kept object meshes have triangles, so no instances is the only empty case.
                    if instances.is_empty() {
                        continue;
                    }
                    meshes.push(expand_instances(&sm.mesh, instances, flip));
                }
            }
        }
        drop(object_meshes);

        counts.triangles = meshes.iter().map(|m| m.indices.len() as u64).sum();
        // Fixed chunks in parallel, then their boxes in order: the same result at any thread
        // count (min/max of -0 and +0 may depend on the order).
        let chunk_bounds: Vec<Bounds3> = meshes
            .par_iter()
            .flat_map_iter(|m| m.p.chunks(4096))
            .map(|ps| ps.iter().fold(Bounds3::EMPTY, |b, &p| b.union_point(p)))
            .collect();
        let bounds = chunk_bounds.into_iter().fold(Bounds3::EMPTY, Bounds3::union);
        counts.meshes = meshes.len() as u64;
        counts.lights += self.lights.len() as u64;
        counts.materials = self.materials.len() as u64;
        counts.textures = (self.store.float_textures.len() + self.store.spectrum_textures.len()) as u64;

        Ok(Scene {
            meshes: Arc::new(meshes),
            materials: self.materials,
            float_textures: std::mem::take(&mut self.store.float_textures),
            spectrum_textures: std::mem::take(&mut self.store.spectrum_textures),
            area_lights,
            lights: self.lights,
            camera,
            film,
            sampler,
            filter,
            integrator,
            bounds,
            counts,
            warnings,
            timings: Vec::new(),
            base_dir: self.base_dir,
        })
    }

    fn camera_desc(&mut self) -> Result<CameraDesc> {
        let Some((e, camera_to_world)) = self.camera.take() else {
            return Ok(CameraDesc::default());
        };
        let p = &e.params;
        let projection = match e.name.as_str() {
            "perspective" => {
                let mut fov = p.float("fov", 90.0)?;
                let half = p.float("halffov", -1.0)?;
                if half > 0.0 {
                    fov = 2.0 * half;
                }
                if !(fov > 0.0 && fov < 180.0) {
                    return Err(Error::at(&e.loc, format!("perspective camera: fov {} outside (0, 180)", fov)));
                }
                Projection::Perspective { fov_deg: fov }
            }
            "orthographic" => Projection::Orthographic,
            other => {
                p.mark_all_used();
                self.diags.warn(Some(&e.loc), format!("camera \"{}\" not supported: using perspective, fov 90", other))?;
                Projection::Perspective { fov_deg: 90.0 }
            }
        };
        let mut shutter_open = p.float("shutteropen", 0.0)?;
        let mut shutter_close = p.float("shutterclose", 1.0)?;
        if shutter_close < shutter_open {
            self.diags.warn(Some(&e.loc), "shutterclose < shutteropen: swapped")?;
            std::mem::swap(&mut shutter_open, &mut shutter_close);
        }
        let screen_window = match p.floats("screenwindow")? {
            Some(v) if v.len() == 4 => Some([v[0] as f32, v[1] as f32, v[2] as f32, v[3] as f32]),
            Some(v) => return Err(Error::at(&e.loc, format!("\"screenwindow\" needs 4 values, found {}", v.len()))),
            None => None,
        };
        let lens_radius = p.float("lensradius", 0.0)?;
        let focal_distance = p.float("focaldistance", 1e6)?;
        let multiview = multiview_params(p, &e.loc, &projection, lens_radius, focal_distance)?;
        let desc = CameraDesc {
            projection,
            camera_to_world,
            lens_radius,
            focal_distance,
            screen_window,
            frame_aspect_ratio: p.float_opt("frameaspectratio")?,
            shutter_open,
            shutter_close,
            multiview,
        };
        e.params.report_unused(&format!("camera \"{}\"", e.name), &mut self.diags)?;
        Ok(desc)
    }

    fn film_desc(&mut self) -> Result<FilmDesc> {
        let e = self.film.take();
        let empty = ParamSet::default();
        let p = e.as_ref().map_or(&empty, |e| &e.params);
        if let Some(e) = &e {
            if e.name != "image" {
                self.diags.warn(Some(&e.loc), format!("film \"{}\" unknown: using \"image\"", e.name))?;
            }
        }
        let xres = p.int("xresolution", 1280)?;
        let yres = p.int("yresolution", 720)?;
        let loc = e.as_ref().map(|e| e.loc.clone());
        if !(1..=1 << 16).contains(&xres) || !(1..=1 << 16).contains(&yres) {
            let msg = format!("film resolution {}x{} out of range (1 to 65536)", xres, yres);
            return Err(Error::at_opt(loc.as_ref(), msg));
        }
        let crop_window = match p.floats("cropwindow")? {
            Some(c) if c.len() == 4 => {
                let c: Vec<f32> = c.iter().map(|&x| x as f32).collect();
                [
                    c[0].min(c[1]).clamp(0.0, 1.0),
                    c[0].max(c[1]).clamp(0.0, 1.0),
                    c[2].min(c[3]).clamp(0.0, 1.0),
                    c[2].max(c[3]).clamp(0.0, 1.0),
                ]
            }
            Some(c) => {
                let msg = format!("\"cropwindow\" needs 4 values, found {}", c.len());
                return Err(Error::at_opt(loc.as_ref(), msg));
            }
            None => [0.0, 1.0, 0.0, 1.0],
        };
        let filename = match p.string("filename", "")? {
            f if f.is_empty() => "pbrt.exr".to_string(),
            f => f,
        };
        let scale = p.float("scale", 1.0)?;
        // Read and ignored: pbrt-v3's sensor diagonal (only for the realistic camera) and clamp.
        p.float("diagonal", 35.0)?;
        p.float("maxsampleluminance", f32::INFINITY)?;
        p.report_unused("film", &mut self.diags)?;
        Ok(FilmDesc { xres: xres as u32, yres: yres as u32, crop_window, filename, scale })
    }

    fn sampler_desc(&mut self) -> Result<SamplerDesc> {
        let Some(e) = self.sampler.take() else {
            return Ok(SamplerDesc::default());
        };
        let p = &e.params;
        let spp = match e.name.as_str() {
            "halton" | "sobol" | "random" | "lowdiscrepancy" | "02sequence" | "zerotwosequence" | "maxmindist" => {
                p.bool("samplepixelcenter", false)?;
                p.int("dimensions", 4)?;
                p.int("pixelsamples", 16)?
            }
            "stratified" => {
                p.bool("jitter", true)?;
                p.int("dimensions", 4)?;
                p.int("xsamples", 4)? * p.int("ysamples", 4)?
            }
            other => {
                p.mark_all_used();
                self.diags.warn(Some(&e.loc), format!("sampler \"{}\" unknown: 16 samples per pixel", other))?;
                16
            }
        };
        if !(1..=1 << 24).contains(&spp) {
            return Err(Error::at(&e.loc, format!("sampler: {} samples per pixel out of range", spp)));
        }
        p.report_unused(&format!("sampler \"{}\"", e.name), &mut self.diags)?;
        Ok(SamplerDesc { name: e.name, pixel_samples: spp as u32 })
    }

    fn filter_desc(&mut self) -> Result<FilterDesc> {
        let Some(e) = self.filter.take() else {
            return Ok(FilterDesc::default());
        };
        let p = &e.params;
        let (kind, w) = match e.name.as_str() {
            "box" => (FilterKind::Box, 0.5),
            "triangle" => (FilterKind::Triangle, 2.0),
            "gaussian" => (FilterKind::Gaussian { alpha: p.float("alpha", 2.0)? }, 2.0),
            "mitchell" => (FilterKind::Mitchell { b: p.float("B", 1.0 / 3.0)?, c: p.float("C", 1.0 / 3.0)? }, 2.0),
            "sinc" => (FilterKind::Sinc { tau: p.float("tau", 3.0)? }, 4.0),
            other => {
                p.mark_all_used();
                self.diags.warn(Some(&e.loc), format!("filter \"{}\" unknown: using \"box\"", other))?;
                (FilterKind::Box, 0.5)
            }
        };
        let xwidth = p.float("xwidth", w)?;
        let ywidth = p.float("ywidth", w)?;
        if !(xwidth > 0.0 && ywidth > 0.0 && xwidth < 1e3 && ywidth < 1e3) {
            return Err(Error::at(&e.loc, format!("filter widths {} {} out of range", xwidth, ywidth)));
        }
        p.report_unused(&format!("filter \"{}\"", e.name), &mut self.diags)?;
        Ok(FilterDesc { kind, xwidth, ywidth })
    }
}

/// Most views a multi-view camera may have (per axis): 64 x 64.
pub const MAX_VIEWS_PER_AXIS: u32 = 64;

/// bicluster's multi-view extension of pbrt-v3's `Camera` (README, "Multi-view cameras"):
///
/// - `"string multiview" "stereo"`: `"float interocular"` (default 0.065, scene units),
///   `"float convergence"` (zero-disparity distance);
/// - `"string multiview" "lightfield"`: `"integer views" [cols rows]`, `"float viewspacing"`
///   (distance between neighbouring views), `"float convergence"`.
///
/// `convergence` defaults to `focaldistance` with a thin lens (`lensradius` > 0: the shared
/// focal plane), else to parallel views. The extension's other parameters are only read with
/// `multiview`: given alone they are unused (a warning; an error under `--strict`), so a
/// stock pbrt-v3 file parses exactly as before.
fn multiview_params(p: &ParamSet, loc: &FileLoc, projection: &Projection, lens_radius: f32, focal_distance: f32) -> Result<Option<MultiView>> {
    let Some(kind) = p.string_opt("multiview")? else { return Ok(None) };
    let kind = match kind.as_str() {
        "stereo" => MultiViewKind::Stereo,
        "lightfield" => MultiViewKind::LightField,
        other => return Err(Error::at(loc, format!("camera: \"multiview\" \"{}\" unknown (stereo or lightfield)", other))),
    };
    if *projection == Projection::Orthographic {
        return Err(Error::at(loc, "camera: \"multiview\" needs the perspective camera (orthographic views would all see the same image)"));
    }
    let (cols, rows, spacing) = match kind {
        MultiViewKind::Stereo => (2, 1, p.float("interocular", 0.065)?),
        MultiViewKind::LightField => {
            let (c, r) = match p.ints("views")? {
                Some([c, r]) => (*c, *r),
                Some(v) => return Err(Error::at(loc, format!("camera: \"views\" needs 2 values [cols rows], found {}", v.len()))),
                None => return Err(Error::at(loc, "camera: \"multiview\" \"lightfield\" needs \"integer views\" [cols rows]")),
            };
            let max = MAX_VIEWS_PER_AXIS as f64;
            if !(1.0..=max).contains(&c) || !(1.0..=max).contains(&r) {
                return Err(Error::at(loc, format!("camera: \"views\" [{} {}] out of range (1 to {} per axis)", c, r, max)));
            }
            let Some(spacing) = p.float_opt("viewspacing")? else {
                return Err(Error::at(loc, "camera: \"multiview\" \"lightfield\" needs \"float viewspacing\" (distance between neighbouring views)"));
            };
            (c as u32, r as u32, spacing)
        }
    };
    if !(spacing.is_finite() && spacing >= 0.0) {
        return Err(Error::at(loc, format!("camera: view spacing {} must be finite and >= 0", spacing)));
    }
    let convergence = match p.float_opt("convergence")? {
        Some(c) if c.is_finite() && c > 0.0 => Some(c),
        Some(c) => return Err(Error::at(loc, format!("camera: \"convergence\" {} must be positive", c))),
        None if lens_radius > 0.0 => Some(focal_distance),
        None => None,
    };
    Ok(Some(MultiView { kind, cols, rows, spacing, convergence }))
}
