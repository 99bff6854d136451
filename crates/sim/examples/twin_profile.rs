//! Runs 12 twin blimps flying `AutoBalloon` with the geometric camera for a number of
//! simulated seconds (first argument, default 30) after a 12 s boot: a steady workload for
//! profilers (`valgrind --tool=callgrind`, `perf`).
//!
//! `cargo build --profile bench -p mochi-sim --example twin_profile`
use mochi_proto::radio::Mode;
use mochi_sim::CameraKind;
use mochi_sim::scenario::{experiment_twin_with, start};

fn main() {
    let secs: u64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(30);
    let mut t = experiment_twin_with(1, 12, 8, CameraKind::Geometric);
    start(&mut t, Mode::AutoBalloon);
    t.step_until(t.now_us() + 5_000_000);
    let (t0, c0) = (std::time::Instant::now(), on_cpu_ns());
    t.step_until(t.now_us() + secs * 1_000_000);
    let el = t0.elapsed().as_secs_f64();
    let cpu = on_cpu_ns().zip(c0).map(|(b, a)| (b - a) as f64 * 1e-9);
    print!(
        "{secs} simulated s in {el:.3} s wall: real-time factor {:.0}×",
        secs as f64 / el
    );
    match cpu {
        Some(c) => println!("; {c:.3} s on CPU: {:.0}×", secs as f64 / c),
        None => println!(),
    }
}

/// This thread's time on the CPU, ns (Linux: `/proc/thread-self/schedstat`), which other
/// processes' load does not inflate the way it inflates wall-clock time.
fn on_cpu_ns() -> Option<u64> {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}
