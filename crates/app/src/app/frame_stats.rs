//! Frame-time statistics written when the window closes (`--frame-stats`).

/// Frame-time statistics as JSON: count, mean, median, 95th percentile and max (ms) of the
/// intervals between passes, the stimulus frames shown and skipped, the bytes of frames held at
/// the end (compressed stimuli and the views' decoded rings), the frames the views asked their
/// rings for and how many of them were not decoded ahead (`ring`), and the peak RSS.
pub fn frame_stats_json(
    times: &[f64],
    frame_bytes: usize,
    shown: u64,
    skipped: u64,
    ring: (u64, u64),
) -> String {
    // The first frames include start-up; skip the first 10.
    let mut t: Vec<f64> = times.iter().skip(10).map(|s| s * 1e3).collect();
    t.sort_by(f64::total_cmp);
    let q = |p: f64| {
        if t.is_empty() {
            f64::NAN
        } else {
            t[((t.len() - 1) as f64 * p).round() as usize]
        }
    };
    let mean = t.iter().sum::<f64>() / t.len().max(1) as f64;
    let num = |v: f64| {
        if v.is_finite() {
            format!("{v:.2}")
        } else {
            "null".into()
        }
    };
    format!(
        "{{\"frames\": {}, \"mean_ms\": {}, \"median_ms\": {}, \"p95_ms\": {}, \"max_ms\": {}, \"stimulus_frames_shown\": {shown}, \"stimulus_frames_skipped\": {skipped}, \"frame_bytes\": {frame_bytes}, \"ring_asked\": {}, \"ring_misses\": {}, \"max_rss_kb\": {}}}\n",
        t.len(),
        num(mean),
        num(q(0.5)),
        num(q(0.95)),
        num(q(1.0)),
        ring.0,
        ring.1,
        max_rss_kb().map_or("null".into(), |k| k.to_string())
    )
}

/// Peak resident memory of this process (Linux `/proc/self/status` VmHWM), kB.
fn max_rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
}
