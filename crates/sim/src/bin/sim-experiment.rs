//! `sim-experiment pickup|mapd [--seeds N] [--duration S] [--threads T] [--out DIR]
//! [--camera geometric|rendered] [--blimps 1,2] [--balloons 1,4] [--profile]`: the
//! paper's experiments on the twin without building the whole `mochi` binary (the same code
//! as `mochi sim experiment`). Writes `DIR/<kind>.csv` and `DIR/<kind>.svg`.

use mochi_sim::CameraKind;
use mochi_sim::experiment::{
    Kind, MAPD_CONFIGS, mapd_grid, pickup_grid, run_profiled_with_progress_bar,
    run_with_progress_bar, summary_table, write_outputs,
};
use std::process::ExitCode;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let kind = match args.first().map(String::as_str) {
        Some("pickup") => Kind::Pickup,
        Some("mapd") => Kind::Mapd,
        _ => {
            eprintln!(
                "usage: sim-experiment pickup|mapd [--seeds N] [--duration S] [--threads T] [--out DIR] [--camera geometric|rendered] [--blimps LIST] [--balloons LIST] [--profile]"
            );
            return ExitCode::from(2);
        }
    };
    let opt = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let num = |name: &str, default: f64| -> Result<f64, String> {
        opt(name).map_or(Ok(default), |v| {
            v.parse::<f64>().map_err(|e| format!("{name} {v}: {e}"))
        })
    };
    let parsed = (|| -> Result<(u64, f64, usize), String> {
        let seeds = num("--seeds", 3.0)? as u64;
        let default_duration = if kind == Kind::Pickup { 180.0 } else { 300.0 };
        Ok((
            seeds.max(1),
            num("--duration", default_duration)?,
            num("--threads", 0.0)? as usize,
        ))
    })();
    let (seeds, duration, threads) = match parsed {
        Ok(x) => x,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(2);
        }
    };
    let out = std::path::PathBuf::from(opt("--out").unwrap_or_else(|| ".".into()));
    let camera = match opt("--camera").map_or(Ok(CameraKind::Geometric), |v| v.parse()) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(2);
        }
    };
    let list = |name: &str, default: &[usize]| -> Result<Vec<usize>, String> {
        opt(name).map_or(Ok(default.to_vec()), |v| {
            v.split(',')
                .map(|x| {
                    x.trim()
                        .parse::<usize>()
                        .map_err(|e| format!("{name} {v}: {e}"))
                })
                .collect()
        })
    };
    let lists = list("--blimps", &[1, 2, 3, 4])
        .and_then(|b| list("--balloons", &[1, 2, 3, 4, 5, 6, 7, 8]).map(|n| (b, n)));
    let (blimps, balloons) = match lists {
        Ok(x) => x,
        Err(e) => {
            eprintln!("{e}");
            return ExitCode::from(2);
        }
    };
    let mut specs = match kind {
        Kind::Pickup => pickup_grid(&blimps, &balloons, seeds, 1, duration),
        Kind::Mapd => mapd_grid(&MAPD_CONFIGS, seeds, 1, duration),
    };
    for s in &mut specs {
        s.camera = camera;
    }
    let t = std::time::Instant::now();
    let (results, profile) = if args.iter().any(|a| a == "--profile") {
        let (r, p) = run_profiled_with_progress_bar(&specs, threads, kind.name());
        (r, Some(p))
    } else {
        (run_with_progress_bar(&specs, threads, kind.name()), None)
    };
    let sim_s: f64 = results.iter().map(|r| r.spec.duration_s).sum();
    match write_outputs(kind, &results, &out) {
        Ok(w) => {
            print!("{}", summary_table(kind, &w.cells));
            let wall = t.elapsed().as_secs_f64();
            println!(
                "{} runs, {sim_s:.0} s simulated in {wall:.1} s wall; wrote {} and {}",
                results.len(),
                w.csv.display(),
                w.figure.display()
            );
            if let Some(p) = profile {
                print!("where the time went ({camera} camera):\n{}", p.table());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("{e}");
            ExitCode::FAILURE
        }
    }
}
