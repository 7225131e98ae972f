//! docs/errors.md is the catalogue of the errors a user sees. Every entry
//! there (a line `- «pattern» (exit N) — …`) has a trigger here that makes
//! the real binary print it, and every trigger has an entry: the two lists
//! must be equal, each trigger's stderr must match its pattern (`…` stands
//! for any text, the pieces in between must appear in order) and its exit
//! code must be the documented one.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_scanbooth"))
}

fn run(args: &[&str], cwd: &Path) -> Output {
    bin().args(args).current_dir(cwd).output().unwrap()
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> String {
    std::fs::write(dir.join(name), bytes).unwrap();
    name.to_string()
}

fn info(dir: &Path, name: &str, bytes: &[u8]) -> Output {
    let f = write(dir, name, bytes);
    run(&["info", &f], dir)
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let p = e.path();
        if p.is_dir() {
            copy_dir(&p, &to.join(e.file_name()));
        } else {
            std::fs::copy(&p, to.join(e.file_name())).unwrap();
        }
    }
}

/// A copy of the tiny fixture session in `dir/name`, its manifest edited by `edit`.
fn tiny_session(dir: &Path, name: &str, edit: impl FnOnce(&mut serde_json::Value)) -> String {
    let to = dir.join(name);
    copy_dir(&root().join("fixtures/sessions/tiny"), &to);
    let m = to.join("session.json");
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&m).unwrap()).unwrap();
    edit(&mut v);
    std::fs::write(&m, serde_json::to_vec_pretty(&v).unwrap()).unwrap();
    name.to_string()
}

fn rig_with(dir: &Path, name: &str, edit: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(root().join("calib/booth6.json")).unwrap()).unwrap();
    edit(&mut v);
    write(dir, name, &serde_json::to_vec_pretty(&v).unwrap())
}

const PLY_XYZ: &str = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n\
property float y\nproperty float z\n";

type Trigger = fn(&Path) -> Output;

/// An ASCII PLY of a 1.7 m column standing on y = 0, elliptic in cross-section,
/// widening from 0.2 m at the floor to 0.38 m at 1.55 m and 0.16 m wide
/// above (a head: so its head end is known), its points scaled by `scale` and moved by `place`; normals
/// only when `scale` is 1 (a cloud in metres from a tool that exports them).
fn column_ply(scale: f32, place: fn([f32; 3]) -> [f32; 3]) -> String {
    let normals = scale == 1.0;
    let mut rows = Vec::new();
    for i in 0..120 {
        let y = (i as f32 + 0.5) / 120.0 * 1.7;
        let half = if y < 1.55 {
            0.10 + 0.10 * y / 1.7
        } else {
            0.08
        };
        // Points spaced evenly along each ring (about 1.6 cm apart).
        let ring = (std::f32::consts::TAU * half / 0.016).round() as usize;
        for k in 0..ring {
            let a = std::f32::consts::TAU * k as f32 / ring as f32;
            let p = place([half * a.cos(), y, 0.7 * half * a.sin()]).map(|v| v * scale);
            let o = place([0.0, 0.0, 0.0]);
            let q = place([a.cos(), 0.0, a.sin()]);
            let n = [q[0] - o[0], q[1] - o[1], q[2] - o[2]];
            rows.push(if normals {
                format!("{} {} {} {} {} {}", p[0], p[1], p[2], n[0], n[1], n[2])
            } else {
                format!("{} {} {}", p[0], p[1], p[2])
            });
        }
    }
    let mut t = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n",
        rows.len()
    );
    if normals {
        t.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    }
    t.push_str("end_header\n");
    t.push_str(&rows.join("\n"));
    t.push('\n');
    t
}

/// (pattern exactly as in docs/errors.md, trigger).
const TRIGGERS: &[(&str, Trigger)] = &[
    ("…: no such file or folder", |d| {
        run(&["info", "missing.ply"], d)
    }),
    (
        "…: unknown kind `.xyz`: expected a session folder, .ply, .obj, .png, a rig .json or a model file",
        |d| info(d, "cloud.xyz", b"0 0 0\n"),
    ),
    (
        "…: empty file (expected a PLY header starting with `ply`)",
        |d| info(d, "empty.ply", b""),
    ),
    (
        "…: the header declares … `vertex` elements needing at least … bytes, but only … bytes follow the header (truncated file?)",
        |d| {
            info(
                d,
                "cut.ply",
                format!("{PLY_XYZ}end_header\n0 0 0\n").as_bytes(),
            )
        },
    ),
    ("…: the header declares no `vertex` element", |d| {
        info(
                d,
                "faces.ply",
                b"ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n",
            )
    }),
    (
        "…: … vertices have NaN or infinite coordinates (first: vertex …)",
        |d| {
            let mut b =
                b"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float x\n\
property float y\nproperty float z\nend_header\n"
                    .to_vec();
            for v in [f32::NAN, 0.0, 0.0] {
                b.extend_from_slice(&v.to_le_bytes());
            }
            info(d, "nan.ply", &b)
        },
    ),
    (
        "…: face … references vertex … but there are … vertices",
        |d| {
            let text = format!(
                "{PLY_XYZ}element face 1\nproperty list uchar int vertex_indices\nend_header\n\
0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n"
            );
            info(d, "face.ply", text.as_bytes())
        },
    ),
    (
        "…:2: face index … refers to nothing: … defined before this line",
        |d| info(d, "idx.obj", b"v 0 0 0\nf 1 2 3\n"),
    ),
    (
        "…:2: face index 0 is invalid (OBJ indices start at 1)",
        |d| info(d, "zero.obj", b"v 0 0 0\nf 0 1 1\n"),
    ),
    ("…:1: `v` expects three numbers x y z, found `…`", |d| {
        info(d, "short.obj", b"v 0 0\n")
    }),
    ("…: face has more than 65536 vertices", |d| {
        let mut t = String::from("v 0 0 0\nf");
        for _ in 0..70_000 {
            t.push_str(" 1");
        }
        info(d, "big.obj", t.as_bytes())
    }),
    ("…: not a valid PNG: …", |d| {
        info(d, "text.png", b"this is not a PNG")
    }),
    (
        "…: PNG colour type is 8-bit RGB, expected 16-bit grayscale",
        |d| info(d, "photo.png", &common::png_header(2, 8, 4, 4)),
    ),
    (
        "…: PNG header declares 100000x100000 pixels, accepted are 1 to 100000000 pixels",
        |d| info(d, "huge.png", &common::png_header(0, 16, 100_000, 100_000)),
    ),
    ("…:1:…: …EOF while parsing…", |d| {
        let f = write(d, "cut.json", b"{\"version\": 1,");
        run(&["calib", "check", &f], d)
    }),
    (
        "rig calibration file …: No such file or directory…",
        |d| run(&["calib", "check", "nowhere.json"], d),
    ),
    (
        "cameras[2].camera_to_world: not a rigid transform: …expected a row-major 4×4 rigid transform (orthonormal rotation, det +1, last row 0 0 0 1)",
        |d| {
            let f = rig_with(d, "sheared.json", |v| {
                v["cameras"][2]["camera_to_world"][0][1] = serde_json::json!(0.3);
            });
            run(&["calib", "check", &f], d)
        },
    ),
    (
        "cameras[4].fx: focal length must be > 0 px and finite, got -1",
        |d| {
            let f = rig_with(d, "fx.json", |v| {
                v["cameras"][4]["fx"] = serde_json::json!(-1.0)
            });
            run(&["calib", "check", &f], d)
        },
    ),
    (
        "version: the rig has `target`, a field of format version 2; expected version 2, got 1",
        |d| {
            let f = rig_with(d, "v1.json", |v| {
                v["target"] = serde_json::json!({"ball_diameter": 0.2});
            });
            run(&["calib", "check", &f], d)
        },
    ),
    (
        "target.ball_diameter: ball diameter must be in [0.05, 1] m, got 20",
        |d| {
            let f = rig_with(d, "cm.json", |v| {
                v["version"] = serde_json::json!(2);
                v["target"] = serde_json::json!({"ball_diameter": 20.0});
            });
            run(&["calib", "check", &f], d)
        },
    ),
    (
        "…session.json: rig.cameras[0].width is 160, the rig file says 640: record with this rig's cameras, or pass the rig they belong to",
        |d| {
            let s = root().join("fixtures/sessions/tiny");
            run(
                &[
                    "calib",
                    "target",
                    s.to_str().unwrap(),
                    "--rig",
                    "booth6",
                    "--out",
                    "o.json",
                ],
                d,
            )
        },
    ),
    (
        "calib target refused: the ball positions do not constrain 6 cameras:…camera 0: saw the ball together with another camera at 1 position(s); need at least 4, spread over its view",
        |d| {
            let s = root().join("fixtures/sessions/tiny");
            run(
                &[
                    "calib",
                    "target",
                    s.to_str().unwrap(),
                    "--rig",
                    "booth6-160x120",
                    "--out",
                    "o.json",
                ],
                d,
            )
        },
    ),
    (
        "…: no session.json: not a session folder (or recording crashed before its first manifest)",
        |d| {
            std::fs::create_dir_all(d.join("photos")).unwrap();
            run(&["merge", "photos", "--out", "m.ply"], d)
        },
    ),
    (
        "…session.json: field `format_version` is 7, this build reads version 1 only",
        |d| {
            let s = tiny_session(d, "future", |v| v["format_version"] = serde_json::json!(7));
            run(&["merge", &s, "--out", "m.ply"], d)
        },
    ),
    (
        "…: invalid session, … problem(s):…crc32 … differs from the manifest's …",
        |d| {
            let s = tiny_session(d, "damaged", |_| {});
            let f = d.join(&s).join("cam0/000000.depth.png");
            let mut b = std::fs::read(&f).unwrap();
            let n = b.len();
            b[n - 20] ^= 0xff;
            std::fs::write(&f, b).unwrap();
            run(&["merge", &s, "--out", "m.ply"], d)
        },
    ),
    ("…: --shot 99: the session has 2 shot(s)", |d| {
        let s = root().join("fixtures/sessions/tiny");
        run(
            &[
                "merge",
                s.to_str().unwrap(),
                "--shot",
                "99",
                "--out",
                "m.ply",
            ],
            d,
        )
    }),
    (
        "…: already exists and is not an empty folder; refusing to mix sessions",
        |d| {
            std::fs::create_dir_all(d.join("used")).unwrap();
            std::fs::write(d.join("used/notes.txt"), b"x").unwrap();
            let rig = root().join("calib/booth6-160x120.json");
            let body = root().join("fixtures/sessions/demo/ground_truth/body.ply");
            run(
                &[
                    "capture",
                    "--rig",
                    rig.to_str().unwrap(),
                    "--simulate",
                    body.to_str().unwrap(),
                    "--shots",
                    "1",
                    "--out",
                    "used",
                ],
                d,
            )
        },
    ),
    ("--seconds 0: expected a positive number", |d| {
        run(&["capture", "--seconds=0", "--seed", "1", "--out", "x"], d)
    }),
    (
        "…: magic bytes …, expected \"SBMODEL\\0\" (not a scanbooth model file)",
        |d| {
            let mut b = b"XBMODEL\0".to_vec();
            b.extend_from_slice(&[0u8; 40]);
            info(d, "fake.sbmodel", &b)
        },
    ),
    (
        "…: checksum mismatch: stored CRC-32 …, contents give … (the file is corrupt)",
        |d| {
            let seed = root().join("fuzz/seeds/model_file/pca2x4.sbmodel");
            let mut b = std::fs::read(seed).unwrap();
            let n = b.len();
            b[n - 12] ^= 0x55;
            info(d, "flipped.sbmodel", &b)
        },
    ),
    (
        "…: truncated: 20 bytes, expected 28 (preamble and checksum)",
        |d| {
            let seed = root().join("fuzz/seeds/model_file/pca2x4.sbmodel");
            let b = std::fs::read(seed).unwrap();
            info(d, "cut.sbmodel", &b[..20])
        },
    ),
    (
        "…: `[0].vertex`: vertex 99999999 does not exist (the template has 13380 vertices)",
        |d| {
            let lm = write(
                d,
                "lm.json",
                br#"[{"vertex": 99999999, "point": [0, 1, 0]}]"#,
            );
            let body = root().join("fixtures/sessions/demo/ground_truth/body.ply");
            run(
                &[
                    "register",
                    "--target",
                    body.to_str().unwrap(),
                    "--landmarks",
                    &lm,
                    "--out",
                    "r.ply",
                ],
                d,
            )
        },
    ),
    (
        "…session.json: field `format` is \"holiday\", expected \"scanbooth-session\"",
        |d| {
            std::fs::create_dir_all(d.join("trip")).unwrap();
            std::fs::write(d.join("trip/session.json"), br#"{"format": "holiday"}"#).unwrap();
            run(&["session", "purge", "--yes", "trip"], d)
        },
    ),
    (
        "…session.json: field `rig.cameras[0].width` is 160; expected 640 as in the rig file … (a session must be recorded with the same cameras)",
        |d| {
            let s = root().join("fixtures/sessions/tiny");
            let rig = root().join("calib/booth6.json");
            run(
                &[
                    "calib",
                    "refine",
                    s.to_str().unwrap(),
                    "--rig",
                    rig.to_str().unwrap(),
                    "--out",
                    "o.json",
                ],
                d,
            )
        },
    ),
    ("shot: …: shot 5: the session has 2 shot(s)", |d| {
        let s = root().join("fixtures/sessions/tiny");
        run(
            &["replay", s.to_str().unwrap(), "--shot", "5", "--out", "o"],
            d,
        )
    }),
    (
        "…flat.ply: only 3 points: too few for a body (expected thousands)",
        |d| {
            let f = write(
                d,
                "flat.ply",
                format!("{PLY_XYZ}end_header\n0 0 0\n1 0 0\n0 1 0\n").as_bytes(),
            );
            run(&["fit", &f, "--out", "o"], d)
        },
    ),
    (
        "…column-mm.ply: the body is … units tall: looks like millimetres: pass `--units mm`",
        |d| {
            let f = write(d, "column-mm.ply", column_ply(1000.0, |p| p).as_bytes());
            run(&["fit", &f, "--out", "o"], d)
        },
    ),
    (
        "…column-cm.ply: the body is … units tall: looks like centimetres: pass `--units cm`",
        |d| {
            let f = write(d, "column-cm.ply", column_ply(100.0, |p| p).as_bytes());
            run(&["fit", &f, "--out", "o"], d)
        },
    ),
    (
        "…column-down.ply: the body stands upside down (head towards −Y): not in the booth frame (+Y up, floor at y = 0) — pass `--up -y`",
        |d| {
            let f = write(
                d,
                "column-down.ply",
                column_ply(1.0, |[x, y, z]| [-x, -y, z]).as_bytes(),
            );
            run(&["fit", &f, "--out", "o"], d)
        },
    ),
    (
        "…column-zup.ply: the body lies along Z (head towards Z), not in the booth frame (+Y up, floor at y = 0) — pass `--up z`",
        |d| {
            let f = write(
                d,
                "column-zup.ply",
                column_ply(1.0, |[x, y, z]| [x, -z, y]).as_bytes(),
            );
            run(&["fit", &f, "--out", "o"], d)
        },
    ),
    (
        "…column-camera.ply: the body leans 13° from +Y: not in the booth frame (+Y up, floor at y = 0) — pass `--up auto` (and `--floor auto`); no floor near y = 0 (the soles are at y = … m): not in the booth frame (+Y up, floor at y = 0) — pass `--floor auto`",
        |d| {
            // Floor at −1.09 m, tilted 13° about X: a cloud left in a camera's frame.
            let f = write(
                d,
                "column-camera.ply",
                column_ply(1.0, |[x, y, z]| {
                    let (s, c) = 13f32.to_radians().sin_cos();
                    let y = y - 1.09;
                    [x, c * y - s * z, s * y + c * z]
                })
                .as_bytes(),
            );
            run(&["fit", &f, "--out", "o"], d)
        },
    ),
    (
        "…column.ply: the fit was refused after … tries: residuals: … (check that the cloud is one person standing in the booth, world frame, +Y up, floor at y = 0, and that every camera saw them); what the fit found is in …: preview.png and fit.json (verdict `rejected`, every check)",
        |d| {
            // A 1.7 m column widening upwards, in the booth frame, with
            // normals: the checks pass, but it is not a person.
            let f = write(d, "column.ply", column_ply(1.0, |p| p).as_bytes());
            run(&["fit", &f, "--out", "o"], d)
        },
    ),
    (
        "only 2 of 6 cameras are usable; a body needs at least 3: camera 0: …: no frame of camera 0 in shot 0; camera 2: … camera 3: … camera 5: …",
        |d| {
            let s = tiny_session(d, "four-missing", |m| {
                let shot = &mut m["shots"][0];
                let frames = shot["frames"].as_array_mut().unwrap();
                frames.retain(|f| f["camera"] == 1 || f["camera"] == 4);
                shot["complete"] = serde_json::json!(false);
                shot["missing"] = serde_json::json!([0, 2, 3, 5]);
            });
            run(&["replay", &s, "--out", "o"], d)
        },
    ),
    (
        "--break \"spin:1\": expected missing:CAM, scale:CAM*FACTOR, scale:CAM/FACTOR or rotate:CAM@DEGREES",
        |d| {
            run(
                &[
                    "synth", "session", "--empty", "--break", "spin:1", "--out", "x",
                ],
                d,
            )
        },
    ),
    (
        "rig check: expected_fps = 0: expected a positive number of frames per second",
        |d| {
            let s = root().join("fixtures/sessions/tiny");
            run(
                &[
                    "rig",
                    "check",
                    "--session",
                    s.to_str().unwrap(),
                    "--fps",
                    "0",
                ],
                d,
            )
        },
    ),
];

/// `…`-separated pieces of `pattern` appear in `text` in order.
fn matches(pattern: &str, text: &str) -> bool {
    let mut rest = text;
    for piece in pattern.split('…').filter(|p| !p.is_empty()) {
        match rest.find(piece) {
            Some(i) => rest = &rest[i + piece.len()..],
            None => return false,
        }
    }
    true
}

/// (pattern, exit code) of every catalogue entry.
fn catalogue() -> Vec<(String, i32)> {
    let text = std::fs::read_to_string(root().join("docs/errors.md")).unwrap();
    text.lines()
        .filter_map(|l| l.strip_prefix("- «"))
        .map(|l| {
            let (pattern, rest) = l.split_once('»').expect("an entry closes its «pattern»");
            let code = rest
                .trim_start()
                .strip_prefix("(exit ")
                .and_then(|r| r.split_once(')'))
                .and_then(|(c, _)| c.parse().ok())
                .unwrap_or_else(|| panic!("entry «{pattern}» has no (exit N)"));
            (pattern.to_string(), code)
        })
        .collect()
}

#[test]
fn every_catalogue_entry_has_a_trigger_and_every_trigger_an_entry() {
    let doc: Vec<String> = catalogue().into_iter().map(|(p, _)| p).collect();
    let ours: Vec<String> = TRIGGERS.iter().map(|(p, _)| p.to_string()).collect();
    for p in &doc {
        assert!(ours.contains(p), "docs/errors.md «{p}» has no trigger here");
    }
    for p in &ours {
        assert!(doc.contains(p), "trigger «{p}» is not in docs/errors.md");
    }
    assert!(doc.len() >= 25, "{} entries", doc.len());
}

#[test]
fn every_catalogue_entry_is_what_the_binary_prints() {
    let codes: std::collections::BTreeMap<String, i32> = catalogue().into_iter().collect();
    let tmp = tempfile::tempdir().unwrap();
    for (k, (pattern, trigger)) in TRIGGERS.iter().enumerate() {
        let dir = tmp.path().join(format!("t{k}"));
        std::fs::create_dir_all(&dir).unwrap();
        let o = trigger(&dir);
        let out = format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(matches(pattern, &out), "«{pattern}» not in:\n{out}");
        let want = codes.get(*pattern).copied().unwrap_or(-1);
        assert_eq!(o.status.code(), Some(want), "«{pattern}»:\n{out}");
    }
}

/// A refused fit leaves what it found for the operator: the best fit's
/// preview over the scan and fit.json with the verdict, every check and
/// every try; no body or measurement file that could be taken for the
/// customer's.
#[test]
fn a_refused_fit_writes_its_diagnostic_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let f = write(d, "column.ply", column_ply(1.0, |p| p).as_bytes());
    let o = run(&["fit", &f, "--out", "o"], d);
    assert_eq!(o.status.code(), Some(2));
    let out = d.join("o");
    let png = std::fs::read(out.join("preview.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let fit: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("fit.json")).unwrap()).unwrap();
    assert_eq!(fit["verdict"], "rejected");
    let checks = fit["checks"]["checks"].as_array().unwrap();
    let ids: Vec<&str> = checks.iter().map(|c| c["id"].as_str().unwrap()).collect();
    assert_eq!(
        ids,
        [
            "residuals",
            "stature",
            "floor",
            "facing",
            "left_right",
            "limbs_on_scan",
            "scan_explained"
        ]
    );
    assert_eq!(checks[0]["verdict"], "fail");
    assert!(fit["checks"]["passed"] == false);
    let attempts = fit["attempts"].as_array().unwrap();
    assert!(attempts.len() >= 2, "{attempts:?}");
    assert_eq!(attempts.iter().filter(|a| a["kept"] == true).count(), 1);
    assert!(
        fit["error"]
            .as_str()
            .unwrap()
            .contains("the fit was refused after")
    );
    for absent in ["body.ply", "measurements.json", "report.html"] {
        assert!(
            !out.join(absent).exists(),
            "{absent} written for a refused fit"
        );
    }
}
