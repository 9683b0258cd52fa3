//! The elevation map's grid, as the controller takes it (and the plant sends it).

/// The elevation-map input: rows along the map's x axis, columns along its y axis.
pub const MAP_ROWS: usize = 80;
pub const MAP_COLS: usize = 64;
pub const MAP_CELLS: usize = MAP_ROWS * MAP_COLS;
/// Cell side of the map (and of the templates), m.
pub const MAP_RESOLUTION: f64 = 0.02;
