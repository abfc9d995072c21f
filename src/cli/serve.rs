//! `lacelab serve EXPERIMENT [--listen ADDR] [--db URL] [--stimuli DIR] [--quick-bake]`: the
//! rating session in participants' browsers (crates/server). The stimuli are baked first when
//! missing or stale, as the window does; the responses go to `--db` (default: an SQLite file
//! in the data folder). Prints the participant URL and the experimenter token.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Context;
use lacelab_server::{AppState, FrameSet, StimulusSet, Store};
use lacelab_session::Experiment;
use lacelab_stimuli::{BakeScope, Manifest};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Experiment folder (experiment.toml with its optional [online] table, fabrics/, scenes/).
    pub experiment: PathBuf,
    /// Address to listen on. Put a TLS reverse proxy in front for the internet (docs/server.md).
    #[arg(long, default_value = "127.0.0.1:8080")]
    pub listen: SocketAddr,
    /// Response store: sqlite://FILE or postgres://USER@HOST/DB (default:
    /// sqlite://DATA/responses.db).
    #[arg(long, value_name = "URL")]
    pub db: Option<String>,
    /// Data folder of the default SQLite store.
    #[arg(long, value_name = "DIR", default_value = "data")]
    pub data: PathBuf,
    /// Baked stimulus set (default: baked/ in the experiment folder); baked first when missing
    /// or out of date.
    #[arg(long, value_name = "DIR")]
    pub stimuli: Option<PathBuf>,
    /// Bake missing stimuli at the quick settings instead of the standard ones.
    #[arg(long)]
    pub quick_bake: bool,
    /// Experimenter token (default: $LACELAB_EXPERIMENTER_TOKEN, else a random one; printed
    /// at start).
    #[arg(long)]
    pub token: Option<String>,
}

/// The default store URL for a data folder.
pub fn default_db(data: &Path) -> anyhow::Result<String> {
    std::fs::create_dir_all(data)
        .with_context(|| format!("creating the data folder {}", data.display()))?;
    Ok(format!("sqlite://{}", data.join("responses.db").display()))
}

/// The baked set, baked first when missing or stale (the window's rule: an existing set keeps
/// its settings).
fn stimulus_set(
    experiment: &Experiment,
    experiment_dir: &Path,
    out: &Path,
    quick: bool,
) -> anyhow::Result<StimulusSet> {
    let manifest = match lacelab_stimuli::check_baked(experiment, experiment_dir, out) {
        Ok(m) => m,
        Err(why) => {
            eprintln!("baking the stimuli first: {why}");
            let existing = std::fs::read_to_string(out.join("manifest.json"))
                .ok()
                .and_then(|t| serde_json::from_str::<Manifest>(&t).ok())
                .and_then(|m| m.stimuli.first().map(|e| e.settings.clone()));
            let settings = existing
                .unwrap_or_else(|| lacelab_pipeline::bake::base_settings(experiment, quick));
            let bar = super::bake::BakeBar::new()?;
            let outcome = lacelab_pipeline::bake::bake(
                experiment,
                experiment_dir,
                out,
                &settings,
                BakeScope::WHOLE,
                &mut |p| bar.show(p),
            );
            bar.finish();
            outcome?.manifest
        }
    };
    Ok(StimulusSet {
        dir: out.to_owned(),
        stimuli: manifest
            .stimuli
            .iter()
            .map(|e| FrameSet {
                id: e.id.clone(),
                frames: e.frames,
                frame_rate_hz: e.frame_rate_hz,
                width: e.width,
                height: e.height,
                content_key: e.content_key.clone(),
            })
            .collect(),
    })
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let experiment = Experiment::load_dir(&args.experiment)
        .with_context(|| format!("loading the experiment in {}", args.experiment.display()))?;
    lacelab_server::settings::refuse_separate_file(&args.experiment).map_err(anyhow::Error::msg)?;
    let settings = experiment.online().clone();
    let stimuli_dir = args
        .stimuli
        .clone()
        .unwrap_or_else(|| args.experiment.join("baked"));
    let stimuli = stimulus_set(&experiment, &args.experiment, &stimuli_dir, args.quick_bake)?;
    let url = match &args.db {
        Some(url) => url.clone(),
        None => default_db(&args.data)?,
    };
    let token = args
        .token
        .clone()
        .or_else(|| std::env::var("LACELAB_EXPERIMENTER_TOKEN").ok())
        .filter(|t| !t.is_empty())
        .unwrap_or_else(lacelab_server::api::new_experimenter_token);
    let runtime = tokio::runtime::Runtime::new().context("starting the async runtime")?;
    runtime.block_on(async move {
        let store = Store::open(&url)
            .await
            .with_context(|| format!("opening the store {url}"))?;
        store.bind_experiment(&experiment).await?;
        let listener = tokio::net::TcpListener::bind(args.listen)
            .await
            .with_context(|| format!("listening on {}", args.listen))?;
        let addr = listener.local_addr()?;
        println!(
            "lacelab serve: experiment `{}`, store {url}",
            experiment.id()
        );
        println!("participants: http://{addr}/?participant=ID");
        println!("experimenter: http://{addr}/experimenter  token: {token}");
        let state = Arc::new(AppState::new(
            experiment,
            settings,
            store,
            Some(stimuli),
            token,
        ));
        let shutdown = async {
            let _ = tokio::signal::ctrl_c().await;
        };
        lacelab_server::serve(listener, state.clone(), shutdown).await?;
        state.store.close().await;
        anyhow::Ok(())
    })
}
