//! Goniometric measurements: one BTDF/BRDF sample per row, in the CSV format of docs/formats.md
//! `theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,value` (+ optional `channel`, `kind`).
//!
//! Angles follow the crate's direction convention (see the crate doc): `theta_i` from the normal
//! on the light side, `theta_o` from the normal on the outgoing side, `phi_*` the azimuths of the
//! vectors `wi`, `wo`. Straight-through is `theta_o = theta_i`, `phi_o = phi_i + 180°`.

use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::error::DataError;

/// Whether a sample was taken on the far side (transmission) or the light side (reflection).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SampleKind {
    #[default]
    Transmission,
    Reflection,
}

impl SampleKind {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Transmission => "transmission",
            Self::Reflection => "reflection",
        }
    }
}

/// One goniometric sample. Angles are in degrees because this is the record of a file people
/// read; [`GonioSample::wi`] and [`GonioSample::wo`] give the unit vectors of the crate frame.
#[derive(Debug, Clone, PartialEq)]
pub struct GonioSample {
    /// Incidence polar angle from the normal on the light side, degrees, in [0, 90].
    pub theta_i_deg: f64,
    /// Azimuth of `wi`, degrees, in [−360, 360].
    pub phi_i_deg: f64,
    /// Outgoing polar angle from the normal on the outgoing side, degrees, in [0, 90].
    pub theta_o_deg: f64,
    /// Azimuth of `wo`, degrees, in [−360, 360].
    pub phi_o_deg: f64,
    /// The measured BTDF (or BRDF) value, 1/sr. Finite; may be slightly negative in
    /// background-subtracted measurements, so the sign is not checked here.
    pub value: f64,
    /// Optional spectral channel label (e.g. `Y`, `R`, `Visible`).
    pub channel: Option<String>,
    /// Transmission (default when the column is absent) or reflection.
    pub kind: SampleKind,
}

/// Unit vector for polar angle `theta` (from +z) and azimuth `phi`, both in radians.
pub(crate) fn unit_from_angles(theta: f64, phi: f64) -> DVec3 {
    let (st, ct) = theta.sin_cos();
    let (sp, cp) = phi.sin_cos();
    DVec3::new(st * cp, st * sp, ct)
}

impl GonioSample {
    /// A transmission sample without a channel.
    pub fn transmission(
        theta_i_deg: f64,
        phi_i_deg: f64,
        theta_o_deg: f64,
        phi_o_deg: f64,
        value: f64,
    ) -> Self {
        Self {
            theta_i_deg,
            phi_i_deg,
            theta_o_deg,
            phi_o_deg,
            value,
            channel: None,
            kind: SampleKind::Transmission,
        }
    }

    /// Direction toward the light; the light is on the front (+z) side.
    pub fn wi(&self) -> DVec3 {
        unit_from_angles(self.theta_i_deg.to_radians(), self.phi_i_deg.to_radians())
    }

    /// Direction toward the detector: −z side for transmission, +z side for reflection.
    pub fn wo(&self) -> DVec3 {
        let v = unit_from_angles(self.theta_o_deg.to_radians(), self.phi_o_deg.to_radians());
        match self.kind {
            SampleKind::Transmission => DVec3::new(v.x, v.y, -v.z),
            SampleKind::Reflection => v,
        }
    }
}

const HEADER: [&str; 5] = [
    "theta_i_deg",
    "phi_i_deg",
    "theta_o_deg",
    "phi_o_deg",
    "value",
];
const EXPECTED: &str = "theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,value";

/// Read a goniometric CSV file.
pub fn read_gonio_csv(path: &Path) -> Result<Vec<GonioSample>, DataError> {
    let file = std::fs::File::open(path).map_err(|e| DataError::io(path, e))?;
    parse_gonio_csv(file, path)
}

/// Parse goniometric CSV from any reader; `file` names the source in errors.
///
/// Column order is free and extra columns are ignored; the five columns of docs/formats.md are
/// required, `channel` and `kind` optional. Rejects empty input, non-numbers, NaN/inf,
/// polar angles outside [0, 90]°, azimuths outside [−360, 360]° and unknown kinds.
///
/// Files as spreadsheets and other tools write them are read too: a UTF-8 byte-order mark is
/// dropped, and a header separated by `;` (locales with a decimal comma) switches to `;` with
/// `,` read as the decimal mark.
pub fn parse_gonio_csv(mut reader: impl Read, file: &Path) -> Result<Vec<GonioSample>, DataError> {
    let file = file.to_path_buf();
    let mut bytes = Vec::new();
    reader
        .read_to_end(&mut bytes)
        .map_err(|e| DataError::io(&file, e))?;
    let text = bytes.strip_prefix(&[0xEF, 0xBB, 0xBF]).unwrap_or(&bytes);
    let header = text
        .split(|&b| b == b'\n')
        .find(|l| !l.starts_with(b"#") && !l.iter().all(u8::is_ascii_whitespace))
        .unwrap_or(&[]);
    let semicolon = !header.contains(&b',') && header.contains(&b';');
    let mut rdr = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .delimiter(if semicolon { b';' } else { b',' })
        .from_reader(text);
    let csv_err = |file: &PathBuf, e: csv::Error| DataError::Csv {
        file: file.clone(),
        line: e.position().map_or(1, |p| p.line()),
        message: e.to_string(),
    };
    let headers = rdr.headers().map_err(|e| csv_err(&file, e))?.clone();
    if headers.is_empty() || (headers.len() == 1 && headers[0].is_empty()) {
        return Err(DataError::Empty { file });
    }
    let find = |name: &str| headers.iter().position(|h| h == name);
    let mut idx = [0usize; 5];
    for (slot, name) in idx.iter_mut().zip(HEADER) {
        *slot = find(name).ok_or_else(|| DataError::MissingColumn {
            file: file.clone(),
            column: name,
            expected: EXPECTED,
        })?;
    }
    let channel_idx = find("channel");
    let kind_idx = find("kind");

    let mut samples = Vec::new();
    for record in rdr.records() {
        let record = record.map_err(|e| csv_err(&file, e))?;
        let line = record.position().map_or(0, |p| p.line());
        let bad = |field: &str, value: &str, reason: &str| DataError::BadField {
            file: file.clone(),
            line,
            field: field.to_string(),
            value: value.to_string(),
            reason: reason.to_string(),
        };
        let mut nums = [0.0f64; 5];
        for ((num, &col), name) in nums.iter_mut().zip(&idx).zip(HEADER) {
            let text = record.get(col).unwrap_or("");
            let parsed = if semicolon {
                text.replacen(',', ".", 1).parse::<f64>()
            } else {
                text.parse::<f64>()
            };
            let v: f64 = parsed.map_err(|_| bad(name, text, "not a number"))?;
            if !v.is_finite() {
                return Err(bad(
                    name,
                    text,
                    "must be finite (NaN and infinity are rejected)",
                ));
            }
            let ok = match name {
                "theta_i_deg" | "theta_o_deg" => (0.0..=90.0).contains(&v),
                "phi_i_deg" | "phi_o_deg" => (-360.0..=360.0).contains(&v),
                _ => true,
            };
            if !ok {
                let reason = if name.starts_with("theta") {
                    "polar angle out of range [0, 90] degrees"
                } else {
                    "azimuth out of range [-360, 360] degrees"
                };
                return Err(bad(name, text, reason));
            }
            *num = v;
        }
        let channel = channel_idx
            .and_then(|c| record.get(c))
            .filter(|s| !s.is_empty())
            .map(str::to_string);
        let kind = match kind_idx.and_then(|c| record.get(c)) {
            None | Some("") => SampleKind::Transmission,
            Some(k) if k.eq_ignore_ascii_case("transmission") => SampleKind::Transmission,
            Some(k) if k.eq_ignore_ascii_case("reflection") => SampleKind::Reflection,
            Some(k) => return Err(bad("kind", k, "must be `transmission` or `reflection`")),
        };
        samples.push(GonioSample {
            theta_i_deg: nums[0],
            phi_i_deg: nums[1],
            theta_o_deg: nums[2],
            phi_o_deg: nums[3],
            value: nums[4],
            channel,
            kind,
        });
    }
    if samples.is_empty() {
        return Err(DataError::Empty { file });
    }
    Ok(samples)
}

/// Write samples as goniometric CSV (with `channel` and `kind` columns, full f64 precision).
pub fn write_gonio_csv(path: &Path, samples: &[GonioSample]) -> Result<(), DataError> {
    let file = std::fs::File::create(path).map_err(|e| DataError::io(path, e))?;
    let mut w = std::io::BufWriter::new(file);
    write_gonio_csv_to(&mut w, samples).map_err(|e| DataError::io(path, e))?;
    w.flush().map_err(|e| DataError::io(path, e))
}

/// Write samples as goniometric CSV to any writer.
pub fn write_gonio_csv_to(writer: impl Write, samples: &[GonioSample]) -> std::io::Result<()> {
    let mut w = csv::Writer::from_writer(writer);
    let into_io = |e: csv::Error| std::io::Error::other(e.to_string());
    w.write_record(HEADER.iter().copied().chain(["channel", "kind"]))
        .map_err(into_io)?;
    for s in samples {
        w.write_record([
            s.theta_i_deg.to_string(),
            s.phi_i_deg.to_string(),
            s.theta_o_deg.to_string(),
            s.phi_o_deg.to_string(),
            s.value.to_string(),
            s.channel.clone().unwrap_or_default(),
            s.kind.as_str().to_string(),
        ])
        .map_err(into_io)?;
    }
    w.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Vec<GonioSample>, DataError> {
        parse_gonio_csv(text.as_bytes(), Path::new("m.csv"))
    }

    fn bad_field(err: DataError) -> (u64, String) {
        match err {
            DataError::BadField { line, field, .. } => (line, field),
            other => panic!("expected BadField, got {other:?}"),
        }
    }

    #[test]
    fn minimal_file_parses_with_default_kind() {
        let s = parse("theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,value\n0,0,10,180,0.5\n")
            .expect("valid");
        assert_eq!(s.len(), 1);
        assert_eq!(s[0].kind, SampleKind::Transmission);
        assert_eq!(s[0].value, 0.5);
        assert_eq!(s[0].channel, None);
    }

    #[test]
    fn columns_in_any_order_with_channel_and_kind() {
        let s = parse(
            "value, kind ,theta_o_deg,phi_o_deg,theta_i_deg,phi_i_deg,channel\n\
             1.5,reflection,20,0,30,90,Y\n",
        )
        .expect("valid");
        assert_eq!(s[0].theta_i_deg, 30.0);
        assert_eq!(s[0].phi_i_deg, 90.0);
        assert_eq!(s[0].kind, SampleKind::Reflection);
        assert_eq!(s[0].channel.as_deref(), Some("Y"));
    }

    #[test]
    fn nan_value_is_rejected_with_line_and_field() {
        let err =
            parse("theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,value\n0,0,0,0,1\n0,0,0,0,NaN\n")
                .expect_err("NaN");
        let msg = err.to_string();
        assert_eq!(bad_field(err), (3, "value".to_string()));
        assert!(
            msg.contains("m.csv") && msg.contains("line 3") && msg.contains("finite"),
            "{msg}"
        );
    }

    #[test]
    fn out_of_range_angles_are_rejected() {
        let h = "theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,value\n";
        let e = parse(&format!("{h}91,0,0,0,1\n")).expect_err("theta_i > 90");
        assert_eq!(bad_field(e), (2, "theta_i_deg".to_string()));
        let e = parse(&format!("{h}0,0,-1,0,1\n")).expect_err("theta_o < 0");
        assert_eq!(bad_field(e), (2, "theta_o_deg".to_string()));
        let e = parse(&format!("{h}0,0,0,400,1\n")).expect_err("phi_o > 360");
        assert_eq!(bad_field(e), (2, "phi_o_deg".to_string()));
        let e = parse(&format!("{h}0,inf,0,0,1\n")).expect_err("inf");
        assert_eq!(bad_field(e), (2, "phi_i_deg".to_string()));
    }

    #[test]
    fn not_a_number_and_bad_kind_are_rejected() {
        let h = "theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,value,kind\n";
        let e = parse(&format!("{h}0,0,0,0,abc,transmission\n")).expect_err("abc");
        assert!(e.to_string().contains("not a number"));
        let e = parse(&format!("{h}0,0,0,0,1,absorption\n")).expect_err("kind");
        assert_eq!(bad_field(e), (2, "kind".to_string()));
    }

    #[test]
    fn empty_inputs_are_rejected() {
        assert!(matches!(parse(""), Err(DataError::Empty { .. })));
        assert!(matches!(
            parse("theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,value\n"),
            Err(DataError::Empty { .. })
        ));
    }

    #[test]
    fn missing_column_is_named() {
        let e = parse("theta_i_deg,phi_i_deg,theta_o_deg,value\n0,0,0,1\n").expect_err("missing");
        assert!(
            matches!(
                e,
                DataError::MissingColumn {
                    column: "phi_o_deg",
                    ..
                }
            ),
            "{e:?}"
        );
    }

    #[test]
    fn ragged_row_names_its_line() {
        let e = parse("theta_i_deg,phi_i_deg,theta_o_deg,phi_o_deg,value\n0,0,0,0,1\n0,0,0\n")
            .expect_err("ragged");
        match e {
            DataError::Csv { line, .. } => assert_eq!(line, 3),
            other => panic!("expected Csv error, got {other:?}"),
        }
    }

    #[test]
    fn write_then_read_round_trips_exactly() {
        let samples = vec![
            GonioSample::transmission(12.5, 0.0, 33.3, 180.0, 0.123_456_789_012_345_6),
            GonioSample {
                channel: Some("Y".into()),
                kind: SampleKind::Reflection,
                ..GonioSample::transmission(60.0, 45.0, 0.0, -90.0, 1e-9)
            },
        ];
        let mut buf = Vec::new();
        write_gonio_csv_to(&mut buf, &samples).expect("write");
        let back = parse_gonio_csv(buf.as_slice(), Path::new("rt.csv")).expect("read");
        assert_eq!(back, samples);
    }

    #[test]
    fn straight_through_direction_is_minus_wi() {
        let s = GonioSample::transmission(35.0, 20.0, 35.0, 200.0, 1.0);
        assert!((s.wo() + s.wi()).length() < 1e-12);
        let r = GonioSample {
            kind: SampleKind::Reflection,
            ..s.clone()
        };
        // Mirror reflection: same z, opposite horizontal components.
        let (wi, wo) = (r.wi(), r.wo());
        assert!((wo - DVec3::new(-wi.x, -wi.y, wi.z)).length() < 1e-12);
    }

    proptest::proptest! {
        #[test]
        fn any_valid_row_round_trips(
            ti in 0.0f64..=90.0, pi in -360.0f64..=360.0,
            to in 0.0f64..=90.0, po in -360.0f64..=360.0,
            v in proptest::num::f64::NORMAL | proptest::num::f64::ZERO | proptest::num::f64::SUBNORMAL,
        ) {
            let s = vec![GonioSample::transmission(ti, pi, to, po, v)];
            let mut buf = Vec::new();
            write_gonio_csv_to(&mut buf, &s).expect("write");
            let back = parse_gonio_csv(buf.as_slice(), Path::new("p.csv")).expect("read");
            proptest::prop_assert_eq!(back, s);
        }

        #[test]
        fn arbitrary_text_never_panics(text in "[0-9a-z_,.\\n -]{0,200}") {
            let _ = parse(&text);
        }
    }
}
