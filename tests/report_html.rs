//! `report.html` of the demo replay: written beside the
//! other outputs, self-contained (the preview PNG inlined bit-exact, no URL,
//! no script), the customer's 15 measurements in it — and, ignored in a
//! plain `cargo test` and run by .ci/test, opened in headless Chromium
//! (Debian package `chromium`): the screenshot has the window's size, is not
//! blank, shows the render's and the legend's colours, the browser logs no
//! console message (a blocked fetch or a script error would be one), and the
//! DOM it built has the measurement rows — and, the demo being one shot, the
//! "standing still" check shown as not checked, with its reason and no pass
//! mark.
//!
//! The replay runs once per test binary (about 3 s optimised); both tests
//! share its output folder.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use scanbooth::render::ramp::ramp_color;
use scanbooth::report::base64::encode_base64;

/// The window Chromium renders into (px).
const WINDOW: (u32, u32) = (1200, 3000);
/// Longest a Chromium run may take before the test fails.
const CHROMIUM_TIMEOUT: Duration = Duration::from_secs(60);

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The demo session replayed once (embedded default model) into a folder
/// under the target's test scratch space; returns the output folder.
fn demo_outputs() -> &'static Path {
    &demo_replay().0
}

/// The replay's stdout (the operator's terminal lines).
fn demo_stdout() -> &'static str {
    &demo_replay().1
}

fn demo_replay() -> &'static (PathBuf, String) {
    static OUT: OnceLock<(PathBuf, String)> = OnceLock::new();
    OUT.get_or_init(|| {
        let base = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("report_html");
        let _ = std::fs::remove_dir_all(&base);
        std::fs::create_dir_all(&base).unwrap();
        let out = base.join("demo");
        let o = Command::new(env!("CARGO_BIN_EXE_scanbooth"))
            .arg("replay")
            .arg(root().join("fixtures/sessions/demo"))
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert_eq!(
            o.status.code(),
            Some(0),
            "replay failed:\n{}\n{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        (out, String::from_utf8_lossy(&o.stdout).into_owned())
    })
}

/// The reason the gate gives for not checking stillness on one shot.
const ONE_SHOT: &str = "only one shot";

/// The demo session has one shot: "standing still" cannot be checked, and
/// the terminal, fit.json and report.html each say so — never a pass.
#[test]
fn the_one_shot_demo_says_standing_still_was_not_checked_everywhere() {
    let out = demo_outputs();
    // Terminal (not a tty here: no colour).
    let line = demo_stdout()
        .lines()
        .find(|l| l.contains("standing still:"))
        .unwrap_or_else(|| panic!("no stillness line:\n{}", demo_stdout()));
    assert!(line.starts_with("  not checked standing still: "), "{line}");
    assert!(line.contains(ONE_SHOT), "{line}");
    assert!(
        demo_stdout().contains("not checked: standing still"),
        "{}",
        demo_stdout()
    );
    // fit.json.
    let fit: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("fit.json")).unwrap()).unwrap();
    let still = fit["quality"]["checks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["id"] == "standing_still")
        .unwrap();
    assert_eq!(still["verdict"], "not_checked", "{still}");
    assert!(
        still["message"].as_str().unwrap().contains(ONE_SHOT),
        "{still}"
    );
    assert_eq!(
        fit["quality"]["not_checked"],
        serde_json::json!(["standing_still"])
    );
    // report.html as written.
    let html = report_html();
    let row = still_row(&html);
    assert!(row.starts_with("<tr class=\"check not-checked\">"), "{row}");
    assert!(
        row.contains("<span class=\"notchecked\">– not checked</span>"),
        "{row}"
    );
    assert!(row.contains(ONE_SHOT) && !row.contains('✔'), "{row}");
}

/// The `<tr>` … `</tr>` of the "standing still" check in `html`.
fn still_row(html: &str) -> &str {
    let at = html
        .find("<td>standing still</td>")
        .unwrap_or_else(|| panic!("no standing-still row in {html:.3000}"));
    let start = html[..at].rfind("<tr").unwrap();
    let end = at + html[at..].find("</tr>").unwrap() + "</tr>".len();
    &html[start..end]
}

fn report_html() -> String {
    std::fs::read_to_string(demo_outputs().join("report.html")).unwrap()
}

#[test]
fn the_demo_report_is_self_contained_with_the_preview_and_measurements() {
    let out = demo_outputs();
    let html = report_html();
    // No network: no URL at all, no script, no external style sheet.
    for needle in ["http://", "https://", "<script", "<link", "url("] {
        assert!(!html.contains(needle), "report.html contains {needle:?}");
    }
    assert!(html.contains("Content-Security-Policy\" content=\"default-src 'none'"));
    // The preview PNG, inlined bit-exact.
    let png = std::fs::read(out.join("preview.png")).unwrap();
    let uri = format!("src=\"data:image/png;base64,{}\"", encode_base64(&png));
    assert!(html.contains(&uri), "preview.png is not inlined bit-exact");
    assert_eq!(html.matches("<img ").count(), 1);
    // The header, the 15 measurements, the fit quality and the timings.
    assert!(html.contains("<title>Body scan report — demo</title>"));
    assert!(html.contains("<dt>Captured</dt><dd>2026-12-13T20:21:47Z</dd>"));
    assert_eq!(html.matches("<tr class=\"measurement\">").count(), 15);
    assert!(html.contains("<td>Stature</td>"));
    assert!(html.contains("Scan → body distance, mean"));
    for stage in ["reading and merging the views", "model fit", "total"] {
        assert!(html.contains(&format!("<td>{stage}</td>")), "{stage}");
    }
    assert!(html.contains("<td>Cameras</td><td class=\"num\">6 recorded of 6 in the rig</td>"));
    // The same legend range as the preview (20 mm by default).
    assert!(html.contains("<span style=\"left:100.00%\">20</span>"));
    // Customer data: owner-only like the other outputs.
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(out.join("report.html"))
        .unwrap()
        .permissions()
        .mode()
        & 0o077;
    assert_eq!(mode, 0, "report.html is readable by others");
}

/// `chromium` or `chromium-browser` on the PATH.
fn chromium() -> PathBuf {
    for name in ["chromium", "chromium-browser"] {
        let ok = Command::new(name)
            .arg("--version")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if ok {
            return PathBuf::from(name);
        }
    }
    panic!(
        "headless Chromium not found (tried `chromium` and `chromium-browser`): \
         install the Debian package `chromium` (apt-get install -y chromium; .ci/test does it as root)"
    );
}

/// Runs Chromium headless on `page` with `extra` flags; returns (stdout,
/// stderr). Fails the test on a non-zero exit or after [`CHROMIUM_TIMEOUT`].
fn run_chromium(page: &Path, profile: &Path, extra: &[String]) -> (String, String) {
    let mut child = Command::new(chromium())
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--enable-logging=stderr",
            "--v=0",
            "--hide-scrollbars",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(extra)
        .arg(format!("file://{}", page.display()))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Drain the pipes on threads so a chatty browser cannot block on them.
    let mut so = child.stdout.take().unwrap();
    let mut se = child.stderr.take().unwrap();
    let t_out = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut so, &mut s).map(|_| s)
    });
    let t_err = std::thread::spawn(move || {
        let mut s = String::new();
        std::io::Read::read_to_string(&mut se, &mut s).map(|_| s)
    });
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if started.elapsed() > CHROMIUM_TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            panic!("Chromium did not finish within {CHROMIUM_TIMEOUT:?}");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let stdout = t_out.join().unwrap().unwrap_or_default();
    let stderr = t_err.join().unwrap().unwrap_or_default();
    assert!(status.success(), "Chromium failed ({status}):\n{stderr}");
    (stdout, stderr)
}

/// Pixels of `img` within `tol` of `rgb` in every channel.
fn count_near(img: &image::RgbImage, rgb: [u8; 3], tol: u8) -> usize {
    img.pixels()
        .filter(|p| (0..3).all(|k| p.0[k].abs_diff(rgb[k]) <= tol))
        .count()
}

#[test]
#[ignore = "needs headless Chromium (Debian package `chromium`); run by .ci/test"]
fn chromium_renders_the_demo_report_without_console_messages() {
    let page = demo_outputs().join("report.html");
    let scratch = tempfile::tempdir().unwrap();
    let shot = scratch.path().join("report.png");
    let started = Instant::now();
    let (_, stderr) = run_chromium(
        &page,
        &scratch.path().join("profile"),
        &[
            format!("--screenshot={}", shot.display()),
            format!("--window-size={},{}", WINDOW.0, WINDOW.1),
        ],
    );
    eprintln!(
        "chromium screenshot: {:.1} s",
        started.elapsed().as_secs_f64()
    );
    // A blocked request (CSP), a script error or a console call would each
    // be a CONSOLE line; the page has none of them.
    let console: Vec<&str> = stderr.lines().filter(|l| l.contains(":CONSOLE")).collect();
    assert!(
        console.is_empty(),
        "console messages:\n{}",
        console.join("\n")
    );

    let img = image::open(&shot)
        .unwrap_or_else(|e| panic!("{}: {e}", shot.display()))
        .to_rgb8();
    assert_eq!(img.dimensions(), WINDOW, "screenshot size");
    // Not blank: the luminance varies.
    let lum: Vec<f64> = img
        .pixels()
        .map(|p| 0.299 * f64::from(p.0[0]) + 0.587 * f64::from(p.0[1]) + 0.114 * f64::from(p.0[2]))
        .collect();
    let mean = lum.iter().sum::<f64>() / lum.len() as f64;
    let var = lum.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / lum.len() as f64;
    assert!(
        var > 100.0,
        "screenshot looks blank: luminance variance {var:.1}"
    );
    // The render's colours: scan points on the surface are the ramp's green,
    // and the legend runs through its yellow to its red.
    let (green, yellow, red) = (
        ramp_color(0.0, 0.02),
        ramp_color(0.01, 0.02),
        ramp_color(0.02, 0.02),
    );
    let (g, y, r) = (
        count_near(&img, green, 6),
        count_near(&img, yellow, 6),
        count_near(&img, red, 6),
    );
    eprintln!("screenshot: luminance variance {var:.0}; pixels green {g}, yellow {y}, red {r}");
    assert!(g > 500, "{g} green pixels (scan points on the body)");
    assert!(
        y > 50 && r > 50,
        "legend colours: {y} yellow, {r} red pixels"
    );
    // Keep the screenshot for the operator docs when asked to.
    if let Some(dest) = std::env::var_os("SCANBOOTH_REPORT_SCREENSHOT") {
        std::fs::copy(&shot, &dest).unwrap();
    }

    // The DOM Chromium built: every measurement row, the legend, the image.
    let (dom, stderr) = run_chromium(
        &page,
        &scratch.path().join("profile"),
        &["--dump-dom".to_string()],
    );
    assert!(!stderr.lines().any(|l| l.contains(":CONSOLE")), "{stderr}");
    assert_eq!(
        dom.matches("<tr class=\"measurement\">").count(),
        15,
        "{dom:.2000}"
    );
    assert!(dom.contains("id=\"legend\""));
    assert!(dom.contains("<img class=\"renders\""));
    eprintln!(
        "chromium, both runs: {:.1} s",
        started.elapsed().as_secs_f64()
    );
}

/// The page as Chromium built it (the DOM, not the file): the one-shot
/// demo's "standing still" row is in the not-checked state, grey, with its
/// reason and no pass mark, and the summary counts it apart.
#[test]
#[ignore = "needs headless Chromium (Debian package `chromium`); run by .ci/test"]
fn chromium_shows_the_one_shot_stillness_as_not_checked() {
    let page = demo_outputs().join("report.html");
    let scratch = tempfile::tempdir().unwrap();
    let (dom, stderr) = run_chromium(
        &page,
        &scratch.path().join("profile"),
        &["--dump-dom".to_string()],
    );
    assert!(!stderr.lines().any(|l| l.contains(":CONSOLE")), "{stderr}");
    let row = still_row(&dom);
    eprintln!("standing-still row in the DOM: {row}");
    assert!(row.starts_with("<tr class=\"check not-checked\">"), "{row}");
    assert!(
        row.contains("<span class=\"notchecked\">– not checked</span>"),
        "{row}"
    );
    assert!(row.contains(ONE_SHOT), "{row}");
    assert!(!row.contains("✔") && !row.contains("passed"), "{row}");
    // Grey: the style the browser applies to the row and its tag.
    assert!(
        dom.contains(".notchecked{color:#5f6670"),
        "not-checked style missing"
    );
    assert!(
        dom.contains("tr.not-checked td{color:#5f6670"),
        "not-checked row style missing"
    );
    // The summary counts the check that did not run apart from the passes.
    let quality = section(&dom, "checks");
    let rows = quality.matches("<tr class=\"check ").count();
    let passed = quality.matches("<tr class=\"check passed\">").count();
    assert_eq!(rows, 4, "four checks");
    assert!(
        quality.contains(&format!("<p>{passed} of 4 checks passed"))
            && quality.contains("1 not checked"),
        "{quality:.4000}"
    );
    // The fit's self-check has its own section, each check in its state.
    let fit = section(&dom, "fit-checks");
    assert_eq!(fit.matches("<tr class=\"check ").count(), 7, "{fit}");
    assert!(fit.contains("<td>limbs on scan</td>"), "{fit}");
    assert!(fit.contains("<td>scan explained</td>"), "{fit}");
    assert_eq!(
        fit.matches("<tr class=\"check failed\">").count(),
        0,
        "{fit}"
    );
}

/// The `<section id="ID">` of a page, up to its end.
fn section<'a>(dom: &'a str, id: &str) -> &'a str {
    let open = format!("<section id=\"{id}\">");
    let start = dom.find(&open).unwrap_or_else(|| panic!("no section {id}"));
    let rest = &dom[start..];
    &rest[..rest.find("</section>").unwrap_or(rest.len())]
}
