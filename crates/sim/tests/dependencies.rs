//! The twin crate carries no plotting or terminal crates: the experiments' plots and
//! progress bars live in `mochi-experiments`. Checked on the resolved dependency tree
//! (`cargo tree -p mochi-sim`, the lock file only, no network).

#[test]
fn the_twin_depends_on_neither_plotters_nor_indicatif() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args([
            "tree",
            "-p",
            "mochi-sim",
            "-e",
            "normal,build",
            "--prefix",
            "none",
            "--offline",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let tree = String::from_utf8_lossy(&out.stdout);
    let names: Vec<&str> = tree.lines().filter_map(|l| l.split(' ').next()).collect();
    // Positive control: the tree is the twin's (its physics' maths is in it).
    assert!(names.contains(&"nalgebra"), "{tree}");
    for banned in ["plotters", "indicatif"] {
        assert!(
            !names.contains(&banned),
            "{banned} in mochi-sim's tree:\n{tree}"
        );
    }
}
