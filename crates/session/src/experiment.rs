//! Experiment files: `experiment.toml` plus `fabrics/<id>.toml`, parsed into an [`Experiment`]
//! that is valid by construction (parse, don't validate). Every error names the file, the line
//! and the field.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use toml::Spanned;

use crate::error::ExperimentError;
use crate::fabric::Fabric;
use crate::online::OnlineSettings;
use crate::source::{DirSource, Source, from_toml, invalid_at, invalid_field};

/// The file name of an experiment inside its folder.
pub const EXPERIMENT_FILE: &str = "experiment.toml";

/// Which of Scheffé's paired-comparison methods the experiment follows: the analysis crate's
/// definition, so an experiment and its analysis can never disagree on the list.
pub use lacelab_analysis::Method;

/// Bend or shear of a stimulus.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mechanics {
    /// Not given: the fabric's own KES value (for bend the warp/weft mean).
    Fabric,
    /// Given in KES units (B in gf·cm²/cm, G in gf/(cm·deg)).
    Kes(f64),
    /// To be predicted from the fabric's optics by the optic→motion model (`"model"`).
    FromModel,
}

/// One curtain animation.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stimulus {
    /// Stimulus id, written in the `first`/`second` columns of the responses CSV.
    pub id: String,
    /// Fabric id (`fabrics/<id>.toml`).
    pub fabric: String,
    pub bend: Mechanics,
    pub shear: Mechanics,
    /// Seed of the animation (wind, initial perturbation).
    pub seed: u64,
    /// Cloth scene file relative to the experiment folder, if the stimulus names one.
    pub scene: Option<String>,
}

/// A word pair (semantic-differential item): two adjectives, one of them the positive pole.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct WordPair {
    /// Id written in the `word_pair` column.
    pub id: String,
    /// The adjective a positive rating points to (for the first-presented stimulus).
    pub positive: String,
    /// The other adjective.
    pub negative: String,
}

/// The rating scale: `points` integers symmetric around 0 (−2..+2 for five points), or a
/// two-alternative forced choice (`points = 2`) stored as −1 (the second-presented stimulus
/// shows more of the positive pole) or +1 (the first does), with no 0.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Scale {
    points: u32,
    labels: Vec<String>,
}

impl Scale {
    pub fn points(&self) -> u32 {
        self.points
    }

    /// Whether the scale is a two-alternative forced choice (two points, ratings ±1, no 0).
    pub fn is_forced_choice(&self) -> bool {
        self.points == 2
    }

    /// Largest rating: `(points − 1) / 2` on a scale with a midpoint, 1 for a forced choice;
    /// ratings run from `−max()` to `max()` (skipping 0 for a forced choice).
    pub fn max(&self) -> i32 {
        if self.is_forced_choice() {
            1
        } else {
            (self.points as i32 - 1) / 2
        }
    }

    /// Whether `rating` is on the scale.
    pub fn contains(&self, rating: i32) -> bool {
        rating.abs() <= self.max() && !(self.is_forced_choice() && rating == 0)
    }

    /// The ratings on the scale, most negative first (one per label).
    pub fn ratings(&self) -> Vec<i32> {
        (-self.max()..=self.max())
            .filter(|&r| self.contains(r))
            .collect()
    }

    /// The ratings in words for messages: "−2..2", or "−1 or 1" for a forced choice.
    pub fn describe(&self) -> String {
        if self.is_forced_choice() {
            "−1 or 1".to_owned()
        } else {
            format!("−{m}..{m}", m = self.max())
        }
    }

    /// Labels from the most negative to the most positive rating.
    pub fn labels(&self) -> &[String] {
        &self.labels
    }
}

/// How the two animations of a trial are shown.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Presentation {
    /// Both animations at once, first on the left (otherwise one after the other).
    pub side_by_side: bool,
    /// Length of one animation loop, seconds.
    pub loop_s: f64,
    /// Both animations start together and loop in step.
    pub synchronised: bool,
    /// How many times a participant may replay a trial (0 = none).
    pub replays: u32,
    /// Optional keys, defaults and checks in `presentation.rs` (left out of the serialized
    /// form when absent, so experiments without them keep their hash).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub isi_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_during: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_dropped: Option<f64>,
}

/// A parsed, valid experiment.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Experiment {
    id: String,
    title: String,
    instructions: String,
    consent: String,
    /// Font file for the texts (path as written: relative to the experiment folder or absolute).
    /// Left out of the serialized form when absent, so experiments without it keep their hash.
    #[serde(skip_serializing_if = "Option::is_none")]
    font: Option<String>,
    method: Method,
    pairs_per_judge: u32,
    seed: u64,
    break_every: Option<u32>,
    scale: Scale,
    presentation: Presentation,
    stimuli: Vec<Stimulus>,
    word_pairs: Vec<WordPair>,
    /// Practice trials as (first, second) stimulus indices; not logged, not analysed.
    practice: Vec<(usize, usize)>,
    fabrics: BTreeMap<String, Fabric>,
    /// `[online]`: how `lacelab serve` runs it. Not part of the hash (see `online.rs`).
    #[serde(skip)]
    online: OnlineSettings,
    #[serde(skip)]
    hash: String,
}

impl Experiment {
    /// Load `DIR/experiment.toml` and the fabrics it references from `DIR/fabrics/`.
    pub fn load_dir(dir: &Path) -> Result<Experiment, ExperimentError> {
        load(&DirSource(dir))
    }

    pub fn id(&self) -> &str {
        &self.id
    }
    pub fn title(&self) -> &str {
        &self.title
    }
    pub fn instructions(&self) -> &str {
        &self.instructions
    }
    pub fn consent(&self) -> &str {
        &self.consent
    }
    /// `[text] font`: a font file for the participant-facing texts (scripts the default fonts
    /// lack, e.g. Japanese), as written — relative to the experiment folder or absolute.
    pub fn font(&self) -> Option<&str> {
        self.font.as_deref()
    }
    /// Every text the participant reads, as (where it comes from, text): the title, the
    /// instructions and consent, the scale labels and the adjectives of the word pairs. The
    /// font check looks for characters no font draws in these.
    pub fn participant_texts(&self) -> Vec<(String, &str)> {
        let mut texts = vec![
            ("title".to_owned(), self.title.as_str()),
            ("text.instructions".to_owned(), self.instructions.as_str()),
            ("text.consent".to_owned(), self.consent.as_str()),
        ];
        for (i, label) in self.scale.labels.iter().enumerate() {
            texts.push((format!("scale.labels[{i}]"), label.as_str()));
        }
        for (i, wp) in self.word_pairs.iter().enumerate() {
            texts.push((format!("word_pairs[{i}].positive"), wp.positive.as_str()));
            texts.push((format!("word_pairs[{i}].negative"), wp.negative.as_str()));
        }
        texts
    }
    pub fn method(&self) -> Method {
        self.method
    }
    /// Pairs each judge sees in the original and Haga designs (1 = Scheffé's one each).
    pub fn pairs_per_judge(&self) -> u32 {
        self.pairs_per_judge
    }
    /// Randomisation seed of the schedules.
    pub fn seed(&self) -> u64 {
        self.seed
    }
    /// A break is offered before every trial whose 0-based index is a positive multiple of this.
    pub fn break_every(&self) -> Option<u32> {
        self.break_every
    }
    pub fn scale(&self) -> &Scale {
        &self.scale
    }
    pub fn presentation(&self) -> &Presentation {
        &self.presentation
    }
    pub fn stimuli(&self) -> &[Stimulus] {
        &self.stimuli
    }
    pub fn word_pairs(&self) -> &[WordPair] {
        &self.word_pairs
    }
    pub fn practice(&self) -> &[(usize, usize)] {
        &self.practice
    }
    /// The fabric a stimulus references (always defined: checked at load).
    pub fn fabric(&self, id: &str) -> Option<&Fabric> {
        self.fabrics.get(id)
    }
    /// All fabrics, by id.
    pub fn fabrics(&self) -> &BTreeMap<String, Fabric> {
        &self.fabrics
    }
    /// The `[online]` table (defaults when absent); not part of [`Experiment::hash`].
    pub fn online(&self) -> &OnlineSettings {
        &self.online
    }

    /// Stable hash of the experiment's content (`sha256:<hex>` over a canonical JSON form, so
    /// comments, key order and formatting in the TOML files do not change it; any value does).
    pub fn hash(&self) -> &str {
        &self.hash
    }

    /// Bend B (gf·cm²/cm) and shear G (gf/(cm·deg)) of stimulus `i`; `None` for a value that
    /// comes from the optic→motion model.
    pub fn stimulus_kes(&self, i: usize) -> (Option<f64>, Option<f64>) {
        let s = &self.stimuli[i];
        let kes = &self.fabrics[&s.fabric].kes;
        let resolve = |m: Mechanics, own: f64| match m {
            Mechanics::Fabric => Some(own),
            Mechanics::Kes(v) => Some(v),
            Mechanics::FromModel => None,
        };
        (
            resolve(s.bend, 0.5 * (kes.bend_warp + kes.bend_weft)),
            resolve(s.shear, kes.shear),
        )
    }

    /// Index of the stimulus with this id.
    pub fn stimulus_index(&self, id: &str) -> Option<usize> {
        self.stimuli.iter().position(|s| s.id == id)
    }

    fn compute_hash(&self) -> String {
        #[derive(Serialize)]
        struct Canonical<'a> {
            format: &'static str,
            experiment: &'a Experiment,
        }
        let canonical = serde_json::to_vec(&Canonical {
            format: "lacelab-experiment-v1",
            experiment: self,
        })
        .expect("an Experiment of plain data serializes to JSON");
        let digest = Sha256::digest(&canonical);
        let hex: String = digest.iter().map(|b| format!("{b:02x}")).collect();
        format!("sha256:{hex}")
    }
}

// ---------------------------------------------------------------------------------------------
// Raw file shapes (what serde sees), turned into the types above by `load`.

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawExperiment {
    id: Spanned<String>,
    title: String,
    method: Spanned<Method>,
    seed: u64,
    #[serde(default)]
    pairs_per_judge: Option<Spanned<u32>>,
    #[serde(default)]
    break_every: Option<Spanned<u32>>,
    #[serde(default)]
    practice: Vec<Spanned<Vec<Spanned<String>>>>,
    text: RawText,
    scale: RawScale,
    presentation: Spanned<Presentation>,
    stimuli: Spanned<Vec<RawStimulus>>,
    word_pairs: Spanned<Vec<RawWordPair>>,
    #[serde(default)]
    online: Option<Spanned<OnlineSettings>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawText {
    instructions: Spanned<String>,
    consent: Spanned<String>,
    /// A TTF/OTF/TTC file for the texts, relative to the experiment folder (or absolute).
    #[serde(default)]
    font: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScale {
    points: Spanned<u32>,
    labels: Spanned<Vec<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStimulus {
    id: Spanned<String>,
    fabric: Spanned<String>,
    #[serde(default)]
    bend: Option<Spanned<toml::Value>>,
    #[serde(default)]
    shear: Option<Spanned<toml::Value>>,
    seed: u64,
    #[serde(default)]
    scene: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWordPair {
    id: Spanned<String>,
    adjectives: Spanned<Vec<String>>,
    positive: Spanned<String>,
}

/// Ids go into file names and CSV cells unquoted: keep them to a safe alphabet.
fn id_problem(id: &str) -> Option<&'static str> {
    if id.is_empty() {
        Some("must not be empty")
    } else if id.len() > 64 {
        Some("must be at most 64 characters")
    } else if !id
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
    {
        Some("may hold only letters, digits, `-` and `_`")
    } else {
        None
    }
}

pub(crate) fn load(source: &dyn Source) -> Result<Experiment, ExperimentError> {
    let file = source.display(EXPERIMENT_FILE);
    let text = source
        .read(EXPERIMENT_FILE)?
        .ok_or_else(|| ExperimentError::Io {
            file: file.clone(),
            source: std::io::Error::new(std::io::ErrorKind::NotFound, "no experiment.toml"),
        })?;
    let raw: RawExperiment = toml::from_str(&text).map_err(|e| from_toml(&file, &text, &e))?;
    let f = &file;
    let t = text.as_str();
    let bad = |span: std::ops::Range<usize>, msg: String| invalid_at(f, t, span.start, msg);

    let check_id = |id: &Spanned<String>, what: &str| match id_problem(id.get_ref()) {
        Some(problem) => Err(bad(
            id.span(),
            format!("{what} `{}` {problem}", id.get_ref()),
        )),
        None => Ok(()),
    };
    check_id(&raw.id, "experiment id")?;

    let method = *raw.method.get_ref();
    let scale = parse_scale(&raw.scale, method, f, t)?;

    let pairs_per_judge = match &raw.pairs_per_judge {
        None => 1,
        Some(k) if !method.distributes_pairs() => {
            return Err(bad(
                k.span(),
                format!(
                    "pairs_per_judge applies only to the original and Haga methods, not `{method}` \
                     (whose participants judge every pair)"
                ),
            ));
        }
        Some(k) if *k.get_ref() == 0 => {
            return Err(bad(
                k.span(),
                "pairs_per_judge must be at least 1".to_owned(),
            ));
        }
        Some(k) => *k.get_ref(),
    };
    let break_every = match &raw.break_every {
        Some(n) if *n.get_ref() == 0 => {
            return Err(bad(
                n.span(),
                "break_every must be at least 1 (or left out)".to_owned(),
            ));
        }
        other => other.as_ref().map(|n| *n.get_ref()),
    };

    let presentation = *raw.presentation.get_ref();
    if !(presentation.loop_s.is_finite() && presentation.loop_s > 0.0) {
        let offset = t[raw.presentation.span()]
            .find("loop_s")
            .map_or(raw.presentation.span().start, |i| {
                raw.presentation.span().start + i
            });
        return Err(invalid_field(
            f,
            t,
            offset,
            "presentation.loop_s",
            format!(
                "{} must be a positive number of seconds",
                presentation.loop_s
            ),
        ));
    }

    crate::presentation::check_presentation(&presentation, f, t, raw.presentation.span())?;

    let online = match &raw.online {
        None => OnlineSettings::default(),
        Some(table) => {
            if let Some((key, message)) = table.get_ref().problem() {
                // The line of the key: after its `[online.SECTION]` header when there is one.
                let (section, leaf) = key.split_once('.').unwrap_or(("", key));
                let from = t
                    .find(&format!("[online.{section}]"))
                    .unwrap_or(table.span().start);
                let offset = t[from..].find(leaf).map_or(from, |i| from + i);
                return Err(invalid_field(
                    f,
                    t,
                    offset,
                    format!("online.{key}"),
                    message,
                ));
            }
            table.get_ref().clone()
        }
    };

    for (field, value) in [
        ("text.instructions", &raw.text.instructions),
        ("text.consent", &raw.text.consent),
    ] {
        if value.get_ref().trim().is_empty() {
            return Err(invalid_field(
                f,
                t,
                value.span().start,
                field,
                "must not be empty",
            ));
        }
    }
    if let Some(font) = &raw.text.font
        && font.get_ref().trim().is_empty()
    {
        return Err(invalid_field(
            f,
            t,
            font.span().start,
            "text.font",
            "must name a font file (or be left out)",
        ));
    }

    // Stimuli.
    if raw.stimuli.get_ref().len() < 2 {
        return Err(bad(
            raw.stimuli.span(),
            format!(
                "a paired comparison needs at least 2 stimuli, found {}",
                raw.stimuli.get_ref().len()
            ),
        ));
    }
    let mut stimuli: Vec<Stimulus> = Vec::new();
    let mut fabric_spans: Vec<(String, std::ops::Range<usize>)> = Vec::new();
    for (k, rs) in raw.stimuli.get_ref().iter().enumerate() {
        check_id(&rs.id, "stimulus id")?;
        if stimuli.iter().any(|s| s.id == *rs.id.get_ref()) {
            return Err(bad(
                rs.id.span(),
                format!("stimulus id `{}` is defined twice", rs.id.get_ref()),
            ));
        }
        check_id(&rs.fabric, "fabric id")?;
        let bend = parse_mechanics(
            rs.bend.as_ref(),
            &format!("stimuli[{k}].bend"),
            "gf·cm²/cm",
            f,
            t,
        )?;
        let shear = parse_mechanics(
            rs.shear.as_ref(),
            &format!("stimuli[{k}].shear"),
            "gf/(cm·deg)",
            f,
            t,
        )?;
        let scene = match &rs.scene {
            None => None,
            Some(scene) => {
                let rel = scene.get_ref();
                if Path::new(rel).is_absolute() || rel.split('/').any(|c| c == "..") {
                    return Err(bad(
                        scene.span(),
                        format!("scene `{rel}` must be a path inside the experiment folder"),
                    ));
                }
                if source.exists(rel) == Some(false) {
                    return Err(bad(
                        scene.span(),
                        format!("scene file `{rel}` does not exist in the experiment folder"),
                    ));
                }
                Some(rel.clone())
            }
        };
        if !fabric_spans.iter().any(|(id, _)| id == rs.fabric.get_ref()) {
            fabric_spans.push((rs.fabric.get_ref().clone(), rs.fabric.span()));
        }
        stimuli.push(Stimulus {
            id: rs.id.get_ref().clone(),
            fabric: rs.fabric.get_ref().clone(),
            bend,
            shear,
            seed: rs.seed,
            scene,
        });
    }

    // Word pairs.
    if raw.word_pairs.get_ref().is_empty() {
        return Err(bad(
            raw.word_pairs.span(),
            "at least one word pair is needed".to_owned(),
        ));
    }
    let mut word_pairs: Vec<WordPair> = Vec::new();
    for rw in raw.word_pairs.get_ref() {
        check_id(&rw.id, "word pair id")?;
        if word_pairs.iter().any(|w| w.id == *rw.id.get_ref()) {
            return Err(bad(
                rw.id.span(),
                format!("word pair id `{}` is defined twice", rw.id.get_ref()),
            ));
        }
        let adjectives = rw.adjectives.get_ref();
        if adjectives.len() != 2
            || adjectives[0] == adjectives[1]
            || adjectives.iter().any(|a| a.trim().is_empty())
        {
            return Err(bad(
                rw.adjectives.span(),
                format!("adjectives must be two different words, found {adjectives:?}"),
            ));
        }
        let positive = rw.positive.get_ref();
        let negative = if *positive == adjectives[0] {
            &adjectives[1]
        } else if *positive == adjectives[1] {
            &adjectives[0]
        } else {
            return Err(bad(
                rw.positive.span(),
                format!("positive pole `{positive}` is not one of the adjectives {adjectives:?}"),
            ));
        };
        word_pairs.push(WordPair {
            id: rw.id.get_ref().clone(),
            positive: positive.clone(),
            negative: negative.clone(),
        });
    }

    // Practice trials reference stimuli by id.
    let mut practice = Vec::new();
    for pair in &raw.practice {
        let ids = pair.get_ref();
        if ids.len() != 2 {
            return Err(bad(
                pair.span(),
                format!("a practice trial is two stimulus ids, found {}", ids.len()),
            ));
        }
        let mut idx = [0; 2];
        for (slot, id) in idx.iter_mut().zip(ids) {
            *slot = stimuli
                .iter()
                .position(|s| s.id == *id.get_ref())
                .ok_or_else(|| {
                    bad(
                        id.span(),
                        format!("stimulus `{}` is referenced but not defined", id.get_ref()),
                    )
                })?;
        }
        if idx[0] == idx[1] {
            return Err(bad(
                pair.span(),
                "a practice trial compares two different stimuli".to_owned(),
            ));
        }
        practice.push((idx[0], idx[1]));
    }

    // Fabrics: every `fabrics/*.toml` is parsed (an unused fabric is still checked); each one a
    // stimulus references must be among them.
    let mut fabrics = BTreeMap::new();
    for rel in source.list_toml("fabrics")? {
        let id = rel
            .trim_start_matches("fabrics/")
            .trim_end_matches(".toml")
            .to_owned();
        let display = source.display(&rel);
        if let Some(problem) = id_problem(&id) {
            return Err(ExperimentError::Invalid {
                file: display,
                line: 1,
                field: "(file name)".to_owned(),
                message: format!("fabric id `{id}` (the file name) {problem}"),
            });
        }
        let fabric_text = source.read(&rel)?.unwrap_or_default();
        fabrics.insert(id, Fabric::parse(&display, &fabric_text)?);
    }
    for (id, span) in fabric_spans {
        if !fabrics.contains_key(&id) {
            return Err(bad(
                span,
                format!("fabric `{id}` is referenced but not defined (no file fabrics/{id}.toml)"),
            ));
        }
    }

    if method.distributes_pairs() {
        let t_count = stimuli.len() as u64;
        let n_pairs = match method {
            Method::Original => t_count * (t_count - 1),
            _ => t_count * (t_count - 1) / 2,
        };
        if u64::from(pairs_per_judge) > n_pairs {
            let span = raw.pairs_per_judge.as_ref().map_or(0..0, Spanned::span);
            return Err(bad(
                span,
                format!(
                    "pairs_per_judge = {pairs_per_judge} exceeds the {n_pairs} pairs of the `{method}` design"
                ),
            ));
        }
    }

    let mut experiment = Experiment {
        id: raw.id.into_inner(),
        title: raw.title,
        instructions: raw.text.instructions.into_inner(),
        consent: raw.text.consent.into_inner(),
        font: raw.text.font.map(Spanned::into_inner),
        method,
        pairs_per_judge,
        seed: raw.seed,
        break_every,
        scale,
        presentation,
        stimuli,
        word_pairs,
        practice,
        fabrics,
        online,
        hash: String::new(),
    };
    experiment.hash = experiment.compute_hash();
    Ok(experiment)
}

fn parse_scale(
    raw: &RawScale,
    method: Method,
    f: &Path,
    t: &str,
) -> Result<Scale, ExperimentError> {
    let points = *raw.points.get_ref();
    // Two points is a forced choice: the method still deals out the pairs, but the ratings have
    // no midpoint and are analysed by the preference models (Thurstone, Bradley–Terry).
    if points != 2 && method.needs_midpoint() && points.is_multiple_of(2) {
        return Err(invalid_at(
            f,
            t,
            raw.points.span().start,
            format!(
                "{points} points has no midpoint, but method `{method}` needs one (rating 0 = no \
                 difference): use an odd number such as 5 or 7"
            ),
        ));
    }
    if !(2..=11).contains(&points) {
        return Err(invalid_at(
            f,
            t,
            raw.points.span().start,
            format!("{points} points: use 2 (a forced choice) or an odd number from 3 to 11"),
        ));
    }
    let labels = raw.labels.get_ref();
    if labels.len() != points as usize {
        return Err(invalid_at(
            f,
            t,
            raw.labels.span().start,
            format!(
                "{} labels for a {points}-point scale: give one per point, most negative first",
                labels.len()
            ),
        ));
    }
    Ok(Scale {
        points,
        labels: labels.clone(),
    })
}

fn parse_mechanics(
    value: Option<&Spanned<toml::Value>>,
    field: &str,
    unit: &str,
    f: &Path,
    t: &str,
) -> Result<Mechanics, ExperimentError> {
    let Some(value) = value else {
        return Ok(Mechanics::Fabric);
    };
    let number = match value.get_ref() {
        toml::Value::Float(x) => Some(*x),
        toml::Value::Integer(n) => Some(*n as f64),
        toml::Value::String(s) if s == "model" => return Ok(Mechanics::FromModel),
        _ => None,
    };
    match number {
        Some(x) if x.is_finite() && x > 0.0 => Ok(Mechanics::Kes(x)),
        Some(x) => Err(invalid_field(
            f,
            t,
            value.span().start,
            field,
            format!("{x} must be a positive value in {unit}"),
        )),
        None => Err(invalid_field(
            f,
            t,
            value.span().start,
            field,
            format!(
                "expected a number in {unit} or \"model\" (from the optic→motion model), found {}",
                value.get_ref()
            ),
        )),
    }
}

/// The bundled experiment with `experiment.toml` edited by `edit` (tests only).
#[cfg(test)]
pub(crate) fn load_edited(edit: impl Fn(&str) -> String) -> Result<Experiment, ExperimentError> {
    use crate::source::EmbeddedSource;
    let text = edit(crate::bundled::EXPERIMENT_TOML);
    let leaked: &'static str = Box::leak(text.into_boxed_str());
    let mut files: Vec<(&'static str, &'static str)> = vec![(EXPERIMENT_FILE, leaked)];
    files.extend(crate::bundled::FABRICS.iter().map(|(p, t)| (*p, *t)));
    let files: &'static [(&'static str, &'static str)] = Box::leak(files.into_boxed_slice());
    load(&EmbeddedSource {
        name: "test",
        files,
    })
}

/// The bundled experiment's scale turned into a two-point forced choice (for tests).
#[cfg(test)]
pub(crate) fn forced_choice(text: &str) -> String {
    let start = text.find("[scale]").expect("[scale] section");
    let end = start
        + text[start..]
            .find("[presentation]")
            .expect("[presentation] section");
    format!(
        "{}[scale]\npoints = 2\nlabels = [\"right more\", \"left more\"]\n\n{}",
        &text[..start],
        &text[end..]
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bundled;

    fn load_edited(edit: impl Fn(&str) -> String) -> (String, Result<Experiment, ExperimentError>) {
        (edit(bundled::EXPERIMENT_TOML), super::load_edited(edit))
    }

    fn invalid(result: Result<Experiment, ExperimentError>) -> (usize, String, String) {
        match result {
            Err(ExperimentError::Invalid {
                line,
                field,
                message,
                ..
            }) => (line, field, message),
            other => panic!("expected Invalid, got {other:?}"),
        }
    }

    fn line_containing(text: &str, needle: &str) -> usize {
        text.lines()
            .position(|l| l.contains(needle))
            .expect("needle in text")
            + 1
    }

    #[test]
    fn online_table_is_read_checked_and_left_out_of_the_hash() {
        let base = bundled::lace_curtain();
        assert_eq!(base.online(), &OnlineSettings::default());
        let online = "\n[online.participants]\nid_parameters = [\"PROLIFIC_PID\"]\n\
                      judge_numbers = \"enrolment\"\n\
                      [online.resume]\nreturning = \"restart\"\nwithin_hours = 2\n\
                      [online.completion]\ncode = \"X1\"\n\
                      redirect = \"https://example.org/done?cc=X1\"\n";
        let (_, r) = load_edited(|t| format!("{t}{online}"));
        let e = r.expect("valid [online]");
        assert_eq!(e.online().resume.returning, crate::Returning::Restart);
        assert_eq!(e.online().resume.within_hours, 2.0);
        assert_eq!(e.online().participants.id_parameters, ["PROLIFIC_PID"]);
        assert_eq!(
            e.online().participants.judge_numbers,
            crate::JudgeNumbers::Enrolment
        );
        assert_eq!(
            base.online().participants.judge_numbers,
            crate::JudgeNumbers::TrailingDigits
        );
        assert_eq!(e.online().completion.code.as_deref(), Some("X1"));
        // Choosing a recruitment service or resume window keeps the experiment's identity.
        assert_eq!(e.hash(), base.hash());

        let (text, r) = load_edited(|t| format!("{t}\n[online.resume]\n\nreturnin = \"resume\"\n"));
        let (line, field, message) = invalid(r);
        assert_eq!(line, line_containing(&text, "returnin"));
        assert_eq!(field, "online.resume.returnin");
        assert!(message.contains("returnin"), "{message}");

        let (text, r) = load_edited(|t| format!("{t}\n[online.resume]\nwithin_hours = -1\n"));
        let (line, field, _) = invalid(r);
        assert_eq!(
            (line, field.as_str()),
            (
                line_containing(&text, "within_hours"),
                "online.resume.within_hours"
            )
        );

        let (text, r) =
            load_edited(|t| format!("{t}\n[online.completion]\nredirect = \"javascript:x\"\n"));
        let (line, field, _) = invalid(r);
        assert_eq!(
            (line, field.as_str()),
            (
                line_containing(&text, "redirect"),
                "online.completion.redirect"
            )
        );

        let (text, r) =
            load_edited(|t| format!("{t}\n[online.participants]\njudge_numbers = \"digits\"\n"));
        let (line, field, message) = invalid(r);
        assert_eq!(line, line_containing(&text, "\"digits\""));
        assert_eq!(field, "online.participants.judge_numbers");
        assert!(message.contains("enrolment"), "{message}");

        let (text, r) = load_edited(|t| format!("{t}\n[online.resume]\nreturning = \"maybe\"\n"));
        let (line, _, message) = invalid(r);
        assert_eq!(line, line_containing(&text, "maybe"));
        assert!(message.contains("restart"), "{message}");
    }

    #[test]
    fn bundled_experiment_is_the_papers() {
        let e = bundled::lace_curtain();
        assert_eq!(e.stimuli().len(), 8);
        assert_eq!(e.word_pairs().len(), 10);
        assert_eq!(e.scale().points(), 5);
        assert_eq!(e.scale().max(), 2);
        for pole in ["pliable", "heavy"] {
            assert!(e.word_pairs().iter().any(|w| w.positive == pole), "{pole}");
        }
        assert_eq!(e.fabrics().len(), 3);
    }

    #[test]
    fn unknown_key_names_line_and_field() {
        let (text, r) = load_edited(|s| s.replace("[scale]\n", "[scale]\ncolour = \"red\"\n"));
        let (line, field, message) = invalid(r);
        assert_eq!(line, line_containing(&text, "colour"));
        assert_eq!(field, "scale.colour");
        assert!(message.contains("unknown field"), "{message}");
    }

    #[test]
    fn even_points_are_refused_for_a_method_with_a_midpoint() {
        let (text, r) = load_edited(|s| s.replace("points = 5", "points = 4"));
        let (line, field, message) = invalid(r);
        assert_eq!(line, line_containing(&text, "points = 4"));
        assert_eq!(field, "scale.points");
        assert!(message.contains("midpoint"), "{message}");
    }

    #[test]
    fn two_points_is_a_forced_choice_rated_minus_one_or_one() {
        let (_, r) = load_edited(super::forced_choice);
        let e = r.expect("a two-point scale is accepted");
        let scale = e.scale();
        assert!(scale.is_forced_choice());
        assert_eq!(scale.max(), 1);
        assert_eq!(scale.ratings(), vec![-1, 1]);
        assert!(!scale.contains(0));
        assert!(!scale.contains(2) && !scale.contains(-2));
        assert_eq!(scale.ratings().len(), scale.labels().len());
        // A scale with a midpoint keeps its 0 and is no forced choice.
        let five = bundled::lace_curtain();
        assert!(!five.scale().is_forced_choice());
        assert_eq!(five.scale().ratings(), vec![-2, -1, 0, 1, 2]);
    }

    #[test]
    fn one_point_and_twelve_points_are_refused() {
        for points in [1, 13] {
            let (text, r) = load_edited(|s| s.replace("points = 5", &format!("points = {points}")));
            let (line, field, message) = invalid(r);
            assert_eq!(line, line_containing(&text, &format!("points = {points}")));
            assert_eq!(field, "scale.points");
            assert!(message.contains("use 2"), "{message}");
        }
    }

    #[test]
    fn undefined_stimulus_in_practice_is_refused() {
        let (text, r) =
            load_edited(|s| s.replacen("practice = [[\"S1\"", "practice = [[\"S99\"", 1));
        let (line, _field, message) = invalid(r);
        assert_eq!(line, line_containing(&text, "S99"));
        assert!(
            message.contains("`S99` is referenced but not defined"),
            "{message}"
        );
    }

    #[test]
    fn undefined_fabric_is_refused_at_the_stimulus() {
        let (text, r) =
            load_edited(|s| s.replacen("fabric = \"pliable-light\"", "fabric = \"velvet\"", 1));
        let (line, field, message) = invalid(r);
        assert_eq!(line, line_containing(&text, "velvet"));
        assert!(
            field.starts_with("stimuli[") && field.ends_with("].fabric"),
            "{field}"
        );
        assert!(message.contains("fabrics/velvet.toml"), "{message}");
    }

    #[test]
    fn unknown_method_is_refused() {
        let (text, r) = load_edited(|s| s.replace("method = \"ura\"", "method = \"thurstone\""));
        let (line, field, _) = invalid(r);
        assert_eq!(line, line_containing(&text, "thurstone"));
        assert_eq!(field, "method");
    }

    #[test]
    fn positive_pole_must_be_one_of_the_adjectives() {
        let (_, r) =
            load_edited(|s| s.replacen("positive = \"pliable\"", "positive = \"floppy\"", 1));
        let (_, field, message) = invalid(r);
        assert_eq!(field, "word_pairs[0].positive");
        assert!(message.contains("floppy"), "{message}");
    }

    #[test]
    fn mechanics_accept_numbers_and_model_only() {
        let (_, r) = load_edited(|s| s.replacen("bend = 0.007", "bend = \"model\"", 1));
        let e = r.expect("model is allowed");
        assert_eq!(e.stimuli()[0].bend, Mechanics::FromModel);
        assert_eq!(e.stimulus_kes(0).0, None);
        let (_, r) = load_edited(|s| s.replacen("bend = 0.007", "bend = \"stiff\"", 1));
        let (_, field, _) = invalid(r);
        assert_eq!(field, "stimuli[0].bend");
        let (_, r) = load_edited(|s| s.replacen("bend = 0.007", "bend = -1.0", 1));
        let (_, _, message) = invalid(r);
        assert!(message.contains("positive"), "{message}");
    }

    #[test]
    fn pairs_per_judge_only_for_distributing_methods() {
        let (_, r) =
            load_edited(|s| s.replace("method = \"ura\"", "method = \"ura\"\npairs_per_judge = 2"));
        let (_, field, _) = invalid(r);
        assert_eq!(field, "pairs_per_judge");
        let (_, r) = load_edited(|s| {
            s.replace("method = \"ura\"", "method = \"haga\"\npairs_per_judge = 4")
        });
        assert_eq!(r.expect("haga with 4 per judge").pairs_per_judge(), 4);
    }

    /// Existing logs are checked against this hash on resume. If this fails after an edit of
    /// the bundled experiment, update the value. If it fails otherwise, the canonical form
    /// changed (e.g. a field was added to a type it contains) and every existing log would be
    /// refused: keep the form stable instead.
    #[test]
    fn bundled_hash_is_pinned() {
        assert_eq!(
            bundled::lace_curtain().hash(),
            "sha256:036dea3b158cb9035f0faff1704af3d4d0f5fc0f6c97ecea17a514704fd47354"
        );
    }

    #[test]
    fn hash_ignores_formatting_but_not_values() {
        let base = bundled::lace_curtain();
        let (_, r) =
            load_edited(|s| format!("# a comment\n{}", s.replace("title = ", "title =  ")));
        assert_eq!(r.expect("same content").hash(), base.hash());
        let (_, r) = load_edited(|s| s.replace("seed = 20260613", "seed = 20260614"));
        assert_ne!(r.expect("other seed").hash(), base.hash());
        assert!(base.hash().starts_with("sha256:") && base.hash().len() == 7 + 64);
    }

    #[test]
    fn loading_the_folder_equals_the_bundled_copy() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../experiments/lace-curtain");
        let from_dir = Experiment::load_dir(&dir).expect("folder loads");
        assert_eq!(from_dir, bundled::lace_curtain());
    }
}
