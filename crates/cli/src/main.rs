//! `mochi`: the one binary of mochi (station, console, twin and tools).
fn main() {
    println!("mochi {}", env!("CARGO_PKG_VERSION"));
}
