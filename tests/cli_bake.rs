//! `lacelab bake` on a machine without a display says nothing that reads like a failure: no
//! window-system probe prints to stderr (Mesa's Vulkan device-select layer asking Wayland for
//! the display's GPU printed `error: XDG_RUNTIME_DIR is invalid or not set in the environment.`
//! twice per adapter listing when that variable is unset).

use std::process::Command;

#[test]
fn a_headless_bake_prints_no_window_system_error() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let experiment = concat!(env!("CARGO_MANIFEST_DIR"), "/experiments/lace-curtain");
    let out = tmp.path().join("baked");
    let output = Command::new(env!("CARGO_BIN_EXE_lacelab"))
        .args([
            "bake", experiment, "--quick", "--size", "32x24", "--loop-s", "0.1",
        ])
        .arg("-o")
        .arg(&out)
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("NODEVICE_SELECT")
        .output()
        .expect("run lacelab bake");
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "bake failed:\n{stdout}\n{stderr}");
    assert!(out.join("manifest.json").is_file(), "{stdout}");
    assert!(
        !stderr.contains("XDG_RUNTIME_DIR"),
        "a window-system probe printed:\n{stderr}"
    );
    for line in stderr.lines().chain(stdout.lines()) {
        let lower = line.to_lowercase();
        assert!(
            !lower.starts_with("error") && !lower.contains("failed"),
            "reads like a failure: {line:?}\nstdout:\n{stdout}\nstderr:\n{stderr}"
        );
    }
}
