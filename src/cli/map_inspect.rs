//! `sef map check` and `sef map show`: a map's summary and its pictures.

use std::fmt::Write as _;
use std::path::Path;

use sef::env::{Map, Oracle, OracleSource, distance_fields};
use sef::error::Result;
use sef::plot::{Colorbar, GridPanel, PALETTE, check_drawable, heat, save_grids};
use sef::sharing::z::pairs;

/// Warnings for a map whose shortest paths do not fit in episodes of `max_steps` actions:
/// one per task whose longest (or mean) shortest path to its goal exceeds it, naming the
/// config key to raise.
pub fn path_length_warnings(map: &Map, max_steps: usize) -> Vec<String> {
    let mut out = Vec::new();
    for (k, f) in distance_fields(map).iter().enumerate() {
        let mean = f.mean();
        let longest = (0..map.cells.len())
            .map(|c| f.at(c))
            .max()
            .expect("a map has free cells");
        if mean > max_steps as f64 {
            out.push(format!(
                "task {k}: the mean shortest path to the goal, {mean:.1} actions, exceeds max_steps = {max_steps}: most episodes cannot reach the goal; raise `max_steps` in the train config"
            ));
        } else if longest as usize > max_steps {
            out.push(format!(
                "task {k}: the longest shortest path to the goal, {longest} actions, exceeds max_steps = {max_steps}: episodes from the farthest cells cannot reach the goal; raise `max_steps` in the train config"
            ));
        }
    }
    out
}

/// A human-readable summary: size, cells, goals, shortest paths, regions, oracle agreement.
pub fn summary(map: &Map) -> String {
    let mut s = String::new();
    let (iw, ih) = map.interior();
    let fields = distance_fields(map);
    let w = &mut s;
    writeln!(
        w,
        "map {}: {}",
        map.name,
        map.description.split_whitespace().collect::<Vec<_>>().join(" ")
    )
    .unwrap();
    writeln!(
        w,
        "  grid {} x {} (interior {iw} x {ih}, one-hot length {}), {}, {}",
        map.width,
        map.height,
        map.size_m(),
        counted(map.cells.len(), "free cell"),
        counted(map.n_tasks(), "task")
    )
    .unwrap();
    for (k, f) in fields.iter().enumerate() {
        let g = map.cells[map.goals[k]];
        let d: Vec<u32> = (0..map.cells.len()).map(|c| f.at(c)).collect();
        let mean = f.mean();
        writeln!(
            w,
            "  task {k}: goal ({}, {}), shortest path from a uniform start: mean {mean:.2}, max {}",
            g.x,
            g.y,
            d.iter().max().unwrap()
        )
        .unwrap();
    }
    let computed = Oracle::new(map, &fields, OracleSource::Computed).expect("computed oracle exists");
    match &map.regions {
        Some(r) => {
            for (letter, count) in r.cell_counts() {
                writeln!(
                    w,
                    "  region {letter}: {count} cells, sharing groups {:?}",
                    r.groups[&letter]
                )
                .unwrap();
            }
            let regions = Oracle::new(map, &fields, OracleSource::Regions).expect("map has regions");
            for (i, j) in pairs(map.n_tasks()) {
                let agree = (0..map.cells.len())
                    .filter(|&c| regions.share(c, i, j) == computed.share(c, i, j))
                    .count();
                writeln!(
                    w,
                    "  pair ({i}, {j}): regions share {} cells, computed oracle {}, agreeing on {agree} of {}",
                    count_shared(&regions, map, i, j),
                    count_shared(&computed, map, i, j),
                    map.cells.len()
                )
                .unwrap();
            }
        }
        None if map.n_tasks() < 2 => {
            writeln!(w, "  no oracle regions, and one task: nothing to share").unwrap();
        }
        None => {
            writeln!(w, "  no oracle regions; the computed oracle shares:").unwrap();
            for (i, j) in pairs(map.n_tasks()) {
                writeln!(w, "  pair ({i}, {j}): {} cells", count_shared(&computed, map, i, j)).unwrap();
            }
        }
    }
    s
}

/// `n` and `thing`, plural unless one.
fn counted(n: usize, thing: &str) -> String {
    if n == 1 {
        format!("1 {thing}")
    } else {
        format!("{n} {thing}s")
    }
}

fn count_shared(o: &Oracle, map: &Map, i: usize, j: usize) -> usize {
    (0..map.cells.len()).filter(|&c| o.share(c, i, j)).count()
}

const SHARED: plotters::style::RGBColor = plotters::style::RGBColor(102, 194, 165);
const NOT_SHARED: plotters::style::RGBColor = plotters::style::RGBColor(235, 235, 235);

fn goal_labels(map: &Map) -> Vec<(usize, String)> {
    map.goals.iter().enumerate().map(|(k, &g)| (g, k.to_string())).collect()
}

/// Writes the map's pictures into `out`: `map`, `regions`, `oracle` (per pair: the map's own
/// regions beside the computed oracle) and `distance` (each task's distance field).
pub fn pictures(map: &Map, out: &Path) -> Result<Vec<String>> {
    check_drawable(map)?;
    sef::kind::claim(out, sef::kind::Kind::Pictures)?;
    let fields = distance_fields(map);
    let free = vec![plotters::style::WHITE; map.cells.len()];
    let mut written = Vec::new();
    let mut save = |name: &str, title: &str, panels: &[GridPanel], cols: usize, bar: Option<&Colorbar>| -> Result<()> {
        save_grids(&out.join(name), map, title, panels, cols, bar)?;
        written.push(format!("{name}.png"));
        Ok(())
    };
    let base = GridPanel {
        title: "walls and goals".into(),
        colors: free,
        labels: goal_labels(map),
        arrows: None,
    };
    save("map", &format!("{}: walls and goals", map.name), &[base], 1, None)?;

    if let Some(r) = &map.regions {
        let letters: Vec<char> = r.cell_counts().into_keys().collect();
        let colors = r
            .letter
            .iter()
            .map(|l| PALETTE[letters.iter().position(|x| x == l).unwrap() % PALETTE.len()])
            .collect();
        // One label per region, on its first cell.
        let labels = letters
            .iter()
            .map(|l| (r.letter.iter().position(|x| x == l).unwrap(), l.to_string()))
            .collect();
        let legend = letters
            .iter()
            .map(|l| format!("{l}={:?}", r.groups[l]))
            .collect::<Vec<_>>()
            .join("  ");
        save(
            "regions",
            &format!("{}: oracle regions", map.name),
            &[GridPanel {
                title: legend,
                colors,
                labels,
                arrows: None,
            }],
            1,
            None,
        )?;
    }

    let computed = Oracle::new(map, &fields, OracleSource::Computed).expect("computed oracle exists");
    let regions = Oracle::new(map, &fields, OracleSource::Regions);
    let mut panels = Vec::new();
    for (i, j) in pairs(map.n_tasks()) {
        let paint = |o: &Oracle| {
            (0..map.cells.len())
                .map(|c| if o.share(c, i, j) { SHARED } else { NOT_SHARED })
                .collect()
        };
        if let Some(r) = &regions {
            panels.push(GridPanel {
                title: format!("regions: tasks {i} & {j}"),
                colors: paint(r),
                labels: goal_labels(map),
                arrows: None,
            });
        }
        panels.push(GridPanel {
            title: format!("computed: tasks {i} & {j}"),
            colors: paint(&computed),
            labels: goal_labels(map),
            arrows: None,
        });
    }
    let cols = if regions.is_some() { 2 } else { 3 };
    save(
        "oracle",
        &format!("{}: shared (green) / not shared (grey) per task pair", map.name),
        &panels,
        cols,
        None,
    )?;

    let max = fields
        .iter()
        .flat_map(|f| (0..map.cells.len()).map(|c| f.at(c)))
        .max()
        .unwrap_or(1) as f32;
    let panels: Vec<GridPanel> = fields
        .iter()
        .enumerate()
        .map(|(k, f)| GridPanel {
            title: format!("task {k}"),
            colors: (0..map.cells.len()).map(|c| heat(f.at(c) as f32, 0.0, max)).collect(),
            labels: goal_labels(map),
            arrows: None,
        })
        .collect();
    let bar = Colorbar {
        min: 0.0,
        max,
        label: "shortest-path distance to the goal (moves)".into(),
    };
    save(
        "distance",
        &format!("{}: distance fields", map.name),
        &panels,
        2,
        Some(&bar),
    )?;
    Ok(written)
}
