//! Figures of stacked panels sharing a time axis, as PNG (no system fonts):
//! what `fc-sitl reproduce` draws beside the documents' figures.

use std::path::Path;

/// One curve of a panel.
#[derive(Clone, Debug)]
pub struct Series {
    pub label: String,
    /// `(time s, value)`.
    pub points: Vec<(f64, f64)>,
    /// A reference or setpoint: drawn thin and black.
    pub reference: bool,
    /// Drawn as markers (a sampled sequence, as the thesis's Fig 17 plots it).
    pub markers: bool,
}

impl Series {
    pub fn line(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self { label: label.into(), points, reference: false, markers: false }
    }

    pub fn reference(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self { label: label.into(), points, reference: true, markers: false }
    }

    pub fn markers(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self { label: label.into(), points, reference: false, markers: true }
    }
}

#[derive(Clone, Debug)]
pub struct Panel {
    pub y_label: String,
    pub series: Vec<Series>,
}

#[derive(Clone, Debug)]
pub struct Figure {
    pub title: String,
    pub panels: Vec<Panel>,
    /// Width and height [px]; by default 960 wide and tall enough for the panels.
    pub size_px: Option<(u32, u32)>,
}

impl Figure {
    fn size(&self) -> (u32, u32) {
        self.size_px.unwrap_or((960, (120 + 230 * self.panels.len() as u32).min(1600)))
    }
}

static FONT: std::sync::Once = std::sync::Once::new();

/// The plots' font, vendored: they need no system fonts.
pub(crate) fn register_font() {
    FONT.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            plotters::style::FontStyle::Normal,
            include_bytes!("../assets/DejaVuSans.ttf"),
        );
    });
}

/// An RGB buffer of `w x h` as a PNG file, written whole.
pub(crate) fn write_png(path: &Path, buf: &[u8], w: u32, h: u32) -> Result<(), String> {
    let mut png_bytes = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut png_bytes, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header().map_err(|e| e.to_string())?;
        wr.write_image_data(buf).map_err(|e| e.to_string())?;
    }
    super::fly::write_atomic(path, &png_bytes)
}

/// Draw `fig` to `path`.
pub fn draw(fig: &Figure, path: &Path) -> Result<(), String> {
    use plotters::prelude::*;
    register_font();
    let colors = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(23, 190, 207),
    ];
    let (w, h) = fig.size();
    let mut buf = vec![255u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let root = root.titled(&fig.title, ("sans-serif", 22)).map_err(|e| e.to_string())?;
        let t_end = fig
            .panels
            .iter()
            .flat_map(|p| p.series.iter().flat_map(|s| s.points.iter().map(|&(t, _)| t)))
            .fold(0.01f64, f64::max);
        let areas = root.split_evenly((fig.panels.len().max(1), 1));
        for (panel, area) in fig.panels.iter().zip(&areas) {
            let ys = panel.series.iter().flat_map(|s| s.points.iter().map(|&(_, y)| y)).filter(|y| y.is_finite());
            let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| (lo.min(y), hi.max(y)));
            let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (-1.0, 1.0) };
            let pad = ((hi - lo) * 0.08).max(1e-3 * (1.0 + hi.abs()));
            let mut chart = ChartBuilder::on(area)
                .margin(8)
                .x_label_area_size(32)
                .y_label_area_size(70)
                .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))
                .map_err(|e| e.to_string())?;
            chart.configure_mesh().x_desc("time [s]").y_desc(&panel.y_label).draw().map_err(|e| e.to_string())?;
            let mut color = 0;
            for s in &panel.series {
                let finite: Vec<(f64, f64)> = s.points.iter().copied().filter(|p| p.1.is_finite()).collect();
                let c = if s.reference {
                    BLACK
                } else {
                    color += 1;
                    colors[(color - 1) % colors.len()]
                };
                let width = if s.reference { 1 } else { 2 };
                let drawn = if s.markers {
                    chart
                        .draw_series(finite.iter().map(|&p| Circle::new(p, 3, c.filled())))
                        .map_err(|e| e.to_string())?
                } else {
                    chart.draw_series(LineSeries::new(finite, c.stroke_width(width))).map_err(|e| e.to_string())?
                };
                drawn
                    .label(&s.label)
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .position(SeriesLabelPosition::UpperRight)
                .draw()
                .map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())?;
    }
    write_png(path, &buf, w, h)
}
