//! `lacelab export EXPERIMENT --db URL -o DIR`: the online store written out as the window's
//! files (`<id>.csv`, `<id>.json` per participant), which `lacelab analyze` reads.

use std::path::PathBuf;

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

pub fn run(args: Args) -> anyhow::Result<()> {
    let experiment = Experiment::load_dir(&args.experiment)
        .with_context(|| format!("loading the experiment in {}", args.experiment.display()))?;
    let runtime = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    let exported = runtime.block_on(async {
        let store = Store::open(&args.db)
            .await
            .with_context(|| format!("opening the store {}", args.db))?;
        match store.experiment().await? {
            Some((_, hash)) if hash != experiment.hash() => anyhow::bail!(
                "the store {} holds responses to another version of the experiment (hash \
                 {hash}, this is {})",
                args.db,
                experiment.hash()
            ),
            _ => {}
        }
        let out = lacelab_server::export::export(&store, &experiment, &args.output).await;
        store.close().await;
        Ok(out?)
    })?;
    let complete = exported.iter().filter(|e| e.complete).count();
    let trials: usize = exported.iter().map(|e| e.trials).sum();
    println!(
        "exported {} participants ({complete} complete, {trials} trials) into {}",
        exported.len(),
        args.output.display()
    );
    Ok(())
}
