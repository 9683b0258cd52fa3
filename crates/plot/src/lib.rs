//! PNG plots of runs (plotters, bitmap backend).

use anyhow::{anyhow, Result};
use plotters::prelude::*;
use std::path::Path;

/// One named series of (x, y) points.
pub struct Series<'a> {
    pub name: &'a str,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
}

/// A line plot with a legend; `hline` draws a dashed reference (e.g. a target).
pub fn lines(path: &Path, title: &str, x_label: &str, y_label: &str, series: &[Series], hline: Option<(f64, &str)>) -> Result<()> {
    let root = BitMapBackend::new(path, (1000, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let all = series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in all {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if let Some((h, _)) = hline {
        y0 = y0.min(h);
        y1 = y1.max(h);
    }
    if x0 > x1 {
        (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
    }
    let pad = ((y1 - y0) * 0.1).max(1e-3);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1.max(x0 + 1e-9), (y0 - pad)..(y1 + pad))
        .map_err(|e| anyhow!("{e}"))?;
    chart.configure_mesh().x_desc(x_label).y_desc(y_label).draw().map_err(|e| anyhow!("{e}"))?;
    for s in series {
        let c = s.color;
        chart
            .draw_series(LineSeries::new(s.points.iter().copied(), c.stroke_width(2)))
            .map_err(|e| anyhow!("{e}"))?
            .label(s.name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    if let Some((h, name)) = hline {
        let dashes: Vec<(f64, f64)> = (0..100)
            .flat_map(|i| {
                let a = x0 + (x1 - x0) * i as f64 / 100.0;
                [(a, h), (a + (x1 - x0) / 200.0, h)]
            })
            .collect();
        chart
            .draw_series(dashes.chunks(2).map(|c| PathElement::new(c.to_vec(), BLACK.stroke_width(1))))
            .map_err(|e| anyhow!("{e}"))?
            .label(name)
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
    }
    finish(chart, &root, path, SeriesLabelPosition::MiddleRight)
}

/// A bar chart of named values.
pub fn bars(path: &Path, title: &str, y_label: &str, values: &[(String, f64)], color: RGBColor) -> Result<()> {
    let root = BitMapBackend::new(path, (700, 450)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let top = values.iter().map(|v| v.1).fold(0.0, f64::max).max(1.0) * 1.15;
    let n = values.len().max(1);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..n as f64, 0.0..top)
        .map_err(|e| anyhow!("{e}"))?;
    let names: Vec<String> = values.iter().map(|v| v.0.clone()).collect();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n * 2 + 1)
        .x_label_formatter(&|x| {
            let i = x.floor() as usize;
            if (x - i as f64 - 0.5).abs() < 0.01 { names.get(i).cloned().unwrap_or_default() } else { String::new() }
        })
        .y_desc(y_label)
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .draw_series(values.iter().enumerate().map(|(i, v)| Rectangle::new([(i as f64 + 0.2, 0.0), (i as f64 + 0.8, v.1)], color.filled())))
        .map_err(|e| anyhow!("{e}"))?;
    chart
        .draw_series(values.iter().enumerate().map(|(i, v)| Text::new(format!("{:.0}", v.1), (i as f64 + 0.42, v.1 + top * 0.02), ("sans-serif", 16))))
        .map_err(|e| anyhow!("{e}"))?;
    root.present().map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(())
}

/// Heights on a regular grid: `values[i * ny + j]` at (x0 + i res, y0 + j res); NaN is
/// unknown.
pub struct Raster {
    pub x0: f64,
    pub y0: f64,
    pub res: f64,
    pub nx: usize,
    pub ny: usize,
    pub values: Vec<f64>,
}

/// Points drawn as circles, filled or hollow.
pub struct Marks<'a> {
    pub name: &'a str,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
    pub filled: bool,
}

/// A blue-to-yellow ramp for t in [0, 1] (viridis' end points and middle).
fn ramp(t: f64) -> RGBColor {
    let stops = [(68.0, 1.0, 84.0), (33.0, 145.0, 140.0), (253.0, 231.0, 37.0)];
    let t = t.clamp(0.0, 1.0) * 2.0;
    let (i, f) = if t >= 1.0 { (1, t - 1.0) } else { (0, t) };
    let (a, b) = (stops[i], stops[i + 1]);
    let mix = |p: f64, q: f64| (p + (q - p) * f).round() as u8;
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// A top view of a height map (unknown cells grey), with paths and marks over it, x to
/// the right, and the height scale in the title.
pub fn heightmap(path: &Path, title: &str, raster: &Raster, paths: &[Series], marks: &[Marks]) -> Result<()> {
    let r = raster;
    let (x1, y1) = (r.x0 + r.nx as f64 * r.res, r.y0 + r.ny as f64 * r.res);
    let known = r.values.iter().copied().filter(|v| v.is_finite());
    let (lo, hi) = known.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let (lo, hi) = if lo <= hi { (lo, hi.max(lo + 1e-3)) } else { (0.0, 1.0) };
    let width = 1400u32;
    let height = ((width as f64 - 80.0) * (y1 - r.y0) / (x1 - r.x0)).clamp(150.0, 900.0) as u32 + 110;
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let caption = format!("{title} (height {lo:.2} m dark to {hi:.2} m bright; grey: unknown)");
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(50)
        .build_cartesian_2d(r.x0..x1, r.y0..y1)
        .map_err(|e| anyhow!("{e}"))?;
    chart.configure_mesh().disable_mesh().x_desc("x (m)").y_desc("y (m)").draw().map_err(|e| anyhow!("{e}"))?;
    let cells = (0..r.nx).flat_map(|i| (0..r.ny).map(move |j| (i, j)));
    chart
        .draw_series(cells.map(|(i, j)| {
            let v = r.values[i * r.ny + j];
            let color = if v.is_finite() { ramp((v - lo) / (hi - lo)) } else { RGBColor(200, 200, 200) };
            let (x, y) = (r.x0 + i as f64 * r.res, r.y0 + j as f64 * r.res);
            Rectangle::new([(x, y), (x + r.res, y + r.res)], color.filled())
        }))
        .map_err(|e| anyhow!("{e}"))?;
    for s in paths {
        let c = s.color;
        chart
            .draw_series(LineSeries::new(s.points.iter().copied(), c.stroke_width(1)))
            .map_err(|e| anyhow!("{e}"))?
            .label(s.name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    for m in marks {
        let style = if m.filled { m.color.filled() } else { m.color.stroke_width(2) };
        chart
            .draw_series(m.points.iter().map(|&p| Circle::new(p, 4, style)))
            .map_err(|e| anyhow!("{e}"))?
            .label(m.name)
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, style));
    }
    finish(chart, &root, path, SeriesLabelPosition::UpperRight)
}

/// One named series of rates with intervals: (x, rate, low, high).
pub struct RateSeries<'a> {
    pub name: &'a str,
    pub points: Vec<(f64, f64, f64, f64)>,
    pub color: RGBColor,
}

/// Rates (0..1, drawn in %) against x, each point with its interval as an error bar;
/// the series are nudged apart along x so that their bars do not hide each other.
pub fn rates(path: &Path, title: &str, x_label: &str, y_label: &str, series: &[RateSeries]) -> Result<()> {
    let root = BitMapBackend::new(path, (900, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let xs = series.iter().flat_map(|s| s.points.iter().map(|p| p.0));
    let (mut x0, mut x1) = xs.fold((f64::MAX, f64::MIN), |(a, b), x| (a.min(x), b.max(x)));
    if x0 > x1 {
        (x0, x1) = (0.0, 1.0);
    }
    let span = (x1 - x0).max(1e-6);
    let (x0, x1) = (x0 - span * 0.08, x1 + span * 0.08);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, 0.0..105.0)
        .map_err(|e| anyhow!("{e}"))?;
    chart.configure_mesh().x_desc(x_label).y_desc(y_label).draw().map_err(|e| anyhow!("{e}"))?;
    let n = series.len().max(1) as f64;
    for (i, s) in series.iter().enumerate() {
        let c = s.color;
        let dx = span * 0.015 * (i as f64 - (n - 1.0) / 2.0);
        let pts: Vec<(f64, f64)> = s.points.iter().map(|p| (p.0 + dx, p.1 * 100.0)).collect();
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
            .map_err(|e| anyhow!("{e}"))?
            .label(s.name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
        chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4, c.filled()))).map_err(|e| anyhow!("{e}"))?;
        let cap = span * 0.01;
        let bars = s.points.iter().flat_map(|p| {
            let (x, lo, hi) = (p.0 + dx, p.2 * 100.0, p.3 * 100.0);
            [vec![(x, lo), (x, hi)], vec![(x - cap, lo), (x + cap, lo)], vec![(x - cap, hi), (x + cap, hi)]]
        });
        chart.draw_series(bars.map(|line| PathElement::new(line, c.stroke_width(2)))).map_err(|e| anyhow!("{e}"))?;
    }
    finish(chart, &root, path, SeriesLabelPosition::LowerLeft)
}

/// Draw the legend at `position` and write the PNG.
fn finish<'a, DB: DrawingBackend + 'a>(
    mut chart: ChartContext<'a, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>>,
    root: &DrawingArea<DB, plotters::coord::Shift>,
    path: &Path,
    position: SeriesLabelPosition,
) -> Result<()>
where
    DB::ErrorType: 'static,
{
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    root.present().map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(())
}

/// An image of `values` (row-major, `cols` wide; NaN black, pixels `marked` red), the
/// ramp from `lo` to `hi`, each value a `scale` x `scale` block.
pub fn image(path: &Path, title: &str, values: &[f64], marked: &[bool], cols: usize, (lo, hi): (f64, f64), scale: u32) -> Result<()> {
    let rows = values.len() / cols.max(1);
    let (w, h) = (cols as u32 * scale, rows as u32 * scale);
    let root = BitMapBackend::new(path, (w + 20, h + 50)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let (top, body) = root.split_vertically(40);
    top.titled(title, ("sans-serif", 18)).map_err(|e| anyhow!("{e}"))?;
    for (i, v) in values.iter().enumerate() {
        let (r, c) = ((i / cols) as i32, (i % cols) as i32);
        let color = if marked.get(i).copied().unwrap_or(false) {
            RGBColor(214, 39, 40)
        } else if v.is_finite() {
            ramp((v - lo) / (hi - lo).max(1e-9))
        } else {
            BLACK
        };
        let s = scale as i32;
        body.draw(&Rectangle::new([(10 + c * s, r * s), (10 + (c + 1) * s, (r + 1) * s)], color.filled()))
            .map_err(|e| anyhow!("{e}"))?;
    }
    root.present().map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(())
}
