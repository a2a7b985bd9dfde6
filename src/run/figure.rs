//! What the SVG figures of a study, the overburden fit and the convergence ladder share: their
//! error type and their ending (the legend box, then the file written).

use plotters::coord::{CoordTranslate, Shift};
use plotters::prelude::*;

/// A plotting backend's error as an anyhow error.
pub(crate) fn plot_error<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow::anyhow!("{e}")
}

/// Draw the series' legend on a white, black-edged box (at `position`, plotters' default
/// without one), then write the figure.
pub(crate) fn finish<'a, DB, CT>(
    chart: &mut ChartContext<'a, DB, CT>,
    root: &DrawingArea<DB, Shift>,
    position: Option<SeriesLabelPosition>,
) -> anyhow::Result<()>
where
    DB: DrawingBackend + 'a,
    CT: CoordTranslate,
{
    let mut legend = chart.configure_series_labels();
    if let Some(p) = position {
        legend.position(p);
    }
    legend
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(plot_error)?;
    root.present().map_err(plot_error)
}
