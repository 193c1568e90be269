//! Line plots as PNG images, for the reports: panels of time series on a grid under
//! one title, each with axes, round ticks, a grid, axis labels and a legend. Drawn by
//! plotters onto an RGB buffer, labelled in DejaVu Sans embedded in the binary (no
//! system font is needed), encoded by png.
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

use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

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

/// Why a figure could not be drawn or written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The drawing library failed (e.g. the embedded font could not be read).
    #[error("drawing the plot: {0}")]
    Draw(String),
    /// The PNG file could not be written.
    #[error("{}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// What the file system said.
        source: std::io::Error,
    },
}

/// One panel's size in pixels, and the title strip's height.
const PANEL_W: u32 = 640;
const PANEL_H: u32 = 360;
const TITLE_H: u32 = 40;
/// The family every label is drawn in (DejaVu Sans, registered once).
const FONT: &str = "sans-serif";

/// Registers the embedded DejaVu Sans under [`FONT`] (once per process).
fn register_font() -> Result<(), PlotError> {
    static REGISTERED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::Draw("the embedded font cannot be read".into()))
    }
}

/// Largest magnitude an axis spans; values beyond it are drawn at it, so that the
/// axes' arithmetic stays finite for any finite data.
const AXIS_LIMIT: f64 = 1e150;

/// The range of the series' finite values, widened a little (and made non-empty).
fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        let v = v.clamp(-AXIS_LIMIT, AXIS_LIMIT);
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

/// Decimals a tick label of an axis over `[lo, hi]` needs (plotters puts about ten
/// round ticks on it).
fn decimals(lo: f64, hi: f64) -> usize {
    (-((hi - lo) / 10.0).log10().floor()).clamp(0.0, 12.0) as usize
}

/// A tick label with `decimals` places, never "−0".
fn tick_label(v: f64, decimals: usize) -> String {
    let v = if v.abs() < 0.5 * 10f64.powi(-(decimals as i32)) {
        0.0
    } else {
        v
    };
    format!("{v:.decimals$}")
}

fn draw_error<E: std::error::Error>(e: E) -> PlotError {
    PlotError::Draw(e.to_string())
}

impl Figure {
    /// The figure as an RGB image: width, height and the pixels row by row.
    pub fn render(&self) -> Result<(usize, usize, Vec<u8>), PlotError> {
        register_font()?;
        let columns = self.columns.max(1);
        let rows = self.panels.len().div_ceil(columns).max(1);
        let (w, h) = (columns as u32 * PANEL_W, TITLE_H + rows as u32 * PANEL_H);
        let mut rgb = vec![255u8; 3 * w as usize * h as usize];
        {
            let root = BitMapBackend::with_buffer(&mut rgb, (w, h)).into_drawing_area();
            let (top, grid) = root.split_vertically(TITLE_H);
            top.draw_text(&self.title, &(FONT, 22).into_font().color(&BLACK), (12, 10))
                .map_err(draw_error)?;
            let cells = grid.split_evenly((rows, columns));
            for (panel, cell) in self.panels.iter().zip(&cells) {
                draw_panel(cell, panel).map_err(draw_error)?;
            }
            root.present().map_err(draw_error)?;
        }
        Ok((w as usize, h as usize, rgb))
    }

    /// The figure as a PNG file's bytes.
    pub fn png(&self) -> Result<Vec<u8>, PlotError> {
        let (w, h, rgb) = self.render()?;
        let mut out = Vec::new();
        let mut e = png::Encoder::new(&mut out, w as u32, h as u32);
        e.set_color(png::ColorType::Rgb);
        e.set_depth(png::BitDepth::Eight);
        e.set_compression(png::Compression::Balanced);
        let mut writer = e.write_header().map_err(draw_error)?;
        writer.write_image_data(&rgb).map_err(draw_error)?;
        writer.finish().map_err(draw_error)?;
        Ok(out)
    }

    /// Writes the PNG file.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), PlotError> {
        let path = path.as_ref();
        std::fs::write(path, self.png()?).map_err(|source| PlotError::Write {
            path: path.to_path_buf(),
            source,
        })
    }
}

/// One panel: axes on the data's range, a light grid at plotters' round ticks, the
/// lines (broken at non-finite points) and, if any line is named, a legend.
fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let points = || panel.series.iter().flat_map(|s| s.points.iter());
    let (x_lo, x_hi) = range(points().map(|p| p.0));
    let (y_lo, y_hi) = range(points().map(|p| p.1));
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 16))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(x_lo..x_hi, y_lo..y_hi)?;
    let (xd, yd) = (decimals(x_lo, x_hi), decimals(y_lo, y_hi));
    chart
        .configure_mesh()
        .x_label_formatter(&|v| tick_label(*v, xd))
        .y_label_formatter(&|v| tick_label(*v, yd))
        .x_desc(&panel.x_label)
        .y_desc(&panel.y_label)
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 13))
        .bold_line_style(RGBColor(225, 225, 225))
        .light_line_style(RGBColor(244, 244, 244))
        .draw()?;
    for s in &panel.series {
        let colour = RGBColor(s.color[0], s.color[1], s.color[2]);
        let mut named = false;
        for run in s
            .points
            .split(|p| !(p.0.is_finite() && p.1.is_finite()))
            .filter(|run| !run.is_empty())
        {
            // Inside the axes' range (a no-op but for values beyond `AXIS_LIMIT`).
            let line = run
                .iter()
                .map(|p| (p.0.clamp(x_lo, x_hi), p.1.clamp(y_lo, y_hi)));
            let drawn = chart.draw_series(LineSeries::new(line, colour.stroke_width(2)))?;
            if !named && !s.label.is_empty() {
                drawn.label(s.label.as_str()).legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 18, y)], colour.stroke_width(2))
                });
                named = true;
            }
        }
    }
    if panel.series.iter().any(|s| !s.label.is_empty()) {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.7))
            .border_style(RGBColor(160, 160, 160))
            .label_font((FONT, 12))
            .draw()?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pixels of colour `c`, as `(x, y)`.
    fn pixels_of(w: usize, rgb: &[u8], c: [u8; 3]) -> Vec<(usize, usize)> {
        rgb.chunks(3)
            .enumerate()
            .filter(|(_, p)| *p == c)
            .map(|(i, _)| (i % w, i / w))
            .collect()
    }

    #[test]
    fn tick_labels_carry_the_decimals_their_axis_needs_and_no_negative_zero() {
        assert_eq!(decimals(0.0, 60.0), 0);
        assert_eq!(decimals(-0.23, 0.21), 2);
        assert_eq!(decimals(0.0, 1.0), 1);
        assert_eq!(tick_label(20.0, 0), "20");
        assert_eq!(tick_label(-1e-17, 2), "0.00");
        assert_eq!(tick_label(-0.05, 2), "-0.05");
    }

    #[test]
    fn a_line_lands_where_its_values_say_and_the_png_decodes_to_the_pixels() {
        // A horizontal line at y = 0 and a vertical one from −1 to 1 at x = 0: the
        // horizontal line's row is the middle of the vertical line's extent, and it
        // runs from the vertical line to the right.
        let f = Figure {
            title: "t".into(),
            columns: 1,
            panels: vec![Panel {
                title: String::new(),
                x_label: String::new(),
                y_label: String::new(),
                series: vec![
                    Series::new("", 1, vec![(0.0, 0.0), (1.0, 0.0)]),
                    Series::new("", 2, vec![(0.0, -1.0), (0.0, 1.0)]),
                ],
            }],
        };
        let (w, h, rgb) = f.render().unwrap();
        assert_eq!((w, h), (PANEL_W as usize, (TITLE_H + PANEL_H) as usize));
        let flat = pixels_of(w, &rgb, PALETTE[1]);
        let upright = pixels_of(w, &rgb, PALETTE[2]);
        assert!(flat.len() > 400 && upright.len() > 400);
        let (y_min, y_max) = upright
            .iter()
            .fold((usize::MAX, 0), |(lo, hi), p| (lo.min(p.1), hi.max(p.1)));
        let mid = (y_min + y_max) as f64 / 2.0;
        assert!(flat.iter().all(|p| (p.1 as f64 - mid).abs() <= 2.0));
        // The axes pad the data's range by 5 % at each end, so a line over the whole
        // x range spans 1/1.1 of the plot area's width (and the upright one 2/2.2 of
        // its height): the plot area is most of the panel.
        let x_left = upright.iter().map(|p| p.0).min().unwrap();
        let x_right = flat.iter().map(|p| p.0).max().unwrap();
        let span = (x_right - x_left) as f64;
        let plot_w = span / (1.0 / 1.1);
        let tall = (y_max - y_min) as f64 / (2.0 / 2.2);
        assert!(plot_w > 0.6 * w as f64 && plot_w < w as f64, "{plot_w}");
        assert!(
            tall > 0.6 * PANEL_H as f64 && tall < PANEL_H as f64,
            "{tall}"
        );
        // The PNG holds exactly these pixels.
        let png = f.png().unwrap();
        let decoder = png::Decoder::new(std::io::Cursor::new(png));
        let mut reader = decoder.read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!((info.width as usize, info.height as usize), (w, h));
        assert_eq!(&buf[..info.buffer_size()], &rgb[..]);
    }

    #[test]
    fn values_near_the_largest_double_are_drawn_at_the_axis_limit() {
        let f = Figure {
            title: String::new(),
            columns: 1,
            panels: vec![Panel {
                title: String::new(),
                x_label: String::new(),
                y_label: String::new(),
                series: vec![Series::new(
                    "",
                    1,
                    vec![
                        (0.0, -1e308),
                        (1.0, 1e308),
                        (f64::MAX, 0.0),
                        (3.0, f64::NAN),
                    ],
                )],
            }],
        };
        let (w, _, rgb) = f.render().unwrap();
        assert!(pixels_of(w, &rgb, PALETTE[1]).len() > 100);
    }

    #[test]
    fn titles_labels_and_legends_are_drawn_in_the_embedded_font() {
        let panel = |title: &str, label: &str| Panel {
            title: title.into(),
            x_label: String::new(),
            y_label: String::new(),
            series: vec![Series::new(label, 1, vec![(0.0, 0.0), (1.0, 1.0)])],
        };
        let ink = |f: &Figure| {
            let (w, _, rgb) = f.render().unwrap();
            // Dark pixels in the title strip and in the top right (the legend).
            let title = rgb[..3 * w * TITLE_H as usize]
                .chunks(3)
                .filter(|p| p.iter().all(|&c| c < 100))
                .count();
            (title, pixels_of(w, &rgb, [0, 0, 0]).len())
        };
        let bare = ink(&Figure {
            title: String::new(),
            columns: 1,
            panels: vec![panel("", "")],
        });
        let named = ink(&Figure {
            title: "King Louie, 3 lb".into(),
            columns: 1,
            panels: vec![panel("link 2", "q (deg)")],
        });
        assert_eq!(bare.0, 0);
        assert!(named.0 > 50, "{named:?}");
        assert!(named.1 > bare.1 + 50, "{named:?} vs {bare:?}");
    }
}
