//! Start schedules (spec §1.4): every task, and every method, starts episode e of iteration
//! `it` from the same cell: either drawn uniformly over free cells from the run's seed, or
//! read from the authors' fixed tables for exact replication.

use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::map::{Map, Pos};
use crate::error::{Error, Result, read_input};

/// A start table's text and where it was read (for errors). A run keeps the text: it is
/// part of the run's identity, and its checkpoints carry a copy, so a run resumed or
/// evaluated from anywhere uses the table it was trained with.
#[derive(Clone, Debug, PartialEq)]
pub struct StartTable {
    pub text: String,
    pub origin: String,
}

/// Which start cells an iteration uses.
#[derive(Clone, Debug)]
pub enum StartSchedule {
    /// Uniform over free cells (goal cells included, as the authors drew them), from the seed.
    Seeded { seed: u64, n_cells: usize },
    /// The authors' table: list `it % len`, its first E entries (free-cell ids).
    Table(Vec<Vec<usize>>),
}

/// Stream id that keeps start draws apart from every other random stream of a run.
const START_STREAM: u64 = 0x5354_4152_5453;

impl StartSchedule {
    pub fn seeded(map: &Map, seed: u64) -> Self {
        StartSchedule::Seeded {
            seed,
            n_cells: map.cells.len(),
        }
    }

    /// Reads an authors' start table (`sxsy_*.txt`: one list per line, "x,y" pairs).
    pub fn load_table(map: &Map, path: &Path) -> Result<Self> {
        Self::parse_table(map, &read_input(path)?, &path.display().to_string())
    }

    /// Parses the text of a start table; `origin` names it in errors.
    pub fn parse_table(map: &Map, text: &str, origin: &str) -> Result<Self> {
        let mut lists = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let at = || format!("{origin}: line {}", i + 1);
            let mut list = Vec::new();
            for pair in line.split_whitespace() {
                let parsed = pair
                    .split_once(',')
                    .and_then(|(x, y)| Some(Pos::new(x.parse().ok()?, y.parse().ok()?)));
                let p = parsed.ok_or_else(|| Error::invalid(at(), format!("{pair:?} is not a start cell \"x,y\"")))?;
                let cell = map.cell_at(p).ok_or_else(|| {
                    Error::invalid(at(), format!("start cell {p} is not a free cell of map {}", map.name))
                })?;
                list.push(cell);
            }
            if let Some(first) = lists.first().map(Vec::len).filter(|&n| n != list.len()) {
                return Err(Error::invalid(
                    at(),
                    format!("expected {first} start cells like the first list, found {}", list.len()),
                ));
            }
            lists.push(list);
        }
        if lists.is_empty() {
            return Err(Error::invalid(origin.to_string(), "no start lists in the table"));
        }
        Ok(StartSchedule::Table(lists))
    }

    /// Largest number of episodes per task the schedule can serve.
    pub fn max_episodes(&self) -> usize {
        match self {
            StartSchedule::Seeded { .. } => usize::MAX,
            StartSchedule::Table(lists) => lists[0].len(),
        }
    }

    /// The `episodes` start cells of iteration `iteration` (1-based), the same for every task.
    pub fn starts(&self, iteration: usize, episodes: usize) -> Vec<usize> {
        self.start_cells(iteration, episodes).collect()
    }

    /// The cells of [`StartSchedule::starts`] one at a time, each drawn as it is taken: any
    /// number of them in constant memory (`sef eval --episodes`).
    pub fn start_cells(&self, iteration: usize, episodes: usize) -> StartCells<'_> {
        match self {
            StartSchedule::Seeded { seed, n_cells } => {
                // A generator per iteration: the starts do not depend on what else the run drew.
                let mut rng = ChaCha8Rng::seed_from_u64(*seed);
                rng.set_stream(START_STREAM);
                rng.set_word_pos(iteration as u128 * 1024);
                StartCells::Seeded {
                    rng: Box::new(rng),
                    n_cells: *n_cells,
                    left: episodes,
                }
            }
            StartSchedule::Table(lists) => StartCells::Table(lists[iteration % lists.len()][..episodes].iter()),
        }
    }
}

/// An iterator over an iteration's start cells ([`StartSchedule::start_cells`]).
pub enum StartCells<'a> {
    /// Drawn from the iteration's generator, `left` more.
    Seeded {
        rng: Box<ChaCha8Rng>,
        n_cells: usize,
        left: usize,
    },
    /// Read from the table's list.
    Table(std::slice::Iter<'a, usize>),
}

impl Iterator for StartCells<'_> {
    type Item = usize;

    fn next(&mut self) -> Option<usize> {
        match self {
            StartCells::Seeded { rng, n_cells, left } => {
                *left = left.checked_sub(1)?;
                Some(rng.random_range(0..*n_cells))
            }
            StartCells::Table(cells) => cells.next().copied(),
        }
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let n = match self {
            StartCells::Seeded { left, .. } => *left,
            StartCells::Table(cells) => cells.len(),
        };
        (n, Some(n))
    }
}
