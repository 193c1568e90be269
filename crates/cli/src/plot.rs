//! Line plots as PNG images, for the reports: panels of time series on linear axes with
//! "nice" ticks, a legend, and labels in an 8×8 bitmap font (no system font needed).
//!
//! ```no_run
//! use softctl_cli::plot::{Figure, Panel, Series};
//! let sine: Vec<(f64, f64)> = (0..100).map(|k| (k as f64 * 0.1, (k as f64 * 0.1).sin())).collect();
//! let figure = Figure {
//!     title: "a sine".into(),
//!     columns: 1,
//!     panels: vec![Panel {
//!         title: "sin t".into(),
//!         x_label: "t (s)".into(),
//!         y_label: "y".into(),
//!         series: vec![Series::new("sin", 0, sine)],
//!     }],
//! };
//! figure.save("sine.png").unwrap();
//! ```

use std::path::Path;

/// One line.
#[derive(Clone, Debug, PartialEq)]
pub struct Series {
    /// Legend entry.
    pub label: String,
    /// Colour, RGB.
    pub color: [u8; 3],
    /// Points `(x, y)`, in order; non-finite points break the line.
    pub points: Vec<(f64, f64)>,
}

/// Colours of the series, in order (a colour-blind-safe palette: Okabe–Ito).
pub const PALETTE: [[u8; 3]; 7] = [
    [0, 0, 0],
    [230, 159, 0],
    [86, 180, 233],
    [0, 158, 115],
    [213, 94, 0],
    [0, 114, 178],
    [204, 121, 167],
];

impl Series {
    /// A series coloured by its place in [`PALETTE`].
    pub fn new(label: &str, index: usize, points: Vec<(f64, f64)>) -> Self {
        Series {
            label: label.into(),
            color: PALETTE[index % PALETTE.len()],
            points,
        }
    }
}

/// One set of axes.
#[derive(Clone, Debug, PartialEq)]
pub struct Panel {
    /// Heading above the axes.
    pub title: String,
    /// Label of the x axis.
    pub x_label: String,
    /// Label of the y axis (printed above it).
    pub y_label: String,
    /// The lines.
    pub series: Vec<Series>,
}

/// Panels on a grid under one title.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    /// Heading of the figure.
    pub title: String,
    /// Panels per row (at least 1).
    pub columns: usize,
    /// The panels, row by row.
    pub panels: Vec<Panel>,
}

const PANEL_W: usize = 560;
const PANEL_H: usize = 320;
const TITLE_H: usize = 36;
/// Plot area inside a panel: margins left, right, top, bottom.
const MARGIN: (usize, usize, usize, usize) = (72, 16, 40, 40);
const WHITE: [u8; 3] = [255, 255, 255];
const GREY: [u8; 3] = [225, 225, 225];
const INK: [u8; 3] = [40, 40, 40];

/// An RGB image being drawn on.
struct Canvas {
    w: usize,
    h: usize,
    rgb: Vec<u8>,
}

/// A rectangle `x0..x1 × y0..y1` in pixels.
#[derive(Clone, Copy)]
struct Rect {
    x0: usize,
    y0: usize,
    x1: usize,
    y1: usize,
}

impl Canvas {
    fn new(w: usize, h: usize) -> Self {
        Canvas {
            w,
            h,
            rgb: WHITE.repeat(w * h),
        }
    }

    fn set(&mut self, x: i64, y: i64, c: [u8; 3], clip: Rect) {
        if x < clip.x0 as i64 || y < clip.y0 as i64 || x >= clip.x1 as i64 || y >= clip.y1 as i64 {
            return;
        }
        let i = 3 * (y as usize * self.w + x as usize);
        self.rgb[i..i + 3].copy_from_slice(&c);
    }

    fn full(&self) -> Rect {
        Rect {
            x0: 0,
            y0: 0,
            x1: self.w,
            y1: self.h,
        }
    }

    /// A 2-pixel line from `a` to `b` (Bresenham), drawn only inside `clip`.
    fn line(&mut self, a: (f64, f64), b: (f64, f64), c: [u8; 3], clip: Rect) {
        let limit = 1e6;
        if !(a.0.abs() < limit && a.1.abs() < limit && b.0.abs() < limit && b.1.abs() < limit) {
            return;
        }
        let (mut x, mut y) = (a.0.round() as i64, a.1.round() as i64);
        let (x1, y1) = (b.0.round() as i64, b.1.round() as i64);
        let (dx, dy) = ((x1 - x).abs(), -(y1 - y).abs());
        let (sx, sy) = (if x < x1 { 1 } else { -1 }, if y < y1 { 1 } else { -1 });
        let mut err = dx + dy;
        loop {
            self.set(x, y, c, clip);
            self.set(x + 1, y, c, clip);
            self.set(x, y + 1, c, clip);
            if x == x1 && y == y1 {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x += sx;
            }
            if e2 <= dx {
                err += dx;
                y += sy;
            }
        }
    }

    fn hline(&mut self, x0: usize, x1: usize, y: usize, c: [u8; 3]) {
        let clip = self.full();
        for x in x0..=x1 {
            self.set(x as i64, y as i64, c, clip);
        }
    }

    fn vline(&mut self, x: usize, y0: usize, y1: usize, c: [u8; 3]) {
        let clip = self.full();
        for y in y0..=y1 {
            self.set(x as i64, y as i64, c, clip);
        }
    }

    /// `text` with its top-left corner at `(x, y)`, each font pixel `scale` pixels.
    fn text(&mut self, x: usize, y: usize, text: &str, c: [u8; 3], scale: usize) {
        let clip = self.full();
        for (i, ch) in text.chars().enumerate() {
            let glyph = font8x8::legacy::BASIC_LEGACY
                .get(ch as usize)
                .copied()
                .unwrap_or(font8x8::legacy::BASIC_LEGACY[b'?' as usize]);
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..8 {
                    if bits & (1 << col) != 0 {
                        for dy in 0..scale {
                            for dx in 0..scale {
                                self.set(
                                    (x + (i * 8 + col) * scale + dx) as i64,
                                    (y + row * scale + dy) as i64,
                                    c,
                                    clip,
                                );
                            }
                        }
                    }
                }
            }
        }
    }
}

/// Width in pixels of `text` at `scale`.
fn text_width(text: &str, scale: usize) -> usize {
    text.chars().count() * 8 * scale
}

/// Ticks covering `[lo, hi]`: a step of 1, 2 or 5 × 10ᵏ giving 4–8 ticks, and the
/// decimals that step needs.
pub fn ticks(lo: f64, hi: f64) -> (Vec<f64>, usize) {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return (vec![lo], 0);
    }
    let raw = (hi - lo) / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| (hi - lo) / s <= 8.0)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    ((first..=last).map(|k| k as f64 * step).collect(), decimals)
}

/// The range of the series' finite values, widened a little (and made non-empty).
fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 * (1.0 + hi.abs()) {
        return (lo - 1.0, hi + 1.0);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

impl Figure {
    /// The figure as an RGB image: width, height and the pixels row by row.
    pub fn render(&self) -> (usize, usize, Vec<u8>) {
        let columns = self.columns.max(1);
        let rows = self.panels.len().div_ceil(columns).max(1);
        let mut c = Canvas::new(columns * PANEL_W, TITLE_H + rows * PANEL_H);
        c.text(12, 10, &self.title, INK, 2);
        for (i, panel) in self.panels.iter().enumerate() {
            let (px, py) = ((i % columns) * PANEL_W, TITLE_H + (i / columns) * PANEL_H);
            draw_panel(&mut c, panel, px, py);
        }
        (c.w, c.h, c.rgb)
    }

    /// The figure as a PNG file's bytes.
    pub fn png(&self) -> Vec<u8> {
        let (w, h, rgb) = self.render();
        let mut out = Vec::new();
        {
            let mut e = png::Encoder::new(&mut out, w as u32, h as u32);
            e.set_color(png::ColorType::Rgb);
            e.set_depth(png::BitDepth::Eight);
            e.set_compression(png::Compression::High);
            // Writing into memory fails only on an encoder bug.
            let mut writer = e.write_header().expect("a PNG header in memory");
            writer.write_image_data(&rgb).expect("PNG data in memory");
        }
        out
    }

    /// Writes the PNG file.
    pub fn save(&self, path: impl AsRef<Path>) -> std::io::Result<()> {
        std::fs::write(path, self.png())
    }
}

fn draw_panel(c: &mut Canvas, panel: &Panel, px: usize, py: usize) {
    let area = Rect {
        x0: px + MARGIN.0,
        y0: py + MARGIN.2,
        x1: px + PANEL_W - MARGIN.1,
        y1: py + PANEL_H - MARGIN.3,
    };
    let (x_lo, x_hi) = range(
        panel
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.0)),
    );
    let (y_lo, y_hi) = range(
        panel
            .series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1)),
    );
    let to_px = |x: f64, y: f64| {
        (
            area.x0 as f64 + (x - x_lo) / (x_hi - x_lo) * (area.x1 - area.x0) as f64,
            area.y1 as f64 - (y - y_lo) / (y_hi - y_lo) * (area.y1 - area.y0) as f64,
        )
    };
    c.text(px + MARGIN.0, py + 6, &panel.title, INK, 1);
    c.text(px + 8, py + 22, &panel.y_label, INK, 1);
    let (xt, xd) = ticks(x_lo, x_hi);
    for x in xt {
        let (sx, _) = to_px(x, y_lo);
        let sx = sx.round() as usize;
        c.vline(sx, area.y0, area.y1, GREY);
        let label = format!("{x:.xd$}");
        c.text(
            sx.saturating_sub(text_width(&label, 1) / 2),
            area.y1 + 6,
            &label,
            INK,
            1,
        );
    }
    let (yt, yd) = ticks(y_lo, y_hi);
    for y in yt {
        let (_, sy) = to_px(x_lo, y);
        let sy = sy.round() as usize;
        c.hline(area.x0, area.x1, sy, GREY);
        let label = format!("{y:.yd$}");
        c.text(
            area.x0.saturating_sub(text_width(&label, 1) + 6),
            sy.saturating_sub(4),
            &label,
            INK,
            1,
        );
    }
    c.text(
        (area.x0 + area.x1) / 2 - text_width(&panel.x_label, 1) / 2,
        area.y1 + 20,
        &panel.x_label,
        INK,
        1,
    );
    c.hline(area.x0, area.x1, area.y1, INK);
    c.hline(area.x0, area.x1, area.y0, INK);
    c.vline(area.x0, area.y0, area.y1, INK);
    c.vline(area.x1, area.y0, area.y1, INK);
    for s in &panel.series {
        for w in s.points.windows(2) {
            let (a, b) = (w[0], w[1]);
            if a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite() {
                c.line(to_px(a.0, a.1), to_px(b.0, b.1), s.color, area);
            }
        }
    }
    // Legend, top right inside the axes.
    let widest = panel
        .series
        .iter()
        .map(|s| text_width(&s.label, 1))
        .max()
        .unwrap_or(0);
    let lx = area.x1.saturating_sub(widest + 36);
    for (i, s) in panel.series.iter().enumerate() {
        let ly = area.y0 + 6 + 12 * i;
        for dy in 0..2 {
            c.hline(lx, lx + 18, ly + 3 + dy, s.color);
        }
        c.text(lx + 24, ly, &s.label, INK, 1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        let (t, d) = ticks(0.0, 60.0);
        assert_eq!(t, vec![0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0]);
        assert_eq!(d, 0);
        let (t, d) = ticks(-0.23, 0.21);
        assert_eq!(d, 1);
        assert!(t.first().unwrap() >= &-0.23 && t.last().unwrap() <= &0.21 && t.len() >= 4);
        assert_eq!(ticks(1.0, 1.0).0, vec![1.0]);
    }

    #[test]
    fn a_line_lands_where_its_values_say_and_the_png_decodes_to_the_pixels() {
        // A horizontal line at the middle of the y range: its pixels are the middle row
        // of the plot area.
        let f = Figure {
            title: "t".into(),
            columns: 1,
            panels: vec![Panel {
                title: String::new(),
                x_label: String::new(),
                y_label: String::new(),
                series: vec![
                    Series::new("a", 1, vec![(0.0, 0.0), (1.0, 0.0)]),
                    Series::new("", 2, vec![(0.0, -1.0), (0.0, 1.0)]),
                ],
            }],
        };
        let (w, h, rgb) = f.render();
        let area_mid = TITLE_H + MARGIN.2 + (PANEL_H - MARGIN.2 - MARGIN.3) / 2;
        let x = MARGIN.0 + 200;
        let at = |x: usize, y: usize| &rgb[3 * (y * w + x)..3 * (y * w + x) + 3];
        assert_eq!(at(x, area_mid), PALETTE[1]);
        assert_eq!(at(x, area_mid - 20), WHITE);
        // The PNG holds exactly these pixels.
        let png = f.png();
        let decoder = png::Decoder::new(std::io::Cursor::new(png));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width as usize, info.height as usize), (w, h));
        assert_eq!(&buf[..info.buffer_size()], &rgb[..]);
    }
}
