//! Colour training (feature `std`; `mochi colors train`): fit one Gaussian N(μ, Σ) over
//! (a\*, b\*) per colour family from labelled grid cells, and measure it on held-out images.
//!
//! # Label format
//! A TOML file (conventionally `labels.toml`) beside the images; paths are relative to it:
//! ```toml
//! cols = 21              # grid, as on the camera (default 21 × 14, cells = width/cols)
//! rows = 14
//! holdout_every = 4      # every 4th image (index 3, 7, …) is held out for evaluation;
//!                        # 0 = none. An image can also say `holdout = true/false`.
//! mask_min_fraction = 0.6  # mask images: a cell belongs to a family when at least this
//!                          # fraction of its pixels carry the family's mask colour
//!
//! [families.red]         # every family that appears in the labels
//! mask_color = [255, 0, 0]   # its colour in mask images (needed only with masks)
//!
//! [[image]]              # labelled by a mask image of the same size: pixels of a family's
//! file = "img000.png"    # mask colour (±24 per channel) belong to it; cells touched by a
//! mask = "img000_mask.png"   # family but below mask_min_fraction are ignored; the rest are
//!                        # background
//!
//! [[image]]              # or by cell lists: [row, col] per family; the reserved name
//! file = "img001.png"    # "ignore" marks ambiguous cells (a family label wins over it);
//!                        # every other cell is background (lists refine a mask if both)
//! cells.red = [[3, 4], [3, 5], [4, 4]]
//! cells.ignore = [[2, 4]]
//! ```
//! Training cells with |a\*| ≤ `min_chroma` and |b\*| ≤ `min_chroma` (near-neutral: foil
//! highlights) are dropped from the fit, as the original balltraining does (it uses 5).
//! Evaluation: a family's hit rate is the fraction of held-out cells of that family that its
//! fitted N(μ, Σ) accepts (distance and luminance gate); its false-positive rate is the
//! fraction of held-out cells not of that family (background and other families) it accepts.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::balloon::{BalloonDetector, BalloonParams, ColorFamily, GridSpec};
use crate::config::{ColorSet, ConfigError, FamilyEntry};
use crate::frame::Frame;
use crate::lab::Lab;

/// Training settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainOptions {
    /// Mahalanobis threshold written into the families.
    pub max_distance: f32,
    /// Drop training cells whose |a\*| and |b\*| are both at most this.
    pub min_chroma: f32,
    /// Added to the diagonal of Σ (camera noise floor; keeps Σ invertible).
    pub cov_floor: f32,
    /// Margin added on both sides of the training cells' L\* range for the luminance gate.
    pub l_margin: f32,
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            max_distance: 3.0,
            min_chroma: 5.0,
            cov_floor: 0.5,
            l_margin: 5.0,
        }
    }
}

/// Why training failed.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The label file could not be read.
    #[error("cannot read label file {path}: {cause}")]
    LabelsRead {
        /// The file.
        path: PathBuf,
        /// The cause.
        cause: std::io::Error,
    },
    /// The label file is not valid.
    #[error("invalid label file {path}: {cause}")]
    LabelsParse {
        /// The file.
        path: PathBuf,
        /// The cause.
        cause: toml::de::Error,
    },
    /// An image or mask could not be read or decoded.
    #[error("cannot read image {path}: {cause}")]
    ImageRead {
        /// The file.
        path: PathBuf,
        /// The cause.
        cause: image::ImageError,
    },
    /// A mask's size differs from its image's.
    #[error("mask {path} is {got:?} but its image is {expected:?}")]
    MaskSize {
        /// The mask.
        path: PathBuf,
        /// Image size.
        expected: (u32, u32),
        /// Mask size.
        got: (u32, u32),
    },
    /// The grid does not fit the image.
    #[error("image {path} ({width}x{height}) cannot hold a {cols}x{rows} grid")]
    GridDoesNotFit {
        /// The image.
        path: PathBuf,
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// Grid columns.
        cols: u16,
        /// Grid rows.
        rows: u16,
    },
    /// A label names a family not declared under `[families]`.
    #[error("image {image}: family {family:?} is not declared under [families]")]
    UnknownFamily {
        /// The image.
        image: PathBuf,
        /// The name.
        family: String,
    },
    /// A mask is used but a family has no `mask_color`.
    #[error("family {0:?} has no mask_color but image {1} uses a mask")]
    MaskColourMissing(String, PathBuf),
    /// A labelled cell lies outside the grid.
    #[error("image {image}: cell [{row}, {col}] is outside the {rows}x{cols} grid")]
    CellOutOfGrid {
        /// The image.
        image: PathBuf,
        /// Row.
        row: u16,
        /// Column.
        col: u16,
        /// Grid rows.
        rows: u16,
        /// Grid columns.
        cols: u16,
    },
    /// An image entry has neither `mask` nor `cells`.
    #[error("image {0} has neither a mask nor cell labels")]
    NoLabels(PathBuf),
    /// The label file declares no families or no images.
    #[error("label file declares no families or no images")]
    Empty,
    /// Too few training cells to fit a family.
    #[error("family {family:?}: only {got} usable training cells (need at least 3)")]
    NotEnoughSamples {
        /// Family.
        family: String,
        /// Usable cells.
        got: usize,
    },
    /// The fitted covariance is singular.
    #[error("family {0:?}: covariance is singular")]
    Degenerate(String),
    /// Writing the output failed.
    #[error(transparent)]
    Write(#[from] ConfigError),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LabelFile {
    #[serde(default = "default_cols")]
    cols: u16,
    #[serde(default = "default_rows")]
    rows: u16,
    #[serde(default = "default_holdout")]
    holdout_every: usize,
    #[serde(default = "default_fraction")]
    mask_min_fraction: f32,
    #[serde(default)]
    families: BTreeMap<String, FamilyLabel>,
    #[serde(rename = "image", default)]
    images: Vec<ImageLabel>,
}

fn default_cols() -> u16 {
    21
}
fn default_rows() -> u16 {
    14
}
fn default_holdout() -> usize {
    4
}
fn default_fraction() -> f32 {
    0.6
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct FamilyLabel {
    mask_color: Option<[u8; 3]>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ImageLabel {
    file: PathBuf,
    mask: Option<PathBuf>,
    #[serde(default)]
    cells: BTreeMap<String, Vec<[u16; 2]>>,
    holdout: Option<bool>,
}

/// A labelled cell: its mean colour and its label.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LabelledCell {
    /// Mean L\*a\*b\* of the cell.
    pub lab: Lab,
    /// Family index into the label file's families, or `None` for background.
    pub family: Option<usize>,
    /// Whether the cell belongs to a held-out image.
    pub held_out: bool,
}

/// Per-family results.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct FamilyReport {
    /// Family name.
    pub name: String,
    /// Training cells used in the fit (after the near-neutral filter).
    pub train_cells: usize,
    /// Held-out cells of this family.
    pub test_positives: usize,
    /// Held-out cells not of this family.
    pub test_negatives: usize,
    /// Fraction of held-out positives accepted (`None` without held-out positives).
    pub hit_rate: Option<f64>,
    /// Fraction of held-out negatives accepted (`None` without held-out negatives).
    pub false_positive_rate: Option<f64>,
}

/// What training produced.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TrainReport {
    /// Images used for fitting.
    pub train_images: usize,
    /// Images held out.
    pub test_images: usize,
    /// One entry per family.
    pub families: Vec<FamilyReport>,
}

impl std::fmt::Display for TrainReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} training images, {} held out",
            self.train_images, self.test_images
        )?;
        writeln!(
            f,
            "{:<12} {:>7} {:>9} {:>9} {:>9} {:>9}",
            "family", "train", "test pos", "test neg", "hit rate", "FP rate"
        )?;
        let pct = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{:.1}%", 100.0 * v));
        for r in &self.families {
            writeln!(
                f,
                "{:<12} {:>7} {:>9} {:>9} {:>9} {:>9}",
                r.name,
                r.train_cells,
                r.test_positives,
                r.test_negatives,
                pct(r.hit_rate),
                pct(r.false_positive_rate)
            )?;
        }
        Ok(())
    }
}

fn read_rgb(path: &Path) -> Result<image::RgbImage, TrainError> {
    image::open(path)
        .map(|i| i.to_rgb8())
        .map_err(|cause| TrainError::ImageRead {
            path: path.to_path_buf(),
            cause,
        })
}

/// Reads a label file and all its images; returns the family names and every labelled cell.
pub fn load_cells(
    labels: &Path,
) -> Result<(Vec<String>, Vec<LabelledCell>, usize, usize), TrainError> {
    let text = std::fs::read_to_string(labels).map_err(|cause| TrainError::LabelsRead {
        path: labels.to_path_buf(),
        cause,
    })?;
    let lf: LabelFile = toml::from_str(&text).map_err(|cause| TrainError::LabelsParse {
        path: labels.to_path_buf(),
        cause,
    })?;
    if lf.families.is_empty() || lf.images.is_empty() {
        return Err(TrainError::Empty);
    }
    let base = labels.parent().unwrap_or_else(|| Path::new("."));
    let names: Vec<String> = lf.families.keys().cloned().collect();
    let mut cells = Vec::new();
    let (mut n_train, mut n_test) = (0, 0);
    for (idx, entry) in lf.images.iter().enumerate() {
        let path = base.join(&entry.file);
        let img = read_rgb(&path)?;
        let (w, h) = img.dimensions();
        let no_fit = || TrainError::GridDoesNotFit {
            path: path.clone(),
            width: w,
            height: h,
            cols: lf.cols,
            rows: lf.rows,
        };
        let grid = GridSpec::fit(w as usize, h as usize, lf.cols, lf.rows).ok_or_else(no_fit)?;
        let held_out = entry
            .holdout
            .unwrap_or(lf.holdout_every > 0 && idx % lf.holdout_every == lf.holdout_every - 1);
        if held_out {
            n_test += 1;
        } else {
            n_train += 1;
        }
        let params = BalloonParams {
            grid,
            ..BalloonParams::default()
        };
        let mut det = BalloonDetector::new(params, &[]).map_err(|_| no_fit())?;
        let frame = Frame::rgb888(img.as_raw(), w as usize, h as usize).map_err(|_| no_fit())?;
        det.measure(&frame).map_err(|_| no_fit())?;
        // Label per cell: Some(Some(k)) family k, Some(None) background, None ignored.
        let n = grid.cells();
        let mut label: Vec<Option<Option<usize>>> = vec![Some(None); n];
        if entry.mask.is_none() && entry.cells.is_empty() {
            return Err(TrainError::NoLabels(path));
        }
        if let Some(mask) = &entry.mask {
            let mpath = base.join(mask);
            let m = read_rgb(&mpath)?;
            if m.dimensions() != (w, h) {
                return Err(TrainError::MaskSize {
                    path: mpath,
                    expected: (w, h),
                    got: m.dimensions(),
                });
            }
            let mut colours = Vec::new();
            for (k, name) in names.iter().enumerate() {
                match lf.families[name].mask_color {
                    Some(c) => colours.push((k, c)),
                    None => return Err(TrainError::MaskColourMissing(name.clone(), mpath)),
                }
            }
            let (cw, ch) = (usize::from(grid.cell_w), usize::from(grid.cell_h));
            for (i, slot) in label.iter_mut().enumerate() {
                let (row, col) = (i / usize::from(grid.cols), i % usize::from(grid.cols));
                let mut counts = vec![0usize; names.len()];
                for y in row * ch..(row + 1) * ch {
                    for x in col * cw..(col + 1) * cw {
                        let p = m.get_pixel(x as u32, y as u32).0;
                        for &(k, c) in &colours {
                            if (0..3).all(|j| (i32::from(p[j]) - i32::from(c[j])).abs() <= 24) {
                                counts[k] += 1;
                            }
                        }
                    }
                }
                let total = (cw * ch) as f32;
                let (best, &cnt) = counts
                    .iter()
                    .enumerate()
                    .max_by_key(|(_, c)| **c)
                    .unwrap_or((0, &0));
                *slot = if cnt == 0 {
                    Some(None)
                } else if cnt as f32 >= lf.mask_min_fraction * total {
                    Some(Some(best))
                } else {
                    None
                };
            }
        }
        // "ignore" first, so a cell listed under a family as well keeps the family label.
        let ordered = entry
            .cells
            .iter()
            .filter(|(k, _)| k.as_str() == "ignore")
            .chain(entry.cells.iter().filter(|(k, _)| k.as_str() != "ignore"));
        for (fam, list) in ordered {
            let value = if fam == "ignore" {
                None
            } else {
                match names.iter().position(|n| n == fam) {
                    Some(k) => Some(Some(k)),
                    None => {
                        return Err(TrainError::UnknownFamily {
                            image: path,
                            family: fam.clone(),
                        });
                    }
                }
            };
            for &[row, col] in list {
                if row >= grid.rows || col >= grid.cols {
                    return Err(TrainError::CellOutOfGrid {
                        image: path,
                        row,
                        col,
                        rows: grid.rows,
                        cols: grid.cols,
                    });
                }
                label[usize::from(row) * usize::from(grid.cols) + usize::from(col)] = value;
            }
        }
        for (i, l) in label.iter().enumerate() {
            if let Some(family) = *l {
                let (row, col) = (i / usize::from(grid.cols), i % usize::from(grid.cols));
                if let Some(lab) = det.cell_mean(row as u16, col as u16) {
                    cells.push(LabelledCell {
                        lab,
                        family,
                        held_out,
                    });
                }
            }
        }
    }
    Ok((names, cells, n_train, n_test))
}

/// Fits N(μ, Σ) to (a\*, b\*) samples (Σ with N − 1), adding `cov_floor` to the diagonal.
pub fn fit_gaussian(samples: &[[f32; 2]], cov_floor: f32) -> Option<([f32; 2], [[f32; 2]; 2])> {
    let n = samples.len();
    if n < 3 {
        return None;
    }
    let (mut ma, mut mb) = (0.0f64, 0.0f64);
    for s in samples {
        ma += f64::from(s[0]);
        mb += f64::from(s[1]);
    }
    ma /= n as f64;
    mb /= n as f64;
    let (mut saa, mut sab, mut sbb) = (0.0f64, 0.0f64, 0.0f64);
    for s in samples {
        let (da, db) = (f64::from(s[0]) - ma, f64::from(s[1]) - mb);
        saa += da * da;
        sab += da * db;
        sbb += db * db;
    }
    let k = (n - 1) as f64;
    let f = f64::from(cov_floor);
    Some((
        [ma as f32, mb as f32],
        [
            [(saa / k + f) as f32, (sab / k) as f32],
            [(sab / k) as f32, (sbb / k + f) as f32],
        ],
    ))
}

/// Trains every family of a label file into a colour set named `name`, and evaluates it.
pub fn train(
    labels: &Path,
    name: &str,
    opts: &TrainOptions,
) -> Result<(ColorSet, TrainReport), TrainError> {
    let (names, cells, n_train, n_test) = load_cells(labels)?;
    let mut set = ColorSet {
        name: name.to_string(),
        families: Vec::new(),
    };
    let mut report = TrainReport {
        train_images: n_train,
        test_images: n_test,
        families: Vec::new(),
    };
    for (k, fname) in names.iter().enumerate() {
        let train: Vec<&LabelledCell> = cells
            .iter()
            .filter(|c| !c.held_out && c.family == Some(k))
            .filter(|c| c.lab.a.abs() > opts.min_chroma || c.lab.b.abs() > opts.min_chroma)
            .collect();
        let ab: Vec<[f32; 2]> = train.iter().map(|c| [c.lab.a, c.lab.b]).collect();
        let (mean, cov) =
            fit_gaussian(&ab, opts.cov_floor).ok_or_else(|| TrainError::NotEnoughSamples {
                family: fname.clone(),
                got: ab.len(),
            })?;
        let lmin = train.iter().map(|c| c.lab.l).fold(f32::MAX, f32::min);
        let lmax = train.iter().map(|c| c.lab.l).fold(f32::MIN, f32::max);
        let l_range = [
            (lmin - opts.l_margin).max(0.0),
            (lmax + opts.l_margin).min(100.0),
        ];
        let fam = ColorFamily::from_covariance(mean, cov, opts.max_distance, l_range)
            .ok_or_else(|| TrainError::Degenerate(fname.clone()))?;
        let (mut pos, mut hits, mut neg, mut fps) = (0usize, 0usize, 0usize, 0usize);
        for c in cells.iter().filter(|c| c.held_out) {
            let accepted = fam.matches(c.lab);
            if c.family == Some(k) {
                pos += 1;
                hits += usize::from(accepted);
            } else {
                neg += 1;
                fps += usize::from(accepted);
            }
        }
        let rate = |a: usize, b: usize| (b > 0).then(|| a as f64 / b as f64);
        report.families.push(FamilyReport {
            name: fname.clone(),
            train_cells: ab.len(),
            test_positives: pos,
            test_negatives: neg,
            hit_rate: rate(hits, pos),
            false_positive_rate: rate(fps, neg),
        });
        set.families.push(FamilyEntry {
            name: fname.clone(),
            mean,
            cov,
            inv_cov: Some(fam.inv_cov),
            max_distance: opts.max_distance,
            l_range,
            samples: ab.len() as u32,
        });
    }
    Ok((set, report))
}

/// Trains and writes `<out_dir>/<name>.toml`; returns the written path and the report.
pub fn train_to_dir(
    labels: &Path,
    name: &str,
    out_dir: &Path,
    opts: &TrainOptions,
) -> Result<(PathBuf, ColorSet, TrainReport), TrainError> {
    let (set, report) = train(labels, name, opts)?;
    std::fs::create_dir_all(out_dir).map_err(|cause| ConfigError::Io {
        path: out_dir.to_path_buf(),
        cause,
    })?;
    let path = out_dir.join(format!("{name}.toml"));
    set.save(&path)?;
    Ok((path, set, report))
}
