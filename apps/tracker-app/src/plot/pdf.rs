//! PDF beside PNG and SVG (feature `pdf`): the SVG converted as vectors, its text set
//! in the bundled font and kept as text.

use std::path::Path;

use super::{FONT_BYTES, PlotError};

/// The family the bundled font is known by, and the one plotters' SVG asks for.
const FAMILY: &str = "DejaVu Sans";

/// Writes the SVG figure at `svg` as a PDF at `pdf`.
pub fn convert(svg: &Path, pdf: &Path) -> Result<(), PlotError> {
    let failed = |reason: String| PlotError::Draw {
        path: pdf.to_path_buf(),
        reason,
    };
    let text = std::fs::read_to_string(svg)
        .map_err(|e| failed(format!("cannot read {}: {e}", svg.display())))?;
    let mut options = svg2pdf::usvg::Options {
        font_family: FAMILY.into(),
        ..Default::default()
    };
    let fonts = options.fontdb_mut();
    fonts.load_font_data(FONT_BYTES.to_vec());
    fonts.set_sans_serif_family(FAMILY);
    let tree = svg2pdf::usvg::Tree::from_str(&text, &options)
        .map_err(|e| failed(format!("cannot parse {}: {e}", svg.display())))?;
    let bytes = svg2pdf::to_pdf(
        &tree,
        svg2pdf::ConversionOptions::default(),
        svg2pdf::PageOptions::default(),
    )
    .map_err(|e| failed(e.to_string()))?;
    std::fs::write(pdf, bytes).map_err(|e| failed(e.to_string()))
}
