//! The study's figures: means with 95 % error bars (plotters, SVG).

use super::*;
use crate::run::figure::{finish, plot_error};

/// A mean with its interval, at x.
#[derive(Debug, Clone, Copy)]
pub(super) struct Bar {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) lo: f64,
    pub(super) hi: f64,
}

/// Lines through the means, with markers and 95 % error bars, of several series.
pub(super) fn plot(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(&str, Vec<Bar>)],
) -> anyhow::Result<()> {
    let all: Vec<Bar> = series.iter().flat_map(|s| s.1.iter().copied()).collect();
    anyhow::ensure!(!all.is_empty(), "nothing to plot for {}", path.display());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, 0.0f64, f64::MIN);
    for b in &all {
        x0 = x0.min(b.x);
        x1 = x1.max(b.x);
        y0 = y0.min(b.lo);
        y1 = y1.max(b.hi);
    }
    let pad = |a: f64, b: f64| {
        if b > a {
            0.08 * (b - a)
        } else {
            0.5f64.max(a.abs() * 0.1)
        }
    };
    let (px, py) = (pad(x0, x1), pad(y0, y1));
    let (xs, ys) = ((x0 - px)..(x1 + px), (y0 - py).min(0.0)..(y1 + py));
    let corner = emptiest_corner(&all, &xs, &ys);
    let e = plot_error;
    let root = SVGBackend::new(path, (720, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(xs, ys)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .draw()
        .map_err(e)?;
    for (k, (name, bars)) in series.iter().enumerate() {
        let color = Palette99::pick(k).to_rgba();
        let mut bars = bars.clone();
        bars.sort_by(|a, b| a.x.total_cmp(&b.x));
        chart
            .draw_series(LineSeries::new(
                bars.iter().map(|b| (b.x, b.y)),
                color.stroke_width(2),
            ))
            .map_err(e)?
            .label(*name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
        chart
            .draw_series(
                bars.iter()
                    .map(|b| Circle::new((b.x, b.y), 4, color.filled())),
            )
            .map_err(e)?;
        chart
            .draw_series(
                bars.iter().filter(|b| b.hi > b.lo).map(|b| {
                    ErrorBar::new_vertical(b.x, b.lo, b.y, b.hi, color.stroke_width(2), 8)
                }),
            )
            .map_err(e)?;
    }
    finish(&mut chart, &root, Some(corner))
}

/// The corner of the plot whose legend-sized box (a third of the width, a quarter of the
/// height) the fewest markers and error bars cross, so the legend hides no data; the upper
/// right when none is free of them all.
fn emptiest_corner(
    bars: &[Bar],
    xs: &std::ops::Range<f64>,
    ys: &std::ops::Range<f64>,
) -> SeriesLabelPosition {
    let (w, h) = ((xs.end - xs.start) / 3.0, (ys.end - ys.start) / 4.0);
    let crossing = |left: bool, upper: bool| {
        let (bx0, bx1) = if left {
            (xs.start, xs.start + w)
        } else {
            (xs.end - w, xs.end)
        };
        let (by0, by1) = if upper {
            (ys.end - h, ys.end)
        } else {
            (ys.start, ys.start + h)
        };
        bars.iter()
            .filter(|b| b.x >= bx0 && b.x <= bx1 && b.hi.max(b.y) >= by0 && b.lo.min(b.y) <= by1)
            .count()
    };
    [
        (SeriesLabelPosition::UpperRight, crossing(false, true)),
        (SeriesLabelPosition::UpperLeft, crossing(true, true)),
        (SeriesLabelPosition::LowerRight, crossing(false, false)),
        (SeriesLabelPosition::LowerLeft, crossing(true, false)),
    ]
    .into_iter()
    .min_by_key(|&(_, n)| n)
    .map_or(SeriesLabelPosition::UpperRight, |(p, _)| p)
}

/// The penetrogram (`fig_sequence.svg`): each case's cumulative settled set against the
/// blow number, one line per seed, coloured by sweep point; the counted blows are those
/// after the dashed line.
pub(super) fn penetrogram(path: &Path, s: &StudySummary) -> anyhow::Result<()> {
    let e = plot_error;
    let lines: Vec<(usize, Vec<(f64, f64)>)> = s
        .cases
        .iter()
        .map(|c| {
            let mut total = 0.0;
            let mut pts = vec![(0.0, 0.0)];
            for b in &c.summary.blows {
                total += b.penetration * 1e3;
                pts.push((b.blow as f64, total));
            }
            (c.case.point, pts)
        })
        .collect();
    let k_max = lines
        .iter()
        .flat_map(|l| l.1.iter().map(|p| p.0))
        .fold(1.0f64, f64::max);
    let y_max = lines
        .iter()
        .flat_map(|l| l.1.iter().map(|p| p.1))
        .fold(1e-3f64, f64::max);
    let root = SVGBackend::new(path, (720, 480)).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Penetrogram: cumulative settled set against blow number (a line per seed)",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(0.0..k_max + 0.3, 0.0..y_max * 1.08)
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_labels(k_max as usize + 1)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .x_desc("blow (the counted blows are right of the dashed line)")
        .y_desc("cumulative set (mm)")
        .draw()
        .map_err(e)?;
    if let Some(j) = s.seeds.first().map(|r| r.sequence.counted_from) {
        let x = j as f64 - 1.0;
        chart
            .draw_series(DashedLineSeries::new(
                [(x, 0.0), (x, y_max * 1.08)],
                6,
                4,
                BLACK.mix(0.5).stroke_width(1),
            ))
            .map_err(e)?;
    }
    let mut labelled = Vec::new();
    for (point, pts) in &lines {
        let color = Palette99::pick(*point).to_rgba();
        let series = chart
            .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))
            .map_err(e)?;
        if !labelled.contains(point) {
            labelled.push(*point);
            if let Some(p) = s.points.iter().find(|p| p.point == *point) {
                let mut label = format!("η_d = {}, l = {} m", p.eta_d, p.rod_length);
                if s.cases.iter().any(|c| c.case.confinement.is_some()) {
                    label = format!("σ' = {} kPa, {label}", p.confinement / 1e3);
                }
                series.label(label).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
                });
            }
        }
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))
            .map_err(e)?;
    }
    finish(&mut chart, &root, Some(SeriesLabelPosition::UpperLeft))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_legend_goes_to_a_corner_no_bar_crosses() {
        let bar = |x, y, lo, hi| Bar { x, y, lo, hi };
        let (xs, ys) = (0.0..10.0, 0.0..100.0);
        // Falling data fills the upper left and the lower right: the legend goes upper right.
        let falling = [bar(0.5, 95.0, 90.0, 99.0), bar(9.5, 5.0, 1.0, 9.0)];
        assert_eq!(
            emptiest_corner(&falling, &xs, &ys),
            SeriesLabelPosition::UpperRight
        );
        // A tall error bar at the right edge rules both right corners out.
        let tall = [bar(9.5, 50.0, 2.0, 98.0), bar(0.5, 95.0, 90.0, 99.0)];
        assert_eq!(
            emptiest_corner(&tall, &xs, &ys),
            SeriesLabelPosition::LowerLeft
        );
    }
}
