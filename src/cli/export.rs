//! `lacelab export EXPERIMENT --db URL -o DIR`: the online store written out as the window's
//! files (`<id>.csv`, `<id>.json` per participant), which `lacelab analyze` reads.

use std::path::{Path, PathBuf};

use anyhow::Context;
use lacelab_server::Store;
use lacelab_session::Experiment;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Experiment folder the responses belong to (its schedules give each row's pair).
    pub experiment: PathBuf,
    /// Response store: sqlite://FILE or postgres://…
    #[arg(long, value_name = "URL")]
    pub db: String,
    /// Output folder.
    #[arg(short = 'o', long = "output", value_name = "DIR")]
    pub output: PathBuf,
}

/// Exports the store at `url` (responses to the experiment in `experiment_dir`) into `out`.
fn export_store(
    experiment_dir: &Path,
    url: &str,
    out: &Path,
) -> anyhow::Result<Vec<lacelab_server::export::Exported>> {
    let experiment = Experiment::load_dir(experiment_dir)
        .with_context(|| format!("loading the experiment in {}", experiment_dir.display()))?;
    let runtime = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    runtime.block_on(async {
        let store = Store::open(url)
            .await
            .with_context(|| format!("opening the store {url}"))?;
        match store.experiment().await? {
            Some((_, hash)) if hash != experiment.hash() => anyhow::bail!(
                "the store {url} holds responses to another version of the experiment (hash \
                 {hash}, this is {})",
                experiment.hash()
            ),
            _ => {}
        }
        let exported = lacelab_server::export::export(&store, &experiment, out).await;
        store.close().await;
        Ok(exported?)
    })
}

/// A scratch folder removed when dropped.
pub struct Scratch(pub PathBuf);

impl Scratch {
    pub fn new() -> anyhow::Result<Scratch> {
        let dir = std::env::temp_dir().join(format!("lacelab-analyze-db-{}", std::process::id()));
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("creating the scratch folder {}", dir.display()))?;
        Ok(Scratch(dir))
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Every participant of the store in one responses CSV in `scratch` (the header once, then
/// each participant's exported rows), for `lacelab analyze --db`.
pub fn combined_csv(experiment_dir: &Path, url: &str, scratch: &Path) -> anyhow::Result<PathBuf> {
    let exported = export_store(experiment_dir, url, &scratch.join("participants"))?;
    let mut text = String::new();
    for (k, e) in exported.iter().enumerate() {
        let csv = std::fs::read_to_string(&e.csv)
            .with_context(|| format!("reading {}", e.csv.display()))?;
        let skip = usize::from(k > 0);
        for line in csv.lines().skip(skip) {
            text.push_str(line);
            text.push('\n');
        }
    }
    anyhow::ensure!(
        !exported.is_empty(),
        "the store {url} holds no participants"
    );
    let path = scratch.join("responses.csv");
    std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let exported = export_store(&args.experiment, &args.db, &args.output)?;
    let complete = exported.iter().filter(|e| e.complete).count();
    let trials: usize = exported.iter().map(|e| e.trials).sum();
    println!(
        "exported {} participants ({complete} complete, {trials} trials) into {}",
        exported.len(),
        args.output.display()
    );
    Ok(())
}
