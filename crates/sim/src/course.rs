//! Random terrain courses for collecting templates in simulation: a seeded sequence of
//! bars, gaps, blocks, stairs and rough patches along the path, written as an MJCF
//! scene that includes the robot like the fixed scenes do.

use rand::{Rng, SeedableRng};
use std::fmt::Write;
use std::path::{Path, PathBuf};

/// One obstacle of a course and the stretch of path it occupies.
#[derive(Clone, Debug)]
pub struct Obstacle {
    /// Terrain kind, as named in template sets (bar, gap, block, stairs, rough).
    pub kind: &'static str,
    pub x0: f64,
    pub x1: f64,
}

pub struct Course {
    pub xml: String,
    pub obstacles: Vec<Obstacle>,
}

impl Course {
    /// The terrain kind at path coordinate x (within 0.3 m of an obstacle), or flat.
    pub fn kind_at(&self, x: f64) -> &'static str {
        self.obstacles.iter().find(|o| x >= o.x0 - 0.3 && x <= o.x1 + 0.3).map_or("flat", |o| o.kind)
    }

    /// Write the scene into `dir` and return its path.
    pub fn write(&self, dir: &Path, name: &str) -> std::io::Result<PathBuf> {
        let p = dir.join(format!("{name}.xml"));
        std::fs::write(&p, &self.xml)?;
        Ok(p)
    }
}

/// A scene named `model`: the robot, the shared world, and `obstacles` (MJCF geoms) in
/// the world body. The includes are absolute, so the file may be written anywhere.
pub fn scene_xml(model: &str, obstacles: &str) -> String {
    let models = crate::paths::root().join("models/hyq");
    let mut xml = String::new();
    let _ = writeln!(xml, r#"<mujoco model="{model}">"#);
    let _ = writeln!(xml, r#"  <include file="{}"/>"#, models.join("hyq.xml").display());
    let _ = writeln!(xml, r#"  <include file="{}"/>"#, models.join("scenes/world.xml").display());
    let _ = writeln!(xml, "  <worldbody>");
    xml.push_str(obstacles);
    let _ = writeln!(xml, "  </worldbody>\n</mujoco>");
    xml
}

/// Append an obstacle box (class `obstacle`): centre, yaw about z, half-sizes, m and rad.
#[allow(clippy::too_many_arguments)]
pub fn boxed(xml: &mut String, x: f64, y: f64, z: f64, yaw: f64, sx: f64, sy: f64, sz: f64) {
    let _ = writeln!(
        xml,
        r#"    <geom class="obstacle" pos="{x:.4} {y:.4} {z:.4}" euler="0 0 {yaw:.4}" size="{sx:.4} {sy:.4} {sz:.4}"/>"#
    );
}

/// A seeded course: 5 obstacles from x = 1 m, 1 to 1.5 m apart.
pub fn random(seed: u64) -> Course {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut xml = String::new();
    let mut obstacles = Vec::new();
    let mut x = 1.0;
    for _ in 0..5 {
        let kind = ["bar", "gap", "block", "stairs", "rough"][rng.gen_range(0..5)];
        let start = x;
        match kind {
            "bar" => {
                let (h, w, yaw) = (rng.gen_range(0.04..0.2), rng.gen_range(0.05..0.3), rng.gen_range(-0.5f64..0.5));
                boxed(&mut xml, x + w / 2.0, 0.0, h / 2.0, yaw, w / 2.0, 2.0, h / 2.0);
                x += w;
            }
            "gap" => {
                // A platform, a gap down to the ground, a platform.
                let (h, g, l1, l2) = (rng.gen_range(0.05..0.15), rng.gen_range(0.06..0.2), rng.gen_range(0.5..0.9), rng.gen_range(0.3..0.8));
                boxed(&mut xml, x + l1 / 2.0, 0.0, h / 2.0, 0.0, l1 / 2.0, 2.0, h / 2.0);
                boxed(&mut xml, x + l1 + g + l2 / 2.0, 0.0, h / 2.0, 0.0, l2 / 2.0, 2.0, h / 2.0);
                x += l1 + g + l2;
            }
            "block" => {
                let (h, sx, sy) = (rng.gen_range(0.05..0.25), rng.gen_range(0.1..0.4), rng.gen_range(0.1..0.4));
                let (y, yaw) = (rng.gen_range(-0.4..0.4), rng.gen_range(-1.5f64..1.5));
                boxed(&mut xml, x + sx / 2.0, y, h / 2.0, yaw, sx / 2.0, sy / 2.0, h / 2.0);
                x += sx;
            }
            "stairs" => {
                let (rise, run, n) = (rng.gen_range(0.05..0.12), rng.gen_range(0.25..0.4), rng.gen_range(2..4));
                for k in 0..n {
                    let h = rise * (k + 1) as f64;
                    boxed(&mut xml, x + run * (k as f64 + 0.5), 0.0, h / 2.0, 0.0, run / 2.0, 2.0, h / 2.0);
                }
                x += run * n as f64;
            }
            _ => {
                for _ in 0..40 {
                    let (px, py, h, s) = (x + rng.gen_range(0.0..1.0), rng.gen_range(-0.6..0.6), rng.gen_range(0.01..0.04), rng.gen_range(0.03..0.12));
                    boxed(&mut xml, px, py, h / 2.0, rng.gen_range(0.0..3.0), s, s, h / 2.0);
                }
                x += 1.0;
            }
        }
        obstacles.push(Obstacle { kind, x0: start, x1: x });
        x += rng.gen_range(1.0..1.5);
    }
    Course { xml: scene_xml(&format!("hyq course {seed}"), &xml), obstacles }
}
