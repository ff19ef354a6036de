//! The reports of a suite's results: `report.html` (self-contained: images inlined as base64
//! PNG, plots as inline SVG, an A/B viewer with zoom) and `report.md` (the same tables, images
//! as files beside it, plots as PNG with their SVG), plus `plots/*.svg` and `plots/*.png`.
//!
//! Both are made from one list of [`Block`]s: the suite's analyses first (`[report]`:
//! speed-up table, scaling with fitted slopes, Pareto fronts with the fastest settings per
//! error target and, for two integrators, the speed-up at equal error read off the fronts,
//! equal-time against a path tracer), then every record, then the renders.

use super::plot::{Plot, Series};
use super::records::{Record, Results, RunInfo};
use super::run::fit_line;
use super::suite::Suite;
use crate::diag::{Error, Result};
use base64::Engine;
use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;

pub struct Table {
    pub headers: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl Table {
    fn new(headers: &[&str]) -> Table {
        Table { headers: headers.iter().map(|s| s.to_string()).collect(), rows: Vec::new() }
    }
}

pub struct Figure {
    pub caption: String,
    pub path: String,
}

pub struct Gallery {
    pub title: String,
    /// Renders (and the reference), all of one size: the A/B viewer's images.
    pub images: Vec<Figure>,
    pub heatmaps: Vec<Figure>,
}

pub enum Block {
    Heading(u8, String),
    Para(String),
    Table(Table),
    /// A plot: its file stem under plots/.
    Plot(String, Plot),
    Gallery(Gallery),
}

/// Seconds with three significant digits.
pub fn secs(x: f64) -> String {
    if !x.is_finite() {
        return "–".into();
    }
    if x >= 100.0 {
        format!("{:.0}", x)
    } else if x >= 10.0 {
        format!("{:.1}", x)
    } else if x >= 1.0 {
        format!("{:.2}", x)
    } else {
        format!("{:.3}", x)
    }
}

/// An error figure: 3 significant digits.
pub fn err(x: f64) -> String {
    if !x.is_finite() {
        return "–".into();
    }
    if x == 0.0 {
        return "0".into();
    }
    let d = (2 - x.abs().log10().floor() as i32).max(0) as usize;
    format!("{:.*}", d.min(8), x)
}

fn count(n: u64) -> String {
    if n >= 1_000_000 {
        format!("{:.2} M", n as f64 / 1e6)
    } else if n >= 10_000 {
        format!("{:.0} k", n as f64 / 1e3)
    } else {
        n.to_string()
    }
}

fn time_range(r: &Record) -> String {
    if r.repetitions > 1 {
        format!("{} [{}–{}]", secs(r.gather_median), secs(r.gather_min), secs(r.gather_max))
    } else {
        secs(r.gather_median)
    }
}

/// The median CPU time of the gathers ("–" for results from before it was measured).
fn cpu(r: &Record) -> String {
    if r.gather_cpu_median > 0.0 {
        secs(r.gather_cpu_median)
    } else {
        "–".into()
    }
}

fn rel_rmse(r: &Record) -> Option<f64> {
    r.error_vs_exact.as_ref().map(|e| e.rel_rmse)
}

fn opt(v: Option<f64>, f: fn(f64) -> String) -> String {
    v.map(f).unwrap_or_else(|| "–".into())
}

/// (scene, width, height, spp) of a record.
type Frame = (String, u32, u32, u32);

fn frame_of(r: &Record) -> Frame {
    (r.scene.clone(), r.width, r.height, r.spp)
}

/// Builds every block of the report.
pub fn blocks(suite: &Suite, res: &Results) -> Vec<Block> {
    let mut b = Vec::new();
    b.push(Block::Heading(1, format!("{}{}", suite.title, if res.quick { " (quick)" } else { "" })));
    if !suite.description.is_empty() {
        for p in suite.description.split("\n\n") {
            b.push(Block::Para(p.split_whitespace().collect::<Vec<_>>().join(" ")));
        }
    }
    let run = &res.run;
    b.push(Block::Para(format!(
        "Regenerate: `{}`. Run {} UTC, bicluster {} (commit {}), {} ({} cores, {} threads), load average {} at the start and {} at the end; {} records, this invocation {:.0} s.",
        run.command,
        run.started_utc,
        run.bicluster_version,
        commit_of(run),
        if run.cpu.is_empty() { "unknown CPU" } else { &run.cpu },
        run.cores,
        run.threads,
        run.load_average_start,
        run.load_average_end,
        res.records.len(),
        res.wall_seconds
    )));
    if !res.earlier_runs.is_empty() {
        let runs: Vec<String> = res
            .earlier_runs
            .iter()
            .map(|e| format!("{} UTC (commit {}, {:.0} s, {} records at its end)", e.run.started_utc, commit_of(&e.run), e.wall_seconds, e.records))
            .collect();
        b.push(Block::Para(format!(
            "Resumed: this invocation kept the finished records of earlier ones, run {}; only its new records were timed in it, so ratios across the two are between runs, not side by side.",
            runs.join("; ")
        )));
    }
    b.push(Block::Para(
        "Times: *setup* is `prepare` (VPLs and shading points), made once per group and shared by its contenders; *gather* is the \
         integrator's own step (for path/direct: the whole render), the median of the repetitions, run interleaved, with [min–max]; \
         *total* = setup + gather + finish (direct light, splat); *gather CPU* is the process's CPU time (all threads) over the gather, \
         steadier than wall time when other work shares the machine. *rel_rmse* is against the exact VPL sum on the same VPLs and points \
         (`errorpoints`, per-point relative error of the luminance of the gathered term); relMSE and FLIP are of the whole image \
         against the reference image."
            .into(),
    ));

    if let Some(sp) = &suite.report.speedup {
        speedup(&mut b, res, &sp.baseline, &sp.contender);
    }
    if suite.report.scaling {
        scaling(&mut b, res, suite);
    }
    if let Some(p) = &suite.report.pareto {
        pareto(&mut b, res, &p.targets);
    }
    if let Some(et) = &suite.report.equal_time {
        equal_time(&mut b, res, &et.vpl, &et.path);
    }
    all_records(&mut b, res);
    galleries(&mut b, res);
    b
}

fn speedup(b: &mut Vec<Block>, res: &Results, base: &str, cont: &str) {
    b.push(Block::Heading(2, format!("Speed-up of {} over {}", cont, base)));
    let mut t = Table::new(&[
        "scene",
        "pixels × spp",
        "shading points",
        "VPLs",
        &format!("{} gather s", base),
        &format!("{} gather s", cont),
        "speed-up (gather)",
        "speed-up (total)",
        &format!("{} gather CPU s", base),
        &format!("{} gather CPU s", cont),
        "speed-up (gather CPU)",
        &format!("{} rel_rmse", base),
        &format!("{} rel_rmse", cont),
    ]);
    let mut cats = Vec::new();
    let (mut sb, mut sc) = (Series::new(base, 0), Series::new(cont, 1));
    sb.line = false;
    sc.line = false;
    for r in res.records.iter().filter(|r| r.contender == base && r.matched.is_none()) {
        let Some(c) = res.records.iter().find(|c| c.contender == cont && frame_of(c) == frame_of(r) && c.matched.is_none()) else { continue };
        t.rows.push(vec![
            r.scene.clone(),
            format!("{}² × {}", r.width, r.spp).replace(&format!("{}²", r.width), &if r.width == r.height { format!("{}²", r.width) } else { format!("{}×{}", r.width, r.height) }),
            count(r.shading_points),
            count(r.vpls),
            time_range(r),
            time_range(c),
            format!("{:.2}", r.gather_median / c.gather_median),
            format!("{:.2}", r.total_seconds / c.total_seconds),
            cpu(r),
            cpu(c),
            if r.gather_cpu_median > 0.0 && c.gather_cpu_median > 0.0 { format!("{:.2}", r.gather_cpu_median / c.gather_cpu_median) } else { "–".into() },
            opt(rel_rmse(r), err),
            opt(rel_rmse(c), err),
        ]);
        let i = cats.len() as f64;
        cats.push((r.scene.clone(), if r.width == r.height { format!("{}²", r.width) } else { format!("{}×{}", r.width, r.height) }));
        // CPU seconds where measured (the machine is shared: wall times vary), else wall.
        let g = |x: &Record| if x.gather_cpu_median > 0.0 { x.gather_cpu_median } else { x.gather_median };
        sb.points.push((i, g(r)));
        sc.points.push((i, g(c)));
    }
    if t.rows.is_empty() {
        b.push(Block::Para("No scene has both contenders yet.".into()));
        return;
    }
    b.push(Block::Table(t));
    let mut p = Plot::new(format!("Gather time, {} and {}", base, cont), "scene", "gather CPU seconds (median)");
    p.y_log = true;
    // One scene (a scaling study): its frames are the categories; else scene names.
    let one_scene = cats.iter().all(|c| c.0 == cats[0].0);
    let one_frame_each = cats.iter().enumerate().all(|(i, c)| cats.iter().skip(i + 1).all(|d| d.0 != c.0));
    p.x_categories = Some(
        cats.into_iter()
            .map(|(sc, fr)| if one_scene { fr } else if one_frame_each { sc } else { format!("{} {}", sc, fr) })
            .collect(),
    );
    p.series = vec![sb, sc];
    b.push(Block::Plot("speedup".into(), p));
}

fn scaling(b: &mut Vec<Block>, res: &Results, suite: &Suite) {
    b.push(Block::Heading(2, "Time against shading points".into()));
    b.push(Block::Para(
        "Slopes are least-squares fits of log(gather seconds) against log(shading points) over every resolution and spp: \
         1 is linear in the number of points, below 1 sub-linear."
            .into(),
    ));
    let mut t = Table::new(&[
        "scene",
        "contender",
        "fitted slope",
        "fitted slope (CPU)",
        "shading points",
        "gather s (smallest – largest)",
        "rel_rmse (smallest – largest)",
    ]);
    for sc in &suite.scenes {
        let mut p = Plot::new(format!("{}: gather time against shading points", sc.name), "shading points", "gather seconds (median; dashed: CPU)");
        p.x_log = true;
        p.y_log = true;
        for (ci, c) in suite.contenders.iter().enumerate() {
            // Per-sample integrators have no shading points to scale with.
            let mut rs: Vec<&Record> =
                res.records.iter().filter(|r| r.scene == sc.name && r.contender == c.name && r.matched.is_none() && r.shading_points > 0).collect();
            if rs.is_empty() {
                continue;
            }
            rs.sort_by_key(|r| r.shading_points);
            let pts: Vec<(f64, f64)> = rs.iter().map(|r| ((r.shading_points.max(1) as f64).ln(), r.gather_median.max(1e-9).ln())).collect();
            let slope = fit_line(&pts).map(|(_, s)| s);
            let cpu_pts: Vec<(f64, f64)> =
                rs.iter().filter(|r| r.gather_cpu_median > 0.0).map(|r| ((r.shading_points.max(1) as f64).ln(), r.gather_cpu_median.ln())).collect();
            let cpu_slope = if cpu_pts.len() == rs.len() { fit_line(&cpu_pts).map(|(_, s)| s) } else { None };
            let (f, l) = (rs[0], rs[rs.len() - 1]);
            t.rows.push(vec![
                sc.name.clone(),
                c.name.clone(),
                slope.map_or("–".into(), |s| format!("{:.2}", s)),
                cpu_slope.map_or("–".into(), |s| format!("{:.2}", s)),
                format!("{} – {}", count(f.shading_points), count(l.shading_points)),
                format!("{} – {}", secs(f.gather_median), secs(l.gather_median)),
                format!("{} – {}", opt(rel_rmse(f), err), opt(rel_rmse(l), err)),
            ]);
            let mut s = Series::new(format!("{}{}", c.name, slope.map_or(String::new(), |s| format!(" (slope {:.2})", s))), ci);
            s.points = rs.iter().map(|r| (r.shading_points as f64, r.gather_median)).collect();
            p.series.push(s);
            if let Some(cs) = cpu_slope {
                let mut d = Series::new(format!("{} CPU (slope {:.2})", c.name, cs), ci);
                d.dashed = true;
                d.marker = 2.0;
                d.points = rs.iter().map(|r| (r.shading_points as f64, r.gather_cpu_median)).collect();
                p.series.push(d);
            }
            // The spread of the repetitions as hollow markers.
            if rs.iter().any(|r| r.repetitions > 1) {
                let mut e = Series::new("", ci);
                e.line = false;
                e.hollow = true;
                e.marker = 2.0;
                e.points = rs.iter().flat_map(|r| [(r.shading_points as f64, r.gather_min), (r.shading_points as f64, r.gather_max)]).collect();
                p.series.push(e);
            }
        }
        if !p.series.is_empty() {
            if p.series.iter().any(|s| s.hollow) {
                p.notes.push("hollow: min and max".into());
            }
            b.push(Block::Plot(format!("scaling-{}", sc.name), p));
        }
    }
    b.push(Block::Table(t));
}

/// The most frequent value (the first of equals), None when empty.
fn mode(v: impl Iterator<Item = u64>) -> Option<u64> {
    let mut counts: Vec<(u64, usize)> = Vec::new();
    for x in v {
        match counts.iter_mut().find(|c| c.0 == x) {
            Some(c) => c.1 += 1,
            None => counts.push((x, 1)),
        }
    }
    counts.iter().fold(None, |best: Option<(u64, usize)>, &c| if best.is_none_or(|b| c.1 > b.1) { Some(c) } else { best }).map(|c| c.0)
}

/// Indices of the Pareto front of (time, error): sorted by time, each with a lower error
/// than every faster point.
pub fn pareto_front(pts: &[(f64, f64)]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..pts.len()).filter(|&i| pts[i].0.is_finite() && pts[i].1.is_finite()).collect();
    idx.sort_by(|&a, &b| pts[a].0.total_cmp(&pts[b].0).then(pts[a].1.total_cmp(&pts[b].1)));
    let mut best = f64::INFINITY;
    let mut front = Vec::new();
    for i in idx {
        if pts[i].1 < best {
            best = pts[i].1;
            front.push(i);
        }
    }
    front
}

/// The time a Pareto front (points (time, error) in front order: time ascending, error
/// descending) needs for `error`: linear in log time against log error between the two
/// settings that bracket it, None outside the front's errors (no extrapolation).
pub fn time_at_error(front: &[(f64, f64)], error: f64) -> Option<f64> {
    if let Some(p) = front.iter().find(|p| p.1 == error) {
        return Some(p.0);
    }
    let w = front.windows(2).find(|w| w[0].1 > error && error > w[1].1)?;
    let ((t0, e0), (t1, e1)) = (w[0], w[1]);
    if !(e1 > 0.0 && t0 > 0.0) {
        return None;
    }
    let f = (e0 / error).ln() / (e0 / e1).ln();
    Some(t0 * (t1 / t0).powf(f))
}

/// One integrator's Pareto front: its (time, error) points and their settings' names.
type Front<'a> = (&'a [(f64, f64)], &'a [String]);

/// Rows of the equal-error table of one scene: every front point of each integrator that
/// lies within the other's errors, the other's time interpolated there (marked ≈), and the
/// speed-up of the second integrator over the first (the first is the baseline).
fn equal_error_rows(scene: &str, a: Front, b: Front) -> Vec<Vec<String>> {
    let mut rows: Vec<(f64, Vec<String>)> = Vec::new();
    for (mine, other, mine_is_a) in [(a, b, true), (b, a, false)] {
        for (&(t, e), name) in mine.0.iter().zip(mine.1) {
            let Some(t_other) = time_at_error(other.0, e) else { continue };
            let (ta, tb) = if mine_is_a { (t, t_other) } else { (t_other, t) };
            let cell = |x: f64, measured: bool| if measured { secs(x) } else { format!("≈ {}", secs(x)) };
            rows.push((e, vec![scene.into(), err(e), name.clone(), cell(ta, mine_is_a), cell(tb, !mine_is_a), format!("{:.2}×", ta / tb)]));
        }
    }
    rows.sort_by(|x, y| y.0.total_cmp(&x.0));
    rows.into_iter().map(|r| r.1).collect()
}

fn pareto(b: &mut Vec<Block>, res: &Results, targets: &[f64]) {
    b.push(Block::Heading(2, "Error against time".into()));
    b.push(Block::Para(
        "Every setting's rel_rmse against its CPU time (process CPU seconds of setup + gather + finish: the machine is shared, \
         and its wall times vary by 2× or more from run to run); lines join each integrator's Pareto front \
         (no other setting of that integrator is both faster and more accurate), hollow markers are dominated settings. \
         rel_rmse is against the exact sum over the same VPLs, so it measures the clustering error only: settings with fewer \
         VPLs are measured against their own (noisier) exact sum, which leaves out their larger VPL noise; so the table of \
         fastest settings considers only the scene's main VPL count (the one most settings use)."
            .into(),
    ));
    let mut scenes: Vec<String> = Vec::new();
    for r in &res.records {
        if !scenes.contains(&r.scene) {
            scenes.push(r.scene.clone());
        }
    }
    let mut t = Table::new(&["scene", "target rel_rmse", "integrator", "fastest setting", "CPU s", "gather CPU s", "rel_rmse"]);
    let mut fronts = Table::new(&["scene", "integrator", "setting", "CPU s", "rel_rmse"]);
    let mut equal: Option<Table> = None;
    for scene in &scenes {
        let rs: Vec<&Record> = res.records.iter().filter(|r| &r.scene == scene && r.error_vs_exact.is_some() && r.matched.is_none()).collect();
        let mut integrators: Vec<String> = Vec::new();
        for r in &rs {
            if !integrators.contains(&r.integrator) {
                integrators.push(r.integrator.clone());
            }
        }
        let mut p = Plot::new(format!("{}: rel_rmse against CPU time", scene), "CPU seconds (setup + gather + finish)", "rel_rmse vs exact VPL sum");
        p.x_log = true;
        p.y_log = true;
        let point = |r: &Record| (r.cpu_total(), rel_rmse(r).unwrap_or(f64::NAN));
        // One front per integrator and criterion (the thresholds, `error=E`) in the plot;
        // the tables below read each integrator's front over both, its better criterion.
        let mut families: Vec<(String, String)> = Vec::new();
        for r in &rs {
            let f = (r.integrator.clone(), criterion(&r.parameters).to_string());
            if !families.contains(&f) {
                families.push(f);
            }
        }
        let labelled = families.iter().any(|f| f.1 != criterion_default());
        for (ig, cr) in &families {
            // An integrator's colour; its error-bounded front dashed.
            let fi = integrators.iter().position(|x| x == ig).unwrap_or(0);
            let pts: Vec<(f64, f64)> = rs.iter().filter(|r| &r.integrator == ig && criterion(&r.parameters) == cr).map(|r| point(r)).collect();
            let front = pareto_front(&pts);
            let name = if labelled { format!("{} ({})", ig, cr) } else { ig.clone() };
            let mut s = Series::new(format!("{} front", name), fi);
            s.dashed = cr != criterion_default();
            s.points = front.iter().map(|&i| pts[i]).collect();
            p.series.push(s);
            let mut d = Series::new(format!("{} dominated", name), fi);
            d.line = false;
            d.hollow = true;
            d.points = (0..pts.len()).filter(|i| !front.contains(i)).map(|i| pts[i]).collect();
            p.series.push(d);
        }
        let mut curves: Vec<(Vec<(f64, f64)>, Vec<String>)> = Vec::new();
        for ig in integrators.iter() {
            let mine: Vec<&Record> = rs.iter().copied().filter(|r| &r.integrator == ig).collect();
            let pts: Vec<(f64, f64)> = mine.iter().map(|r| point(r)).collect();
            let front = pareto_front(&pts);
            for &i in &front {
                fronts.rows.push(vec![scene.clone(), ig.clone(), mine[i].contender.clone(), secs(mine[i].cpu_total()), err(pts[i].1)]);
            }
            curves.push((front.iter().map(|&i| pts[i]).collect(), front.iter().map(|&i| mine[i].contender.clone()).collect()));
            let main_vpls = mode(mine.iter().map(|r| r.vpls));
            for &target in targets {
                let pct = percent(target);
                let best = mine.iter().filter(|r| Some(r.vpls) == main_vpls && rel_rmse(r).is_some_and(|e| e <= target)).min_by(|a, b| a.cpu_total().total_cmp(&b.cpu_total()));
                t.rows.push(match best {
                    Some(r) => vec![
                        scene.clone(),
                        pct.clone(),
                        ig.clone(),
                        r.contender.clone(),
                        secs(r.cpu_total()),
                        secs(r.gather_cpu_median),
                        opt(rel_rmse(r), err),
                    ],
                    None => vec![scene.clone(), pct, ig.clone(), "none reaches it".into(), "–".into(), "–".into(), "–".into()],
                });
            }
        }
        b.push(Block::Plot(format!("pareto-{}", scene), p));
        if let [(fa, na), (fb, nb)] = &curves[..] {
            let (a, bb) = (&integrators[0], &integrators[1]);
            let tab = equal.get_or_insert_with(|| Table::new(&["scene", "rel_rmse", "measured setting", &format!("{} CPU s", a), &format!("{} CPU s", bb), &format!("speed-up of {}", bb)]));
            tab.rows.extend(equal_error_rows(scene, (fa, na), (fb, nb)));
        }
    }
    b.push(Block::Heading(3, "Fastest setting reaching each error".into()));
    b.push(Block::Table(t));
    b.push(Block::Heading(3, "Pareto fronts".into()));
    b.push(Block::Table(fronts));
    if let Some(tab) = equal {
        b.push(Block::Heading(3, "At equal error".into()));
        b.push(Block::Para(
            "Where a scene has two integrators: at the error of each setting on one front, the other integrator's time read off \
             its own front (≈: linear in log time against log error between the two settings that bracket that error; none \
             outside its range), and the second integrator's speed-up over the first at that error."
                .into(),
        ));
        b.push(Block::Table(tab));
    }
}

/// Which refinement criterion a record's cut used: `error=E` (issue 37) where its
/// parameters set one (0 included: the exact cut), else the paper's solid-angle thresholds.
fn criterion(parameters: &[String]) -> &'static str {
    let error = parameters.iter().rev().find_map(|p| p.strip_prefix("error=")).and_then(|v| v.trim().parse::<f64>().ok());
    if error.is_some_and(|e| e >= 0.0) { "error" } else { criterion_default() }
}

fn criterion_default() -> &'static str {
    "thresholds"
}

/// The commit a run was built from, "unknown" outside a git checkout.
fn commit_of(run: &RunInfo) -> &str {
    if run.git_commit.is_empty() { "unknown" } else { &run.git_commit }
}

/// A target error as a percentage, rounded to 0.01% (0.07 × 100 is 7.000000000000001).
fn percent(x: f64) -> String {
    format!("{}%", (x * 1e4).round() / 100.0)
}

fn equal_time(b: &mut Vec<Block>, res: &Results, vpl: &str, path: &str) {
    b.push(Block::Heading(2, format!("{} against {} at equal time", vpl, path)));
    b.push(Block::Para(format!(
        "Errors are against the scene's reference image (pbrt-v3's path tracer at maxdepth 2). The path tracer's spp ladder gives \
         relMSE against CPU time (process CPU seconds; setup + gather + finish for {vpl}); a least-squares line through log relMSE against log time (slope about −1 for an unbiased estimator) \
         gives the time {path} needs to reach {vpl}'s relMSE. \"{path} at equal time\" is a render whose spp was chosen to take \
         {vpl}'s CPU time. A positive or negative mean difference of {vpl} that stays as the path tracer converges is the \
         VPL method's bias (its heatmap shows where)."
    )));
    let mut t = Table::new(&[
        "scene",
        &format!("{} CPU s", vpl),
        &format!("{} relMSE", vpl),
        &format!("{} FLIP", vpl),
        &format!("{} mean diff", vpl),
        &format!("{} equal-time spp", path),
        &format!("{} CPU s", path),
        &format!("{} relMSE", path),
        &format!("{} FLIP", path),
        &format!("{} CPU s to {}'s relMSE", path, vpl),
        &format!("ratio ({} / {})", path, vpl),
    ]);
    let mut scenes: Vec<Frame> = Vec::new();
    for r in res.records.iter().filter(|r| r.contender == vpl && r.image_error.is_some()) {
        scenes.push(frame_of(r));
    }
    for f in &scenes {
        let Some(v) = res.records.iter().find(|r| r.contender == vpl && &frame_of(r) == f) else { continue };
        let ve = v.image_error.as_ref().expect("filtered");
        let ladder: Vec<&Record> =
            res.records.iter().filter(|r| r.contender == path && r.scene == f.0 && (r.width, r.height) == (f.1, f.2) && r.matched.is_none() && r.image_error.is_some()).collect();
        let matched = res.records.iter().find(|r| r.scene == f.0 && (r.width, r.height) == (f.1, f.2) && r.matched.as_deref().is_some_and(|m| m.starts_with(&format!("{} {} spp", vpl, f.3))));
        let lp: Vec<(f64, f64)> = ladder.iter().map(|r| (r.cpu_total().max(1e-9).ln(), r.image_error.as_ref().map_or(f64::NAN, |e| e.relmse.max(1e-30).ln()))).collect();
        let fit = fit_line(&lp);
        let t_reach = fit.filter(|(_, s)| *s < 0.0).map(|(a, s)| ((ve.relmse.max(1e-30).ln() - a) / s).exp());
        let me = matched.and_then(|m| m.image_error.as_ref());
        t.rows.push(vec![
            format!("{} {}×{}", f.0, f.1, f.2),
            secs(v.cpu_total()),
            err(ve.relmse),
            err(ve.flip),
            format!("{:+.2}%", 100.0 * ve.rel_mean_diff),
            matched.map_or("–".into(), |m| m.spp.to_string()),
            matched.map_or("–".into(), |m| secs(m.cpu_total())),
            opt(me.map(|e| e.relmse), err),
            opt(me.map(|e| e.flip), err),
            opt(t_reach, secs),
            opt(t_reach.map(|x| x / v.cpu_total()), |x| format!("{}×", err(x))),
        ]);
        for (metric, label) in [("relmse", "relMSE"), ("flip", "FLIP")] {
            let val = |e: &super::records::ImageError| if metric == "relmse" { e.relmse } else { e.flip };
            let mut p = Plot::new(format!("{}, {} {} spp: {} against CPU time", f.0, vpl, f.3, label), "CPU seconds", format!("{} vs reference", label));
            p.x_log = true;
            p.y_log = true;
            let mut s = Series::new(format!("{} spp ladder", path), 0);
            let mut lad = ladder.clone();
            lad.sort_by(|a, b| a.cpu_total().total_cmp(&b.cpu_total()));
            s.points = lad.iter().map(|r| (r.cpu_total(), val(r.image_error.as_ref().expect("filtered")))).collect();
            p.series.push(s);
            if metric == "relmse" {
                if let (Some((a, sl)), Some(first), Some(last)) = (fit, lad.first(), lad.last()) {
                    let mut fl = Series::new(format!("fit, slope {:.2}", sl), 0);
                    fl.dashed = true;
                    fl.marker = 0.0;
                    let (t0, t1) = (first.cpu_total().min(v.cpu_total()), last.cpu_total().max(t_reach.unwrap_or(0.0)).max(v.cpu_total()));
                    fl.points = [t0, t1].iter().map(|&x| (x, (a + sl * x.ln()).exp())).collect();
                    p.series.push(fl);
                }
            }
            let mut vs = Series::new(vpl, 1);
            vs.line = false;
            vs.marker = 5.0;
            vs.points = vec![(v.cpu_total(), val(ve))];
            p.series.push(vs);
            if let Some((m, e)) = matched.zip(me) {
                let mut ms = Series::new(format!("{} at equal time", path), 2);
                ms.line = false;
                ms.marker = 5.0;
                ms.points = vec![(m.cpu_total(), val(e))];
                p.series.push(ms);
            }
            // One plot per frame: the contender's spp is in the name, else a second spp's plot would
            // overwrite the first's file.
            b.push(Block::Plot(format!("equal-time-{}-{}x{}-{}spp-{}", f.0, f.1, f.2, f.3, metric), p));
        }
    }
    b.push(Block::Table(t));
    // The ladder itself.
    let mut l = Table::new(&["scene", "contender", "spp", "CPU s", "relMSE", "FLIP", "mean diff"]);
    for r in res.records.iter().filter(|r| r.image_error.is_some() && (r.contender == path || r.contender == vpl || r.matched.is_some())) {
        let e = r.image_error.as_ref().expect("filtered");
        let name = match &r.matched {
            Some(m) => format!("{} (equal time to {})", r.contender, m),
            None => r.contender.clone(),
        };
        l.rows.push(vec![r.scene.clone(), name, r.spp.to_string(), secs(r.cpu_total()), err(e.relmse), err(e.flip), format!("{:+.2}%", 100.0 * e.rel_mean_diff)]);
    }
    b.push(Block::Heading(3, "Every render against the reference".into()));
    b.push(Block::Table(l));
}

fn all_records(b: &mut Vec<Block>, res: &Results) {
    b.push(Block::Heading(2, "All results".into()));
    let any_image = res.records.iter().any(|r| r.image_error.is_some());
    let mut h = vec!["scene", "pixels × spp", "contender", "shading points", "VPLs", "setup s", "gather s", "gather CPU s", "total s", "total CPU s", "rel_rmse", "max_rel", "outgoing rel_rmse / mean_rel / max_rel"];
    if any_image {
        h.extend(["relMSE", "FLIP"]);
    }
    let mut t = Table::new(&h);
    for r in &res.records {
        let name = match &r.matched {
            Some(m) => format!("{} (equal time to {})", r.contender, m),
            None => r.contender.clone(),
        };
        let mut row = vec![
            r.scene.clone(),
            format!("{}×{} × {}", r.width, r.height, r.spp),
            name,
            if r.shading_points > 0 { count(r.shading_points) } else { "–".into() },
            if r.vpls > 0 { count(r.vpls) } else { "–".into() },
            secs(r.setup_seconds),
            time_range(r),
            cpu(r),
            secs(r.total_seconds),
            secs(r.cpu_total()),
            opt(rel_rmse(r), err),
            opt(r.error_vs_exact.as_ref().map(|e| e.max_rel), err),
            r.error_vs_exact.as_ref().and_then(|e| e.outgoing).map_or("–".into(), |o| format!("{} / {:+.4} / {}", err(o.rel_rmse), o.mean_rel, err(o.max_rel))),
        ];
        if any_image {
            row.push(opt(r.image_error.as_ref().map(|e| e.relmse), err));
            row.push(opt(r.image_error.as_ref().map(|e| e.flip), err));
        }
        t.rows.push(row);
    }
    b.push(Block::Table(t));
}

fn galleries(b: &mut Vec<Block>, res: &Results) {
    let mut by: BTreeMap<(usize, Frame), Vec<&Record>> = BTreeMap::new();
    let mut order: Vec<Frame> = Vec::new();
    for r in res.records.iter().filter(|r| r.render_png.is_some()) {
        let f = frame_of(r);
        let f = if r.matched.is_some() {
            // Equal-time renders join the frame of what they match.
            let m = r.matched.as_deref().unwrap_or_default();
            let spp = m.rsplit(" spp").nth(1).and_then(|s| s.rsplit(' ').next()).and_then(|s| s.parse().ok()).unwrap_or(r.spp);
            (r.scene.clone(), r.width, r.height, spp)
        } else {
            f
        };
        if !order.contains(&f) {
            order.push(f.clone());
        }
        let i = order.iter().position(|o| o == &f).expect("pushed");
        by.entry((i, f)).or_default().push(r);
    }
    if by.is_empty() {
        return;
    }
    b.push(Block::Heading(2, "Renders".into()));
    for ((_, f), rs) in by {
        let mut g = Gallery { title: format!("{} {}×{}, {} spp", f.0, f.1, f.2, f.3), images: Vec::new(), heatmaps: Vec::new() };
        if let Some(r) = rs.iter().find(|r| r.reference_png.is_some()) {
            let what = r.image_error.as_ref().map_or("reference".to_string(), |e| format!("reference ({})", e.reference));
            g.images.push(Figure { caption: what, path: r.reference_png.clone().expect("found") });
        }
        for r in &rs {
            let mut cap = format!("{}: {} s", r.contender, secs(r.cpu_total()));
            if r.matched.is_some() {
                cap = format!("{} {} spp (equal time): {} s", r.contender, r.spp, secs(r.cpu_total()));
            } else if r.spp != f.3 {
                cap = format!("{} {} spp: {} s", r.contender, r.spp, secs(r.cpu_total()));
            }
            if let Some(e) = rel_rmse(r) {
                cap += &format!(", rel_rmse {}", err(e));
            }
            if let Some(e) = &r.image_error {
                cap += &format!(", relMSE {}, FLIP {}", err(e.relmse), err(e.flip));
            }
            g.images.push(Figure { caption: cap, path: r.render_png.clone().expect("filtered") });
            if let (Some(h), Some(a)) = (&r.heatmap_png, &r.heatmap_against) {
                g.heatmaps.push(Figure { caption: format!("FLIP: {} vs {}", r.contender, a), path: h.clone() });
            }
        }
        b.push(Block::Gallery(g));
    }
}

fn md_escape(s: &str) -> String {
    s.replace('|', "\\|")
}

fn markdown(blocks: &[Block]) -> String {
    let mut s = String::new();
    for bl in blocks {
        match bl {
            Block::Heading(l, t) => {
                let _ = writeln!(s, "{} {}\n", "#".repeat(*l as usize), t);
            }
            Block::Para(p) => {
                let _ = writeln!(s, "{}\n", p);
            }
            Block::Table(t) => {
                let _ = writeln!(s, "| {} |", t.headers.iter().map(|h| md_escape(h)).collect::<Vec<_>>().join(" | "));
                let _ = writeln!(s, "|{}|", t.headers.iter().map(|_| "---").collect::<Vec<_>>().join("|"));
                for r in &t.rows {
                    let _ = writeln!(s, "| {} |", r.iter().map(|c| md_escape(c)).collect::<Vec<_>>().join(" | "));
                }
                s += "\n";
            }
            Block::Plot(name, p) => {
                let _ = writeln!(s, "![{}](plots/{}.png)\n\n([SVG](plots/{}.svg))\n", p.title, name, name);
            }
            Block::Gallery(g) => {
                let _ = writeln!(s, "### {}\n", g.title);
                for row in [&g.images, &g.heatmaps] {
                    if row.is_empty() {
                        continue;
                    }
                    let _ = writeln!(s, "| {} |", row.iter().map(|f| md_escape(&f.caption)).collect::<Vec<_>>().join(" | "));
                    let _ = writeln!(s, "|{}|", row.iter().map(|_| "---").collect::<Vec<_>>().join("|"));
                    let _ = writeln!(s, "| {} |\n", row.iter().map(|f| format!("![]({})", f.path)).collect::<Vec<_>>().join(" | "));
                }
            }
        }
    }
    s
}

fn html_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// `code` spans of the Markdown text as HTML.
fn inline(s: &str) -> String {
    let e = html_escape(s);
    let mut out = String::new();
    for (i, part) in e.split('`').enumerate() {
        if i % 2 == 1 {
            let _ = write!(out, "<code>{}</code>", part);
        } else {
            let mut p = part.to_string();
            while let (Some(a), true) = (p.find('*'), p.matches('*').count() >= 2) {
                let Some(bpos) = p[a + 1..].find('*') else { break };
                let inner = p[a + 1..a + 1 + bpos].to_string();
                p = format!("{}<em>{}</em>{}", &p[..a], inner, &p[a + 2 + bpos..]);
            }
            out += &p;
        }
    }
    out
}

const CSS: &str = r#"
body{font-family:-apple-system,"Segoe UI",Helvetica,Arial,sans-serif;margin:24px auto;max-width:1340px;color:#222;padding:0 16px}
h1{font-size:26px}h2{margin-top:34px;border-bottom:1px solid #ddd;padding-bottom:4px}
table{border-collapse:collapse;margin:10px 0 18px;font-size:13px;display:block;overflow-x:auto;max-width:100%}
th,td{border:1px solid #ccc;padding:3px 8px;text-align:right;white-space:nowrap}
th{background:#f2f2f2}td:first-child,th:first-child{text-align:left}
tr:nth-child(even) td{background:#fafafa}
.plot{margin:8px 0}.plot svg{max-width:100%;height:auto}
.gallery{border:1px solid #ddd;padding:10px;margin:14px 0;border-radius:6px}
.thumbs{display:flex;flex-wrap:wrap;gap:10px}
figure{margin:0;max-width:260px}figure img{width:256px;image-rendering:pixelated;border:1px solid #aaa;display:block}
figcaption{font-size:12px;color:#444;margin-top:3px;white-space:normal}
.viewer{margin-top:10px}.viewer .stage{overflow:auto;max-height:720px;border:1px solid #aaa;background:#333;margin-top:6px}
.viewer .stage img{image-rendering:pixelated;display:block;cursor:pointer}
.viewer .which{font-weight:bold;margin-left:10px}
code{background:#f3f3f3;padding:1px 4px;border-radius:3px}
"#;

const JS: &str = r#"
document.querySelectorAll('.viewer').forEach(function(v){
  var ids=v.dataset.ids.split(','), names=v.dataset.names.split('|');
  var sa=v.querySelector('.sa'), sb=v.querySelector('.sb'), img=v.querySelector('.view'), z=v.querySelector('.zoom'), lab=v.querySelector('.which');
  names.forEach(function(n,i){sa.add(new Option(n,i)); sb.add(new Option(n,i));});
  sb.selectedIndex=Math.min(1,names.length-1);
  var showB=false, fitted=false;
  // The first image sets a zoom that shows it about 512 pixels wide (renders may be tiny).
  function size(){ if(!img.naturalWidth) return; if(!fitted){ fitted=true; z.value=Math.max(1,Math.min(16,Math.round(512/img.naturalWidth))); lab.textContent=lab.textContent.replace(/zoom [0-9]+x/,'zoom '+z.value+'x'); } img.style.width=(img.naturalWidth*z.value)+'px'; }
  function upd(){ var i=showB?sb.value:sa.value; img.src=document.getElementById(ids[i]).src; lab.textContent=(showB?'B: ':'A: ')+names[i]+'  (zoom '+z.value+'x)'; size(); }
  img.onload=size;
  v.querySelector('.flip').onclick=function(){showB=!showB;upd();};
  img.onclick=function(){showB=!showB;upd();};
  sa.onchange=upd; sb.onchange=upd; z.oninput=upd; upd();
});
"#;

fn html(blocks: &[Block], out: &Path, svgs: &BTreeMap<String, String>) -> Result<String> {
    let mut s = String::from("<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\">");
    let title = blocks.iter().find_map(|b| if let Block::Heading(1, t) = b { Some(t.clone()) } else { None }).unwrap_or_default();
    let _ = writeln!(s, "<title>{}</title><style>{}</style></head><body>", html_escape(&title), CSS);
    let mut gid = 0;
    let data = |p: &str| -> Result<String> {
        let bytes = std::fs::read(out.join(p)).map_err(|e| Error::new(format!("{}: {}", out.join(p).display(), e)))?;
        Ok(format!("data:image/png;base64,{}", base64::engine::general_purpose::STANDARD.encode(bytes)))
    };
    for bl in blocks {
        match bl {
            Block::Heading(l, t) => {
                let _ = writeln!(s, "<h{l}>{}</h{l}>", html_escape(t));
            }
            Block::Para(p) => {
                let _ = writeln!(s, "<p>{}</p>", inline(p));
            }
            Block::Table(t) => {
                s += "<table><tr>";
                for h in &t.headers {
                    let _ = write!(s, "<th>{}</th>", html_escape(h));
                }
                s += "</tr>\n";
                for r in &t.rows {
                    s += "<tr>";
                    for c in r {
                        let _ = write!(s, "<td>{}</td>", html_escape(c));
                    }
                    s += "</tr>\n";
                }
                s += "</table>\n";
            }
            Block::Plot(name, _) => {
                let svg = svgs.get(name).cloned().unwrap_or_default();
                // plotters' SVG has no ids, so several can share one page.
                let _ = writeln!(s, "<div class=\"plot\">{}</div>", svg);
            }
            Block::Gallery(g) => {
                gid += 1;
                let _ = writeln!(s, "<div class=\"gallery\"><h3>{}</h3><div class=\"thumbs\">", html_escape(&g.title));
                let mut ids = Vec::new();
                for (i, f) in g.images.iter().enumerate() {
                    let id = format!("g{}-{}", gid, i);
                    let _ = writeln!(s, "<figure><img id=\"{}\" src=\"{}\" alt=\"{}\"><figcaption>{}</figcaption></figure>", id, data(&f.path)?, html_escape(&f.caption), html_escape(&f.caption));
                    ids.push(id);
                }
                s += "</div>";
                if !g.heatmaps.is_empty() {
                    s += "<div class=\"thumbs\" style=\"margin-top:8px\">";
                    for f in &g.heatmaps {
                        let _ = writeln!(s, "<figure><img src=\"{}\" alt=\"{}\"><figcaption>{}</figcaption></figure>", data(&f.path)?, html_escape(&f.caption), html_escape(&f.caption));
                    }
                    s += "</div>";
                }
                if g.images.len() > 1 {
                    let names: Vec<String> = g.images.iter().map(|f| html_escape(f.caption.split(':').next().unwrap_or("").replace('|', "/").trim())).collect();
                    let _ = writeln!(
                        s,
                        "<div class=\"viewer\" data-ids=\"{}\" data-names=\"{}\">A <select class=\"sa\"></select> B <select class=\"sb\"></select> \
                         <button class=\"flip\">A/B</button> (or click the image) zoom <input class=\"zoom\" type=\"range\" min=\"1\" max=\"16\" value=\"2\">\
                         <span class=\"which\"></span><div class=\"stage\"><img class=\"view\" alt=\"viewer\"></div></div>",
                        ids.join(","),
                        names.join("|")
                    );
                }
                s += "</div>\n";
            }
        }
    }
    let _ = writeln!(s, "<script>{}</script></body></html>", JS);
    Ok(s)
}

/// Writes report.md, report.html and the plots into `out` (beside results.json).
pub fn write(suite: &Suite, res: &Results, out: &Path) -> Result<()> {
    let io = |p: &Path, e: std::io::Error| Error::new(format!("{}: {}", p.display(), e));
    let blocks = blocks(suite, res);
    let plots = out.join("plots");
    let _ = std::fs::remove_dir_all(&plots);
    std::fs::create_dir_all(&plots).map_err(|e| io(&plots, e))?;
    let mut svgs = BTreeMap::new();
    for bl in &blocks {
        if let Block::Plot(name, p) = bl {
            let svg = p.svg()?;
            let sp = plots.join(format!("{}.svg", name));
            crate::outfile::write_bytes(&sp, svg.as_bytes())?;
            let pp = plots.join(format!("{}.png", name));
            crate::outfile::write_bytes(&pp, &p.png()?)?;
            svgs.insert(name.clone(), svg);
        }
    }
    let md = out.join("report.md");
    crate::outfile::write_bytes(&md, markdown(&blocks).as_bytes())?;
    let h = out.join("report.html");
    crate::outfile::write_bytes(&h, html(&blocks, out, &svgs)?.as_bytes())?;
    // Images no record refers to any more (an earlier run's) are removed.
    let keep: Vec<String> =
        res.records.iter().flat_map(|r| [r.render_png.clone(), r.heatmap_png.clone(), r.reference_png.clone()]).flatten().collect();
    if let Ok(rd) = std::fs::read_dir(out.join("img")) {
        for e in rd.flatten() {
            let rel = format!("img/{}", e.file_name().to_string_lossy());
            if !keep.contains(&rel) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pareto_fronts() {
        let pts = [(1.0, 0.5), (2.0, 0.6), (3.0, 0.1), (0.5, 0.9), (4.0, 0.1)];
        assert_eq!(pareto_front(&pts), vec![3, 0, 2]);
        assert!(pareto_front(&[]).is_empty());
        // The criterion of a record's cut: the last `error=` wins; 0 is the exact error cut.
        let p = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(criterion(&p(&["nvpls=1000", "epsl=0.02"])), "thresholds");
        assert_eq!(criterion(&p(&["error=0.02"])), "error");
        assert_eq!(criterion(&p(&["error=0"])), "error");
        assert_eq!(criterion(&p(&["error=0.02", "error=none"])), "thresholds");
        assert_eq!(mode([5u64, 7, 7, 5, 7].into_iter()), Some(7));
        assert_eq!(mode([5u64, 7].into_iter()), Some(5));
        assert_eq!(mode(std::iter::empty()), None);
        // Targets print as written in the suite, not as their binary products.
        assert_eq!([0.07, 0.025, 0.01, 0.5].map(percent), ["7%", "2.5%", "1%", "50%"]);
    }

    #[test]
    fn time_at_equal_error() {
        // A front with time ∝ error^-2: the interpolation is exact in log-log.
        let front: Vec<(f64, f64)> = [0.1, 0.05, 0.02].iter().map(|&e: &f64| (1.0 / (e * e), e)).collect();
        for e in [0.1, 0.08, 0.05, 0.03, 0.02] {
            let t = time_at_error(&front, e).unwrap();
            assert!((t * e * e - 1.0).abs() < 1e-9, "{} {}", e, t);
        }
        // No extrapolation past either end, nor on an empty or one-point front.
        assert_eq!(time_at_error(&front, 0.2), None);
        assert_eq!(time_at_error(&front, 0.01), None);
        assert_eq!(time_at_error(&[], 0.05), None);
        assert_eq!(time_at_error(&[(3.0, 0.05)], 0.05), Some(3.0));
        // Each integrator's points inside the other's range, the interpolated side marked.
        let names = |n: &str, k: usize| (0..k).map(|i| format!("{} {}", n, i)).collect::<Vec<_>>();
        let (na, nb) = (names("a", 2), names("b", 2));
        let rows = equal_error_rows("s", (&[(10.0, 0.04), (40.0, 0.02)], &na), (&[(2.0, 0.05), (5.0, 0.03)], &nb));
        assert_eq!(rows.len(), 2, "{:?}", rows);
        assert_eq!(rows[0][2], "a 0");
        assert_eq!((rows[0][4].starts_with('≈'), rows[1][3].starts_with('≈')), (true, true));
        assert_eq!(rows[1][2], "b 1");
        // b at 0.03 against a's 10 s at 0.04 and 40 s at 0.02: a needs 10 · 4^0.415 = 17.8 s.
        assert_eq!(rows[1][5], "3.56×");
    }

    #[test]
    fn formats() {
        assert_eq!(secs(123.4), "123");
        assert_eq!(secs(1.234), "1.23");
        assert_eq!(secs(0.01234), "0.012");
        assert_eq!(err(0.012345), "0.0123");
        assert_eq!(err(1.5), "1.50");
        assert_eq!(inline("a `b<c` *d*"), "a <code>b&lt;c</code> <em>d</em>");
    }
}
