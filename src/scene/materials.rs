//! pbrt-v3 materials reduced to what diffuse (Lambertian) transport needs.
//!
//! - matte → Kd (default 0.5); Oren–Nayar `sigma` is dropped (warned once if non-zero).
//! - plastic (Kd 0.25), substrate (Kd 0.5), kdsubsurface (Kd 0.5) → Kd; uber → opacity·Kd
//!   (Kd 0.25); translucent → reflect·Kd (Kd 0.25, reflect 0.5: its diffuse *reflection*;
//!   the diffuse transmission is dropped). Specular lobes are dropped.
//! - disney → color·(1 − metallic).
//! - mirror, glass, metal, fourier, hair, subsurface (no diffuse reflection) → black, opaque.
//! - mix → (1 − amount)·Kd₁ + amount·Kd₂ (a `Mix` texture unless both are constant).
//!
//! Every reduction is named in one warning per material type.

use super::textures::{float_param_opt, spectrum_param, spectrum_param_opt, NamedTextures, TextureStore};
use super::{FloatTextureId, Material, MaterialId, ParamSet, Scene, TexRef, Texture};
use crate::diag::{Diagnostics, FileLoc, Result};
use crate::geometry::{Rgb, Vec2, Vec3};
use std::collections::{HashMap, HashSet};
use std::path::Path;

/// The diffuse albedo (Kd) of material `m` at a surface point, clamped at 0 as pbrt-v3's
/// `Spectrum::Clamp()` does (and not at 1: a Kd above 1 reflects more than it receives in
/// pbrt-v3 too). Non-finite values and black materials give 0. The one albedo of every
/// integrator and of VPL generation.
pub fn albedo(scene: &Scene, m: u32, uv: Vec2, p: Vec3) -> Rgb {
    let Some(mat) = scene.materials.get(m as usize) else { return Rgb::ZERO };
    if mat.black {
        return Rgb::ZERO;
    }
    let kd = match mat.kd {
        TexRef::Constant(c) => c,
        r @ TexRef::Id(_) => super::textures::eval_rgb(&scene.spectrum_textures, &scene.float_textures, &r, &super::textures::TexCoord { uv, p }),
    };
    let kd = kd.max(Rgb::ZERO);
    if kd.is_finite() { kd } else { Rgb::ZERO }
}

/// True if material `m` can never reflect (black, or a constant Kd of 0), so no VPL can
/// live on it and light paths end there.
pub fn never_reflects(scene: &Scene, m: u32) -> bool {
    match scene.materials.get(m as usize) {
        None => true,
        Some(mat) => mat.black || matches!(mat.kd, TexRef::Constant(c) if c.max_element() <= 0.0),
    }
}

/// What material creation needs from the builder.
pub struct MaterialEnv<'a> {
    pub named_textures: &'a NamedTextures,
    /// Named materials in scope: `None` is an interface (`""`/`"none"`) material.
    pub named_materials: &'a HashMap<String, Option<MaterialId>>,
    pub materials: &'a [Material],
    pub store: &'a mut TextureStore,
    /// Material types whose reduction was already reported.
    pub reduced_warned: &'a mut HashSet<String>,
    pub base_dir: &'a Path,
}

fn reduction(type_name: &str) -> Option<&'static str> {
    Some(match type_name {
        "plastic" => "plastic reduced to its diffuse part Kd (Ks, roughness dropped)",
        "substrate" => "substrate reduced to its diffuse part Kd (Ks, roughness dropped)",
        "uber" => "uber reduced to opacity * Kd (Ks, Kr, Kt, roughness dropped)",
        "translucent" => "translucent reduced to diffuse reflection reflect * Kd (transmission, Ks dropped)",
        "kdsubsurface" => "kdsubsurface reduced to a Lambertian Kd (subsurface transport dropped)",
        "disney" => "disney reduced to a Lambertian color * (1 - metallic) (specular, sheen, clearcoat dropped)",
        "mirror" | "glass" | "metal" | "fourier" | "hair" | "subsurface" => {
            "material has no diffuse reflection: rendered black and opaque"
        }
        _ => return None,
    })
}

/// Parameters each reduced type may have that we read and deliberately ignore.
fn ignored_params(type_name: &str) -> &'static [&'static str] {
    match type_name {
        "plastic" => &["Ks", "roughness", "remaproughness"],
        "substrate" => &["Ks", "uroughness", "vroughness", "remaproughness"],
        "uber" => &["Ks", "Kr", "Kt", "roughness", "uroughness", "vroughness", "eta", "index", "remaproughness"],
        "translucent" => &["Ks", "transmit", "roughness", "remaproughness"],
        "kdsubsurface" => &["mfp", "eta", "Kr", "Kt", "uroughness", "vroughness", "remaproughness", "g", "scale"],
        "disney" => &[
            "anisotropic", "clearcoat", "clearcoatgloss", "eta", "roughness", "scatterdistance", "sheen", "sheentint",
            "spectrans", "speculartint", "thin", "difftrans", "flatness",
        ],
        _ => &[],
    }
}

fn scaled(store: &mut TextureStore, a: TexRef<Rgb>, b: TexRef<Rgb>) -> TexRef<Rgb> {
    match (a, b) {
        (TexRef::Constant(x), TexRef::Constant(y)) => TexRef::Constant(x * y),
        (a, b) => TexRef::Id(store.add_spectrum(Texture::Scale { tex1: a, tex2: b })),
    }
}

/// Creates material `type_name` (pbrt-v3's MakeMaterial). `Ok(None)` is pbrt-v3's interface
/// material (`""` or `"none"`): the builder drops shapes that use it. Unknown types warn and
/// become matte, as in pbrt-v3.
pub fn make_material(
    type_name: &str,
    name: &str,
    params: &ParamSet,
    env: &mut MaterialEnv,
    loc: &FileLoc,
    diags: &mut Diagnostics,
) -> Result<Option<Material>> {
    if type_name.is_empty() || type_name == "none" {
        params.mark_all_used();
        return Ok(None);
    }
    let named = env.named_textures;
    let base = env.base_dir;
    let bump = match float_param_opt(params, "bumpmap", named, diags)? {
        Some(TexRef::Id(id)) => Some(id),
        Some(TexRef::Constant(_)) | None => None, // a constant bump map changes nothing
    };
    let mut black = false;
    let mut kind = type_name;
    let kd = match type_name {
        "matte" => {
            let kd = spectrum_param(params, "Kd", Rgb::splat(0.5), named, base, diags)?;
            if let Some(TexRef::Id(_)) | Some(TexRef::Constant(_)) = float_param_opt(params, "sigma", named, diags)?
                .filter(|s| *s != TexRef::Constant(0.0))
            {
                if env.reduced_warned.insert("matte-sigma".into()) {
                    diags.warn(Some(loc), "matte: Oren-Nayar sigma dropped (Lambertian)")?;
                }
            }
            kd
        }
        "plastic" | "uber" | "translucent" => {
            let kd = spectrum_param(params, "Kd", Rgb::splat(0.25), named, base, diags)?;
            match type_name {
                "uber" => {
                    let op = spectrum_param(params, "opacity", Rgb::ONE, named, base, diags)?;
                    scaled(env.store, kd, op)
                }
                "translucent" => {
                    let r = spectrum_param(params, "reflect", Rgb::splat(0.5), named, base, diags)?;
                    scaled(env.store, kd, r)
                }
                _ => kd,
            }
        }
        "substrate" | "kdsubsurface" => spectrum_param(params, "Kd", Rgb::splat(0.5), named, base, diags)?,
        "disney" => {
            let c = spectrum_param(params, "color", Rgb::splat(0.5), named, base, diags)?;
            let m = float_param_opt(params, "metallic", named, diags)?.unwrap_or(TexRef::Constant(0.0));
            match m {
                TexRef::Constant(m) => scaled(env.store, c, TexRef::Constant(Rgb::splat((1.0 - m).clamp(0.0, 1.0)))),
                TexRef::Id(_) => c,
            }
        }
        "mirror" | "glass" | "metal" | "fourier" | "hair" | "subsurface" => {
            params.mark_all_used();
            black = true;
            TexRef::Constant(Rgb::ZERO)
        }
        "mix" => return make_mix(name, params, env, bump, loc, diags).map(Some),
        other => {
            diags.warn(Some(loc), format!("material \"{}\" unknown: using \"matte\"", other))?;
            kind = "matte";
            spectrum_param(params, "Kd", Rgb::splat(0.5), named, base, diags)?
        }
    };
    for p in ignored_params(kind) {
        params.mark_used(p);
    }
    if let Some(msg) = reduction(kind) {
        if env.reduced_warned.insert(kind.to_string()) {
            diags.warn(Some(loc), format!("{}: {}", kind, msg))?;
        }
    }
    Ok(Some(Material { name: name.to_string(), kd, bump, black }))
}

fn make_mix(
    name: &str,
    params: &ParamSet,
    env: &mut MaterialEnv,
    bump: Option<FloatTextureId>,
    loc: &FileLoc,
    diags: &mut Diagnostics,
) -> Result<Material> {
    let named = env.named_textures;
    let mut parts = Vec::with_capacity(2);
    for key in ["namedmaterial1", "namedmaterial2"] {
        let mname = params.string(key, "")?;
        let part = match env.named_materials.get(&mname) {
            Some(Some(id)) => {
                let mat = &env.materials[*id as usize];
                (mat.kd, mat.black)
            }
            Some(None) => (TexRef::Constant(Rgb::ZERO), true),
            None => {
                // pbrt-v3: "Named material undefined. Using matte" (with the mix's own Kd).
                diags.warn(Some(loc), format!("mix: named material \"{}\" undefined, using \"matte\"", mname))?;
                (spectrum_param(params, "Kd", Rgb::splat(0.5), named, env.base_dir, diags)?, false)
            }
        };
        parts.push(part);
    }
    // pbrt-v3's mix `amount` is a spectrum texture; a float texture or value is accepted too.
    let amount: TexRef<f32> = if params.is_texture("amount") {
        let tex = params.texture_name("amount")?.unwrap_or_default();
        if let Some(&id) = named.float.get(&tex) {
            TexRef::Id(id)
        } else if let Some(&id) = named.spectrum.get(&tex) {
            match &env.store.spectrum_textures[id as usize] {
                Texture::Constant(c) => TexRef::Constant((c.x + c.y + c.z) / 3.0),
                _ => {
                    diags.warn(Some(loc), format!("mix: spectrum texture \"{}\" as amount not supported, using 0.5", tex))?;
                    TexRef::Constant(0.5)
                }
            }
        } else {
            diags.warn(Some(loc), format!("mix: couldn't find texture \"{}\" for \"amount\"", tex))?;
            TexRef::Constant(0.5)
        }
    } else if params.iter().find(|p| p.name == "amount").is_some_and(|p| p.ty == super::params::ParamType::Float) {
        TexRef::Constant(params.float("amount", 0.5)?)
    } else {
        match spectrum_param_opt(params, "amount", named, env.base_dir, diags)? {
            Some(TexRef::Constant(c)) => {
                if (c.x - c.y).abs() > 1e-6 || (c.y - c.z).abs() > 1e-6 {
                    diags.warn(Some(loc), "mix: coloured amount reduced to its channel average")?;
                }
                TexRef::Constant((c.x + c.y + c.z) / 3.0)
            }
            _ => TexRef::Constant(0.5),
        }
    };
    let (kd1, b1) = parts[0];
    let (kd2, b2) = parts[1];
    let kd = match (kd1, kd2, amount) {
        (TexRef::Constant(a), TexRef::Constant(b), TexRef::Constant(t)) => TexRef::Constant((1.0 - t) * a + t * b),
        _ => TexRef::Id(env.store.add_spectrum(Texture::Mix { tex1: kd1, tex2: kd2, amount })),
    };
    Ok(Material { name: name.to_string(), kd, bump, black: b1 && b2 })
}

/// The bump-mapped shading normal, as pbrt-v3's `Material::Bump`: the displacement `d` is
/// evaluated at (p, uv) and at offsets du in u and dv in v; the shading tangents become
/// dpdu + (d(u+du) − d(u))/du · ns (same in v), and the normal their cross product, turned to
/// the side of `ns`. pbrt-v3 takes du = ½(|dudx| + |dudy|) from ray differentials and
/// 0.0005 when those are 0; we have no ray differentials, so du = dv = 0.0005 always.
/// The dndu/dndv terms are dropped (meshes carry no normal derivatives here).
/// `dpdu`, `dpdv`: the shading-frame derivatives (pbrt-v3's `si->shading.dpdu/dpdv`).
pub fn bump_shading_normal(
    float_textures: &[Texture<f32>],
    bump: FloatTextureId,
    p: Vec3,
    ns: Vec3,
    dpdu: Vec3,
    dpdv: Vec3,
    uv: Vec2,
) -> Vec3 {
    use super::textures::{eval_float, TexCoord};
    const DU: f32 = 0.0005;
    const DV: f32 = 0.0005;
    let tex = TexRef::Id(bump);
    let d = eval_float(float_textures, &tex, &TexCoord { uv, p });
    let du_d = eval_float(float_textures, &tex, &TexCoord { uv: uv + Vec2::new(DU, 0.0), p: p + DU * dpdu });
    let dv_d = eval_float(float_textures, &tex, &TexCoord { uv: uv + Vec2::new(0.0, DV), p: p + DV * dpdv });
    let bu = dpdu + (du_d - d) / DU * ns;
    let bv = dpdv + (dv_d - d) / DV * ns;
    let n = bu.cross(bv);
    let len = n.length();
    if !(len > 0.0) || !len.is_finite() {
        return ns;
    }
    let n = n / len;
    if n.dot(ns) < 0.0 { -n } else { n }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Vec2;

    #[test]
    fn bump_of_a_linear_ramp_tilts_the_normal() {
        // Displacement d(u, v) = 0.1 u on the z = 0 plane with dpdu = x, dpdv = y:
        // bumped dpdu = x + 0.1 z, dpdv = y, normal ∝ (-0.1, 0, 1). Finite differences of a
        // linear function are exact up to f32 rounding of d over du = 5e-4 (~1e-3 relative).
        let uv_img = super::super::TexImage {
            width: 2,
            height: 1,
            texels: vec![Rgb::splat(0.0), Rgb::splat(0.1)],
        };
        // A 2x1 image clamp-wrapped gives d = 0.1 * (s - 0.25) / 0.5 between the texel centres:
        // slope 0.2 per unit u.
        let tex = vec![Texture::Image {
            image: std::sync::Arc::new(uv_img),
            mapping: super::super::UvMapping::default(),
            wrap: super::super::WrapMode::Clamp,
            scale: 1.0,
            invert: false,
        }];
        let n = bump_shading_normal(&tex, 0, Vec3::ZERO, Vec3::Z, Vec3::X, Vec3::Y, Vec2::new(0.5, 0.5));
        let want = Vec3::new(-0.2, 0.0, 1.0).normalize();
        assert!((n - want).length() < 2e-3, "{:?} vs {:?}", n, want);
        // Constant displacement: normal unchanged.
        let flat = vec![Texture::Constant(0.3f32)];
        let n = bump_shading_normal(&flat, 0, Vec3::ZERO, Vec3::Z, Vec3::X, Vec3::Y, Vec2::ZERO);
        assert!((n - Vec3::Z).length() < 1e-6);
    }
}
