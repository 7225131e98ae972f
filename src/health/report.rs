//! The text form of a [`RigCheckReport`]: one table row per camera, then
//! every finding that is not ok with what to do, then the rig verdict.

use std::fmt;

use super::{RigCheckReport, Verdict};

fn or_dash(v: Option<String>) -> String {
    v.unwrap_or_else(|| "-".to_string())
}

impl fmt::Display for RigCheckReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "rig check of `{}` ({} cameras) from {}",
            self.rig,
            self.cameras.len(),
            self.source
        )?;
        writeln!(
            f,
            "{:<6}  {:<7}  {:>6}  {:>6}  {:>11}  {:>8}  {:>7}  what to do",
            "camera", "verdict", "frames", "fps", "floor y mm", "tilt °", "scale"
        )?;
        for c in &self.cameras {
            let floor = c.floor.as_ref();
            let todo = match c.worst() {
                Some(w) if w.verdict != Verdict::Ok => {
                    if w.action.is_empty() {
                        w.message.clone()
                    } else {
                        w.action.clone()
                    }
                }
                _ => "-".to_string(),
            };
            writeln!(
                f,
                "{:<6}  {:<7}  {:>6}  {:>6}  {:>11}  {:>8}  {:>7}  {}",
                c.camera,
                c.verdict.as_str(),
                c.frames,
                or_dash(c.fps.map(|v| format!("{v:.1}"))),
                or_dash(floor.map(|m| format!("{:+.0}", m.floor_height_m * 1000.0))),
                or_dash(floor.map(|m| format!("{:.1}", m.tilt_deg))),
                or_dash(floor.map(|m| format!("{:.3}", m.scale_ratio))),
                todo
            )?;
        }
        let mut problems = self
            .cameras
            .iter()
            .flat_map(|c| c.findings.iter().map(move |x| (c.camera, x)))
            .filter(|(_, x)| x.verdict != Verdict::Ok)
            .peekable();
        if problems.peek().is_some() {
            writeln!(f)?;
        }
        for (camera, x) in problems {
            write!(f, "camera {camera}: {}: {}", x.verdict.as_str(), x.message)?;
            if x.action.is_empty() {
                writeln!(f)?;
            } else {
                writeln!(f, "\n  do: {}", x.action)?;
            }
        }
        if let Some(d) = self.cameras.iter().find_map(|c| c.drift.as_ref()) {
            writeln!(
                f,
                "calibrated with the target on {}{}; drift per camera (floor turn °, height mm): {}",
                d.calibrated,
                d.age_days
                    .map(|a| format!(" ({a:.0} days ago)"))
                    .unwrap_or_default(),
                self.cameras
                    .iter()
                    .map(|c| {
                        let d = c.drift.as_ref();
                        match (
                            d.and_then(|d| d.floor_turn_deg),
                            d.and_then(|d| d.floor_height_change_mm),
                        ) {
                            (Some(t), Some(h)) => format!("{} {t:.2}° {h:+.1}", c.camera),
                            _ => format!("{} -", c.camera),
                        }
                    })
                    .collect::<Vec<_>>()
                    .join(", ")
            )?;
        }
        if !self.unknown_cameras.is_empty() {
            writeln!(
                f,
                "ignored: the source streams camera(s) {:?}, which the rig does not have",
                self.unknown_cameras
            )?;
        }
        let failed = self.count(Verdict::Fail);
        let warned = self.count(Verdict::Warning);
        write!(
            f,
            "\nrig: {} ({} ok, {} warning, {} fail)",
            match self.verdict {
                Verdict::Ok => "OK",
                Verdict::Warning => "OK with warnings",
                Verdict::Fail => "FAIL: do not scan until fixed",
            },
            self.cameras.len() - failed - warned,
            warned,
            failed
        )
    }
}
