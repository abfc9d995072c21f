//! The Fig. 3-style plots of `lacelab fit`: BTDF (or BRDF) in the plane of incidence against the
//! signed outgoing angle (positive on the straight-through or mirror side), measured points and
//! fitted curves for up to four incidence angles, log scale.

use std::path::Path;

use lacelab_btdf::{GonioSample, SampleKind};
use plotters::prelude::*;
use plotters::style::FontStyle;

const COLORS: [RGBColor; 4] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];

fn register_fonts() {
    // Bundled font, never system fonts (output must not depend on the machine). Registering
    // twice is harmless.
    let _ = plotters::style::register_font(
        "sans-serif",
        FontStyle::Normal,
        epaint_default_fonts::UBUNTU_LIGHT,
    );
}

/// Signed in-plane outgoing angle: +θo on the straight-through side (φo = φi + 180°), −θo on
/// the incidence side (φo = φi); `None` off the plane.
fn in_plane_angle(s: &GonioSample, kind: SampleKind) -> Option<f64> {
    if s.kind != kind {
        return None;
    }
    if s.theta_o_deg == 0.0 {
        return Some(0.0);
    }
    let d = (s.phi_o_deg - s.phi_i_deg).rem_euclid(360.0);
    if (d - 180.0).abs() < 1e-6 {
        Some(s.theta_o_deg)
    } else if d < 1e-6 || (360.0 - d) < 1e-6 {
        Some(-s.theta_o_deg)
    } else {
        None
    }
}

/// Draws the plot into `path` (PNG) through a temporary file in the same folder, renamed over
/// `path` once complete.
pub(crate) fn plot_fit(
    path: &Path,
    all: &[GonioSample],
    fitted: &[GonioSample],
    kind: SampleKind,
    model: &dyn Fn(&GonioSample) -> f64,
    caption: &str,
) -> anyhow::Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path.file_name().map_or_else(
        || "plot.png".to_owned(),
        |n| n.to_string_lossy().into_owned(),
    );
    // The temporary keeps the `.png` extension: the backend picks the format by it.
    let tmp = dir.join(format!(".partial-{}-{name}", std::process::id()));
    let result = draw(&tmp, all, fitted, kind, model, caption)
        .and_then(|()| std::fs::rename(&tmp, path).map_err(anyhow::Error::from));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

fn draw(
    path: &Path,
    all: &[GonioSample],
    fitted: &[GonioSample],
    kind: SampleKind,
    model: &dyn Fn(&GonioSample) -> f64,
    caption: &str,
) -> anyhow::Result<()> {
    register_fonts();
    // Incidences that have in-plane data: (θi, φi) with the most in-plane samples per θi.
    let mut incidences: Vec<(f64, f64)> = Vec::new();
    for s in all.iter().filter(|s| in_plane_angle(s, kind).is_some()) {
        if !incidences.iter().any(|&(t, _)| t == s.theta_i_deg) {
            incidences.push((s.theta_i_deg, s.phi_i_deg));
        }
    }
    incidences.sort_by(|a, b| a.0.total_cmp(&b.0));
    let picked: Vec<(f64, f64)> = if incidences.len() <= 4 {
        incidences.clone()
    } else {
        (0..4)
            .map(|k| incidences[k * (incidences.len() - 1) / 3])
            .collect()
    };
    let is_fitted = |s: &GonioSample| fitted.iter().any(|f| f == s);

    // y range from data and model over the picked incidences.
    let mut series = Vec::new();
    let (mut ymin, mut ymax) = (f64::INFINITY, 0.0f64);
    for &(ti, pi) in &picked {
        let curve: Vec<(f64, f64)> = (-890..=890)
            .map(|k| {
                let a = k as f64 * 0.1;
                let phi = if a >= 0.0 { pi + 180.0 } else { pi };
                let probe = GonioSample {
                    kind,
                    ..GonioSample::transmission(ti, pi, a.abs(), phi, 0.0)
                };
                (a, model(&probe))
            })
            .collect();
        let points: Vec<(f64, f64, bool)> = all
            .iter()
            .filter(|s| s.theta_i_deg == ti && s.phi_i_deg == pi)
            .filter_map(|s| in_plane_angle(s, kind).map(|a| (a, s.value, is_fitted(s))))
            .filter(|p| p.1 > 0.0)
            .collect();
        for &(_, v) in &curve {
            if v > 0.0 {
                ymin = ymin.min(v);
                ymax = ymax.max(v);
            }
        }
        for &(_, v, _) in &points {
            ymin = ymin.min(v);
            ymax = ymax.max(v);
        }
        series.push((ti, curve, points));
    }
    if !(ymin.is_finite() && ymax > 0.0) {
        ymin = 1e-3;
        ymax = 1.0;
    }
    let (ylo, yhi) = (ymin * 0.7, ymax * 1.5);

    let root = BitMapBackend::new(path, (1000, 700)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(-90f64..90f64, (ylo..yhi).log_scale())?;
    chart
        .configure_mesh()
        .x_desc(match kind {
            SampleKind::Transmission => {
                "outgoing angle in the plane of incidence θo (deg; + = straight-through side)"
            }
            SampleKind::Reflection => {
                "outgoing angle in the plane of incidence θo (deg; + = mirror side)"
            }
        })
        .y_desc(match kind {
            SampleKind::Transmission => "BTDF (1/sr)",
            SampleKind::Reflection => "BRDF (1/sr)",
        })
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .y_label_formatter(&|v| format!("{v:.2e}"))
        .draw()?;
    for (k, (ti, curve, points)) in series.into_iter().enumerate() {
        let color = COLORS[k % COLORS.len()];
        chart
            .draw_series(LineSeries::new(
                curve.into_iter().filter(|p| p.1 > 0.0),
                color.stroke_width(2),
            ))?
            .label(format!("θi = {ti}°"))
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2))
            });
        chart.draw_series(points.into_iter().map(|(a, v, used)| {
            let style = if used {
                color.filled()
            } else {
                color.stroke_width(1)
            };
            Circle::new((a, v), if used { 5 } else { 3 }, style)
        }))?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 16))
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;
    root.present()?;
    Ok(())
}
