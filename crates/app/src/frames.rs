//! Baked stimulus frames in memory. The window shows baked frames (not the realtime renderer
//! live): on the software adapter a live 640×480 realtime frame costs ≈ 0.07–0.3 s per view,
//! far from 30 fps for two views, while showing a decoded frame is a texture upload.
//!
//! Memory is bounded at two levels. A stimulus's frames are decoded once from their PNGs on a
//! background thread and kept LZ4-compressed in the texture's own format (RGBA8, as
//! uploaded), in a small cache holding the trial's two stimuli and the next trial's. Each view
//! then has a [`FrameRing`]: a worker thread decompresses the frames that come after the one on
//! screen into a ring of a few frames, so a pass finds its frame already decoded; only a frame
//! the ring does not hold (a pass late by more than the ring) is decompressed on the spot. The
//! frame shown for a given time is the clock's choice either way (see [`crate::playback`]).

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};

use lacelab_stimuli::{Manifest, StimulusEntry};

/// One stimulus's frames, 8-bit sRGB RGBA, each kept LZ4-compressed.
#[derive(Debug)]
pub struct Frames {
    pub id: String,
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    packed: Vec<Packed>,
    /// Every pixel has alpha 255 (then the bytes are also egui's premultiplied form and can be
    /// uploaded as they are).
    pub opaque: bool,
}

/// One frame, LZ4 block-compressed: its RGB bytes when every alpha is 255 (the alpha bytes,
/// a quarter of the literals LZ4 cannot shorten, are restored on decoding), else its RGBA bytes.
#[derive(Debug)]
struct Packed {
    rgb: bool,
    bytes: Vec<u8>,
}

/// Buffers reused while a stimulus is packed, so that each packed frame is one allocation of
/// exactly its size (growing and shrinking a buffer per frame left holes that kept a session's
/// resident memory tens of MB above the bytes held).
#[derive(Default)]
struct Scratch {
    rgb: Vec<u8>,
    out: Vec<u8>,
}

impl Packed {
    fn new(rgba: &[u8], scratch: &mut Scratch) -> Self {
        let rgb = rgba.chunks_exact(4).all(|p| p[3] == 255);
        let input: &[u8] = if rgb {
            scratch.rgb.clear();
            scratch
                .rgb
                .extend(rgba.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]));
            &scratch.rgb
        } else {
            rgba
        };
        scratch
            .out
            .resize(lz4_flex::block::get_maximum_output_size(input.len()), 0);
        let n = lz4_flex::block::compress_into(input, &mut scratch.out)
            .expect("the output holds the largest compressed size");
        Self {
            rgb,
            bytes: scratch.out[..n].to_vec(),
        }
    }

    /// Decodes into `out` (one RGBA frame long); false if the bytes do not fill it exactly.
    fn decode_into(&self, out: &mut [u8]) -> bool {
        if !self.rgb {
            return lz4_flex::block::decompress_into(&self.bytes, out).ok() == Some(out.len());
        }
        let n = out.len() / 4;
        let ok =
            lz4_flex::block::decompress_into(&self.bytes, &mut out[..3 * n]).ok() == Some(3 * n);
        // Spread RGB to RGBA in place from the end: pixel i's RGB (at 3i) is read before
        // anything is written at 4i ≥ 3i.
        for i in (0..n).rev() {
            let [r, g, b] = [out[3 * i], out[3 * i + 1], out[3 * i + 2]];
            out[4 * i..4 * i + 4].copy_from_slice(&[r, g, b, 255]);
        }
        ok
    }
}

impl Frames {
    /// Packs decoded frames (`width × height × 4` bytes each).
    pub fn from_rgba(
        id: &str,
        width: u32,
        height: u32,
        fps: f64,
        rgba: impl IntoIterator<Item = Vec<u8>>,
    ) -> Self {
        let mut scratch = Scratch::default();
        let packed: Vec<Packed> = rgba
            .into_iter()
            .map(|f| Packed::new(&f, &mut scratch))
            .collect();
        let opaque = packed.iter().all(|p| p.rgb);
        Self {
            id: id.to_owned(),
            width,
            height,
            fps,
            packed,
            opaque,
        }
    }

    pub fn len(&self) -> usize {
        self.packed.len()
    }
    pub fn is_empty(&self) -> bool {
        self.packed.is_empty()
    }
    /// Bytes of one decoded frame.
    pub fn frame_bytes(&self) -> usize {
        self.width as usize * self.height as usize * 4
    }
    /// Compressed bytes held.
    pub fn bytes(&self) -> usize {
        self.packed.iter().map(|p| p.bytes.len()).sum()
    }

    /// Decodes frame `k` (clamped to the last) into `out`, which is resized to one frame.
    pub fn decode_into(&self, k: usize, out: &mut Vec<u8>) {
        let k = k.min(self.len().saturating_sub(1));
        out.resize(self.frame_bytes(), 0);
        let ok = self.packed.get(k).is_some_and(|p| p.decode_into(out));
        // The packed bytes were made here from a frame of this size, so a short or failed
        // decompression cannot happen; should it, the frame is black rather than stale.
        if !ok {
            out.fill(0);
        }
    }

    /// Frame `k` decoded (clamped to the last).
    pub fn decode(&self, k: usize) -> Vec<u8> {
        let mut out = Vec::new();
        self.decode_into(k, &mut out);
        out
    }
}

/// Reads and decodes every frame of `entry` from `dir/<id>/frame-NNNN.png`; each frame must
/// have the size the entry states (`lacelab_stimuli::read_frame`, which refuses a larger one
/// from its header). Errors name the file. One frame at a time is held decoded.
pub fn load_frames(baked_dir: &Path, entry: &StimulusEntry) -> Result<Frames, String> {
    let dir = baked_dir.join(&entry.id);
    // Grown frame by frame: the count comes from a file, so it sizes nothing before the
    // frames are there.
    let mut error = None;
    let frames = Frames::from_rgba(
        &entry.id,
        entry.width,
        entry.height,
        entry.frame_rate_hz,
        (0..entry.frames).map_while(|k| {
            let path = dir.join(format!("frame-{k:04}.png"));
            match lacelab_stimuli::read_frame(&path, entry.width, entry.height) {
                Ok(f) => Some(f),
                Err(e) => {
                    error = Some(e);
                    None
                }
            }
        }),
    );
    if let Some(e) = error {
        return Err(e);
    }
    if frames.is_empty() {
        return Err(format!("{}: the stimulus has no frames", dir.display()));
    }
    Ok(frames)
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
        // Make room first, so that a load never adds to a full cache: the least recently
        // asked stimuli go (the trial on screen asks for its own before the next trial's).
        while self.ready.len() + self.pending.len() >= self.capacity {
            let Some(oldest) = self
                .order
                .iter()
                .position(|o| o != id && self.ready.contains_key(o))
            else {
                break;
            };
            if let Some(old) = self.order.remove(oldest) {
                self.ready.remove(&old);
            }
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

    /// Compressed frame bytes held.
    pub fn bytes(&self) -> usize {
        self.ready.values().map(|f| f.bytes()).sum()
    }
}

/// Frames a view's ring holds decoded: the one on screen and seven ahead of it.
pub const RING_FRAMES: usize = 8;

/// One view's decoded frames: the frame on screen and the ones expected next (wrapping to the
/// first, for a replay or a loop), decompressed ahead by a worker thread. At most `capacity`
/// decoded frames are held. "Expected next" follows the pace of the passes: when each pass
/// moves on by `stride` frames (a machine drawing slower than the stimulus plays), the ring
/// holds the frames around `stride` ahead rather than the next few, which would be skipped.
pub struct FrameRing {
    shared: Arc<RingShared>,
    worker: Option<std::thread::JoinHandle<()>>,
}

struct RingShared {
    state: Mutex<RingState>,
    wake: Condvar,
}

struct RingState {
    frames: Option<Arc<Frames>>,
    /// The frame asked for last.
    want: usize,
    /// How far the frame asked for moved on between the last two asks (≥ 1).
    stride: usize,
    slots: Vec<(usize, Arc<Vec<u8>>)>,
    capacity: usize,
    /// Frames asked for that the ring did not hold (decoded on the asking thread).
    misses: u64,
    /// Frames asked for in all.
    asked: u64,
    /// Buffers of evicted frames, reused.
    spare: Vec<Vec<u8>>,
    stop: bool,
}

impl RingState {
    /// The ring's frames, nearest first: `want`, then `capacity − 1` frames from
    /// `want + lead` on (modulo the length), where `lead` centres them on `want + stride`.
    fn window(&self) -> impl Iterator<Item = usize> + use<> {
        let n = self.frames.as_ref().map_or(0, |f| f.len());
        let cap = self.capacity.min(n);
        let lead = self.stride.saturating_sub(cap.saturating_sub(1) / 2).max(1);
        let want = self.want;
        (0..cap).map(move |j| {
            if j == 0 {
                want % n
            } else {
                (want + lead + j - 1) % n
            }
        })
    }
    fn in_window(&self, k: usize) -> bool {
        self.window().any(|i| i == k)
    }
    fn holds(&self, k: usize) -> Option<&Arc<Vec<u8>>> {
        self.slots.iter().find(|(i, _)| *i == k).map(|(_, b)| b)
    }
    /// Drops the frames outside the window, keeping their buffers when no pass holds them.
    fn evict(&mut self) {
        let mut k = 0;
        while k < self.slots.len() {
            if self.in_window(self.slots[k].0) {
                k += 1;
            } else {
                let (_, buf) = self.slots.swap_remove(k);
                self.recycle(buf);
            }
        }
    }
    fn recycle(&mut self, buf: Arc<Vec<u8>>) {
        if self.spare.len() < 2
            && let Ok(buf) = Arc::try_unwrap(buf)
        {
            self.spare.push(buf);
        }
    }
    fn clear(&mut self) {
        for (_, buf) in std::mem::take(&mut self.slots) {
            self.recycle(buf);
        }
    }
    /// The next frame the worker should decode, if any.
    fn next_missing(&self) -> Option<usize> {
        self.window().find(|&k| self.holds(k).is_none())
    }
}

impl FrameRing {
    /// A ring of `capacity ≥ 1` frames with its worker thread.
    pub fn new(capacity: usize) -> Self {
        let shared = Arc::new(RingShared {
            state: Mutex::new(RingState {
                frames: None,
                want: 0,
                stride: 1,
                slots: Vec::new(),
                capacity: capacity.max(1),
                misses: 0,
                asked: 0,
                spare: Vec::new(),
                stop: false,
            }),
            wake: Condvar::new(),
        });
        let worker = {
            let shared = Arc::clone(&shared);
            std::thread::Builder::new()
                .name("frame ring".into())
                .spawn(move || ring_worker(&shared))
                .ok()
        };
        Self { shared, worker }
    }

    fn lock(&self) -> MutexGuard<'_, RingState> {
        self.shared
            .state
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// Shows `frames` from now on (a new stimulus empties the ring).
    pub fn set(&self, frames: &Arc<Frames>) {
        let mut s = self.lock();
        if s.frames.as_ref().is_some_and(|f| Arc::ptr_eq(f, frames)) {
            return;
        }
        s.clear();
        s.frames = Some(Arc::clone(frames));
        s.want = 0;
        s.stride = 1;
        drop(s);
        self.shared.wake.notify_all();
    }

    /// Frame `k` of the current stimulus (clamped to its last), decoded; the ring moves on to
    /// the frames after it. `None` before [`FrameRing::set`].
    pub fn get(&self, k: usize) -> Option<Arc<Vec<u8>>> {
        let mut s = self.lock();
        let frames = Arc::clone(s.frames.as_ref()?);
        let n = frames.len();
        let k = k.min(n - 1);
        // A forward step of less than half the stimulus is the pace; a larger one is a wrap
        // (a replay or a loop) and says nothing about it.
        let step = (k + n - s.want) % n;
        if step > 0 && step < n.div_ceil(2) {
            s.stride = step;
        }
        s.want = k;
        s.asked += 1;
        s.evict();
        if let Some(buf) = s.holds(k) {
            let buf = Arc::clone(buf);
            drop(s);
            self.shared.wake.notify_all();
            return Some(buf);
        }
        s.misses += 1;
        let mut buf = s.spare.pop().unwrap_or_default();
        drop(s);
        self.shared.wake.notify_all();
        frames.decode_into(k, &mut buf);
        let buf = Arc::new(buf);
        let mut s = self.lock();
        s.evict();
        if s.frames.as_ref().is_some_and(|f| Arc::ptr_eq(f, &frames))
            && s.in_window(k)
            && s.holds(k).is_none()
        {
            s.slots.push((k, Arc::clone(&buf)));
        }
        Some(buf)
    }

    /// Decoded bytes the ring holds now (its frames and the spare buffers it reuses).
    pub fn bytes(&self) -> usize {
        let s = self.lock();
        s.slots.iter().map(|(_, b)| b.len()).sum::<usize>()
            + s.spare.iter().map(Vec::capacity).sum::<usize>()
    }

    /// Decoded frames the ring holds now.
    pub fn held(&self) -> usize {
        self.lock().slots.len()
    }

    /// (frames asked for, of them not found decoded ahead).
    pub fn misses(&self) -> (u64, u64) {
        let s = self.lock();
        (s.asked, s.misses)
    }

    /// Waits until the worker has filled the ring ahead of the last frame asked for (tests).
    pub fn wait_filled(&self) {
        let mut s = self.lock();
        while s.frames.is_some() && s.next_missing().is_some() && self.worker.is_some() {
            s = self
                .shared
                .wake
                .wait(s)
                .unwrap_or_else(std::sync::PoisonError::into_inner);
        }
    }
}

impl Drop for FrameRing {
    fn drop(&mut self) {
        self.lock().stop = true;
        self.shared.wake.notify_all();
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

/// Decodes the ring's missing frames, nearest first, and sleeps when it is full.
fn ring_worker(shared: &RingShared) {
    let lock = || {
        shared
            .state
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    };
    let mut s = lock();
    loop {
        if s.stop {
            return;
        }
        s.evict();
        let job = s
            .frames
            .clone()
            .and_then(|f| s.next_missing().map(|k| (f, k)));
        let Some((frames, k)) = job else {
            // Full (or nothing to show): wake whoever waits for the ring, then sleep.
            shared.wake.notify_all();
            s = shared
                .wake
                .wait(s)
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            continue;
        };
        let mut buf = s.spare.pop().unwrap_or_default();
        drop(s);
        frames.decode_into(k, &mut buf);
        s = lock();
        s.evict();
        if s.frames.as_ref().is_some_and(|f| Arc::ptr_eq(f, &frames))
            && s.in_window(k)
            && s.holds(k).is_none()
        {
            s.slots.push((k, Arc::new(buf)));
        } else if s.spare.len() < 2 {
            s.spare.push(buf);
        }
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
        assert_eq!((frames.len(), frames.frame_bytes()), (1, 4 * 3 * 4));
        assert_eq!(frames.decode(0), vec![0; 4 * 3 * 4]);
    }

    /// Writes `n` opaque `w`×`h` frames of `S1` whose pixels depend on the frame and position
    /// (a flat backdrop and a moving band of noise, like a curtain render), and returns the
    /// entry.
    fn write_frames(dir: &Path, n: usize, w: u32, h: u32) -> StimulusEntry {
        let sdir = dir.join("S1");
        std::fs::create_dir_all(&sdir).expect("mkdir");
        for k in 0..n {
            let img = image::RgbaImage::from_fn(w, h, |x, y| {
                let noise = (x.wrapping_mul(73) ^ y.wrapping_mul(151) ^ (k as u32 * 31)) % 7;
                let band = (x + k as u32) % w < w / 4;
                if band {
                    image::Rgba([200, (100 + noise * 9) as u8, (k % 256) as u8, 255])
                } else {
                    image::Rgba([30, 40, 50, 255])
                }
            });
            img.save(sdir.join(format!("frame-{k:04}.png")))
                .expect("png");
        }
        let mut e = entry(n);
        e.width = w;
        e.height = h;
        e
    }

    #[test]
    fn opaque_and_translucent_frames_decode_to_the_bytes_packed() {
        let opaque: Vec<u8> = (0..40 * 30)
            .flat_map(|i| [(i % 251) as u8, (i / 7 % 256) as u8, 9, 255])
            .collect();
        let mut translucent = opaque.clone();
        translucent[4 * 17 + 3] = 128;
        let frames = Frames::from_rgba(
            "S1",
            40,
            30,
            30.0,
            vec![opaque.clone(), translucent.clone()],
        );
        assert!(
            !frames.opaque,
            "one pixel below 255 makes the stimulus not opaque"
        );
        assert_eq!(frames.decode(0), opaque);
        assert_eq!(frames.decode(1), translucent);
        assert_eq!(frames.decode(7), translucent, "clamped to the last frame");
        let only_opaque = Frames::from_rgba("S1", 40, 30, 30.0, vec![opaque.clone()]);
        assert!(only_opaque.opaque);
        assert_eq!(only_opaque.decode(0), opaque);
    }

    #[test]
    fn the_ring_yields_exactly_the_frames_the_files_decode_to() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let e = write_frames(tmp.path(), 20, 40, 30);
        let frames = Arc::new(load_frames(tmp.path(), &e).expect("load"));
        assert!(frames.opaque);
        assert_eq!(frames.len(), 20);
        // What the whole-stimulus cache held: every frame as read_frame decodes it.
        let reference: Vec<Vec<u8>> = (0..20)
            .map(|k| {
                lacelab_stimuli::read_frame(
                    &tmp.path().join(format!("S1/frame-{k:04}.png")),
                    40,
                    30,
                )
                .expect("read")
            })
            .collect();
        let ring = FrameRing::new(4);
        assert!(ring.get(0).is_none(), "no stimulus set yet");
        ring.set(&frames);
        // In order, with repeats, skips beyond the ring, a wrap to the start (a replay), and an
        // index past the end (clamped to the last frame, as the clock holds it).
        let order = [0, 0, 1, 2, 3, 7, 8, 15, 19, 19, 0, 1, 5, 18, 25, 2];
        for (step, &k) in order.iter().enumerate() {
            let got = ring.get(k).expect("set");
            assert_eq!(*got, reference[k.min(19)], "step {step}: frame {k}");
            assert!(ring.held() <= 4, "step {step}: {} frames held", ring.held());
        }
        // Waiting for the worker after each frame, the next is always decoded ahead.
        let fresh = FrameRing::new(4);
        fresh.set(&frames);
        for k in 0..40 {
            fresh.wait_filled();
            let got = fresh.get(k % 20).expect("set");
            assert_eq!(*got, reference[k % 20], "frame {}", k % 20);
        }
        let (asked, misses) = fresh.misses();
        assert_eq!((asked, misses), (40, 0));
        // A machine that draws a pass per three frames: once the pace is seen, the frame each
        // pass asks for is decoded ahead.
        let slow = FrameRing::new(4);
        slow.set(&frames);
        for (step, k) in (0..30).map(|j| (j * 3) % 20).enumerate() {
            slow.wait_filled();
            let got = slow.get(k).expect("set");
            assert_eq!(*got, reference[k], "frame {k}");
            let (asked, misses) = slow.misses();
            assert_eq!(asked, step as u64 + 1);
            assert!(misses <= 1, "step {step}: {misses} misses");
        }
        // A new stimulus empties the ring and is shown from its own frames.
        let other = Arc::new(Frames::from_rgba(
            "S2",
            40,
            30,
            30.0,
            vec![vec![7; 40 * 30 * 4]],
        ));
        fresh.set(&other);
        assert_eq!(*fresh.get(0).expect("set"), vec![7; 40 * 30 * 4]);
    }

    #[test]
    fn the_decoded_frames_held_stay_within_the_ring() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let e = write_frames(tmp.path(), 30, 64, 48);
        let frames = Arc::new(load_frames(tmp.path(), &e).expect("load"));
        let frame = frames.frame_bytes();
        assert_eq!(frame, 64 * 48 * 4);
        // Compressed, the stimulus holds less than its decoded frames.
        assert!(
            frames.bytes() < 30 * frame,
            "{} compressed bytes of {}",
            frames.bytes(),
            30 * frame
        );
        let ring = FrameRing::new(RING_FRAMES);
        ring.set(&frames);
        // Whatever the pass asks for, the ring holds at most its frames plus its two spare
        // buffers, and its frames are the ones at and after the frame asked for.
        let mut k = 0usize;
        for step in 0..200 {
            k = (k + [1, 1, 3, 9, 1, 17][step % 6]) % 30;
            let got = ring.get(k).expect("set");
            assert_eq!(got.len(), frame);
            if step % 7 == 0 {
                ring.wait_filled();
                assert_eq!(ring.held(), RING_FRAMES, "full after waiting");
            }
            assert!(
                ring.bytes() <= (RING_FRAMES + 2) * frame,
                "step {step}: {} bytes",
                ring.bytes()
            );
            let s = ring.lock();
            assert!(s.slots.len() <= RING_FRAMES);
            assert!(s.slots.iter().all(|(i, _)| s.in_window(*i)));
            assert!(
                s.holds(k).is_some(),
                "step {step}: the frame on screen is held"
            );
        }
    }

    #[test]
    fn the_cache_keeps_at_most_its_capacity_of_stimuli() {
        let tmp = tempfile::tempdir().expect("tempdir");
        let mut manifest_entries = Vec::new();
        for id in ["A", "B", "C"] {
            let e = write_frames(tmp.path(), 3, 8, 6);
            std::fs::rename(tmp.path().join("S1"), tmp.path().join(id)).expect("rename");
            let mut e = e;
            e.id = id.into();
            manifest_entries.push(e);
        }
        let manifest = Manifest {
            lacelab_version: String::new(),
            experiment: String::new(),
            stimuli: manifest_entries,
        };
        let mut cache = FrameCache::new(tmp.path(), &manifest, 2, || {});
        for id in ["A", "B", "C"] {
            cache.request(id);
            while cache.get(id).is_none() && cache.error(id).is_none() {
                std::thread::sleep(std::time::Duration::from_millis(5));
                cache.poll();
            }
            assert!(cache.get(id).is_some(), "{id}: {:?}", cache.error(id));
        }
        cache.poll();
        assert!(
            cache.get("A").is_none(),
            "the least recently asked is evicted"
        );
        assert!(cache.get("B").is_some() && cache.get("C").is_some());
        let one = cache.get("B").expect("held").bytes();
        assert_eq!(cache.bytes(), one + cache.get("C").expect("held").bytes());
    }
}
