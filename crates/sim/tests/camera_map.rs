//! The camera's map against MuJoCo scenes: the robot is carried over the terrain
//! kinematically (keyframe pose, trunk at 0.65 m), one frame per 1.7 cm (0.5 m/s at
//! 30 Hz), and the map is compared with the terrain it saw.

use hyq_sim::camera::{CameraParams, Return};
use hyq_sim::course::{boxed, scene_xml};
use hyq_sim::perception::{exact_scan, fill_window, window_pose, CameraMapping, CameraSetup};
use hyq_sim::plant::{scene_path, Plant, PlantState};
use model_description::controller::{MAP_CELLS, MAP_COLS, MAP_RESOLUTION};
use nalgebra::{Rotation2, Vector2};

const STEP: f64 = 0.5 / 30.0;

/// A scene of the robot and the given obstacle boxes (centre, half-sizes).
fn scene(dir: &tempfile::TempDir, boxes: &[([f64; 3], [f64; 3])]) -> Plant {
    let mut obstacles = String::new();
    for ([x, y, z], [sx, sy, sz]) in boxes {
        boxed(&mut obstacles, *x, *y, *z, 0.0, *sx, *sy, *sz);
    }
    let path = dir.path().join(format!("scene{}.xml", boxes.len()));
    std::fs::write(&path, scene_xml("camera test", &obstacles)).unwrap();
    Plant::load(&path).unwrap()
}

/// Carry the trunk from x = 0 to `to` along +x, sensing one frame per step; the state at
/// the end.
fn walk(plant: &mut Plant, mapping: &mut CameraMapping, to: f64) -> PlantState {
    let mut s = plant.state();
    let n = (to / STEP).round() as usize;
    for k in 0..=n {
        plant.set_base_position([k as f64 * STEP, 0.0, 0.65]);
        s = plant.state();
        s.time = k as f64 / 30.0;
        mapping.sense(plant, &s).unwrap();
    }
    s
}

/// The FMU window at state `s` from the camera's map.
fn camera_window(mapping: &CameraMapping, s: &PlantState) -> Vec<f64> {
    let (origin, yaw) = window_pose(s);
    let mut w = vec![0.0; MAP_CELLS];
    fill_window(&mut w, origin, yaw, |x, y| mapping.height_at(x, y));
    w
}

/// World (x, y) of window cell i at state `s`.
fn cell_centre(s: &PlantState, i: usize) -> Vector2<f64> {
    let (origin, yaw) = window_pose(s);
    origin + Rotation2::new(yaw) * Vector2::new((i / MAP_COLS) as f64, (i % MAP_COLS) as f64) * MAP_RESOLUTION
}

fn setup(noise: f64, drift: f64) -> CameraSetup {
    CameraSetup::nominal(noise, drift, 11)
}

/// The window after carrying the robot `to` metres over a flat floor.
fn flat_window(noise: f64, drift: f64, to: f64) -> Vec<f64> {
    let dir = tempfile::tempdir().unwrap();
    let mut plant = scene(&dir, &[]);
    let mut mapping = CameraMapping::new(&setup(noise, drift)).unwrap();
    let s = walk(&mut plant, &mut mapping, to);
    camera_window(&mapping, &s)
}

#[test]
fn a_flat_floor_maps_flat_within_the_noise() {
    let known: Vec<f64> = flat_window(1.0, 0.0, 1.0).into_iter().filter(|h| !h.is_nan()).collect();
    let rms = (known.iter().map(|h| h * h).sum::<f64>() / known.len() as f64).sqrt();
    let worst = known.iter().fold(0.0f64, |m, h| m.max(h.abs()));
    // The window reaches 0.5 m ahead of the lens, where the axial sigma is about 2 mm and
    // a depth step 3 mm; fusing several returns per cell brings them down.
    assert!(known.len() > MAP_CELLS / 2, "{} of {MAP_CELLS} cells known", known.len());
    assert!(rms < 0.003 && worst < 0.012, "rms {rms} m, worst {worst} m");
}

#[test]
fn the_ground_the_robot_starts_on_is_assumed_where_the_camera_cannot_see() {
    let dir = tempfile::tempdir().unwrap();
    let mut plant = scene(&dir, &[]);
    plant.set_base_position([0.0, 0.0, 0.65]);
    // Standing: every foot on the ground, whatever the carried pose's contacts.
    let s = PlantState { contact: [true; 4], ..plant.state() };
    let ground = plant.feet().iter().map(|f| f[2]).sum::<f64>() / 4.0 - plant.foot_radius();
    for assume in [true, false] {
        let mut mapping = CameraMapping::new(&CameraSetup { assume_start: assume, ..setup(0.0, 0.0) }).unwrap();
        mapping.sense(&mut plant, &s).unwrap();
        // Behind the hind feet, between them, and ahead of the front feet short of where
        // the camera's view meets the ground (0.93 m ahead of the trunk): assumed; beside
        // the robot beyond the margin, and a metre behind it: not.
        for (x, y) in [(-0.45, 0.0), (0.0, 0.3), (0.6, -0.2), (0.85, 0.0)] {
            let h = mapping.height_at(x, y);
            if assume {
                assert!((h - ground).abs() < 1e-9, "({x}, {y}): {h}, the feet's ground {ground}");
            } else {
                assert!(h.is_nan(), "({x}, {y}) known on a cold start: {h}");
            }
        }
        for (x, y) in [(0.0, 0.8), (-1.0, 0.0)] {
            assert!(mapping.height_at(x, y).is_nan(), "({x}, {y}) assumed");
        }
    }
}

#[test]
fn the_map_follows_the_robot_far_from_the_origin() {
    // Eight metres: the grid re-centres on the way, and the ground plane, whose centre is
    // the world origin, stays visible to the rays.
    let w = flat_window(0.0, 0.0, 8.0);
    assert!(w.iter().all(|h| h.abs() < 1e-9), "{} of {MAP_CELLS} cells known at x = 8 m", w.iter().filter(|h| !h.is_nan()).count());
}

#[test]
fn a_box_appears_at_its_place_and_height() {
    let dir = tempfile::tempdir().unwrap();
    // Top at 0.1 m, x 1.15 .. 1.45, y -0.1 .. 0.3.
    let (centre, half) = ([1.3, 0.1, 0.05], [0.15, 0.2, 0.05]);
    let mut plant = scene(&dir, &[(centre, half)]);
    let mut mapping = CameraMapping::new(&setup(1.0, 0.0)).unwrap();
    let s = walk(&mut plant, &mut mapping, 0.6);
    let w = camera_window(&mapping, &s);
    let (mut inside, mut inside_known, mut outside_known) = (0, 0, 0);
    let (mut sx, mut sy, mut n_high) = (0.0, 0.0, 0);
    for (i, h) in w.iter().enumerate() {
        let p = cell_centre(&s, i);
        // Distance outside the footprint per axis (negative inside).
        let dx = (p.x - centre[0]).abs() - half[0];
        let dy = (p.y - centre[1]).abs() - half[1];
        if dx < -0.03 && dy < -0.03 {
            inside += 1;
            if !h.is_nan() {
                inside_known += 1;
                assert!((h - 0.1).abs() < 0.01, "on the box at {p:?}: {h}");
            }
        } else if dx > 0.03 || dy > 0.03 {
            if !h.is_nan() {
                outside_known += 1;
                assert!(h.abs() < 0.012, "off the box at {p:?}: {h}");
            }
        }
        if *h > 0.05 {
            sx += p.x;
            sy += p.y;
            n_high += 1;
        }
    }
    assert!(inside_known * 10 >= inside * 9, "{inside_known} of {inside} cells on the box known");
    assert!(outside_known > 1000, "{outside_known} cells off the box known");
    let (cx, cy) = (sx / n_high as f64, sy / n_high as f64);
    assert!((cx - centre[0]).abs() < 0.02 && (cy - centre[1]).abs() < 0.02, "the box's cells centre on ({cx}, {cy})");
}

#[test]
fn without_noise_and_drift_the_camera_map_is_the_exact_map_where_seen() {
    let mut plant = Plant::load(&scene_path("gap")).unwrap();
    // The camera's returns alone: the ground assumed at the start is no measurement (and
    // the carried robot does not stand on it).
    let mut mapping = CameraMapping::new(&CameraSetup { assume_start: false, ..setup(0.0, 0.0) }).unwrap();
    let scan = exact_scan(&plant);
    let exact = scan.map();
    let mut seen = 0;
    // Three stops: before the pallet, on its edge, over the gap.
    for to in [0.4, 0.9, 1.5] {
        let s = walk(&mut plant, &mut mapping, to);
        let w = camera_window(&mapping, &s);
        for (i, h) in w.iter().enumerate() {
            if h.is_nan() {
                continue;
            }
            seen += 1;
            let p = cell_centre(&s, i);
            // The terrain over the map cell that holds p (within 2 cm of it): one height
            // where flat; at an edge the cell may hold any height it spans.
            let around: Vec<f64> = (-2..=2)
                .flat_map(|a| (-2..=2).map(move |b| (a, b)))
                .filter_map(|(a, b)| exact.height_at(p.x + 0.01 * a as f64, p.y + 0.01 * b as f64))
                .collect();
            let (lo, hi) = around.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, u), v| (l.min(*v), u.max(*v)));
            let here = exact.height_at(p.x, p.y).unwrap();
            if hi - lo < 0.001 {
                assert!((h - here).abs() < 0.005, "at {p:?} (trunk at {to}): camera {h}, exact {here}");
            } else {
                assert!(*h > lo - 0.005 && *h < hi + 0.005, "at {p:?} (trunk at {to}): camera {h} outside the cell's {lo} .. {hi}");
            }
        }
    }
    assert!(seen > 6000, "only {seen} cells seen over three windows");
}

#[test]
fn cells_hidden_behind_a_tall_box_stay_unknown() {
    let dir = tempfile::tempdir().unwrap();
    // 0.35 m tall, x 1.05 .. 1.15, y -0.3 .. 0.3: its shadow from the lens at (0.55, 0,
    // 0.65) reaches x = 1.85 on the ground.
    let mut plant = scene(&dir, &[([1.1, 0.0, 0.175], [0.05, 0.3, 0.175])]);
    let mut mapping = CameraMapping::new(&setup(1.0, 0.0)).unwrap();
    let s = plant.state();
    mapping.sense(&mut plant, &s).unwrap();
    let grid = mapping.grid();
    let mut hidden = 0;
    let mut beyond = 0;
    for i in 0..=25 {
        for j in -10..=10 {
            let (x, y) = (1.2 + 0.02 * i as f64, 0.02 * j as f64);
            assert!(grid.height_at(x, y).is_nan(), "a hidden cell at ({x}, {y}) holds {}", grid.height_at(x, y));
            hidden += 1;
            beyond += usize::from(!grid.height_at(x + 0.8, y).is_nan());
        }
    }
    // One frame 1.5-2 m from the lens hits one cell in several; enough to see it looks.
    assert!(beyond > hidden / 10, "only {beyond} of {hidden} cells beyond the shadow seen");
    assert!((grid.height_at(1.1, 0.0) - 0.35).abs() < 0.01, "box top {}", grid.height_at(1.1, 0.0));
    assert!(grid.height_at(1.0, 0.0).abs() < 0.01, "ground before the box {}", grid.height_at(1.0, 0.0));
}

#[test]
fn the_robots_own_legs_never_appear_in_the_map() {
    let dir = tempfile::tempdir().unwrap();
    let mut plant = scene(&dir, &[]);
    // Both front feet lifted and reached forward into the view (0.3 m up, 0.36 m ahead
    // of the lens).
    let mut q = [0.2, -0.6, -1.0, 0.2, -0.6, -1.0, -0.2, -0.75, 1.5, -0.2, -0.75, 1.5];
    plant.set_joint_angles(&q);
    let mut mapping = CameraMapping::new(&setup(0.0, 0.0)).unwrap();
    let (mut blocked, mut returned) = (0, 0);
    for k in 0..40 {
        // The feet swing a little between frames, as in a trot.
        q[1] = -0.6 + 0.005 * k as f64;
        q[4] = q[1];
        plant.set_joint_angles(&q);
        plant.set_base_position([k as f64 * STEP, 0.0, 0.65]);
        let mut s = plant.state();
        s.time = k as f64 / 30.0;
        mapping.sense(&mut plant, &s).unwrap();
        // Mostly nearer than the 0.5 m range's start, the legs block rays and return
        // nothing; their farther parts return depths marked as the robot's.
        blocked += mapping.camera().robot_rays();
        returned += mapping.camera().returns().filter(|(k, _, _)| *k == Return::Robot).count();
    }
    assert!(blocked > 400 && returned > 10, "the legs blocked {blocked} rays and returned {returned}");
    let heights = mapping.grid().heights();
    let known = heights.iter().filter(|h| !h.is_nan()).count();
    let worst = heights.iter().filter(|h| !h.is_nan()).fold(0.0f64, |m, h| m.max(h.abs()));
    assert!(known > 5000, "{known} cells known");
    assert!(worst < 1e-6, "a cell {worst} m above the floor: a leg was mapped");
}

#[test]
fn a_camera_pointed_at_the_sky_maps_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mut plant = scene(&dir, &[([1.3, 0.0, 0.05], [0.15, 0.2, 0.05])]);
    let mut sky = setup(1.0, 1.0);
    sky.camera = CameraParams { pitch: -60f64.to_radians(), ..CameraParams::default() };
    let mut mapping = CameraMapping::new(&sky).unwrap();
    let s = walk(&mut plant, &mut mapping, 0.5);
    assert_eq!(mapping.grid().known(), 0);
    assert!(mapping.camera().depth().iter().all(|d| d.is_nan()));
    assert!(camera_window(&mapping, &s).iter().all(|h| h.is_nan()));
}

#[test]
fn seeded_maps_repeat_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let mut plant = scene(&dir, &[([1.3, 0.1, 0.05], [0.15, 0.2, 0.05])]);
    let bits = |seed: u64, plant: &mut Plant| {
        let mut mapping = CameraMapping::new(&CameraSetup::nominal(1.0, 1.0, seed)).unwrap();
        walk(plant, &mut mapping, 0.8);
        mapping.grid().heights().iter().map(|h| h.to_bits()).collect::<Vec<u64>>()
    };
    let a = bits(5, &mut plant);
    let b = bits(5, &mut plant);
    let c = bits(6, &mut plant);
    assert!(a == b, "the same seed gave another map");
    assert!(a != c, "another seed gave the same map");
}
