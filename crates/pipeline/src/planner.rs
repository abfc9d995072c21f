//! The planner on this machine (`lacelab plan`, `bake --tolerance`): [`plan`] reads the
//! trade-off curves from a given `tradeoff.json` or from a per-machine cache
//! (`$XDG_CACHE_HOME/lacelab/` or `~/.cache/lacelab/`, `tradeoff-<host>-<N>cpu.json`), measures
//! them with the quick trade-off run when the cache is missing or a refresh is asked for, and
//! chooses per stage with [`crate::plan::choose`].

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::Context as _;

use crate::plan::{Choice, Key, candidates, choose, parse_tolerances};
use crate::tradeoff::{self, TradeoffOptions, TradeoffProgress};

/// What to plan for.
#[derive(Debug, Clone)]
pub struct PlanOptions {
    /// Tolerances as a user writes them, e.g. `cantilever_deg=3,stretch=0.05`.
    pub tolerance: String,
    /// A `tradeoff.json` to plan from (`None`: this machine's cached one).
    pub tradeoff: Option<PathBuf>,
    /// Measure the cached curves again even when the cache exists.
    pub refresh: bool,
}

/// What [`plan`] reports while it works.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PlanProgress {
    /// The cache is missing (or a refresh was asked for): the curves are measured into it.
    Measuring { cache: PathBuf },
    /// A step of that measurement.
    Tradeoff(TradeoffProgress),
}

/// A plan: the choice per constrained stage and where its curves came from.
#[derive(Debug)]
pub struct Plan {
    /// The trade-off report planned from.
    pub source: PathBuf,
    /// Whether that report measured the quick curves.
    pub quick: bool,
    /// The cores the report was measured on, as the report gives it.
    pub nproc: serde_json::Value,
    pub tolerances: BTreeMap<Key, f64>,
    pub choices: Vec<Choice>,
    /// The report measured for this plan, when the cache was filled now.
    pub measured: Option<tradeoff::Report>,
}

impl Plan {
    /// The stages no tolerance constrains (their defaults stand).
    pub fn unconstrained(&self) -> Vec<&'static str> {
        ["cloth", "lut", "render", "fit"]
            .into_iter()
            .filter(|s| !self.choices.iter().any(|c| c.stage.name() == *s))
            .collect()
    }

    /// The plan as `lacelab plan --json` writes it.
    pub fn to_json(&self) -> anyhow::Result<String> {
        let json: Vec<serde_json::Value> = self
            .choices
            .iter()
            .map(|c| {
                serde_json::json!({
                    "stage": c.stage.name(),
                    "setting": c.chosen.setting,
                    "knobs": c.chosen.knobs,
                    "cost": c.chosen.cost,
                    "cost_unit": c.chosen.cost_unit,
                    "errors": c.chosen.errors.iter().map(|(k, v)| (k.name(), *v)).collect::<BTreeMap<_, _>>(),
                    "bound_by": c.bound_by.iter().map(|k| k.name()).collect::<Vec<_>>(),
                })
            })
            .collect();
        Ok(serde_json::to_string_pretty(&serde_json::json!({
            "tradeoff": self.source.display().to_string(),
            "tolerances": self.tolerances.iter().map(|(k, v)| (k.name(), *v)).collect::<BTreeMap<_, _>>(),
            "choices": json,
        }))?)
    }
}

/// Where this machine's trade-off curves are cached.
pub fn cache_path() -> anyhow::Result<PathBuf> {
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
fn report(
    options: &PlanOptions,
    on_progress: &mut dyn FnMut(PlanProgress),
) -> anyhow::Result<(PathBuf, serde_json::Value, Option<tradeoff::Report>)> {
    let mut measured = None;
    let path = match &options.tradeoff {
        Some(p) => p.clone(),
        None => {
            let cached = cache_path()?;
            if options.refresh || !cached.is_file() {
                on_progress(PlanProgress::Measuring {
                    cache: cached.clone(),
                });
                let report = tradeoff::measure(&TradeoffOptions { quick: true }, &mut |p| {
                    on_progress(PlanProgress::Tradeoff(p))
                })?;
                let folder = cached.parent().context("cache path has no folder")?;
                std::fs::create_dir_all(folder)
                    .with_context(|| format!("creating {}", folder.display()))?;
                crate::write_atomic(&cached, report.to_json()?.as_bytes())?;
                measured = Some(report);
            }
            cached
        }
    };
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    Ok((path, value, measured))
}

/// Plans from the tolerances: parses them, finds (or measures) the curves and chooses per
/// stage. Fails naming an unknown key, an unreadable report or an unmeetable tolerance.
pub fn plan(
    options: &PlanOptions,
    on_progress: &mut dyn FnMut(PlanProgress),
) -> anyhow::Result<Plan> {
    let tolerances = parse_tolerances(&options.tolerance).map_err(anyhow::Error::msg)?;
    let (source, report, measured) = report(options, on_progress)?;
    let all = candidates(&report).with_context(|| source.display().to_string())?;
    let choices = choose(&all, &tolerances)?;
    Ok(Plan {
        quick: report["quick"].as_bool() == Some(true),
        nproc: report["nproc"].clone(),
        source,
        tolerances,
        choices,
        measured,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_tradeoff_file_is_an_error_naming_it() {
        let dir = tempfile::tempdir().expect("test");
        let missing = dir.path().join("tradeoff.json");
        let e = plan(
            &PlanOptions {
                tolerance: "cantilever_deg=3".into(),
                tradeoff: Some(missing),
                refresh: false,
            },
            &mut |_| {},
        )
        .expect_err("test");
        assert!(format!("{e:#}").contains("tradeoff.json"), "{e:#}");
    }

    #[test]
    fn a_corrupt_tradeoff_file_is_an_error_naming_it() {
        let dir = tempfile::tempdir().expect("test");
        let path = dir.path().join("tradeoff.json");
        std::fs::write(&path, "{ not json").expect("test");
        let e = plan(
            &PlanOptions {
                tolerance: "cantilever_deg=3".into(),
                tradeoff: Some(path),
                refresh: false,
            },
            &mut |_| {},
        )
        .expect_err("test");
        assert!(format!("{e:#}").contains("parsing"), "{e:#}");
    }
}
