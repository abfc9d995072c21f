//! `lacelab plan --tolerance KEY=VALUE,... [--tradeoff FILE] [--refresh]`: the cheapest settings
//! per stage that meet the given accuracies, from this machine's measured trade-off curves
//! (lacelab-pipeline's planner). Without `--tradeoff` the curves come from a per-machine cache
//! (`$XDG_CACHE_HOME/lacelab/` or `~/.cache/lacelab/`, `tradeoff-<host>-<N>cpu.json`), measured
//! by `lacelab tradeoff --quick` when missing or with `--refresh`.

use std::path::PathBuf;

use lacelab_pipeline::planner::{Plan, PlanOptions, PlanProgress};

use super::tradeoff;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Accuracies to meet: cantilever_deg (chord-angle error, °), stretch (worst edge strain),
    /// image (mean relative difference from the accurate reference), lut (largest relative
    /// LUT error), fit (largest relative fitted-parameter error); e.g.
    /// `cantilever_deg=3,stretch=0.05`.
    #[arg(long)]
    pub tolerance: String,
    /// A `tradeoff.json` to plan from (default: this machine's cached one).
    #[arg(long)]
    pub tradeoff: Option<PathBuf>,
    /// Measure the curves again (`lacelab tradeoff --quick`) and replace the cached ones.
    #[arg(long)]
    pub refresh: bool,
    /// Also write the plan as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Plans from the tolerances; prints the choice per stage (and writes `--json`).
pub fn plan(args: &Args) -> anyhow::Result<Plan> {
    let plan = lacelab_pipeline::planner::plan(
        &PlanOptions {
            tolerance: args.tolerance.clone(),
            tradeoff: args.tradeoff.clone(),
            refresh: args.refresh,
        },
        &mut |p| match p {
            PlanProgress::Measuring { cache } => println!(
                "measuring this machine's trade-off curves (lacelab tradeoff --quick) → {}",
                cache.display()
            ),
            PlanProgress::Tradeoff(p) => tradeoff::print_progress(p),
        },
    )?;
    if let Some(report) = &plan.measured {
        tradeoff::print_summary(report);
    }
    print_plan(&plan);
    if let Some(out) = &args.json {
        lacelab_pipeline::write_atomic(out, plan.to_json()?.as_bytes())?;
        println!("wrote {}", out.display());
    }
    Ok(plan)
}

fn print_plan(plan: &Plan) {
    println!(
        "plan from {} ({}measured on {} cores):",
        plan.source.display(),
        if plan.quick { "quick curves, " } else { "" },
        plan.nproc
    );
    for c in &plan.choices {
        let errors: Vec<String> = c
            .chosen
            .errors
            .iter()
            .map(|(k, e)| {
                let asked = plan
                    .tolerances
                    .get(k)
                    .map_or(String::new(), |t| format!(" (≤ {t})"));
                format!("{k} {e:.4}{asked}")
            })
            .collect();
        let bound = if c.bound_by.is_empty() {
            "the cheapest measured setting already meets it".to_owned()
        } else {
            format!(
                "bound by {}",
                c.bound_by
                    .iter()
                    .map(|k| k.name())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        };
        println!(
            "  {}: {} — {:.4} {}; {}; {bound}",
            c.stage.name(),
            c.chosen.setting,
            c.chosen.cost,
            c.chosen.cost_unit,
            errors.join(", ")
        );
    }
    let unconstrained = plan.unconstrained();
    if !unconstrained.is_empty() {
        println!(
            "  no tolerance for {}: their defaults stand",
            unconstrained.join(", ")
        );
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    plan(&args).map(|_| ())
}
