//! `sef show-policy`: each task policy's most likely action per cell, drawn as arrows.

use std::path::{Path, PathBuf};

use sef::Result;
use sef::evaluate::greedy_action;
use sef::kind::{Kind, claim};
use sef::losses::Layout;
use sef::plot::{Colorbar, GridPanel, check_drawable, heat, save_grids};
use sef::train::Run;

use super::values::Utf8Path;

#[derive(clap::Args)]
pub struct Args {
    /// A run folder, its checkpoint folder or a model folder.
    #[arg(long, value_parser = Utf8Path)]
    checkpoint: PathBuf,
    /// Folder for policy.png and policy.svg.
    #[arg(long, value_parser = Utf8Path)]
    out: PathBuf,
}

/// Draws the checkpoint's policies, then names the picture.
pub fn run(args: Args) -> Result<()> {
    let mut run = sef::train::checkpoint::load(&args.checkpoint)?;
    show_policy(&mut run, &args.out)?;
    outln!("wrote {}", args.out.join("policy.png").display())
}

/// Draws each task policy's most likely action per cell as arrows, coloured by its
/// probability, into `out/policy.png` and `.svg`.
pub fn show_policy(run: &mut Run, out: &Path) -> Result<()> {
    check_drawable(&run.map)?;
    claim(out, Kind::Pictures)?;
    let snapshot = run.agent.snapshot(Layout::PerRow)?;
    let panels: Vec<GridPanel> = snapshot
        .pi
        .iter()
        .enumerate()
        .map(|(k, pi)| GridPanel {
            title: format!("task {k}"),
            colors: pi.iter().map(|p| heat(p[greedy_action(p)], 0.0, 1.0)).collect(),
            labels: vec![(run.map.goals[k], k.to_string())],
            arrows: Some(pi.iter().map(greedy_action).collect()),
        })
        .collect();
    let title = format!(
        "{} on {}, iteration {}: most likely action",
        run.config.method, run.map.name, run.iteration
    );
    let bar = Colorbar {
        min: 0.0,
        max: 1.0,
        label: "probability of the drawn action".into(),
    };
    save_grids(&out.join("policy"), &run.map, &title, &panels, 2, Some(&bar))
}
