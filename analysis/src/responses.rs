//! The responses CSV (docs/formats.md): one row per judgement, header required,
//! `participant,trial,first,second,word_pair,rating` + optional `session,response_ms,timestamp`.
//!
//! Sign convention: a rating r > 0 of the ordered pair (first, second) means the *first*
//! presented stimulus shows more of the word pair's positive pole.

use std::collections::HashMap;
use std::io::Read;
use std::path::Path;

use serde::Serialize;

use crate::error::AnalysisError;

/// A symmetric integer rating scale −`half_width` ..= +`half_width`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Scale {
    /// Largest rating; the smallest is its negative (2 for the five-point scale).
    pub half_width: i32,
}

impl Scale {
    /// The five-point scale −2..+2, the default of the bundled experiment.
    pub const FIVE_POINT: Scale = Scale { half_width: 2 };
    /// The seven-point scale −3..+3.
    pub const SEVEN_POINT: Scale = Scale { half_width: 3 };

    /// Number of points on the scale (5 for −2..+2).
    pub fn n_points(self) -> i32 {
        2 * self.half_width + 1
    }

    /// True when `rating` lies on the scale.
    pub fn contains(self, rating: i32) -> bool {
        rating.abs() <= self.half_width
    }
}

/// What to do when a participant judged the same ordered pair on the same word pair twice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DuplicatePolicy {
    /// Refuse the file, naming both lines (the default: a duplicate usually means a logging bug
    /// or two sessions merged by mistake).
    #[default]
    Error,
    /// Keep only the last judgement in file order (e.g. a resumed session that re-asked a trial);
    /// the dropped lines are listed in the notes.
    KeepLast,
    /// Keep every judgement; the analysis then falls back to least squares (the design is no
    /// longer balanced) and says so.
    KeepAll,
}

/// How to read a responses file.
#[derive(Debug, Clone, Default)]
pub struct ReadOptions {
    /// The declared scale. `None`: infer the smallest symmetric scale holding every rating, at
    /// least −2..+2, and say so in the notes.
    pub scale: Option<Scale>,
    /// Duplicate handling.
    pub duplicates: DuplicatePolicy,
}

/// One judgement, with participants, stimuli and word pairs as indices into [`Responses`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Judgement {
    /// Index into [`Responses::participants`].
    pub participant: u32,
    /// Index into [`Responses::stimuli`] of the first-presented stimulus.
    pub first: u32,
    /// Index into [`Responses::stimuli`] of the second-presented stimulus.
    pub second: u32,
    /// Index into [`Responses::word_pairs`].
    pub word_pair: u32,
    /// The rating on the symmetric scale (positive: `first` shows more of the positive pole).
    pub rating: i32,
}

/// A set of judgements, already validated (ids interned, ratings on the scale, no duplicates
/// unless the read options allowed them).
#[derive(Debug, Clone)]
pub struct Responses {
    /// Where the data came from (file name), for messages.
    pub source: String,
    /// Participant ids in order of first appearance.
    pub participants: Vec<String>,
    /// Stimulus ids in order of first appearance.
    pub stimuli: Vec<String>,
    /// Word-pair ids in order of first appearance.
    pub word_pairs: Vec<String>,
    /// The judgements in file order.
    pub judgements: Vec<Judgement>,
    /// The rating scale (declared or inferred).
    pub scale: Scale,
    /// Things the reader decided that a reader of the results should know.
    pub notes: Vec<String>,
}

/// Interns strings as dense u32 indices in order of first appearance.
#[derive(Debug, Default)]
pub(crate) struct Interner {
    pub(crate) names: Vec<String>,
    index: HashMap<String, u32>,
}

impl Interner {
    pub(crate) fn intern(&mut self, name: &str) -> u32 {
        if let Some(&i) = self.index.get(name) {
            return i;
        }
        let i = u32::try_from(self.names.len()).expect("fewer than 2^32 distinct ids");
        self.names.push(name.to_owned());
        self.index.insert(name.to_owned(), i);
        i
    }
}

impl Responses {
    /// Builds responses from in-memory judgements given as ids (for simulations and tests).
    /// Applies the same checks as the CSV reader; `line` in errors is the 1-based row index + 1.
    pub fn from_records<'a>(
        source: &str,
        records: impl IntoIterator<Item = (&'a str, &'a str, &'a str, &'a str, i32)>,
        options: &ReadOptions,
    ) -> Result<Responses, AnalysisError> {
        let mut builder = Builder::new(source);
        for (row, (participant, first, second, word_pair, rating)) in
            records.into_iter().enumerate()
        {
            builder.push(
                row as u64 + 2,
                participant,
                first,
                second,
                word_pair,
                rating,
            )?;
        }
        builder.finish(options)
    }

    /// Judgements of one word pair.
    pub fn of_word_pair(&self, word_pair: u32) -> impl Iterator<Item = &Judgement> {
        self.judgements
            .iter()
            .filter(move |j| j.word_pair == word_pair)
    }
}

struct Builder {
    source: String,
    participants: Interner,
    stimuli: Interner,
    word_pairs: Interner,
    judgements: Vec<Judgement>,
    lines: Vec<u64>,
}

impl Builder {
    fn new(source: &str) -> Self {
        Self {
            source: source.to_owned(),
            participants: Interner::default(),
            stimuli: Interner::default(),
            word_pairs: Interner::default(),
            judgements: Vec::new(),
            lines: Vec::new(),
        }
    }

    fn push(
        &mut self,
        line: u64,
        participant: &str,
        first: &str,
        second: &str,
        word_pair: &str,
        rating: i32,
    ) -> Result<(), AnalysisError> {
        for (field, value) in [
            ("participant", participant),
            ("first", first),
            ("second", second),
            ("word_pair", word_pair),
        ] {
            if value.is_empty() {
                return Err(AnalysisError::csv(&self.source, line, field, "empty"));
            }
        }
        if first == second {
            return Err(AnalysisError::csv(
                &self.source,
                line,
                "second",
                format!("a stimulus compared with itself (`{first}`)"),
            ));
        }
        let judgement = Judgement {
            participant: self.participants.intern(participant),
            first: self.stimuli.intern(first),
            second: self.stimuli.intern(second),
            word_pair: self.word_pairs.intern(word_pair),
            rating,
        };
        self.judgements.push(judgement);
        self.lines.push(line);
        Ok(())
    }

    fn finish(self, options: &ReadOptions) -> Result<Responses, AnalysisError> {
        let mut notes = Vec::new();
        let max_abs = self
            .judgements
            .iter()
            .map(|j| j.rating.abs())
            .max()
            .unwrap_or(0);
        let scale = match options.scale {
            Some(scale) => {
                if let Some((k, j)) = self
                    .judgements
                    .iter()
                    .enumerate()
                    .find(|(_, j)| !scale.contains(j.rating))
                {
                    return Err(AnalysisError::csv(
                        &self.source,
                        self.lines[k],
                        "rating",
                        format!(
                            "{} is outside the declared scale −{h}..+{h}",
                            j.rating,
                            h = scale.half_width
                        ),
                    ));
                }
                scale
            }
            None => {
                let scale = Scale {
                    half_width: max_abs.max(2),
                };
                notes.push(format!(
                    "no scale declared: inferred −{h}..+{h} ({} points) from the largest |rating|",
                    scale.n_points(),
                    h = scale.half_width
                ));
                scale
            }
        };

        // Duplicates: the same participant, word pair and ordered pair more than once.
        let mut seen: HashMap<(u32, u32, u32, u32), usize> = HashMap::new();
        let mut keep = vec![true; self.judgements.len()];
        let mut n_duplicates = 0usize;
        for (k, j) in self.judgements.iter().enumerate() {
            let key = (j.participant, j.word_pair, j.first, j.second);
            if let Some(&previous) = seen.get(&key) {
                n_duplicates += 1;
                match options.duplicates {
                    DuplicatePolicy::Error => {
                        return Err(AnalysisError::csv(
                            &self.source,
                            self.lines[k],
                            "first,second",
                            format!(
                                "duplicate judgement: participant `{}` already judged (`{}`, `{}`) \
                                 on `{}` at line {}",
                                self.participants.names[j.participant as usize],
                                self.stimuli.names[j.first as usize],
                                self.stimuli.names[j.second as usize],
                                self.word_pairs.names[j.word_pair as usize],
                                self.lines[previous]
                            ),
                        ));
                    }
                    DuplicatePolicy::KeepLast => keep[previous] = false,
                    DuplicatePolicy::KeepAll => {}
                }
            }
            seen.insert(key, k);
        }
        if n_duplicates > 0 {
            let dropped: Vec<String> = keep
                .iter()
                .zip(&self.lines)
                .filter(|(kept, _)| !**kept)
                .map(|(_, line)| line.to_string())
                .collect();
            notes.push(match options.duplicates {
                DuplicatePolicy::KeepLast => format!(
                    "{n_duplicates} duplicate judgement(s): kept the last of each; dropped lines {}",
                    dropped.join(", ")
                ),
                _ => format!(
                    "{n_duplicates} duplicate judgement(s) kept: the design is unbalanced and is \
                     analysed by least squares"
                ),
            });
        }
        let judgements = self
            .judgements
            .into_iter()
            .zip(keep)
            .filter(|(_, k)| *k)
            .map(|(j, _)| j)
            .collect();
        Ok(Responses {
            source: self.source,
            participants: self.participants.names,
            stimuli: self.stimuli.names,
            word_pairs: self.word_pairs.names,
            judgements,
            scale,
            notes,
        })
    }
}

const REQUIRED: [&str; 6] = [
    "participant",
    "trial",
    "first",
    "second",
    "word_pair",
    "rating",
];
const OPTIONAL: [&str; 3] = ["session", "response_ms", "timestamp"];

/// Reads a responses CSV file.
pub fn read_responses_csv(path: &Path, options: &ReadOptions) -> Result<Responses, AnalysisError> {
    let file = std::fs::File::open(path).map_err(|e| AnalysisError::io(path, e))?;
    parse_responses_csv(
        std::io::BufReader::new(file),
        &path.display().to_string(),
        options,
    )
}

/// How a spreadsheet wrote the file: the separator, and whether numbers use a decimal comma.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Dialect {
    delimiter: u8,
    decimal_comma: bool,
}

/// Read the file, drop a UTF-8 byte-order mark, refuse UTF-16 and find the separator from the
/// header: `,` (the format), or `;` (spreadsheets in locales with a decimal comma, whose numbers
/// may then be written `2,0`) or a tab, when the header splits into the known columns with it.
fn sniff(mut reader: impl Read, source: &str) -> Result<(Vec<u8>, Dialect), AnalysisError> {
    let mut bytes = Vec::new();
    reader
        .read_to_end(&mut bytes)
        .map_err(|e| AnalysisError::csv(source, 0, "file", e.to_string()))?;
    if bytes.starts_with(&[0xFF, 0xFE]) || bytes.starts_with(&[0xFE, 0xFF]) {
        return Err(AnalysisError::csv(
            source,
            1,
            "file",
            "the file is UTF-16 text; save it as \"CSV UTF-8\" (comma-separated)",
        ));
    }
    if bytes.starts_with(&[0xEF, 0xBB, 0xBF]) {
        bytes.drain(..3);
    }
    let first_line = bytes
        .split(|&b| b == b'\n')
        .find(|l| !l.iter().all(u8::is_ascii_whitespace))
        .unwrap_or(&[]);
    let names_participant = |delimiter: u8| {
        first_line.split(|&b| b == delimiter).any(|name| {
            let name = String::from_utf8_lossy(name);
            name.trim()
                .trim_matches('"')
                .eq_ignore_ascii_case("participant")
        })
    };
    let dialect = if !names_participant(b',') && names_participant(b';') {
        Dialect {
            delimiter: b';',
            decimal_comma: true,
        }
    } else if !names_participant(b',') && names_participant(b'\t') {
        Dialect {
            delimiter: b'\t',
            decimal_comma: false,
        }
    } else {
        Dialect {
            delimiter: b',',
            decimal_comma: false,
        }
    };
    Ok((bytes, dialect))
}

/// The message of a CSV error, with what to change for the errors spreadsheets cause.
fn csv_message(e: &csv::Error) -> String {
    match e.kind() {
        csv::ErrorKind::Utf8 { .. } => {
            format!("{e}; save the file as \"CSV UTF-8\" (it is in another encoding)")
        }
        csv::ErrorKind::UnequalLengths { .. } => format!(
            "{e}; every row needs as many fields as the header (quote a field that contains \
             the separator)"
        ),
        _ => e.to_string(),
    }
}

/// Parses a responses CSV from any reader; `source` names it in errors. Files as spreadsheets
/// write them are read too: a UTF-8 byte-order mark, CRLF line ends, quoted fields, `;` as the
/// separator with `,` as the decimal mark, a tab separator, blank lines, columns in any order,
/// header names in any case.
pub fn parse_responses_csv(
    reader: impl Read,
    source: &str,
    options: &ReadOptions,
) -> Result<Responses, AnalysisError> {
    let (bytes, dialect) = sniff(reader, source)?;
    let mut csv = csv::ReaderBuilder::new()
        .has_headers(true)
        .delimiter(dialect.delimiter)
        .trim(csv::Trim::All)
        .from_reader(bytes.as_slice());
    let headers = csv
        .headers()
        .map_err(|e| AnalysisError::csv(source, 1, "header", csv_message(&e)))?
        .clone();
    let mut column = HashMap::new();
    for (k, name) in headers.iter().enumerate() {
        let name = name.to_ascii_lowercase();
        let name = name.as_str();
        if column.insert(name.to_owned(), k).is_some() {
            return Err(AnalysisError::csv(
                source,
                1,
                name,
                "column appears twice in the header",
            ));
        }
        if !REQUIRED.contains(&name) && !OPTIONAL.contains(&name) {
            return Err(AnalysisError::csv(
                source,
                1,
                name,
                format!(
                    "unknown column (expected {} + optional {})",
                    REQUIRED.join(","),
                    OPTIONAL.join(",")
                ),
            ));
        }
    }
    for name in REQUIRED {
        if !column.contains_key(name) {
            return Err(AnalysisError::csv(
                source,
                1,
                name,
                format!(
                    "required column missing (the header must name {})",
                    REQUIRED.join(",")
                ),
            ));
        }
    }
    let col = |name: &str| column[name];
    let response_ms = column.get("response_ms").copied();

    let mut builder = Builder::new(source);
    let mut record = csv::StringRecord::new();
    loop {
        match csv.read_record(&mut record) {
            Ok(false) => break,
            Ok(true) => {}
            Err(e) => {
                let line = e.position().map_or(0, |p| p.line());
                return Err(AnalysisError::csv(source, line, "record", csv_message(&e)));
            }
        }
        let line = record.position().map_or(0, |p| p.line());
        let field = |name: &str| record.get(col(name)).unwrap_or("");
        let trial = field("trial");
        if trial.parse::<u64>().is_err() {
            return Err(AnalysisError::csv(
                source,
                line,
                "trial",
                format!("`{trial}` is not a non-negative integer"),
            ));
        }
        let rating_text = field("rating");
        let decimal = |text: &str| {
            if dialect.decimal_comma {
                text.replacen(',', ".", 1)
            } else {
                text.to_owned()
            }
        };
        let rating = parse_rating(&decimal(rating_text))
            .map_err(|message| AnalysisError::csv(source, line, "rating", message))?;
        if let Some(k) = response_ms {
            let text = decimal(record.get(k).unwrap_or(""));
            if !text.is_empty()
                && text
                    .parse::<f64>()
                    .map_or(true, |v| !v.is_finite() || v < 0.0)
            {
                return Err(AnalysisError::csv(
                    source,
                    line,
                    "response_ms",
                    format!("`{text}` is not a non-negative number of milliseconds"),
                ));
            }
        }
        builder.push(
            line,
            field("participant"),
            field("first"),
            field("second"),
            field("word_pair"),
            rating,
        )?;
    }
    if builder.judgements.is_empty() {
        return Err(AnalysisError::csv(
            source,
            0,
            "record",
            "no judgements in the file",
        ));
    }
    builder.finish(options)
}

fn parse_rating(text: &str) -> Result<i32, String> {
    if text.is_empty() {
        return Err("empty rating".to_owned());
    }
    // Accept "+2" (people write it) and "2.0" (spreadsheets write it) but not "1.5".
    let trimmed = text.strip_prefix('+').unwrap_or(text);
    if let Ok(v) = trimmed.parse::<i32>() {
        return Ok(v);
    }
    match trimmed.parse::<f64>() {
        Ok(v) if v.is_finite() && v.fract() == 0.0 && v.abs() < 1e6 => Ok(v as i32),
        Ok(v) if v.is_finite() => Err(format!("`{text}` is not an integer rating")),
        _ => Err(format!("`{text}` is not a number")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str, options: &ReadOptions) -> Result<Responses, AnalysisError> {
        parse_responses_csv(text.as_bytes(), "r.csv", options)
    }

    const HEADER: &str = "participant,trial,first,second,word_pair,rating\n";

    #[test]
    fn reads_required_and_optional_columns() {
        let text = "participant,trial,first,second,word_pair,rating,session,response_ms,timestamp\n\
                    p1,1,A,B,stiff,+2,s1,812,2026-01-01T00:00:00Z\n\
                    p1,2,B,A,stiff,-1,s1,,\n";
        let r = parse(text, &ReadOptions::default()).expect("valid file");
        assert_eq!(r.judgements.len(), 2);
        assert_eq!(r.stimuli, ["A", "B"]);
        assert_eq!(r.judgements[0].rating, 2);
        assert_eq!(r.judgements[1].rating, -1);
        assert_eq!(r.judgements[1].first, 1);
        assert_eq!(r.scale, Scale::FIVE_POINT);
    }

    #[test]
    fn non_numeric_rating_names_file_line_and_field() {
        let text = format!("{HEADER}p1,1,A,B,stiff,1\np1,2,B,A,stiff,much\n");
        let err = parse(&text, &ReadOptions::default()).expect_err("bad rating");
        assert_eq!(
            err.to_string(),
            "r.csv:3: field `rating`: `much` is not a number"
        );
        let text = format!("{HEADER}p1,1,A,B,stiff,1.5\n");
        let err = parse(&text, &ReadOptions::default()).expect_err("fractional rating");
        assert!(
            err.to_string()
                .contains("r.csv:2: field `rating`: `1.5` is not an integer")
        );
    }

    #[test]
    fn rating_outside_declared_scale_is_an_error() {
        let text = format!("{HEADER}p1,1,A,B,stiff,1\np1,2,B,A,stiff,3\n");
        let options = ReadOptions {
            scale: Some(Scale::FIVE_POINT),
            ..Default::default()
        };
        let err = parse(&text, &options).expect_err("3 on a five-point scale");
        assert!(
            err.to_string()
                .starts_with("r.csv:3: field `rating`: 3 is outside"),
            "{err}"
        );
        // Without a declared scale a seven-point file reads as is, and says what it inferred.
        let r = parse(&text, &ReadOptions::default()).expect("inferred scale");
        assert_eq!(r.scale, Scale::SEVEN_POINT);
        assert!(r.notes[0].contains("inferred −3..+3"));
    }

    #[test]
    fn missing_header_column_is_an_error() {
        let err = parse(
            "participant,trial,first,second,rating\np,1,A,B,1\n",
            &ReadOptions::default(),
        )
        .expect_err("no word_pair");
        assert!(
            err.to_string()
                .starts_with("r.csv:1: field `word_pair`: required column")
        );
        let err = parse("p1,1,A,B,stiff,1\n", &ReadOptions::default()).expect_err("no header");
        assert!(err.to_string().contains("r.csv:1"), "{err}");
    }

    #[test]
    fn duplicates_follow_the_policy() {
        let text = format!("{HEADER}p1,1,A,B,stiff,1\np1,2,B,A,stiff,1\np1,3,A,B,stiff,-2\n");
        let err = parse(&text, &ReadOptions::default()).expect_err("duplicate");
        assert!(
            err.to_string()
                .starts_with("r.csv:4: field `first,second`: duplicate"),
            "{err}"
        );
        assert!(err.to_string().contains("at line 2"));
        let last = ReadOptions {
            duplicates: DuplicatePolicy::KeepLast,
            ..Default::default()
        };
        let r = parse(&text, &last).expect("keep last");
        assert_eq!(r.judgements.len(), 2);
        assert_eq!(r.judgements[1].rating, -2);
        assert!(r.notes.iter().any(|n| n.contains("dropped lines 2")));
        let all = ReadOptions {
            duplicates: DuplicatePolicy::KeepAll,
            ..Default::default()
        };
        assert_eq!(parse(&text, &all).expect("keep all").judgements.len(), 3);
    }

    #[test]
    fn self_comparison_and_bad_trial_are_errors() {
        let err = parse(
            &format!("{HEADER}p1,1,A,A,stiff,1\n"),
            &ReadOptions::default(),
        )
        .expect_err("A vs A");
        assert!(
            err.to_string().starts_with("r.csv:2: field `second`"),
            "{err}"
        );
        let err = parse(
            &format!("{HEADER}p1,x,A,B,stiff,1\n"),
            &ReadOptions::default(),
        )
        .expect_err("trial x");
        assert!(
            err.to_string().starts_with("r.csv:2: field `trial`"),
            "{err}"
        );
    }
}
