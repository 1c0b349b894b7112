//! The config file: the shipped default passes `config check`, and each kind of mistake is an error
//! naming the key and the problem.

mod safety_common;

use std::io::Write as _;

use hrc_guard::safety::{ConfigError, config_check};
use safety_common::config_text;

fn default_path() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../systemd/hrc-guard.toml")
}

#[test]
fn shipped_default_config_checks() {
    let summary = config_check(&default_path()).expect("the shipped default is valid");
    // The summary names what a technician verifies: the robot, S_p, every zone and camera.
    for needle in ["OK", "robot: base", "S_p = ", "robot_reach", "material_rack", "approach", "cam04", "gpiochip0"] {
        assert!(summary.contains(needle), "summary lacks {needle}:\n{summary}");
    }
}

#[test]
fn config_check_reads_a_file_and_reports_missing_ones() {
    let mut f = tempfile::NamedTempFile::new().unwrap();
    f.write_all(config_text("").as_bytes()).unwrap();
    assert!(config_check(f.path()).unwrap().contains("cameras: 4 (at least 2 usable)"));
    let missing = f.path().with_extension("absent");
    assert!(matches!(config_check(&missing), Err(ConfigError::Io { .. })));
}

/// An edit of the config text.
type Edit = dyn Fn(&str) -> String;

#[test]
fn mistakes_name_the_key_and_the_problem() {
    let base = config_text("");
    // (what is wrong, edit of the test config, text the error must contain)
    let cases: &[(&str, &Edit, &str)] = &[
        ("typo in a key", &|s| s.replace("reach_m = 1.0", "reach_n = 1.0"), "reach_n"),
        ("missing key", &|s| s.replace("stop_time_ms = 300", ""), "stop_time_ms"),
        ("negative reach", &|s| s.replace("reach_m = 1.0", "reach_m = -1.0"), "`robot.reach_m`: must be > 0"),
        ("v_h below ISO", &|s| format!("{s}\n[separation]\nv_h_mps = 1.2"), "`separation.v_h_mps`"),
        ("k too small", &|s| format!("{s}\n[separation]\nz_d_k_sigma = 1.0"), "`separation.z_d_k_sigma`"),
        ("unknown section", &|s| format!("{s}\n[robots]\nx = 1"), "robots"),
        (
            "unstable camera path",
            &|s| s.replace("/dev/v4l/by-id/usb-cam3-video-index0", "/dev/video2"),
            "`cameras.camera[2].device`",
        ),
        ("duplicate camera", &|s| s.replace("usb-cam3", "usb-cam2").replace("\"c3\"", "\"c2\""), "`cameras.camera[2]`"),
        ("min usable too high", &|s| s.replace("min_usable = 2", "min_usable = 5"), "`cameras.min_usable`"),
        (
            "no outputs",
            &|s| s.replace("[outputs.can]\ninterface = \"can0\"\nid = 0x180\nperiod_ms = 20", "[outputs]"),
            "at least one",
        ),
        ("CAN id too large", &|s| s.replace("id = 0x180", "id = 0x900"), "`outputs.can.id`"),
        (
            "bad zone kind",
            &|s| {
                format!(
                    "{s}\n[[zones]]\nname = \"a\"\nkind = \"danger\"\nshape = \"box\"\nmin_m = [0,0,0]\nmax_m = [1,1,1]"
                )
            },
            "`zones[0].kind`",
        ),
        (
            "inverted box",
            &|s| {
                format!(
                    "{s}\n[[zones]]\nname = \"a\"\nkind = \"stop\"\nshape = \"box\"\nmin_m = [0.0,0.0,0.0]\nmax_m = [1.0,-1.0,1.0]"
                )
            },
            "`zones[0].max_m`",
        ),
        (
            "cylinder without radius",
            &|s| {
                format!(
                    "{s}\n[[zones]]\nname = \"a\"\nkind = \"warn\"\nshape = \"cylinder\"\ncenter_m = [0.0, 0.0]\nz_min_m = 0.0\nz_max_m = 1.0"
                )
            },
            "`zones[0].radius_m`",
        ),
        (
            "reserved zone name",
            &|s| {
                format!(
                    "{s}\n[[zones]]\nname = \"robot_reach\"\nkind = \"stop\"\nshape = \"box\"\nmin_m = [0.0,0.0,0.0]\nmax_m = [1.0,1.0,1.0]"
                )
            },
            "`zones[0].name`",
        ),
        (
            "unknown activity",
            &|s| format!("{s}\n[[rules]]\nactivity = \"dancing\"\naction = \"stop\""),
            "`rules[0].activity`",
        ),
        (
            "margin rule without margin",
            &|s| format!("{s}\n[[rules]]\nactivity = \"lifting\"\naction = \"margin\""),
            "`rules[0].action`",
        ),
        ("bad restart mode", &|s| format!("{s}\n[interlock]\nrestart = \"sometimes\""), "sometimes"),
        ("zero clear time", &|s| format!("{s}\n[interlock]\nclear_time_ms = 0"), "`interlock.clear_time_ms`"),
        ("not TOML", &|s| format!("{s}\n[robot"), "TOML parse error"),
    ];
    for (what, edit, needle) in cases {
        let text = edit(&base);
        assert_ne!(text, base, "{what}: the edit changed nothing");
        let err = hrc_guard::safety::SafetyConfig::from_toml_str(&text, "site.toml").expect_err(what).to_string();
        assert!(err.starts_with("site.toml"), "{what}: {err}");
        assert!(err.contains(needle), "{what}: `{needle}` not in: {err}");
    }
}

#[test]
fn absent_rules_get_the_defaults_and_an_empty_list_none() {
    let with_defaults = safety_common::config("");
    assert_eq!(with_defaults.rules.len(), 5);
    // A top-level key must come before the first table.
    let text = format!("rules = []\n{}", config_text(""));
    let none = hrc_guard::safety::SafetyConfig::from_toml_str(&text, "t").unwrap();
    assert!(none.rules.is_empty());
}
