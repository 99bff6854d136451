//! Colour-family files (`config/colors/<name>.toml`), read and written with feature `std`.
//!
//! ```toml
//! name = "red"                      # the set's name (the file stem)
//! [[family]]
//! name = "red"                      # one table per colour family
//! mean = [48.1, 35.7]               # μ over (a*, b*)
//! cov = [[30.2, 4.1], [4.1, 22.7]]  # Σ, the source of truth
//! inv_cov = [[0.034, -0.006], [-0.006, 0.045]]  # Σ⁻¹, written for readers; recomputed on load
//! max_distance = 3.0                # Mahalanobis threshold
//! l_range = [12.0, 85.0]            # luminance gate on the cell's mean L*
//! samples = 412                     # training cells (informational)
//! ```

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::balloon::ColorFamily;

/// One family as stored in a file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FamilyEntry {
    /// Family name (e.g. "red").
    pub name: String,
    /// μ over (a\*, b\*).
    pub mean: [f32; 2],
    /// Σ over (a\*, b\*).
    pub cov: [[f32; 2]; 2],
    /// Σ⁻¹ as written by training; ignored on load (recomputed from `cov`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inv_cov: Option<[[f32; 2]; 2]>,
    /// Mahalanobis threshold.
    pub max_distance: f32,
    /// Luminance gate.
    pub l_range: [f32; 2],
    /// Number of training cells.
    #[serde(default)]
    pub samples: u32,
}

impl FamilyEntry {
    /// The detector's form of this family.
    pub fn to_family(&self) -> Result<ColorFamily, ConfigError> {
        ColorFamily::from_covariance(self.mean, self.cov, self.max_distance, self.l_range)
            .ok_or_else(|| ConfigError::NotPositiveDefinite(self.name.clone()))
    }
}

/// A named set of colour families.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ColorSet {
    /// Set name.
    pub name: String,
    /// The families.
    #[serde(rename = "family", default)]
    pub families: Vec<FamilyEntry>,
}

/// Errors reading or writing colour files.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// File could not be read or written.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        cause: std::io::Error,
    },
    /// Not valid TOML for a colour set.
    #[error("{path}: {cause}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The cause.
        cause: toml::de::Error,
    },
    /// Could not serialise.
    #[error("cannot write colour set: {0}")]
    Serialize(#[from] toml::ser::Error),
    /// A family's covariance is not positive definite.
    #[error("colour family {0:?}: covariance is not positive definite")]
    NotPositiveDefinite(String),
    /// No family of that name.
    #[error("no colour family named {0:?}")]
    NoSuchFamily(String),
}

impl ColorSet {
    /// Parses TOML text.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        toml::from_str(text).map_err(|cause| ConfigError::Parse {
            path: path.to_path_buf(),
            cause,
        })
    }

    /// Reads a colour file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|cause| ConfigError::Io {
            path: path.to_path_buf(),
            cause,
        })?;
        Self::parse(&text, path)
    }

    /// TOML text of the set.
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        Ok(format!(
            "# Colour families for mochi-perception (format: docs/perception.md).\n{}",
            toml::to_string(self)?
        ))
    }

    /// Writes the set to `path`.
    pub fn save(&self, path: &Path) -> Result<(), ConfigError> {
        let text = self.to_toml()?;
        std::fs::write(path, text).map_err(|cause| ConfigError::Io {
            path: path.to_path_buf(),
            cause,
        })
    }

    /// All families in detector form.
    pub fn families(&self) -> Result<Vec<ColorFamily>, ConfigError> {
        self.families.iter().map(FamilyEntry::to_family).collect()
    }

    /// One family by name.
    pub fn family(&self, name: &str) -> Result<ColorFamily, ConfigError> {
        self.families
            .iter()
            .find(|f| f.name == name)
            .ok_or_else(|| ConfigError::NoSuchFamily(name.to_string()))?
            .to_family()
    }
}
