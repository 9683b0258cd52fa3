//! A depth camera fixed to the front of the trunk, pitched down at the ground ahead:
//! one MuJoCo ray per (subsampled) pixel, cast in a single `mj_multiRay` call, with the
//! noise of a structured-light RGB-D sensor of the Kinect / Xtion class (the kind HyQ
//! carried).
//!
//! The rays see the terrain (geom group 0) and the robot's own geoms (group 2), so a leg
//! in front of the lens hides the ground behind it; each return says which of the two it
//! hit, and only terrain returns become map measurements.
//!
//! Camera frame: x along the optical axis, y left, z up (the trunk's axes pitched down
//! about y). Depth is the z-depth along the optical axis, as the sensor reports it.
//!
//! Ray casting rather than MuJoCo's offscreen depth rendering: it tells robot from
//! terrain per pixel (the geom hit), needs no OpenGL context, and is faster here. Measured
//! on the gap scene (one core, shared machine): 2120 rays (53 x 40) in 0.44 ms a frame,
//! 0.63 ms with the noise model; MuJoCo's depth rendering through EGL (Mesa, software, no
//! GPU; Python `mujoco.Renderer`) 1.8 ms a frame at 53 x 40 and 10 ms at 640 x 480.

use crate::plant::{Plant, CAMERA_GROUPS};
use anyhow::{bail, Result};
use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::Rng;

/// Where the camera sits and what it sees.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraParams {
    /// Optical centre in the trunk frame, m: 5 cm ahead of the trunk box's front face
    /// (x = 0.5 m, models/hyq/README.md; a sensor housing), at the trunk's mid-height.
    /// The trunk never blocks the view, and the lens lies outside the trunk box's
    /// bounding sphere (0.54 m), so MuJoCo culls the box for rays that miss it. The
    /// paper puts its RGB-D sensor "at the front of the robot".
    pub position: [f64; 3],
    /// Down-pitch of the optical axis from the trunk's x axis, rad. 35 deg: at the trunk's
    /// 0.59 m the 45 deg vertical field then meets the ground from 0.38 to 2.66 m ahead of
    /// the lens (the issue asks for about 0.4 to 2.5 m).
    pub pitch: f64,
    /// Full field of view, horizontal and vertical, rad: 58 x 45 deg (Kinect v1 / Asus
    /// Xtion data sheets).
    pub fov: [f64; 2],
    /// Sensor resolution, pixels (width, height): 640 x 480 (same data sheets).
    pub resolution: [usize; 2],
    /// One ray per `subsample` x `subsample` block of pixels: 12 gives 53 x 40 rays, a
    /// ray every 1.2 deg, about one per 2 cm map cell and frame half a metre ahead of the
    /// lens (the robot moves 1.7 cm a frame, so cells fill as it approaches them), at a
    /// cost the 10x real-time target allows (MuJoCo's rays cost about 0.2 us each).
    /// Measured on the gap course over 6 seeds: 10 (64 x 48) gave the same unknown share
    /// (29 %) and map error (14 mm) at 1.3 times the cost.
    pub subsample: usize,
    /// Frame rate, Hz: 30 (same data sheets).
    pub rate: f64,
    /// Depth range, m (z-depth): 0.5 to 3.5 (Xtion data sheet: 0.8-3.5 m; the Kinect's
    /// near mode reaches 0.5 m).
    pub range: [f64; 2],
}

impl Default for CameraParams {
    fn default() -> Self {
        Self {
            position: [0.55, 0.0, 0.0],
            pitch: 35f64.to_radians(),
            fov: [58f64.to_radians(), 45f64.to_radians()],
            resolution: [640, 480],
            subsample: 12,
            rate: 30.0,
            range: [0.5, 3.5],
        }
    }
}

/// The sensor's errors; every term is multiplied by `scale`.
#[derive(Clone, Debug, PartialEq)]
pub struct DepthNoise {
    /// Multiple of the nominal model (0: a perfect sensor, 1: nominal).
    pub scale: f64,
    /// Axial noise sigma_z = a + b (z - z0)^2, [a, b, z0] = [1.2 mm, 1.9 mm/m^2, 0.4 m]
    /// (Nguyen, Izadi, Lovell 2012, "Modeling Kinect sensor noise for improved 3D
    /// reconstruction and tracking", for incidence angles of 10-60 deg).
    pub axial: [f64; 3],
    /// Their growth of the axial noise towards grazing incidence theta:
    /// + c / sqrt(z) theta^2 / (pi/2 - theta)^2, c = 0.1 mm m^0.5 (same paper).
    pub axial_incidence: f64,
    /// Lateral noise, full-resolution pixels: 0.8 px (same paper, its sigma_L for
    /// theta below 60 deg); the ray is cast through a pixel displaced by it, so edges
    /// bleed as a real sensor's do.
    pub lateral_px: f64,
    /// Depth quantisation: disparity is measured in steps of 1/8 px (Khoshelham and
    /// Elberink 2012, "Accuracy and resolution of Kinect depth data for indoor mapping
    /// applications"), with focal length x baseline 580 px x 0.075 m, so the depth step is
    /// z^2 / (8 x 43.5) (2.9 mm at 1 m, 11 mm at 2 m).
    pub disparity_step_px: f64,
    pub focal_baseline: f64,
    /// Missing returns at grazing incidence: the chance rises linearly from 0 at the first
    /// angle to 1 at the second, [70, 85] deg. Chosen here (no measured source): the
    /// projected pattern stretches and fades towards grazing incidence, where Nguyen et
    /// al.'s noise model ends.
    pub grazing: [f64; 2],
    /// Missing returns at depth discontinuities: both pixels of a neighbouring pair whose
    /// points lie within this angle of the line of sight (the surface between them is seen
    /// edge-on or breaks), 8 deg. Chosen here, after the veil-point filters of range
    /// images: structured light loses its pattern where the projector's view and the
    /// camera's part.
    pub edge_angle: f64,
}

impl Default for DepthNoise {
    fn default() -> Self {
        Self {
            scale: 1.0,
            axial: [0.0012, 0.0019, 0.4],
            axial_incidence: 0.0001,
            lateral_px: 0.8,
            disparity_step_px: 0.125,
            focal_baseline: 580.0 * 0.075,
            grazing: [70f64.to_radians(), 85f64.to_radians()],
            edge_angle: 8f64.to_radians(),
        }
    }
}

impl DepthNoise {
    /// The nominal noise model with every term scaled by `scale` (0 allowed).
    pub fn scaled(scale: f64) -> Self {
        Self { scale, ..Self::default() }
    }

    /// Axial sigma (m) at z-depth `z` and incidence `theta`, of the nominal model.
    pub fn axial_sigma(&self, z: f64, theta: f64) -> f64 {
        let [a, b, z0] = self.axial;
        let grazing = theta * theta / (std::f64::consts::FRAC_PI_2 - theta).max(1e-3).powi(2);
        a + b * (z - z0).powi(2) + self.axial_incidence / z.max(1e-3).sqrt() * grazing
    }

    /// Chance of a missing return at incidence `theta`, of the nominal model.
    fn grazing_dropout(&self, theta: f64) -> f64 {
        let [from, to] = self.grazing;
        ((theta - from) / (to - from)).clamp(0.0, 1.0)
    }
}

/// What a pixel's ray returned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Return {
    /// Nothing in range, or a return the sensor drops (grazing, discontinuity).
    Missing,
    Terrain,
    /// One of the robot's own geoms: it occludes, and it is not terrain.
    Robot,
}

/// The camera and its last frame (fixed buffers, reused every frame).
#[derive(Clone)]
pub struct DepthCamera {
    params: CameraParams,
    noise: DepthNoise,
    cols: usize,
    rows: usize,
    focal: [f64; 2],
    mount: Matrix3<f64>,
    next_frame: u64,
    /// Nominal unit directions of the pixels, camera frame.
    pixels: Vec<Vector3<f64>>,
    /// The directions cast this frame (with lateral noise): camera frame, world frame (3 per ray).
    cast: Vec<Vector3<f64>>,
    cast_world: Vec<f64>,
    geom: Vec<i32>,
    dist: Vec<f64>,
    normal: Vec<f64>,
    origin: [f64; 3],
    rotation: Matrix3<f64>,
    /// This frame's nominal pixel directions (world) and true hit points (before noise).
    sight: Vec<Vector3<f64>>,
    truth: Vec<Vector3<f64>>,
    depth: Vec<f64>,
    kind: Vec<Return>,
    points: Vec<[f64; 3]>,
    variance: Vec<f64>,
    edge: Vec<bool>,
    robot_rays: usize,
}

impl DepthCamera {
    pub fn new(params: CameraParams, noise: DepthNoise) -> Result<Self> {
        let p = &params;
        let finite = p.position.iter().chain(&p.fov).chain(&p.range).chain([&p.pitch, &p.rate]).all(|v| v.is_finite());
        if !finite {
            bail!("camera parameters must be finite: {p:?}");
        }
        if p.fov.iter().any(|f| *f <= 0.0 || *f >= std::f64::consts::PI) {
            bail!("camera field of view must lie in (0, 180) deg, got {:.1} x {:.1} deg", p.fov[0].to_degrees(), p.fov[1].to_degrees());
        }
        if p.subsample == 0 || p.resolution.iter().any(|r| *r < p.subsample) {
            bail!("camera resolution {:?} must hold at least one block of {} pixels", p.resolution, p.subsample);
        }
        if (p.resolution[0] / p.subsample).saturating_mul(p.resolution[1] / p.subsample) > 1 << 22 {
            bail!("a camera of {:?} pixels subsampled by {} casts too many rays", p.resolution, p.subsample);
        }
        if !(p.rate > 0.0) || !(p.range[0] > 0.0 && p.range[1] > p.range[0]) {
            bail!("camera rate must be positive and its range increasing and positive, got {} Hz, {:?} m", p.rate, p.range);
        }
        let n = &noise;
        let noise_finite = n.axial.iter().chain(&n.grazing).chain([&n.scale, &n.axial_incidence, &n.lateral_px, &n.disparity_step_px, &n.focal_baseline, &n.edge_angle]).all(|v| v.is_finite() && *v >= 0.0);
        if !noise_finite || !(n.grazing[1] > n.grazing[0]) || !(n.focal_baseline > 0.0) {
            bail!("depth noise terms must be finite and non-negative (grazing angles increasing, focal x baseline positive): {n:?}");
        }
        let cols = p.resolution[0] / p.subsample;
        let rows = p.resolution[1] / p.subsample;
        let focal = [p.resolution[0] as f64 / 2.0 / (p.fov[0] / 2.0).tan(), p.resolution[1] as f64 / 2.0 / (p.fov[1] / 2.0).tan()];
        let mut pixels = Vec::with_capacity(rows * cols);
        for i in 0..rows {
            for j in 0..cols {
                let (u, v) = Self::centre(p, i, j);
                pixels.push(Self::direction(p, focal, u, v));
            }
        }
        let mount = *Rotation3::from_axis_angle(&Vector3::y_axis(), p.pitch).matrix();
        let m = rows * cols;
        Ok(Self {
            cols,
            rows,
            focal,
            mount,
            next_frame: 0,
            cast: pixels.clone(),
            pixels,
            cast_world: vec![0.0; 3 * m],
            geom: vec![-1; m],
            dist: vec![-1.0; m],
            normal: vec![0.0; 3 * m],
            origin: [0.0; 3],
            rotation: Matrix3::identity(),
            sight: vec![Vector3::zeros(); m],
            truth: vec![Vector3::zeros(); m],
            depth: vec![f64::NAN; m],
            kind: vec![Return::Missing; m],
            points: vec![[f64::NAN; 3]; m],
            variance: vec![f64::NAN; m],
            edge: vec![false; m],
            robot_rays: 0,
            params,
            noise,
        })
    }

    /// Full-resolution image coordinates of the centre of subsampled pixel (row i, col j).
    fn centre(p: &CameraParams, i: usize, j: usize) -> (f64, f64) {
        let s = p.subsample as f64;
        ((j as f64 + 0.5) * s, (i as f64 + 0.5) * s)
    }

    /// Unit direction (camera frame) through image point (u right, v down), pinhole model.
    fn direction(p: &CameraParams, focal: [f64; 2], u: f64, v: f64) -> Vector3<f64> {
        let (cx, cy) = (p.resolution[0] as f64 / 2.0, p.resolution[1] as f64 / 2.0);
        Vector3::new(1.0, (cx - u) / focal[0], (cy - v) / focal[1]).normalize()
    }

    pub fn params(&self) -> &CameraParams {
        &self.params
    }

    /// Image size in rays (columns, rows).
    pub fn size(&self) -> (usize, usize) {
        (self.cols, self.rows)
    }

    /// True once per frame period: when a frame is due at `time` (s).
    pub fn due(&mut self, time: f64) -> bool {
        let next = self.next_frame as f64 / self.params.rate;
        // Half a millisecond of slack: physics steps need not land on frame times.
        if time + 5e-4 >= next {
            // A late frame does not make the next ones late.
            self.next_frame = (self.next_frame + 1).max((time * self.params.rate).floor() as u64 + 1);
            return true;
        }
        false
    }

    /// Take a frame from the plant's current geometry: the camera follows the trunk as
    /// MuJoCo last placed it (the frame the geoms hit are placed in).
    pub fn capture(&mut self, plant: &mut Plant, rng: &mut impl Rng) -> Result<()> {
        let (trunk_pos, trunk_mat) = plant.trunk_frame();
        let trunk = Matrix3::from_row_slice(&trunk_mat);
        let origin = Vector3::from(trunk_pos) + trunk * Vector3::from(self.params.position);
        self.origin = origin.into();
        self.rotation = trunk * self.mount;
        let k = self.noise.scale;
        let lateral = k * self.noise.lateral_px;
        for (i, d) in self.cast.iter_mut().enumerate() {
            *d = if lateral > 0.0 {
                let (u, v) = Self::centre(&self.params, i / self.cols, i % self.cols);
                let (du, dv) = (crate::random::gaussian(rng), crate::random::gaussian(rng));
                Self::direction(&self.params, self.focal, u + lateral * du, v + lateral * dv)
            } else {
                self.pixels[i]
            };
            let w = self.rotation * *d;
            self.cast_world[3 * i..3 * i + 3].copy_from_slice(w.as_slice());
            self.sight[i] = self.rotation * self.pixels[i];
        }
        plant.cast_rays(&self.origin, &self.cast_world, &CAMERA_GROUPS, &mut self.geom, &mut self.dist, &mut self.normal)?;
        self.robot_rays = 0;
        for i in 0..self.pixels.len() {
            let robot = plant.is_robot_geom(self.geom[i]);
            self.robot_rays += usize::from(robot);
            self.measure(robot, i, rng);
        }
        self.drop_discontinuities(rng);
        Ok(())
    }

    /// Pixel i's return from its ray: range, kind, noise, point and height variance.
    fn measure(&mut self, robot: bool, i: usize, rng: &mut impl Rng) {
        let (n, k) = (&self.noise, self.noise.scale);
        self.kind[i] = Return::Missing;
        self.depth[i] = f64::NAN;
        self.edge[i] = false;
        let dist = self.dist[i];
        let z = dist * self.cast[i].x;
        if dist < 0.0 || z < self.params.range[0] || z > self.params.range[1] {
            return;
        }
        let w = Vector3::new(self.cast_world[3 * i], self.cast_world[3 * i + 1], self.cast_world[3 * i + 2]);
        self.truth[i] = Vector3::from(self.origin) + w * dist;
        let normal = Vector3::new(self.normal[3 * i], self.normal[3 * i + 1], self.normal[3 * i + 2]);
        let theta = normal.dot(&w).abs().min(1.0).acos();
        if k > 0.0 && rng.gen::<f64>() < k * n.grazing_dropout(theta) {
            return;
        }
        let axial = n.axial_sigma(z, theta);
        let mut measured = z;
        if k > 0.0 {
            measured += k * axial * crate::random::gaussian(rng);
            let step = k * n.disparity_step_px;
            let disparity = (n.focal_baseline / measured / step).round() * step;
            if !(disparity > 0.0) {
                return;
            }
            measured = n.focal_baseline / disparity;
        }
        // The depth is reported at the nominal pixel, whatever ray lateral noise cast.
        let (d, nominal) = (self.pixels[i], self.sight[i]);
        let point = Vector3::from(self.origin) + nominal * (measured / d.x);
        self.depth[i] = measured;
        self.points[i] = point.into();
        self.kind[i] = if robot { Return::Robot } else { Return::Terrain };
        // The map's model of this measurement is the nominal sensor's, whatever the scale:
        // axial along the ray, lateral across it, projected on the vertical.
        let along = axial / d.x;
        let across = n.lateral_px * z / self.focal[0];
        let up = nominal.z * nominal.z;
        self.variance[i] = along * along * up + across * across * (1.0 - up);
    }

    /// Drop both pixels of each neighbouring pair that straddles a depth discontinuity.
    fn drop_discontinuities(&mut self, rng: &mut impl Rng) {
        let k = self.noise.scale;
        if k <= 0.0 {
            return;
        }
        let cos_edge = self.noise.edge_angle.cos();
        for i in 0..self.pixels.len() {
            if self.kind[i] == Return::Missing {
                continue;
            }
            let (r, c) = (i / self.cols, i % self.cols);
            for j in [(c + 1 < self.cols).then_some(i + 1), (r + 1 < self.rows).then_some(i + self.cols)].into_iter().flatten() {
                if self.kind[j] == Return::Missing {
                    continue;
                }
                // The true points (before noise) decide: the geometry makes the edge.
                let gap = self.truth[j] - self.truth[i];
                let norm = gap.norm();
                if norm > 0.0 && gap.dot(&self.sight[i]).abs() > cos_edge * norm {
                    self.edge[i] = true;
                    self.edge[j] = true;
                }
            }
        }
        for i in 0..self.pixels.len() {
            if self.edge[i] && (k >= 1.0 || rng.gen::<f64>() < k) {
                self.kind[i] = Return::Missing;
                self.depth[i] = f64::NAN;
            }
        }
    }

    /// Rays of the last frame that the robot's own geoms stopped, whether or not within
    /// the depth range (a leg nearer than the range's start blocks the view and returns
    /// nothing, as on the real sensor).
    pub fn robot_rays(&self) -> usize {
        self.robot_rays
    }

    /// The optical centre of the last frame, world.
    pub fn origin(&self) -> [f64; 3] {
        self.origin
    }

    /// The last frame's z-depth image, row-major from the top left, m (NaN: no return).
    pub fn depth(&self) -> &[f64] {
        &self.depth
    }

    /// The last frame's returns: kind, point (world), height variance of the nominal
    /// sensor model (m^2), per pixel, row-major.
    pub fn returns(&self) -> impl Iterator<Item = (Return, [f64; 3], f64)> + '_ {
        self.kind.iter().zip(&self.points).zip(&self.variance).map(|((k, p), v)| (*k, *p, *v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_camera_sees_the_ground_from_about_0_4_to_2_5_m() {
        let p = CameraParams::default();
        let height = 0.59;
        let lowest = p.pitch + p.fov[1] / 2.0;
        let highest = p.pitch - p.fov[1] / 2.0;
        let (near, far) = (height / lowest.tan(), height / highest.tan());
        assert!((0.3..0.45).contains(&near) && (2.4..2.8).contains(&far), "{near} .. {far}");
        // Both ends lie within the depth range.
        let z = |a: f64| height / a.sin() * (p.fov[1] / 2.0).cos();
        assert!(z(lowest) > p.range[0] && z(highest) < p.range[1]);
    }

    #[test]
    fn axial_noise_follows_nguyen_et_al() {
        let n = DepthNoise::default();
        assert!((n.axial_sigma(0.4, 0.0) - 0.0012).abs() < 1e-12);
        assert!((n.axial_sigma(2.4, 0.0) - (0.0012 + 0.0019 * 4.0)).abs() < 1e-12);
        assert!(n.axial_sigma(1.0, 1.3) > n.axial_sigma(1.0, 0.5));
        assert_eq!(n.grazing_dropout(60f64.to_radians()), 0.0);
        assert_eq!(n.grazing_dropout(89f64.to_radians()), 1.0);
    }

    #[test]
    fn bad_parameters_are_refused() {
        let bad = [
            CameraParams { fov: [0.0, 1.0], ..Default::default() },
            CameraParams { subsample: 0, ..Default::default() },
            CameraParams { range: [2.0, 1.0], ..Default::default() },
            CameraParams { rate: f64::NAN, ..Default::default() },
            CameraParams { resolution: [1 << 20, 1 << 20], subsample: 1, ..Default::default() },
        ];
        for p in bad {
            assert!(DepthCamera::new(p.clone(), DepthNoise::default()).is_err(), "{p:?}");
        }
        assert!(DepthCamera::new(CameraParams::default(), DepthNoise::scaled(-1.0)).is_err());
        let c = DepthCamera::new(CameraParams::default(), DepthNoise::default()).unwrap();
        assert_eq!(c.size(), (53, 40));
    }

    #[test]
    fn frames_come_at_the_frame_rate() {
        let mut c = DepthCamera::new(CameraParams::default(), DepthNoise::default()).unwrap();
        let frames = (0..1000).filter(|k| c.due(*k as f64 * 0.001)).count();
        assert_eq!(frames, 30);
    }
}
