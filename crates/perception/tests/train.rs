//! Colour training end to end on a synthesised sample set, and its error reporting.
#![allow(clippy::unwrap_used)]
use std::path::Path;

use mochi_perception::config::ColorSet;
use mochi_perception::synth::{self, Image, Rng};
use mochi_perception::train::{self, TrainError, TrainOptions};
use mochi_perception::{BalloonDetector, BalloonParams};
use mochi_proto::DetectionKind;

#[test]
fn training_on_a_synthesised_sample_set_works_end_to_end() {
    let dir = tempfile::tempdir().unwrap();
    let labels = synth::write_sample_set(&dir.path().join("set"), 12, 42).unwrap();
    let out = dir.path().join("colors");
    let (path, set, report) =
        train::train_to_dir(&labels, "red", &out, &TrainOptions::default()).unwrap();
    assert_eq!(path, out.join("red.toml"));
    assert_eq!(report.train_images, 9);
    assert_eq!(report.test_images, 3);
    let r = &report.families[0];
    assert_eq!(r.name, "red");
    assert!(r.train_cells > 50, "{report}");
    assert!(r.test_positives > 10 && r.test_negatives > 500, "{report}");
    assert!(r.hit_rate.unwrap() > 0.8, "{report}");
    assert!(r.false_positive_rate.unwrap() < 0.03, "{report}");
    // The report prints a table with the figures.
    let text = report.to_string();
    assert!(text.contains("hit rate") && text.contains("red"));

    // The written file round-trips and drives the detector on a new scene.
    let loaded = ColorSet::load(&path).unwrap();
    assert_eq!(loaded, set);
    let fam = loaded.family("red").unwrap();
    let mut rng = Rng::new(777);
    let (img, (cx, cy, r)) = synth::balloon_scene(&mut rng, 240, 160);
    let mut det = BalloonDetector::new(BalloonParams::default(), &[fam]).unwrap();
    det.detect(&img.frame()).unwrap();
    let d = det.detect(&img.frame()).unwrap().detection;
    assert_eq!(d.kind, DetectionKind::Balloon);
    assert!(((d.cx - cx).powi(2) + (d.cy - cy).powi(2)).sqrt() < 0.5 * r + 6.0);
}

fn write(path: &Path, text: &str) {
    std::fs::write(path, text).unwrap();
}

fn one_image(dir: &Path) {
    let mut img = Image::new(240, 160, [20, 20, 20]);
    synth::draw_disc(&mut img, 60.0, 60.0, 30.0, synth::BALLOON_RED);
    img.save_png(&dir.join("a.png")).unwrap();
}

#[test]
fn unreadable_images_and_bad_labels_give_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let opts = TrainOptions::default();
    let labels = d.join("labels.toml");

    let err = train::train(&d.join("nope.toml"), "x", &opts).unwrap_err();
    assert!(matches!(err, TrainError::LabelsRead { .. }));
    assert!(err.to_string().contains("nope.toml"));

    write(&labels, "cols = \"many\"\n");
    let err = train::train(&labels, "x", &opts).unwrap_err();
    assert!(matches!(err, TrainError::LabelsParse { .. }), "{err}");

    write(
        &labels,
        "[families.red]\n[[image]]\nfile = \"missing.png\"\ncells.red = [[1, 1]]\n",
    );
    let err = train::train(&labels, "x", &opts).unwrap_err();
    assert!(matches!(err, TrainError::ImageRead { .. }), "{err}");
    assert!(err.to_string().contains("missing.png"), "{err}");

    write(&d.join("junk.png"), "this is not a png");
    write(
        &labels,
        "[families.red]\n[[image]]\nfile = \"junk.png\"\ncells.red = [[1, 1]]\n",
    );
    let err = train::train(&labels, "x", &opts).unwrap_err();
    assert!(matches!(err, TrainError::ImageRead { .. }), "{err}");

    one_image(d);
    write(
        &labels,
        "[families.red]\n[[image]]\nfile = \"a.png\"\ncells.blue = [[1, 1]]\n",
    );
    let err = train::train(&labels, "x", &opts).unwrap_err();
    assert!(matches!(err, TrainError::UnknownFamily { .. }), "{err}");

    write(
        &labels,
        "[families.red]\n[[image]]\nfile = \"a.png\"\ncells.red = [[14, 0]]\n",
    );
    let err = train::train(&labels, "x", &opts).unwrap_err();
    assert!(
        matches!(err, TrainError::CellOutOfGrid { row: 14, .. }),
        "{err}"
    );

    Image::new(10, 10, [0, 0, 0])
        .save_png(&d.join("small_mask.png"))
        .unwrap();
    write(
        &labels,
        "[families.red]\nmask_color = [255, 0, 0]\n[[image]]\nfile = \"a.png\"\nmask = \"small_mask.png\"\n",
    );
    let err = train::train(&labels, "x", &opts).unwrap_err();
    assert!(matches!(err, TrainError::MaskSize { .. }), "{err}");

    write(&labels, "[families.red]\n[[image]]\nfile = \"a.png\"\n");
    let err = train::train(&labels, "x", &opts).unwrap_err();
    assert!(matches!(err, TrainError::NoLabels(_)), "{err}");

    // Two labelled cells are not enough to fit a covariance.
    write(
        &labels,
        "holdout_every = 0\n[families.red]\n[[image]]\nfile = \"a.png\"\ncells.red = [[5, 5], [5, 4]]\n",
    );
    let err = train::train(&labels, "x", &opts).unwrap_err();
    assert!(
        matches!(err, TrainError::NotEnoughSamples { got: 2, .. }),
        "{err}"
    );
}

#[test]
fn explicit_cells_and_holdout_flags_are_honoured() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    one_image(d);
    // Disc at (60, 60) r 30 covers cells rows 3..7, cols 3..7 around the centre.
    // In the held-out copy only [5, 5] is labelled red; the rest of the disc is "ignore".
    let ignore: Vec<String> = (2..9)
        .flat_map(|r| (2..9).map(move |c| (r, c)))
        .filter(|&rc| rc != (5, 5))
        .map(|(r, c)| format!("[{r}, {c}]"))
        .collect();
    write(
        &d.join("labels.toml"),
        &format!(
            "[families.red]\n\
             [[image]]\nfile = \"a.png\"\nholdout = false\n\
             cells.red = [[4, 4], [4, 5], [5, 4], [5, 5], [6, 5]]\n\
             [[image]]\nfile = \"a.png\"\nholdout = true\ncells.red = [[5, 5]]\n\
             cells.ignore = [{}]\n",
            ignore.join(", ")
        ),
    );
    let (set, report) =
        train::train(&d.join("labels.toml"), "disc", &TrainOptions::default()).unwrap();
    assert_eq!(report.train_images, 1);
    assert_eq!(report.test_images, 1);
    let r = &report.families[0];
    assert_eq!(r.train_cells, 5);
    assert_eq!(r.test_positives, 1);
    assert_eq!(r.test_negatives, 21 * 14 - 49);
    assert_eq!(r.hit_rate, Some(1.0));
    assert_eq!(r.false_positive_rate, Some(0.0));
    let f = &set.families[0];
    let lab = mochi_perception::lab::srgb_to_lab(200, 30, 45);
    assert!((f.mean[0] - lab.a).abs() < 1.0 && (f.mean[1] - lab.b).abs() < 1.0);
}

#[test]
fn shipped_synthetic_colour_file_detects_the_synthetic_balloon() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/colors/synthetic-red.toml");
    let set = ColorSet::load(&path).unwrap();
    let fams = set.families().unwrap();
    let mut rng = Rng::new(4242);
    let (img, (cx, cy, _)) = synth::balloon_scene(&mut rng, 240, 160);
    let mut det = BalloonDetector::new(BalloonParams::default(), &fams).unwrap();
    det.detect(&img.frame()).unwrap();
    let d = det.detect(&img.frame()).unwrap().detection;
    assert_eq!(d.kind, DetectionKind::Balloon);
    assert!((d.cx - cx).abs() < 15.0 && (d.cy - cy).abs() < 15.0);
}
