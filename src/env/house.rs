//! Generated maps: houses of square rooms with doors, of any size, for scaling studies
//! (`sef bench --scale`) and as a start for one's own maps (`sef map house`).

use crate::error::{Error, Result};

/// Rooms of a generated house: a wall every this many cells.
pub const ROOM: usize = 10;

/// Grid sides `house` accepts: at least one room, and small enough that the one-hot
/// networks stay within a machine's memory.
pub const SIDES: std::ops::RangeInclusive<usize> = 2..=200;

/// The map file (TOML) of a `side` × `side` interior cut into rooms of [`ROOM`] × [`ROOM`]
/// cells (less at the far edges) by one-cell walls, with a two-cell door in the middle of
/// every wall between two neighbouring rooms, like the paper's houses; task k's goal is at
/// the centre of room ⌊k·R/tasks⌋ (rooms numbered row by row, R of them), so the goals
/// spread evenly over the house. Up to 10 tasks (goal digits 0-9), no oracle regions.
pub fn house(side: usize, tasks: usize) -> Result<String> {
    Error::require(
        SIDES.contains(&side),
        "house side",
        format!("{}..={} cells, got {side}", SIDES.start(), SIDES.end()),
    )?;
    let rooms = side.div_ceil(ROOM);
    Error::require(
        (1..=10.min(rooms * rooms)).contains(&tasks),
        "house tasks",
        format!(
            "1..={} tasks (one goal digit per task, one per room), got {tasks}",
            10.min(rooms * rooms)
        ),
    )?;
    let wall = |i: usize| i % ROOM == ROOM - 1 && i + 1 < side;
    // The middle of room r along one axis (the last room may be narrower).
    let centre = |r: usize| {
        let start = r * ROOM;
        (start + (start + ROOM - 1).min(side)) / 2
    };
    // Doors: the middle cell of a room's side and the one before it.
    let door = |i: usize| {
        let c = centre(i / ROOM);
        i == c || i + 1 == c
    };
    let mut grid = vec![vec!['#'; side + 2]; side + 2];
    for (iy, row) in grid[1..=side].iter_mut().enumerate() {
        for (ix, c) in row[1..=side].iter_mut().enumerate() {
            let open = match (wall(iy), wall(ix)) {
                (false, false) => true,
                (true, false) => door(ix),
                (false, true) => door(iy),
                (true, true) => false,
            };
            if open {
                *c = '.';
            }
        }
    }
    for k in 0..tasks {
        let room = k * rooms * rooms / tasks;
        let (iy, ix) = (centre(room / rooms), centre(room % rooms));
        grid[iy + 1][ix + 1] = char::from_digit(k as u32, 10).expect("at most 10 tasks");
    }
    let rows: Vec<String> = grid.into_iter().map(String::from_iter).collect();
    Ok(format!(
        "name = \"house{side}x{side}-{tasks}\"\ndescription = \"\"\"\nGenerated house: {side} x {side} cells in rooms of {ROOM} with two-cell doors, {tasks} tasks with goals at room centres (sef map house {side} {tasks}). No oracle regions: the computed oracle stands in.\"\"\"\n\ngrid = \"\"\"\n{}\n\"\"\"\n",
        rows.join("\n")
    ))
}
