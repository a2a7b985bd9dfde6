//! The chamber pane: a cross-section of the particles, coloured by speed (legend below it),
//! with the rod.

use super::*;
use crate::protocol::events::{Snapshot, WallOutline};
use ratatui::widgets::canvas::{Canvas, Line as CLine, Painter, Points, Shape};

const SPEED_COLORS: [Color; 5] = [
    Color::Blue,
    Color::Cyan,
    Color::Green,
    Color::Yellow,
    Color::Red,
];

pub(super) fn render_chamber(app: &App, focused: bool, area: Rect, buf: &mut Buffer) {
    let Some(frame) = app.live.frame.as_deref() else {
        Paragraph::new("no particle frame yet")
            .alignment(Alignment::Center)
            .block(
                Block::bordered()
                    .title(" Chamber x=0 slice ")
                    .border_style(focus_style(focused)),
            )
            .render(area, buf);
        return;
    };
    let half_width = app
        .current
        .as_ref()
        .map_or(f64::INFINITY, |(p, _)| p.record.subset_width);
    let title = format!(
        " Slice |x|<{} m · {} · t {} s ",
        fmt_sig(half_width, 2),
        frame.blow.map_or("prep".into(), |b| format!("blow {b}")),
        fmt_sig(frame.sim_time, 4)
    );
    draw_chamber(frame, half_width, title, focused, area, buf);
}

/// The colour scale under the slice: the quantity, then the colours in order over equal
/// shares of [0, `max`] (the frame's fastest particle in the slice).
fn legend(max: f32) -> Line<'static> {
    let mut spans = vec![Span::raw(" speed 0 ")];
    spans.extend(
        SPEED_COLORS
            .iter()
            .map(|c| Span::styled("█", Style::new().fg(*c))),
    );
    spans.push(Span::raw(format!(" {} m/s ", fmt_sig(f64::from(max), 2))));
    Line::from(spans)
}

/// A circle outline with about one point per dot of its circumference (ratatui's `Circle`
/// paints 360 points whatever its size, too slow for the thousands of a full-scale slice).
struct Ring {
    x: f64,
    y: f64,
    radius: f64,
    /// Canvas dots per metre along x (the finer axis bounds the point count).
    dots_per_m: f64,
    color: Color,
}

/// Unit circle in [`RING_POINTS`] steps, shared by every ring (no trigonometry per draw).
const RING_POINTS: usize = 64;
fn unit_circle() -> &'static [(f64, f64); RING_POINTS] {
    static TABLE: std::sync::OnceLock<[(f64, f64); RING_POINTS]> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        std::array::from_fn(|k| {
            let (s, c) = (std::f64::consts::TAU * k as f64 / RING_POINTS as f64).sin_cos();
            (c, s)
        })
    })
}

impl Shape for Ring {
    fn draw(&self, painter: &mut Painter) {
        // About 1.5 points per dot of circumference, as a stride through the shared table.
        let n = (1.5 * std::f64::consts::TAU * self.radius * self.dots_per_m).ceil() as usize;
        let stride = (RING_POINTS / n.clamp(4, RING_POINTS)).max(1);
        for &(c, s) in unit_circle().iter().step_by(stride) {
            if let Some((gx, gy)) =
                painter.get_point(self.x + self.radius * c, self.y + self.radius * s)
            {
                painter.paint(gx, gy, self.color);
            }
        }
    }
}

/// Particles of the slice on the (y, z) plane, the walls and the rod.
fn draw_chamber(
    frame: &Snapshot,
    half_width: f64,
    title: String,
    focused: bool,
    area: Rect,
    buf: &mut Buffer,
) {
    let g = &frame.geometry;
    let (radius, z_bottom, z_top) = (g.radius(), g.z_bottom(), g.z_top());
    let in_slice: Vec<usize> = (0..frame.positions.len())
        .filter(|&i| f64::from(frame.positions[i][0]).abs() < half_width)
        .collect();
    let top = in_slice
        .iter()
        .filter_map(|&i| frame.scalars.get(i).copied())
        .fold(0.0f32, f32::max);
    let smax = top.max(1e-12);
    let bucket = |i: usize| {
        let s = frame.scalars.get(i).copied().unwrap_or(0.0) / smax;
        ((s * SPEED_COLORS.len() as f32) as usize).min(SPEED_COLORS.len() - 1)
    };
    // Outlines only when a particle spans a few dots; otherwise one dot per particle.
    let dots_per_m = f64::from(area.width.saturating_sub(2)) * 2.0 / (2.0 * radius.max(1e-9));
    let r_typ = frame.radii.first().map_or(0.0, |r| f64::from(*r));
    // Rings cost ~20 points each: past a few thousand particles one dot each reads as well.
    let circles = r_typ * dots_per_m >= 1.5 && in_slice.len() <= 6000;
    let mut buckets: Vec<Vec<(f64, f64)>> = vec![Vec::new(); SPEED_COLORS.len()];
    if !circles {
        for &i in &in_slice {
            let p = frame.positions[i];
            buckets[bucket(i)].push((f64::from(p[1]), f64::from(p[2])));
        }
    }
    let top_extra = 0.1 * (z_top - z_bottom);
    Canvas::default()
        .block(
            Block::bordered()
                .title(title)
                .title_bottom(legend(top))
                .border_style(focus_style(focused)),
        )
        .marker(Marker::Braille)
        .x_bounds([-radius * 1.02, radius * 1.02])
        .y_bounds([z_bottom - 0.01, z_top + top_extra])
        .paint(|ctx| {
            if circles {
                for &i in &in_slice {
                    let p = frame.positions[i];
                    ctx.draw(&Ring {
                        x: f64::from(p[1]),
                        y: f64::from(p[2]),
                        radius: f64::from(frame.radii.get(i).copied().unwrap_or(0.005)),
                        dots_per_m,
                        color: SPEED_COLORS[bucket(i)],
                    });
                }
            } else {
                for (k, pts) in buckets.iter().enumerate() {
                    ctx.draw(&Points {
                        coords: pts,
                        color: SPEED_COLORS[k],
                    });
                }
            }
            ctx.layer();
            let wall = Color::White;
            // The walls as cut by the y–z plane.
            let mut line = |(x1, y1): (f64, f64), (x2, y2): (f64, f64)| {
                ctx.draw(&CLine {
                    x1,
                    y1,
                    x2,
                    y2,
                    color: wall,
                });
            };
            for w in &g.walls {
                match *w {
                    WallOutline::Tube {
                        radius,
                        z_bottom,
                        z_top,
                    } => {
                        for y in [-radius, radius] {
                            line((y, z_bottom), (y, z_top));
                        }
                    }
                    WallOutline::Plate { z, radius, hole } => {
                        line((-radius, z), (-hole, z));
                        line((hole, z), (radius, z));
                    }
                }
            }
            if let Some((tip, r)) = g.rod {
                let rod = Color::LightMagenta;
                let top = z_top + top_extra;
                for y in [-r, r] {
                    ctx.draw(&CLine {
                        x1: y,
                        y1: tip,
                        x2: y,
                        y2: top,
                        color: rod,
                    });
                }
                ctx.draw(&CLine {
                    x1: -r,
                    y1: tip,
                    x2: r,
                    y2: tip,
                    color: rod,
                });
            }
        })
        .render(area, buf);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A ring spanning several cells paints its outline (left, right, top and bottom cells)
    /// and leaves its centre empty, with far fewer points than ratatui's 360-point circle.
    #[test]
    fn ring_paints_a_closed_outline_only() {
        let area = Rect::new(0, 0, 20, 10);
        let mut buf = Buffer::empty(area);
        // 40 × 40 dots over 1 m × 1 m: a radius of 0.3 m spans 12 dots.
        Canvas::default()
            .marker(Marker::Braille)
            .x_bounds([0.0, 1.0])
            .y_bounds([0.0, 1.0])
            .paint(|ctx| {
                ctx.draw(&Ring {
                    x: 0.5,
                    y: 0.5,
                    radius: 0.3,
                    dots_per_m: 40.0,
                    color: Color::White,
                });
            })
            .render(area, &mut buf);
        let dotted = |x: u16, y: u16| {
            buf[(x, y)]
                .symbol()
                .chars()
                .any(|c| ('\u{2801}'..='\u{28FF}').contains(&c))
        };
        // Dots map as floor(u·39) for u in [0, 1] (40 dots a side): the centre falls in cell
        // (9, 4) and the outline 12 dots away, in columns 3 and 15 and rows 1 and 7 (± 1 cell).
        assert!(!dotted(9, 4), "centre painted");
        let near =
            |x: u16, y: u16| (x - 1..=x + 1).any(|xx| (y - 1..=y + 1).any(|yy| dotted(xx, yy)));
        for (x, y) in [(3, 4), (15, 4), (9, 1), (9, 7)] {
            assert!(near(x, y), "outline missing near ({x}, {y})");
        }
    }
}
