//! Oracle sharing decisions `share(s, i, j)` (spec §4): from the map's regions, or computed
//! from the distance fields for any map.

use super::map::Map;
use super::paths::DistanceField;

/// Where the oracle's decisions come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OracleSource {
    /// The map's own regions if it has them, else computed.
    Auto,
    /// The map's `regions` and `[sharing]` (the paper's oracle).
    Regions,
    /// Computed: i and j share s when their sets of optimal actions at s intersect (some
    /// move is optimal for both).
    Computed,
    /// Computed, stricter: i and j share s when their sets of optimal actions at s are
    /// equal (the tasks want the same thing there). On an open grid the intersecting rule
    /// shares on most cells, diagonal pairs included.
    ComputedEqual,
}

/// A per-cell, per-pair table of oracle decisions.
#[derive(Clone, Debug)]
pub struct Oracle {
    n_tasks: usize,
    /// `table[cell * n * n + i * n + j]`.
    table: Vec<bool>,
}

impl Oracle {
    /// Builds the oracle; `Regions` on a map without regions is an error for the caller to
    /// report, so it returns None.
    pub fn new(map: &Map, fields: &[DistanceField], source: OracleSource) -> Option<Oracle> {
        let n = map.n_tasks();
        let use_regions = match source {
            OracleSource::Regions => Some(map.regions.as_ref()?),
            OracleSource::Auto => map.regions.as_ref(),
            OracleSource::Computed | OracleSource::ComputedEqual => None,
        };
        let equal = source == OracleSource::ComputedEqual;
        let mut table = Vec::with_capacity(map.cells.len() * n * n);
        for cell in 0..map.cells.len() {
            let optimal: Vec<u8> = fields.iter().map(|f| f.optimal_actions(map, cell)).collect();
            for i in 0..n {
                for j in 0..n {
                    table.push(match use_regions {
                        Some(r) => r.shares(cell, i, j),
                        None if equal => optimal[i] == optimal[j],
                        None => i == j || optimal[i] & optimal[j] != 0,
                    });
                }
            }
        }
        Some(Oracle { n_tasks: n, table })
    }

    /// `share(s, i, j)`: tasks i and j share experience at free cell `cell`.
    pub fn share(&self, cell: usize, i: usize, j: usize) -> bool {
        let n = self.n_tasks;
        self.table[cell * n * n + i * n + j]
    }
}
