//! The demo's report opens in a browser: headless Chromium renders report.html (with the camera
//! PNGs and SVGs) to a screenshot, which must show the page's pictures, not a blank or broken
//! page. Skips, saying so, when Debian's `chromium` is not installed (.ci/run installs it).

use std::path::Path;
use std::process::Command;

fn chromium() -> Option<&'static str> {
    ["chromium", "chromium-browser"]
        .into_iter()
        .find(|c| Command::new(c).arg("--version").output().is_ok_and(|o| o.status.success()))
}

#[test]
fn report_renders_in_headless_chromium() {
    let Some(browser) = chromium() else {
        eprintln!(
            "SKIPPED report_renders_in_headless_chromium: no `chromium` on PATH (Debian: apt-get install chromium)"
        );
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("report");
    let run = Command::new(env!("CARGO_BIN_EXE_hrc-guard"))
        .args(["demo", "--max-frames", "60", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "demo failed (run scripts/provision-models?): {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let shot = dir.path().join("shot.png");
    let profile = dir.path().join("profile");
    let status = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--no-first-run",
            "--disable-sync",
            "--hide-scrollbars",
            "--window-size=1400,2600",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("--screenshot={}", shot.display()))
        .arg(format!("file://{}", out.join("report.html").display()))
        .output()
        .unwrap();
    assert!(shot.is_file(), "no screenshot: {}", String::from_utf8_lossy(&status.stderr));
    if let Ok(keep) = std::env::var("HRC_GUARD_KEEP_SCREENSHOT") {
        std::fs::copy(&shot, Path::new(&keep)).unwrap();
    }
    let img = image::open(&shot).unwrap().into_rgb8();
    assert_eq!(img.dimensions(), (1400, 2600));
    // The camera photos make a large share of the page neither white nor text-black, and the
    // skeletons add amber and blue.
    let total = (img.width() * img.height()) as usize;
    let coloured = img.pixels().filter(|p| {
        let [r, g, b] = p.0;
        let (mx, mn) = (r.max(g).max(b), r.min(g).min(b));
        mx > 40 && mn < 230 && (mx - mn > 25 || mx < 200)
    });
    let share = coloured.count() as f64 / total as f64;
    assert!(share > 0.10, "the page looks blank: {:.1} % coloured pixels", share * 100.0);
    let amber = img.pixels().filter(|p| p.0[0] > 220 && (150..=205).contains(&p.0[1]) && p.0[2] < 60).count();
    assert!(amber > 100, "no skeleton (amber) visible: {amber} px");
}
