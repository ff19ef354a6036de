//! LightSource and AreaLightSource directives → [`Light`] and area-light descriptions,
//! with pbrt-v3's parameter names and defaults. Spectrum parameters (`L`, `I`, `scale`) may be
//! any spectrum type; pbrt-v3 reads `scale` as a spectrum too.

use super::textures::TextureStore;
use super::{Light, ParamSet};
use crate::diag::{Diagnostics, FileLoc, Result};
use crate::geometry::{Mat4, Rgb, Vec3};
use std::path::Path;

/// An `AreaLightSource` in the graphics state, attached to the shapes that follow it.
#[derive(Clone, Debug, PartialEq)]
pub struct AreaLightDesc {
    pub l: Rgb,
    pub two_sided: bool,
    pub loc: FileLoc,
}

fn spectrum(params: &ParamSet, name: &str, default: Rgb, base: &Path) -> Result<Rgb> {
    Ok(params.rgb_opt(name, base)?.unwrap_or(default))
}

/// Creates light `name` with the CTM `light_to_world`. Unknown or unsupported types give a
/// located warning and `Ok(None)`.
pub fn make_light(
    name: &str,
    params: &ParamSet,
    light_to_world: Mat4,
    store: &mut TextureStore,
    loc: &FileLoc,
    diags: &mut Diagnostics,
) -> Result<Option<Light>> {
    let base = store.search_dirs.first().cloned().unwrap_or_default();
    let scale = spectrum(params, "scale", Rgb::ONE, &base)?;
    let light = match name {
        "point" => {
            let i = spectrum(params, "I", Rgb::ONE, &base)?;
            let from = params.point3("from", Vec3::ZERO)?;
            Light::Point { pos: light_to_world.transform_point3(from), intensity: i * scale }
        }
        "spot" => {
            let i = spectrum(params, "I", Rgb::ONE, &base)?;
            let cone = params.float("coneangle", 30.0)?;
            let delta = params.float("conedeltaangle", 5.0)?;
            let from = params.point3("from", Vec3::ZERO)?;
            let to = params.point3("to", Vec3::Z)?;
            let dir = light_to_world.transform_vector3(to - from).normalize_or_zero();
            if dir == Vec3::ZERO {
                return Err(crate::diag::Error::at(loc, "spot light: \"from\" and \"to\" coincide"));
            }
            Light::Spot {
                pos: light_to_world.transform_point3(from),
                dir,
                intensity: i * scale,
                cos_total_width: cone.to_radians().cos(),
                cos_falloff_start: (cone - delta).to_radians().cos(),
            }
        }
        "distant" => {
            let l = spectrum(params, "L", Rgb::ONE, &base)?;
            let from = params.point3("from", Vec3::ZERO)?;
            let to = params.point3("to", Vec3::Z)?;
            let dir = light_to_world.transform_vector3(from - to).normalize_or_zero();
            if dir == Vec3::ZERO {
                return Err(crate::diag::Error::at(loc, "distant light: \"from\" and \"to\" coincide"));
            }
            Light::Distant { dir_to_light: dir, radiance: l * scale }
        }
        "infinite" | "exinfinite" => {
            let l = spectrum(params, "L", Rgb::ONE, &base)?;
            params.int("nsamples", 1)?; // pbrt-v3's shadow-ray count: the renderer decides.
            let map = match params.string("mapname", "")?.as_str() {
                "" => None,
                m => {
                    let path = store.resolve(m, None);
                    // pbrt-v3 reads environment maps without any gamma decoding.
                    Some(store.image(&path, false, false, loc)?)
                }
            };
            Light::Infinite { radiance: l * scale, map, light_to_world }
        }
        "goniometric" | "projection" => {
            params.mark_all_used();
            diags.warn(Some(loc), format!("light \"{}\" not supported: ignored", name))?;
            return Ok(None);
        }
        other => {
            diags.warn(Some(loc), format!("light \"{}\" unknown: ignored", other))?;
            return Ok(None);
        }
    };
    params.report_unused(&format!("LightSource \"{}\"", name), diags)?;
    Ok(Some(light))
}

/// Creates the area light description of an `AreaLightSource` ("diffuse", alias "area").
pub fn make_area_light(name: &str, params: &ParamSet, base: &Path, loc: &FileLoc, diags: &mut Diagnostics) -> Result<Option<AreaLightDesc>> {
    if name != "diffuse" && name != "area" {
        diags.warn(Some(loc), format!("area light \"{}\" unknown: ignored", name))?;
        return Ok(None);
    }
    let l = spectrum(params, "L", Rgb::ONE, base)?;
    let scale = spectrum(params, "scale", Rgb::ONE, base)?;
    let two_sided = params.bool("twosided", false)?;
    params.int("nsamples", 1)?;
    params.report_unused(&format!("AreaLightSource \"{}\"", name), diags)?;
    Ok(Some(AreaLightDesc { l: l * scale, two_sided, loc: loc.clone() }))
}
