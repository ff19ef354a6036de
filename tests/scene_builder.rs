//! Scene builder semantics against pbrt-v3's api.cpp behaviour, on small scenes written here.
//! Geometric checks use closed forms; tolerances are a few f32 ulps of the magnitudes involved
//! (1e-5 for unit-sized values) since every value goes through one or two f32 matrix products.

use bicluster::diag::{Diagnostics, Result};
use bicluster::geometry::{Mat4, Rgb, Vec2, Vec3};
use bicluster::parse::{parse_str, ParseOptions};
use bicluster::scene::builder::build_scene;
use bicluster::scene::textures::{eval_rgb, TexCoord};
use bicluster::scene::{FilterKind, Light, Projection, Scene, TexRef, Texture};
use std::path::Path;

const EPS: f32 = 1e-5;

fn build_in(text: &str, dir: &Path, strict: bool) -> Result<Scene> {
    let mut d = Diagnostics::new(strict);
    let dirs = parse_str(text, "test.pbrt", dir, &ParseOptions::default(), &mut d)?;
    build_scene(dirs, dir, d)
}

fn build(text: &str) -> Scene {
    build_in(text, Path::new("."), false).unwrap_or_else(|e| panic!("{}", e))
}

fn warnings(s: &Scene) -> Vec<String> {
    s.warnings.iter().map(|w| w.to_string()).collect()
}

fn close(a: Vec3, b: Vec3) -> bool {
    (a - b).abs().max_element() < EPS * (1.0 + b.abs().max_element())
}

const TRI: &str = r#"Shape "trianglemesh" "integer indices" [0 1 2] "point P" [0 0 0 1 0 0 0 1 0]"#;

#[test]
fn look_at_camera_to_world() {
    let s = build("LookAt 0 0 -5  0 0 0  0 1 0\nCamera \"perspective\"\nWorldBegin\nWorldEnd\n");
    let c2w = s.camera.camera_to_world;
    // The camera sits at the eye and looks down +z of camera space towards the origin.
    assert!(close(c2w.transform_point3(Vec3::ZERO), Vec3::new(0.0, 0.0, -5.0)));
    assert!(close(c2w.transform_vector3(Vec3::Z), Vec3::Z));
    assert!(close(c2w.transform_vector3(Vec3::Y), Vec3::Y));
    // pbrt-v3's LookAt: right = up x dir = (0,1,0) x (0,0,1) = (1,0,0).
    assert!(close(c2w.transform_vector3(Vec3::X), Vec3::X));
    assert_eq!(s.camera.projection, Projection::Perspective { fov_deg: 90.0 });
    assert!(warnings(&s).is_empty());
}

#[test]
fn look_at_parallel_up_warns() {
    let s = build("LookAt 0 0 0  0 1 0  0 1 0\nCamera \"perspective\"\nWorldBegin\nWorldEnd\n");
    let w = warnings(&s);
    assert!(w.iter().any(|w| w.starts_with("test.pbrt:1:1: warning: LookAt")), "{:?}", w);
    assert_eq!(s.camera.camera_to_world, Mat4::IDENTITY);
}

#[test]
fn rotate_translate_compose_as_pbrt() {
    // CTM = Translate * Rotate: the point (1,0,0) is rotated to (0,1,0), then moved by (0,0,2).
    let s = build("WorldBegin\nTranslate 0 0 2\nRotate 90 0 0 1\nLightSource \"point\" \"point from\" [1 0 0]\nWorldEnd\n");
    match &s.lights[0] {
        Light::Point { pos, intensity } => {
            assert!(close(*pos, Vec3::new(0.0, 1.0, 2.0)), "{:?}", pos);
            assert_eq!(*intensity, Rgb::ONE);
        }
        l => panic!("{:?}", l),
    }
}

#[test]
fn transform_takes_columns() {
    // pbrt-v3 writes matrices transposed: the last four numbers are the translation.
    let s = build("WorldBegin\nTransform [1 0 0 0  0 1 0 0  0 0 1 0  3 4 5 1]\nLightSource \"point\"\nWorldEnd\n");
    let Light::Point { pos, .. } = &s.lights[0] else { panic!() };
    assert!(close(*pos, Vec3::new(3.0, 4.0, 5.0)));
}

#[test]
fn handedness_and_reverse_orientation_flip_normals() {
    let s = build(&format!(
        "WorldBegin\n{TRI}\nAttributeBegin\nScale -1 1 1\n{TRI}\nAttributeEnd\nAttributeBegin\nScale -1 1 1\nReverseOrientation\n{TRI}\nAttributeEnd\nAttributeBegin\nReverseOrientation\n{TRI}\nAttributeEnd\nWorldEnd\n"
    ));
    let flips: Vec<bool> = s.meshes.iter().map(|m| m.flip_normal).collect();
    assert_eq!(flips, vec![false, true, false, true]);
}

#[test]
fn coord_sys_transform_camera() {
    // "camera" is pbrt-v3's Inverse(cameraFromWorld): a light at the camera-space origin sits
    // at the eye.
    let s = build(
        "LookAt 1 2 3  0 0 0  0 0 1\nCamera \"perspective\" \"float fov\" [45]\nWorldBegin\nCoordSysTransform \"camera\"\nLightSource \"point\"\nCoordinateSystem \"mine\"\nIdentity\nCoordSysTransform \"mine\"\nLightSource \"point\" \"point from\" [0 0 1]\nCoordSysTransform \"nope\"\nWorldEnd\n",
    );
    let Light::Point { pos, .. } = &s.lights[0] else { panic!() };
    assert!(close(*pos, Vec3::new(1.0, 2.0, 3.0)), "{:?}", pos);
    // One unit along the view direction from the eye.
    let Light::Point { pos, .. } = &s.lights[1] else { panic!() };
    let want = Vec3::new(1.0, 2.0, 3.0) - Vec3::new(1.0, 2.0, 3.0).normalize();
    assert!(close(*pos, want), "{:?} vs {:?}", pos, want);
    let w = warnings(&s);
    assert_eq!(w.len(), 1);
    assert!(w[0].contains("couldn't find named coordinate system \"nope\""), "{:?}", w);
}

#[test]
fn attribute_and_transform_stacks() {
    let s = build(
        "WorldBegin\nAttributeBegin\nTranslate 1 0 0\nTransformBegin\nTranslate 1 0 0\nTransformEnd\nLightSource \"point\"\nAttributeEnd\nLightSource \"point\"\nAttributeEnd\nTransformEnd\nWorldEnd\n",
    );
    let p: Vec<Vec3> = s.lights.iter().map(|l| if let Light::Point { pos, .. } = l { *pos } else { panic!() }).collect();
    assert!(close(p[0], Vec3::X) && close(p[1], Vec3::ZERO), "{:?}", p);
    let w = warnings(&s);
    assert!(w[0].starts_with("test.pbrt:10:1: warning: unmatched AttributeEnd"), "{:?}", w);
    assert!(w[1].starts_with("test.pbrt:11:1: warning: unmatched TransformEnd"), "{:?}", w);
}

#[test]
fn block_checks() {
    let s = build(&format!("{TRI}\nWorldBegin\nCamera \"perspective\"\nWorldBegin\nAttributeBegin\nWorldEnd\n{TRI}\n"));
    let w = warnings(&s);
    assert!(w[0].starts_with("test.pbrt:1:1: warning: Shape not allowed before WorldBegin"), "{:?}", w);
    assert!(w[1].starts_with("test.pbrt:3:1: warning: Camera not allowed inside the world block"), "{:?}", w);
    assert!(w[2].starts_with("test.pbrt:4:1: warning: nested WorldBegin"), "{:?}", w);
    assert!(w[3].starts_with("test.pbrt:6:1: warning: missing AttributeEnd"), "{:?}", w);
    assert!(w[4].starts_with("test.pbrt:7:1: warning: Shape after WorldEnd"), "{:?}", w);
    assert!(s.meshes.is_empty());
    // Under --strict the first of them is an error.
    let e = build_in(&format!("{TRI}\nWorldBegin\nWorldEnd\n"), Path::new("."), true).unwrap_err();
    assert_eq!(e.loc.as_ref().map(|l| (l.line, l.col)), Some((1, 1)));
}

#[test]
fn named_materials_and_unknown_name() {
    let text = format!(
        "WorldBegin\nMakeNamedMaterial \"red\" \"string type\" \"matte\" \"rgb Kd\" [0.8 0.1 0.1]\nNamedMaterial \"red\"\n{TRI}\nNamedMaterial \"missing\"\n{TRI}\nAttributeBegin\nMaterial \"matte\" \"rgb Kd\" [0 1 0]\nAttributeEnd\n{TRI}\nWorldEnd\n"
    );
    let s = build(&text);
    let kd = |i: usize| s.materials[s.meshes[i].material as usize].kd;
    assert_eq!(kd(0), TexRef::Constant(Rgb::new(0.8, 0.1, 0.1)));
    // Unknown NamedMaterial: located warning, the current material stays (pbrt-v3).
    assert_eq!(kd(1), TexRef::Constant(Rgb::new(0.8, 0.1, 0.1)));
    // Material inside an attribute block is restored at AttributeEnd.
    assert_eq!(kd(2), TexRef::Constant(Rgb::new(0.8, 0.1, 0.1)));
    let w = warnings(&s);
    assert_eq!(w, vec!["test.pbrt:5:1: warning: named material \"missing\" unknown: the current material stays".to_string()]);
    let e = build_in(&text, Path::new("."), true).unwrap_err();
    assert!(e.to_string().starts_with("test.pbrt:5:1: error: named material \"missing\""), "{}", e);
}

#[test]
fn material_reductions_and_defaults() {
    let s = build(&format!(
        "WorldBegin\nMaterial \"plastic\"\n{TRI}\nMaterial \"plastic\" \"rgb Ks\" [1 1 1] \"float roughness\" [0.3]\n{TRI}\nMaterial \"translucent\"\n{TRI}\nMaterial \"substrate\"\n{TRI}\nMaterial \"uber\" \"rgb opacity\" [0.5 0.5 0.5]\n{TRI}\nMaterial \"mirror\"\n{TRI}\nMaterial \"matte\"\n{TRI}\nWorldEnd\n"
    ));
    let kd: Vec<(TexRef<Rgb>, bool)> =
        s.meshes.iter().map(|m| (s.materials[m.material as usize].kd, s.materials[m.material as usize].black)).collect();
    let c = |v: f32| (TexRef::Constant(Rgb::splat(v)), false);
    // plastic 0.25, translucent reflect(0.5) * Kd(0.25), substrate 0.5, uber opacity * 0.25,
    // mirror black, matte 0.5.
    assert_eq!(kd, vec![c(0.25), c(0.25), c(0.125), c(0.5), c(0.125), (TexRef::Constant(Rgb::ZERO), true), c(0.5)]);
    // One warning per reduced material type, not per material or shape; no unused parameters.
    let w = warnings(&s);
    assert_eq!(w.len(), 5, "{:?}", w);
    assert_eq!(w.iter().filter(|w| w.contains("plastic")).count(), 1);
}

#[test]
fn mix_material() {
    let s = build(&format!(
        "WorldBegin\nMakeNamedMaterial \"a\" \"string type\" \"matte\" \"rgb Kd\" [0 0 0]\nMakeNamedMaterial \"b\" \"string type\" \"matte\" \"rgb Kd\" [1 1 1]\nMaterial \"mix\" \"string namedmaterial1\" \"a\" \"string namedmaterial2\" \"b\" \"rgb amount\" [0.25 0.25 0.25]\n{TRI}\nTexture \"amt\" \"float\" \"constant\" \"float value\" 0.75\nMaterial \"mix\" \"string namedmaterial1\" \"a\" \"string namedmaterial2\" \"b\" \"texture amount\" \"amt\"\n{TRI}\nMaterial \"mix\" \"string namedmaterial1\" \"a\" \"string namedmaterial2\" \"zz\"\n{TRI}\nWorldEnd\n"
    ));
    let m = |i: usize| &s.materials[s.meshes[i].material as usize];
    // (1 - 0.25) * 0 + 0.25 * 1.
    assert_eq!(m(0).kd, TexRef::Constant(Rgb::splat(0.25)));
    let at = TexCoord { uv: Vec2::ZERO, p: Vec3::ZERO };
    let TexRef::Id(_) = m(1).kd else { panic!("expected a Mix texture, got {:?}", m(1).kd) };
    let v = eval_rgb(&s.spectrum_textures, &s.float_textures, &m(1).kd, &at);
    assert!((v - Rgb::splat(0.75)).abs().max_element() < 1e-6);
    // Undefined named material: warning, matte with the default Kd 0.5: 0.5 * 0 + 0.5 * 0.5.
    assert_eq!(m(2).kd, TexRef::Constant(Rgb::splat(0.25)));
    assert!(warnings(&s).iter().any(|w| w.contains("named material \"zz\" undefined")));
}

#[test]
fn instancing_expands_and_counts() {
    let s = build(&format!(
        "WorldBegin\nObjectBegin \"leaf\"\nTranslate 0 0 1\n{TRI}\nObjectEnd\nAttributeBegin\nTranslate 10 0 0\nObjectInstance \"leaf\"\nAttributeEnd\nAttributeBegin\nTranslate 20 0 0\nObjectInstance \"leaf\"\nAttributeEnd\nAttributeBegin\nScale -1 1 1\nObjectInstance \"leaf\"\nAttributeEnd\nObjectInstance \"nope\"\nWorldEnd\n"
    ));
    assert_eq!(s.counts.mesh_triangles, 1, "object shapes count once");
    assert_eq!(s.counts.triangles, 3);
    assert_eq!(s.counts.instances, 3);
    assert_eq!(s.counts.objects, 1);
    // Same-handedness instances share a mesh; the mirrored instance flips its normal.
    assert_eq!(s.meshes.len(), 2);
    assert!(!s.meshes[0].flip_normal && s.meshes[1].flip_normal);
    // world = InstanceCTM * shape CTM: vertex (1,0,0) -> (1,0,1) -> (11,0,1), (21,0,1), (-1,0,1).
    assert!(close(s.meshes[0].p[1], Vec3::new(11.0, 0.0, 1.0)));
    assert!(close(s.meshes[0].p[4], Vec3::new(21.0, 0.0, 1.0)));
    assert!(close(s.meshes[1].p[1], Vec3::new(-1.0, 0.0, 1.0)));
    assert!(close(s.bounds.max, Vec3::new(21.0, 1.0, 1.0)));
    let w = warnings(&s);
    assert_eq!(w.len(), 1);
    assert!(w[0].starts_with("test.pbrt:18:1: warning: unable to find object named \"nope\""), "{:?}", w);
}

#[test]
fn unused_parameters_are_located() {
    let s = build(&format!(
        "WorldBegin\nShape \"trianglemesh\" \"integer indices\" [0 1 2] \"point P\" [0 0 0 1 0 0 0 1 0]\n   \"float bogus\" [1]\nLightSource \"point\" \"rgb I\" [1 1 1] \"float typo\" [2]\nMaterial \"matte\" \"rgb kd\" [1 0 0]\n{TRI}\nWorldEnd\n"
    ));
    let w = warnings(&s);
    assert_eq!(
        w,
        vec![
            "test.pbrt:3:4: warning: shape \"trianglemesh\": parameter \"bogus\" unused".to_string(),
            "test.pbrt:4:37: warning: LightSource \"point\": parameter \"typo\" unused".to_string(),
            "test.pbrt:5:18: warning: material \"matte\": parameter \"kd\" unused".to_string(),
        ]
    );
    // Strict: the first unused parameter is an error.
    let e = build_in("WorldBegin\nLightSource \"point\" \"float typo\" [2]\nWorldEnd\n", Path::new("."), true).unwrap_err();
    assert!(e.to_string().starts_with("test.pbrt:2:21: error: LightSource \"point\": parameter \"typo\" unused"), "{}", e);
}

#[test]
fn wrong_parameter_type_is_an_error() {
    let e = build_in("WorldBegin\nMaterial \"matte\" \"float Kd\" [0.5]\nWorldEnd\n", Path::new("."), false).unwrap_err();
    assert_eq!(e.loc.as_ref().map(|l| (l.line, l.col)), Some((2, 18)), "{}", e);
}

#[test]
fn option_defaults_as_pbrt_v3() {
    let s = build("WorldBegin\nWorldEnd\n");
    assert_eq!((s.film.xres, s.film.yres, s.film.filename.as_str()), (1280, 720, "pbrt.exr"));
    assert_eq!(s.film.crop_window, [0.0, 1.0, 0.0, 1.0]);
    assert_eq!(s.sampler.pixel_samples, 16);
    assert_eq!((s.filter.kind.clone(), s.filter.xwidth), (FilterKind::Box, 0.5));
    assert_eq!(s.integrator.name, "path");
    assert_eq!(s.camera.focal_distance, 1e6);
    let s = build("PixelFilter \"mitchell\"\nSampler \"stratified\" \"integer xsamples\" 2 \"integer ysamples\" 3\nFilm \"image\" \"float cropwindow\" [0.5 0.2 0 1]\nIntegrator \"bdpt\" \"integer maxdepth\" 3\nWorldBegin\nWorldEnd\n");
    assert_eq!(s.filter.kind, FilterKind::Mitchell { b: 1.0 / 3.0, c: 1.0 / 3.0 });
    assert_eq!(s.filter.xwidth, 2.0);
    assert_eq!(s.sampler.pixel_samples, 6);
    assert_eq!(s.film.crop_window, [0.2, 0.5, 0.0, 1.0]);
    // Integrator parameters are kept whole for the registry and not reported here.
    assert_eq!(s.integrator.name, "bdpt");
    assert_eq!(s.integrator.params.int("maxdepth", 5).unwrap(), 3);
    assert!(warnings(&s).is_empty(), "{:?}", warnings(&s));
    for (f, w) in [("box", 0.5), ("triangle", 2.0), ("gaussian", 2.0), ("sinc", 4.0)] {
        let s = build(&format!("PixelFilter \"{f}\"\nWorldBegin\nWorldEnd\n"));
        assert_eq!((s.filter.xwidth, s.filter.ywidth), (w, w), "{}", f);
    }
}

#[test]
fn lights_and_area_light_counts() {
    let s = build(&format!(
        "WorldBegin\nLightSource \"spot\" \"point from\" [0 0 0] \"point to\" [0 0 -1] \"float coneangle\" 40 \"float conedeltaangle\" 10 \"rgb scale\" [2 2 2]\nLightSource \"distant\" \"point from\" [0 0 0] \"point to\" [0 0 1]\nAttributeBegin\nAreaLightSource \"diffuse\" \"blackbody L\" [6500 1] \"bool twosided\" true\nShape \"trianglemesh\" \"integer indices\" [0 1 2 0 2 3] \"point P\" [0 0 0 1 0 0 1 1 0 0 1 0]\nShape \"sphere\" \"float radius\" 0.5\nAttributeEnd\n{TRI}\nWorldEnd\n"
    ));
    match &s.lights[0] {
        Light::Spot { dir, intensity, cos_total_width, cos_falloff_start, .. } => {
            assert!(close(*dir, -Vec3::Z));
            assert_eq!(*intensity, Rgb::splat(2.0));
            assert!((cos_total_width - 40f32.to_radians().cos()).abs() < 1e-6);
            assert!((cos_falloff_start - 30f32.to_radians().cos()).abs() < 1e-6);
        }
        l => panic!("{:?}", l),
    }
    // pbrt-v3's distant light shines from `from` towards `to`: dir_to_light = from - to.
    let Light::Distant { dir_to_light, .. } = &s.lights[1] else { panic!() };
    assert!(close(*dir_to_light, -Vec3::Z));
    // 2 emitting triangles + 1 emitting sphere + 2 other lights.
    assert_eq!(s.counts.lights, 5);
    assert_eq!(s.area_lights.len(), 2);
    assert!(s.area_lights[0].two_sided);
    let bb = bicluster::scene::spectrum::blackbody_normalized_rgb(6500.0);
    assert_eq!(s.area_lights[0].l, bb);
    assert_eq!(s.meshes[0].area_light, Some(0));
    assert_eq!(s.meshes[2].area_light, None, "the area light ends with its attribute block");
}

#[test]
fn alpha_and_interface_material() {
    let s = build(&format!(
        "WorldBegin\nShape \"trianglemesh\" \"integer indices\" [0 1 2] \"point P\" [0 0 0 1 0 0 0 1 0] \"float alpha\" 0\nShape \"trianglemesh\" \"integer indices\" [0 1 2] \"point P\" [0 0 0 1 0 0 0 1 0] \"float alpha\" 1\nTexture \"cut\" \"float\" \"checkerboard\"\nShape \"trianglemesh\" \"integer indices\" [0 1 2] \"point P\" [0 0 0 1 0 0 0 1 0] \"texture alpha\" \"cut\"\nMaterial \"none\"\n{TRI}\nWorldEnd\n"
    ));
    // alpha 0 cuts the whole shape out; alpha 1 is no cut-out; the interface material's shape
    // is not rendered. All four are still pbrt-v3 mesh triangles.
    assert_eq!(s.counts.mesh_triangles, 4);
    assert_eq!(s.meshes.len(), 2);
    assert_eq!(s.meshes[0].alpha, None);
    assert_eq!(s.meshes[1].alpha, Some(0));
    assert!(warnings(&s).iter().any(|w| w.contains("interface")));
}

#[test]
fn image_texture_on_material() {
    let dir = tempfile::tempdir().unwrap();
    // 2x1 PNG: left texel black, right white (8-bit, so sRGB-decoded by default).
    let mut img = image::RgbImage::new(2, 1);
    img.put_pixel(1, 0, image::Rgb([255, 255, 255]));
    img.save(dir.path().join("t.png")).unwrap();
    let text = format!(
        "WorldBegin\nTexture \"tex\" \"spectrum\" \"imagemap\" \"string filename\" \"t.png\" \"string wrap\" \"clamp\"\nTexture \"tex2\" \"color\" \"imagemap\" \"string filename\" \"t.png\" \"string wrap\" \"clamp\"\nMaterial \"matte\" \"texture Kd\" \"tex\"\n{TRI}\nMaterial \"matte\" \"texture Kd\" \"undefined\"\n{TRI}\nWorldEnd\n"
    );
    let s = build_in(&text, dir.path(), false).unwrap();
    let kd = s.materials[s.meshes[0].material as usize].kd;
    let at = |u: f32| TexCoord { uv: Vec2::new(u, 0.5), p: Vec3::ZERO };
    let ev = |u: f32| eval_rgb(&s.spectrum_textures, &s.float_textures, &kd, &at(u)).x;
    assert!(ev(0.25).abs() < 1e-6 && (ev(0.75) - 1.0).abs() < 1e-6 && (ev(0.5) - 0.5).abs() < 1e-6);
    // Both textures share one decoded image.
    let (Texture::Image { image: a, .. }, Texture::Image { image: b, .. }) = (&s.spectrum_textures[0], &s.spectrum_textures[1]) else {
        panic!()
    };
    assert!(std::sync::Arc::ptr_eq(a, b));
    // An undefined texture name warns and falls back to the default Kd 0.5.
    assert_eq!(s.materials[s.meshes[1].material as usize].kd, TexRef::Constant(Rgb::splat(0.5)));
    assert!(warnings(&s).iter().any(|w| w.contains("couldn't find spectrum texture named \"undefined\"")));
    // A missing image file is a located error.
    let e = build_in("WorldBegin\nTexture \"t\" \"spectrum\" \"imagemap\" \"string filename\" \"gone.png\"\nWorldEnd\n", dir.path(), false)
        .unwrap_err();
    assert_eq!(e.loc.as_ref().map(|l| l.line), Some(2));
}

#[test]
fn shape_parameters_override_material_kd() {
    let s = build(&format!(
        "WorldBegin\nMaterial \"matte\" \"rgb Kd\" [0.2 0.2 0.2]\nShape \"trianglemesh\" \"integer indices\" [0 1 2] \"point P\" [0 0 0 1 0 0 0 1 0] \"rgb Kd\" [0.9 0 0]\n{TRI}\nWorldEnd\n"
    ));
    assert_eq!(s.materials[s.meshes[0].material as usize].kd, TexRef::Constant(Rgb::new(0.9, 0.0, 0.0)));
    assert_eq!(s.materials[s.meshes[1].material as usize].kd, TexRef::Constant(Rgb::splat(0.2)));
    assert!(warnings(&s).is_empty(), "{:?}", warnings(&s));
}

#[test]
fn motion_warns_once_and_uses_start() {
    let s = build(
        "WorldBegin\nActiveTransform EndTime\nTranslate 5 0 0\nActiveTransform All\nLightSource \"point\"\nLightSource \"point\"\nWorldEnd\n",
    );
    let Light::Point { pos, .. } = &s.lights[0] else { panic!() };
    assert_eq!(*pos, Vec3::ZERO);
    assert_eq!(warnings(&s).len(), 1);
}
