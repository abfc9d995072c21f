//! LBNL Klems BSDF XML (WINDOW / Radiance files, namespace `http://windows.lbl.gov`).
//!
//! A file holds one or more `<AngleBasis>` definitions and `<WavelengthData>` blocks, each with a
//! `<WavelengthDataDirection>` (Transmission Front/Back, Reflection Front/Back) and a square (or
//! rectangular) `<ScatteringData>` matrix of BSDF values in 1/sr. With the `Columns` layout the
//! text is row-major with row = outgoing patch and column = incident patch; `Rows` is the
//! transpose. Values may be separated by commas and/or whitespace. Files may be gzipped
//! (detected by the gzip magic bytes, whatever the extension).
//!
//! # Patch coordinates and our vector convention
//!
//! A Klems patch is a (θ, φ) cell of a hemisphere; θ is measured from the normal on the side
//! the patch lies on. Both the incident and the outgoing azimuth are those of the light's
//! *propagation* direction, which is what makes a clear pane's transmission matrix diagonal:
//! light arriving through incident patch *i* and going straight on leaves through outgoing
//! patch *i*. In the crate's convention (both vectors point away from the surface, see the crate
//! doc) this reads:
//!
//! * incident patch (θ, φ) ↔ `wi` on the light side with polar angle θ and azimuth **φ + 180°**;
//! * outgoing patch (θ, φ) ↔ `wo` on the outgoing side with polar angle θ and azimuth **φ**.
//!
//! This is Radiance's reading (`bsdf_m.c` negates x and y of the incident vector before looking
//! up its patch). A mirror's reflection matrix is then diagonal too. For the Back directions the
//! roles of the two sides swap (light on −z); x and y are kept. For isotropic materials the
//! global azimuth offset is invisible; it matters for anisotropic fabrics only.
//!
//! Patch centres: θ is the ring's `<Theta>` when the file gives one, else the middle of its
//! bounds (0 for the polar cap); φ_k = k·360°/nPhis, so patch 0 of every ring is centred on φ = 0.
//! The projected solid angle of a patch is Λ = π(cos²θ_lo − cos²θ_hi)/nPhis.

use std::collections::HashMap;
use std::f64::consts::PI;
use std::io::Read;
use std::path::Path;

use glam::DVec3;
use serde::Serialize;

use crate::error::DataError;
use crate::gonio::{GonioSample, SampleKind, unit_from_angles};
use crate::observe::{DirectProbe, Observation, Probe};

/// One ring of a Klems basis: polar bounds in degrees and the number of azimuthal patches.
#[derive(Debug, Clone, PartialEq)]
pub struct KlemsRing {
    pub theta_lo_deg: f64,
    pub theta_hi_deg: f64,
    /// Polar angle of the patch centres, degrees.
    pub theta_centre_deg: f64,
    pub n_phis: usize,
}

/// A Klems angle basis: rings from the normal outward.
#[derive(Debug, Clone, PartialEq)]
pub struct KlemsBasis {
    pub name: String,
    pub rings: Vec<KlemsRing>,
}

/// One patch of a basis, with its centre and projected solid angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KlemsPatch {
    pub ring: usize,
    pub theta_lo_deg: f64,
    pub theta_hi_deg: f64,
    /// Centre polar angle, degrees.
    pub theta_deg: f64,
    /// Centre azimuth in Klems coordinates (that of the propagation direction), degrees.
    pub phi_deg: f64,
    /// Projected solid angle Λ = π(cos²θ_lo − cos²θ_hi)/nPhis, sr.
    pub projected_solid_angle: f64,
}

/// Most patches a basis read from a file may have (the full basis has 145): its matrices
/// hold n² values, so n_in · n_out stays far inside `usize` and a declared `nPhis` is checked
/// against the values actually present, never trusted to size anything.
pub const MAX_PATCHES: usize = 1 << 16;

fn rings_from_edges(edges: &[f64], n_phis: &[usize]) -> Vec<KlemsRing> {
    edges
        .windows(2)
        .zip(n_phis)
        .map(|(w, &n)| KlemsRing {
            theta_lo_deg: w[0],
            theta_hi_deg: w[1],
            theta_centre_deg: if w[0] == 0.0 {
                0.0
            } else {
                0.5 * (w[0] + w[1])
            },
            n_phis: n,
        })
        .collect()
}

impl KlemsBasis {
    pub const FULL: &'static str = "LBNL/Klems Full";
    pub const HALF: &'static str = "LBNL/Klems Half";
    pub const QUARTER: &'static str = "LBNL/Klems Quarter";

    /// The 145-patch full basis (docs/reference-values.md).
    pub fn full() -> Self {
        Self {
            name: Self::FULL.into(),
            rings: rings_from_edges(
                &[0.0, 5.0, 15.0, 25.0, 35.0, 45.0, 55.0, 65.0, 75.0, 90.0],
                &[1, 8, 16, 20, 24, 24, 24, 16, 12],
            ),
        }
    }

    /// The half basis as tabulated in Radiance's `bsdf_m.c` (73 patches).
    pub fn half() -> Self {
        Self {
            name: Self::HALF.into(),
            rings: rings_from_edges(
                &[0.0, 6.5, 19.5, 32.5, 46.5, 61.5, 76.5, 90.0],
                &[1, 8, 12, 16, 20, 12, 4],
            ),
        }
    }

    /// The 41-patch quarter basis as tabulated in Radiance's `bsdf_m.c`.
    pub fn quarter() -> Self {
        Self {
            name: Self::QUARTER.into(),
            rings: rings_from_edges(&[0.0, 9.0, 27.0, 46.0, 66.0, 90.0], &[1, 8, 12, 12, 8]),
        }
    }

    /// A built-in basis by its WINDOW name.
    pub fn standard(name: &str) -> Option<Self> {
        match name.trim() {
            Self::FULL => Some(Self::full()),
            Self::HALF => Some(Self::half()),
            Self::QUARTER => Some(Self::quarter()),
            _ => None,
        }
    }

    pub fn n_patches(&self) -> usize {
        self.rings.iter().map(|r| r.n_phis).sum()
    }

    /// All patches, ring by ring, azimuth increasing: the matrix index order.
    pub fn patches(&self) -> Vec<KlemsPatch> {
        let mut out = Vec::with_capacity(self.n_patches());
        for (ring_index, r) in self.rings.iter().enumerate() {
            let (clo, chi) = (
                r.theta_lo_deg.to_radians().cos(),
                r.theta_hi_deg.to_radians().cos(),
            );
            let lambda = PI * (clo * clo - chi * chi) / r.n_phis as f64;
            for k in 0..r.n_phis {
                out.push(KlemsPatch {
                    ring: ring_index,
                    theta_lo_deg: r.theta_lo_deg,
                    theta_hi_deg: r.theta_hi_deg,
                    theta_deg: r.theta_centre_deg,
                    phi_deg: k as f64 * 360.0 / r.n_phis as f64,
                    projected_solid_angle: lambda,
                });
            }
        }
        out
    }

    /// Projected solid angles Λ of all patches, in matrix index order.
    pub fn projected_solid_angles(&self) -> Vec<f64> {
        self.patches()
            .iter()
            .map(|p| p.projected_solid_angle)
            .collect()
    }

    /// Index of the patch containing the Klems coordinates (θ, φ) in degrees.
    pub fn patch_index(&self, theta_deg: f64, phi_deg: f64) -> Option<usize> {
        let mut first = 0;
        for r in &self.rings {
            if theta_deg >= r.theta_lo_deg && theta_deg <= r.theta_hi_deg {
                let width = 360.0 / r.n_phis as f64;
                let k = ((phi_deg + 0.5 * width).rem_euclid(360.0) / width).floor() as usize;
                return Some(first + k.min(r.n_phis - 1));
            }
            first += r.n_phis;
        }
        None
    }

    fn check(&self, file: &Path) -> Result<(), DataError> {
        let bad = |reason: String| DataError::BadBasis {
            file: file.to_path_buf(),
            basis: self.name.clone(),
            reason,
        };
        if self.rings.is_empty() {
            return Err(bad("no <AngleBasisBlock> rings".into()));
        }
        let n = self
            .rings
            .iter()
            .try_fold(0usize, |n, r| n.checked_add(r.n_phis));
        if n.is_none_or(|n| n > MAX_PATCHES) {
            return Err(bad(format!(
                "{} rings with more than {MAX_PATCHES} patches in all",
                self.rings.len()
            )));
        }
        for (k, r) in self.rings.iter().enumerate() {
            let ordered = r.theta_lo_deg < r.theta_hi_deg
                && (0.0..=90.0).contains(&r.theta_lo_deg)
                && (0.0..=90.0).contains(&r.theta_hi_deg);
            if !ordered || r.n_phis == 0 {
                return Err(bad(format!(
                    "ring {k}: bounds {}..{} degrees with {} patches",
                    r.theta_lo_deg, r.theta_hi_deg, r.n_phis
                )));
            }
            if k > 0 && (self.rings[k - 1].theta_hi_deg - r.theta_lo_deg).abs() > 1e-9 {
                return Err(bad(format!(
                    "ring {k} does not start where ring {} ends",
                    k - 1
                )));
            }
        }
        Ok(())
    }
}

/// The four matrix directions of a Klems file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum KlemsDirection {
    #[serde(rename = "Transmission Front")]
    TransmissionFront,
    #[serde(rename = "Transmission Back")]
    TransmissionBack,
    #[serde(rename = "Reflection Front")]
    ReflectionFront,
    #[serde(rename = "Reflection Back")]
    ReflectionBack,
}

impl KlemsDirection {
    pub const ALL: [Self; 4] = [
        Self::TransmissionFront,
        Self::TransmissionBack,
        Self::ReflectionFront,
        Self::ReflectionBack,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Self::TransmissionFront => "Transmission Front",
            Self::TransmissionBack => "Transmission Back",
            Self::ReflectionFront => "Reflection Front",
            Self::ReflectionBack => "Reflection Back",
        }
    }

    fn parse(text: &str) -> Option<Self> {
        let t = text.split_whitespace().collect::<Vec<_>>().join(" ");
        Self::ALL
            .into_iter()
            .find(|d| d.as_str().eq_ignore_ascii_case(&t))
    }

    pub fn is_transmission(self) -> bool {
        matches!(self, Self::TransmissionFront | Self::TransmissionBack)
    }

    /// +1 when the light is on the front (+z) side.
    fn light_side(self) -> f64 {
        match self {
            Self::TransmissionFront | Self::ReflectionFront => 1.0,
            Self::TransmissionBack | Self::ReflectionBack => -1.0,
        }
    }
}

/// Text layout of `<ScatteringData>`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KlemsLayout {
    /// Row-major, row = outgoing patch, column = incident patch.
    Columns,
    /// Row-major, row = incident patch, column = outgoing patch.
    Rows,
}

/// One scattering matrix, stored as `values[o * n_in + i]` (outgoing o, incident i), BSDF in 1/sr.
#[derive(Debug, Clone, PartialEq)]
pub struct KlemsMatrix {
    /// Band label from `<Wavelength>`: `Visible`, `Solar`, `NIR`, a number, …
    pub wavelength: String,
    pub direction: KlemsDirection,
    /// Basis of the incident patches (`<ColumnAngleBasis>`).
    pub incident_basis: KlemsBasis,
    /// Basis of the outgoing patches (`<RowAngleBasis>`).
    pub outgoing_basis: KlemsBasis,
    pub values: Vec<f64>,
}

/// Incident-patch direction `wi` in the crate frame (see the module doc).
fn incident_vector(p: &KlemsPatch, direction: KlemsDirection) -> DVec3 {
    let v = unit_from_angles(p.theta_deg.to_radians(), (p.phi_deg + 180.0).to_radians());
    DVec3::new(v.x, v.y, v.z * direction.light_side())
}

/// Outgoing-patch direction `wo` in the crate frame (see the module doc).
fn outgoing_vector(p: &KlemsPatch, direction: KlemsDirection) -> DVec3 {
    let v = unit_from_angles(p.theta_deg.to_radians(), p.phi_deg.to_radians());
    let side = if direction.is_transmission() {
        -direction.light_side()
    } else {
        direction.light_side()
    };
    DVec3::new(v.x, v.y, v.z * side)
}

impl KlemsMatrix {
    /// Fill a matrix from a BSDF `f(wi, wo)` evaluated at the patch centres.
    pub fn from_fn(
        wavelength: &str,
        direction: KlemsDirection,
        basis: &KlemsBasis,
        f: impl Fn(DVec3, DVec3) -> f64,
    ) -> Self {
        let patches = basis.patches();
        let n = patches.len();
        let mut values = Vec::with_capacity(n * n);
        for po in &patches {
            let wo = outgoing_vector(po, direction);
            for pi in &patches {
                values.push(f(incident_vector(pi, direction), wo));
            }
        }
        Self {
            wavelength: wavelength.into(),
            direction,
            incident_basis: basis.clone(),
            outgoing_basis: basis.clone(),
            values,
        }
    }

    pub fn n_in(&self) -> usize {
        self.incident_basis.n_patches()
    }

    pub fn n_out(&self) -> usize {
        self.outgoing_basis.n_patches()
    }

    /// BSDF value for outgoing patch `o` and incident patch `i`, 1/sr.
    pub fn get(&self, o: usize, i: usize) -> f64 {
        self.values[o * self.n_in() + i]
    }

    /// Hemispherical value for incident patch `i`: Σ_o Λ_o M[o][i].
    pub fn hemispherical(&self, i: usize) -> f64 {
        self.outgoing_basis
            .projected_solid_angles()
            .iter()
            .enumerate()
            .map(|(o, lambda)| lambda * self.get(o, i))
            .sum()
    }

    /// The matrix as goniometric samples at the patch centres (one per (incident, outgoing)
    /// pair), in the crate's angle convention. Back-side matrices are expressed as if the
    /// fabric were turned over (light on the front), which is what a fit of one side wants.
    pub fn to_gonio_samples(&self) -> Vec<GonioSample> {
        let kind = if self.direction.is_transmission() {
            SampleKind::Transmission
        } else {
            SampleKind::Reflection
        };
        let pin = self.incident_basis.patches();
        let pout = self.outgoing_basis.patches();
        let mut out = Vec::with_capacity(pin.len() * pout.len());
        for (i, a) in pin.iter().enumerate() {
            for (o, b) in pout.iter().enumerate() {
                out.push(GonioSample {
                    theta_i_deg: a.theta_deg,
                    phi_i_deg: (a.phi_deg + 180.0).rem_euclid(360.0),
                    theta_o_deg: b.theta_deg,
                    phi_o_deg: b.phi_deg,
                    value: self.get(o, i),
                    channel: Some(self.wavelength.clone()),
                    kind,
                });
            }
        }
        out
    }
}

impl KlemsMatrix {
    /// The matrix as observations of its own kind: entry (o, i) is the BSDF averaged over the
    /// incident patch i and the outgoing patch o, each weighted by projected solid angle
    /// (see `observe`). The probes are `n_in_sub`² stratified directions in the incident patch
    /// times `n_out_sub`² in the outgoing one (uniform in sin²θ and φ), weight
    /// 1/(n_in_sub²·n_out_sub²). For a transmission matrix, an incident sub-direction whose
    /// straight-through continuation lies in patch o adds a [`DirectProbe`] of weight
    /// 1/(n_in_sub²·Λ_o) to entry (o, i) (the diagonal, for the usual bases): the direct
    /// term's share. Same order as [`KlemsMatrix::to_gonio_samples`].
    pub fn to_observations(&self, n_in_sub: usize, n_out_sub: usize) -> Vec<Observation> {
        let (n_i, n_o) = (n_in_sub.max(1), n_out_sub.max(1));
        let kind = if self.direction.is_transmission() {
            SampleKind::Transmission
        } else {
            SampleKind::Reflection
        };
        let sub = |p: &KlemsPatch, n: usize, basis: &KlemsBasis| {
            let width = 360.0 / basis.rings[p.ring].n_phis as f64;
            crate::observe::patch_directions(p.theta_lo_deg, p.theta_hi_deg, p.phi_deg, width, n, n)
                .into_iter()
                .map(|(theta, phi, _)| KlemsPatch {
                    theta_deg: theta,
                    phi_deg: phi,
                    ..*p
                })
                .collect::<Vec<_>>()
        };
        let pin = self.incident_basis.patches();
        let pout = self.outgoing_basis.patches();
        let in_dirs: Vec<Vec<DVec3>> = pin
            .iter()
            .map(|p| {
                sub(p, n_i, &self.incident_basis)
                    .iter()
                    .map(|q| incident_vector(q, self.direction))
                    .collect()
            })
            .collect();
        let out_dirs: Vec<Vec<DVec3>> = pout
            .iter()
            .map(|p| {
                sub(p, n_o, &self.outgoing_basis)
                    .iter()
                    .map(|q| outgoing_vector(q, self.direction))
                    .collect()
            })
            .collect();
        // The outgoing patch that holds the straight-through continuation of each incident
        // sub-direction (transmission only; the Klems angles of −wi are the incident ones).
        let through: Vec<Vec<Option<usize>>> = pin
            .iter()
            .map(|p| {
                sub(p, n_i, &self.incident_basis)
                    .iter()
                    .map(|q| {
                        self.direction
                            .is_transmission()
                            .then(|| self.outgoing_basis.patch_index(q.theta_deg, q.phi_deg))
                            .flatten()
                    })
                    .collect()
            })
            .collect();
        let lambdas = self.outgoing_basis.projected_solid_angles();
        let w = 1.0 / (n_i * n_i * n_o * n_o) as f64;
        let w_in = 1.0 / (n_i * n_i) as f64;
        let mut out = Vec::with_capacity(pin.len() * pout.len());
        for (i, a) in pin.iter().enumerate() {
            for (o, outs) in out_dirs.iter().enumerate() {
                let mut probes = Vec::with_capacity(n_i * n_i * n_o * n_o);
                for &wi in &in_dirs[i] {
                    for &wo in outs {
                        probes.push(Probe { wi, wo, weight: w });
                    }
                }
                let direct = in_dirs[i]
                    .iter()
                    .zip(&through[i])
                    .filter(|(_, t)| **t == Some(o))
                    .map(|(&wi, _)| DirectProbe {
                        wi,
                        weight: w_in / lambdas[o],
                    })
                    .collect();
                out.push(Observation {
                    value: self.get(o, i),
                    kind,
                    theta_i_deg: a.theta_deg,
                    phi_i_deg: (a.phi_deg + 180.0).rem_euclid(360.0),
                    probes,
                    direct,
                });
            }
        }
        out
    }
}

/// A parsed Klems BSDF file.
#[derive(Debug, Clone, PartialEq)]
pub struct KlemsBsdf {
    /// Basis of the first matrix (the one summaries report).
    pub basis: KlemsBasis,
    pub matrices: Vec<KlemsMatrix>,
}

/// The `bsdf-info` summary; its JSON shape is in docs/formats.md (extend, never rename).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KlemsSummary {
    pub basis: String,
    pub n_patches: usize,
    pub matrices: Vec<KlemsMatrixSummary>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KlemsMatrixSummary {
    pub wavelength: String,
    pub direction: KlemsDirection,
    /// Σ_o Λ_o M[o][0]: hemispherical value for normal incidence (incident patch 0).
    pub normal_hemispherical: f64,
}

impl KlemsBsdf {
    pub fn summary(&self) -> KlemsSummary {
        KlemsSummary {
            basis: self.basis.name.clone(),
            n_patches: self.basis.n_patches(),
            matrices: self
                .matrices
                .iter()
                .map(|m| KlemsMatrixSummary {
                    wavelength: m.wavelength.clone(),
                    direction: m.direction,
                    normal_hemispherical: m.hemispherical(0),
                })
                .collect(),
        }
    }

    /// The first matrix with this direction whose band matches `wavelength` (case-insensitive),
    /// or any band when `wavelength` is `None`.
    pub fn find(
        &self,
        direction: KlemsDirection,
        wavelength: Option<&str>,
    ) -> Option<&KlemsMatrix> {
        self.matrices.iter().find(|m| {
            m.direction == direction
                && wavelength.is_none_or(|w| m.wavelength.eq_ignore_ascii_case(w))
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Reading

/// A minimal element tree: local names, concatenated text, the line each element starts on.
struct Node {
    name: String,
    text: String,
    line: u64,
    children: Vec<Node>,
}

impl Node {
    fn child(&self, name: &str) -> Option<&Node> {
        self.children.iter().find(|c| c.name == name)
    }
    fn children_named<'a>(&'a self, name: &'a str) -> impl Iterator<Item = &'a Node> + 'a {
        self.children.iter().filter(move |c| c.name == name)
    }
    fn descendants_named<'a>(&'a self, name: &str, out: &mut Vec<&'a Node>) {
        for c in &self.children {
            if c.name == name {
                out.push(c);
            }
            c.descendants_named(name, out);
        }
    }
}

fn line_at(text: &str, offset: u64) -> u64 {
    let end = (offset as usize).min(text.len());
    1 + text.as_bytes()[..end]
        .iter()
        .filter(|&&b| b == b'\n')
        .count() as u64
}

fn parse_tree(text: &str, file: &Path) -> Result<Node, DataError> {
    use quick_xml::events::Event;
    let mut reader = quick_xml::Reader::from_str(text);
    let xml_err = |offset: u64, message: String| DataError::Xml {
        file: file.to_path_buf(),
        line: line_at(text, offset),
        message,
    };
    let mut stack = vec![Node {
        name: String::new(),
        text: String::new(),
        line: 1,
        children: Vec::new(),
    }];
    loop {
        let pos = reader.buffer_position();
        let event = reader
            .read_event()
            .map_err(|e| xml_err(reader.error_position(), e.to_string()))?;
        match event {
            Event::Start(e) => stack.push(Node {
                name: String::from_utf8_lossy(e.local_name().as_ref()).into_owned(),
                text: String::new(),
                line: line_at(text, pos),
                children: Vec::new(),
            }),
            Event::Empty(e) => {
                let node = Node {
                    name: String::from_utf8_lossy(e.local_name().as_ref()).into_owned(),
                    text: String::new(),
                    line: line_at(text, pos),
                    children: Vec::new(),
                };
                if let Some(top) = stack.last_mut() {
                    top.children.push(node);
                }
            }
            Event::End(_) => {
                let node = stack
                    .pop()
                    .ok_or_else(|| xml_err(pos, "unbalanced end tag".into()))?;
                match stack.last_mut() {
                    Some(parent) => parent.children.push(node),
                    None => return Err(xml_err(pos, "unbalanced end tag".into())),
                }
            }
            Event::Text(t) => {
                let s = t.decode().map_err(|e| xml_err(pos, e.to_string()))?;
                if let Some(top) = stack.last_mut() {
                    top.text.push_str(&s);
                }
            }
            Event::CData(t) => {
                let s = t.decode().map_err(|e| xml_err(pos, e.to_string()))?;
                if let Some(top) = stack.last_mut() {
                    top.text.push_str(&s);
                }
            }
            Event::GeneralRef(r) => {
                let resolved = match r.resolve_char_ref() {
                    Ok(Some(c)) => c.to_string(),
                    _ => match r
                        .decode()
                        .map_err(|e| xml_err(pos, e.to_string()))?
                        .as_ref()
                    {
                        "amp" => "&".into(),
                        "lt" => "<".into(),
                        "gt" => ">".into(),
                        "quot" => "\"".into(),
                        "apos" => "'".into(),
                        other => return Err(xml_err(pos, format!("unknown entity &{other};"))),
                    },
                };
                if let Some(top) = stack.last_mut() {
                    top.text.push_str(&resolved);
                }
            }
            Event::Eof => break,
            _ => {}
        }
    }
    if stack.len() != 1 {
        let open = stack.last().map_or(String::new(), |n| n.name.clone());
        return Err(xml_err(
            text.len() as u64,
            format!("unclosed element <{open}>"),
        ));
    }
    stack
        .pop()
        .ok_or_else(|| xml_err(0, "empty document".into()))
}

/// Most bytes of XML a Klems file may hold, read plain or after decompression. A full-basis
/// matrix (145 × 145 values of some 16 characters) is about 340 KiB, so a file with its four
/// directions for the visible and the solar band is a few MiB; the cap leaves room for some
/// twenty times that. A gzipped file is decompressed only up to the cap, so a small file that
/// expands without end (deflate reaches about 1000:1, and gzip members may repeat) costs at
/// most this much memory and time before it is refused.
pub const MAX_KLEMS_XML_BYTES: u64 = 64 << 20;

/// Read a Klems BSDF XML file, gzipped or not (at most [`MAX_KLEMS_XML_BYTES`] of XML).
pub fn read_klems_xml(path: &Path) -> Result<KlemsBsdf, DataError> {
    let invalid = |message: String| {
        DataError::io(
            path,
            std::io::Error::new(std::io::ErrorKind::InvalidData, message),
        )
    };
    let too_large = |what: &str| {
        invalid(format!(
            "{what} more than {} MiB of XML, far more than any Klems BSDF file",
            MAX_KLEMS_XML_BYTES >> 20
        ))
    };
    let file = std::fs::File::open(path).map_err(|e| DataError::io(path, e))?;
    let mut bytes = Vec::new();
    file.take(MAX_KLEMS_XML_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| DataError::io(path, e))?;
    let gzipped = bytes.starts_with(&[0x1f, 0x8b]);
    if bytes.len() as u64 > MAX_KLEMS_XML_BYTES {
        return Err(too_large(if gzipped { "gzipped, holds" } else { "holds" }));
    }
    if gzipped {
        let mut xml = Vec::new();
        flate2::read::MultiGzDecoder::new(bytes.as_slice())
            .take(MAX_KLEMS_XML_BYTES + 1)
            .read_to_end(&mut xml)
            .map_err(|e| DataError::io(path, e))?;
        if xml.len() as u64 > MAX_KLEMS_XML_BYTES {
            return Err(too_large("decompresses to"));
        }
        bytes = xml;
    }
    let text = String::from_utf8(bytes).map_err(|e| invalid(e.to_string()))?;
    parse_klems_xml(&text, path)
}

fn number(node: &Node, file: &Path, what: &str) -> Result<f64, DataError> {
    let t = node.text.trim();
    t.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| DataError::BadField {
            file: file.to_path_buf(),
            line: node.line,
            field: what.into(),
            value: t.into(),
            reason: "not a finite number".into(),
        })
}

fn parse_basis(node: &Node, file: &Path) -> Result<KlemsBasis, DataError> {
    let name = node
        .child("AngleBasisName")
        .map(|n| n.text.trim().to_string())
        .ok_or_else(|| DataError::MissingElement {
            file: file.to_path_buf(),
            element: "AngleBasisName",
            context: format!("<AngleBasis> at line {}", node.line),
        })?;
    let mut rings = Vec::new();
    for block in node.children_named("AngleBasisBlock") {
        let missing = |element: &'static str| DataError::MissingElement {
            file: file.to_path_buf(),
            element,
            context: format!("<AngleBasisBlock> at line {}", block.line),
        };
        let bounds = block
            .child("ThetaBounds")
            .ok_or_else(|| missing("ThetaBounds"))?;
        let lo = number(
            bounds
                .child("LowerTheta")
                .ok_or_else(|| missing("LowerTheta"))?,
            file,
            "LowerTheta",
        )?;
        let hi = number(
            bounds
                .child("UpperTheta")
                .ok_or_else(|| missing("UpperTheta"))?,
            file,
            "UpperTheta",
        )?;
        let nphi_node = block.child("nPhis").ok_or_else(|| missing("nPhis"))?;
        let nphi = number(nphi_node, file, "nPhis")?;
        if nphi < 1.0 || nphi.fract() != 0.0 || nphi > MAX_PATCHES as f64 {
            return Err(DataError::BadField {
                file: file.to_path_buf(),
                line: nphi_node.line,
                field: "nPhis".into(),
                value: nphi_node.text.trim().into(),
                reason: format!("must be a positive integer up to {MAX_PATCHES}"),
            });
        }
        let centre = match block.child("Theta") {
            Some(t) => number(t, file, "Theta")?,
            None if lo == 0.0 => 0.0,
            None => 0.5 * (lo + hi),
        };
        rings.push(KlemsRing {
            theta_lo_deg: lo,
            theta_hi_deg: hi,
            theta_centre_deg: centre,
            n_phis: nphi as usize,
        });
    }
    let basis = KlemsBasis { name, rings };
    basis.check(file)?;
    Ok(basis)
}

/// Parse Klems BSDF XML text; `file` names the source in errors.
pub fn parse_klems_xml(text: &str, file: &Path) -> Result<KlemsBsdf, DataError> {
    let root = parse_tree(text, file)?;
    let mut bases: HashMap<String, KlemsBasis> = HashMap::new();
    let mut basis_nodes = Vec::new();
    root.descendants_named("AngleBasis", &mut basis_nodes);
    for node in basis_nodes {
        let b = parse_basis(node, file)?;
        bases.insert(b.name.clone(), b);
    }
    let mut layout_nodes = Vec::new();
    root.descendants_named("IncidentDataStructure", &mut layout_nodes);
    let global_layout = layout_nodes.first().map(|n| (n.text.trim(), n.line));

    let mut wl_nodes = Vec::new();
    root.descendants_named("WavelengthData", &mut wl_nodes);
    if wl_nodes.is_empty() {
        return Err(DataError::MissingElement {
            file: file.to_path_buf(),
            element: "WavelengthData",
            context: "the document".into(),
        });
    }
    let lookup = |name: &str, line: u64, field: &str| -> Result<KlemsBasis, DataError> {
        bases
            .get(name)
            .cloned()
            .or_else(|| KlemsBasis::standard(name))
            .ok_or_else(|| DataError::BadBasis {
                file: file.to_path_buf(),
                basis: name.into(),
                reason: format!(
                    "named by <{field}> at line {line} but not defined by an <AngleBasis> and not a standard basis"
                ),
            })
    };

    let mut matrices = Vec::new();
    for wl in wl_nodes {
        let missing = |element: &'static str, at: &Node, what: &str| DataError::MissingElement {
            file: file.to_path_buf(),
            element,
            context: format!("<{what}> at line {}", at.line),
        };
        let wavelength = wl
            .child("Wavelength")
            .ok_or_else(|| missing("Wavelength", wl, "WavelengthData"))?
            .text
            .trim()
            .to_string();
        let blocks: Vec<&Node> = wl.children_named("WavelengthDataBlock").collect();
        if blocks.is_empty() {
            return Err(missing("WavelengthDataBlock", wl, "WavelengthData"));
        }
        for block in blocks {
            let dir_node = block
                .child("WavelengthDataDirection")
                .ok_or_else(|| missing("WavelengthDataDirection", block, "WavelengthDataBlock"))?;
            let direction =
                KlemsDirection::parse(&dir_node.text).ok_or_else(|| DataError::BadField {
                    file: file.to_path_buf(),
                    line: dir_node.line,
                    field: "WavelengthDataDirection".into(),
                    value: dir_node.text.trim().into(),
                    reason: "must be Transmission Front/Back or Reflection Front/Back".into(),
                })?;
            let col = block
                .child("ColumnAngleBasis")
                .ok_or_else(|| missing("ColumnAngleBasis", block, "WavelengthDataBlock"))?;
            let row = block
                .child("RowAngleBasis")
                .ok_or_else(|| missing("RowAngleBasis", block, "WavelengthDataBlock"))?;
            let incident_basis = lookup(col.text.trim(), col.line, "ColumnAngleBasis")?;
            let outgoing_basis = lookup(row.text.trim(), row.line, "RowAngleBasis")?;
            let (layout_text, layout_line) = block
                .child("IncidentDataStructure")
                .map(|n| (n.text.trim(), n.line))
                .or(global_layout)
                .ok_or_else(|| DataError::MissingElement {
                    file: file.to_path_buf(),
                    element: "IncidentDataStructure",
                    context: "<DataDefinition> (or the data block)".into(),
                })?;
            let layout = match layout_text {
                "Columns" => KlemsLayout::Columns,
                "Rows" => KlemsLayout::Rows,
                other => {
                    return Err(DataError::BadField {
                        file: file.to_path_buf(),
                        line: layout_line,
                        field: "IncidentDataStructure".into(),
                        value: other.into(),
                        reason: "must be `Columns` or `Rows`".into(),
                    });
                }
            };
            let data = block
                .child("ScatteringData")
                .ok_or_else(|| missing("ScatteringData", block, "WavelengthDataBlock"))?;
            let context = format!("{wavelength} {}", direction.as_str());
            let raw = parse_numbers(data, file, &context)?;
            let (n_in, n_out) = (incident_basis.n_patches(), outgoing_basis.n_patches());
            if raw.len() != n_in * n_out {
                return Err(DataError::WrongCount {
                    file: file.to_path_buf(),
                    line: data.line,
                    context,
                    found: raw.len(),
                    expected: n_in * n_out,
                    n_rows: n_out,
                    n_cols: n_in,
                });
            }
            let values = match layout {
                KlemsLayout::Columns => raw,
                KlemsLayout::Rows => {
                    let mut v = vec![0.0; raw.len()];
                    for i in 0..n_in {
                        for o in 0..n_out {
                            v[o * n_in + i] = raw[i * n_out + o];
                        }
                    }
                    v
                }
            };
            matrices.push(KlemsMatrix {
                wavelength: wavelength.clone(),
                direction,
                incident_basis,
                outgoing_basis,
                values,
            });
        }
    }
    let basis = matrices
        .first()
        .map(|m| m.incident_basis.clone())
        .ok_or_else(|| DataError::MissingElement {
            file: file.to_path_buf(),
            element: "ScatteringData",
            context: "the document".into(),
        })?;
    Ok(KlemsBsdf { basis, matrices })
}

/// Numbers separated by commas and/or whitespace; a bad token is reported with its line.
fn parse_numbers(node: &Node, file: &Path, context: &str) -> Result<Vec<f64>, DataError> {
    let mut out = Vec::new();
    // The element's text starts on the line of its start tag (a leading newline counts).
    let mut line = node.line;
    for (k, chunk) in node.text.split('\n').enumerate() {
        if k > 0 {
            line += 1;
        }
        for tok in chunk.split(|c: char| c == ',' || c.is_whitespace()) {
            if tok.is_empty() {
                continue;
            }
            match tok.parse::<f64>() {
                Ok(v) if v.is_finite() => out.push(v),
                _ => {
                    return Err(DataError::BadField {
                        file: file.to_path_buf(),
                        line,
                        field: format!("ScatteringData ({context}), value {}", out.len() + 1),
                        value: tok.into(),
                        reason: "not a finite number".into(),
                    });
                }
            }
        }
    }
    Ok(out)
}

// ---------------------------------------------------------------------------------------------
// Writing (for tests and for handing synthetic data to WINDOW/Radiance)

fn basis_xml(b: &KlemsBasis, out: &mut String) {
    use std::fmt::Write as _;
    let _ = writeln!(out, "      <AngleBasis>");
    let _ = writeln!(out, "        <AngleBasisName>{}</AngleBasisName>", b.name);
    for r in &b.rings {
        let _ = writeln!(
            out,
            "        <AngleBasisBlock>\n          <Theta>{}</Theta>\n          <nPhis>{}</nPhis>\n          <ThetaBounds>\n            <LowerTheta>{}</LowerTheta>\n            <UpperTheta>{}</UpperTheta>\n          </ThetaBounds>\n        </AngleBasisBlock>",
            r.theta_centre_deg, r.n_phis, r.theta_lo_deg, r.theta_hi_deg
        );
    }
    let _ = writeln!(out, "      </AngleBasis>");
}

/// Write a Klems file in WINDOW's structure. `separator` goes between values of a row (WINDOW
/// writes `", "`; Radiance accepts `" "`); rows end with a newline.
pub fn write_klems_xml(bsdf: &KlemsBsdf, layout: KlemsLayout, separator: &str) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    out.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    out.push_str("<WindowElement xmlns=\"http://windows.lbl.gov\" version=\"1.0\">\n");
    out.push_str("  <WindowElementType>System</WindowElementType>\n  <Optical>\n    <Layer>\n");
    out.push_str("      <Material><Name>lacelab synthetic</Name></Material>\n");
    out.push_str("    <DataDefinition>\n");
    let _ = writeln!(
        out,
        "      <IncidentDataStructure>{}</IncidentDataStructure>",
        match layout {
            KlemsLayout::Columns => "Columns",
            KlemsLayout::Rows => "Rows",
        }
    );
    let mut written: Vec<&str> = Vec::new();
    for m in &bsdf.matrices {
        for b in [&m.incident_basis, &m.outgoing_basis] {
            if !written.contains(&b.name.as_str()) {
                basis_xml(b, &mut out);
                written.push(&b.name);
            }
        }
    }
    out.push_str("    </DataDefinition>\n");
    for m in &bsdf.matrices {
        let (n_in, n_out) = (m.n_in(), m.n_out());
        let _ = writeln!(
            out,
            "    <WavelengthData>\n      <LayerNumber>System</LayerNumber>\n      <Wavelength unit=\"Integral\">{}</Wavelength>\n      <WavelengthDataBlock>\n        <WavelengthDataDirection>{}</WavelengthDataDirection>\n        <ColumnAngleBasis>{}</ColumnAngleBasis>\n        <RowAngleBasis>{}</RowAngleBasis>\n        <ScatteringDataType>BTDF</ScatteringDataType>\n        <ScatteringData>",
            m.wavelength,
            m.direction.as_str(),
            m.incident_basis.name,
            m.outgoing_basis.name
        );
        let (rows, cols) = match layout {
            KlemsLayout::Columns => (n_out, n_in),
            KlemsLayout::Rows => (n_in, n_out),
        };
        for r in 0..rows {
            for c in 0..cols {
                let v = match layout {
                    KlemsLayout::Columns => m.get(r, c),
                    KlemsLayout::Rows => m.get(c, r),
                };
                if c > 0 {
                    out.push_str(separator);
                }
                let _ = write!(out, "{v}");
            }
            out.push('\n');
        }
        out.push_str(
            "        </ScatteringData>\n      </WavelengthDataBlock>\n    </WavelengthData>\n",
        );
    }
    out.push_str("    </Layer>\n  </Optical>\n</WindowElement>\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn patch_averaged_entries_conserve_the_transmittance_that_centre_samples_miss() {
        use crate::params::WovenBtdfParams;
        use crate::woven::WovenModel;
        let basis = KlemsBasis::full();
        let lambdas = basis.projected_solid_angles();
        let wi = DVec3::Z;
        for g in [0.3f64, 0.5, 0.7] {
            let m = WovenModel::baseline(WovenBtdfParams::from_products(0.0, 0.0, 1.0, 0.0, g));
            let centre = KlemsMatrix::from_fn(
                "Visible",
                KlemsDirection::TransmissionFront,
                &basis,
                |a, b| m.eval(a, b),
            );
            let obs = centre.to_observations(3, 4);
            // The reference: the exact transmittance averaged over the incident sub-directions
            // the observations use (each shared by 16 outgoing probes).
            let exact = obs[0]
                .probes
                .iter()
                .step_by(16)
                .map(|p| m.hemispherical_transmittance(p.wi))
                .sum::<f64>()
                / 9.0;
            let exact_normal = m.hemispherical_transmittance(wi);
            // Incident patch 0 (the normal cap) is the first n_out observations.
            let avg: f64 = obs[..145]
                .iter()
                .zip(&lambdas)
                .map(|(o, l)| {
                    l * o
                        .probes
                        .iter()
                        .map(|p| p.weight * m.eval(p.wi, p.wo))
                        .sum::<f64>()
                })
                .sum();
            let at_centres = centre.hemispherical(0);
            let (e_avg, e_centre) = (
                (avg / exact - 1.0).abs(),
                (at_centres / exact_normal - 1.0).abs(),
            );
            // Measured: 2e-5 / 2.4e-4 / 1.4e-3 averaged against 8e-4 / 1.4e-3 / 9.7e-3 at the
            // centres; narrower lobes are aliased by both (see `observe`).
            assert!(e_avg < 2e-3, "g {g}: patch average {avg} vs {exact}");
            assert!(
                e_centre > 5.0 * e_avg,
                "g {g}: centre {e_centre} vs avg {e_avg}"
            );
        }
    }

    #[test]
    fn observations_keep_the_sample_order_and_weights_sum_to_one() {
        let m = KlemsMatrix::from_fn(
            "Visible",
            KlemsDirection::TransmissionFront,
            &KlemsBasis::quarter(),
            |_, _| 0.7,
        );
        let obs = m.to_observations(2, 3);
        let samples = m.to_gonio_samples();
        assert_eq!(obs.len(), samples.len());
        for (o, s) in obs.iter().zip(&samples) {
            assert_eq!(o.value, s.value);
            assert_eq!(o.theta_i_deg, s.theta_i_deg);
            assert_eq!(o.probes.len(), 36);
            let w: f64 = o.probes.iter().map(|p| p.weight).sum();
            assert!((w - 1.0).abs() < 1e-12);
            // Every probe is a transmission pair on the right sides.
            assert!(o.probes.iter().all(|p| p.wi.z > 0.0 && p.wo.z < 0.0));
        }
    }
    use std::io::Write as _;

    fn src() -> &'static Path {
        Path::new("test.xml")
    }

    /// A smooth anisotropic-free test BSDF: a forward lobe around straight-through plus a floor.
    fn lobe(wi: DVec3, wo: DVec3) -> f64 {
        let cos = (-wi).dot(wo);
        0.05 + 0.8 * (-(1.0 - cos) * 6.0).exp()
    }

    /// Asymmetric in (i, o) so that a transposition bug would show.
    fn asymmetric(wi: DVec3, wo: DVec3) -> f64 {
        0.1 + 0.3 * wi.z + 0.2 * wo.x * wo.x + 0.01 * wi.x
    }

    fn sample_bsdf(basis: &KlemsBasis) -> KlemsBsdf {
        let mut matrices = Vec::new();
        for band in ["Visible", "Solar"] {
            for d in KlemsDirection::ALL {
                let f = if d.is_transmission() {
                    lobe
                } else {
                    asymmetric
                };
                matrices.push(KlemsMatrix::from_fn(band, d, basis, f));
            }
        }
        KlemsBsdf {
            basis: basis.clone(),
            matrices,
        }
    }

    #[test]
    fn standard_bases_have_documented_sizes_and_lambda_sums_to_pi() {
        for (b, n) in [
            (KlemsBasis::full(), 145),
            (KlemsBasis::half(), 73),
            (KlemsBasis::quarter(), 41),
        ] {
            assert_eq!(b.n_patches(), n, "{}", b.name);
            let sum: f64 = b.projected_solid_angles().iter().sum();
            assert!((sum - PI).abs() < 1e-12, "{}: ΣΛ = {sum}", b.name);
        }
        // Full basis, polar cap: π(1 − cos²5°).
        let lambda0 = KlemsBasis::full().projected_solid_angles()[0];
        assert!((lambda0 - PI * 5f64.to_radians().sin().powi(2)).abs() < 1e-15);
    }

    #[test]
    fn straight_through_lands_in_the_same_patch_index() {
        for basis in [
            KlemsBasis::full(),
            KlemsBasis::half(),
            KlemsBasis::quarter(),
        ] {
            let patches = basis.patches();
            for (i, p) in patches.iter().enumerate() {
                for d in [
                    KlemsDirection::TransmissionFront,
                    KlemsDirection::TransmissionBack,
                ] {
                    let wi = incident_vector(p, d);
                    let wo = outgoing_vector(p, d);
                    assert!((wi + wo).length() < 1e-12, "{} patch {i} {d:?}", basis.name);
                }
                // A mirror maps patch i to patch i as well.
                let wi = incident_vector(p, KlemsDirection::ReflectionFront);
                let wo = outgoing_vector(p, KlemsDirection::ReflectionFront);
                assert!((wo - DVec3::new(-wi.x, -wi.y, wi.z)).length() < 1e-12);
                // And the centre is found back in its own patch.
                assert_eq!(basis.patch_index(p.theta_deg, p.phi_deg), Some(i));
            }
        }
    }

    #[test]
    fn clear_pane_gives_a_diagonal_matrix_and_straight_through_samples() {
        let basis = KlemsBasis::full();
        let lambdas = basis.projected_solid_angles();
        let patches = basis.patches();
        // A clear pane with T = 0.8: all light of incident patch i goes into the outgoing
        // patch that contains −wi, with BTDF T/Λ there.
        let clear = |wi: DVec3, wo: DVec3| {
            let p = -wi;
            let theta = p.z.abs().acos().to_degrees();
            let phi = p.y.atan2(p.x).to_degrees();
            let o = basis
                .patch_index(theta, phi)
                .expect("inside the hemisphere");
            let c = &patches[o];
            let centre = unit_from_angles(c.theta_deg.to_radians(), c.phi_deg.to_radians());
            let wo_flat = DVec3::new(wo.x, wo.y, wo.z.abs());
            if (centre - wo_flat).length() < 1e-9 {
                0.8 / lambdas[o]
            } else {
                0.0
            }
        };
        let m = KlemsMatrix::from_fn("Visible", KlemsDirection::TransmissionFront, &basis, clear);
        for (o, lambda) in lambdas.iter().enumerate() {
            for i in 0..145 {
                if o == i {
                    assert!((m.get(o, i) * lambda - 0.8).abs() < 1e-12);
                } else {
                    assert_eq!(m.get(o, i), 0.0, "off-diagonal ({o}, {i})");
                }
            }
            assert!((m.hemispherical(o) - 0.8).abs() < 1e-12);
        }
        // Diagonal samples are straight-through in the CSV convention.
        for s in m.to_gonio_samples().iter().filter(|s| s.value > 0.0) {
            assert_eq!(s.theta_o_deg, s.theta_i_deg);
            let dphi = (s.phi_o_deg - s.phi_i_deg).rem_euclid(360.0);
            assert!(s.theta_i_deg == 0.0 || (dphi - 180.0).abs() < 1e-9, "{s:?}");
            assert!((s.wo() + s.wi()).length() < 1e-12);
        }
    }

    #[test]
    fn lambertian_hemispherical_value_is_exact() {
        let basis = KlemsBasis::full();
        let t = 0.37;
        let m = KlemsMatrix::from_fn(
            "Visible",
            KlemsDirection::TransmissionFront,
            &basis,
            |_, _| t / PI,
        );
        for i in [0, 1, 60, 144] {
            assert!((m.hemispherical(i) - t).abs() < 1e-14);
        }
    }

    #[test]
    fn round_trip_all_layouts_and_separators() {
        for basis in [
            KlemsBasis::full(),
            KlemsBasis::half(),
            KlemsBasis::quarter(),
        ] {
            let bsdf = sample_bsdf(&basis);
            // Every separator on the small bases; the full basis once per layout (speed).
            let seps: &[&str] = if basis.n_patches() > 100 {
                &[", "]
            } else {
                &[", ", " ", ",", "\t", " ,  "]
            };
            for layout in [KlemsLayout::Columns, KlemsLayout::Rows] {
                for &sep in seps {
                    let xml = write_klems_xml(&bsdf, layout, sep);
                    let back = parse_klems_xml(&xml, src()).expect("own output parses");
                    assert_eq!(back, bsdf, "{} {layout:?} {sep:?}", basis.name);
                }
            }
        }
    }

    #[test]
    fn rows_layout_is_the_transpose_of_columns() {
        let basis = KlemsBasis::quarter();
        let bsdf = sample_bsdf(&basis);
        let xml = write_klems_xml(&bsdf, KlemsLayout::Columns, " ");
        // Relabel Columns text as Rows: the matrix must come back transposed.
        let relabelled = xml.replace(">Columns<", ">Rows<");
        let t = parse_klems_xml(&relabelled, src()).expect("parses");
        let (a, b) = (&bsdf.matrices[2], &t.matrices[2]);
        for o in 0..41 {
            for i in 0..41 {
                assert_eq!(a.get(o, i), b.get(i, o));
            }
        }
        assert_ne!(a, b, "the test matrix must be asymmetric");
    }

    #[test]
    fn summary_has_the_documented_json_shape() {
        let bsdf = sample_bsdf(&KlemsBasis::full());
        let json = serde_json::to_value(bsdf.summary()).expect("serialise");
        assert_eq!(json["basis"], "LBNL/Klems Full");
        assert_eq!(json["n_patches"], 145);
        let m0 = &json["matrices"][0];
        assert_eq!(m0["wavelength"], "Visible");
        assert_eq!(m0["direction"], "Transmission Front");
        let expected: f64 = KlemsBasis::full()
            .patches()
            .iter()
            .map(|p| {
                let wi = DVec3::Z;
                let wo = outgoing_vector(p, KlemsDirection::TransmissionFront);
                p.projected_solid_angle * lobe(wi, wo)
            })
            .sum();
        let got = m0["normal_hemispherical"].as_f64().expect("number");
        assert!((got - expected).abs() < 1e-12, "{got} vs {expected}");
        assert_eq!(json["matrices"].as_array().map(Vec::len), Some(8));
        assert_eq!(json["matrices"][5]["wavelength"], "Solar");
        assert_eq!(json["matrices"][7]["direction"], "Reflection Back");
    }

    #[test]
    fn file_defined_basis_is_used() {
        let basis = KlemsBasis {
            name: "Custom 2-ring".into(),
            rings: vec![
                KlemsRing {
                    theta_lo_deg: 0.0,
                    theta_hi_deg: 30.0,
                    theta_centre_deg: 0.0,
                    n_phis: 1,
                },
                KlemsRing {
                    theta_lo_deg: 30.0,
                    theta_hi_deg: 90.0,
                    theta_centre_deg: 60.0,
                    n_phis: 4,
                },
            ],
        };
        let bsdf = KlemsBsdf {
            basis: basis.clone(),
            matrices: vec![KlemsMatrix::from_fn(
                "NIR",
                KlemsDirection::TransmissionFront,
                &basis,
                lobe,
            )],
        };
        let back = parse_klems_xml(&write_klems_xml(&bsdf, KlemsLayout::Columns, ", "), src())
            .expect("parses");
        assert_eq!(back.basis.n_patches(), 5);
        assert_eq!(back, bsdf);
        let sum: f64 = back.basis.projected_solid_angles().iter().sum();
        assert!((sum - PI).abs() < 1e-12);
    }

    #[test]
    fn standard_basis_without_angle_basis_block_falls_back_to_builtin() {
        let bsdf = KlemsBsdf {
            basis: KlemsBasis::quarter(),
            matrices: vec![KlemsMatrix::from_fn(
                "Visible",
                KlemsDirection::TransmissionFront,
                &KlemsBasis::quarter(),
                lobe,
            )],
        };
        let xml = write_klems_xml(&bsdf, KlemsLayout::Columns, " ");
        let a = xml.find("      <AngleBasis>").expect("has block");
        let b = xml.find("      </AngleBasis>\n").expect("has end") + "      </AngleBasis>\n".len();
        let stripped = format!("{}{}", &xml[..a], &xml[b..]);
        assert_eq!(parse_klems_xml(&stripped, src()).expect("parses"), bsdf);
    }

    #[test]
    fn gzip_that_expands_past_the_cap_is_refused_without_expanding_it_all() {
        use std::io::Write;
        // One gzip member of 1 MiB of zeros is about 1 KiB; 4096 of them in one file expand to
        // 4 GiB, which must be refused after the first 64 MiB.
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
        enc.write_all(&vec![b' '; 1 << 20]).expect("gz");
        let member = enc.finish().expect("gz");
        let dir = tempfile::tempdir().expect("tempdir");
        let bomb = dir.path().join("bomb.xml.gz");
        std::fs::write(&bomb, member.repeat(4096)).expect("write");
        let start = std::time::Instant::now();
        let err = read_klems_xml(&bomb).expect_err("a gzip bomb is refused");
        let message = err.to_string();
        assert!(
            message.contains("decompresses to more than 64 MiB of XML"),
            "{message}"
        );
        assert!(
            start.elapsed().as_secs_f64() < 30.0,
            "{:?}",
            start.elapsed()
        );
    }

    #[test]
    fn plain_file_past_the_cap_is_refused() {
        let dir = tempfile::tempdir().expect("tempdir");
        let big = dir.path().join("big.xml");
        let file = std::fs::File::create(&big).expect("create");
        file.set_len(MAX_KLEMS_XML_BYTES + 1).expect("sparse file");
        let message = read_klems_xml(&big).expect_err("too large").to_string();
        assert!(
            message.contains("holds more than 64 MiB of XML"),
            "{message}"
        );
    }

    #[test]
    fn gzipped_file_reads_like_plain() {
        let bsdf = sample_bsdf(&KlemsBasis::quarter());
        let xml = write_klems_xml(&bsdf, KlemsLayout::Columns, ", ");
        let dir = tempfile::tempdir().expect("tempdir");
        let plain = dir.path().join("a.xml");
        std::fs::write(&plain, &xml).expect("write");
        let gz = dir.path().join("a.xml.gz");
        let mut enc = flate2::write::GzEncoder::new(
            std::fs::File::create(&gz).expect("create"),
            flate2::Compression::default(),
        );
        enc.write_all(xml.as_bytes()).expect("gz");
        enc.finish().expect("finish");
        assert_eq!(read_klems_xml(&plain).expect("plain"), bsdf);
        assert_eq!(read_klems_xml(&gz).expect("gz"), bsdf);
    }

    fn quarter_xml() -> String {
        let bsdf = KlemsBsdf {
            basis: KlemsBasis::quarter(),
            matrices: vec![KlemsMatrix::from_fn(
                "Visible",
                KlemsDirection::TransmissionFront,
                &KlemsBasis::quarter(),
                lobe,
            )],
        };
        write_klems_xml(&bsdf, KlemsLayout::Columns, ", ")
    }

    #[test]
    fn missing_scattering_data_is_named() {
        let xml = quarter_xml();
        let a = xml.find("<ScatteringData>").expect("tag");
        let b = xml.find("</ScatteringData>").expect("end") + "</ScatteringData>".len();
        let broken = format!("{}{}", &xml[..a], &xml[b..]);
        let err = parse_klems_xml(&broken, src()).expect_err("missing block");
        assert!(
            matches!(
                err,
                DataError::MissingElement {
                    element: "ScatteringData",
                    ..
                }
            ),
            "{err:?}"
        );
        assert!(err.to_string().contains("test.xml"));
    }

    #[test]
    fn wrong_count_says_how_many() {
        let xml = quarter_xml();
        let end = xml.find("\n        </ScatteringData>").expect("end");
        let broken = format!("{}, 1.0{}", &xml[..end], &xml[end..]);
        let err = parse_klems_xml(&broken, src()).expect_err("one too many");
        match err {
            DataError::WrongCount {
                found, expected, ..
            } => assert_eq!((found, expected), (41 * 41 + 1, 41 * 41)),
            other => panic!("expected WrongCount, got {other:?}"),
        }
    }

    /// A file with one two-ring basis `tiny` (`n0`, `n1` patches) and a 3×3 matrix.
    fn tiny_xml(n0: &str, n1: &str) -> String {
        let ring = |n: &str, lo: u32, hi: u32| {
            format!(
                "<AngleBasisBlock><nPhis>{n}</nPhis><ThetaBounds><LowerTheta>{lo}</LowerTheta>\
                 <UpperTheta>{hi}</UpperTheta></ThetaBounds></AngleBasisBlock>"
            )
        };
        format!(
            "<WindowElement><Optical><Layer><DataDefinition>\
             <IncidentDataStructure>Rows</IncidentDataStructure><AngleBasis>\
             <AngleBasisName>tiny</AngleBasisName>{}{}</AngleBasis></DataDefinition>\
             <WavelengthData><Wavelength>Visible</Wavelength><WavelengthDataBlock>\
             <WavelengthDataDirection>Transmission Front</WavelengthDataDirection>\
             <ColumnAngleBasis>tiny</ColumnAngleBasis><RowAngleBasis>tiny</RowAngleBasis>\
             <ScatteringData>1 2 3 4 5 6 7 8 9</ScatteringData>\
             </WavelengthDataBlock></WavelengthData></Layer></Optical></WindowElement>",
            ring(n0, 0, 45),
            ring(n1, 45, 90)
        )
    }

    #[test]
    fn declared_patch_counts_past_any_matrix_are_errors_not_overflows() {
        let b = parse_klems_xml(&tiny_xml("1", "2"), src()).expect("3 patches");
        assert_eq!(b.matrices[0].values.len(), 9);
        // 2³² + 1 patches: n_in · n_out overflowed usize (a panic with overflow checks, a
        // wrapped count and a transposition loop of 2⁶⁴ steps without).
        for n0 in ["4294967296", "1e19", "65537"] {
            let err = parse_klems_xml(&tiny_xml(n0, "1"), src()).expect_err(n0);
            assert!(
                matches!(&err, DataError::BadField { field, .. } if field == "nPhis"),
                "{n0}: {err}"
            );
        }
        // Each ring within the cap, together past it.
        let err = parse_klems_xml(&tiny_xml("65536", "65536"), src()).expect_err("sum");
        assert!(matches!(err, DataError::BadBasis { .. }), "{err}");
        // At the cap: a count mismatch, reported as one.
        let err = parse_klems_xml(&tiny_xml("65535", "1"), src()).expect_err("count");
        assert!(
            matches!(
                err,
                DataError::WrongCount {
                    found: 9,
                    expected: 4_294_967_296,
                    ..
                }
            ),
            "{err}"
        );
    }

    #[test]
    fn bad_number_names_line_and_position() {
        let xml = quarter_xml();
        let start = xml.find("<ScatteringData>").expect("tag");
        let start_line = xml[..start].matches('\n').count() as u64 + 1;
        // Corrupt the first value of the third row of the matrix.
        let mut lines: Vec<String> = xml.lines().map(String::from).collect();
        let row = (start_line + 2) as usize; // 0-based index of the line of row 3
        let first_comma = lines[row].find(',').expect("comma");
        lines[row] = format!("1.2.3{}", &lines[row][first_comma..]);
        let broken = lines.join("\n");
        let err = parse_klems_xml(&broken, src()).expect_err("bad number");
        match &err {
            DataError::BadField {
                line, value, field, ..
            } => {
                assert_eq!(*line, start_line + 3, "{err}");
                assert_eq!(value, "1.2.3");
                assert!(field.contains("value 83"), "{field}");
            }
            other => panic!("expected BadField, got {other:?}"),
        }
    }

    #[test]
    fn unknown_basis_and_direction_and_bad_xml_are_errors() {
        let xml = quarter_xml();
        let e = parse_klems_xml(
            &xml.replace(
                "<ColumnAngleBasis>LBNL/Klems Quarter",
                "<ColumnAngleBasis>Nope",
            ),
            src(),
        )
        .expect_err("unknown basis");
        assert!(matches!(e, DataError::BadBasis { .. }), "{e:?}");
        let e = parse_klems_xml(&xml.replace("Transmission Front", "Sideways"), src())
            .expect_err("direction");
        assert!(e.to_string().contains("WavelengthDataDirection"), "{e}");
        let e = parse_klems_xml(&xml.replace("</Optical>", ""), src()).expect_err("xml");
        assert!(matches!(e, DataError::Xml { .. }), "{e:?}");
        let e = parse_klems_xml("<WindowElement/>", src()).expect_err("no data");
        assert!(matches!(
            e,
            DataError::MissingElement {
                element: "WavelengthData",
                ..
            }
        ));
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        /// Truncating or corrupting a valid file gives an error, never a panic or a silent
        /// partial result.
        #[test]
        fn truncated_or_corrupted_files_are_errors(cut in 0.0f64..0.99, junk in "[<>/a-z0-9,. ]{1,8}") {
            let xml = quarter_xml();
            let at = ((xml.len() as f64) * cut) as usize;
            let at = (0..=at).rev().find(|&k| xml.is_char_boundary(k)).unwrap_or(0);
            let truncated = &xml[..at];
            proptest::prop_assert!(parse_klems_xml(truncated, src()).is_err());
            let corrupted = format!("{}{junk}{}", &xml[..at], &xml[at..]);
            if let Ok(b) = parse_klems_xml(&corrupted, src()) {
                proptest::prop_assert_eq!(b.matrices[0].values.len(), 41 * 41);
            }
        }
    }
}
