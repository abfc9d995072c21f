//! Simulated observers: the responses CSV a real session writes (same schedules) and the truth
//! they were drawn from as JSON beside it.

use std::path::PathBuf;

use anyhow::Context as _;
use lacelab_session::{
    Experiment, ObserverConfig, SpecularReading, simulate_observers, write_responses_csv,
};

use crate::write_atomic;

/// How many observers to simulate and where to write what they did.
#[derive(Debug, Clone)]
pub struct SimulateOptions {
    /// Number of observers (P001, P002, …).
    pub n_observers: usize,
    /// Seed of the observers' draws (the schedules use the experiment's own seed).
    pub seed: u64,
    /// Responses CSV to write.
    pub output: PathBuf,
    /// Truth JSON to write; `None`: beside the CSV, `<stem>.truth.json`.
    pub truth: Option<PathBuf>,
    /// Which reading of the paper sets the sign of specular reflectance in the impressions.
    pub specular_reading: SpecularReading,
}

/// What a simulation wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulateOutcome {
    pub n_judgements: usize,
    pub truth_path: PathBuf,
    /// Why the design is not balanced, when it is not.
    pub unbalanced_note: Option<String>,
}

/// Simulates the observers on `experiment` and writes both files, each through a temporary
/// file (the CSV's folder is created when missing).
pub fn simulate(
    experiment: &Experiment,
    options: &SimulateOptions,
) -> anyhow::Result<SimulateOutcome> {
    let mut config = ObserverConfig::new(options.n_observers, options.seed);
    config.specular_reading = options.specular_reading;
    let sim = simulate_observers(experiment, &config)?;
    let truth_path = options
        .truth
        .clone()
        .unwrap_or_else(|| options.output.with_extension("truth.json"));
    if let Some(dir) = options
        .output
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
    {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let mut csv = Vec::new();
    write_responses_csv(&sim.rows, &mut csv)
        .with_context(|| format!("writing {}", options.output.display()))?;
    write_atomic(&options.output, &csv)?;
    let mut json = serde_json::to_string_pretty(&sim.truth)?;
    json.push('\n');
    write_atomic(&truth_path, json.as_bytes())?;
    Ok(SimulateOutcome {
        n_judgements: sim.rows.len(),
        truth_path,
        unbalanced_note: (!sim.truth.design_balanced).then(|| sim.truth.design_note.clone()),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn simulated_responses_and_truth_are_written_beside_each_other() {
        let dir = tempfile::tempdir().expect("test");
        let output = dir.path().join("ratings").join("responses.csv");
        let experiment = lacelab_session::bundled::lace_curtain();
        let outcome = simulate(
            &experiment,
            &SimulateOptions {
                n_observers: 2,
                seed: 1,
                output: output.clone(),
                truth: None,
                specular_reading: SpecularReading::Text,
            },
        )
        .expect("test");
        assert_eq!(outcome.truth_path, output.with_extension("truth.json"));
        assert!(outcome.truth_path.exists());
        let text = std::fs::read_to_string(&output).expect("test");
        assert_eq!(text.lines().count(), outcome.n_judgements + 1);
    }
}
