//! The planner: the cheapest settings of each stage that meet the accuracy a user asks for,
//! chosen from the trade-off curves that `lacelab tradeoff` measured on this machine.
//!
//! Each stage's measured settings become [`Candidate`]s with a cost and the errors the report
//! measured for them:
//!
//! | stage | setting | cost | errors (tolerance keys) |
//! |---|---|---|---|
//! | cloth | preset | wall s per simulated s on the bundled curtain | `cantilever_deg` (chord-angle error at l/c = 2), `stretch` (worst edge strain of the run) |
//! | lut | table size N | bake ms | `lut` (largest relative error over the curtain's directions, worst truth) |
//! | render | path and samples (accurate) or LUT size and MSAA (realtime) | s per frame | `image` (mean relative luminance difference from the reference) |
//! | fit | points | fit ms (median) | `fit` (largest relative error of a fitted parameter vs the truth) |
//!
//! [`choose`] keeps, per stage, the candidates that meet every tolerance given for that stage
//! and takes the cheapest; a tighter tolerance only removes candidates, so it can never give a
//! cheaper choice. It says which tolerance ruled out the cheaper candidates (the one that bound
//! the choice), and a tolerance nothing meets is an error naming it and the best reachable value.

use std::collections::BTreeMap;
use std::fmt;

use serde_json::Value;

/// A tolerance key.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Key {
    /// Cantilever chord-angle error, degrees.
    CantileverDeg,
    /// Worst edge strain, fraction.
    Stretch,
    /// Mean relative image difference from the accurate reference, fraction.
    Image,
    /// Largest relative LUT error, fraction.
    Lut,
    /// Largest relative fitted-parameter error, fraction.
    Fit,
}

impl Key {
    pub const ALL: [Key; 5] = [
        Key::CantileverDeg,
        Key::Stretch,
        Key::Image,
        Key::Lut,
        Key::Fit,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Key::CantileverDeg => "cantilever_deg",
            Key::Stretch => "stretch",
            Key::Image => "image",
            Key::Lut => "lut",
            Key::Fit => "fit",
        }
    }

    /// The stage whose setting the key constrains.
    pub fn stage(self) -> Stage {
        match self {
            Key::CantileverDeg | Key::Stretch => Stage::Cloth,
            Key::Image => Stage::Render,
            Key::Lut => Stage::Lut,
            Key::Fit => Stage::Fit,
        }
    }

    fn unit(self) -> &'static str {
        match self {
            Key::CantileverDeg => "°",
            _ => "",
        }
    }
}

impl fmt::Display for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A stage with a quality knob.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Stage {
    Cloth,
    Lut,
    Render,
    Fit,
}

impl Stage {
    pub fn name(self) -> &'static str {
        match self {
            Stage::Cloth => "cloth",
            Stage::Lut => "lut",
            Stage::Render => "render",
            Stage::Fit => "fit",
        }
    }
}

/// Parses `KEY=VALUE,...` (keys: `cantilever_deg`, `stretch`, `image`, `lut`, `fit`; values
/// finite and > 0).
pub fn parse_tolerances(text: &str) -> Result<BTreeMap<Key, f64>, String> {
    let mut out = BTreeMap::new();
    for part in text.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (k, v) = part
            .split_once('=')
            .ok_or_else(|| format!("tolerance {part:?}: expected KEY=VALUE"))?;
        let key = Key::ALL
            .into_iter()
            .find(|key| key.name() == k.trim())
            .ok_or_else(|| {
                format!(
                    "tolerance {part:?}: unknown key {:?}; the keys are {}",
                    k.trim(),
                    Key::ALL.map(Key::name).join(", ")
                )
            })?;
        let value: f64 = v
            .trim()
            .parse()
            .map_err(|_| format!("tolerance {part:?}: {:?} is not a number", v.trim()))?;
        if !(value.is_finite() && value > 0.0) {
            return Err(format!("tolerance {part:?}: must be a finite value > 0"));
        }
        if out.insert(key, value).is_some() {
            return Err(format!("tolerance {key} given twice"));
        }
    }
    if out.is_empty() {
        return Err("no tolerance given (e.g. cantilever_deg=1,stretch=0.03)".into());
    }
    Ok(out)
}

/// One measured setting of a stage.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    pub stage: Stage,
    /// The setting, as a user writes it (e.g. `preset = "standard"`).
    pub setting: String,
    /// The setting for programs (e.g. `{"preset": "standard"}`).
    pub knobs: Value,
    /// Measured cost, in `cost_unit`.
    pub cost: f64,
    pub cost_unit: &'static str,
    /// Measured error per key.
    pub errors: BTreeMap<Key, f64>,
}

/// What the trade-off report lacks.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("trade-off report: {0}")]
pub struct ReportError(pub String);

fn f(v: &Value, what: &str) -> Result<f64, ReportError> {
    v.as_f64()
        .filter(|x| x.is_finite())
        .ok_or_else(|| ReportError(format!("{what} is missing or not a finite number")))
}

fn rows<'a>(v: &'a Value, what: &str) -> Result<&'a Vec<Value>, ReportError> {
    v.as_array()
        .ok_or_else(|| ReportError(format!("{what} is missing")))
}

/// The candidates of every stage in a `tradeoff.json`.
pub fn candidates(report: &Value) -> Result<Vec<Candidate>, ReportError> {
    let mut out = Vec::new();
    // Cloth: cantilever error and curtain cost/strain, joined by preset.
    let cloth = &report["cloth"];
    for c in rows(&cloth["curtain"], "cloth.curtain")? {
        let preset = c["preset"]
            .as_str()
            .ok_or_else(|| ReportError("cloth.curtain[].preset is missing".into()))?;
        let cantilever = rows(&cloth["cantilever"], "cloth.cantilever")?
            .iter()
            .find(|r| r["preset"] == preset)
            .ok_or_else(|| ReportError(format!("no cantilever row for preset {preset}")))?;
        let mut errors = BTreeMap::new();
        errors.insert(
            Key::CantileverDeg,
            f(&cantilever["error_deg"], "cantilever error_deg")?.abs(),
        );
        errors.insert(Key::Stretch, f(&c["max_strain"], "curtain max_strain")?);
        out.push(Candidate {
            stage: Stage::Cloth,
            setting: format!("preset = \"{preset}\""),
            knobs: serde_json::json!({ "preset": preset }),
            cost: f(&c["wall_per_sim_s"], "curtain wall_per_sim_s")?,
            cost_unit: "wall s per simulated s",
            errors,
        });
    }
    // LUT: per size, the worst truth.
    let mut luts: BTreeMap<u64, (f64, f64)> = BTreeMap::new();
    for r in rows(&report["lut"]["rows"], "lut.rows")? {
        let size = r["size"]
            .as_u64()
            .ok_or_else(|| ReportError("lut.rows[].size is missing".into()))?;
        let error = f(&r["curtain_max_rel"], "lut curtain_max_rel")?;
        let cost = f(&r["bake_ms"], "lut bake_ms")?;
        let e = luts.entry(size).or_insert((0.0, 0.0));
        e.0 = e.0.max(error);
        e.1 = e.1.max(cost);
    }
    for (size, (error, cost)) in luts {
        out.push(Candidate {
            stage: Stage::Lut,
            setting: format!("LUT size {size}"),
            knobs: serde_json::json!({ "lut_size": size }),
            cost,
            cost_unit: "ms to bake",
            errors: [(Key::Lut, error)].into(),
        });
    }
    // Render: both paths.
    let render = &report["render"];
    for r in rows(&render["accurate"], "render.accurate")? {
        let (spa, lobe) = (
            r["samples_per_axis"].as_u64().unwrap_or(0),
            r["lobe_samples"].as_u64().unwrap_or(0),
        );
        out.push(Candidate {
            stage: Stage::Render,
            setting: format!("accurate path, {spa}×{spa} samples per pixel, {lobe} lobe samples"),
            knobs: serde_json::json!({ "path": "accurate", "samples_per_axis": spa, "lobe_samples": lobe }),
            cost: f(&r["seconds_per_frame"], "render seconds_per_frame")?,
            cost_unit: "s per frame",
            errors: [(
                Key::Image,
                f(&r["difference"]["mean_relative_linear"], "render difference")?,
            )]
            .into(),
        });
    }
    for r in rows(&render["realtime"], "render.realtime")? {
        let (lut, msaa) = (
            r["lut_size"].as_u64().unwrap_or(0),
            r["msaa"].as_u64().unwrap_or(0),
        );
        out.push(Candidate {
            stage: Stage::Render,
            setting: format!("realtime path, LUT {lut}, MSAA {msaa}"),
            knobs: serde_json::json!({ "path": "realtime", "lut_size": lut, "msaa": msaa }),
            cost: f(&r["seconds_per_frame"], "render seconds_per_frame")?,
            cost_unit: "s per frame",
            errors: [(
                Key::Image,
                f(
                    &r["difference"]["mean_relative_linear"],
                    "render difference",
                )?,
            )]
            .into(),
        });
    }
    // Fit: largest relative parameter error (parameters whose truth is 0 are skipped).
    for r in rows(&report["fit"]["rows"], "fit.rows")? {
        let points = r["points"].as_u64().unwrap_or(0);
        let mut worst: f64 = 0.0;
        for p in rows(&r["params"], "fit.rows[].params")? {
            let truth = f(&p["truth"], "fit param truth")?;
            if truth != 0.0 {
                worst = worst.max((f(&p["error"], "fit param error")? / truth).abs());
            }
        }
        out.push(Candidate {
            stage: Stage::Fit,
            setting: format!("{points} fit points"),
            knobs: serde_json::json!({ "points": points }),
            cost: f(&r["fit_ms_median"], "fit fit_ms_median")?,
            cost_unit: "ms per fit",
            errors: [(Key::Fit, worst)].into(),
        });
    }
    Ok(out)
}

/// The choice for one stage.
#[derive(Debug, Clone, PartialEq)]
pub struct Choice {
    pub stage: Stage,
    pub chosen: Candidate,
    /// The tolerances that ruled out every cheaper candidate (empty: the cheapest met them all).
    pub bound_by: Vec<Key>,
}

/// A tolerance no measured setting meets.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "{key} = {asked}{unit}: no measured setting meets it; the best reachable is {best:.4}{unit} ({setting}). Loosen it, or measure finer settings with `lacelab tradeoff`",
    unit = key.unit()
)]
pub struct Unmeetable {
    pub key: Key,
    pub asked: f64,
    pub best: f64,
    pub setting: String,
}

fn meets(c: &Candidate, tolerances: &BTreeMap<Key, f64>) -> Vec<Key> {
    tolerances
        .iter()
        .filter(|(k, _)| k.stage() == c.stage)
        .filter(|(k, tol)| c.errors.get(k).is_none_or(|e| e > *tol))
        .map(|(k, _)| *k)
        .collect()
}

/// The cheapest candidate per constrained stage meeting every tolerance of that stage.
/// Stages without a tolerance are not chosen (their defaults stand).
pub fn choose(
    candidates: &[Candidate],
    tolerances: &BTreeMap<Key, f64>,
) -> Result<Vec<Choice>, Unmeetable> {
    let mut stages: Vec<Stage> = tolerances.keys().map(|k| k.stage()).collect();
    stages.sort();
    stages.dedup();
    let mut choices = Vec::new();
    for stage in stages {
        let mut of_stage: Vec<&Candidate> =
            candidates.iter().filter(|c| c.stage == stage).collect();
        of_stage.sort_by(|a, b| a.cost.total_cmp(&b.cost).then(a.setting.cmp(&b.setting)));
        let Some(pos) = of_stage
            .iter()
            .position(|c| meets(c, tolerances).is_empty())
        else {
            // Name the first tolerance of this stage that nothing meets on its own.
            let (key, asked) = tolerances
                .iter()
                .filter(|(k, _)| k.stage() == stage)
                .find(|(k, tol)| {
                    of_stage
                        .iter()
                        .all(|c| c.errors.get(k).is_none_or(|e| e > *tol))
                })
                .or_else(|| tolerances.iter().find(|(k, _)| k.stage() == stage))
                .map(|(k, t)| (*k, *t))
                .unwrap_or((Key::Fit, 0.0));
            let best = of_stage
                .iter()
                .filter_map(|c| c.errors.get(&key).map(|e| (*e, c)))
                .min_by(|a, b| a.0.total_cmp(&b.0));
            return Err(Unmeetable {
                key,
                asked,
                best: best.map_or(f64::NAN, |b| b.0),
                setting: best.map_or_else(|| "nothing measured".into(), |b| b.1.setting.clone()),
            });
        };
        let mut bound_by: Vec<Key> = of_stage[..pos]
            .iter()
            .flat_map(|c| meets(c, tolerances))
            .collect();
        bound_by.sort();
        bound_by.dedup();
        choices.push(Choice {
            stage,
            chosen: of_stage[pos].clone(),
            bound_by,
        });
    }
    Ok(choices)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn cloth(preset: &str, cost: f64, cantilever: f64, stretch: f64) -> Candidate {
        Candidate {
            stage: Stage::Cloth,
            setting: preset.into(),
            knobs: Value::Null,
            cost,
            cost_unit: "s",
            errors: [(Key::CantileverDeg, cantilever), (Key::Stretch, stretch)].into(),
        }
    }

    #[test]
    fn the_cheapest_that_meets_every_tolerance_and_what_bound_it() {
        let c = [
            cloth("draft", 0.1, 13.0, 0.03),
            cloth("standard", 1.0, 2.4, 0.05),
            cloth("reference", 10.0, 0.5, 0.01),
        ];
        let t = parse_tolerances("cantilever_deg=3").expect("valid");
        let choice = choose(&c, &t).expect("met");
        assert_eq!(choice[0].chosen.setting, "standard");
        assert_eq!(choice[0].bound_by, vec![Key::CantileverDeg]);
        let t = parse_tolerances("cantilever_deg=3,stretch=0.04").expect("valid");
        let choice = choose(&c, &t).expect("met");
        assert_eq!(choice[0].chosen.setting, "reference");
        assert_eq!(choice[0].bound_by, vec![Key::CantileverDeg, Key::Stretch]);
        let t = parse_tolerances("stretch=0.1").expect("valid");
        assert!(choose(&c, &t).expect("met")[0].bound_by.is_empty());
        let t = parse_tolerances("cantilever_deg=0.1").expect("valid");
        let e = choose(&c, &t).expect_err("unmeetable");
        assert_eq!(e.key, Key::CantileverDeg);
        assert_eq!(e.best, 0.5);
        assert!(
            e.to_string()
                .contains("best reachable is 0.5000° (reference)"),
            "{e}"
        );
    }

    #[test]
    fn bad_tolerances_are_named() {
        for (text, says) in [
            ("", "no tolerance"),
            ("cantilever", "KEY=VALUE"),
            ("speed=1", "unknown key \"speed\""),
            ("lut=x", "not a number"),
            ("lut=-1", "> 0"),
            ("lut=NaN", "> 0"),
            ("lut=1,lut=2", "given twice"),
        ] {
            let e = parse_tolerances(text).expect_err(text);
            assert!(e.contains(says), "{text}: {e}");
        }
    }

    fn arb_candidates() -> impl Strategy<Value = Vec<Candidate>> {
        prop::collection::vec((0.001f64..100.0, 0.0f64..20.0, 0.0f64..0.2), 1..8).prop_map(|v| {
            v.into_iter()
                .enumerate()
                .map(|(i, (cost, a, s))| cloth(&format!("c{i}"), cost, a, s))
                .collect()
        })
    }

    proptest! {
        /// A tighter tolerance never gives a cheaper choice, and every choice meets its
        /// tolerances.
        #[test]
        fn tighter_is_never_cheaper(
            c in arb_candidates(),
            a in 0.01f64..20.0,
            s in 0.001f64..0.2,
            shrink in 0.05f64..1.0,
        ) {
            let loose: BTreeMap<Key, f64> = [(Key::CantileverDeg, a), (Key::Stretch, s)].into();
            let tight: BTreeMap<Key, f64> =
                [(Key::CantileverDeg, a * shrink), (Key::Stretch, s)].into();
            match (choose(&c, &loose), choose(&c, &tight)) {
                (Ok(l), Ok(t)) => {
                    prop_assert!(t[0].chosen.cost >= l[0].chosen.cost);
                    for (choice, tol) in [(&l[0], &loose), (&t[0], &tight)] {
                        for (k, v) in tol {
                            prop_assert!(choice.chosen.errors[k] <= *v);
                        }
                    }
                }
                (Err(_), Ok(_)) => prop_assert!(false, "tighter met where looser did not"),
                _ => {}
            }
        }
    }
}
