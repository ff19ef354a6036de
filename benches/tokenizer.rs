//! Tokenizer and parser throughput on San Miguel's number-heavy text files
//! (`sanmiguel/geometry/hojas_*-geom.pbrt`, about 10 MB), reported in bytes/s.
//! Run: `cargo bench --bench tokenizer`.
//!
//! Each benchmark runs twice: in wall time (`wall/...`) and in this thread's CPU time
//! (`cpu/...`). On a shared, oversubscribed machine the CPU-time figure is the one that
//! says what the code costs; the wall-time one says what this run happened to get.

mod common;

use bicluster::diag::Diagnostics;
use common::{CpuTime, THREAD_CPU};
use criterion::measurement::Measurement;
use bicluster::parse::tokenizer::{classify_bare, Bare, TokenKind, Tokenizer};
use bicluster::parse::{parse_str, ParseOptions};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::hint::black_box;
use std::path::Path;
use std::sync::Arc;

fn hojas_text() -> String {
    let dir = bicluster::testdata::Pack::Scenes.dir().join("sanmiguel/geometry");
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .expect("sanmiguel geometry dir")
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy();
            n.starts_with("hojas_") && n.ends_with("-geom.pbrt")
        })
        .collect();
    names.sort();
    let mut text = String::new();
    for n in names {
        text += &std::fs::read_to_string(n).unwrap();
        text.push('\n');
    }
    text
}

fn bench_wall(c: &mut Criterion) {
    best_of_report();
    bench(c, "wall")
}

/// Best-of-N wall-time throughput: on a shared machine the fastest run is the one least
/// disturbed by other processes, so it is the steadiest estimate of what the code costs.
fn best_of_report() {
    let text = hojas_text();
    let file: Arc<str> = Arc::from("hojas.pbrt");
    let mb = text.len() as f64 / 1e6;
    let best = |f: &dyn Fn() -> usize| {
        (0..30)
            .map(|_| {
                let t = std::time::Instant::now();
                black_box(f());
                t.elapsed().as_secs_f64()
            })
            .fold(f64::INFINITY, f64::min)
    };
    let tok = best(&|| {
        let mut t = Tokenizer::new(black_box(&text), file.clone());
        let mut n = 0;
        while let Some(tok) = t.next_token().unwrap() {
            n += tok.text.len();
        }
        n
    });
    let num = best(&|| {
        let mut t = Tokenizer::new(black_box(&text), file.clone());
        let mut n = 0;
        loop {
            if let Some(v) = t.try_number() {
                n += (v != 0.0) as usize;
                continue;
            }
            let Some(tok) = t.next_token().unwrap() else { break };
            if tok.kind == TokenKind::Bare {
                if let Bare::Number(v) = classify_bare(&tok.text) {
                    n += (v != 0.0) as usize;
                }
            }
        }
        n
    });
    let parse = best(&|| {
        let mut d = Diagnostics::new(true);
        parse_str(black_box(&text), "hojas.pbrt", Path::new("."), &ParseOptions::default(), &mut d).unwrap().len()
    });
    // Whole main scenes through parse_file (reading, Includes, locations), best of 3.
    let scenes = bicluster::testdata::Pack::Scenes.dir();
    for main in ["sanmiguel/sanmiguel-staged.pbrt", "conference/conference.pbrt", "room/room-path.pbrt"] {
        let path = scenes.join(main);
        let mut n = 0;
        let secs = (0..3)
            .map(|_| {
                let t = std::time::Instant::now();
                let mut d = Diagnostics::new(true);
                n = bicluster::parse::parse_file(&path, &ParseOptions::default(), &mut d).unwrap().len();
                t.elapsed().as_secs_f64()
            })
            .fold(f64::INFINITY, f64::min);
        eprintln!("parse_file {}: {} directives in {:.1} ms", main, n, secs * 1e3);
    }
    eprintln!(
        "best of 30 on {:.1} MB: tokenize {:.0} MB/s, tokenize+numbers {:.0} MB/s, parse {:.0} MB/s",
        mb,
        mb / tok,
        mb / num,
        mb / parse
    );
}

fn bench_cpu(c: &mut Criterion<CpuTime>) {
    bench(c, "cpu")
}

fn bench<M: Measurement>(c: &mut Criterion<M>, clock: &str) {
    let text = hojas_text();
    let file: Arc<str> = Arc::from("hojas.pbrt");
    let mut g = c.benchmark_group(format!("{}/sanmiguel-hojas", clock));
    g.throughput(Throughput::Bytes(text.len() as u64));
    g.sample_size(20);

    // Token boundaries, string decoding and line tracking only.
    g.bench_function("tokenize", |b| {
        b.iter(|| {
            let mut t = Tokenizer::new(black_box(&text), file.clone());
            let mut n = 0usize;
            while let Some(tok) = t.next_token().unwrap() {
                n += tok.text.len();
            }
            n
        })
    });

    // Plus converting every number to f64: the tokenizer's real work.
    g.bench_function("tokenize+numbers", |b| {
        b.iter(|| {
            let mut t = Tokenizer::new(black_box(&text), file.clone());
            let mut sum = 0.0f64;
            loop {
                // As the parser reads number lists: the fast path first, tokens otherwise.
                if let Some(v) = t.try_number() {
                    sum += v;
                    continue;
                }
                let Some(tok) = t.next_token().unwrap() else { break };
                if tok.kind == TokenKind::Bare {
                    if let Bare::Number(v) = classify_bare(&tok.text) {
                        sum += v;
                    }
                }
            }
            sum
        })
    });

    // Whole directives with parameter lists and locations.
    g.bench_function("parse", |b| {
        b.iter(|| {
            let mut d = Diagnostics::new(true);
            parse_str(black_box(&text), "hojas.pbrt", Path::new("."), &ParseOptions::default(), &mut d).unwrap().len()
        })
    });
    g.finish();
}

criterion_group!(wall, bench_wall);
criterion_group! {
    name = cpu;
    config = Criterion::default().with_measurement(THREAD_CPU);
    targets = bench_cpu
}
criterion_main!(wall, cpu);
