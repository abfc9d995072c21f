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
