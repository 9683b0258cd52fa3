//! The MuJoCo model of HyQ in a scene: load, reset, read the state the FMU needs,
//! apply joint torques and pushes, step.

use anyhow::{anyhow, bail, Context, Result};
use hyq_robot::legs::{joint_name, LEGS, N_JOINTS, N_LEGS};
use mujoco_rs::mujoco_c::{mj_multiRay, mj_ray};
use mujoco_rs::wrappers::mj_model::MjtObjBase as mjtObj;
use mujoco_rs::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Geom groups of the terrain (static ground and obstacles): group 0 (models/hyq/README.md).
pub const TERRAIN_GROUPS: [u8; 6] = [1, 0, 0, 0, 0, 0];
/// Geom groups a camera sees: the terrain and the robot's own collision geoms (group 2),
/// so that the legs and the trunk occlude the view as they would a real sensor's.
pub const CAMERA_GROUPS: [u8; 6] = [1, 0, 1, 0, 0, 0];

/// What [`Plant::physics_state`] holds.
const PHYSICS_STATE: u32 = mujoco_rs::mujoco_c::mjtState::mjSTATE_INTEGRATION as u32;

/// The state an FMU input set is made of.
#[derive(Clone, Copy, Debug, Default)]
pub struct PlantState {
    pub time: f64,
    pub position: [f64; 3],
    /// w, x, y, z (world from base).
    pub orientation: [f64; 4],
    /// World frame.
    pub velocity: [f64; 3],
    /// Base frame.
    pub angular_velocity: [f64; 3],
    pub q: [f64; N_JOINTS],
    pub qd: [f64; N_JOINTS],
    pub contact: [bool; N_LEGS],
}

/// Clone copies the whole MuJoCo data (mj_copyData): the copy steps on bit for bit.
#[derive(Clone)]
pub struct Plant {
    model: Arc<MjModel>,
    data: MjData<Arc<MjModel>>,
    trunk: usize,
    foot_geoms: [i32; N_LEGS],
    qpos_adr: [usize; N_JOINTS],
    dof_adr: [usize; N_JOINTS],
    actuators: [usize; N_JOINTS],
    foot_sites: [usize; N_LEGS],
}

/// `flat`, `step`, `gap`, or a path to an MJCF scene.
pub fn scene_path(scene: &str) -> PathBuf {
    let p = Path::new(scene);
    if p.extension().is_some_and(|e| e == "xml") {
        p.to_path_buf()
    } else {
        crate::paths::root().join("models/hyq/scenes").join(format!("{scene}.xml"))
    }
}

impl Plant {
    pub fn load(scene: &Path) -> Result<Self> {
        if !scene.is_file() {
            bail!("no scene file {}", scene.display());
        }
        let model = MjModel::from_xml(scene).map_err(|e| anyhow!("MuJoCo cannot load {}: {e}", scene.display()))?;
        Self::from_model(model)
    }

    /// A scene given as MJCF text (generated in memory; its includes are absolute paths),
    /// with `edit` applied to the compiled model before the simulation starts (a study's
    /// friction, payload, joint friction). An edit that changes masses must call
    /// [`set_constants`] itself.
    pub fn from_xml_string(xml: &str, edit: impl FnOnce(&mut MjModel) -> Result<()>) -> Result<Self> {
        let mut model = MjModel::from_xml_string(xml).map_err(|e| anyhow!("MuJoCo cannot load the generated scene: {e}"))?;
        edit(&mut model)?;
        Self::from_model(model)
    }

    fn from_model(mut model: MjModel) -> Result<Self> {
        // MuJoCo resets a diverging simulation to its initial state by default, which would
        // make a blow-up look like a teleport; without the reset, the state turns
        // non-finite and `step` reports it.
        model.opt_mut().disableflags |= mujoco_rs::wrappers::mj_model::MjtDisableBit::mjDSBL_AUTORESET as i32;
        let model = Arc::new(model);
        let data = MjData::new(model.clone());
        let id = |t: mjtObj, name: &str| model.name_to_id(t, name).ok_or_else(|| anyhow!("scene has no {t:?} named {name}"));
        let trunk = id(mjtObj::mjOBJ_BODY, "trunk")?;
        let mut foot_geoms = [0i32; N_LEGS];
        for (l, leg) in LEGS.iter().enumerate() {
            foot_geoms[l] = id(mjtObj::mjOBJ_GEOM, &format!("{leg}_foot"))? as i32;
        }
        let mut qpos_adr = [0; N_JOINTS];
        let mut dof_adr = [0; N_JOINTS];
        let mut actuators = [0; N_JOINTS];
        for j in 0..N_JOINTS {
            let jid = id(mjtObj::mjOBJ_JOINT, &joint_name(j))?;
            qpos_adr[j] = model.jnt_qposadr()[jid] as usize;
            dof_adr[j] = model.jnt_dofadr()[jid] as usize;
            actuators[j] = id(mjtObj::mjOBJ_ACTUATOR, &joint_name(j))?;
        }
        let mut foot_sites = [0; N_LEGS];
        for (l, leg) in LEGS.iter().enumerate() {
            foot_sites[l] = id(mjtObj::mjOBJ_SITE, &format!("{leg}_foot"))?;
        }
        let mut plant = Self { model, data, trunk, foot_geoms, qpos_adr, dof_adr, actuators, foot_sites };
        plant.reset()?;
        Ok(plant)
    }

    pub fn model(&self) -> &MjModel {
        &self.model
    }

    /// To the scene's first keyframe ("drop": nominal pose, trunk at 0.65 m).
    pub fn reset(&mut self) -> Result<()> {
        self.data.reset_keyframe(0).map_err(|e| anyhow!("cannot reset to the keyframe: {e}"))?;
        self.data.forward();
        Ok(())
    }

    pub fn timestep(&self) -> f64 {
        self.model.opt().timestep
    }

    pub fn time(&self) -> f64 {
        self.data.time()
    }

    /// Place the trunk (x, y) and its height before a run.
    pub fn set_base_position(&mut self, position: [f64; 3]) {
        self.data.qpos_mut()[..3].copy_from_slice(&position);
        self.data.forward();
    }

    pub fn state(&self) -> PlantState {
        let qpos = self.data.qpos();
        let qvel = self.data.qvel();
        let mut s = PlantState { time: self.data.time(), ..Default::default() };
        s.position.copy_from_slice(&qpos[0..3]);
        s.orientation.copy_from_slice(&qpos[3..7]);
        // Free joint: linear velocity in the world frame, angular velocity in the body frame.
        s.velocity.copy_from_slice(&qvel[0..3]);
        s.angular_velocity.copy_from_slice(&qvel[3..6]);
        for j in 0..N_JOINTS {
            s.q[j] = qpos[self.qpos_adr[j]];
            s.qd[j] = qvel[self.dof_adr[j]];
        }
        for c in self.data.contact() {
            for (l, g) in self.foot_geoms.iter().enumerate() {
                if c.geom[0] == *g || c.geom[1] == *g {
                    s.contact[l] = true;
                }
            }
        }
        s
    }

    pub fn set_torques(&mut self, tau: &[f64; N_JOINTS]) {
        let ctrl = self.data.ctrl_mut();
        for j in 0..N_JOINTS {
            ctrl[self.actuators[j]] = tau[j];
        }
    }

    /// A force on the trunk's centre of mass, world frame, N (zero to release).
    pub fn set_push(&mut self, force: [f64; 3]) {
        let f = &mut self.data.xfrc_applied_mut()[self.trunk];
        f[..3].copy_from_slice(&force);
        f[3..].fill(0.0);
    }

    /// How often MuJoCo has warned of a bad position, velocity, acceleration or control.
    fn instability_warnings(&self) -> [i32; 4] {
        use mujoco_rs::mujoco_c::mjtWarning::{mjWARN_BADCTRL, mjWARN_BADQACC, mjWARN_BADQPOS, mjWARN_BADQVEL};
        let w = &self.data.ffi().warning;
        [mjWARN_BADQPOS, mjWARN_BADQVEL, mjWARN_BADQACC, mjWARN_BADCTRL].map(|k| w[k as usize].number)
    }

    /// One physics step; an error if MuJoCo found the state bad or it ran away.
    pub fn step(&mut self) -> Result<()> {
        let before = self.instability_warnings();
        self.data.step();
        // MuJoCo meets a bad state by warning and resetting the data to the model's
        // reference pose, which would go on as if nothing happened; a state far beyond any
        // the robot can reach (1 km, 1 km/s) is the divergence about to come.
        if self.instability_warnings() != before {
            bail!("the simulation diverged at t = {:.3} s (MuJoCo found a bad position, velocity, acceleration or control and reset the state)", self.data.time());
        }
        if self.data.qpos().iter().chain(self.data.qvel()).any(|x| !(x.abs() < 1e3)) {
            bail!("the simulation diverged at t = {:.3} s", self.data.time());
        }
        Ok(())
    }

    /// Height of the terrain (static geoms of group 0) below a world point; None if nothing is below.
    pub fn terrain_height_below(&self, point: [f64; 3]) -> Option<f64> {
        let groups = TERRAIN_GROUPS;
        let down = [0.0, 0.0, -1.0];
        let mut geom = -1;
        let mut normal = [0.0; 3];
        // SAFETY: model and data are valid; the arrays have the sizes MuJoCo expects.
        let dist = unsafe {
            mj_ray(self.model.ffi(), self.data.ffi(), &point, &down, groups.as_ptr(), true, -1, &mut geom, &mut normal)
        };
        (dist >= 0.0).then(|| point[2] - dist)
    }

    /// The terrain's height on a world-aligned grid (`rows` along x from `origin`, `cols`
    /// along y, `resolution` apart), as [`Plant::terrain_height_below`] a point 5 m up
    /// would give it (NaN: nothing below). A scene whose terrain is boxes and horizontal
    /// planes (every scene we ship or generate) is computed from the geoms, each box over
    /// the cells under it only: a vertical ray's first hit is the highest top below the
    /// ray's origin. Other geoms fall back to one MuJoCo ray per cell.
    pub fn terrain_grid(&self, origin: [f64; 2], resolution: f64, rows: usize, cols: usize) -> Vec<f64> {
        const TOP: f64 = 5.0;
        let cell = |i: usize, j: usize| [origin[0] + i as f64 * resolution, origin[1] + j as f64 * resolution];
        let Some(geoms) = self.terrain_geoms() else {
            return (0..rows * cols)
                .map(|n| {
                    let [x, y] = cell(n / cols, n % cols);
                    self.terrain_height_below([x, y, TOP]).unwrap_or(f64::NAN)
                })
                .collect();
        };
        let mut heights = vec![f64::NEG_INFINITY; rows * cols];
        for g in geoms {
            match g {
                TerrainGeom::Plane { z } if z <= TOP => heights.iter_mut().for_each(|h| *h = h.max(z)),
                TerrainGeom::Plane { .. } => {}
                TerrainGeom::Box { centre, axes, half } => {
                    // The cells under the box's footprint.
                    let reach = |row: usize| (0..3).map(|k| axes[3 * row + k].abs() * half[k]).sum::<f64>();
                    let (rx, ry) = (reach(0), reach(1));
                    let index = |v: f64, o: f64, n: usize| ((v - o) / resolution).clamp(0.0, n as f64 - 1.0);
                    let (i0, i1) = (index(centre[0] - rx, origin[0], rows).floor() as usize, index(centre[0] + rx, origin[0], rows).ceil() as usize);
                    let (j0, j1) = (index(centre[1] - ry, origin[1], cols).floor() as usize, index(centre[1] + ry, origin[1], cols).ceil() as usize);
                    for i in i0..=i1 {
                        for j in j0..=j1 {
                            let [x, y] = cell(i, j);
                            if let Some(t) = vertical_ray_box([x, y, TOP], &centre, &axes, &half) {
                                let h = &mut heights[i * cols + j];
                                *h = h.max(TOP - t);
                            }
                        }
                    }
                }
            }
        }
        heights.iter_mut().filter(|h| **h == f64::NEG_INFINITY).for_each(|h| *h = f64::NAN);
        heights
    }

    /// The terrain's geoms (world body, group 0) when all are boxes and horizontal planes.
    fn terrain_geoms(&self) -> Option<Vec<TerrainGeom>> {
        use mujoco_rs::wrappers::mj_model::MjtGeomBase as mjtGeom;
        let m = &self.model;
        let mut out = Vec::new();
        for g in 0..m.ngeom() as usize {
            if m.geom_bodyid()[g] != 0 || TERRAIN_GROUPS.get(m.geom_group()[g] as usize) != Some(&1) {
                continue;
            }
            let (centre, axes) = (self.data.geom_xpos()[g], self.data.geom_xmat()[g]);
            let ty = m.geom_type()[g] as i32;
            if ty == mjtGeom::mjGEOM_PLANE as i32 && axes[8] == 1.0 {
                out.push(TerrainGeom::Plane { z: centre[2] });
            } else if ty == mjtGeom::mjGEOM_BOX as i32 {
                out.push(TerrainGeom::Box { centre, axes, half: m.geom_size()[g] });
            } else {
                return None;
            }
        }
        Some(out)
    }

    /// Cast rays from `origin` along `directions` (3 per ray, world frame) into the geoms of
    /// `groups`; per ray, `dist` gets the distance in units of the direction's length
    /// (negative: no hit), `geom` the geom hit (-1: none) and `normal` the surface normal
    /// (3 per ray). Geoms are placed as of the last forward pass.
    pub fn cast_rays(
        &mut self,
        origin: &[f64; 3],
        directions: &[f64],
        groups: &[u8; 6],
        geom: &mut [i32],
        dist: &mut [f64],
        normal: &mut [f64],
    ) -> Result<()> {
        let n = dist.len();
        if directions.len() != 3 * n || geom.len() != n || normal.len() != 3 * n {
            bail!("ray buffers disagree: {} directions, {} geoms, {} distances, {} normals", directions.len() / 3, geom.len(), n, normal.len() / 3);
        }
        let nray = i32::try_from(n).map_err(|_| anyhow!("too many rays: {n}"))?;
        if n == 0 {
            return Ok(());
        }
        // No cutoff (MuJoCo's mjMAXVAL): MuJoCo culls a geom by the distance to its centre,
        // and an infinite plane's centre is its origin, so a cutoff of a few metres would
        // lose the ground a few metres from the world origin.
        const NO_CUTOFF: f64 = 1e10;
        // SAFETY: model and data are valid, the buffers hold nray entries each (checked),
        // and mj_multiRay only uses data's scratch stack.
        unsafe {
            mj_multiRay(
                self.model.ffi(),
                self.data.ffi_mut(),
                origin,
                directions.as_ptr(),
                groups.as_ptr(),
                true,
                -1,
                geom.as_mut_ptr(),
                dist.as_mut_ptr(),
                normal.as_mut_ptr(),
                nray,
                NO_CUTOFF,
            );
        }
        Ok(())
    }

    /// True for a geom of the robot (any body under the trunk); false for the terrain and
    /// for -1 (no geom).
    pub fn is_robot_geom(&self, geom: i32) -> bool {
        let Ok(g) = usize::try_from(geom) else { return false };
        let Some(&body) = self.model.geom_bodyid().get(g) else { return false };
        self.model.body_rootid().get(body as usize).is_some_and(|&root| root as usize == self.trunk)
    }

    /// The trunk's frame as of the last forward pass (the frame the geoms are placed in):
    /// position and rotation world from trunk, row-major.
    pub fn trunk_frame(&self) -> ([f64; 3], [f64; 9]) {
        (self.data.xpos()[self.trunk], self.data.xmat()[self.trunk])
    }

    /// True when anything but a foot touches the terrain (trunk or legs on the ground).
    pub fn body_contact(&self) -> bool {
        let ngeom = self.model.ngeom() as i32;
        self.data.contact().iter().any(|c| {
            let robot = |g: i32| g >= 0 && g < ngeom && self.model.geom_bodyid()[g as usize] != 0;
            let foot = |g: i32| self.foot_geoms.contains(&g);
            (robot(c.geom[0]) && !foot(c.geom[0])) || (robot(c.geom[1]) && !foot(c.geom[1]))
        })
    }

    /// The feet's sphere radius, m (the model's foot geoms).
    pub fn foot_radius(&self) -> f64 {
        self.model.geom_size()[self.foot_geoms[0] as usize][0]
    }

    /// Foot centres, world frame.
    pub fn feet(&self) -> [[f64; 3]; N_LEGS] {
        let xpos = self.data.site_xpos();
        std::array::from_fn(|l| xpos[self.foot_sites[l]])
    }

    /// MuJoCo's whole integration state (mj_getState, mjSTATE_INTEGRATION: time, qpos,
    /// qvel, act, warm start, controls, applied forces, ...): set back with
    /// [`Plant::set_physics_state`], the simulation continues bit for bit.
    pub fn physics_state(&self, out: &mut Vec<f64>) {
        out.resize(self.model.state_size(PHYSICS_STATE), 0.0);
        self.data.read_state_into(PHYSICS_STATE, out);
    }

    /// Restore a [`Plant::physics_state`] and recompute the derived quantities (contacts,
    /// frames) from it.
    pub fn set_physics_state(&mut self, state: &[f64]) -> Result<()> {
        let n = self.model.state_size(PHYSICS_STATE);
        if state.len() != n {
            bail!("a physics state of this scene has {n} numbers, not {}", state.len());
        }
        self.data.set_state(state, PHYSICS_STATE).map_err(|e| anyhow!("mj_setState: {e}"))?;
        self.data.forward();
        Ok(())
    }

    /// Far end (largest x) of the scene's obstacles: static boxes of the world body; None on flat ground.
    pub fn obstacle_end_x(&self) -> Option<f64> {
        let m = &self.model;
        let box_type = mujoco_rs::wrappers::mj_model::MjtGeomBase::mjGEOM_BOX as i32;
        (0..m.ngeom() as usize)
            .filter(|&g| m.geom_bodyid()[g] == 0 && m.geom_type()[g] as i32 == box_type)
            .map(|g| m.geom_pos()[g][0] + m.geom_size()[g][0])
            .reduce(f64::max)
    }

    /// Offset the initial trunk pose (x, y in m, yaw in rad) before a run.
    pub fn perturb_start(&mut self, dx: f64, dy: f64, yaw: f64) {
        let qpos = self.data.qpos_mut();
        qpos[0] += dx;
        qpos[1] += dy;
        let (c, s) = ((yaw / 2.0).cos(), (yaw / 2.0).sin());
        qpos[3..7].copy_from_slice(&[c, 0.0, 0.0, s]);
        self.data.forward();
    }

    pub fn total_mass(&self) -> f64 {
        self.model.body_mass().iter().sum()
    }

    /// World position of a site by name.
    pub fn site_position(&self, name: &str) -> Result<[f64; 3]> {
        let id = self.model.name_to_id(mjtObj::mjOBJ_SITE, name).with_context(|| format!("no site {name}"))?;
        Ok(self.data.site_xpos()[id])
    }

    /// Set the joint angles (trunk at the origin, identity orientation) and compute kinematics.
    pub fn set_joint_angles(&mut self, q: &[f64; N_JOINTS]) {
        let qpos = self.data.qpos_mut();
        qpos[..7].copy_from_slice(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
        for j in 0..N_JOINTS {
            qpos[self.qpos_adr[j]] = q[j];
        }
        self.data.kinematics();
    }
}

/// A static terrain geom the grid is computed from.
enum TerrainGeom {
    /// An infinite horizontal plane at height z.
    Plane { z: f64 },
    /// A box: centre, axes (row-major rotation world from box), half-sizes.
    Box { centre: [f64; 3], axes: [f64; 9], half: [f64; 3] },
}

/// Where a ray straight down from `p` enters a box (slab method), as distance; None if it
/// misses or starts inside.
fn vertical_ray_box(p: [f64; 3], centre: &[f64; 3], axes: &[f64; 9], half: &[f64; 3]) -> Option<f64> {
    let (mut near, mut far) = (f64::NEG_INFINITY, f64::INFINITY);
    for k in 0..3 {
        // Origin and direction (0, 0, -1) in the box frame: the transpose of the rotation.
        let o = (0..3).map(|r| axes[3 * r + k] * (p[r] - centre[r])).sum::<f64>();
        let d = -axes[6 + k];
        if d.abs() < 1e-12 {
            if o.abs() > half[k] {
                return None;
            }
            continue;
        }
        let (a, b) = ((-half[k] - o) / d, (half[k] - o) / d);
        near = near.max(a.min(b));
        far = far.min(a.max(b));
    }
    (near <= far && near >= 0.0).then_some(near)
}

/// Recompute the model's derived constants (subtree masses, inverse weights, the
/// statistics) after its masses or inertias were edited (MuJoCo's mj_setConst).
pub fn set_constants(model: &mut MjModel) -> Result<()> {
    // SAFETY: mj_makeData allocates data for this model (checked non-null), mj_setConst
    // reads and writes only model and that data, which is freed right after.
    unsafe {
        let data = mujoco_rs::mujoco_c::mj_makeData(model.ffi());
        if data.is_null() {
            bail!("MuJoCo cannot allocate data for the edited model");
        }
        mujoco_rs::mujoco_c::mj_setConst(model.ffi_mut(), data);
        mujoco_rs::mujoco_c::mj_deleteData(data);
    }
    Ok(())
}

/// Roll and pitch of a w,x,y,z quaternion, rad.
pub fn roll_pitch(q: &[f64; 4]) -> (f64, f64) {
    let uq = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
    let (r, p, _) = uq.euler_angles();
    (r, p)
}

/// Heading (yaw) of a w,x,y,z quaternion, rad.
pub fn heading(q: &[f64; 4]) -> f64 {
    hyq_robot::state::heading(&nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3])))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::course::{boxed, scene_xml};

    /// The grid computed from the geoms equals MuJoCo's own rays, cell by cell, bit for bit
    /// (so the exact map, and every run on it, is what it was with one ray per cell).
    fn grid_equals_rays(plant: &Plant) {
        let (origin, res, rows, cols) = ([-0.5, -1.2], 0.01, 450, 240);
        let grid = plant.terrain_grid(origin, res, rows, cols);
        for i in 0..rows {
            for j in 0..cols {
                let p = [origin[0] + i as f64 * res, origin[1] + j as f64 * res, 5.0];
                let ray = plant.terrain_height_below(p).unwrap_or(f64::NAN);
                let g = grid[i * cols + j];
                assert!(g.to_bits() == ray.to_bits() || (g.is_nan() && ray.is_nan()), "cell {i},{j} at {p:?}: grid {g}, ray {ray}");
            }
        }
    }

    #[test]
    fn the_terrain_grid_is_what_rays_see() {
        grid_equals_rays(&Plant::load(&scene_path("gap")).unwrap());
        // Boxes turned about every axis, overlapping, one above the rays' start.
        let mut xml = String::new();
        boxed(&mut xml, 1.0, 0.3, 0.1, 0.7, 0.2, 0.15, 0.1);
        boxed(&mut xml, 1.2, 0.3, 0.15, -0.3, 0.3, 0.1, 0.05);
        xml.push_str(r#"    <geom class="obstacle" pos="2.5 -0.4 0.2" euler="0.3 0.4 1.1" size="0.3 0.2 0.1"/>"#);
        xml.push_str("\n    <geom class=\"obstacle\" pos=\"3.5 0.5 6\" size=\"0.2 0.2 0.2\"/>\n");
        grid_equals_rays(&Plant::from_xml_string(&scene_xml("boxes", &xml), |_| Ok(())).unwrap());
    }

    /// Every shipped scene is terrain a trot can meet along its path (no wall, nothing
    /// sunk), and the tilted one has the profile its file describes: angles written in
    /// degrees for hyq.xml's compiler, which reads radians, once made its slabs 1.8 m walls.
    #[test]
    fn the_shipped_scenes_are_the_terrain_they_describe() {
        let dir = crate::paths::root().join("models/hyq/scenes");
        let mut scenes = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_none_or(|e| e != "xml") || path.file_stem().is_some_and(|s| s == "world") {
                continue;
            }
            let plant = Plant::load(&path).unwrap();
            for k in 0..=400 {
                for y in [-0.3, 0.0, 0.3] {
                    let x = k as f64 * 0.01;
                    let h = plant.terrain_height_below([x, y, 5.0]).unwrap();
                    assert!((0.0..=0.3).contains(&h), "{}: terrain at ({x}, {y}) is {h} m high", path.display());
                }
            }
            scenes += 1;
        }
        assert!(scenes >= 4, "{scenes} scenes in {}", dir.display());
        let tilted = Plant::load(&dir.join("tilted.xml")).unwrap();
        let at = |x: f64, y: f64| tilted.terrain_height_below([x, y, 5.0]).unwrap();
        // The ramp rises 6 deg from 0.8 m, the deck is 8.4 cm up, the middle slab rolls 8 deg.
        for (x, y, h) in [(1.0, 0.0, 0.2 * 6f64.to_radians().tan()), (1.2, 0.0, 0.042), (1.75, 0.0, 0.084), (2.2, 0.3, 0.084 - 0.3 * 8f64.to_radians().tan()), (2.2, -0.3, 0.084 + 0.3 * 8f64.to_radians().tan())] {
            assert!((at(x, y) - h).abs() < 0.004, "tilted at ({x}, {y}): {} m, described {h} m", at(x, y));
        }
    }
}
