//! The report's figures: learning curves in the paper's layout, Z maps, Z-oracle agreement.

use std::collections::BTreeMap;
use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::reference::Reference;
use super::stats::{bootstrap, mean, moving_average, spearman};
use super::{Groups, Metric};
use crate::env::{DistanceField, Map, Oracle};
use crate::error::{Error, Result, read_text};
use crate::iteration::Method;
use crate::plot::{Colorbar, Figure, GridPanel, PALETTE, heat, save_figure, save_grids};
use crate::sharing::z::pairs;
use crate::train::stop_point;

fn method_color(m: Method) -> RGBColor {
    PALETTE[Method::ALL.iter().position(|x| *x == m).unwrap_or(0)]
}

/// One curve of the figure: a method, or a method in a variant.
#[derive(Clone, PartialEq, Eq, PartialOrd, Ord)]
struct Series {
    method: Method,
    variant: Option<String>,
}

/// Every curve `groups` draws, each with its legend label and colour: by method where the
/// groups hold one variant (the paper's colours), one colour per method × variant otherwise.
fn series_styles(groups: &Groups) -> BTreeMap<Series, (String, RGBColor)> {
    let series: std::collections::BTreeSet<Series> = groups
        .keys()
        .map(|(_, method, variant)| Series {
            method: *method,
            variant: variant.clone(),
        })
        .collect();
    let one_variant = series
        .iter()
        .all(|s| s.variant == series.first().and_then(|f| f.variant.clone()));
    series
        .into_iter()
        .enumerate()
        .map(|(i, s)| {
            let style = match (&s.variant, one_variant) {
                (Some(v), false) => (format!("{} · {v}", s.method), PALETTE[i % PALETTE.len()]),
                _ => (s.method.name().to_string(), method_color(s.method)),
            };
            (s, style)
        })
        .collect()
}

/// One curve in one panel: x (M env steps), mean, band low and high (none for a reference
/// run, drawn dashed).
struct Line {
    label: String,
    color: RGBColor,
    x: Vec<f64>,
    y: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    dashed: bool,
}

fn lines_for(groups: &Groups, rollouts: usize, col: usize, metric: Metric) -> Vec<Line> {
    let styles = series_styles(groups);
    let mut out = Vec::new();
    for ((e, method, variant), runs) in groups {
        if *e != rollouts || col > runs[0].n_tasks() {
            continue;
        }
        let (label, color) = styles[&Series {
            method: *method,
            variant: variant.clone(),
        }]
            .clone();
        let smoothed: Vec<Vec<f64>> = runs.iter().map(|r| moving_average(&r.series(metric, col))).collect();
        let n = smoothed[0].len();
        // Every 5th iteration keeps the bootstrap cheap; curves are smooth at that spacing.
        let idx: Vec<usize> = (0..n).step_by(5).chain(std::iter::once(n - 1)).collect();
        let mut line = Line {
            label,
            color,
            x: Vec::new(),
            y: Vec::new(),
            lo: Vec::new(),
            hi: Vec::new(),
            dashed: false,
        };
        for &i in &idx {
            let at: Vec<f64> = smoothed.iter().map(|s| s[i]).collect();
            let est = bootstrap(&at, i as u64);
            line.x
                .push(mean(&runs.iter().map(|r| r.env_steps[i]).collect::<Vec<_>>()) / 1e6);
            line.y.push(est.mean);
            line.lo.push(est.lo);
            line.hi.push(est.hi);
        }
        out.push(line);
    }
    out
}

/// The reference runs of E = `rollouts` whose method `groups` has there (mean return over
/// tasks, with the same moving average as the report's runs, up to the runs' last
/// iteration), in their method's colour.
fn reference_lines(groups: &Groups, reference: &Reference, rollouts: usize) -> Vec<Line> {
    reference
        .runs
        .iter()
        .filter(|((_, e), _)| *e == rollouts)
        .filter_map(|((method, e), run)| {
            let runs = groups.iter().find(|((ge, gm, _), _)| ge == e && gm == method)?.1;
            Some((method, run, runs[0].env_steps.len().min(run.returns.len())))
        })
        .map(|(method, run, n)| {
            let y = moving_average(&run.returns[..n]);
            Line {
                label: format!("{method}: {}", reference.label),
                color: method_color(*method),
                x: run.env_steps[..n].iter().map(|s| s / 1e6).collect(),
                y,
                lo: Vec::new(),
                hi: Vec::new(),
                dashed: true,
            }
        })
        .collect()
}

/// How many curves each panel of `groups`' figure draws.
pub fn curves_per_panel(groups: &Groups) -> usize {
    series_styles(groups).len()
}

fn draw_curves<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, figure: &Curves) -> std::result::Result<(), String> {
    let Curves {
        groups,
        panels,
        metric,
        title,
    } = *figure;
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, ("sans-serif", 20)).map_err(err)?;
    let rollouts = rollouts_of(groups);
    let columns = panels.first().map_or(1, Vec::len);
    // The runs' values and the reference runs' (which may lie beyond them).
    let references = || panels.iter().flatten().flatten().filter(|l| l.dashed);
    let ys = || {
        groups
            .values()
            .flat_map(|g| g.iter().flat_map(|r| r.average(metric)))
            .chain(references().flat_map(|l| l.y.iter().copied()))
    };
    // Redundant steps from 0 (optimal); returns from their lowest up to their highest.
    let (y_min, y_max) = match metric {
        Metric::Redundant => (0.0, ys().fold(1.0f64, f64::max) * 1.05),
        Metric::Return => (ys().fold(0.0f64, f64::min) - 0.05, ys().fold(0.0f64, f64::max) + 0.05),
    };
    let areas = root.split_evenly((rollouts.len(), columns));
    for (r, &e) in rollouts.iter().enumerate() {
        for col in 0..columns {
            let area = &areas[r * columns + col];
            let lines = &panels[r][col];
            let x_max = lines.iter().flat_map(|l| l.x.iter().copied()).fold(0.01f64, f64::max);
            let caption = if col == 0 {
                format!("E = {e}: average over tasks")
            } else {
                format!("E = {e}: task {}", col - 1)
            };
            let mut chart = ChartBuilder::on(area)
                .caption(caption, ("sans-serif", 15))
                .margin(8)
                .x_label_area_size(36)
                .y_label_area_size(44)
                .build_cartesian_2d(0.0..x_max, y_min..y_max)
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_desc("million environment steps")
                .y_desc(metric.label())
                .x_labels(5)
                .y_labels(6)
                .label_style(("sans-serif", 12))
                .draw()
                .map_err(err)?;
            for l in lines {
                let c = l.color;
                let points = l.x.iter().zip(&l.y).map(|(&x, &y)| (x, y));
                let series = if l.dashed {
                    chart
                        .draw_series(DashedLineSeries::new(points, 6, 4, c.stroke_width(2)))
                        .map_err(err)?
                } else {
                    let band: Vec<(f64, f64)> =
                        l.x.iter()
                            .zip(&l.hi)
                            .map(|(&x, &y)| (x, y))
                            .chain(l.x.iter().zip(&l.lo).rev().map(|(&x, &y)| (x, y)))
                            .collect();
                    chart
                        .draw_series(std::iter::once(Polygon::new(band, c.mix(0.2).filled())))
                        .map_err(err)?;
                    chart
                        .draw_series(LineSeries::new(points, c.stroke_width(2)))
                        .map_err(err)?
                };
                if r == 0 && col == 0 {
                    let series = series.label(l.label.as_str());
                    let style = c.stroke_width(3);
                    if l.dashed {
                        series.legend(move |(x, y)| {
                            EmptyElement::at((x, y))
                                + PathElement::new(vec![(0, 0), (6, 0)], style)
                                + PathElement::new(vec![(11, 0), (18, 0)], style)
                        });
                    } else {
                        series.legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], style));
                    }
                }
            }
            if r == 0 && col == 0 && !groups.is_empty() {
                chart
                    .configure_series_labels()
                    .position(match metric {
                        Metric::Redundant => SeriesLabelPosition::LowerLeft,
                        // Returns start low and rise late: the upper left stays clear.
                        Metric::Return => SeriesLabelPosition::UpperLeft,
                    })
                    .background_style(WHITE.mix(0.85))
                    .border_style(BLACK)
                    .label_font(("sans-serif", 13))
                    .draw()
                    .map_err(err)?;
            }
        }
    }
    root.present().map_err(err)
}

fn rollouts_of(groups: &Groups) -> Vec<usize> {
    let mut rollouts: Vec<usize> = groups.keys().map(|k| k.0).collect();
    rollouts.dedup();
    rollouts
}

/// The learning-curve figure, rows = E: of redundant steps, columns = average + one per
/// task (the paper's layout); of returns, the average over tasks only, with `reference`'s
/// runs of each E dashed.
pub fn learning_curves(
    groups: &Groups,
    metric: Metric,
    reference: Option<&Reference>,
    stem: &Path,
    title: &str,
) -> Result<()> {
    let rollouts = rollouts_of(groups);
    let columns = match metric {
        Metric::Redundant => groups.values().map(|g| g[0].n_tasks()).max().unwrap_or(1) + 1,
        Metric::Return => 1,
    };
    // One column is drawn wide: the title and the legend need the room.
    let width = if columns == 1 { 800 } else { 330 * columns as u32 };
    let size = (width, 270 * rollouts.len() as u32 + 40);
    // The bands once for both pictures, a panel at a time (a stop may come between).
    let mut panels = Vec::new();
    for &e in &rollouts {
        let mut row = Vec::new();
        for col in 0..columns {
            stop_point("the report")?;
            let mut lines = lines_for(groups, e, col, metric);
            if let (Some(reference), 0) = (reference, col) {
                lines.extend(reference_lines(groups, reference, e));
            }
            row.push(lines);
        }
        panels.push(row);
    }
    save_figure(
        stem,
        size,
        &Curves {
            groups,
            panels: &panels,
            metric,
            title,
        },
    )
}

#[derive(Clone, Copy)]
struct Curves<'a> {
    groups: &'a Groups,
    /// The lines of each panel: `panels[row of E][column]`.
    panels: &'a [Vec<Vec<Line>>],
    metric: Metric,
    title: &'a str,
}

impl Figure for Curves<'_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> std::result::Result<(), String> {
        draw_curves(root, self)
    }
}

/// The Z share probabilities a run recorded: `z[(i, j)][iteration]` = per free cell.
pub struct ZMaps {
    pub z: BTreeMap<(usize, usize), BTreeMap<usize, Vec<f32>>>,
}

impl ZMaps {
    pub fn load(path: &Path, map: &Map) -> Result<ZMaps> {
        Self::parse(&read_text(path)?, &path.display().to_string(), map)
    }

    /// Parses `zmaps.csv` text of a run on `map`: every row a pair i < j of its tasks, a free
    /// cell and a probability in [0, 1]. Errors name `origin` and the line.
    pub fn parse(text: &str, origin: &str, map: &Map) -> Result<ZMaps> {
        let mut z: BTreeMap<(usize, usize), BTreeMap<usize, Vec<f32>>> = BTreeMap::new();
        for (n, line) in text.lines().skip(1).enumerate() {
            let bad = |why: &str| Error::invalid(format!("{origin}: line {}", n + 2), format!("malformed row ({why})"));
            let f: Vec<&str> = line.split(',').collect();
            if f.len() != 6 {
                return Err(bad("six columns"));
            }
            let u = |i: usize| f[i].parse::<usize>().map_err(|_| bad("whole numbers"));
            let (it, i, j, x, y) = (u(0)?, u(1)?, u(2)?, u(3)?, u(4)?);
            if !(i < j && j < map.n_tasks()) {
                return Err(bad("a pair i < j of the map's tasks"));
            }
            let v: f32 = f[5]
                .parse()
                .ok()
                .filter(|v| (0.0..=1.0).contains(v))
                .ok_or_else(|| bad("a probability in [0, 1]"))?;
            let cell = map
                .cell_at(crate::env::Pos::new(x, y))
                .ok_or_else(|| bad("a free cell of the map"))?;
            let row = z
                .entry((i, j))
                .or_default()
                .entry(it)
                .or_insert_with(|| vec![0.0; map.cells.len()]);
            row[cell] = v;
        }
        Ok(ZMaps { z })
    }

    /// Heat maps of Z(share|s) for one pair at up to 6 recorded iterations, on `scale`.
    pub fn draw(&self, map: &Map, pair: (usize, usize), scale: Scale, stem: &Path, title: &str) -> Result<()> {
        let Some(by_it) = self.z.get(&pair) else {
            return Err(Error::invalid(
                stem.display().to_string(),
                format!("no Z maps recorded for pair {pair:?}"),
            ));
        };
        let its: Vec<usize> = by_it.keys().copied().collect();
        let pick: Vec<usize> = if its.len() <= 6 {
            its.clone()
        } else {
            (0..6).map(|k| its[k * (its.len() - 1) / 5]).collect()
        };
        let panels: Vec<GridPanel> = pick
            .iter()
            .map(|it| {
                let z = &by_it[it];
                let (lo, hi) = match scale {
                    Scale::Fixed => (0.0, 1.0),
                    Scale::Auto => z.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &v| {
                        (lo.min(v), hi.max(v))
                    }),
                };
                GridPanel {
                    title: match scale {
                        Scale::Fixed => format!("iteration {it}"),
                        Scale::Auto => format!("iteration {it} ({lo:.2e} to {hi:.2e})"),
                    },
                    colors: z.iter().map(|&v| heat(v, lo, hi)).collect(),
                    labels: vec![
                        (map.goals[pair.0], pair.0.to_string()),
                        (map.goals[pair.1], pair.1.to_string()),
                    ],
                    arrows: None,
                }
            })
            .collect();
        let bar = Colorbar {
            min: 0.0,
            max: 1.0,
            label: "Z(share | s)".into(),
        };
        // Auto-scaled panels each have their range in their title, and no common bar.
        let bar = (scale == Scale::Fixed).then_some(&bar);
        save_grids(stem, map, title, &panels, 3, bar)
    }
}

/// A Z map's colour scale: [0, 1], or each panel from its own minimum to its maximum (as
/// the authors' plots).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Scale {
    Fixed,
    Auto,
}

/// How much two tasks want the same moves at each free cell: |A_i ∩ A_j| / |A_i ∪ A_j| of
/// their sets of optimal actions (None where the union is empty: a goal cell).
fn action_overlap(map: &Map, fields: &[DistanceField], (i, j): (usize, usize)) -> Vec<Option<f64>> {
    (0..map.cells.len())
        .map(|c| {
            let (a, b) = (fields[i].optimal_actions(map, c), fields[j].optimal_actions(map, c));
            let union = (a | b).count_ones();
            (union > 0).then(|| (a & b).count_ones() as f64 / union as f64)
        })
        .collect()
}

/// `z_overlap.csv`: per pair, E and recorded iteration, Spearman's correlation over free
/// cells between each run's Z(share|s) and the tasks' optimal-action overlap, mean over runs
/// with a 95% bootstrap interval (runs whose Z or overlap is constant have none).
pub fn overlap_csv(runs: &[(usize, &ZMaps)], map: &Map, fields: &[DistanceField]) -> String {
    let mut per: BTreeMap<((usize, usize), usize, usize), Vec<f64>> = BTreeMap::new();
    for &(e, z) in runs {
        for (&pair, by_it) in &z.z {
            let overlap = action_overlap(map, fields, pair);
            for (&it, values) in by_it {
                let (zs, os): (Vec<f64>, Vec<f64>) = values
                    .iter()
                    .zip(&overlap)
                    .filter_map(|(&v, o)| Some((v as f64, (*o)?)))
                    .unzip();
                per.entry((pair, e, it)).or_default().push(spearman(&zs, &os));
            }
        }
    }
    let mut s = String::from("task_i,task_j,rollouts,iteration,runs,spearman,spearman_lo,spearman_hi\n");
    for (((i, j), e, it), rs) in per {
        let f = finite(&rs);
        let est = if f.is_empty() {
            ",,".to_string()
        } else {
            let b = bootstrap(&f, (it * 1000 + i * 31 + j) as u64 + 7);
            format!("{},{},{}", b.mean, b.lo, b.hi)
        };
        s.push_str(&format!("{i},{j},{e},{it},{},{est}\n", f.len()));
    }
    s
}

/// Precision and recall of Z's decisions (Z(share|s) > 0.5) against the oracle.
pub fn precision_recall(z: &[f32], oracle: &Oracle, pair: (usize, usize)) -> (f64, f64) {
    let (mut tp, mut fp, mut fneg) = (0.0, 0.0, 0.0);
    for (c, &v) in z.iter().enumerate() {
        match (v > 0.5, oracle.share(c, pair.0, pair.1)) {
            (true, true) => tp += 1.0,
            (true, false) => fp += 1.0,
            (false, true) => fneg += 1.0,
            _ => {}
        }
    }
    let p = if tp + fp > 0.0 { tp / (tp + fp) } else { f64::NAN };
    let r = if tp + fneg > 0.0 { tp / (tp + fneg) } else { f64::NAN };
    (p, r)
}

type Curve = Vec<(f64, f64)>;
/// Precision and recall curves per (task pair, E).
type Agreement = BTreeMap<((usize, usize), usize), (Curve, Curve)>;
/// Per (task pair, E) and recorded iteration: each run's precision and recall.
type PerRun = BTreeMap<((usize, usize), usize), BTreeMap<usize, RunValues>>;
/// Each run's precision and recall at one recorded iteration.
type RunValues = (Vec<f64>, Vec<f64>);

/// The finite values of `xs` (a run's precision is undefined where Z shares nowhere).
fn finite(xs: &[f64]) -> Vec<f64> {
    xs.iter().copied().filter(|x| x.is_finite()).collect()
}

fn per_run(runs: &[(usize, &ZMaps)], map: &Map, oracle: &Oracle) -> PerRun {
    let mut out = PerRun::new();
    let mut es: Vec<usize> = runs.iter().map(|r| r.0).collect();
    es.sort();
    es.dedup();
    for pair in pairs(map.n_tasks()) {
        for &e in &es {
            let by_it = out.entry((pair, e)).or_default();
            for (_, z) in runs.iter().filter(|r| r.0 == e) {
                for (&it, v) in z.z.get(&pair).into_iter().flatten() {
                    let (p, r) = precision_recall(v, oracle, pair);
                    let entry = by_it.entry(it).or_default();
                    entry.0.push(p);
                    entry.1.push(r);
                }
            }
        }
    }
    out
}

fn agreement_curves(per_run: &PerRun) -> Agreement {
    let curve = |by_it: &BTreeMap<usize, RunValues>, pick: fn(&RunValues) -> &Vec<f64>| {
        by_it
            .iter()
            .filter_map(|(&it, runs)| {
                let f = finite(pick(runs));
                (!f.is_empty()).then(|| (it as f64, mean(&f)))
            })
            .collect()
    };
    per_run
        .iter()
        .map(|(&key, by_it)| (key, (curve(by_it, |r| &r.0), curve(by_it, |r| &r.1))))
        .collect()
}

/// `z_agreement.csv`: per task pair, E and recorded iteration, the precision and recall of
/// Z's share decisions against the oracle, mean over runs with a 95% bootstrap interval, and
/// `oracle_share`, the fraction of free cells the oracle shares (the precision of sharing
/// everywhere, so the level a precision must beat).
pub fn agreement_csv(runs: &[(usize, &ZMaps)], map: &Map, oracle: &Oracle) -> String {
    let mut s = String::from(
        "task_i,task_j,rollouts,iteration,runs,precision,precision_lo,precision_hi,recall,recall_lo,recall_hi,oracle_share\n",
    );
    for (((i, j), e), by_it) in per_run(runs, map, oracle) {
        let shared = (0..map.cells.len()).filter(|&c| oracle.share(c, i, j)).count();
        let base = shared as f64 / map.cells.len() as f64;
        for (it, (p, r)) in by_it {
            let est = |xs: &[f64], seed: u64| {
                let f = finite(xs);
                if f.is_empty() {
                    ",,".to_string()
                } else {
                    let e = bootstrap(&f, seed);
                    format!("{},{},{}", e.mean, e.lo, e.hi)
                }
            };
            let seed = (it * 1000 + i * 31 + j) as u64;
            s.push_str(&format!(
                "{i},{j},{e},{it},{},{},{},{base}\n",
                p.len(),
                est(&p, seed),
                est(&r, seed + 1)
            ));
        }
    }
    s
}

fn draw_agreement<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    curves: &Agreement,
    n_tasks: usize,
    title: &str,
) -> std::result::Result<(), String> {
    let err = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, ("sans-serif", 18)).map_err(err)?;
    let ps = pairs(n_tasks);
    let cols = ps.len().min(3);
    let areas = root.split_evenly((ps.len().div_ceil(cols), cols));
    let x_max = curves
        .values()
        .flat_map(|(p, _)| p.iter().map(|x| x.0))
        .fold(1.0f64, f64::max);
    for (area, pair) in areas.iter().zip(&ps) {
        let mut chart = ChartBuilder::on(area)
            .caption(format!("tasks {} & {}", pair.0, pair.1), ("sans-serif", 15))
            .margin(8)
            .x_label_area_size(34)
            .y_label_area_size(40)
            .build_cartesian_2d(0.0..x_max, 0.0..1.05)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("iteration")
            .y_desc("precision / recall")
            .label_style(("sans-serif", 12))
            .draw()
            .map_err(err)?;
        for (((_, e), (prec, rec)), color) in curves
            .iter()
            .filter(|((p, _), _)| p == pair)
            .zip(PALETTE.iter().cycle())
        {
            let c = *color;
            let s = chart
                .draw_series(LineSeries::new(prec.iter().copied(), c.stroke_width(2)))
                .map_err(err)?;
            if *pair == ps[0] {
                s.label(format!("precision, E = {e}"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(3)));
            }
            let dashed = DashedLineSeries::new(rec.iter().copied(), 6, 4, c.stroke_width(2));
            let s = chart.draw_series(dashed).map_err(err)?;
            if *pair == ps[0] {
                s.label(format!("recall, E = {e}"))
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 8, y)], c.stroke_width(3)));
            }
        }
        if *pair == ps[0] {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 12))
                .draw()
                .map_err(err)?;
        }
    }
    root.present().map_err(err)
}

/// Z's agreement with the oracle over iterations: one panel per pair.
pub fn agreement(runs: &[(usize, &ZMaps)], map: &Map, oracle: &Oracle, stem: &Path) -> Result<()> {
    let curves = agreement_curves(&per_run(runs, map, oracle));
    let n = pairs(map.n_tasks()).len();
    let cols = n.min(3) as u32;
    let size = ((380 * cols).max(640), 300 * n.div_ceil(3) as u32 + 40);
    let title = "Z against the oracle: precision (solid), recall (dashed)";
    save_figure(
        stem,
        size,
        &AgreementFigure {
            curves: &curves,
            n_tasks: map.n_tasks(),
            title,
        },
    )
}

struct AgreementFigure<'a> {
    curves: &'a Agreement,
    n_tasks: usize,
    title: &'a str,
}

impl Figure for AgreementFigure<'_> {
    fn draw<DB: DrawingBackend>(&self, root: DrawingArea<DB, Shift>) -> std::result::Result<(), String> {
        draw_agreement(root, self.curves, self.n_tasks, self.title)
    }
}
