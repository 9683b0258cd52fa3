//! The course families of a study as MJCF scenes generated in memory: boxes laid out
//! along the course's own axis from 1 m ahead of the start (where the paper's course
//! starts, `models/hyq/scenes/gap.xml`), then turned by the course's yaw about the start.

use crate::course::{boxed, scene_xml};

/// Where every course begins, along its axis, m.
pub const COURSE_START: f64 = 1.0;
/// Obstacles that span the path reach this far to each side of its axis, m.
const HALF_WIDTH: f64 = 2.0;

/// A pallet, then `gaps` times a gap down to the ground and a beam, all `height` high.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GapCourse {
    pub height: f64,
    pub pallet: f64,
    pub gap: f64,
    pub beam: f64,
    pub gaps: usize,
}

/// `rows` rows of 5 square stones (`size` wide, `spacing` apart, `height` high) centred on
/// the path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StoneField {
    pub height: f64,
    pub size: f64,
    pub spacing: f64,
    pub rows: usize,
}

/// `steps` steps up (`rise`, `run`), a `landing`, and as many down.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stairs {
    pub rise: f64,
    pub run: f64,
    pub steps: usize,
    pub landing: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Course {
    Gap(GapCourse),
    Stones(StoneField),
    Stairs(Stairs),
}

/// A box in the course frame: centre (along, across, up) and half-sizes, m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Block {
    pub centre: [f64; 3],
    pub half: [f64; 3],
}

impl Block {
    /// The box spanning [u0, u1] along the path, [v0, v1] across it, from the ground to `top`.
    fn span(u0: f64, u1: f64, v0: f64, v1: f64, top: f64) -> Self {
        Self { centre: [(u0 + u1) / 2.0, (v0 + v1) / 2.0, top / 2.0], half: [(u1 - u0) / 2.0, (v1 - v0) / 2.0, top / 2.0] }
    }
}

impl Course {
    /// The course's boxes, course frame (boxes of zero height are left out).
    pub fn blocks(&self) -> Vec<Block> {
        let mut b = Vec::new();
        let mut u = COURSE_START;
        match *self {
            Course::Gap(g) => {
                b.push(Block::span(u, u + g.pallet, -HALF_WIDTH, HALF_WIDTH, g.height));
                u += g.pallet;
                for _ in 0..g.gaps {
                    u += g.gap;
                    b.push(Block::span(u, u + g.beam, -HALF_WIDTH, HALF_WIDTH, g.height));
                    u += g.beam;
                }
            }
            Course::Stones(s) => {
                let pitch = s.size + s.spacing;
                for i in 0..s.rows {
                    let u0 = u + i as f64 * pitch;
                    for j in -2..=2 {
                        let v = j as f64 * pitch;
                        b.push(Block::span(u0, u0 + s.size, v - s.size / 2.0, v + s.size / 2.0, s.height));
                    }
                }
            }
            Course::Stairs(s) => {
                for k in 1..=s.steps {
                    b.push(Block::span(u, u + s.run, -HALF_WIDTH, HALF_WIDTH, s.rise * k as f64));
                    u += s.run;
                }
                b.push(Block::span(u, u + s.landing, -HALF_WIDTH, HALF_WIDTH, s.rise * s.steps as f64));
                u += s.landing;
                for k in (1..s.steps).rev() {
                    b.push(Block::span(u, u + s.run, -HALF_WIDTH, HALF_WIDTH, s.rise * k as f64));
                    u += s.run;
                }
            }
        }
        b.retain(|x| x.half.iter().all(|h| *h > 0.0));
        b
    }

    /// The far end of the course along its axis, from the start, m: the trunk past it has
    /// crossed.
    pub fn length(&self) -> f64 {
        match *self {
            Course::Gap(g) => COURSE_START + g.pallet + g.gaps as f64 * (g.gap + g.beam),
            Course::Stones(s) => COURSE_START + s.rows as f64 * (s.size + s.spacing) - s.spacing,
            Course::Stairs(s) => COURSE_START + s.run * (2 * s.steps - 1) as f64 + s.landing,
        }
    }

    /// The scene: the robot, the shared world and the course turned by `yaw` (rad) about
    /// the start.
    pub fn scene(&self, name: &str, yaw: f64) -> String {
        let (c, s) = (yaw.cos(), yaw.sin());
        let mut xml = String::new();
        for b in self.blocks() {
            let [u, v, z] = b.centre;
            boxed(&mut xml, c * u - s * v, s * u + c * v, z, yaw, b.half[0], b.half[1], b.half[2]);
        }
        scene_xml(name, &xml)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_course_is_the_gap_scene() {
        let g = Course::Gap(GapCourse { height: 0.15, pallet: 0.9, gap: 0.1, beam: 0.3, gaps: 1 });
        let b = g.blocks();
        // models/hyq/scenes/gap.xml: pallet centre 1.45, half 0.45; beam centre 2.15, half 0.15.
        assert_eq!(b.len(), 2);
        assert!((b[0].centre[0] - 1.45).abs() < 1e-12 && (b[0].half[0] - 0.45).abs() < 1e-12);
        assert!((b[1].centre[0] - 2.15).abs() < 1e-12 && (b[1].half[0] - 0.15).abs() < 1e-12);
        assert!((b[1].centre[2] - 0.075).abs() < 1e-12);
        assert!((g.length() - 2.3).abs() < 1e-12);
    }

    #[test]
    fn stairs_go_up_and_down_and_stones_leave_cracks() {
        let s = Course::Stairs(Stairs { rise: 0.1, run: 0.3, steps: 3, landing: 0.8 });
        let tops: Vec<f64> = s.blocks().iter().map(|b| 2.0 * b.half[2]).collect();
        assert_eq!(tops.len(), 6);
        for (t, want) in tops.iter().zip([0.1, 0.2, 0.3, 0.3, 0.2, 0.1]) {
            assert!((t - want).abs() < 1e-12, "{tops:?}");
        }
        let end = s.blocks().iter().map(|b| b.centre[0] + b.half[0]).fold(0.0, f64::max);
        assert!((end - s.length()).abs() < 1e-12);
        let f = Course::Stones(StoneField { height: 0.15, size: 0.3, spacing: 0.08, rows: 4 });
        let b = f.blocks();
        assert_eq!(b.len(), 20);
        let end = b.iter().map(|b| b.centre[0] + b.half[0]).fold(0.0, f64::max);
        assert!((end - f.length()).abs() < 1e-12);
        // Neighbouring stones leave the crack between them.
        assert!((b[5].centre[0] - b[0].centre[0] - 0.38).abs() < 1e-12);
        assert!((b[1].centre[1] - b[0].centre[1] - 0.38).abs() < 1e-12);
    }

    #[test]
    fn the_yaw_turns_the_course_about_the_start() {
        let g = Course::Gap(GapCourse { height: 0.15, pallet: 0.9, gap: 0.1, beam: 0.3, gaps: 1 });
        let xml = g.scene("t", std::f64::consts::FRAC_PI_2);
        // The pallet's centre (1.45, 0) lands at (0, 1.45).
        assert!(xml.contains(r#"pos="-0.0000 1.4500 0.0750" euler="0 0 1.5708""#) || xml.contains(r#"pos="0.0000 1.4500 0.0750" euler="0 0 1.5708""#), "{xml}");
    }
}
