//! Checking the baked stimulus set on a worker thread, baking what is missing or stale, and
//! turning the finished set into the ready session.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::mpsc::{Receiver, channel};

use lacelab_session::Experiment;
use lacelab_stimuli::{BakeSettings, Manifest, Progress};

use super::{BakeQuality, RatingApp, Ready, Repaint, Stage};
use crate::flow::Flow;
use crate::frames::{FrameCache, FrameRing, RING_FRAMES};

pub(crate) struct BakeJob {
    pub(crate) rx: Receiver<BakeMsg>,
    pub(crate) status: String,
    pub(crate) frames_done: usize,
    pub(crate) frames_total: usize,
    pub(crate) stimulus: String,
}

pub(crate) enum BakeMsg {
    Status(String),
    Progress(Progress),
    Done(Result<Manifest, String>),
}

pub(crate) fn start_bake(
    experiment: Experiment,
    experiment_dir: PathBuf,
    out: PathBuf,
    quality: BakeQuality,
    repaint: Repaint,
) -> BakeJob {
    let (tx, rx) = channel();
    std::thread::spawn(move || {
        let send = |m: BakeMsg| {
            let _ = tx.send(m);
            repaint();
        };
        match lacelab_stimuli::check_baked(&experiment, &experiment_dir, &out) {
            Ok(manifest) => {
                send(BakeMsg::Done(Ok(manifest)));
                return;
            }
            Err(why) => send(BakeMsg::Status(format!("Baking the stimuli first: {why}"))),
        }
        // A set that exists keeps the settings it was baked with (only what is missing or
        // stale is redone); a new one gets the requested quality.
        let existing = std::fs::read_to_string(out.join("manifest.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<Manifest>(&t).ok())
            .and_then(|m| m.stimuli.first().map(|e| e.settings.clone()));
        let settings = existing.unwrap_or_else(|| match quality {
            BakeQuality::Standard => BakeSettings::standard(&experiment),
            BakeQuality::Quick => BakeSettings::quick(&experiment),
        });
        let gpu = match lacelab_render::GpuContext::new() {
            Ok(g) => g,
            Err(e) => {
                send(BakeMsg::Status(format!(
                    "no GPU ({e}); rendering on the CPU"
                )));
                None
            }
        };
        let result = lacelab_stimuli::bake(
            &experiment,
            &experiment_dir,
            &out,
            &settings,
            gpu.as_ref(),
            &mut |p| send(BakeMsg::Progress(p)),
        )
        .map(|o| o.manifest)
        .map_err(|e| format!("Baking the stimuli into {} failed: {e}", out.display()));
        send(BakeMsg::Done(result));
    });
    BakeJob {
        rx,
        status: "Checking the baked stimuli…".into(),
        frames_done: 0,
        frames_total: 0,
        stimulus: String::new(),
    }
}

impl RatingApp {
    pub(crate) fn poll_bake(&mut self) {
        let Stage::Preparing(job) = &mut self.stage else {
            return;
        };
        let mut done = None;
        while let Ok(msg) = job.rx.try_recv() {
            match msg {
                BakeMsg::Status(s) => job.status = s,
                BakeMsg::Progress(Progress::Stimulus {
                    id,
                    index,
                    total,
                    frames,
                }) => {
                    job.stimulus = format!("{id} ({} of {total})", index + 1);
                    job.frames_done = 0;
                    job.frames_total = frames;
                }
                BakeMsg::Progress(Progress::Frame) => job.frames_done += 1,
                BakeMsg::Progress(Progress::Reused { id } | Progress::FromCache { id }) => {
                    job.stimulus = format!("{id}: up to date");
                }
                BakeMsg::Done(r) => done = Some(r),
            }
        }
        let Some(result) = done else {
            return;
        };
        self.stage = match (result, &self.config.experiment) {
            (Ok(manifest), Ok(experiment)) => {
                let keys: BTreeMap<String, String> = manifest
                    .stimuli
                    .iter()
                    .map(|e| (e.id.clone(), e.content_key.clone()))
                    .collect();
                let repaint = self.repaint.clone();
                let cache =
                    FrameCache::new(&self.config.stimuli_dir, &manifest, 4, move || repaint());
                let mut flow = Flow::new(experiment.clone(), &self.config.data_dir, keys);
                if let Some(fs) = &self.log_fs {
                    flow = flow.with_fs(fs.clone());
                }
                Stage::Ready(Box::new(Ready {
                    flow,
                    cache,
                    manifest,
                    playing: None,
                    textures: [None, None],
                    native: [None, None],
                    shown: [None, None],
                    rings: [FrameRing::new(RING_FRAMES), FrameRing::new(RING_FRAMES)],
                }))
            }
            (Err(e), _) => Stage::Fatal(e),
            (_, Err(e)) => Stage::Fatal(e.clone()),
        };
    }
}
