//! The dataset reader's values: discovered samples, the folder's scan, its (light × view) grid and an image header.

use std::fmt;
use std::path::PathBuf;

use tt_core::{Direction, ValueEncoding};

/// One discovered sample image and its directions.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// The image file.
    pub path: PathBuf,
    /// The view direction (surface to camera).
    pub view: Direction,
    /// The light direction (surface to light).
    pub light: Direction,
}

/// The result of discovery: the sample images of a folder, not yet decoded and not checked for a full grid.
#[derive(Debug, Clone, PartialEq)]
pub struct Scan {
    /// The folder searched.
    pub root: PathBuf,
    /// The samples, sorted by path (name discovery) or in manifest order.
    pub samples: Vec<Sample>,
    /// Files seen but not used: non-image files, hidden files (names starting with `.`), images whose names carry
    /// no angle token, or (with a manifest) files the manifest does not list.
    pub ignored: usize,
    /// True when the samples come from `manifest.csv`.
    pub from_manifest: bool,
}

/// Header information of one image, after dropping alpha.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageInfo {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Channels kept: 1 (grey / EXR `Y`) or 3 (RGB).
    pub channels: usize,
    /// Sample encoding.
    pub encoding: ValueEncoding,
}

impl ImageInfo {
    /// Values per image: `width · height · channels` (saturating; images are far smaller).
    pub fn texels(&self) -> usize {
        self.width.saturating_mul(self.height).saturating_mul(self.channels)
    }
}

impl fmt::Display for ImageInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}×{}, {} channel(s), {}", self.width, self.height, self.channels, self.encoding.name())
    }
}

/// The full (light × view) grid of a [`Scan`].
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// The sorted unique light directions.
    pub lights: Vec<Direction>,
    /// The sorted unique view directions.
    pub views: Vec<Direction>,
    /// The image of each flat index `il·V + iv`.
    pub files: Vec<PathBuf>,
}
