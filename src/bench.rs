//! `sef bench`: per-iteration timings of fixed cases, fast path beside the plain reference
//! path in the same process.

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use crate::backend::Backend;
use crate::config::TrainConfig;
use crate::error::Result;
use crate::methods::{Method, Timing};
use crate::train::Run;

/// One benchmark case.
#[derive(Clone, Debug)]
pub struct Case {
    pub map: String,
    pub method: Method,
    pub rollouts: usize,
}

/// The fixed set: every paper map × method × rollouts 8 and 24 (no oracle on map 4, which
/// has no regions: its oracle would be the computed one, not the paper's).
pub fn default_cases() -> Vec<Case> {
    let mut out = Vec::new();
    for map in ["map1", "map2", "map4_nowall"] {
        for method in Method::ALL {
            if map == "map4_nowall" && method == Method::Oracle {
                continue;
            }
            for rollouts in [8, 24] {
                out.push(Case {
                    map: map.to_string(),
                    method,
                    rollouts,
                });
            }
        }
    }
    out
}

/// Medians of one path's iterations.
#[derive(Clone, Copy, Debug, Default)]
pub struct Measured {
    pub timing: Timing,
    pub total_ms: f64,
    pub steps_per_s: f64,
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

/// One path's measured iterations.
#[derive(Default)]
struct Samples {
    parts: Vec<Timing>,
    totals_ms: Vec<f64>,
    steps: u64,
    secs: f64,
}

impl Samples {
    fn measured(&self) -> Measured {
        let med = |f: fn(&Timing) -> f64| median(self.parts.iter().map(|t| f(t) * 1e3).collect());
        Measured {
            timing: Timing {
                snapshot: med(|t| t.snapshot),
                rollouts: med(|t| t.rollouts),
                loss: med(|t| t.loss),
                update: med(|t| t.update),
            },
            total_ms: median(self.totals_ms.clone()),
            steps_per_s: self.steps as f64 / self.secs,
        }
    }
}

/// One iteration of `run` on the fast or the plain path, timed into `samples` if given.
fn step(run: &mut Run, fast: bool, samples: Option<&mut Samples>) -> Result<()> {
    run.config.fast = fast;
    let (t, steps) = (Instant::now(), run.env_steps);
    let log = run.step()?;
    let secs = t.elapsed().as_secs_f64();
    if let Some(s) = samples {
        s.totals_ms.push(secs * 1e3);
        s.parts.push(log.timing);
        s.steps += run.env_steps - steps;
        s.secs += secs;
    }
    Ok(())
}

/// One timed plain iteration of `run`, then the fast path's unmeasured ones.
fn step_plain(run: &mut Run, reference: &mut Samples) -> Result<()> {
    step(run, false, Some(reference))?;
    for _ in 0..WARM_AFTER_PLAIN {
        step(run, true, None)?;
    }
    Ok(())
}

/// One plain iteration per this many fast ones: the plain path is about ten times slower.
const FAST_PER_PLAIN: usize = 4;

/// Fast iterations run unmeasured after each plain one.
const WARM_AFTER_PLAIN: usize = 2;

/// `iterations` measured iterations of the fast path after `warmup`, and, with `plain`, a
/// quarter as many (at least 3) of the plain path, on one run: after every
/// `FAST_PER_PLAIN`-th fast iteration one is run and timed by the plain path, the same math
/// (map 2 `z`, 40 iterations all plain or all fast: the same episodes, batches and Z maps,
/// the losses equal to rounding), so both paths are timed at the same stage of training and
/// a slow spell of the machine slows both alike. That matters: the plain path's cost grows
/// over training with the batches (a plain run of map 2 `z` E = 24 took 116 ms/it over
/// iterations 9-24, 151 over 25-40), while the host pass's does not. A measured iteration
/// follows an iteration of its own path, as in a real run: after each plain iteration, which
/// leaves the caches and the allocator full of its own data, the fast path runs two
/// iterations unmeasured (measured on map 2: the first fast iteration after a plain one took
/// 0.8-1.1 ms longer than the others, the second still 0.3 ms above its run's median; after
/// two, every position in the cycle lies within 0.1 ms of it).
pub fn measure(
    case: &Case,
    maps: &Path,
    backend: Backend,
    warmup: usize,
    iterations: usize,
    plain: bool,
) -> Result<(Measured, Option<Measured>)> {
    let mut run = Run::new(TrainConfig {
        map: maps.join(format!("{}.toml", case.map)),
        method: case.method,
        rollouts: case.rollouts,
        iterations: usize::MAX,
        backend,
        ..TrainConfig::default()
    })?;
    for _ in 0..warmup {
        step(&mut run, true, None)?;
    }
    let (mut fast, mut reference) = (Samples::default(), Samples::default());
    for i in 1..=iterations {
        step(&mut run, true, Some(&mut fast))?;
        if plain && i % FAST_PER_PLAIN == 0 {
            step_plain(&mut run, &mut reference)?;
        }
    }
    while plain && reference.parts.len() < 3 {
        step_plain(&mut run, &mut reference)?;
    }
    Ok((fast.measured(), plain.then(|| reference.measured())))
}

/// Floating-point operations of one full-batch step of every network on every row: a
/// forward and a backward pass (about twice the forward's products), the first layer a
/// lookup, 2 flops per multiply-add. The host pass runs the backward only on rows with
/// samples, so where the rollouts visit few cells it does less than this.
pub fn flop_floor(run: &Run) -> f64 {
    let mut flops = 0.0;
    for t in run.agent.all() {
        let rows = if t.name.starts_with("z_") {
            run.map.cells.len()
        } else {
            run.agent.n_task_rows()
        };
        let dims: Vec<usize> = t.net.layers.iter().map(|l| l.weight.dims()[1]).collect();
        let dense: usize = dims.windows(2).map(|w| w[0] * w[1]).sum();
        flops += 3.0 * 2.0 * rows as f64 * dense as f64;
    }
    flops
}

/// Single-core f32 GEMM peak of this project's machine kind (AVX-512 Xeon, measured;
/// `shared/spec/burn-notes.md`), the yardstick of the floor's time.
pub const GEMM_PEAK_GFLOPS: f64 = 150.0;

/// Runs the cases and returns the table (Markdown).
pub fn run(
    cases: &[Case],
    maps: &Path,
    backend: Backend,
    warmup: usize,
    iterations: usize,
    plain: bool,
    mut progress: impl FnMut(&str),
) -> Result<String> {
    let mut s = String::from(
        "| case | fast ms/it | snapshot | rollouts | loss | update | env steps/s | plain ms/it | plain/fast | floor GFLOP/it | floor ms at peak | floor / fast |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for case in cases {
        let name = format!("{} {} E={}", case.map, case.method, case.rollouts);
        progress(&name);
        let (fast, plain) = measure(case, maps, backend, warmup, iterations, plain)?;
        let floor = flop_floor(&Run::new(TrainConfig {
            map: maps.join(format!("{}.toml", case.map)),
            method: case.method,
            rollouts: case.rollouts,
            ..TrainConfig::default()
        })?);
        let (plain_ms, ratio) = match plain {
            Some(p) => (
                format!("{:.1}", p.total_ms),
                format!("{:.1}x", p.total_ms / fast.total_ms),
            ),
            None => ("-".into(), "-".into()),
        };
        let t = fast.timing;
        let floor_ms = floor / (GEMM_PEAK_GFLOPS * 1e9) * 1e3;
        writeln!(
            s,
            "| {name} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.0} | {plain_ms} | {ratio} | {:.2} | {floor_ms:.1} | {:.0}% |",
            fast.total_ms,
            t.snapshot,
            t.rollouts,
            t.loss,
            t.update,
            fast.steps_per_s,
            floor / 1e9,
            100.0 * floor_ms / fast.total_ms
        )
        .expect("writing to a String");
    }
    Ok(s)
}
