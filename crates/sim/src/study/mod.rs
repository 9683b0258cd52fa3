//! Monte-Carlo studies: a study file (TOML) names a course family and distributions over
//! its dimensions, the robot, the command, the perception and the start pose, the
//! correction modes to compare, a number of trials and a seed. Trial k's sample depends
//! only on (seed, k) ([`Study::sample`]); its scene is generated in memory from the sample
//! ([`families`]) and run once per mode ([`trial`]); [`stats`] holds the intervals and the
//! paired test, [`table`] the Parquet rows.

pub mod families;
pub mod stats;
pub mod table;
pub mod trial;

use anyhow::{bail, Context, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// A sampled quantity: a fixed value, or uniform over [low, high].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Dist {
    Fixed(f64),
    Uniform([f64; 2]),
}

impl Dist {
    /// One draw. A fixed value still consumes a draw, so that fixing one factor never
    /// shifts the others' samples.
    pub fn draw(&self, rng: &mut ChaCha8Rng) -> f64 {
        let u: f64 = rng.gen();
        match *self {
            Dist::Fixed(v) => v,
            Dist::Uniform([a, b]) => a + (b - a) * u,
        }
    }

    /// One integer draw, uniform over the integers of [low, high].
    pub fn draw_count(&self, rng: &mut ChaCha8Rng) -> usize {
        let u: f64 = rng.gen();
        match *self {
            Dist::Fixed(v) => v.round() as usize,
            Dist::Uniform([a, b]) => {
                let (a, b) = (a.round(), b.round());
                (a + ((b - a + 1.0) * u).floor().min(b - a)) as usize
            }
        }
    }

    fn bounds(&self) -> [f64; 2] {
        match *self {
            Dist::Fixed(v) => [v, v],
            Dist::Uniform(r) => r,
        }
    }

    /// An error naming `what` unless every value lies in [min, max] and low <= high.
    fn check(&self, what: &str, min: f64, max: f64) -> Result<()> {
        let [a, b] = self.bounds();
        if !(a.is_finite() && b.is_finite()) || a > b || a < min || b > max {
            bail!("{what} = {self:?}: must be a number or [low, high] with {min} <= low <= high <= {max}");
        }
        Ok(())
    }

    /// True when the value varies between trials (a factor worth plotting).
    pub fn varies(&self) -> bool {
        let [a, b] = self.bounds();
        a < b
    }
}

/// The course families.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Family {
    /// The paper's course: a pallet, then gaps down to the ground each followed by a beam.
    Gap,
    /// A field of square stones with cracks down to the ground between them.
    Stones,
    /// Stairs up to a landing and down again.
    Stairs,
    /// Each trial one of the three above, drawn uniformly.
    Mixed,
}

impl Family {
    pub fn name(self) -> &'static str {
        match self {
            Family::Gap => "gap",
            Family::Stones => "stones",
            Family::Stairs => "stairs",
            Family::Mixed => "mixed",
        }
    }
}

fn d(v: f64) -> Dist {
    Dist::Fixed(v)
}

/// The gap course's dimensions, m (the paper's: 15 cm high, 90 cm pallet, 10 cm gap,
/// 30 cm beam).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GapSpec {
    pub height: Dist,
    pub pallet: Dist,
    pub gap: Dist,
    pub beam: Dist,
    /// Number of gap + beam pairs after the pallet.
    pub gaps: Dist,
}

impl Default for GapSpec {
    fn default() -> Self {
        Self { height: d(0.15), pallet: d(0.9), gap: d(0.1), beam: d(0.3), gaps: d(1.0) }
    }
}

/// Stepping stones: square tops of `size`, `spacing` apart (the crack), m; `rows` along
/// the path, 5 across it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StonesSpec {
    pub height: Dist,
    pub size: Dist,
    pub spacing: Dist,
    pub rows: Dist,
}

impl Default for StonesSpec {
    fn default() -> Self {
        Self { height: d(0.15), size: d(0.3), spacing: d(0.08), rows: d(6.0) }
    }
}

/// Stairs: `steps` of `rise` and `run` up, a `landing`, as many down, m.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StairsSpec {
    pub rise: Dist,
    pub run: Dist,
    pub steps: Dist,
    pub landing: Dist,
}

impl Default for StairsSpec {
    fn default() -> Self {
        Self { rise: d(0.08), run: d(0.35), steps: d(3.0), landing: d(0.8) }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CourseSpec {
    pub family: Family,
    #[serde(default)]
    pub gap: GapSpec,
    #[serde(default)]
    pub stones: StonesSpec,
    #[serde(default)]
    pub stairs: StairsSpec,
    /// The course's yaw to the start heading, deg.
    #[serde(default = "zero")]
    pub yaw_deg: Dist,
    /// Coefficient of sliding friction of the feet on the terrain (both sides of the contact).
    #[serde(default = "nominal_friction")]
    pub friction: Dist,
}

fn zero() -> Dist {
    d(0.0)
}
fn one() -> Dist {
    d(1.0)
}
fn nominal_friction() -> Dist {
    d(NOMINAL_FRICTION)
}

/// The models' sliding friction (models/hyq: feet and terrain).
pub const NOMINAL_FRICTION: f64 = 0.9;

/// The robot's variations: a payload (a 30 x 20 x 10 cm box of uniform density on the
/// trunk, its centre at (payload_x, payload_y, 0.1) m in the trunk frame) and dry friction
/// in every leg joint, N m.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotSpec {
    pub payload_kg: Dist,
    pub payload_x: Dist,
    pub payload_y: Dist,
    pub joint_friction: Dist,
}

impl Default for RobotSpec {
    fn default() -> Self {
        Self { payload_kg: d(0.0), payload_x: d(0.0), payload_y: d(0.0), joint_friction: d(0.0) }
    }
}

/// The velocity command: forward m/s, yaw rate rad/s.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CommandSpec {
    pub vx: Dist,
    pub yaw_rate: Dist,
}

impl Default for CommandSpec {
    fn default() -> Self {
        Self { vx: d(0.5), yaw_rate: d(0.0) }
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PerceptionKind {
    /// The exact terrain.
    #[default]
    Exact,
    /// The depth camera and the map the robot builds ([`crate::perception`]).
    Camera,
}

/// The perception: with the camera, its noise and the pose drift as multiples of the
/// nominal models; the controller's safety margin (m; default: the one the map asks for,
/// the FMU's 4 cm with the exact map, 6 cm with the camera's).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerceptionSpec {
    #[serde(default)]
    pub mode: PerceptionKind,
    #[serde(default = "one")]
    pub noise: Dist,
    #[serde(default = "one")]
    pub drift: Dist,
    #[serde(default)]
    pub safety_margin: Option<f64>,
}

impl Default for PerceptionSpec {
    fn default() -> Self {
        Self { mode: PerceptionKind::Exact, noise: one(), drift: one(), safety_margin: None }
    }
}

/// The start pose's offset from the keyframe: m, m, deg.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StartSpec {
    pub x: Dist,
    pub y: Dist,
    pub yaw_deg: Dist,
}

impl Default for StartSpec {
    fn default() -> Self {
        Self { x: Dist::Uniform([-0.02, 0.02]), y: Dist::Uniform([-0.02, 0.02]), yaw_deg: Dist::Uniform([-3.0, 3.0]) }
    }
}

/// The feet's contact model where a study changes the shipped one (condim 3: sliding
/// friction only; elliptic cones; impratio 100): the foot geoms' contact dimension
/// (3 sliding only, 4 and torsion, 6 and rolling; MuJoCo takes the larger of a contact's
/// two geoms, and the terrain's are 3), the friction cone, and the ratio of the frictional
/// to the normal constraint's impedance (MuJoCo's `impratio`: above 1 friction holds
/// harder against slip, for more solver work; it acts with elliptic cones).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContactSpec {
    pub condim: Option<i32>,
    pub cone: Option<Cone>,
    pub impratio: Option<f64>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Cone {
    Pyramidal,
    Elliptic,
}

/// A correction mode by name and its `correction.mode` value.
pub const MODES: [(&str, f64); 3] = [("off", 0.0), ("cnn", 1.0), ("heuristic", 2.0)];

/// A study file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Study {
    pub name: String,
    pub seed: u64,
    pub trials: u64,
    /// Correction modes to compare on the same samples: off, cnn, heuristic.
    pub modes: Vec<String>,
    /// Simulated time per trial, s; default: the settling time and 1.5 times what the
    /// course takes at the commanded speed.
    #[serde(default)]
    pub duration: Option<f64>,
    pub course: CourseSpec,
    #[serde(default)]
    pub robot: RobotSpec,
    #[serde(default)]
    pub command: CommandSpec,
    #[serde(default)]
    pub perception: PerceptionSpec,
    #[serde(default)]
    pub start: StartSpec,
    #[serde(default)]
    pub contact: ContactSpec,
}

/// Metrics ignore the first seconds (the drop and the start of the gait), as `hyq run` does.
pub const SETTLE_S: f64 = 2.0;

impl Study {
    pub fn parse(text: &str) -> Result<Self> {
        let s: Study = toml::from_str(text).map_err(|e| anyhow::anyhow!("{e}"))?;
        s.check()?;
        Ok(s)
    }

    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read the study file {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("study file {}", path.display()))
    }

    /// Every value in its range, every mode known: a study that cannot run stops here,
    /// before its first trial.
    pub fn check(&self) -> Result<()> {
        // The name is the default output folder's (out/study/NAME): one plain component.
        let plain = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '-' || c == '.';
        if !self.name.chars().all(plain) || !self.name.starts_with(|c: char| c.is_ascii_alphanumeric()) {
            bail!("name = {:?}: letters, digits, '_', '-' and '.', starting with a letter or digit (it names the output folder)", self.name);
        }
        if self.modes.is_empty() {
            bail!("modes: name at least one of off, cnn, heuristic");
        }
        for m in &self.modes {
            if mode_value(m).is_none() {
                bail!("modes: unknown mode '{m}' (off, cnn, heuristic)");
            }
            if self.modes.iter().filter(|x| *x == m).count() > 1 {
                bail!("modes: '{m}' is named twice");
            }
        }
        if self.trials == 0 {
            bail!("trials must be at least 1");
        }
        if let Some(t) = self.duration {
            if !(t.is_finite() && t > SETTLE_S && t <= 600.0) {
                bail!("duration = {t}: must be more than {SETTLE_S} s and at most 600 s");
            }
        }
        let c = &self.course;
        c.gap.height.check("course.gap.height", 0.0, 0.5)?;
        c.gap.pallet.check("course.gap.pallet", 0.1, 5.0)?;
        c.gap.gap.check("course.gap.gap", 0.0, 1.0)?;
        c.gap.beam.check("course.gap.beam", 0.05, 5.0)?;
        c.gap.gaps.check("course.gap.gaps", 1.0, 10.0)?;
        c.stones.height.check("course.stones.height", 0.0, 0.5)?;
        c.stones.size.check("course.stones.size", 0.05, 1.0)?;
        c.stones.spacing.check("course.stones.spacing", 0.0, 0.5)?;
        c.stones.rows.check("course.stones.rows", 1.0, 30.0)?;
        c.stairs.rise.check("course.stairs.rise", 0.0, 0.3)?;
        c.stairs.run.check("course.stairs.run", 0.1, 2.0)?;
        c.stairs.steps.check("course.stairs.steps", 1.0, 20.0)?;
        c.stairs.landing.check("course.stairs.landing", 0.1, 5.0)?;
        c.yaw_deg.check("course.yaw_deg", -90.0, 90.0)?;
        c.friction.check("course.friction", 0.05, 2.0)?;
        let r = &self.robot;
        r.payload_kg.check("robot.payload_kg", 0.0, 60.0)?;
        r.payload_x.check("robot.payload_x", -0.5, 0.5)?;
        r.payload_y.check("robot.payload_y", -0.17, 0.17)?;
        r.joint_friction.check("robot.joint_friction", 0.0, 20.0)?;
        self.command.vx.check("command.vx", 0.05, 1.5)?;
        self.command.yaw_rate.check("command.yaw_rate", -1.0, 1.0)?;
        self.perception.noise.check("perception.noise", 0.0, 10.0)?;
        self.perception.drift.check("perception.drift", 0.0, 10.0)?;
        if let Some(m) = self.perception.safety_margin {
            let max = model_description::controller::SAFETY_MARGIN_MAX;
            if !(0.0..=max).contains(&m) {
                bail!("perception.safety_margin = {m}: must be within 0..{max} m");
            }
        }
        self.start.x.check("start.x", -0.5, 0.5)?;
        self.start.y.check("start.y", -0.5, 0.5)?;
        self.start.yaw_deg.check("start.yaw_deg", -45.0, 45.0)?;
        if let Some(c) = self.contact.condim {
            if ![3, 4, 6].contains(&c) {
                bail!("contact.condim = {c}: must be 3 (sliding friction), 4 (and torsional) or 6 (and rolling)");
            }
        }
        if let Some(r) = self.contact.impratio {
            if !(r.is_finite() && (1.0..=1000.0).contains(&r)) {
                bail!("contact.impratio = {r}: must be a number from 1 to 1000");
            }
        }
        Ok(())
    }

    /// Trial k's sample: a ChaCha stream of its own (seed, stream k), drawn in a fixed
    /// order, so that it depends on nothing but (seed, k).
    pub fn sample(&self, k: u64) -> Sample {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(k);
        let c = &self.course;
        // Every family's dimensions are drawn, whichever is used, so that a mixed study's
        // trial k has the same dimensions as the single-family study's.
        let pick = rng.gen_range(0..3);
        let family = match c.family {
            Family::Mixed => [Family::Gap, Family::Stones, Family::Stairs][pick],
            f => f,
        };
        let mut f = Factors::new();
        let gap = families::GapCourse {
            height: c.gap.height.draw(&mut rng),
            pallet: c.gap.pallet.draw(&mut rng),
            gap: c.gap.gap.draw(&mut rng),
            beam: c.gap.beam.draw(&mut rng),
            gaps: c.gap.gaps.draw_count(&mut rng),
        };
        let stones = families::StoneField {
            height: c.stones.height.draw(&mut rng),
            size: c.stones.size.draw(&mut rng),
            spacing: c.stones.spacing.draw(&mut rng),
            rows: c.stones.rows.draw_count(&mut rng),
        };
        let stairs = families::Stairs {
            rise: c.stairs.rise.draw(&mut rng),
            run: c.stairs.run.draw(&mut rng),
            steps: c.stairs.steps.draw_count(&mut rng),
            landing: c.stairs.landing.draw(&mut rng),
        };
        let course = match family {
            Family::Gap => {
                f.put("gap.height", gap.height).put("gap.pallet", gap.pallet).put("gap.gap", gap.gap).put("gap.beam", gap.beam).put("gap.gaps", gap.gaps as f64);
                families::Course::Gap(gap)
            }
            Family::Stones => {
                f.put("stones.height", stones.height).put("stones.size", stones.size).put("stones.spacing", stones.spacing).put("stones.rows", stones.rows as f64);
                families::Course::Stones(stones)
            }
            _ => {
                f.put("stairs.rise", stairs.rise).put("stairs.run", stairs.run).put("stairs.steps", stairs.steps as f64).put("stairs.landing", stairs.landing);
                families::Course::Stairs(stairs)
            }
        };
        let yaw_deg = c.yaw_deg.draw(&mut rng);
        let friction = c.friction.draw(&mut rng);
        let r = &self.robot;
        let robot = RobotSample {
            payload_kg: r.payload_kg.draw(&mut rng),
            payload_x: r.payload_x.draw(&mut rng),
            payload_y: r.payload_y.draw(&mut rng),
            joint_friction: r.joint_friction.draw(&mut rng),
        };
        let command = [self.command.vx.draw(&mut rng), 0.0, self.command.yaw_rate.draw(&mut rng)];
        let (noise, drift) = (self.perception.noise.draw(&mut rng), self.perception.drift.draw(&mut rng));
        let start = [self.start.x.draw(&mut rng), self.start.y.draw(&mut rng), self.start.yaw_deg.draw(&mut rng)];
        let perception_seed: u64 = rng.gen();
        f.put("yaw_deg", yaw_deg).put("friction", friction);
        f.put("payload_kg", robot.payload_kg).put("payload_x", robot.payload_x).put("payload_y", robot.payload_y);
        f.put("joint_friction", robot.joint_friction);
        f.put("vx", command[0]).put("yaw_rate", command[2]);
        if self.perception.mode == PerceptionKind::Camera {
            f.put("noise", noise).put("drift", drift);
        }
        f.put("start_x", start[0]).put("start_y", start[1]).put("start_yaw_deg", start[2]);
        let duration = self.duration.unwrap_or_else(|| SETTLE_S + 1.5 * (course.length() + 0.5) / command[0].max(0.05));
        Sample {
            trial: k,
            family,
            course,
            yaw: yaw_deg.to_radians(),
            friction,
            robot,
            command,
            perception: self.perception.mode,
            noise,
            drift,
            perception_seed,
            safety_margin: self.perception.safety_margin,
            start,
            duration,
            contact: self.contact.clone(),
            factors: f.0,
        }
    }

    /// The sampled factors that vary in this study (for plots), in the rows' names.
    pub fn varying_factors(&self) -> Vec<&'static str> {
        let c = &self.course;
        let mut v: Vec<(&'static str, &Dist)> = Vec::new();
        let fam = c.family;
        if matches!(fam, Family::Gap | Family::Mixed) {
            v.extend([("gap.height", &c.gap.height), ("gap.pallet", &c.gap.pallet), ("gap.gap", &c.gap.gap), ("gap.beam", &c.gap.beam), ("gap.gaps", &c.gap.gaps)]);
        }
        if matches!(fam, Family::Stones | Family::Mixed) {
            v.extend([("stones.height", &c.stones.height), ("stones.size", &c.stones.size), ("stones.spacing", &c.stones.spacing), ("stones.rows", &c.stones.rows)]);
        }
        if matches!(fam, Family::Stairs | Family::Mixed) {
            v.extend([("stairs.rise", &c.stairs.rise), ("stairs.run", &c.stairs.run), ("stairs.steps", &c.stairs.steps), ("stairs.landing", &c.stairs.landing)]);
        }
        v.extend([("yaw_deg", &c.yaw_deg), ("friction", &c.friction)]);
        let r = &self.robot;
        v.extend([("payload_kg", &r.payload_kg), ("payload_x", &r.payload_x), ("payload_y", &r.payload_y), ("joint_friction", &r.joint_friction)]);
        v.extend([("vx", &self.command.vx), ("yaw_rate", &self.command.yaw_rate)]);
        if self.perception.mode == PerceptionKind::Camera {
            v.extend([("noise", &self.perception.noise), ("drift", &self.perception.drift)]);
        }
        v.into_iter().filter(|(_, d)| d.varies()).map(|(n, _)| n).collect()
    }

    /// The modes' correction.mode values, in the study's order.
    pub fn mode_values(&self) -> Vec<(String, f64)> {
        self.modes.iter().map(|m| (m.clone(), mode_value(m).unwrap_or(f64::NAN))).collect()
    }
}

/// `correction.mode` of a mode's name.
pub fn mode_value(name: &str) -> Option<f64> {
    MODES.iter().find(|(n, _)| *n == name).map(|(_, v)| *v)
}

/// The sampled factors by name, as the rows carry them.
struct Factors(BTreeMap<String, f64>);

impl Factors {
    fn new() -> Self {
        Self(BTreeMap::new())
    }
    fn put(&mut self, name: &str, v: f64) -> &mut Self {
        self.0.insert(name.to_string(), v);
        self
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RobotSample {
    pub payload_kg: f64,
    pub payload_x: f64,
    pub payload_y: f64,
    pub joint_friction: f64,
}

/// One trial's sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    pub trial: u64,
    pub family: Family,
    pub course: families::Course,
    /// The course's yaw to the start heading, rad.
    pub yaw: f64,
    pub friction: f64,
    pub robot: RobotSample,
    /// vx, vy, yaw rate.
    pub command: [f64; 3],
    pub perception: PerceptionKind,
    pub noise: f64,
    pub drift: f64,
    pub perception_seed: u64,
    /// The controller's safety margin, m (None: the one the map asks for).
    pub safety_margin: Option<f64>,
    /// dx m, dy m, dyaw deg.
    pub start: [f64; 3],
    pub duration: f64,
    /// The study's contact model (the same for every trial).
    pub contact: ContactSpec,
    /// Every sampled factor by name (the family's dimensions, then the rest).
    pub factors: BTreeMap<String, f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    const GAP: &str = r#"
name = "t"
seed = 7
trials = 10
modes = ["off", "cnn"]
[course]
family = "mixed"
yaw_deg = [-10, 10]
[course.gap]
gap = [0.05, 0.2]
[robot]
payload_kg = [0, 10]
"#;

    #[test]
    fn a_trial_sample_depends_only_on_seed_and_index() {
        let s = Study::parse(GAP).unwrap();
        assert_eq!(s.sample(3), s.sample(3));
        assert_ne!(s.sample(3).factors, s.sample(4).factors);
        let mut more = s.clone();
        more.trials = 1000;
        assert_eq!(more.sample(3), s.sample(3));
        let mut other = s.clone();
        other.seed = 8;
        assert_ne!(other.sample(3).factors, s.sample(3).factors);
        // Fixing one factor leaves the others' draws alone.
        let mut fixed = s.clone();
        fixed.robot.payload_kg = Dist::Fixed(5.0);
        assert_eq!(fixed.sample(3).yaw, s.sample(3).yaw);
        assert_eq!(fixed.sample(3).factors["payload_kg"], 5.0);
        // The mixed family draws every family over the trials.
        let fams: std::collections::BTreeSet<&str> = (0..30).map(|k| s.sample(k).family.name()).collect();
        assert_eq!(fams.len(), 3, "{fams:?}");
        for k in 0..30 {
            let x = s.sample(k);
            let g = x.factors.get("gap.gap").copied();
            assert!(g.map_or(x.family != Family::Gap, |g| (0.05..=0.2).contains(&g)), "{:?}", x.factors);
            assert!((-10.0..=10.0).contains(&x.factors["yaw_deg"]));
        }
    }

    #[test]
    fn counts_are_uniform_over_their_integers() {
        let dist = Dist::Uniform([1.0, 3.0]);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut n = [0; 5];
        for _ in 0..3000 {
            n[dist.draw_count(&mut rng)] += 1;
        }
        assert_eq!((n[0], n[4]), (0, 0));
        assert!(n[1..4].iter().all(|&c| (850..1150).contains(&c)), "{n:?}");
    }

    #[test]
    fn the_shipped_studies_parse_and_are_named_as_their_files() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../studies");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                let study = Study::load(&path).unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
                assert_eq!(Some(study.name.as_str()), path.file_stem().and_then(|s| s.to_str()), "{}", path.display());
                n += 1;
            }
        }
        assert!(n >= 4, "{n} studies in {}", dir.display());
    }

    #[test]
    fn bad_study_files_are_refused_with_the_field_named() {
        let bad = |from: &str, to: &str| Study::parse(&GAP.replace(from, to)).unwrap_err().to_string();
        assert!(bad(r#"["off", "cnn"]"#, r#"["off", "blind"]"#).contains("unknown mode 'blind'"));
        assert!(bad("gap = [0.05, 0.2]", "gap = [0.2, 0.05]").contains("course.gap.gap"));
        assert!(bad("family = \"mixed\"", "family = \"ramp\"").contains("ramp"));
        assert!(bad("trials = 10", "trials = 10\nwind = 3").contains("wind"));
        assert!(bad("trials = 10", "trials = 0").contains("trials"));
        for name in ["../../tmp/x", "/tmp/x", "", ".hidden"] {
            assert!(bad("name = \"t\"", &format!("name = {name:?}")).contains("name ="), "{name}");
        }
        let contact = |c: &str| Study::parse(&format!("{GAP}[contact]\n{c}\n"));
        assert!(contact("condim = 5").unwrap_err().to_string().contains("contact.condim"));
        assert!(contact("cone = \"round\"").unwrap_err().to_string().contains("round"));
        let s = contact("condim = 3\ncone = \"pyramidal\"").unwrap();
        assert_eq!(s.sample(0).contact, ContactSpec { condim: Some(3), cone: Some(Cone::Pyramidal), impratio: None });
        assert!(contact("impratio = 0.5").unwrap_err().to_string().contains("contact.impratio"));
        assert_eq!(contact("impratio = 10").unwrap().sample(0).contact.impratio, Some(10.0));
        let perception = |p: &str| Study::parse(&format!("{GAP}[perception]\n{p}\n"));
        assert!(perception("safety_margin = 0.2").unwrap_err().to_string().contains("perception.safety_margin"));
        assert_eq!(perception("safety_margin = 0.06").unwrap().sample(0).safety_margin, Some(0.06));
        assert_eq!(perception("mode = \"camera\"").unwrap().sample(0).safety_margin, None);
    }
}
