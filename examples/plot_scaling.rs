//! Plots the CSV of `examples/bench/scaling.sh` (n,backend,ms_per_step,...) as ms per step
//! against N on log-log axes: `cargo run --release --example plot_scaling -- IN.csv OUT.png`
//! (blue: CPU engine, orange: GPU engine).

use motes::study::figure::{log_log, Series, PALETTE};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (input, output) = match args.as_slice() {
        [_, i, o] => (i.clone(), o.clone()),
        _ => {
            eprintln!("usage: plot_scaling IN.csv OUT.png");
            std::process::exit(1);
        }
    };
    let text = std::fs::read_to_string(&input).unwrap_or_else(|e| {
        eprintln!("{input}: {e}");
        std::process::exit(1)
    });
    let mut series: Vec<Series> = ["cpu", "gpu"]
        .iter()
        .enumerate()
        .map(|(k, _)| Series {
            color: PALETTE[k],
            points: Vec::new(),
        })
        .collect();
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let (Some(n), Some(ms)) = (
            f.first().and_then(|s| s.parse::<f64>().ok()),
            f.get(2).and_then(|s| s.parse::<f64>().ok()),
        ) else {
            continue;
        };
        let k = if f.get(1) == Some(&"gpu") { 1 } else { 0 };
        series[k].points.push((n, ms));
    }
    if let Err(e) = log_log(&series, std::path::Path::new(&output)) {
        eprintln!("{output}: {e}");
        std::process::exit(1);
    }
}
