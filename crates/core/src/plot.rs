//! Small, dependency-light figures (histograms, curves) as PNG or SVG.
//!
//! plotters draws them; its default system-font path needs fontconfig/freetype, so we embed
//! DejaVu Sans (assets/fonts, Bitstream Vera licence) and register it through `ab_glyph`.
//! PNG encoding goes through `image` 0.25 rather than plotters' own encoder, which would pull
//! a second, older copy of `image` into the tree.

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        // Registration only fails on an unparsable font; the embedded one is known good.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// Errors while drawing or writing a figure.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The target's extension is neither `.png` nor `.svg`.
    #[error("{0}: plot files must end in .png or .svg")]
    Extension(String),
    /// Drawing failed (plotters' message).
    #[error("{path}: drawing failed: {msg}")]
    Draw {
        /// The target file.
        path: String,
        /// What plotters said.
        msg: String,
    },
    /// Writing the file failed.
    #[error("{path}: {err}")]
    Io {
        /// The target file.
        path: String,
        /// The I/O error (in the message, not the chain, so it prints once).
        err: std::io::Error,
    },
}

/// One named curve of (x, y) points.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend label.
    pub name: String,
    /// Points in drawing order.
    pub points: Vec<(f64, f64)>,
}

/// Axis and title text of a line chart.
#[derive(Debug, Clone)]
pub struct LineChart<'a> {
    /// Title above the chart.
    pub title: &'a str,
    /// x-axis label.
    pub x_label: &'a str,
    /// y-axis label.
    pub y_label: &'a str,
    /// Logarithmic x axis (sieve sizes).
    pub log_x: bool,
    /// Fixed y range, or fitted to data when `None`.
    pub y_range: Option<(f64, f64)>,
}

const W: u32 = 800;
const H: u32 = 560;
const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

enum Kind {
    Png,
    Svg,
}

fn kind_of(path: &Path) -> Result<Kind, PlotError> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
    {
        Some(e) if e == "png" => Ok(Kind::Png),
        Some(e) if e == "svg" => Ok(Kind::Svg),
        _ => Err(PlotError::Extension(path.display().to_string())),
    }
}

fn draw_err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> PlotError + '_ {
    move |e| PlotError::Draw {
        path: path.display().to_string(),
        msg: e.to_string(),
    }
}

/// Something drawable on any plotters backend; lets one drawing routine serve PNG and SVG.
trait Figure {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String>;
}

/// Draws `fig` onto a PNG or SVG backend chosen by `path`'s extension and writes the file.
fn save<F: Figure>(path: &Path, fig: &F) -> Result<(), PlotError> {
    register_font();
    let io = |err| PlotError::Io {
        path: path.display().to_string(),
        err,
    };
    match kind_of(path)? {
        Kind::Png => {
            let mut buf = vec![0u8; (W * H * 3) as usize];
            {
                let root = BitMapBackend::with_buffer(&mut buf, (W, H)).into_drawing_area();
                fig.draw(root).map_err(draw_err(path))?;
            }
            let img = image::RgbImage::from_raw(W, H, buf).expect("buffer sized for the image");
            crate::files::write_png(path, &img).map_err(|e| match e {
                image::ImageError::IoError(e) => io(e),
                other => draw_err(path)(other),
            })
        }
        Kind::Svg => {
            let mut s = String::new();
            {
                let root = SVGBackend::with_string(&mut s, (W, H)).into_drawing_area();
                fig.draw(root).map_err(draw_err(path))?;
            }
            crate::files::write_atomic(path, s.as_bytes()).map_err(io)
        }
    }
}

struct Histogram<'a> {
    title: &'a str,
    x_label: &'a str,
    lo: f64,
    width: f64,
    counts: Vec<u32>,
}

fn e2s<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

impl Figure for Histogram<'_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(e2s)?;
        let hi = self.lo + self.width * self.counts.len() as f64;
        let ymax = self.counts.iter().copied().max().unwrap_or(0).max(1) as f64 * 1.1;
        let mut chart = ChartBuilder::on(&root)
            .caption(self.title, ("sans-serif", 26))
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(56)
            .build_cartesian_2d(self.lo..hi, 0.0..ymax)
            .map_err(e2s)?;
        chart
            .configure_mesh()
            .x_desc(self.x_label)
            .y_desc("count")
            .label_style(("sans-serif", 16))
            .draw()
            .map_err(e2s)?;
        chart
            .draw_series(self.counts.iter().enumerate().map(|(i, &c)| {
                let x0 = self.lo + i as f64 * self.width;
                Rectangle::new(
                    [(x0, 0.0), (x0 + self.width * 0.95, c as f64)],
                    PALETTE[0].filled(),
                )
            }))
            .map_err(e2s)?;
        root.present().map_err(e2s)
    }
}

/// Writes a histogram of `values` with `bins` equal bins over `range` (or the data's range).
pub fn histogram(
    path: &Path,
    title: &str,
    x_label: &str,
    values: &[f64],
    bins: usize,
    range: Option<(f64, f64)>,
) -> Result<(), PlotError> {
    let bins = bins.max(1);
    let (lo, hi) = range.unwrap_or_else(|| {
        let lo = values.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = values.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        if lo.is_finite() && hi > lo {
            (lo, hi)
        } else if lo.is_finite() {
            (lo - 0.5, lo + 0.5)
        } else {
            (0.0, 1.0)
        }
    });
    let width = (hi - lo) / bins as f64;
    let mut counts = vec![0u32; bins];
    for &v in values {
        if v.is_finite() && v >= lo && v <= hi {
            let i = (((v - lo) / width) as usize).min(bins - 1);
            counts[i] += 1;
        }
    }
    save(
        path,
        &Histogram {
            title,
            x_label,
            lo,
            width,
            counts,
        },
    )
}

struct Lines<'a> {
    spec: &'a LineChart<'a>,
    series: &'a [Series],
    x: (f64, f64),
    y: (f64, f64),
}

impl Lines<'_> {
    fn draw_on<DB: DrawingBackend, X>(
        &self,
        builder: &mut ChartBuilder<'_, '_, DB>,
        x: X,
    ) -> Result<(), String>
    where
        X: plotters::coord::ranged1d::AsRangedCoord<Value = f64>,
        X::CoordDescType: plotters::coord::ranged1d::ValueFormatter<f64>,
    {
        let mut chart = builder
            .build_cartesian_2d(x, self.y.0..self.y.1)
            .map_err(e2s)?;
        chart
            .configure_mesh()
            .x_desc(self.spec.x_label)
            .y_desc(self.spec.y_label)
            .label_style(("sans-serif", 16))
            .draw()
            .map_err(e2s)?;
        for (i, s) in self.series.iter().enumerate() {
            let c = PALETTE[i % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(
                    s.points.iter().copied(),
                    ShapeStyle::from(&c).stroke_width(2),
                ))
                .map_err(e2s)?
                .label(s.name.clone())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], c));
            chart
                .draw_series(s.points.iter().map(|&p| Circle::new(p, 3, c.filled())))
                .map_err(e2s)?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 16))
            .position(SeriesLabelPosition::UpperLeft)
            .draw()
            .map_err(e2s)
    }
}

impl Figure for Lines<'_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> Result<(), String> {
        root.fill(&WHITE).map_err(e2s)?;
        let mut builder = ChartBuilder::on(&root);
        builder
            .caption(self.spec.title, ("sans-serif", 26))
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(56);
        if self.spec.log_x {
            self.draw_on(&mut builder, (self.x.0..self.x.1).log_scale())?;
        } else {
            self.draw_on(&mut builder, self.x.0..self.x.1)?;
        }
        root.present().map_err(e2s)
    }
}

/// Writes a line chart of `series` (points marked) with a legend.
pub fn line_chart(path: &Path, spec: &LineChart<'_>, series: &[Series]) -> Result<(), PlotError> {
    let bounds = |f: fn(&(f64, f64)) -> f64| {
        series
            .iter()
            .flat_map(|s| s.points.iter().map(f))
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            })
    };
    let mut x = bounds(|p| p.0);
    if !x.0.is_finite() || x.1 <= x.0 {
        x = if spec.log_x { (0.01, 1.0) } else { (0.0, 1.0) };
    }
    let y = spec.y_range.unwrap_or_else(|| {
        let y = bounds(|p| p.1);
        if y.0.is_finite() && y.1 > y.0 {
            y
        } else {
            (0.0, 1.0)
        }
    });
    save(path, &Lines { spec, series, x, y })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_png_and_svg_and_refuses_other_extensions() {
        let dir = std::env::temp_dir().join(format!("ballast-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let v: Vec<f64> = (0..100).map(|i| (i as f64 * 0.37).sin()).collect();
        histogram(&dir.join("h.png"), "h", "x", &v, 10, None).unwrap();
        let img = image::open(dir.join("h.png")).unwrap();
        assert_eq!((img.width(), img.height()), (W, H));
        let spec = LineChart {
            title: "psd",
            x_label: "size (mm)",
            y_label: "% passing",
            log_x: true,
            y_range: Some((0.0, 100.0)),
        };
        let s = [Series {
            name: "a".into(),
            points: vec![(0.075, 1.0), (9.5, 20.0), (76.2, 100.0)],
        }];
        line_chart(&dir.join("c.svg"), &spec, &s).unwrap();
        let svg = std::fs::read_to_string(dir.join("c.svg")).unwrap();
        assert!(svg.contains("<svg") && svg.contains("psd"));
        assert!(matches!(
            histogram(&dir.join("h.gif"), "h", "x", &v, 10, None),
            Err(PlotError::Extension(_))
        ));
        std::fs::remove_dir_all(&dir).ok();
    }
}
