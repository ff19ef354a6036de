//! Small SVG plots for the compare reports (scatter and lines, linear or log axes, an
//! optional categorical x axis), and their PNG copies rasterised by resvg with a bundled
//! font (`assets/fonts/`, DejaVu Sans cut to the characters used), so that the PNGs have
//! text on any machine. The SVG names the same font family and falls back to sans-serif.

use crate::diag::{Error, Result};
use std::fmt::Write;

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans-subset.ttf");

/// Colours by contender (colour-blind-safe Okabe–Ito order).
pub const PALETTE: &[&str] = &["#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442"];

#[derive(Clone, Debug)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub colour: usize,
    /// Join the points (in the given order) with a line.
    pub line: bool,
    pub dashed: bool,
    /// Marker radius in pixels (0 = none).
    pub marker: f64,
    /// Hollow markers (e.g. dominated points beside a Pareto front).
    pub hollow: bool,
}

impl Series {
    pub fn new(name: impl Into<String>, colour: usize) -> Series {
        Series { name: name.into(), points: Vec::new(), colour, line: true, dashed: false, marker: 3.5, hollow: false }
    }
}

#[derive(Clone, Debug)]
pub struct Plot {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub x_log: bool,
    pub y_log: bool,
    /// Categorical x axis: point x = index into this list.
    pub x_categories: Option<Vec<String>>,
    pub series: Vec<Series>,
    pub width: f64,
    pub height: f64,
    /// Text lines drawn at the bottom right of the plot area (fitted slopes, ...).
    pub notes: Vec<String>,
}

impl Plot {
    pub fn new(title: impl Into<String>, x_label: impl Into<String>, y_label: impl Into<String>) -> Plot {
        Plot {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            x_log: false,
            y_log: false,
            x_categories: None,
            series: Vec::new(),
            width: 640.0,
            height: 400.0,
            notes: Vec::new(),
        }
    }
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// A tick label: plain decimals where short, else 1e-5 style.
pub fn tick_label(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        let e = a.log10().floor() as i32;
        let m = v / 10f64.powi(e);
        if (m - m.round()).abs() < 1e-9 && m.round() == 1.0 {
            return format!("1e{}", e);
        }
        return format!("{}e{}", trim(m, 2), e);
    }
    trim(v, 4)
}

fn trim(v: f64, digits: usize) -> String {
    let s = format!("{:.*}", digits, v);
    let s = if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s };
    if s == "-0" {
        "0".into()
    } else {
        s
    }
}

/// An axis: the data range mapped to [0, 1], and its ticks.
struct Axis {
    log: bool,
    lo: f64,
    hi: f64,
}

impl Axis {
    fn new(values: impl Iterator<Item = f64>, log: bool) -> Axis {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in values.filter(|v| v.is_finite() && (!log || *v > 0.0)) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if !lo.is_finite() {
            (lo, hi) = if log { (1.0, 10.0) } else { (0.0, 1.0) };
        }
        if log {
            let (l, h) = (lo.log10(), hi.log10());
            let pad = ((h - l) * 0.06).max(0.05);
            Axis { log, lo: l - pad, hi: h + pad }
        } else {
            if hi - lo < 1e-12 * hi.abs().max(1.0) {
                lo -= 0.5 * lo.abs().max(1e-3);
                hi += 0.5 * hi.abs().max(1e-3);
            }
            let pad = (hi - lo) * 0.06;
            Axis { log, lo: if lo >= 0.0 && lo - pad < 0.0 { 0.0 } else { lo - pad }, hi: hi + pad }
        }
    }
    fn map(&self, v: f64) -> f64 {
        let v = if self.log { v.max(1e-300).log10() } else { v };
        (v - self.lo) / (self.hi - self.lo)
    }
    fn ticks(&self) -> Vec<f64> {
        if self.log {
            let (a, b) = (self.lo.floor() as i32, self.hi.ceil() as i32);
            let decades = b - a;
            let mults: &[f64] = if decades <= 1 { &[1.0, 2.0, 3.0, 5.0] } else if decades <= 3 { &[1.0, 2.0, 5.0] } else { &[1.0] };
            let step = (decades / 8).max(1);
            let mut t = Vec::new();
            let mut e = a;
            while e <= b {
                for m in mults {
                    let v = m * 10f64.powi(e);
                    let l = v.log10();
                    if l >= self.lo && l <= self.hi {
                        t.push(v);
                    }
                }
                e += step;
            }
            t
        } else {
            let span = self.hi - self.lo;
            let raw = span / 6.0;
            let mag = 10f64.powf(raw.log10().floor());
            let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(mag * 10.0);
            let mut t = Vec::new();
            let mut v = (self.lo / step).ceil() * step;
            while v <= self.hi + 1e-9 * step {
                t.push(if v.abs() < step * 1e-9 { 0.0 } else { v });
                v += step;
            }
            t
        }
    }
}

impl Plot {
    /// The plot as a standalone SVG document.
    pub fn svg(&self) -> String {
        let (w, h) = (self.width, self.height);
        let legend_w = 190.0;
        let (l, r, t, b) = (72.0, w - legend_w, 34.0, h - 52.0);
        let pts = || self.series.iter().flat_map(|s| s.points.iter());
        let xa = match &self.x_categories {
            Some(c) => Axis { log: false, lo: -0.5, hi: c.len() as f64 - 0.5 },
            None => Axis::new(pts().map(|p| p.0), self.x_log),
        };
        let ya = Axis::new(pts().map(|p| p.1), self.y_log);
        let px = |v: f64| l + xa.map(v) * (r - l);
        let py = |v: f64| b - ya.map(v) * (b - t);
        let mut s = String::new();
        let _ = write!(
            s,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="DejaVu Sans, Verdana, sans-serif" font-size="12">"#
        );
        let _ = write!(s, r##"<rect width="{w}" height="{h}" fill="#ffffff"/>"##);
        let _ = write!(s, r#"<text x="{}" y="20" font-size="14" font-weight="bold">{}</text>"#, l, esc(&self.title));
        // Grid and ticks.
        let _ = write!(s, r##"<g stroke="#e3e3e3" stroke-width="1">"##);
        let xt: Vec<(f64, String)> = match &self.x_categories {
            Some(c) => c.iter().enumerate().map(|(i, n)| (i as f64, n.clone())).collect(),
            None => xa.ticks().into_iter().map(|v| (v, tick_label(v))).collect(),
        };
        let yt: Vec<(f64, String)> = ya.ticks().into_iter().map(|v| (v, tick_label(v))).collect();
        for (v, _) in &xt {
            let x = px(*v);
            let _ = write!(s, r#"<line x1="{x:.1}" y1="{t}" x2="{x:.1}" y2="{b}"/>"#);
        }
        for (v, _) in &yt {
            let y = py(*v);
            let _ = write!(s, r#"<line x1="{l}" y1="{y:.1}" x2="{r}" y2="{y:.1}"/>"#);
        }
        s += "</g>";
        let _ = write!(s, r##"<rect x="{l}" y="{t}" width="{}" height="{}" fill="none" stroke="#444"/>"##, r - l, b - t);
        for (v, txt) in &xt {
            let _ = write!(s, r#"<text x="{:.1}" y="{}" text-anchor="middle">{}</text>"#, px(*v), b + 16.0, esc(txt));
        }
        for (v, txt) in &yt {
            let _ = write!(s, r#"<text x="{}" y="{:.1}" text-anchor="end">{}</text>"#, l - 6.0, py(*v) + 4.0, esc(txt));
        }
        let _ = write!(s, r#"<text x="{}" y="{}" text-anchor="middle">{}</text>"#, (l + r) / 2.0, h - 14.0, esc(&self.x_label));
        let _ = write!(
            s,
            r#"<text x="16" y="{}" text-anchor="middle" transform="rotate(-90 16 {})">{}</text>"#,
            (t + b) / 2.0,
            (t + b) / 2.0,
            esc(&self.y_label)
        );
        // Data, clipped to the plot area.
        let _ = write!(s, r#"<clipPath id="area"><rect x="{l}" y="{t}" width="{}" height="{}"/></clipPath><g clip-path="url(#area)">"#, r - l, b - t);
        for se in &self.series {
            let c = PALETTE[se.colour % PALETTE.len()];
            let ok: Vec<(f64, f64)> =
                se.points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite() && (!self.y_log || p.1 > 0.0) && (!self.x_log || p.0 > 0.0)).collect();
            if se.line && ok.len() > 1 {
                let d: Vec<String> = ok.iter().map(|p| format!("{:.1},{:.1}", px(p.0), py(p.1))).collect();
                let dash = if se.dashed { r#" stroke-dasharray="6 4""# } else { "" };
                let _ = write!(s, r#"<polyline points="{}" fill="none" stroke="{c}" stroke-width="2"{dash}/>"#, d.join(" "));
            }
            if se.marker > 0.0 {
                for p in &ok {
                    let fill = if se.hollow { "#ffffff" } else { c };
                    let _ = write!(s, r#"<circle cx="{:.1}" cy="{:.1}" r="{}" fill="{fill}" stroke="{c}" stroke-width="1.5"/>"#, px(p.0), py(p.1), se.marker);
                }
            }
        }
        s += "</g>";
        // Legend.
        let mut y = t + 6.0;
        for se in &self.series {
            if se.name.is_empty() {
                continue;
            }
            let c = PALETTE[se.colour % PALETTE.len()];
            let x = r + 12.0;
            if se.line {
                let dash = if se.dashed { r#" stroke-dasharray="6 4""# } else { "" };
                let _ = write!(s, r#"<line x1="{x}" y1="{}" x2="{}" y2="{}" stroke="{c}" stroke-width="2"{dash}/>"#, y + 6.0, x + 22.0, y + 6.0);
            }
            if se.marker > 0.0 {
                let fill = if se.hollow { "#ffffff" } else { c };
                let _ = write!(s, r#"<circle cx="{}" cy="{}" r="{}" fill="{fill}" stroke="{c}" stroke-width="1.5"/>"#, x + 11.0, y + 6.0, se.marker);
            }
            let name: String = se.name.chars().take(26).collect();
            let _ = write!(s, r#"<text x="{}" y="{}" font-size="11">{}</text>"#, x + 28.0, y + 10.0, esc(&name));
            y += 18.0;
        }
        for (i, n) in self.notes.iter().enumerate() {
            let _ = write!(s, r##"<text x="{}" y="{}" font-size="11" fill="#333">{}</text>"##, r + 12.0, y + 14.0 + 15.0 * i as f64, esc(n));
        }
        s += "</svg>\n";
        s
    }
}

/// Rasterises an SVG (as [`Plot::svg`] writes) to PNG bytes with the bundled font.
pub fn svg_to_png(svg: &str, scale: f32) -> Result<Vec<u8>> {
    use resvg::{tiny_skia, usvg};
    let mut opt = usvg::Options::default();
    opt.fontdb_mut().load_font_data(FONT.to_vec());
    opt.font_family = "DejaVu Sans".into();
    let tree = usvg::Tree::from_str(svg, &opt).map_err(|e| Error::new(format!("plot SVG: {}", e)))?;
    let size = tree.size();
    let (w, h) = ((size.width() * scale).ceil() as u32, (size.height() * scale).ceil() as u32);
    let mut pixmap = tiny_skia::Pixmap::new(w, h).ok_or_else(|| Error::new("plot: empty size"))?;
    resvg::render(&tree, tiny_skia::Transform::from_scale(scale, scale), &mut pixmap.as_mut());
    // Premultiplied RGBA to RGB on white (the plots are opaque: their background is white).
    let mut rgb = Vec::with_capacity((w * h * 3) as usize);
    for p in pixmap.pixels() {
        let a = p.alpha() as u32;
        for c in [p.red(), p.green(), p.blue()] {
            rgb.push((c as u32 + (255 - a)).min(255) as u8);
        }
    }
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(&rgb, w, h, image::ExtendedColorType::Rgb8)
        .map_err(|e| Error::new(format!("plot PNG: {}", e)))?;
    Ok(out)
}

use image::ImageEncoder;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_and_labels() {
        assert_eq!(tick_label(0.01), "0.01");
        assert_eq!(tick_label(1e-5), "1e-5");
        assert_eq!(tick_label(250000.0), "2.5e5");
        assert_eq!(tick_label(1000.0), "1000");
        let a = Axis::new([0.001, 10.0].into_iter(), true);
        let t = a.ticks();
        assert!(t.contains(&0.01) && t.contains(&1.0), "{:?}", t);
        let a = Axis::new([0.0, 7.0].into_iter(), false);
        assert!(a.ticks().contains(&0.0) && a.ticks().contains(&6.0), "{:?}", a.ticks());
    }

    #[test]
    fn renders_svg_and_png_with_text() {
        let mut p = Plot::new("t", "x", "y");
        p.x_log = true;
        p.y_log = true;
        let mut s = Series::new("a <b>", 0);
        s.points = vec![(1.0, 1.0), (10.0, 100.0)];
        p.series.push(s);
        let svg = p.svg();
        assert!(svg.contains("a &lt;b&gt;") && svg.contains("<polyline"));
        let png = svg_to_png(&svg, 1.0).unwrap();
        let im = image::load_from_memory(&png).unwrap().to_rgb8();
        assert_eq!((im.width(), im.height()), (640, 400));
        // The title's glyphs are dark pixels near the top left (the font was found).
        let dark = (0..30).flat_map(|y| (60..100).map(move |x| (x, y))).filter(|&(x, y)| im.get_pixel(x, y)[0] < 128).count();
        assert!(dark > 5, "no text drawn ({} dark pixels)", dark);
    }
}
