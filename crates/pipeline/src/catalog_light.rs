//! The lights of a catalogue (`lacelab catalog --light L --light M …`): each checked before
//! anything is written or baked, and each given the folder under `stimuli/` its animations are
//! baked into. A preset's folder is its name (`window-noon`, `overcast`, `evening`); an image's
//! is `sky-<its file stem, made safe>-<hash of its canonical path>`, so a path with spaces or
//! other characters gives a plain folder name, and two images never share a folder.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use lacelab_render::{LightPreset, Lighting, Room};

/// One light of a catalogue.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CatalogLight {
    /// The light as the bake is given it (`BakeSettings::light`): a preset name, or the image's
    /// path as given on the command line (so a shared `--cache` matches `lacelab bake --light`).
    pub arg: String,
    /// Its folder under `stimuli/`: the preset's name, or `sky-<stem>-<hash>` for an image
    /// (ASCII letters, digits and `-` only).
    pub folder: String,
    /// How the pages name it: the preset's name, or `sky image <file name>` (never an absolute
    /// path, so the pages' bytes do not depend on where the files lie).
    pub label: String,
}

/// What makes two lights the same: a preset, or an image file by its canonical path.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Identity {
    Preset(LightPreset),
    Image(PathBuf),
}

/// Checks the lights given (`args`, in order) and names their folders. An unknown preset, a
/// missing or unreadable image and a light given twice (the same preset, or the same image file
/// under two spellings) are refused, naming the argument.
pub fn resolve_lights(args: &[String]) -> anyhow::Result<Vec<CatalogLight>> {
    let mut seen: Vec<(Identity, CatalogLight)> = Vec::with_capacity(args.len());
    for arg in args {
        let (identity, light) = resolve(arg)?;
        if let Some((_, first)) = seen.iter().find(|(i, _)| *i == identity) {
            anyhow::bail!(
                "--light {arg:?} is the same light as --light {:?}: give each light once",
                first.arg
            );
        }
        // Distinct lights get distinct folders unless two canonical paths share a stem and a
        // 64-bit hash; refused rather than baked into one folder.
        if let Some((_, other)) = seen.iter().find(|(_, l)| l.folder == light.folder) {
            anyhow::bail!(
                "--light {arg:?} and --light {:?} would share the folder stimuli/{}; rename one",
                other.arg,
                light.folder
            );
        }
        seen.push((identity, light));
    }
    Ok(seen.into_iter().map(|(_, l)| l).collect())
}

fn resolve(arg: &str) -> anyhow::Result<(Identity, CatalogLight)> {
    if let Some(preset) = LightPreset::from_name(arg) {
        let light = CatalogLight {
            arg: arg.to_owned(),
            folder: preset.name().to_owned(),
            label: preset.name().to_owned(),
        };
        return Ok((Identity::Preset(preset), light));
    }
    // The same check the bake makes, so a bad light stops the catalogue before its first bake
    // rather than after the other lights' animations.
    Lighting::from_arg(arg, Room::bundled()).with_context(|| format!("--light {arg:?}"))?;
    let path = Path::new(arg);
    let canonical = path
        .canonicalize()
        .with_context(|| format!("--light {arg:?}: resolving the image's path"))?;
    let name = path
        .file_name()
        .map_or_else(|| arg.to_owned(), |n| n.to_string_lossy().into_owned());
    let stem = path
        .file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    let light = CatalogLight {
        arg: arg.to_owned(),
        folder: image_folder(&stem, &canonical),
        label: format!("sky image {name}"),
    };
    Ok((Identity::Image(canonical), light))
}

/// `sky-<stem>-<hash>`: the stem lower-cased with every run of characters other than ASCII
/// letters and digits made one `-` (at most 40 characters; `image` when nothing is left), and
/// 16 hex digits of the 64-bit FNV-1a hash of the canonical path's bytes (stable across runs,
/// machines and compilers, unlike `std`'s hasher). No preset name starts with `sky-`.
fn image_folder(stem: &str, canonical: &Path) -> String {
    let mut safe = String::new();
    for c in stem.chars() {
        if c.is_ascii_alphanumeric() {
            safe.push(c.to_ascii_lowercase());
        } else if !safe.is_empty() && !safe.ends_with('-') {
            safe.push('-');
        }
        if safe.len() >= 40 {
            break;
        }
    }
    let safe = safe.trim_end_matches('-');
    let safe = if safe.is_empty() { "image" } else { safe };
    format!(
        "sky-{safe}-{:016x}",
        fnv1a(canonical.as_os_str().as_encoded_bytes())
    )
}

fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    fn strings(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| (*s).to_owned()).collect()
    }

    /// A small equirectangular PNG (8×4, one grey).
    fn sky_png(path: &Path) {
        lacelab_render::write_png(path, 8, 4, &[128u8; 8 * 4 * 4]).expect("write sky");
    }

    #[test]
    fn presets_keep_their_order_and_their_names_as_folders() {
        let lights =
            resolve_lights(&strings(&["overcast", "evening", "window-noon"])).expect("test");
        let folders: Vec<&str> = lights.iter().map(|l| l.folder.as_str()).collect();
        assert_eq!(folders, ["overcast", "evening", "window-noon"]);
    }

    #[test]
    fn an_unknown_preset_or_a_missing_file_is_refused_naming_it() {
        for bad in ["noon", "/no/such/sky.hdr"] {
            let e = resolve_lights(&strings(&["overcast", bad])).expect_err("test");
            assert!(
                format!("{e:#}").contains(&format!("--light {bad:?}")),
                "{e:#}"
            );
        }
        let e = resolve_lights(&strings(&["noon"])).expect_err("test");
        assert!(
            format!("{e:#}").contains("window-noon"),
            "lists the presets: {e:#}"
        );
    }

    #[test]
    fn a_file_that_is_no_image_is_refused_naming_it() {
        let dir = tempfile::tempdir().expect("test");
        let bad = dir.path().join("sky.hdr");
        std::fs::write(&bad, b"not an image").expect("test");
        let arg = bad.display().to_string();
        let e = resolve_lights(std::slice::from_ref(&arg)).expect_err("test");
        assert!(format!("{e:#}").contains(&arg), "{e:#}");
    }

    #[test]
    fn the_same_light_twice_is_refused_also_under_another_spelling() {
        let e = resolve_lights(&strings(&["overcast", "evening", "overcast"])).expect_err("test");
        assert!(e.to_string().contains("same light"), "{e}");
        let dir = tempfile::tempdir().expect("test");
        std::fs::create_dir(dir.path().join("skies")).expect("test");
        let sky = dir.path().join("skies/a.png");
        sky_png(&sky);
        let other = dir.path().join("skies/../skies/a.png");
        let e = resolve_lights(&[sky.display().to_string(), other.display().to_string()])
            .expect_err("test");
        assert!(e.to_string().contains("same light"), "{e}");
    }

    #[test]
    fn an_image_path_with_spaces_and_odd_characters_gets_a_safe_folder_of_its_own() {
        let dir = tempfile::tempdir().expect("test");
        let odd = ["my sky (1) ü&'\"#%.png", "MY-SKY-1.png"];
        let mut args = Vec::new();
        for name in odd {
            let path = dir.path().join(name);
            sky_png(&path);
            args.push(path.display().to_string());
        }
        // The same file name in another folder is another light.
        std::fs::create_dir(dir.path().join("b")).expect("test");
        let twin = dir.path().join("b").join(odd[0]);
        sky_png(&twin);
        args.push(twin.display().to_string());
        args.push("window-noon".into());
        let lights = resolve_lights(&args).expect("test");
        for l in &lights {
            assert!(
                !l.folder.is_empty()
                    && l.folder
                        .chars()
                        .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-'),
                "{l:?}"
            );
        }
        // "my sky (1) ü…" and "MY-SKY-1" make the same safe stem; the hash keeps them apart.
        for l in &lights[..3] {
            assert!(l.folder.starts_with("sky-my-sky-1-"), "{l:?}");
        }
        let folders: std::collections::BTreeSet<&str> =
            lights.iter().map(|l| l.folder.as_str()).collect();
        assert_eq!(folders.len(), lights.len(), "{lights:?}");
        assert_eq!(lights[0].label, format!("sky image {}", odd[0]));
        // The folder depends on the file, not on how its path was spelt.
        let again = resolve_lights(std::slice::from_ref(&args[0])).expect("test");
        assert_eq!(again[0].folder, lights[0].folder);
    }
}
