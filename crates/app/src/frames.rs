//! Baked stimulus frames in memory. The window shows baked frames (not the realtime renderer
//! live): on the software adapter a live 640×480 realtime frame costs ≈ 0.07–0.3 s per view,
//! far from 30 fps for two views, while showing a decoded frame is a texture upload. Frames of
//! the trial's two stimuli are decoded on a background thread and kept, with the next trial's,
//! in a small cache, so memory stays at a few stimuli whatever the experiment's size.

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, channel};

use lacelab_stimuli::{Manifest, StimulusEntry};

/// One stimulus's frames, decoded to 8-bit sRGB RGBA.
#[derive(Debug)]
pub struct Frames {
    pub id: String,
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    /// `width × height × 4` bytes each.
    pub rgba: Vec<Vec<u8>>,
    /// Every pixel has alpha 255 (then the bytes are also egui's premultiplied form and can be
    /// uploaded as they are).
    pub opaque: bool,
}

impl Frames {
    pub fn len(&self) -> usize {
        self.rgba.len()
    }
    pub fn is_empty(&self) -> bool {
        self.rgba.is_empty()
    }
    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.rgba.iter().map(Vec::len).sum()
    }
}

/// Reads and decodes every frame of `entry` from `dir/<id>/frame-NNNN.png`; each frame must
/// have the size the entry states (`lacelab_stimuli::read_frame`, which refuses a larger one
/// from its header). Errors name the file.
pub fn load_frames(baked_dir: &Path, entry: &StimulusEntry) -> Result<Frames, String> {
    let dir = baked_dir.join(&entry.id);
    // Grown frame by frame: the count comes from a file, so it sizes nothing before the
    // frames are there.
    let mut rgba = Vec::new();
    for k in 0..entry.frames {
        let path = dir.join(format!("frame-{k:04}.png"));
        rgba.push(lacelab_stimuli::read_frame(
            &path,
            entry.width,
            entry.height,
        )?);
    }
    if rgba.is_empty() {
        return Err(format!("{}: the stimulus has no frames", dir.display()));
    }
    Ok(Frames {
        id: entry.id.clone(),
        width: entry.width,
        height: entry.height,
        fps: entry.frame_rate_hz,
        opaque: rgba.iter().all(|f| f.chunks_exact(4).all(|p| p[3] == 255)),
        rgba,
    })
}

type Loaded = (String, Result<Arc<Frames>, String>);

/// Decoded stimuli, loaded on a background thread, at most `capacity` kept.
pub struct FrameCache {
    baked_dir: PathBuf,
    entries: BTreeMap<String, StimulusEntry>,
    ready: BTreeMap<String, Arc<Frames>>,
    failed: BTreeMap<String, String>,
    pending: Vec<String>,
    /// Least recently requested first.
    order: VecDeque<String>,
    capacity: usize,
    to_loader: Sender<StimulusEntry>,
    from_loader: Receiver<Loaded>,
    /// Called when a load finishes (the window's repaint).
    _loader: std::thread::JoinHandle<()>,
}

impl FrameCache {
    /// `on_loaded` is called from the loader thread after each stimulus (request a repaint).
    pub fn new(
        baked_dir: &Path,
        manifest: &Manifest,
        capacity: usize,
        on_loaded: impl Fn() + Send + 'static,
    ) -> Self {
        let (to_loader, requests) = channel::<StimulusEntry>();
        let (done, from_loader) = channel::<Loaded>();
        let dir = baked_dir.to_path_buf();
        let loader = std::thread::spawn(move || {
            for entry in requests {
                let result = load_frames(&dir, &entry).map(Arc::new);
                if done.send((entry.id.clone(), result)).is_err() {
                    break;
                }
                on_loaded();
            }
        });
        Self {
            baked_dir: baked_dir.to_path_buf(),
            entries: manifest
                .stimuli
                .iter()
                .map(|e| (e.id.clone(), e.clone()))
                .collect(),
            ready: BTreeMap::new(),
            failed: BTreeMap::new(),
            pending: Vec::new(),
            order: VecDeque::new(),
            capacity: capacity.max(2),
            to_loader,
            from_loader,
            _loader: loader,
        }
    }

    pub fn baked_dir(&self) -> &Path {
        &self.baked_dir
    }

    /// Takes finished loads from the loader thread.
    pub fn poll(&mut self) {
        while let Ok((id, result)) = self.from_loader.try_recv() {
            self.pending.retain(|p| *p != id);
            match result {
                Ok(frames) => {
                    self.ready.insert(id, frames);
                }
                Err(e) => {
                    self.failed.insert(id, e);
                }
            }
        }
        while self.ready.len() > self.capacity {
            let Some(oldest) = self.order.iter().position(|id| self.ready.contains_key(id)) else {
                break;
            };
            if let Some(id) = self.order.remove(oldest) {
                self.ready.remove(&id);
            }
        }
    }

    /// Asks for `id` (most recently wanted last; evicted last).
    pub fn request(&mut self, id: &str) {
        self.order.retain(|o| o != id);
        self.order.push_back(id.to_owned());
        if self.ready.contains_key(id)
            || self.failed.contains_key(id)
            || self.pending.iter().any(|p| p == id)
        {
            return;
        }
        match self.entries.get(id) {
            Some(entry) => {
                if self.to_loader.send(entry.clone()).is_ok() {
                    self.pending.push(id.to_owned());
                } else {
                    self.failed
                        .insert(id.to_owned(), "the frame loader stopped".into());
                }
            }
            None => {
                self.failed.insert(
                    id.to_owned(),
                    format!(
                        "stimulus {id} is not in {}",
                        self.baked_dir.join("manifest.json").display()
                    ),
                );
            }
        }
    }

    pub fn get(&self, id: &str) -> Option<Arc<Frames>> {
        self.ready.get(id).cloned()
    }

    /// Why `id` could not be loaded, if it failed.
    pub fn error(&self, id: &str) -> Option<&str> {
        self.failed.get(id).map(String::as_str)
    }

    /// Bytes of decoded frames held.
    pub fn bytes(&self) -> usize {
        self.ready.values().map(|f| f.bytes()).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry(frames: usize) -> StimulusEntry {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../experiments/lace-curtain");
        let experiment = lacelab_session::Experiment::load_dir(&dir).expect("bundled");
        StimulusEntry {
            id: "S1".into(),
            content_key: String::new(),
            fabric: "middle".into(),
            bend_kes: None,
            shear_kes: None,
            seed: 1,
            frames,
            frame_rate_hz: 30.0,
            width: 4,
            height: 3,
            path: lacelab_render::RenderPath::Accurate,
            adapter: "cpu".into(),
            settings: lacelab_stimuli::BakeSettings::quick(&experiment),
        }
    }

    #[test]
    fn a_declared_frame_count_allocates_nothing_before_the_frames_are_read() {
        let tmp = tempfile::tempdir().expect("tempdir");
        std::fs::create_dir_all(tmp.path().join("S1")).expect("mkdir");
        let err = load_frames(tmp.path(), &entry(usize::MAX)).expect_err("no frames");
        assert!(err.contains("frame-0000.png"), "{err}");
    }

    #[test]
    fn a_frame_larger_than_its_entry_is_refused_from_its_header() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let dir = tmp.path().join("S1");
        std::fs::create_dir_all(&dir).expect("mkdir");
        image::RgbaImage::new(5, 3)
            .save(dir.join("frame-0000.png"))
            .expect("png");
        let err = load_frames(tmp.path(), &entry(1)).expect_err("too wide");
        assert!(err.contains("frame-0000.png"), "{err}");
        image::RgbaImage::new(4, 3)
            .save(dir.join("frame-0000.png"))
            .expect("png");
        let frames = load_frames(tmp.path(), &entry(1)).expect("fits");
        assert_eq!((frames.len(), frames.bytes()), (1, 4 * 3 * 4));
    }
}
