//! `lacelab plan --tolerance KEY=VALUE,... [--tradeoff FILE] [--refresh]`: the cheapest settings
//! per stage that meet the given accuracies, from this machine's measured trade-off curves
//! (lacelab-pipeline's planner). Without `--tradeoff` the curves come from a per-machine cache
//! (`$XDG_CACHE_HOME/lacelab/` or `~/.cache/lacelab/`, `tradeoff-<host>-<N>cpu.json`), measured
//! by `lacelab tradeoff --quick` when missing or with `--refresh`.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use lacelab_pipeline::plan::{Choice, candidates, choose, parse_tolerances};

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

/// Where this machine's trade-off curves are cached.
fn cache_path() -> anyhow::Result<PathBuf> {
    let base = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
        .context("neither XDG_CACHE_HOME nor HOME is set: give --tradeoff FILE")?;
    let host = std::fs::read_to_string("/etc/hostname")
        .ok()
        .map(|h| h.trim().to_owned())
        .filter(|h| {
            !h.is_empty()
                && h.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        })
        .unwrap_or_else(|| "this-machine".into());
    let nproc = std::thread::available_parallelism().map_or(1, |n| n.get());
    Ok(base
        .join("lacelab")
        .join(format!("tradeoff-{host}-{nproc}cpu.json")))
}

/// The trade-off report to plan from: the given file, or the cache (measured when missing).
fn report(args: &Args) -> anyhow::Result<(PathBuf, serde_json::Value)> {
    let path = match &args.tradeoff {
        Some(p) => p.clone(),
        None => {
            let cached = cache_path()?;
            if args.refresh || !cached.is_file() {
                println!(
                    "measuring this machine's trade-off curves (lacelab tradeoff --quick) → {}",
                    cached.display()
                );
                let tmp = tempdir_near(&cached)?;
                tradeoff::run(tradeoff::Args {
                    quick: true,
                    out: tmp.clone(),
                })?;
                let text = std::fs::read(tmp.join("tradeoff.json"))
                    .with_context(|| format!("reading {}", tmp.join("tradeoff.json").display()))?;
                lacelab_pipeline::write_atomic(&cached, &text)?;
                let _ = std::fs::remove_dir_all(&tmp);
            }
            cached
        }
    };
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    Ok((path, value))
}

fn tempdir_near(file: &Path) -> anyhow::Result<PathBuf> {
    let dir = file
        .parent()
        .context("cache path has no folder")?
        .join(format!(".tradeoff-{}", std::process::id()));
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    Ok(dir)
}

/// Plans from the tolerances; prints the choice per stage.
pub fn plan(args: &Args) -> anyhow::Result<Vec<Choice>> {
    let tolerances = parse_tolerances(&args.tolerance).map_err(anyhow::Error::msg)?;
    let (path, report) = report(args)?;
    let all = candidates(&report).with_context(|| path.display().to_string())?;
    let choices = choose(&all, &tolerances)?;
    println!(
        "plan from {} ({}measured on {} cores):",
        path.display(),
        if report["quick"].as_bool() == Some(true) {
            "quick curves, "
        } else {
            ""
        },
        report["nproc"]
    );
    for c in &choices {
        let errors: Vec<String> = c
            .chosen
            .errors
            .iter()
            .map(|(k, e)| {
                let asked = tolerances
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
    let unconstrained: Vec<&str> = ["cloth", "lut", "render", "fit"]
        .into_iter()
        .filter(|s| !choices.iter().any(|c| c.stage.name() == *s))
        .collect();
    if !unconstrained.is_empty() {
        println!(
            "  no tolerance for {}: their defaults stand",
            unconstrained.join(", ")
        );
    }
    if let Some(out) = &args.json {
        let json: Vec<serde_json::Value> = choices
            .iter()
            .map(|c| {
                serde_json::json!({
                    "stage": c.stage.name(),
                    "setting": c.chosen.setting,
                    "knobs": c.chosen.knobs,
                    "cost": c.chosen.cost,
                    "cost_unit": c.chosen.cost_unit,
                    "errors": c.chosen.errors.iter().map(|(k, v)| (k.name(), *v)).collect::<std::collections::BTreeMap<_, _>>(),
                    "bound_by": c.bound_by.iter().map(|k| k.name()).collect::<Vec<_>>(),
                })
            })
            .collect();
        let text = serde_json::to_string_pretty(&serde_json::json!({
            "tradeoff": path.display().to_string(),
            "tolerances": tolerances.iter().map(|(k, v)| (k.name(), *v)).collect::<std::collections::BTreeMap<_, _>>(),
            "choices": json,
        }))?;
        lacelab_pipeline::write_atomic(out, text.as_bytes())?;
        println!("wrote {}", out.display());
    }
    Ok(choices)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    plan(&args).map(|_| ())
}
