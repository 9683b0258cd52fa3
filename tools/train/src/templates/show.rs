//! A picture of one evaluated template, after the paper's Fig. 2: the heights, the cells
//! each criterion rejects, the safe cells, the optimal one, the nominal swing, and the
//! leg at touchdown (top view, and a side view through the chosen foothold).

use anyhow::{anyhow, Result};
use hyq_foothold::nominal::Touchdown;
use hyq_foothold::{Cell, Criterion, Evaluation, Heuristic, Template, CELL_SIZE, TEMPLATE_SIZE};
use nalgebra::Vector3;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

trait Drawn<T> {
    fn drawn(self) -> Result<T>;
}

impl<T, E: std::fmt::Display> Drawn<T> for std::result::Result<T, E> {
    fn drawn(self) -> Result<T> {
        self.map_err(|e| anyhow!("drawing failed: {e}"))
    }
}

const UNKNOWN: RGBColor = RGBColor(170, 190, 215);
const SAFE: RGBColor = RGBColor(220, 0, 0);
const OPTIMAL: RGBColor = RGBColor(0, 60, 255);
const SWING: RGBColor = RGBColor(0, 170, 0);

/// Colour and quadrant of the cell where each criterion's mark goes (margin: the centre).
fn mark(c: Criterion) -> (RGBColor, (f64, f64)) {
    let q = CELL_SIZE / 4.0;
    match c {
        Criterion::Unknown => (UNKNOWN, (0.0, 0.0)),
        Criterion::Roughness => (RGBColor(255, 140, 0), (-q, q)),
        Criterion::FrontalCollision => (RGBColor(255, 0, 255), (q, q)),
        Criterion::ShinCollision => (RGBColor(0, 200, 255), (-q, -q)),
        Criterion::Reachability => (RGBColor(255, 230, 0), (q, -q)),
        Criterion::SafetyMargin => (RGBColor(255, 150, 150), (0.0, 0.0)),
    }
}

/// Grey ramp, dark low and light high, so the coloured marks stand out.
fn height_colour(h: f64, lo: f64, hi: f64) -> RGBColor {
    let t = ((h - lo) / (hi - lo)).clamp(0.0, 1.0);
    let v = (40.0 + 195.0 * t) as u8;
    RGBColor(v, v, v)
}

/// Everything drawn, in the template frame.
struct Scene<'a> {
    template: &'a Template,
    evaluation: &'a Evaluation,
    /// The foothold drawn: the optimal cell, else the nominal one.
    foothold: Cell,
    touchdown: Option<Touchdown>,
    swing: Vec<Vector3<f64>>,
    base: Vector3<f64>,
    foot_radius: f64,
    heights: (f64, f64),
}

pub fn draw(path: &Path, title: &str, template: &Template, heuristic: &Heuristic) -> Result<Evaluation> {
    let evaluation = heuristic.evaluate(template);
    let foothold = evaluation.optimal.unwrap_or(Cell::CENTRE);
    let motion = heuristic.motion();
    let touchdown = heuristic.touchdown(template, foothold);
    let swing = touchdown.map(|td| motion.swing(&td.foot).polyline().collect()).unwrap_or_default();
    let known: Vec<f64> = Cell::all().filter_map(|c| template.height(c)).collect();
    let lo = known.iter().copied().fold(0.0, f64::min);
    let hi = known.iter().copied().fold(0.0, f64::max).max(lo + 0.01);
    let scene = Scene {
        template,
        evaluation: &evaluation,
        foothold,
        touchdown,
        swing,
        base: motion.base(template.leg),
        foot_radius: motion.foot_radius(),
        heights: (lo, hi),
    };
    let root = BitMapBackend::new(path, (1400, 800)).into_drawing_area();
    root.fill(&WHITE).drawn()?;
    let (header, rest) = root.split_vertically(40);
    let (main, legend) = rest.split_vertically(690);
    let (left, right) = main.split_horizontally(700);
    header.draw(&Text::new(title.to_string(), (20, 10), ("sans-serif", 22).into_font())).drawn()?;
    top_view(&left, &scene)?;
    side_view(&right, &scene)?;
    draw_legend(&legend, &scene)?;
    root.present().map_err(|e| anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(evaluation)
}

fn top_view(area: &DrawingArea<BitMapBackend, Shift>, s: &Scene) -> Result<()> {
    let e = (TEMPLATE_SIZE as f64 / 2.0) * CELL_SIZE;
    let mut chart = ChartBuilder::on(area)
        .caption("top view (x forward, y left)", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(-e..e, -e..e)
        .drawn()?;
    chart.configure_mesh().disable_mesh().x_desc("x (m)").y_desc("y (m)").draw().drawn()?;
    let half = CELL_SIZE / 2.0;
    let (lo, hi) = s.heights;
    chart
        .draw_series(Cell::all().map(|c| {
            let p = c.position();
            let colour = s.template.height(c).map_or(UNKNOWN, |h| height_colour(h, lo, hi));
            Rectangle::new([(p.x - half, p.y - half), (p.x + half, p.y + half)], colour.filled())
        }))
        .drawn()?;
    let q = CELL_SIZE / 4.0 * 0.8;
    for crit in [Criterion::Roughness, Criterion::FrontalCollision, Criterion::ShinCollision, Criterion::Reachability] {
        let (colour, (dx, dy)) = mark(crit);
        let cells = Cell::all().filter(|&c| s.evaluation.rejects(c, crit));
        chart
            .draw_series(cells.map(|c| {
                let p = c.position();
                Rectangle::new([(p.x + dx - q, p.y + dy - q), (p.x + dx + q, p.y + dy + q)], colour.filled())
            }))
            .drawn()?;
    }
    let (margin, _) = mark(Criterion::SafetyMargin);
    let only_margin = Cell::all().filter(|&c| s.evaluation.rejected[c.index()] == Criterion::SafetyMargin.bit());
    chart
        .draw_series(only_margin.map(|c| {
            let p = c.position();
            Rectangle::new([(p.x - q, p.y - q), (p.x + q, p.y + q)], margin.stroke_width(2))
        }))
        .drawn()?;
    let inside = |p: &Vector3<f64>| p.x.abs() <= e && p.y.abs() <= e;
    chart.draw_series(LineSeries::new(s.swing.iter().filter(|p| inside(p)).map(|p| (p.x, p.y)), SWING.stroke_width(2))).drawn()?;
    chart
        .draw_series(Cell::all().filter(|&c| s.evaluation.is_safe(c)).map(|c| {
            let p = c.position();
            Circle::new((p.x, p.y), 8, SAFE.stroke_width(2))
        }))
        .drawn()?;
    if let Some(best) = s.evaluation.optimal {
        let p = best.position();
        chart.draw_series(std::iter::once(Circle::new((p.x, p.y), 11, OPTIMAL.filled()))).drawn()?;
    }
    // The leg from above, where it lies over the template.
    if let Some(td) = &s.touchdown {
        let chain = [td.joints[0], td.joints[1], td.joints[2], td.foot];
        for w in chain.windows(2) {
            if inside(&w[0]) && inside(&w[1]) {
                chart.draw_series(LineSeries::new([(w[0].x, w[0].y), (w[1].x, w[1].y)], BLACK.stroke_width(3))).drawn()?;
            }
        }
        let shown: Vec<(f64, f64)> = chain[..3].iter().filter(|p| inside(p)).map(|p| (p.x, p.y)).collect();
        draw_joints(&mut chart, &shown)?;
    }
    Ok(())
}

type Chart<'a, 'b> = ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Joints: white circles ringed in black.
fn draw_joints(chart: &mut Chart, points: &[(f64, f64)]) -> Result<()> {
    chart.draw_series(points.iter().map(|&p| Circle::new(p, 6, WHITE.filled()))).drawn()?;
    chart.draw_series(points.iter().map(|&p| Circle::new(p, 6, BLACK.stroke_width(2)))).drawn()?;
    Ok(())
}

fn side_view(area: &DrawingArea<BitMapBackend, Shift>, s: &Scene) -> Result<()> {
    let e = (TEMPLATE_SIZE as f64 / 2.0) * CELL_SIZE;
    let (lo, hi) = s.heights;
    let lift_off = s.swing.first().map_or(-e, |p| p.x);
    let mut points: Vec<Vector3<f64>> = s.swing.clone();
    if let Some(td) = &s.touchdown {
        points.extend(td.joints);
    }
    let mut x0 = points.iter().map(|p| p.x).fold(lift_off.min(-e), f64::min) - 0.03;
    let mut x1 = points.iter().map(|p| p.x).fold(e, f64::max) + 0.03;
    let z0 = lo.min(-0.05) - 0.03;
    let z1 = points.iter().map(|p| p.z).fold(hi, f64::max).max(s.base.z) + 0.05;
    // Equal scales on both axes, so the leg looks like the leg: widen x to the plot's shape.
    let (w, h) = area.dim_in_pixel();
    let aspect = (w as f64 - 75.0) / (h as f64 - 90.0);
    let widen = ((z1 - z0) * aspect - (x1 - x0)).max(0.0) / 2.0;
    (x0, x1) = (x0 - widen, x1 + widen);
    let mut chart = ChartBuilder::on(area)
        .caption(format!("side view through y = {:+.2} m (column {})", s.foothold.position().y, s.foothold.col), ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(x0..x1, z0..z1)
        .drawn()?;
    chart.configure_mesh().disable_mesh().x_desc("x (m)").y_desc("z above the reference (m)").draw().drawn()?;
    // The ground the swing starts from, assumed at the reference beyond the template.
    chart.draw_series(std::iter::once(Rectangle::new([(x0, z0), (-e, 0.0)], RGBColor(225, 225, 225).filled()))).drawn()?;
    let half = CELL_SIZE / 2.0;
    let column = (0..TEMPLATE_SIZE).filter_map(|row| Cell::new(row, s.foothold.col));
    chart
        .draw_series(column.map(|c| {
            let x = c.position().x;
            match s.template.height(c) {
                Some(h) => Rectangle::new([(x - half, z0), (x + half, h)], height_colour(h, lo, hi).filled()),
                None => Rectangle::new([(x - half, z0), (x + half, z1)], UNKNOWN.mix(0.4).filled()),
            }
        }))
        .drawn()?;
    chart.draw_series(LineSeries::new(s.swing.iter().map(|p| (p.x, p.z)), SWING.stroke_width(2))).drawn()?;
    if let Some(td) = &s.touchdown {
        let base = (s.base.x, s.base.z);
        let chain = [
            base,
            (td.joints[0].x, td.joints[0].z),
            (td.joints[1].x, td.joints[1].z),
            (td.joints[2].x, td.joints[2].z),
            (td.foot.x, td.foot.z),
        ];
        if base.0 >= x0 && base.0 <= x1 {
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(base.0 - 0.01, base.1 - 0.01), (base.0 + 0.01, base.1 + 0.01)],
                    BLACK.filled(),
                )))
                .drawn()?;
        }
        chart.draw_series(LineSeries::new(chain[1..].iter().copied(), BLACK.stroke_width(3))).drawn()?;
        draw_joints(&mut chart, &chain[1..4])?;
        // The foot sphere, to scale.
        let r = s.foot_radius;
        let foot = (0..=24).map(|k| {
            let a = k as f64 / 24.0 * std::f64::consts::TAU;
            (td.foot.x + r * a.cos(), td.foot.z + r * a.sin())
        });
        let colour = if s.evaluation.optimal.is_some() { OPTIMAL } else { SAFE };
        chart.draw_series(std::iter::once(Polygon::new(foot.collect::<Vec<_>>(), colour.filled()))).drawn()?;
    }
    Ok(())
}

fn draw_legend(area: &DrawingArea<BitMapBackend, Shift>, s: &Scene) -> Result<()> {
    let font = ("sans-serif", 16).into_font();
    let mut x = 20;
    // Each key drawn as it appears in the plots.
    enum Key {
        Square,
        HollowSquare,
        Ring,
        Disc,
        Line,
    }
    let mut item = |area: &DrawingArea<BitMapBackend, Shift>, colour: RGBColor, key: Key, label: String| -> Result<()> {
        match key {
            Key::Square => area.draw(&Rectangle::new([(x, 12), (x + 16, 28)], colour.filled())),
            Key::HollowSquare => area.draw(&Rectangle::new([(x, 12), (x + 16, 28)], colour.stroke_width(2))),
            Key::Ring => area.draw(&Circle::new((x + 8, 20), 8, colour.stroke_width(2))),
            Key::Disc => area.draw(&Circle::new((x + 8, 20), 9, colour.filled())),
            Key::Line => area.draw(&PathElement::new(vec![(x, 20), (x + 16, 20)], colour.stroke_width(3))),
        }
        .drawn()?;
        area.draw(&Text::new(label.clone(), (x + 22, 12), font.clone())).drawn()?;
        x += 30 + 8 * label.len() as i32;
        Ok(())
    };
    for c in [Criterion::Unknown, Criterion::Roughness, Criterion::FrontalCollision, Criterion::ShinCollision, Criterion::Reachability] {
        item(area, mark(c).0, Key::Square, c.name().replace('_', " "))?;
    }
    item(area, mark(Criterion::SafetyMargin).0, Key::HollowSquare, "safety margin only".into())?;
    item(area, SAFE, Key::Ring, "safe".into())?;
    item(area, OPTIMAL, Key::Disc, "optimal".into())?;
    item(area, SWING, Key::Line, "nominal swing".into())?;
    let (lo, hi) = s.heights;
    let ramp = (0..100).map(|k| {
        let h = lo + (hi - lo) * k as f64 / 99.0;
        Rectangle::new([(20 + 3 * k, 45), (23 + 3 * k, 60)], height_colour(h, lo, hi).filled())
    });
    for r in ramp {
        area.draw(&r).drawn()?;
    }
    let text = format!("height {:+.3} m .. {:+.3} m above the reference", lo, hi);
    area.draw(&Text::new(text, (330, 45), font.clone())).drawn()?;
    let verdict = match s.evaluation.optimal {
        Some(c) => format!("optimal cell (row {}, col {}), correction ({:+.2}, {:+.2}) m", c.row, c.col, c.position().x, c.position().y),
        None => "no safe cell: the controller keeps the nominal foothold".into(),
    };
    area.draw(&Text::new(verdict, (760, 45), font)).drawn()?;
    Ok(())
}
