//! The rating window driven through AccessKit (egui_kittest), on a tiny baked stimulus set.
//! No display or GPU is needed: the harness runs egui headless (textures are not drawn).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use egui::accesskit::Role;
use egui_kittest::Harness;
use egui_kittest::kittest::{NodeT, Queryable};
use lacelab_app::flow::Screen;
use lacelab_app::{AppConfig, BakeQuality, RatingApp, choice_label};
use lacelab_render::RenderPath;
use lacelab_session::{Experiment, bundled};
use lacelab_stimuli::BakeSettings;

/// The bundled experiment baked once per test binary at a tiny size (48×36, 0.3 s loop, CPU).
fn baked() -> &'static (PathBuf, PathBuf) {
    static BAKED: OnceLock<(PathBuf, PathBuf)> = OnceLock::new();
    BAKED.get_or_init(|| {
        let root = tempfile::tempdir().expect("tempdir").keep();
        let exp_dir = root.join("experiment");
        bundled::write_to(&exp_dir).expect("write bundled");
        let experiment = Experiment::load_dir(&exp_dir).expect("load");
        let mut settings = BakeSettings::quick(&experiment);
        settings.width = 48;
        settings.height = 36;
        settings.loop_s = 0.3;
        settings.path = RenderPath::Accurate;
        settings.preview_max_px = 48;
        let out = root.join("baked");
        lacelab_stimuli::bake(&experiment, &exp_dir, &out, &settings, None, &mut |_| {})
            .expect("bake");
        (exp_dir, out)
    })
}

struct Fixture {
    _dir: tempfile::TempDir,
    config: AppConfig,
}

/// The bundled experiment.toml without its practice trials.
fn no_practice(toml: &str) -> String {
    toml.replace(
        "practice = [[\"S1\", \"S8\"], [\"S3\", \"S6\"]]",
        "practice = []",
    )
}

/// A fresh experiment folder (the bundled one, `edit`ed) and data folder, sharing the baked set.
fn fixture(edit: impl Fn(&str) -> String) -> Fixture {
    let (_, baked_dir) = baked();
    let dir = tempfile::tempdir().expect("tempdir");
    let exp_dir = dir.path().join("experiment");
    bundled::write_to(&exp_dir).expect("write");
    let toml = exp_dir.join("experiment.toml");
    let text = std::fs::read_to_string(&toml).expect("read");
    std::fs::write(&toml, edit(&text)).expect("edit");
    let experiment = Experiment::load_dir(&exp_dir).map_err(|e| e.to_string());
    let config = AppConfig {
        experiment,
        experiment_dir: exp_dir,
        stimuli_dir: baked_dir.clone(),
        bake: BakeQuality::Quick,
        data_dir: dir.path().join("data"),
        participant: None,
        preview: false,
        screenshot: None,
        frame_stats: None,
        close_after_s: None,
        fullscreen: false,
    };
    Fixture { _dir: dir, config }
}

fn harness(config: AppConfig) -> Harness<'static, RatingApp> {
    let app = RatingApp::new(config, || {});
    let mut h = Harness::builder()
        .with_size([1400.0, 1100.0])
        .build_ui_state(|ui, app: &mut RatingApp| app.show(ui), app);
    wait_ready(&mut h);
    h
}

/// Steps until the stimulus check (or bake) is done.
fn wait_ready(h: &mut Harness<'_, RatingApp>) {
    let t0 = Instant::now();
    while h.state().is_preparing() {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "stimuli never became ready"
        );
        std::thread::sleep(Duration::from_millis(10));
        h.step();
    }
    h.run_steps(2);
}

/// Steps until both stimuli of the trial on screen are loaded and playing.
fn wait_loaded(h: &mut Harness<'_, RatingApp>) {
    let t0 = Instant::now();
    while !h.state().stimuli_loaded() {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "stimuli never loaded"
        );
        std::thread::sleep(Duration::from_millis(5));
        h.step();
    }
}

fn screen(h: &Harness<'_, RatingApp>) -> Screen {
    h.state().flow().expect("ready").screen()
}

fn set_up(h: &mut Harness<'_, RatingApp>, id: &str) {
    h.get_by_role_and_label(Role::TextInput, "Participant id")
        .focus();
    h.step();
    h.get_by_role_and_label(Role::TextInput, "Participant id")
        .type_text(id);
    h.step();
    h.get_by_label("I agree").click();
    h.run_steps(2);
    h.get_by_label("Start").click();
    h.run_steps(2);
}

/// From the instructions through both practice trials (answered by clicking the middle).
fn through_practice(h: &mut Harness<'_, RatingApp>) {
    assert_eq!(screen(h), Screen::Instructions);
    h.get_by_label("Begin the practice").click();
    h.run_steps(2);
    for _ in 0..2 {
        wait_loaded(h);
        answer_by_clicking(h, &[0; 10]);
        h.get_by_label("Next").click();
        h.run_steps(2);
    }
}

fn word_pairs(h: &Harness<'_, RatingApp>) -> Vec<(String, String)> {
    h.state()
        .flow()
        .expect("ready")
        .experiment()
        .word_pairs()
        .iter()
        .map(|w| (w.positive.clone(), w.negative.clone()))
        .collect()
}

fn answer_by_clicking(h: &mut Harness<'_, RatingApp>, ratings: &[i32]) {
    let labels = h
        .state()
        .flow()
        .expect("ready")
        .experiment()
        .scale()
        .labels()
        .to_vec();
    let max = (labels.len() as i32 - 1) / 2;
    for ((pos, neg), &r) in word_pairs(h).iter().zip(ratings) {
        let name = choice_label(pos, neg, &labels[(r + max) as usize]);
        h.get_by_label(&name).click();
        h.step();
    }
    h.run_steps(2);
}

fn next_enabled(h: &Harness<'_, RatingApp>) -> bool {
    !h.get_by_label("Next").accesskit_node().is_disabled()
}

fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).expect("csv");
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect()
}

#[test]
fn a_trial_filled_by_clicking_is_logged_with_the_ratings_given() {
    let f = fixture(str::to_owned);
    let data = f.config.data_dir.clone();
    let mut h = harness(f.config);
    set_up(&mut h, "P01");
    through_practice(&mut h);
    // Practice is not logged.
    assert!(csv_rows(&data.join("P01.csv")).is_empty());
    assert_eq!(h.state().flow().expect("flow").progress().0, "Pair 1 of 56");
    wait_loaded(&mut h);
    let ratings = [2, -2, 1, -1, 0, 2, 1, 0, -1, -2];
    answer_by_clicking(&mut h, &ratings);
    h.get_by_label("Next").click();
    h.run_steps(2);
    let rows = csv_rows(&data.join("P01.csv"));
    assert_eq!(rows.len(), 10, "{rows:?}");
    let wp_ids: Vec<String> = h
        .state()
        .flow()
        .expect("flow")
        .experiment()
        .word_pairs()
        .iter()
        .map(|w| w.id.clone())
        .collect();
    for ((row, &r), wp) in rows.iter().zip(&ratings).zip(&wp_ids) {
        assert_eq!(row[0], "P01");
        assert_eq!(row[1], "1");
        assert_eq!(&row[4], wp);
        assert_eq!(row[5], r.to_string());
    }
    assert_eq!(h.state().flow().expect("flow").progress().0, "Pair 2 of 56");
    // The metadata names the content keys of the frames shown.
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data.join("P01.json")).expect("json"))
            .expect("parse");
    let keys = &meta["sessions"][0]["stimuli"];
    assert_eq!(keys.as_object().map(|o| o.len()), Some(8), "{meta}");
    assert!(keys["S1"].as_str().is_some_and(|k| k.len() == 64));

    // The experimenter's window (Ctrl+Shift+E) shows the progress and the data folder.
    h.key_press_modifiers(egui::Modifiers::CTRL | egui::Modifiers::SHIFT, egui::Key::E);
    h.run_steps(3);
    assert!(
        h.query_by_label("Answered: 1 of 56").is_some(),
        "no experimenter window"
    );
    assert!(h.query_by_label_contains("Data folder:").is_some());
    // Every participant of the data folder, with completeness and flagged trials.
    assert!(
        h.query_by_label("Participants in the data folder: 1")
            .is_some()
    );
    assert!(h.query_by_label("1 of 56").is_some(), "no completeness row");
}

#[test]
fn a_trial_filled_by_keyboard_only_is_logged() {
    let f = fixture(no_practice);
    let data = f.config.data_dir.clone();
    let mut h = harness(f.config);
    set_up(&mut h, "P02");
    assert_eq!(screen(&h), Screen::Instructions);
    h.key_press(egui::Key::Enter);
    h.run_steps(2);
    assert_eq!(screen(&h), Screen::Trial);
    wait_loaded(&mut h);
    // Row k: keys 1–5 pick label k; rows 5–9 by arrows: Right from nothing = middle, then
    // Right twice more = +2 for row 5, Left for row 6 = −1, …
    let digits = [
        egui::Key::Num1,
        egui::Key::Num2,
        egui::Key::Num3,
        egui::Key::Num4,
        egui::Key::Num5,
    ];
    for (row, key) in digits.iter().enumerate() {
        h.key_press(*key);
        h.step();
        if row < 9 {
            h.key_press(egui::Key::ArrowDown);
            h.step();
        }
    }
    let arrows: [&[egui::Key]; 5] = [
        &[
            egui::Key::ArrowRight,
            egui::Key::ArrowRight,
            egui::Key::ArrowRight,
        ],
        &[egui::Key::ArrowLeft, egui::Key::ArrowLeft],
        &[egui::Key::ArrowRight],
        &[
            egui::Key::ArrowLeft,
            egui::Key::ArrowLeft,
            egui::Key::ArrowLeft,
            egui::Key::ArrowLeft,
        ],
        &[egui::Key::ArrowRight, egui::Key::ArrowRight],
    ];
    for (k, keys) in arrows.iter().enumerate() {
        for key in *keys {
            h.key_press(*key);
            h.step();
        }
        if k < 4 {
            h.key_press(egui::Key::ArrowDown);
            h.step();
        }
    }
    // Up moves back: change row 8 from −2 to +1 with 4 → label "left somewhat more".
    h.key_press(egui::Key::ArrowUp);
    h.step();
    h.key_press(egui::Key::Num4);
    h.step();
    h.key_press(egui::Key::Enter);
    h.run_steps(2);
    let rows = csv_rows(&data.join("P02.csv"));
    let got: Vec<i32> = rows.iter().map(|r| r[5].parse().expect("rating")).collect();
    assert_eq!(got, vec![-2, -1, 0, 1, 2, 2, -1, 0, 1, 1]);
}

/// The bundled experiment.toml with its scale turned into a two-point forced choice.
fn forced_choice(toml: &str) -> String {
    let start = toml.find("[scale]").expect("[scale]");
    let end = start
        + toml[start..]
            .find("[presentation]")
            .expect("[presentation]");
    format!(
        "{}[scale]\npoints = 2\nlabels = [\"right more\", \"left more\"]\n\n{}",
        &toml[..start],
        &toml[end..]
    )
}

#[test]
fn a_forced_choice_trial_filled_by_keyboard_is_logged_as_minus_one_or_one() {
    let f = fixture(|t| forced_choice(&no_practice(t)));
    let data = f.config.data_dir.clone();
    let mut h = harness(f.config);
    set_up(&mut h, "P05");
    h.key_press(egui::Key::Enter);
    h.run_steps(2);
    assert_eq!(screen(&h), Screen::Trial);
    wait_loaded(&mut h);
    // Two choices per row, no midpoint.
    let (positive, negative) = word_pairs(&h)[0].clone();
    for label in ["right more", "left more"] {
        let name = format!("{positive}–{negative}: {label}");
        assert!(h.query_by_label(&name).is_some(), "no choice {name}");
    }
    // One key per side: 1 = −1 (right), 2 = +1 (left); 3 is no choice; ← / → from nothing
    // pick that side and stay at the end.
    let rows: [&[egui::Key]; 10] = [
        &[egui::Key::Num1],
        &[egui::Key::Num2],
        &[egui::Key::Num3, egui::Key::ArrowLeft],
        &[egui::Key::ArrowRight],
        &[egui::Key::ArrowRight, egui::Key::ArrowRight],
        &[egui::Key::ArrowRight, egui::Key::ArrowLeft],
        &[egui::Key::ArrowLeft, egui::Key::ArrowLeft],
        &[egui::Key::Num2],
        &[egui::Key::Num1],
        &[egui::Key::Num3],
    ];
    for (row, keys) in rows.iter().enumerate() {
        for key in *keys {
            h.key_press(*key);
            h.step();
        }
        if row < 9 {
            h.key_press(egui::Key::ArrowDown);
            h.step();
        }
    }
    // The last row got only the 3: nothing chosen, Next stays disabled.
    assert_eq!(h.state().flow().expect("flow").ratings()[9], None);
    assert!(!next_enabled(&h));
    h.key_press(egui::Key::Enter);
    h.run_steps(2);
    assert!(!data.join("P05.csv").exists() || csv_rows(&data.join("P05.csv")).is_empty());
    h.key_press(egui::Key::Num2);
    h.step();
    h.key_press(egui::Key::Enter);
    h.run_steps(2);
    let got: Vec<i32> = csv_rows(&data.join("P05.csv"))
        .iter()
        .map(|r| r[5].parse().expect("rating"))
        .collect();
    assert_eq!(got, vec![-1, 1, -1, 1, 1, -1, -1, 1, -1, 1]);
}

#[test]
fn next_stays_disabled_until_every_row_is_answered() {
    let f = fixture(no_practice);
    let data = f.config.data_dir.clone();
    let mut h = harness(f.config);
    set_up(&mut h, "P03");
    h.get_by_label("Begin").click();
    h.run_steps(2);
    wait_loaded(&mut h);
    let wps = word_pairs(&h);
    let labels = h
        .state()
        .flow()
        .expect("flow")
        .experiment()
        .scale()
        .labels()
        .to_vec();
    for (k, (pos, neg)) in wps.iter().enumerate() {
        assert!(
            !next_enabled(&h),
            "Next enabled with {k} of 10 rows answered"
        );
        // Enter does nothing either, nor a double click on the disabled button.
        h.key_press(egui::Key::Enter);
        h.run_steps(2);
        assert!(csv_rows(&data.join("P03.csv")).is_empty());
        h.get_by_label(&choice_label(pos, neg, &labels[0])).click();
        h.run_steps(2);
    }
    assert!(next_enabled(&h));
    // A double click on Next records one trial: the next trial starts unanswered.
    h.get_by_label("Next").click();
    h.step();
    h.get_by_label("Next").click();
    h.run_steps(2);
    assert_eq!(csv_rows(&data.join("P03.csv")).len(), 10);
    assert!(!next_enabled(&h));
}

#[test]
fn a_break_appears_after_break_every_trials() {
    let f = fixture(|t| no_practice(&t.replace("break_every = 14", "break_every = 2")));
    let mut h = harness(f.config);
    set_up(&mut h, "P04");
    h.get_by_label("Begin").click();
    h.run_steps(2);
    for trial in 1..=2 {
        assert_eq!(screen(&h), Screen::Trial, "trial {trial}");
        wait_loaded(&mut h);
        answer_by_clicking(&mut h, &[1; 10]);
        h.get_by_label("Next").click();
        h.run_steps(2);
    }
    assert_eq!(screen(&h), Screen::Break);
    h.get_by_label("Continue").click();
    h.run_steps(2);
    assert_eq!(screen(&h), Screen::Trial);
    assert_eq!(h.state().flow().expect("flow").progress().0, "Pair 3 of 56");
}

#[test]
fn quitting_mid_session_and_reopening_resumes_at_the_unanswered_trial() {
    let f = fixture(no_practice);
    let config = f.config.clone();
    let data = config.data_dir.clone();
    {
        let mut h = harness(config.clone());
        set_up(&mut h, "P05");
        h.get_by_label("Begin").click();
        h.run_steps(2);
        for _ in 0..3 {
            wait_loaded(&mut h);
            answer_by_clicking(&mut h, &[-1; 10]);
            h.get_by_label("Next").click();
            h.run_steps(2);
        }
        // Half-answered fourth trial, then Escape → Quit.
        wait_loaded(&mut h);
        answer_by_clicking(&mut h, &[2; 5]);
        h.key_press(egui::Key::Escape);
        h.run_steps(2);
        h.get_by_label("Quit").click();
        h.run_steps(2);
    }
    assert_eq!(csv_rows(&data.join("P05.csv")).len(), 30);
    let mut h = harness(config);
    set_up(&mut h, "P05");
    assert_eq!(screen(&h), Screen::Instructions);
    assert!(
        h.query_by_label_contains("continue at pair 4 of 56")
            .is_some(),
        "no resume notice"
    );
    h.get_by_label("Begin").click();
    h.run_steps(2);
    assert_eq!(h.state().flow().expect("flow").progress().0, "Pair 4 of 56");
}

#[test]
fn a_wrong_participant_id_gets_its_message_and_a_second_window_is_refused() {
    let f = fixture(str::to_owned);
    let config = f.config.clone();
    let mut h = harness(config.clone());
    set_up(&mut h, "P 01!");
    assert_eq!(screen(&h), Screen::Setup);
    assert!(
        h.query_by_label_contains("Participant id:").is_some(),
        "no id message"
    );

    // A first window holds P06; a second one for P06 gets the lock's message.
    let mut first = harness(config.clone());
    set_up(&mut first, "P06");
    assert_eq!(
        first.state().flow().expect("flow").screen(),
        Screen::Instructions
    );
    let mut second = harness(config);
    set_up(&mut second, "P06");
    assert_eq!(second.state().flow().expect("flow").screen(), Screen::Setup);
    assert!(
        second
            .query_by_label_contains("already being recorded")
            .is_some()
    );
}

#[test]
fn both_views_show_the_same_frame_on_every_pass_even_when_drawing_is_slow() {
    let f = fixture(no_practice);
    let mut h = harness(f.config);
    set_up(&mut h, "P07");
    h.get_by_label("Begin").click();
    h.run_steps(2);
    wait_loaded(&mut h);
    let mut seen = Vec::new();
    // Irregular, long gaps between passes (a slow machine): the views still agree.
    for k in 0..12 {
        std::thread::sleep(Duration::from_millis(3 + 7 * (k % 3)));
        h.step();
        let (l, r) = h.state().last_indices.expect("drawn");
        assert_eq!(l, r, "pass {k}: left frame {l}, right frame {r}");
        seen.push(l);
    }
    assert!(seen.windows(2).all(|w| w[0] <= w[1]), "{seen:?}");
}

#[test]
fn a_broken_experiment_folder_is_shown_in_the_window_with_its_place() {
    let f = fixture(|t| t.replace("points = 5", "points = 4"));
    let mut h = harness(f.config);
    let message = h.state().fatal().expect("fatal").to_owned();
    assert!(message.contains("experiment.toml"), "{message}");
    assert!(h.query_by_label_contains("experiment.toml").is_some());
    h.run_steps(1);
}

#[test]
fn an_unwritable_data_folder_is_reported_on_the_setup_screen() {
    let mut f = fixture(str::to_owned);
    // A file where the data folder should be: creating it fails.
    let blocker = f.config.data_dir.with_file_name("not-a-folder");
    std::fs::write(&blocker, "x").expect("file");
    f.config.data_dir = blocker.join("data");
    let mut h = harness(f.config);
    set_up(&mut h, "P08");
    assert_eq!(screen(&h), Screen::Setup);
    assert!(h.query_by_label_contains("not-a-folder").is_some());
}

#[test]
fn half_baked_stimuli_are_rebaked_before_the_session() {
    let (_, shared) = baked();
    let mut f = fixture(str::to_owned);
    // A copy of the baked set with one frame missing.
    let copy = f.config.data_dir.with_file_name("baked-copy");
    copy_dir(shared, &copy);
    std::fs::remove_file(copy.join("S2").join("frame-0003.png")).expect("remove");
    assert!(
        lacelab_stimuli::check_baked(
            f.config.experiment.as_ref().expect("exp"),
            &f.config.experiment_dir,
            &copy
        )
        .is_err()
    );
    f.config.stimuli_dir = copy.clone();
    // Quick bake of the missing stimulus takes seconds; the window shows progress meanwhile.
    let h = harness(f.config);
    assert!(h.state().fatal().is_none(), "{:?}", h.state().fatal());
    assert!(copy.join("S2").join("frame-0003.png").is_file());
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("mkdir");
    for entry in std::fs::read_dir(from).expect("read_dir") {
        let entry = entry.expect("entry");
        let target = to.join(entry.file_name());
        if entry.file_type().expect("type").is_dir() {
            copy_dir(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).expect("copy");
        }
    }
}

#[test]
#[allow(clippy::print_stderr)] // a skipped test says why
fn japanese_texts_render_with_the_experiment_font() {
    const FONT: &str = "/usr/share/fonts/opentype/ipafont-gothic/ipag.ttf";
    if !Path::new(FONT).is_file() {
        assert!(
            std::env::var("LACELAB_REQUIRE_ADAPTER").as_deref() != Ok("1"),
            "{FONT} missing although .ci/run installs fonts-ipafont-gothic"
        );
        eprintln!("skipped: {FONT} (Debian fonts-ipafont-gothic) is not installed");
        return;
    }
    let f = fixture(|t| {
        t.replace("[text]\n", &format!("[text]\nfont = \"{FONT}\"\n"))
            .replace(
                "adjectives = [\"pliable\", \"stiff\"]\npositive = \"pliable\"",
                "adjectives = [\"柔らかい\", \"硬い\"]\npositive = \"柔らかい\"",
            )
    });
    let mut h = harness(f.config);
    h.run_steps(2);
    let ctx = h.ctx.clone();
    let covered =
        ctx.fonts_mut(|f| f.has_glyphs(&egui::FontId::proportional(14.0), "柔らかい硬い"));
    assert!(
        covered,
        "the experiment font does not cover the Japanese adjectives"
    );
    assert!(h.state().fatal().is_none());
}

#[test]
fn a_font_file_egui_cannot_read_is_shown_in_the_window_instead_of_a_panic() {
    // egui panics on a font it cannot parse; the app checks the file first.
    let f = fixture(|t| t.replace("[text]\n", "[text]\nfont = \"broken.ttf\"\n"));
    let ubuntu = egui::FontDefinitions::default().font_data["Ubuntu-Light"].clone();
    let bytes = AsRef::<[u8]>::as_ref(ubuntu.font.as_ref());
    for broken in [&b"not a font"[..], &bytes[..bytes.len() / 2]] {
        std::fs::write(f.config.experiment_dir.join("broken.ttf"), broken).expect("write");
        let mut h = harness(f.config.clone());
        h.run_steps(2);
        let shown = h.query_all_by_label_contains("broken.ttf").any(|n| {
            // A text label's words are its AccessKit value.
            n.accesskit_node()
                .value()
                .is_some_and(|v| v.contains("[text] font"))
        });
        assert!(
            shown,
            "no error naming broken.ttf and [text] font in the window"
        );
        assert!(h.state().fatal().is_none());
    }
}

#[test]
fn characters_no_font_has_are_named_in_the_window() {
    let f = fixture(|t| {
        t.replace("[text]\n", "[text]\nfont = \"latin.ttf\"\n")
            .replace(
                "adjectives = [\"pliable\", \"stiff\"]\npositive = \"pliable\"",
                "adjectives = [\"柔らかい\", \"stiff\"]\npositive = \"柔らかい\"",
            )
    });
    // A real font without kana: it installs, and the kana have no glyph in any font.
    let ubuntu = egui::FontDefinitions::default().font_data["Ubuntu-Light"].clone();
    let bytes = AsRef::<[u8]>::as_ref(ubuntu.font.as_ref());
    std::fs::write(f.config.experiment_dir.join("latin.ttf"), bytes).expect("write");
    let app = RatingApp::new(f.config, || {});
    let mut h = Harness::builder()
        .with_size([1400.0, 1100.0])
        .allow_missing_glyphs()
        .build_ui_state(|ui, app: &mut RatingApp| app.show(ui), app);
    wait_ready(&mut h);
    let shown = h
        .query_by_label_contains("'柔' (U+67D4) in word_pairs[0].positive")
        .is_some();
    assert!(shown, "no warning naming the missing kana in the window");
    assert!(h.state().fatal().is_none());
}

#[test]
#[allow(clippy::print_stderr)] // a skipped test says why
fn the_trial_screen_renders_two_views_above_the_rating_rows() {
    if lacelab_render::GpuContext::new().ok().flatten().is_none() {
        assert!(
            !lacelab_render::require_adapter(),
            "no GPU adapter although one is required"
        );
        eprintln!("skipped: no GPU adapter (install Mesa's lavapipe)");
        return;
    }
    let f = fixture(no_practice);
    let app = RatingApp::new(f.config.clone(), || {});
    let mut h = Harness::builder()
        .with_size([1200.0, 900.0])
        .wgpu()
        .build_ui_state(|ui, app: &mut RatingApp| app.show(ui), app);
    wait_ready(&mut h);
    set_up(&mut h, "P09");
    h.get_by_label("Begin").click();
    h.run_steps(2);
    wait_loaded(&mut h);
    answer_by_clicking(&mut h, &[1, 0, -1, 2, -2, 0, 0, 1, 1, -1]);
    let image = h.render().expect("render");
    if let Ok(path) = std::env::var("LACELAB_KEEP_TRIAL_SCREENSHOT") {
        image.save(path).expect("save");
    }
    // Two bright views side by side in the upper part of the window.
    let (w, _) = image.dimensions();
    let bright = |x: u32| {
        (0..300)
            .filter(|&y| {
                let p = image.get_pixel(x, y).0;
                (u32::from(p[0]) + u32::from(p[1]) + u32::from(p[2])) / 3 > 90
            })
            .count()
    };
    let mut runs = Vec::new();
    let mut start = None;
    for x in 0..w {
        match (bright(x) > 30, start) {
            (true, None) => start = Some(x),
            (false, Some(s)) => {
                runs.push((s, x));
                start = None;
            }
            _ => {}
        }
    }
    let runs: Vec<_> = runs.into_iter().filter(|(a, b)| b - a >= 40).collect();
    assert_eq!(
        runs.len(),
        2,
        "two views expected, bright column runs {runs:?}"
    );
}

#[test]
fn a_full_disk_is_shown_and_the_trial_is_saved_once_space_is_back() {
    use std::sync::Arc;
    let f = fixture(no_practice);
    let data = f.config.data_dir.clone();
    let fs = Arc::new(lacelab_session::FaultyFs::new());
    let app = RatingApp::new(f.config.clone(), || {}).with_log_fs(fs.clone());
    let mut h = Harness::builder()
        .with_size([1400.0, 1100.0])
        .build_ui_state(|ui, app: &mut RatingApp| app.show(ui), app);
    wait_ready(&mut h);
    set_up(&mut h, "P10");
    h.get_by_label("Begin").click();
    h.run_steps(2);
    wait_loaded(&mut h);
    answer_by_clicking(&mut h, &[1; 10]);
    h.get_by_label("Next").click();
    h.run_steps(2);
    assert_eq!(csv_rows(&data.join("P10.csv")).len(), 10);

    // The disk fills: the second trial is refused, the window says so, its answers stay.
    fs.fill_disk();
    wait_loaded(&mut h);
    answer_by_clicking(&mut h, &[-2; 10]);
    h.get_by_label("Next").click();
    h.run_steps(2);
    assert!(
        fs.injected() > 0,
        "the fault was not hit: {} rows, {:?}",
        csv_rows(&data.join("P10.csv")).len(),
        h.state().flow().expect("flow").progress()
    );
    assert!(
        h.query_by_label_contains("could NOT be saved").is_some(),
        "no error shown"
    );
    assert!(h.query_by_label_contains("No space left").is_some());
    assert_eq!(h.state().flow().expect("flow").progress().0, "Pair 2 of 56");
    assert_eq!(
        csv_rows(&data.join("P10.csv")).len(),
        10,
        "trial 1 intact, nothing torn"
    );

    // Space again: “Try again” records the answers still on screen, once.
    fs.free_space();
    h.get_by_label("Try again").click();
    h.run_steps(2);
    let rows = csv_rows(&data.join("P10.csv"));
    assert_eq!(rows.len(), 20, "{rows:?}");
    assert!(rows[10..].iter().all(|r| r[1] == "2" && r[5] == "-2"));
    assert_eq!(h.state().flow().expect("flow").progress().0, "Pair 3 of 56");
}

/// Presses (and releases) `keys` within ONE pass, as a fast typist or key repeat delivers them
/// when the window draws slower than the keys arrive.
fn burst(h: &mut Harness<'_, RatingApp>, keys: &[egui::Key]) {
    for &key in keys {
        for pressed in [true, false] {
            h.input_mut().events.push(egui::Event::Key {
                key,
                physical_key: None,
                pressed,
                repeat: false,
                modifiers: egui::Modifiers::NONE,
            });
        }
    }
    h.step();
}

/// [`burst`] in a pass at egui time `t`.
fn burst_at(h: &mut Harness<'_, RatingApp>, t: f64, keys: &[egui::Key]) {
    h.input_mut().time = Some(t);
    burst(h, keys);
}

fn digit_key(d: usize) -> egui::Key {
    egui::Key::from_name(&d.to_string()).expect("digit key")
}

/// One trial typed: a digit per row with ↓ between, then Enter.
fn trial_keys(digits: &[usize]) -> Vec<egui::Key> {
    let mut keys = Vec::new();
    for (k, &d) in digits.iter().enumerate() {
        if k > 0 {
            keys.push(egui::Key::ArrowDown);
        }
        keys.push(digit_key(d));
    }
    keys.push(egui::Key::Enter);
    keys
}

fn logged_ratings(path: &Path) -> Vec<Vec<i32>> {
    csv_rows(path)
        .chunks(10)
        .map(|t| t.iter().map(|r| r[5].parse().expect("rating")).collect())
        .collect()
}

/// Four trials (the original method, four pairs per judge) with a break after two.
fn four_trials(t: &str) -> String {
    no_practice(
        &t.replace(
            "method = \"ura\"",
            "method = \"original\"\npairs_per_judge = 4",
        )
        .replace("break_every = 14", "break_every = 2"),
    )
}

#[test]
fn bursts_typed_in_one_pass_land_exactly_as_typed_on_every_screen() {
    use egui::Key;
    let f = fixture(four_trials);
    let data = f.config.data_dir.clone();
    let mut h = harness(f.config);
    // Setup by keyboard alone: Tab to the id field, type, Tab past age band and gender to the
    // consent box, Space ticks it, Enter starts (the focused box is not toggled back).
    burst(&mut h, &[Key::Tab]);
    h.event(egui::Event::Text("P11".into()));
    h.step();
    // (egui moves the widget focus once per pass: one Tab each.)
    for _ in 0..3 {
        burst(&mut h, &[Key::Tab]);
    }
    burst(&mut h, &[Key::Space]);
    assert_eq!(screen(&h), Screen::Setup);
    burst(&mut h, &[Key::Enter]);
    assert_eq!(
        screen(&h),
        Screen::Instructions,
        "{:?}",
        h.state().flow().map(|f| f.notices().to_vec())
    );
    burst(&mut h, &[Key::Enter]);
    assert_eq!(screen(&h), Screen::Trial);
    assert_eq!(h.state().flow().expect("flow").n_trials(), 4);
    wait_loaded(&mut h);

    let typed: [[usize; 10]; 4] = [
        [4, 2, 5, 1, 3, 5, 5, 1, 2, 4],
        [1, 1, 2, 3, 4, 5, 4, 3, 2, 1],
        [3, 4, 5, 1, 2, 3, 4, 5, 1, 2],
        [5, 4, 3, 2, 1, 1, 2, 3, 4, 5],
    ];
    let value = |d: usize| d as i32 - 3;
    // Two trials and a stray Enter in one pass: both trials recorded once, then the break,
    // which the stray Enter does not skip.
    let mut keys = trial_keys(&typed[0]);
    keys.extend(trial_keys(&typed[1]));
    keys.push(Key::Enter);
    burst(&mut h, &keys);
    let csv = data.join("P11.csv");
    let want: Vec<Vec<i32>> = typed
        .iter()
        .map(|t| t.iter().map(|&d| value(d)).collect())
        .collect();
    assert_eq!(logged_ratings(&csv), want[..2].to_vec());
    assert_eq!(screen(&h), Screen::Break);
    // Enter continues from the break.
    burst(&mut h, &[Key::Enter]);
    assert_eq!(screen(&h), Screen::Trial);
    assert_eq!(h.state().flow().expect("flow").progress().0, "Pair 3 of 4");
    wait_loaded(&mut h);
    // A double Enter records one trial: the second finds the next trial unanswered.
    let mut keys = trial_keys(&typed[2]);
    keys.push(Key::Enter);
    burst(&mut h, &keys);
    assert_eq!(logged_ratings(&csv), want[..3].to_vec());
    assert_eq!(h.state().flow().expect("flow").progress().0, "Pair 4 of 4");
    // ↑ goes back within the burst: the last row typed as 5 is changed to 1 on the row above
    // it, in the order typed; ← / → step from there.
    let mut keys = trial_keys(&typed[3]);
    keys.pop();
    keys.extend([Key::ArrowUp, Key::Num1, Key::ArrowRight, Key::Enter]);
    burst(&mut h, &keys);
    let mut last = want[3].clone();
    last[8] = value(1) + 1;
    assert_eq!(logged_ratings(&csv)[3], last);
    assert_eq!(logged_ratings(&csv).len(), 4);
    assert_eq!(screen(&h), Screen::Done);
    // Enter closes the done screen: the sitting is ended in the metadata.
    burst(&mut h, &[Key::Enter]);
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data.join("P11.json")).expect("json"))
            .expect("parse");
    assert!(meta["sessions"][0]["ended_at"].is_string(), "{meta}");
    assert!(meta["completed_at"].is_string(), "{meta}");
}

/// Frames per stimulus and frame rate of the shared baked set.
fn baked_timing() -> (usize, f64) {
    let (_, dir) = baked();
    let manifest: lacelab_stimuli::Manifest = serde_json::from_str(
        &std::fs::read_to_string(dir.join("manifest.json")).expect("manifest"),
    )
    .expect("parse");
    let e = &manifest.stimuli[0];
    (e.frames, e.frame_rate_hz)
}

/// One pass at egui time `t` (seconds).
fn step_at(h: &mut Harness<'_, RatingApp>, t: f64) {
    h.input_mut().time = Some(t);
    h.step();
}

/// Passes at time `t` until the trial's stimuli are in memory; returns the time their clock
/// started (`t`, or the earlier pass in which they arrived).
fn load_at(h: &mut Harness<'_, RatingApp>, t: f64) -> f64 {
    let t0 = Instant::now();
    while !h.state().stimuli_loaded() {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "stimuli never loaded"
        );
        std::thread::sleep(Duration::from_millis(5));
        step_at(h, t);
    }
    h.state().view_clocks().expect("playing")[0].expect("started")
}

fn metadata(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("json")).expect("parse")
}

#[test]
fn every_logged_trial_records_its_presentation_and_a_trial_that_drops_frames_is_flagged() {
    use egui::Key;
    let (n, fps) = baked_timing();
    assert!(n >= 6, "{n} frames");
    let f = fixture(|t| four_trials(t).replace("replays = 2", "replays = 2\nmax_dropped = 0.1"));
    let data = f.config.data_dir.clone();
    let mut h = harness(f.config);
    set_up(&mut h, "P12");
    let mut t = 100.0;
    burst_at(&mut h, t - 0.5, &[Key::Enter]);
    // Trial 1: a pass at every frame (nothing dropped). Trial 2: a pass every third frame.
    // Trials 3 and 4: answered at once, before their animations could play.
    let mut last_interval = 0.0;
    for (trial, stride) in [(1, 1usize), (2, 3)] {
        let t0 = load_at(&mut h, t);
        let mut last = t0;
        for k in (stride..n).step_by(stride) {
            last = t0 + (k as f64 + 1e-6) / fps;
            step_at(&mut h, last);
        }
        t = t0 + n as f64 / fps + 1.0;
        last_interval = t - last;
        burst_at(&mut h, t, &trial_keys(&[3; 10]));
        assert_eq!(csv_rows(&data.join("P12.csv")).len(), 10 * trial);
        if trial == 1 {
            let r1 = &metadata(&data.join("P12.json"))["sessions"][0]["presentation"][0];
            let max = r1["pass_times"]["max_us"].as_f64().expect("max");
            assert!(
                (max - last_interval * 1e6).abs() <= 2.0,
                "{max} vs {last_interval}: {r1}"
            );
        }
        t += 1.0;
        if trial == 2 {
            burst_at(&mut h, t, &[Key::Enter]);
        }
    }
    assert!(last_interval > 1.0);
    for _ in 0..2 {
        load_at(&mut h, t);
        burst_at(&mut h, t, &trial_keys(&[1; 10]));
        t += 1.0;
    }
    assert_eq!(screen(&h), Screen::Done);
    let meta = metadata(&data.join("P12.json"));
    let records = meta["sessions"][0]["presentation"]
        .as_array()
        .expect("records")
        .clone();
    assert_eq!(records.len(), 4, "{meta}");
    let r1 = &records[0];
    assert_eq!(r1["trial"], 1);
    assert_eq!(r1["mode"], "side_by_side");
    assert_eq!(r1["views"][0]["frames_due"], n as u64);
    assert_eq!(r1["frames_due"], 2 * n as u64);
    assert_eq!(r1["frames_shown"], 2 * n as u64, "{r1}");
    assert_eq!(r1["frames_dropped"], 0);
    assert_eq!(r1["flagged"], false);
    let period_us = (1e6 / fps).round() as i64;
    let gap = r1["largest_gap_us"].as_i64().expect("gap");
    assert!((gap - period_us).abs() <= 1, "{gap} vs {period_us}");
    assert_eq!(r1["onset_skew_us"], 0);
    assert_eq!(r1["window_px"][0], 1400);
    let r2 = &records[1];
    let shown = n.div_ceil(3) as u64;
    assert_eq!(r2["views"][1]["frames_shown"], shown);
    assert_eq!(r2["frames_dropped"], 2 * (n as u64 - shown));
    assert_eq!(r2["flagged"], true);
    // Answered before any frame was due after the first: not a dropped-frame trial.
    assert_eq!(records[2]["views"][0]["frames_due"], 1);
    assert_eq!(records[2]["flagged"], false);
    // The done screen counts the flagged trials. (Trial 4's stimuli were prefetched, so its
    // clock ran from the pass that showed it: answered a second later with most of its frames
    // due and undrawn, it is flagged too.)
    let flagged = records.iter().filter(|r| r["flagged"] == true).count();
    assert_eq!(flagged, 2, "{meta}");
    assert_eq!(h.state().flow().expect("flow").flagged().len(), flagged);
    assert!(
        h.query_by_label_contains(&format!("{flagged} pair(s) dropped more than 10 %"))
            .is_some(),
        "no flagged count on the done screen"
    );
}

#[test]
fn sequential_presentation_shows_the_first_a_blank_then_the_second_and_the_rows_after() {
    let (n, fps) = baked_timing();
    let f = fixture(|t| {
        four_trials(t).replace(
            "side_by_side = true      # first stimulus on the left",
            "side_by_side = false\nisi_s = 0.2",
        )
    });
    let data = f.config.data_dir.clone();
    let mut h = harness(f.config);
    set_up(&mut h, "P13");
    burst(&mut h, &[egui::Key::Enter]);
    let t0 = load_at(&mut h, 50.0);
    let d = n as f64 / fps;
    let mid = (n / 2) as f64;
    let at = |h: &mut Harness<'_, RatingApp>, t: f64| {
        step_at(h, t);
        h.state().last_drawn
    };
    assert_eq!(at(&mut h, t0 + (mid + 0.5) / fps), [Some(n / 2), None]);
    assert!(h.query_by_label_contains("rating rows appear").is_some());
    assert!(
        h.query_by_label("Next").is_none(),
        "rows before the showing"
    );
    // Digits typed now change nothing: the rows are not on screen.
    burst_at(&mut h, t0 + (mid + 0.6) / fps, &trial_keys(&[5; 10]));
    assert!(csv_rows(&data.join("P13.csv")).is_empty());
    assert_eq!(at(&mut h, t0 + d + 0.1), [None, None], "the blank");
    assert_eq!(at(&mut h, t0 + d + 0.2 + 0.5 / fps), [None, Some(0)]);
    assert_eq!(
        at(&mut h, t0 + d + 0.2 + (mid + 0.5) / fps),
        [None, Some(n / 2)]
    );
    // After the showing: the second's last frame held, the rows there.
    assert_eq!(at(&mut h, t0 + 2.0 * d + 0.3), [None, Some(n - 1)]);
    step_at(&mut h, t0 + 2.0 * d + 0.35);
    assert!(
        h.query_by_label("Next").is_some(),
        "no rows after the showing"
    );
    burst_at(&mut h, t0 + 2.0 * d + 0.4, &trial_keys(&[2; 10]));
    assert_eq!(logged_ratings(&data.join("P13.csv")), vec![vec![-1; 10]]);
    let meta = metadata(&data.join("P13.json"));
    let r = &meta["sessions"][0]["presentation"][0];
    assert_eq!(r["mode"], "sequential");
    assert_eq!(r["views"][0]["frames_due"], n as u64);
    assert_eq!(r["views"][1]["frames_due"], n as u64);
}

#[test]
fn rate_during_shows_the_rows_of_a_sequential_trial_at_once() {
    let f = fixture(|t| {
        four_trials(t).replace(
            "side_by_side = true      # first stimulus on the left",
            "side_by_side = false\nrate_during = true",
        )
    });
    let mut h = harness(f.config);
    set_up(&mut h, "P14");
    burst(&mut h, &[egui::Key::Enter]);
    load_at(&mut h, 10.0);
    step_at(&mut h, 10.01);
    step_at(&mut h, 10.02);
    assert!(h.query_by_label("Next").is_some());
}

#[test]
fn unsynchronised_views_each_follow_their_own_clock() {
    let (n, fps) = baked_timing();
    let f = fixture(|t| {
        four_trials(t).replace(
            "synchronised = true      # both animations start together and loop in step",
            "synchronised = false",
        )
    });
    let mut h = harness(f.config);
    set_up(&mut h, "P15");
    burst(&mut h, &[egui::Key::Enter]);
    // The views start when each one's frames arrive; step until both have.
    let mut t = 20.0;
    let t0 = Instant::now();
    while !h.state().stimuli_loaded() {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "stimuli never loaded"
        );
        std::thread::sleep(Duration::from_millis(2));
        t += 0.001;
        step_at(&mut h, t);
    }
    let clocks = h.state().view_clocks().expect("clocks");
    for dt in [0.0, 1.5 / fps, 3.5 / fps] {
        let now = t + dt;
        let drawn = {
            step_at(&mut h, now);
            h.state().last_drawn
        };
        for v in 0..2 {
            let start = clocks[v].expect("started");
            let want = (((now - start) * fps).floor() as usize).min(n - 1);
            assert_eq!(drawn[v], Some(want), "view {v} at {now} (started {start})");
        }
    }
}

/// Writes `id`'s whole schedule into `data` through the session's own log, each judgement
/// `rate(first, second, word pair)`.
fn log_participant(
    experiment: &Experiment,
    data: &Path,
    id: &str,
    rate: impl Fn(usize, usize, usize) -> i32,
) {
    let participant = lacelab_session::ParticipantId::new(id).expect("id");
    let schedule = lacelab_session::Schedule::new(experiment, &participant).expect("schedule");
    let (mut log, _) = lacelab_session::ResponseLog::open(
        data,
        experiment,
        &schedule,
        &lacelab_session::ParticipantInfo::default(),
    )
    .expect("log");
    for t in schedule.trials() {
        let ratings: Vec<i32> = (0..experiment.word_pairs().len())
            .map(|w| rate(t.first, t.second, w))
            .collect();
        log.append(&ratings, None).expect("append");
    }
}

#[test]
fn the_experimenter_window_shows_scale_values_pooled_over_every_participant_of_the_data_folder() {
    let f = fixture(no_practice);
    let data = f.config.data_dir.clone();
    let experiment = f.config.experiment.clone().expect("experiment");
    // Two participants who see the stimuli alike in direction but not in strength: the pooled
    // values differ from either one's.
    let rating = |gain: f64| {
        move |a: usize, b: usize, w: usize| {
            let d = gain * (a as f64 - b as f64) * if w.is_multiple_of(2) { 0.4 } else { -0.25 };
            let jitter = ((a * 7 + b * 3 + w) % 3) as f64 - 1.0;
            (d + 0.6 * jitter).round().clamp(-2.0, 2.0) as i32
        }
    };
    log_participant(&experiment, &data, "P01", rating(1.0));
    log_participant(&experiment, &data, "P02", rating(0.5));

    // The values the window must show, computed apart from it: both CSVs as one file.
    let text_of = |id: &str| std::fs::read_to_string(data.join(format!("{id}.csv"))).expect("csv");
    let (a, b) = (text_of("P01"), text_of("P02"));
    let both = format!("{a}{}", b.split_once('\n').expect("header").1);
    let read = lacelab_analysis::ReadOptions::default();
    let stimuli: Vec<String> = experiment.stimuli().iter().map(|s| s.id.clone()).collect();
    let analyse = |text: &str| {
        let responses =
            lacelab_analysis::parse_responses_csv(text.as_bytes(), "both", &read).expect("parse");
        let scheffe = lacelab_analysis::analyse(
            &responses,
            &lacelab_analysis::AnalysisOptions {
                method: Some(lacelab_analysis::Method::Ura),
                stimuli: Some(stimuli.clone()),
                force_least_squares: false,
            },
        )
        .expect("analyse");
        let (ordinal, _) = lacelab_analysis::fit_scaling(
            &responses,
            &stimuli,
            lacelab_analysis::Scaling::Ordinal,
            &lacelab_analysis::ScalingOptions {
                profile: false,
                ..Default::default()
            },
        )
        .expect("ordinal");
        (responses.judgements.len(), scheffe, ordinal)
    };
    let (n, scheffe, ordinal) = analyse(&both);
    let (_, alone, _) = analyse(&a);
    let wp = &experiment.word_pairs()[0].id;
    let pooled = scheffe.word_pair(wp).expect("word pair");
    let clm = ordinal.iter().find(|o| o.word_pair == *wp).expect("fit");
    let fmt = |v: Option<f64>| format!("{:+.3}", v.expect("shown"));
    assert_ne!(
        fmt(pooled.scale_values["S1"]),
        fmt(alone.word_pair(wp).expect("wp").scale_values["S1"]),
        "the two participants must differ for this test to tell pooling apart"
    );

    let mut h = harness(f.config);
    h.key_press_modifiers(egui::Modifiers::CTRL | egui::Modifiers::SHIFT, egui::Key::E);
    h.run_steps(3);
    assert!(
        h.query_by_label(&format!(
            "Scale values so far: 2 participants, {n} judgements"
        ))
        .is_some(),
        "no pooled scale values in the experimenter window"
    );
    assert!(
        h.query_by_label(&format!(
            "yardstick Y(0.05) = {:.3} (bar)",
            pooled.yardstick.at_05.expect("yardstick")
        ))
        .is_some(),
        "the yardstick of both participants"
    );
    for id in &stimuli {
        for (what, v) in [
            ("Scheffé", pooled.scale_values[id]),
            ("ordinal", clm.scale_values[id]),
        ] {
            assert!(
                h.query_by_label(&fmt(v)).is_some(),
                "{what} value {} of {id} not shown",
                fmt(v)
            );
        }
    }
}
