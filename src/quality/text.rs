//! The gate's verdicts as an operator reads them in a terminal: one line per
//! check with its tag — `ok`, `RETAKE` or `not checked` — the check's name
//! and what was found (for a check that did not run, the reason), the retake
//! advice under a failed check, and the verdict line last.
//!
//! ```text
//!   ok          whole body in view: head and feet seen (…)
//!   RETAKE      no camera blocked: camera 3 is blocked (…)
//!               → remove what is in front of the camera (…), then retake
//!   not checked standing still: only one shot: stillness needs two consecutive shots
//! quality: RETAKE (failed: no camera blocked; not checked: standing still)
//! ```
//!
//! With colour (an interactive terminal): `ok` green, `RETAKE` and its advice
//! red, a check that was not run grey from tag to reason. A check that was
//! not run never carries the pass tag.

use super::{QualityReport, Verdict};

/// ANSI: green, red, grey (bright black), reset.
const GREEN: &str = "\x1b[32m";
const RED: &str = "\x1b[31m";
const GREY: &str = "\x1b[90m";
const RESET: &str = "\x1b[0m";

/// Width of the tag column (`not checked` and a space).
const TAG_WIDTH: usize = 11;

/// The terminal tag of a verdict.
pub fn verdict_tag(verdict: Verdict) -> &'static str {
    match verdict {
        Verdict::Pass => "ok",
        Verdict::Fail => "RETAKE",
        Verdict::NotChecked => "not checked",
    }
}

/// The lines of `report` for a terminal (module docs), without trailing
/// newlines; `color` adds the ANSI colours.
pub fn terminal_lines(report: &QualityReport, color: bool) -> Vec<String> {
    let paint = |code: &str, text: String| {
        if color {
            format!("{code}{text}{RESET}")
        } else {
            text
        }
    };
    let mut lines = Vec::new();
    for c in &report.checks {
        let tag = format!("{:<TAG_WIDTH$}", verdict_tag(c.verdict));
        let text = format!("{}: {}", c.id.title(), c.message);
        lines.push(match c.verdict {
            Verdict::Pass => format!("  {} {text}", paint(GREEN, tag)),
            Verdict::Fail => format!("  {} {text}", paint(RED, tag)),
            Verdict::NotChecked => format!("  {}", paint(GREY, format!("{tag} {text}"))),
        });
        if let Some(r) = &c.retake {
            let advice = format!("→ {r}");
            lines.push(format!("  {:TAG_WIDTH$} {}", "", paint(RED, advice)));
        }
    }
    lines.push(report.verdict_line());
    lines
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::quality::{Check, CheckId};

    fn check(id: CheckId, verdict: Verdict, message: &str, retake: Option<&str>) -> Check {
        Check {
            id,
            verdict,
            message: message.into(),
            retake: retake.map(str::to_string),
            figures: Vec::new(),
        }
    }

    /// A report with every state: passed, failed (with its advice), not checked.
    fn every_state() -> QualityReport {
        QualityReport::from_checks(
            vec![
                check(
                    CheckId::BodyInView,
                    Verdict::Pass,
                    "head and feet seen",
                    None,
                ),
                check(
                    CheckId::CamerasClear,
                    Verdict::Fail,
                    "camera 3 is blocked",
                    Some("remove what is in front of the camera"),
                ),
                check(
                    CheckId::StandingStill,
                    Verdict::NotChecked,
                    "only one shot: stillness needs two consecutive shots",
                    None,
                ),
            ],
            Vec::new(),
        )
    }

    #[test]
    fn each_state_has_its_own_tag_and_not_checked_gives_its_reason() {
        let lines = terminal_lines(&every_state(), false);
        assert_eq!(
            lines,
            vec![
                "  ok          whole body in view: head and feet seen",
                "  RETAKE      no camera blocked: camera 3 is blocked",
                "              → remove what is in front of the camera",
                "  not checked standing still: only one shot: stillness needs two consecutive shots",
                "quality: RETAKE (failed: no camera blocked; not checked: standing still)",
            ]
        );
    }

    #[test]
    fn colours_pass_green_retake_red_and_not_checked_grey_throughout() {
        let lines = terminal_lines(&every_state(), true);
        assert_eq!(
            lines[0],
            "  \x1b[32mok         \x1b[0m whole body in view: head and feet seen"
        );
        assert_eq!(
            lines[1],
            "  \x1b[31mRETAKE     \x1b[0m no camera blocked: camera 3 is blocked"
        );
        assert_eq!(
            lines[3],
            "  \x1b[90mnot checked standing still: only one shot: stillness needs two consecutive shots\x1b[0m"
        );
        // No pass colour or tag on the line of the check that did not run.
        assert!(!lines[3].contains(GREEN) && !lines[3].contains(" ok "));
    }
}
