//! The compare reports' plots (scatter and lines, linear or log axes, an optional
//! categorical x axis), drawn with plotters twice: to SVG (for report.html and the
//! repository viewer) and into an RGB buffer that becomes the PNG. Text goes through
//! plotters' ab_glyph backend with a bundled font (`assets/fonts/`, DejaVu Sans cut to the
//! characters used), so the PNGs have text on any machine, with no system fonts or
//! fontconfig; the SVGs name the generic `sans-serif` family.

use crate::diag::{Error, Result};
use plotters::coord::ranged1d::{KeyPointHint, NoDefaultFormatting, Ranged, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::ops::Range;

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans-subset.ttf");
/// The family every text element names (plotters' default for axis labels too).
const FAMILY: &str = "sans-serif";
/// Width of the legend column right of the plot area, in pixels.
const LEGEND_W: u32 = 190;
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

/// An axis: the data range (log10 of it on a log axis) padded a little, mapped to pixels,
/// with our own ticks (1-2-5 steps; decades and their 2 and 5 on a log axis) rather than
/// plotters' defaults, which label a log axis at arbitrary mantissas.
#[derive(Clone, Debug)]
struct Axis {
    log: bool,
    lo: f64,
    hi: f64,
    /// Categorical axis: ticks at the integers 0..n only.
    categories: usize,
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
            Axis { log, lo: l - pad, hi: h + pad, categories: 0 }
        } else {
            if hi - lo < 1e-12 * hi.abs().max(1.0) {
                lo -= 0.5 * lo.abs().max(1e-3);
                hi += 0.5 * hi.abs().max(1e-3);
            }
            let pad = (hi - lo) * 0.06;
            Axis { log, lo: if lo >= 0.0 && lo - pad < 0.0 { 0.0 } else { lo - pad }, hi: hi + pad, categories: 0 }
        }
    }
    fn categorical(n: usize) -> Axis {
        Axis { log: false, lo: -0.5, hi: n.max(1) as f64 - 0.5, categories: n.max(1) }
    }
    /// A value's position in [0, 1] along the axis.
    fn unit(&self, v: f64) -> f64 {
        let v = if self.log { v.max(1e-300).log10() } else { v };
        (v - self.lo) / (self.hi - self.lo)
    }
    fn contains(&self, v: f64) -> bool {
        let l = if self.log { v.log10() } else { v };
        l >= self.lo - 1e-9 && l <= self.hi + 1e-9
    }
    fn ticks(&self) -> Vec<f64> {
        if self.categories > 0 {
            return (0..self.categories).map(|i| i as f64).collect();
        }
        if self.log {
            let (a, b) = (self.lo.floor() as i32, self.hi.ceil() as i32);
            // By the span shown, not the decades touched: 6 to 30 needs more than 10 and 20.
            let span = self.hi - self.lo;
            let mults: &[f64] = if span <= 0.6 {
                &[1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0]
            } else if span <= 1.3 {
                &[1.0, 2.0, 3.0, 5.0]
            } else if span <= 3.5 {
                &[1.0, 2.0, 5.0]
            } else {
                &[1.0]
            };
            let step = ((b - a) / 8).max(1);
            let mut t = Vec::new();
            let mut e = a;
            while e <= b {
                for m in mults {
                    let v = m * 10f64.powi(e);
                    if self.contains(v) {
                        t.push(v);
                    }
                }
                e += step;
            }
            t
        } else {
            let step = self.step();
            let mut t = Vec::new();
            let mut v = (self.lo / step).ceil() * step;
            while v <= self.hi + 1e-9 * step {
                t.push(if v.abs() < step * 1e-9 { 0.0 } else { v });
                v += step;
            }
            t
        }
    }
    fn step(&self) -> f64 {
        let raw = (self.hi - self.lo) / 6.0;
        let mag = 10f64.powf(raw.log10().floor());
        [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(mag * 10.0)
    }
    /// Light grid lines: every integer mantissa of each decade on a log axis, halfway between
    /// the ticks on a linear one, none on a categorical one.
    fn minor_ticks(&self) -> Vec<f64> {
        if self.categories > 0 {
            return Vec::new();
        }
        let major = self.ticks();
        let cand: Vec<f64> = if self.log {
            (self.lo.floor() as i32..=self.hi.ceil() as i32).flat_map(|e| (1..10).map(move |m| m as f64 * 10f64.powi(e))).collect()
        } else {
            let h = self.step() / 2.0;
            let first = (self.lo / h).ceil() as i64;
            (first..).map(|i| i as f64 * h).take_while(|v| *v <= self.hi).collect()
        };
        cand.into_iter().filter(|v| self.contains(*v) && !major.iter().any(|m| (m - v).abs() <= 1e-9 * m.abs().max(1e-300))).collect()
    }
}

impl Ranged for Axis {
    type FormatOption = NoDefaultFormatting;
    type ValueType = f64;
    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        (limit.0 as f64 + self.unit(*v) * (limit.1 - limit.0) as f64).round() as i32
    }
    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.minor_ticks()
        } else {
            self.ticks()
        }
    }
    fn range(&self) -> Range<f64> {
        if self.log {
            10f64.powf(self.lo)..10f64.powf(self.hi)
        } else {
            self.lo..self.hi
        }
    }
}

// The label formatter is always given (x_label_formatter), so this is never called.
impl ValueFormatter<f64> for Axis {
    fn format(v: &f64) -> String {
        tick_label(*v)
    }
}

fn colour(i: usize) -> RGBColor {
    let h = PALETTE[i % PALETTE.len()].trim_start_matches('#');
    let c = |k: usize| u8::from_str_radix(&h[k..k + 2], 16).unwrap_or(0);
    RGBColor(c(0), c(2), c(4))
}

fn register_font() -> Result<()> {
    static DONE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *DONE.get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if ok {
        Ok(())
    } else {
        Err(Error::new("plot: the bundled font (assets/fonts/DejaVuSans-subset.ttf) does not parse"))
    }
}

fn plot_err<E: std::error::Error + Send + Sync>(e: DrawingAreaErrorKind<E>) -> Error {
    Error::new(format!("plot: {}", e))
}

/// Legend text: names are cut to what fits the legend column.
fn legend_name(s: &str) -> String {
    s.chars().take(26).collect()
}

impl Plot {
    fn size(&self) -> (u32, u32) {
        (self.width.round().max(LEGEND_W as f64 + 200.0) as u32, self.height.round().max(200.0) as u32)
    }

    /// The points of a series that can be drawn on these axes (finite, positive on a log axis).
    fn drawable(&self, s: &Series) -> Vec<(f64, f64)> {
        s.points.iter().copied().filter(|p| p.0.is_finite() && p.1.is_finite() && (!self.x_log || p.0 > 0.0) && (!self.y_log || p.1 > 0.0)).collect()
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
        root.fill(&WHITE)?;
        let (w, _) = self.size();
        let (area, legend) = root.split_horizontally(w - LEGEND_W);
        let series: Vec<(&Series, Vec<(f64, f64)>)> = self.series.iter().map(|s| (s, self.drawable(s))).collect();
        let pts = || series.iter().flat_map(|(_, p)| p.iter());
        let xa = match &self.x_categories {
            Some(c) => Axis::categorical(c.len()),
            None => Axis::new(pts().map(|p| p.0), self.x_log),
        };
        let ya = Axis::new(pts().map(|p| p.1), self.y_log);
        let cats = self.x_categories.clone().unwrap_or_default();
        let fx = |v: &f64| if cats.is_empty() { tick_label(*v) } else { cats.get(v.round().max(0.0) as usize).cloned().unwrap_or_default() };
        let fy = |v: &f64| tick_label(*v);
        let mut chart = ChartBuilder::on(&area)
            .caption(&self.title, (FAMILY, 18))
            .margin_top(6)
            .margin_left(8)
            .margin_right(10)
            .margin_bottom(6)
            .x_label_area_size(40)
            .y_label_area_size(64)
            .build_cartesian_2d(xa, ya)?;
        chart
            .configure_mesh()
            .x_desc(self.x_label.as_str())
            .y_desc(self.y_label.as_str())
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .x_labels(64)
            .y_labels(64)
            .max_light_lines(64)
            .label_style((FAMILY, 14))
            .axis_desc_style((FAMILY, 15))
            .bold_line_style(RGBColor(0xd8, 0xd8, 0xd8))
            .light_line_style(RGBColor(0xf0, 0xf0, 0xf0))
            .axis_style(RGBColor(0x44, 0x44, 0x44))
            .draw()?;
        for (s, p) in &series {
            let c = colour(s.colour);
            if s.line && p.len() > 1 {
                let st = c.stroke_width(2);
                if s.dashed {
                    chart.draw_series(DashedLineSeries::new(p.iter().copied(), 6, 4, st))?;
                } else {
                    chart.draw_series(LineSeries::new(p.iter().copied(), st))?;
                }
            }
            if s.marker > 0.0 {
                let r = s.marker.round().max(1.0) as i32;
                if s.hollow {
                    chart.draw_series(p.iter().map(|&q| Circle::new(q, r, WHITE.filled())))?;
                    chart.draw_series(p.iter().map(|&q| Circle::new(q, r, c.stroke_width(2))))?;
                } else {
                    chart.draw_series(p.iter().map(|&q| Circle::new(q, r, c.filled())))?;
                }
            }
        }
        // The legend, in its own column so that it never covers data.
        let (x, mut y) = (10i32, 40i32);
        for (s, _) in series.iter().filter(|(s, _)| !s.name.is_empty()) {
            let c = colour(s.colour);
            if s.line {
                if s.dashed {
                    for k in 0..3 {
                        legend.draw(&PathElement::new(vec![(x + 8 * k, y), (x + 8 * k + 5, y)], c.stroke_width(2)))?;
                    }
                } else {
                    legend.draw(&PathElement::new(vec![(x, y), (x + 22, y)], c.stroke_width(2)))?;
                }
            }
            if s.marker > 0.0 {
                let r = s.marker.round().max(1.0) as i32;
                if s.hollow {
                    legend.draw(&Circle::new((x + 11, y), r, WHITE.filled()))?;
                    legend.draw(&Circle::new((x + 11, y), r, c.stroke_width(2)))?;
                } else {
                    legend.draw(&Circle::new((x + 11, y), r, c.filled()))?;
                }
            }
            let style = TextStyle::from((FAMILY, 13).into_font()).color(&BLACK).pos(Pos::new(HPos::Left, VPos::Center));
            legend.draw(&Text::new(legend_name(&s.name), (x + 28, y), style))?;
            y += 18;
        }
        y += 8;
        for n in &self.notes {
            let style = TextStyle::from((FAMILY, 13).into_font()).color(&RGBColor(0x33, 0x33, 0x33)).pos(Pos::new(HPos::Left, VPos::Center));
            legend.draw(&Text::new(n.clone(), (x, y), style))?;
            y += 15;
        }
        root.present()
    }

    /// The plot as a standalone SVG document.
    pub fn svg(&self) -> Result<String> {
        register_font()?;
        let mut s = String::new();
        {
            let root = SVGBackend::with_string(&mut s, self.size()).into_drawing_area();
            self.draw(&root).map_err(plot_err)?;
        }
        Ok(s)
    }

    /// The plot as PNG bytes (RGB, the same layout as [`Plot::svg`]).
    pub fn png(&self) -> Result<Vec<u8>> {
        register_font()?;
        let (w, h) = self.size();
        let mut rgb = vec![255u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
            self.draw(&root).map_err(plot_err)?;
        }
        let mut out = Vec::new();
        image::codecs::png::PngEncoder::new(&mut out)
            .write_image(&rgb, w, h, image::ExtendedColorType::Rgb8)
            .map_err(|e| Error::new(format!("plot PNG: {}", e)))?;
        Ok(out)
    }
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
        // Less than a decade shown: labels at 1-2-3-5, not just the decade.
        let t = Axis::new([6.0, 30.0].into_iter(), true).ticks();
        assert!(t.contains(&10.0) && t.contains(&20.0) && t.contains(&30.0), "{:?}", t);
        let a = Axis::new([0.0, 7.0].into_iter(), false);
        assert!(a.ticks().contains(&0.0) && a.ticks().contains(&6.0), "{:?}", a.ticks());
    }

    #[test]
    fn minor_ticks_fill_decades() {
        let a = Axis::new([1.0, 100.0].into_iter(), true);
        let m = a.minor_ticks();
        assert!(m.contains(&3.0) && m.contains(&40.0) && !m.contains(&10.0) && !m.contains(&2.0), "{:?}", m);
        assert!(Axis::categorical(3).minor_ticks().is_empty());
        assert_eq!(Axis::categorical(3).ticks(), vec![0.0, 1.0, 2.0]);
    }

    #[test]
    fn renders_svg_and_png_with_text() {
        let mut p = Plot::new("t", "x", "y");
        p.x_log = true;
        p.y_log = true;
        let mut s = Series::new("a <b>", 0);
        s.points = vec![(1.0, 1.0), (10.0, 100.0), (f64::NAN, 1.0), (-1.0, 2.0)];
        p.series.push(s);
        p.notes.push("slope 2.00".into());
        let svg = p.svg().unwrap();
        assert!(svg.contains("a &lt;b&gt;") && svg.contains("<polyline") && svg.contains("slope 2.00"), "{}", svg);
        // The log axis is labelled at the decades (plotters puts each text on its own line).
        assert!(svg.contains("\n10\n") && svg.contains("\n100\n"), "{}", svg);
        let png = p.png().unwrap();
        let im = image::load_from_memory(&png).unwrap().to_rgb8();
        assert_eq!((im.width(), im.height()), (640, 400));
        // The legend's glyphs are dark pixels right of its line (the font was found and drawn).
        let dark = (30..50).flat_map(|y| (640 - 190 + 38..640 - 190 + 80).map(move |x| (x, y))).filter(|&(x, y)| im.get_pixel(x, y)[0] < 128).count();
        assert!(dark > 5, "no legend text drawn ({} dark pixels)", dark);
        // The line is drawn in the first palette colour (#0072B2).
        assert!(im.pixels().any(|p| p.0 == [0x00, 0x72, 0xB2]));
    }
}
