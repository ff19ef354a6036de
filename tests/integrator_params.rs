//! Integrator parameters: every error is reported at the parameter's own location (the
//! scene file's line and column of that parameter, `<command line>` for `--set`), and values
//! out of range are errors, never clamped. Each case writes a small scene whose Integrator
//! has its parameters on separate lines, the bad one on line BAD_LINE, and renders it.

use bicluster::accel::cwbvh::CwBvhAccel;
use bicluster::cli::render::{render_scene, RenderArgs};
use bicluster::diag::{Diagnostics, Error};
use bicluster::scene::{load_scene, LoadOptions};

/// The line of the parameter under test (the Integrator directive is on line 4, a good
/// parameter on line 5).
const BAD_LINE: u32 = 6;

fn scene_text(integrator: &str, good: &str, bad: &str) -> String {
    format!(
        "LookAt 0 0 -3  0 0 0  0 1 0\n\
         Camera \"perspective\" \"float fov\" [ 40 ]\n\
         Film \"image\" \"integer xresolution\" [ 4 ] \"integer yresolution\" [ 4 ]\n\
         Integrator \"{integrator}\"\n    \
             {good}\n    \
             {bad}\n\
         WorldBegin\n\
         LightSource \"point\" \"rgb I\" [ 1 1 1 ]\n\
         Material \"matte\"\n\
         Shape \"sphere\" \"float radius\" [ 1 ]\n\
         WorldEnd\n"
    )
}

/// Writes and renders the scene (with `--set` arguments), returning the outcome, the scene
/// file's path and the warnings (and the directory, which holds the file while it lives:
/// an error's excerpt is read from it when shown).
fn run(integrator: &str, good: &str, bad: &str, set: &[&str], strict: bool) -> (Result<(), Error>, String, Diagnostics, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("params.pbrt");
    std::fs::write(&path, scene_text(integrator, good, bad)).unwrap();
    let mut scene = load_scene(&path, &LoadOptions { strict }).expect("the scene itself is fine");
    let accel = CwBvhAccel::build(&scene);
    let args = RenderArgs {
        scene: path.clone(),
        set: set.iter().map(|s| s.to_string()).collect(),
        spp: Some(1),
        quiet: true,
        nthreads: 1,
        ..Default::default()
    };
    let mut diags = Diagnostics::new(strict);
    let r = render_scene(&mut scene, &accel, &args, &mut diags).map(|_| ());
    (r, path.display().to_string(), diags, dir)
}

/// Asserts that the render fails at `file:BAD_LINE:5` (the parameter's opening quote,
/// after four spaces) with a message naming `param` and containing `what`.
fn fails_at_line(integrator: &str, bad: &str, param: &str, what: &str) {
    let (r, file, _, _dir) = run(integrator, "\"string lightsamplestrategy\" [ \"power\" ]", bad, &[], false);
    let e = r.expect_err(&format!("{integrator} {bad}: must be an error"));
    let loc = e.loc.clone().unwrap_or_else(|| panic!("{integrator} {bad}: error without a location: {e}"));
    assert_eq!((&*loc.file, loc.line, loc.col), (file.as_str(), BAD_LINE, 5), "{integrator} {bad}: {e}");
    assert!(e.message.contains(param) && e.message.contains(what), "{integrator} {bad}: {e}");
    // The excerpt shows the parameter's own line.
    let shown = e.to_string();
    assert!(shown.contains(bad), "{integrator} {bad}: the excerpt shows another line: {shown}");
}

#[test]
fn out_of_range_values_are_errors_at_their_line() {
    let range = "out of range";
    for (bad, param) in [
        ("\"integer maxdepth\" [ 100 ]", "maxdepth"),
        ("\"integer maxdepth\" [ 0 ]", "maxdepth"),
        ("\"integer vslk\" [ 1000 ]", "vslk"),
        ("\"integer directsamples\" [ 0 ]", "directsamples"),
        ("\"integer nvpls\" [ -1 ]", "nvpls"),
        ("\"integer nvpls\" [ 200000001 ]", "nvpls"),
        ("\"integer directvpls\" [ -5 ]", "directvpls"),
        ("\"integer lightsamples\" [ 0 ]", "lightsamples"),
        ("\"integer errorpoints\" [ -1 ]", "errorpoints"),
        ("\"float vslradius\" [ -1 ]", "vslradius"),
        ("\"float clamp\" [ -0.5 ]", "clamp"),
        // 1e39 is finite as a number in the file but overflows f32: not finite, an error.
        ("\"float clamp\" [ 1e39 ]", "clamp"),
        ("\"float vslradius\" [ 1e39 ]", "vslradius"),
    ] {
        fails_at_line("vpl", bad, param, range);
    }
    for (bad, param) in [
        ("\"float epsl\" [ -0.1 ]", "epsl"),
        ("\"float epsltilde\" [ 1e39 ]", "epsltilde"),
        ("\"integer leafsize\" [ 0 ]", "leafsize"),
        ("\"integer shorder\" [ 9 ]", "shorder"),
        ("\"integer vslk\" [ 1000 ]", "vslk"),
        ("\"float error\" [ -0.02 ]", "error"),
        ("\"float error\" [ 1e39 ]", "error"),
        ("\"integer maxcut\" [ -1 ]", "maxcut"),
    ] {
        fails_at_line("pbgi", bad, param, range);
    }
    fails_at_line("bidir", "\"float error\" [ -1 ]", "error", range);
    fails_at_line("path", "\"integer maxdepth\" [ -1 ]", "maxdepth", range);
    fails_at_line("path", "\"float rrthreshold\" [ 1e39 ]", "rrthreshold", range);
    fails_at_line("directlighting", "\"integer maxdepth\" [ -2 ]", "maxdepth", range);
}

#[test]
fn malformed_values_are_errors_at_their_line() {
    fails_at_line("vpl", "\"string mode\" [ \"bogus\" ]", "mode", "unknown");
    fails_at_line("vpl", "\"string direct\" [ \"both\" ]", "direct", "unknown");
    fails_at_line("vpl", "\"integer seed\" [ 1 2 ]", "seed", "one value");
    fails_at_line("vpl", "\"float nvpls\" [ 5 ]", "nvpls", "declared as Float");
    fails_at_line("pbgi", "\"string visibility\" [ \"some\" ]", "visibility", "unknown");
    fails_at_line("pbgi", "\"string shwindow\" [ \"box\" ]", "shwindow", "unknown");
    fails_at_line("directlighting", "\"string strategy\" [ \"many\" ]", "strategy", "unknown");
    fails_at_line("path", "\"string maxdepth\" [ \"5\" ]", "maxdepth", "declared as String");
}

#[test]
fn the_last_definition_is_the_one_checked_and_reported() {
    // A good nvpls on line 5, a bad one on line 6: the later wins, and its line is reported.
    let (r, file, _, _dir) = run("vpl", "\"integer nvpls\" [ 100 ]", "\"integer nvpls\" [ -1 ]", &[], false);
    let e = r.unwrap_err();
    assert_eq!(e.loc.as_ref().map(|l| (&*l.file, l.line)), Some((file.as_str(), BAD_LINE)), "{e}");
}

#[test]
fn warnings_are_at_their_line_too() {
    // An unknown light strategy (served by power) and an unused parameter: warnings at the
    // parameters' lines, errors there under --strict.
    let (r, file, diags, _dir) = run("vpl", "\"string lightsamplestrategy\" [ \"nearest\" ]", "\"integer nvplz\" [ 5 ]", &["nvpls=10"], false);
    r.expect("warnings only");
    let at = |needle: &str| diags.warnings.iter().find(|w| w.message.contains(needle)).and_then(|w| w.loc.clone()).map(|l| (l.file.to_string(), l.line));
    assert_eq!(at("nearest"), Some((file.clone(), BAD_LINE - 1)), "{:?}", diags.warnings);
    assert_eq!(at("nvplz"), Some((file.clone(), BAD_LINE)), "{:?}", diags.warnings);
    let (r, _, _, _dir) = run("vpl", "\"string lightsamplestrategy\" [ \"nearest\" ]", "", &["nvpls=10"], true);
    let e = r.unwrap_err();
    assert_eq!(e.loc.map(|l| l.line), Some(BAD_LINE - 1));
}

#[test]
fn command_line_errors_are_at_the_command_line() {
    for (integrator, set, param) in [
        ("vpl", "nvpls=-1", "nvpls"),
        ("vpl", "maxdepth=100", "maxdepth"),
        ("vpl", "vslk=1000", "vslk"),
        ("vpl", "directsamples=0", "directsamples"),
        ("vpl", "clamp=inf", "clamp"),
        ("vpl", "vslradius=NaN", "vslradius"),
        ("vpl", "vslradius=1e39", "vslradius"),
        ("vpl", "nvpls=1.5", "nvpls"),
        ("vpl", "mode=bogus", "mode"),
        ("vpl", "float nvpls=5", "nvpls"),
        ("vpl", "nosuch=1", "nosuch"),
        ("pbgi", "shorder=9", "shorder"),
        ("pbgi", "error=NaN", "error"),
        ("bidir", "error=-0.5", "error"),
        ("bidir", "error=abc", "error"),
        ("path", "rrthreshold=1e39", "rrthreshold"),
    ] {
        let (r, _, _, _dir) = run(integrator, "", "", &[set], false);
        let e = r.expect_err(&format!("--set {set}: must be an error"));
        let loc = e.loc.clone().unwrap_or_else(|| panic!("--set {set}: error without a location: {e}"));
        assert_eq!(&*loc.file, "<command line>", "--set {set}: {e}");
        assert!(e.message.contains(param), "--set {set}: {e}");
    }
}
