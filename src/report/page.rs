//! The report page: [`render_report_html`] turns a [`ReportInput`] into one
//! self-contained HTML5 document (inline CSS, images as `data:` URIs, no
//! script, no URL).

use std::fmt::Write as _;

use super::base64::data_uri;
use super::escape::escape_html as esc;
use super::legend::{css_gradient, ticks};
use super::{CheckState, ReportCheck, ReportInput};

/// The page's style sheet (inline; system fonts only, nothing fetched).
const STYLE: &str = "\
body{font-family:system-ui,'DejaVu Sans',Arial,sans-serif;margin:0;background:#f4f5f7;color:#141414}\
main{max-width:1120px;margin:0 auto;padding:16px 24px 40px}\
h1{font-size:28px;margin:8px 0 4px}\
h2{font-size:20px;margin:28px 0 8px;border-bottom:2px solid #d0d4da;padding-bottom:4px}\
section{background:#fff;border-radius:6px;padding:4px 16px 14px;margin-top:14px}\
table{border-collapse:collapse;width:100%}\
th,td{text-align:left;padding:5px 8px;border-bottom:1px solid #e3e6ea}\
th{background:#eef0f3}\
td.num{text-align:right;font-variant-numeric:tabular-nums}\
dl.meta{display:grid;grid-template-columns:max-content 1fr;gap:4px 18px;margin:8px 0}\
dl.meta dt{font-weight:bold}\
dl.meta dd{margin:0}\
.warnings{background:#fff3cd;border:2px solid #e0a800;border-radius:6px;padding:8px 16px}\
.warnings li{margin:4px 0;font-weight:bold;color:#6b4a00}\
.ok{color:#0a6b2d;font-weight:bold}\
.fail{color:#b00020;font-weight:bold}\
tr.failed td{background:#fde7ea}\
.notchecked{color:#5f6670;font-weight:bold}\
tr.not-checked td{color:#5f6670;background:#f1f2f4}\
img.renders{width:100%;height:auto;display:block;border:1px solid #d0d4da}\
.legend{margin:14px auto 4px;width:600px;max-width:100%}\
.legend .bar{height:22px;border:1px solid #555}\
.legend .ticks{position:relative;height:22px}\
.legend .ticks span{position:absolute;transform:translateX(-50%);top:2px;font-size:14px}\
.legend .ticks span::before{content:'';position:absolute;left:50%;top:-4px;height:4px;border-left:1px solid #141414}\
.legend .caption{text-align:center;font-size:14px;margin-top:4px}\
.note{color:#555;font-size:14px}\
footer{margin-top:24px;color:#555;font-size:13px}";

/// The report page for `input` (module docs of [`crate::report`] list the
/// sections). Every string from data is HTML-escaped; the only embedded
/// resource is the preview PNG as a `data:image/png;base64` URI.
pub fn render_report_html(input: &ReportInput) -> String {
    let mut h = String::with_capacity(64 * 1024 + input.preview_png.map_or(0, |p| p.len() * 4 / 3));
    let title = match &input.session_id {
        Some(id) => format!("Body scan report — {}", esc(id)),
        None => "Body scan report".to_string(),
    };
    h.push_str("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    h.push_str(
        "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; \
         img-src data:; style-src 'unsafe-inline'\">\n",
    );
    h.push_str("<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n");
    let _ = writeln!(h, "<title>{title}</title>");
    let _ = writeln!(h, "<style>{STYLE}</style>\n</head>\n<body>\n<main>");
    let _ = writeln!(h, "<h1>{title}</h1>");
    header(&mut h, input);
    warnings(&mut h, &input.warnings);
    checks(&mut h, &input.checks);
    fit_checks(&mut h, &input.fit_checks);
    measurements(&mut h, input);
    renders(&mut h, input);
    fit_quality(&mut h, input);
    timings(&mut h, input);
    let _ = writeln!(
        h,
        "<footer>Made by scanbooth {} on {}. This page holds personal body data: \
         hand it to the customer only, and delete it with the session \
         (<code>scanbooth session purge</code>).</footer>",
        esc(&input.software_version),
        esc(&input.generated_utc)
    );
    h.push_str("</main>\n</body>\n</html>\n");
    h
}

fn header(h: &mut String, input: &ReportInput) {
    h.push_str("<section id=\"header\">\n<dl class=\"meta\">\n");
    let mut row = |k: &str, v: &str| {
        let _ = writeln!(h, "<dt>{k}</dt><dd>{}</dd>", esc(v));
    };
    row(
        "Session",
        input
            .session_id
            .as_deref()
            .unwrap_or("— (a fit of a cloud)"),
    );
    row("Input", &input.input);
    if let Some(c) = &input.capture {
        row("Captured", &c.created_utc);
    }
    row("Report made", &input.generated_utc);
    row("Software", &format!("scanbooth {}", input.software_version));
    let m = &input.model;
    row(
        "Body model",
        &format!(
            "{} encoding, {} components, {} training bodies, built {} ({})",
            m.encoding, m.components, m.instances, m.build_date, m.source
        ),
    );
    h.push_str("</dl>\n</section>\n");
}

fn warnings(h: &mut String, list: &[String]) {
    h.push_str("<section id=\"warnings\">\n<h2>Warnings</h2>\n");
    if list.is_empty() {
        h.push_str("<p class=\"ok\">No warnings.</p>\n");
    } else {
        h.push_str("<div class=\"warnings\"><ul>\n");
        for w in list {
            let _ = writeln!(h, "<li class=\"warning\">⚠ {}</li>", esc(w));
        }
        h.push_str("</ul></div>\n");
    }
    h.push_str("</section>\n");
}

/// The quality checks: a summary line (how many passed, failed, were not
/// checked) and one row per check, each in its own state.
fn checks(h: &mut String, list: &[ReportCheck]) {
    check_section(
        h,
        "checks",
        "Quality checks",
        list,
        "No quality checks were run for this capture.",
    );
}

/// The fit's self-check, in the same form as the quality checks.
fn fit_checks(h: &mut String, list: &[ReportCheck]) {
    if !list.is_empty() {
        check_section(h, "fit-checks", "Fit self-check", list, "");
    }
}

fn check_section(h: &mut String, id: &str, title: &str, list: &[ReportCheck], none: &str) {
    let _ = writeln!(h, "<section id=\"{id}\">\n<h2>{title}</h2>");
    if list.is_empty() {
        let _ = writeln!(h, "<p class=\"note\">{none}</p>");
    } else {
        let count = |state| list.iter().filter(|c| c.state == state).count();
        let mut summary = format!(
            "{} of {} checks passed",
            count(CheckState::Passed),
            list.len()
        );
        for (state, what) in [
            (CheckState::Failed, "failed"),
            (CheckState::NotChecked, "not checked"),
        ] {
            if count(state) > 0 {
                let _ = write!(summary, ", {} {what}", count(state));
            }
        }
        let _ = writeln!(
            h,
            "<p>{summary}.</p>\n<table>\n\
             <tr><th>Check</th><th>Result</th><th>Message</th></tr>"
        );
        for c in list {
            let (class, verdict) = match c.state {
                CheckState::Passed => ("passed", "<span class=\"ok\">✔ passed</span>"),
                CheckState::Failed => ("failed", "<span class=\"fail\">✘ failed</span>"),
                CheckState::NotChecked => (
                    "not-checked",
                    "<span class=\"notchecked\">– not checked</span>",
                ),
            };
            let _ = writeln!(
                h,
                "<tr class=\"check {class}\"><td>{}</td><td>{verdict}</td><td>{}</td></tr>",
                esc(&c.name),
                esc(&c.message)
            );
        }
        h.push_str("</table>\n");
    }
    h.push_str("</section>\n");
}

fn measurements(h: &mut String, input: &ReportInput) {
    let _ = writeln!(
        h,
        "<section id=\"measurements\">\n<h2>Measurements</h2>\n\
         <p class=\"note\">Taken on the fitted body in the standard pose \
         (definitions version {}).</p>\n<table>\n\
         <tr><th>Measurement</th><th>ISO 8559-1</th><th>mm</th><th>cm</th></tr>",
        input.measurements.definitions_version
    );
    for m in &input.measurements.measurements {
        let mm = m.value_m * 1e3;
        let _ = writeln!(
            h,
            "<tr class=\"measurement\"><td>{}</td><td>{}</td>\
             <td class=\"num\">{mm:.1}</td><td class=\"num\">{:.1}</td></tr>",
            esc(m.name),
            esc(m.iso_8559_1.unwrap_or("—")),
            mm / 10.0
        );
    }
    h.push_str("</table>\n</section>\n");
}

fn renders(h: &mut String, input: &ReportInput) {
    h.push_str("<section id=\"renders\">\n<h2>Front, side and back</h2>\n");
    match input.preview_png {
        Some(png) => {
            let _ = writeln!(
                h,
                "<img class=\"renders\" alt=\"the fitted body from the front, the side and the \
                 back, scan points coloured by their distance to it\" src=\"{}\">",
                data_uri("image/png", png)
            );
        }
        None => h.push_str("<p class=\"note\">No render available.</p>\n"),
    }
    let range_mm = input.distance_range_m * 1000.0;
    let _ = write!(
        h,
        "<div class=\"legend\" id=\"legend\">\n<div class=\"bar\" style=\"background:{}\"></div>\n\
         <div class=\"ticks\">",
        css_gradient(input.distance_range_m)
    );
    for t in ticks(input.distance_range_m) {
        let _ = write!(
            h,
            "<span style=\"left:{:.2}%\">{}</span>",
            100.0 * t.fraction,
            t.label
        );
    }
    let _ = writeln!(
        h,
        "</div>\n<div class=\"caption\">Scan point colour: distance to the fitted body in mm \
         (green on the surface, red {} mm or more).</div>\n</div>\n</section>",
        super::legend::format_mm(range_mm)
    );
}

fn fit_quality(h: &mut String, input: &ReportInput) {
    let r = input.residuals;
    h.push_str("<section id=\"fit\">\n<h2>Fit quality</h2>\n<table>\n");
    let mut row = |k: &str, v: String| {
        let _ = writeln!(h, "<tr><td>{k}</td><td class=\"num\">{v}</td></tr>");
    };
    row("Scan points", format!("{}", r.scan_points));
    row(
        "Scan → body distance, mean",
        format!("{:.1} mm", r.scan_to_model_mean * 1e3),
    );
    row(
        "Scan → body distance, median",
        format!("{:.1} mm", r.scan_to_model_median * 1e3),
    );
    row(
        "Scan → body distance, 95th percentile",
        format!("{:.1} mm", r.scan_to_model_p95 * 1e3),
    );
    row(
        "Inliers",
        format!(
            "{:.1} % within {:.0} mm",
            100.0 * r.inlier_fraction,
            r.inlier_threshold * 1e3
        ),
    );
    row(
        "Body → scan distance, mean",
        format!("{:.1} mm", r.model_to_scan_mean * 1e3),
    );
    row(
        "Body → scan distance, 95th percentile",
        format!("{:.1} mm", r.model_to_scan_p95 * 1e3),
    );
    h.push_str("</table>\n</section>\n");
}

fn timings(h: &mut String, input: &ReportInput) {
    h.push_str("<section id=\"timings\">\n<h2>Capture and processing</h2>\n");
    if let Some(c) = &input.capture {
        h.push_str("<table>\n");
        let mut row = |k: &str, v: String| {
            let _ = writeln!(h, "<tr><td>{k}</td><td class=\"num\">{}</td></tr>", esc(&v));
        };
        row("Session status", c.status.clone());
        row(
            "Cameras",
            format!("{} recorded of {} in the rig", c.cameras, c.rig_cameras),
        );
        row(
            "Shot",
            format!(
                "{} of {} ({} frames)",
                c.shot + 1,
                c.shots,
                c.frames_in_shot
            ),
        );
        if !c.missing_cameras.is_empty() {
            let ids: Vec<String> = c.missing_cameras.iter().map(u16::to_string).collect();
            row("Cameras missing in the shot", ids.join(", "));
        }
        if let Some(s) = c.frame_spread_ms {
            row("Cameras fired within", format!("{s:.1} ms"));
        }
        if let Some(s) = c.recording_ms {
            row("Recording, first to last frame", format!("{s:.0} ms"));
        }
        row("Captured with", format!("scanbooth {}", c.software_version));
        for e in &c.camera_events {
            row("Camera event", e.clone());
        }
        h.push_str("</table>\n");
    }
    if let Some(m) = input.merge {
        let _ = writeln!(
            h,
            "<p>Views merged: {} points; camera agreement {:.1} mm → {:.1} mm RMS \
             ({} Gauss-Newton iterations).</p>",
            m.merged_points, m.before.inlier_rmse_mm, m.after.inlier_rmse_mm, m.iterations
        );
    }
    h.push_str("<table>\n<tr><th>Processing stage</th><th>Time</th></tr>\n");
    for s in &input.processing {
        let _ = writeln!(
            h,
            "<tr class=\"timing\"><td>{}</td><td class=\"num\">{:.0} ms</td></tr>",
            esc(&s.stage),
            s.ms
        );
    }
    h.push_str("</table>\n</section>\n");
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::ResidualStats;
    use crate::measure::{Kind, Measurement, Measurements};
    use crate::report::{CaptureSummary, ModelSummary, StageTime};

    fn measurements() -> Measurements {
        Measurements {
            definitions_version: 2,
            measurements: vec![
                Measurement {
                    id: "stature",
                    name: "Stature",
                    iso_8559_1: Some("height"),
                    kind: Kind::Height,
                    value_m: 1.6591,
                    max_allowable_error_m: 0.004,
                },
                Measurement {
                    id: "waist_girth",
                    name: "Waist <girth> & co",
                    iso_8559_1: None,
                    kind: Kind::Girth,
                    value_m: 0.8234,
                    max_allowable_error_m: 0.009,
                },
            ],
        }
    }

    fn residuals() -> ResidualStats {
        ResidualStats {
            scan_points: 12345,
            scan_to_model_mean: 0.0042,
            scan_to_model_median: 0.0031,
            scan_to_model_p95: 0.0123,
            inlier_fraction: 0.934,
            inlier_threshold: 0.02,
            model_to_scan_mean: 0.0061,
            model_to_scan_median: 0.0040,
            model_to_scan_p95: 0.0191,
        }
    }

    fn page(
        session_id: &str,
        warnings: Vec<String>,
        checks: Vec<ReportCheck>,
        png: Option<&[u8]>,
    ) -> String {
        let m = measurements();
        let r = residuals();
        render_report_html(&ReportInput {
            session_id: Some(session_id.to_string()),
            input: format!("session /booth/{session_id}, shot 0"),
            generated_utc: "2026-12-14T05:00:00Z".into(),
            software_version: "0.1.0".into(),
            model: ModelSummary {
                encoding: "local".into(),
                components: 30,
                instances: 100,
                build_date: "2026-12-01".into(),
                source: "synthetic".into(),
            },
            measurements: &m,
            residuals: &r,
            preview_png: png,
            distance_range_m: 0.02,
            processing: vec![
                StageTime {
                    stage: "merge".into(),
                    ms: 1640.4,
                },
                StageTime {
                    stage: "fit".into(),
                    ms: 270.0,
                },
            ],
            capture: Some(CaptureSummary {
                session_id: session_id.to_string(),
                created_utc: "2026-12-13T20:21:47Z".into(),
                status: "complete".into(),
                software_version: "0.1.0".into(),
                rig_cameras: 6,
                cameras: 6,
                shot: 0,
                shots: 1,
                frames_in_shot: 6,
                missing_cameras: vec![],
                frame_spread_ms: Some(2.5),
                recording_ms: Some(2.5),
                camera_events: vec!["camera 3 stalled before shot 0".into()],
            }),
            merge: None,
            warnings,
            checks,
            fit_checks: Vec::new(),
        })
    }

    #[test]
    fn a_session_id_with_a_script_tag_is_escaped_everywhere() {
        let id = "<script>alert('x')</script>";
        let html = page(id, vec![], vec![], None);
        assert!(!html.contains("<script"), "unescaped markup in:\n{html}");
        assert!(
            html.contains("Body scan report — &lt;script&gt;alert(&#39;x&#39;)&lt;/script&gt;"),
            "{html}"
        );
        // The measurement name from data is escaped too.
        assert!(
            html.contains("<td>Waist &lt;girth&gt; &amp; co</td>"),
            "{html}"
        );
    }

    #[test]
    fn the_page_fetches_nothing_and_inlines_the_png() {
        let png = [0x89u8, b'P', b'N', b'G', 1, 2, 3];
        let html = page("demo", vec![], vec![], Some(&png));
        assert!(!html.contains("http://") && !html.contains("https://"));
        assert!(!html.contains("<script") && !html.contains("<link"));
        assert!(html.contains("default-src 'none'"));
        assert!(
            html.contains("src=\"data:image/png;base64,iVBORwECAw==\""),
            "{html}"
        );
        assert_eq!(html.matches("<img ").count(), 1);
        let none = page("demo", vec![], vec![], None);
        assert!(none.contains("No render available."));
        assert!(!none.contains("<img "));
    }

    #[test]
    fn measurements_are_rows_in_mm_and_cm() {
        let html = page("demo", vec![], vec![], None);
        assert_eq!(html.matches("<tr class=\"measurement\">").count(), 2);
        assert!(
            html.contains(
                "<td>Stature</td><td>height</td><td class=\"num\">1659.1</td><td class=\"num\">165.9</td>"
            ),
            "{html}"
        );
        assert!(html.contains("<td>—</td><td class=\"num\">823.4</td><td class=\"num\">82.3</td>"));
        // Fit quality and timings, in mm and ms.
        assert!(html.contains("<td class=\"num\">4.2 mm</td>"));
        assert!(html.contains("93.4 % within 20 mm"));
        assert!(html.contains("<td>merge</td><td class=\"num\">1640 ms</td>"));
        assert!(html.contains("<td class=\"num\">2.5 ms</td>"));
        assert!(html.contains("camera 3 stalled before shot 0"));
    }

    #[test]
    fn warnings_are_highlighted() {
        let html = page("demo", vec![], vec![], None);
        assert!(html.contains("No warnings."));
        assert!(html.contains("No quality checks were run"));
        let html = page(
            "demo",
            vec!["only 60 % of the scan <near> the body".into()],
            vec![],
            None,
        );
        assert!(html.contains("<div class=\"warnings\">"));
        assert!(
            html.contains(
                "<li class=\"warning\">⚠ only 60 % of the scan &lt;near&gt; the body</li>"
            )
        );
        assert!(!html.contains("No warnings."));
    }

    #[test]
    fn checks_are_listed_passed_failed_or_not_checked_each_in_its_own_state() {
        let check = |name: &str, state, message: &str| ReportCheck {
            name: name.into(),
            state,
            message: message.into(),
        };
        let html = page(
            "demo",
            vec![],
            vec![
                check(
                    "whole body in view",
                    CheckState::Passed,
                    "head and feet seen",
                ),
                check(
                    "arms away from the body",
                    CheckState::Failed,
                    "retake: arms against the body",
                ),
                check(
                    "standing still",
                    CheckState::NotChecked,
                    "only one shot: stillness needs two consecutive shots",
                ),
            ],
            None,
        );
        assert!(
            html.contains("<p>1 of 3 checks passed, 1 failed, 1 not checked.</p>"),
            "{html}"
        );
        assert!(html.contains(
            "<tr class=\"check passed\"><td>whole body in view</td><td><span class=\"ok\">✔ passed</span></td><td>head and feet seen</td></tr>"
        ));
        assert!(html.contains(
            "<tr class=\"check failed\"><td>arms away from the body</td><td><span class=\"fail\">✘ failed</span></td><td>retake: arms against the body</td></tr>"
        ));
        assert!(html.contains(
            "<tr class=\"check not-checked\"><td>standing still</td><td><span class=\"notchecked\">– not checked</span></td><td>only one shot: stillness needs two consecutive shots</td></tr>"
        ));
        // One pass mark: the check that ran and passed.
        assert_eq!(html.matches("✔ passed").count(), 1);
        assert_eq!(html.matches("✘ failed").count(), 1);
        // Grey: the not-checked row and tag have their own colour.
        assert!(html.contains(".notchecked{color:#5f6670"));
        assert!(html.contains("tr.not-checked td{color:#5f6670"));
        // All passed: no failed or not-checked counts.
        let all = page(
            "demo",
            vec![],
            vec![check("whole body in view", CheckState::Passed, "seen")],
            None,
        );
        assert!(all.contains("<p>1 of 1 checks passed.</p>"), "{all}");
    }

    #[test]
    fn the_legend_uses_the_preview_ramp_and_range() {
        let html = page("demo", vec![], vec![], None);
        assert!(html.contains(&format!("style=\"background:{}\"", css_gradient(0.02))));
        for (label, left) in [("0", "0.00"), ("10", "50.00"), ("20", "100.00")] {
            assert!(
                html.contains(&format!("<span style=\"left:{left}%\">{label}</span>")),
                "{label}"
            );
        }
        assert!(html.contains("red 20 mm or more"));
    }
}
