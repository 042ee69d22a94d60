//! Where the report's figures go: PNG always, SVG too when asked.

use crate::ReportError;
use std::path::{Path, PathBuf};

/// The output directory of the figures and whether each is also written as SVG.
pub(crate) struct Figures {
    pub dir: PathBuf,
    pub svg: bool,
}

impl Figures {
    /// Draws `stem`.png (and .svg) with `draw`; returns the PNG's file name.
    pub fn draw(&self, stem: &str, draw: impl Fn(&Path) -> Result<(), plot::PlotError>) -> Result<String, ReportError> {
        let png = format!("{stem}.png");
        draw(&self.dir.join(&png)).map_err(|source| ReportError::Plot { file: png.clone(), source })?;
        if self.svg {
            let svg = format!("{stem}.svg");
            draw(&self.dir.join(&svg)).map_err(|source| ReportError::Plot { file: svg, source })?;
        }
        Ok(png)
    }
}
