//! Passes esp-hal's linker script (a firmware folder's own `.cargo/config.toml` is not read
//! when building from the workspace root, so the argument lives here).
fn main() {
    println!("cargo:rustc-link-arg=-Tlinkall.x");
}
