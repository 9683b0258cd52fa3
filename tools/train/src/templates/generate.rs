//! Artificial terrain templates: flat and mildly rough ground, bars, gaps, blocks and
//! stairs of several heights and widths at any orientation, in a configurable mix.
//!
//! Each terrain is drawn as a world-frame elevation map (2 cm cells, its own yaw and
//! sub-cell offset, a little sensor noise) and the template is extracted from it with
//! the FMU's own bilinear extraction, so artificial templates look like run-time ones.
//! Template `i` of seed `s` depends only on (s, i): its random stream is its own.

use hyq_foothold::{ElevationMap, Leg, Template, CELL_SIZE};
use nalgebra::{Rotation2, Vector2};
use rand::Rng;
use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::{PI, TAU};

/// The kinds of terrain, with the ids stored in template sets.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Terrain {
    Flat = 0,
    Rough = 1,
    Bar = 2,
    Gap = 3,
    Block = 4,
    Stairs = 5,
}

impl Terrain {
    pub const ALL: [Terrain; 6] = [Terrain::Flat, Terrain::Rough, Terrain::Bar, Terrain::Gap, Terrain::Block, Terrain::Stairs];

    pub fn id(self) -> u8 {
        self as u8
    }

    pub fn name(self) -> &'static str {
        match self {
            Terrain::Flat => "flat",
            Terrain::Rough => "rough",
            Terrain::Bar => "bar",
            Terrain::Gap => "gap",
            Terrain::Block => "block",
            Terrain::Stairs => "stairs",
        }
    }

    pub fn from_name(name: &str) -> Option<Terrain> {
        Self::ALL.into_iter().find(|t| t.name() == name)
    }
}

/// Relative weights of the terrain kinds.
#[derive(Clone, Debug, PartialEq)]
pub struct Mix {
    weights: [f64; Terrain::ALL.len()],
}

impl Default for Mix {
    /// Mostly obstacles, which is where the heuristics have something to say.
    fn default() -> Self {
        Self { weights: [1.0, 2.0, 2.0, 2.0, 2.0, 2.0] }
    }
}

impl std::str::FromStr for Mix {
    type Err = String;

    /// `flat=1,rough=2,bar=2,gap=2,block=2,stairs=2`; kinds not named get weight 0.
    fn from_str(s: &str) -> Result<Self, String> {
        let mut weights = [0.0; Terrain::ALL.len()];
        for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (name, w) = part.split_once('=').ok_or_else(|| format!("mix entry '{part}' is not KIND=WEIGHT"))?;
            let kind = Terrain::from_name(name.trim()).ok_or_else(|| {
                let names: Vec<_> = Terrain::ALL.iter().map(|t| t.name()).collect();
                format!("unknown terrain '{}' (known: {})", name.trim(), names.join(", "))
            })?;
            let w: f64 = w.trim().parse().map_err(|e| format!("mix entry '{part}': {e}"))?;
            if !(w.is_finite() && w >= 0.0) {
                return Err(format!("mix entry '{part}': the weight must be finite and not negative"));
            }
            weights[kind as usize] = w;
        }
        if weights.iter().sum::<f64>() <= 0.0 {
            return Err(format!("mix '{s}' has no positive weight"));
        }
        Ok(Self { weights })
    }
}

impl std::fmt::Display for Mix {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let parts: Vec<String> = Terrain::ALL.iter().map(|t| format!("{}={}", t.name(), self.weights[*t as usize])).collect();
        write!(f, "{}", parts.join(","))
    }
}

impl Mix {
    fn draw(&self, rng: &mut impl Rng) -> Terrain {
        let total: f64 = self.weights.iter().sum();
        let mut x = rng.gen::<f64>() * total;
        for t in Terrain::ALL {
            x -= self.weights[t as usize];
            if x < 0.0 {
                return t;
            }
        }
        // Rounding left a sliver at the top: the last kind with weight.
        *Terrain::ALL.iter().rev().find(|t| self.weights[**t as usize] > 0.0).unwrap_or(&Terrain::Flat)
    }
}

/// Everything that shapes the generated terrain.
#[derive(Clone, Debug, PartialEq)]
pub struct GeneratorConfig {
    pub mix: Mix,
    /// Tallest bar, block or riser, m.
    pub max_height: f64,
    /// Half-width of the uniform height noise on every map cell, m (depth sensors are noisy).
    pub noise: f64,
    /// Share of gaps whose floor was never seen (unknown cells).
    pub unseen_gap_floor: f64,
    /// Lift-off lies this far behind the nominal foothold (the reference ground is there), m.
    pub stride_length: f64,
}

impl Default for GeneratorConfig {
    fn default() -> Self {
        Self {
            mix: Mix::default(),
            max_height: 0.25,
            noise: 0.002,
            unseen_gap_floor: 0.3,
            stride_length: hyq_foothold::HeuristicParams::default().stride_length,
        }
    }
}

impl GeneratorConfig {
    pub fn validate(&self) -> Result<(), String> {
        // Past a metre every obstacle is taller than the leg: the labels would not change.
        if !(0.05..=1.0).contains(&self.max_height) {
            return Err(format!("max height must be within 0.05 .. 1 m, got {}", self.max_height));
        }
        if !(self.noise.is_finite() && (0.0..=0.05).contains(&self.noise)) {
            return Err(format!("noise must be within 0 .. 0.05 m, got {}", self.noise));
        }
        if !(0.0..=1.0).contains(&self.unseen_gap_floor) {
            return Err(format!("unseen gap floor share must be within 0 .. 1, got {}", self.unseen_gap_floor));
        }
        if !(self.stride_length.is_finite() && self.stride_length >= 0.0) {
            return Err(format!("stride length must be finite and not negative, got {}", self.stride_length));
        }
        Ok(())
    }
}

/// One terrain in its own frame: u across the feature (the direction it rises or
/// drops along), v along it.
#[derive(Clone, Copy, Debug)]
enum Shape {
    Flat,
    /// A gentle plane plus a few waves.
    Rough {
        slope: [f64; 2],
        waves: [[f64; 4]; 3],
    },
    Bar {
        width: f64,
        height: f64,
    },
    Gap {
        width: f64,
        depth: f64,
        floor_seen: bool,
    },
    Block {
        length: f64,
        width: f64,
        height: f64,
    },
    Stairs {
        tread: f64,
        riser: f64,
    },
}

impl Shape {
    /// Height at (u, v), m; NaN where nothing was seen.
    fn height(&self, u: f64, v: f64) -> f64 {
        match *self {
            Shape::Flat => 0.0,
            Shape::Rough { slope, waves } => {
                slope[0] * u + slope[1] * v + waves.iter().map(|[ku, kv, phase, amp]| amp * (ku * u + kv * v + phase).sin()).sum::<f64>()
            }
            Shape::Bar { width, height } => {
                if u.abs() < width / 2.0 {
                    height
                } else {
                    0.0
                }
            }
            Shape::Gap { width, depth, floor_seen } => match (u.abs() < width / 2.0, floor_seen) {
                (false, _) => 0.0,
                (true, true) => -depth,
                (true, false) => f64::NAN,
            },
            Shape::Block { length, width, height } => {
                if u.abs() < length / 2.0 && v.abs() < width / 2.0 {
                    height
                } else {
                    0.0
                }
            }
            Shape::Stairs { tread, riser } => riser * (u / tread).floor(),
        }
    }

    fn draw(kind: Terrain, c: &GeneratorConfig, rng: &mut impl Rng) -> Shape {
        match kind {
            Terrain::Flat => Shape::Flat,
            Terrain::Rough => {
                // Mild: a slope under 5 degrees, waves adding up to 1.2 cm at most.
                let slope = [rng.gen_range(-0.08..0.08), rng.gen_range(-0.08..0.08)];
                let total = rng.gen_range(0.002..0.012);
                let waves = std::array::from_fn(|_| {
                    let k = TAU / rng.gen_range(0.04..0.30);
                    let dir = rng.gen_range(0.0..TAU);
                    [k * dir.cos(), k * dir.sin(), rng.gen_range(0.0..TAU), total / 3.0]
                });
                Shape::Rough { slope, waves }
            }
            Terrain::Bar => Shape::Bar { width: rng.gen_range(0.04..0.30), height: rng.gen_range(0.03..c.max_height) },
            Terrain::Gap => Shape::Gap {
                width: rng.gen_range(0.04..0.30),
                depth: rng.gen_range(0.05..0.50),
                floor_seen: rng.gen::<f64>() >= c.unseen_gap_floor,
            },
            Terrain::Block => Shape::Block {
                length: rng.gen_range(0.06..0.40),
                width: rng.gen_range(0.06..0.40),
                height: rng.gen_range(0.03..c.max_height),
            },
            Terrain::Stairs => Shape::Stairs { tread: rng.gen_range(0.10..0.35), riser: rng.gen_range(0.03..c.max_height.min(0.20)) },
        }
    }
}

/// One generated template and the kind of terrain it shows.
#[derive(Clone, Copy, Debug)]
pub struct Generated {
    pub template: Template,
    pub terrain: Terrain,
}

/// Cells per side of the map drawn around each foothold: the template at any yaw
/// (0.2 m from its centre to a corner) with room to spare.
const MAP_CELLS: usize = 36;

/// The generator of a seeded sequence of templates.
#[derive(Clone, Debug)]
pub struct Generator {
    seed: u64,
    config: GeneratorConfig,
}

impl Generator {
    pub fn new(seed: u64, config: GeneratorConfig) -> Result<Self, String> {
        config.validate()?;
        Ok(Self { seed, config })
    }

    /// Template number `index` of this seed.
    pub fn template(&self, index: u64) -> Result<Generated, String> {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(index);
        let c = &self.config;
        let leg = Leg::ALL[rng.gen_range(0..Leg::ALL.len())];
        let terrain = c.mix.draw(&mut rng);
        let shape = Shape::draw(terrain, c, &mut rng);
        // The robot anywhere, facing anywhere; the feature near the foothold, at any angle to the robot.
        let foothold = Vector2::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
        let yaw = rng.gen_range(-PI..PI);
        let feature_angle = yaw + rng.gen_range(0.0..TAU);
        let feature_centre = foothold + Rotation2::new(yaw) * Vector2::new(rng.gen_range(-0.12..0.12), rng.gen_range(-0.12..0.12));
        let world_height = |p: Vector2<f64>| {
            let local = Rotation2::new(-feature_angle) * (p - feature_centre);
            shape.height(local.x, local.y)
        };
        // The map: its own orientation and a sub-cell offset, as a robot-centred map would have.
        let map_yaw = rng.gen_range(-PI..PI);
        let offset = Vector2::new(rng.gen_range(0.0..1.0), rng.gen_range(0.0..1.0)) * CELL_SIZE;
        let half = (MAP_CELLS / 2) as f64 * CELL_SIZE;
        let origin = foothold - Rotation2::new(map_yaw) * (Vector2::new(half, half) - offset);
        let mut heights = vec![0.0f32; MAP_CELLS * MAP_CELLS];
        for i in 0..MAP_CELLS {
            for j in 0..MAP_CELLS {
                let p = origin + Rotation2::new(map_yaw) * Vector2::new(i as f64, j as f64) * CELL_SIZE;
                let noise = if c.noise > 0.0 { rng.gen_range(-c.noise..=c.noise) } else { 0.0 };
                heights[i * MAP_CELLS + j] = (world_height(p) + noise) as f32;
            }
        }
        // Heights are measured from the ground the foot lifted off from.
        let lift_off = foothold - Rotation2::new(yaw) * Vector2::new(c.stride_length, 0.0);
        let reference = Some(world_height(lift_off)).filter(|h| h.is_finite()).unwrap_or(0.0);
        let map = ElevationMap::new([origin.x, origin.y], map_yaw, CELL_SIZE, MAP_CELLS, MAP_CELLS, &heights).map_err(|e| e.to_string())?;
        let template = Template::extract(&map, leg, [foothold.x, foothold.y], yaw, reference);
        Ok(Generated { template, terrain })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_gives_the_same_templates() {
        let g = Generator::new(7, GeneratorConfig::default()).unwrap();
        let bits = |t: &Template| t.heights.iter().flatten().map(|h| h.to_bits()).collect::<Vec<_>>();
        for i in [0, 1, 99] {
            assert_eq!(bits(&g.template(i).unwrap().template), bits(&g.template(i).unwrap().template));
        }
        assert_ne!(bits(&g.template(0).unwrap().template), bits(&g.template(1).unwrap().template));
        let other = Generator::new(8, GeneratorConfig::default()).unwrap();
        assert_ne!(bits(&g.template(0).unwrap().template), bits(&other.template(0).unwrap().template));
    }

    #[test]
    fn templates_show_their_terrain() {
        let mix = |m: &str| GeneratorConfig { mix: m.parse().unwrap(), noise: 0.0, ..Default::default() };
        let g = Generator::new(3, mix("flat=1")).unwrap();
        for i in 0..20 {
            let t = g.template(i).unwrap();
            assert_eq!(t.terrain, Terrain::Flat);
            assert!(t.template.heights.iter().flatten().all(|h| h.abs() < 1e-6));
        }
        let g = Generator::new(3, mix("block=1,bar=1")).unwrap();
        let tallest = (0..200).map(|i| g.template(i).unwrap().template.max_height().unwrap()).fold(0.0, f64::max);
        assert!(tallest > 0.2, "obstacles up to at least 20 cm, got {tallest}");
        let g = Generator::new(3, GeneratorConfig { unseen_gap_floor: 1.0, ..mix("gap=1") }).unwrap();
        let unknown = (0..50).filter(|&i| g.template(i).unwrap().template.heights.iter().flatten().any(|h| h.is_nan())).count();
        assert!(unknown > 10, "gaps with unseen floors leave unknown cells ({unknown} of 50)");
        let g = Generator::new(3, mix("rough=1")).unwrap();
        for i in 0..50 {
            let t = g.template(i).unwrap().template;
            let h: Vec<f32> = t.heights.iter().flatten().copied().collect();
            let spread = h.iter().cloned().fold(f32::MIN, f32::max) - h.iter().cloned().fold(f32::MAX, f32::min);
            assert!(spread < 0.1, "mildly rough, got a spread of {spread} m");
        }
    }

    #[test]
    fn mixes_parse_and_refuse_nonsense() {
        let m: Mix = "bar=2, gap=1".parse().unwrap();
        assert_eq!(m.to_string(), "flat=0,rough=0,bar=2,gap=1,block=0,stairs=0");
        assert_eq!(m.to_string().parse::<Mix>().unwrap(), m);
        assert!("hill=1".parse::<Mix>().unwrap_err().contains("unknown terrain"));
        assert!("bar".parse::<Mix>().is_err());
        assert!("bar=-1".parse::<Mix>().is_err());
        assert!("bar=0".parse::<Mix>().is_err());
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        assert!((0..100).all(|_| matches!(m.draw(&mut rng), Terrain::Bar | Terrain::Gap)));
    }
}
