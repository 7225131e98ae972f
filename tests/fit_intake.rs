//! Careless clouds from elsewhere through `scanbooth fit`: the merged cloud
//! of the committed 320×240 session written in millimetres, centimetres, a
//! camera's frame (floor at −1.09 m, tilted 13°), y down, Z up, without
//! normals and with inward normals. Each gets its own message naming the
//! fix (exit 2 before any fit), and with the fix applied the fit is as good
//! as on the booth-frame cloud (the scan → body residuals, which do not
//! depend on the frame). Normals are fixed without an option. The cloud
//! turned half a turn about +Y (a customer with the back to the booth's
//! front) fits as well, with a warning.

use std::path::{Path, PathBuf};
use std::process::Command;

use glam::{DVec3, Vec3};
use scanbooth::geom::{PointCloud, RigidTransform};
use scanbooth::io::ply::{PlyEncoding, encode_cloud_ply};
use scanbooth::io::session::Session;
use scanbooth::register::multiview::merge_session_available;
use serde_json::Value;

fn merged() -> PointCloud {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/sessions/lowres-320");
    let session = Session::open(&dir).unwrap();
    let mut cloud =
        merge_session_available(&session, 0, &Default::default(), &Default::default(), 0)
            .unwrap()
            .output
            .cloud;
    cloud.camera_ids = None;
    cloud
}

fn write(dir: &Path, name: &str, cloud: &PointCloud) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(
        &path,
        encode_cloud_ply(cloud, PlyEncoding::BinaryLittleEndian).unwrap(),
    )
    .unwrap();
    path
}

/// `scanbooth fit CLOUD --out OUT ARGS…`: exit code, stdout + stderr, fit.json.
fn fit(cloud: &Path, out: &Path, args: &[&str]) -> (Option<i32>, String, Option<Value>) {
    let o = Command::new(env!("CARGO_BIN_EXE_scanbooth"))
        .arg("fit")
        .arg(cloud)
        .arg("--out")
        .arg(out)
        .args(args)
        .output()
        .unwrap();
    let fit_json = std::fs::read(out.join("fit.json"))
        .ok()
        .map(|b| serde_json::from_slice(&b).unwrap());
    let said = format!(
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    (o.status.code(), said, fit_json)
}

fn moved(cloud: &PointCloud, t: RigidTransform, scale: f32) -> PointCloud {
    let mut c = cloud.clone();
    c.transform(&t);
    for p in &mut c.positions {
        *p *= scale;
    }
    c
}

fn residual(fit: &Value, key: &str) -> f64 {
    fit["residuals_mm"][key].as_f64().unwrap()
}

#[test]
fn each_careless_cloud_is_named_with_its_fix_and_fits_once_fixed() {
    let tmp = tempfile::tempdir().unwrap();
    let cloud = merged();
    let (code, err, base) = fit(
        &write(tmp.path(), "booth.ply", &cloud),
        &tmp.path().join("base"),
        &[],
    );
    assert_eq!(code, Some(0), "{err}");
    let base = base.unwrap();
    let base_mean = residual(&base, "scan_to_model_mean");
    let base_inliers = residual(&base, "inlier_fraction");
    eprintln!(
        "booth frame: scan → body {base_mean:.2} mm, {:.1} % inliers",
        100.0 * base_inliers
    );

    let id = RigidTransform::IDENTITY;
    let camera =
        RigidTransform::from_axis_angle(DVec3::X, 13f64.to_radians(), DVec3::ZERO).compose(
            &RigidTransform::new(glam::DMat3::IDENTITY, DVec3::new(0.0, -1.09, 0.0)),
        );
    let y_down = RigidTransform::from_axis_angle(DVec3::X, std::f64::consts::PI, DVec3::ZERO);
    let z_up = RigidTransform::from_axis_angle(DVec3::X, std::f64::consts::FRAC_PI_2, DVec3::ZERO);
    let mut no_normals = cloud.clone();
    no_normals.normals = None;
    let mut inward = cloud.clone();
    inward.normals = inward
        .normals
        .map(|n| n.iter().map(|v| -*v).collect::<Vec<Vec3>>());
    let cases: Vec<(&str, PointCloud, &str, Vec<&str>)> = vec![
        (
            "mm",
            moved(&cloud, id, 1000.0),
            "looks like millimetres: pass `--units mm`",
            vec!["--units", "mm"],
        ),
        (
            "cm",
            moved(&cloud, id, 100.0),
            "looks like centimetres: pass `--units cm`",
            vec!["--units", "cm"],
        ),
        (
            "camera",
            moved(&cloud, camera, 1.0),
            "pass `--up auto` (and `--floor auto`); no floor near y = 0",
            vec!["--up", "auto", "--floor", "auto"],
        ),
        (
            "y-down",
            moved(&cloud, y_down, 1.0),
            "the body stands upside down (head towards −Y)",
            vec!["--up", "-y"],
        ),
        (
            "z-up",
            moved(&cloud, z_up, 1.0),
            "the body lies along Z (head towards Z)",
            vec!["--up", "z"],
        ),
        (
            "no-normals",
            no_normals,
            "the cloud has no normals: the fit estimates them",
            vec![],
        ),
        ("inward", inward, "the normals point inward", vec![]),
        // Not careless: a customer with the back to the booth's front.
        (
            "turned",
            moved(
                &cloud,
                RigidTransform::from_axis_angle(DVec3::Y, std::f64::consts::PI, DVec3::ZERO),
                1.0,
            ),
            "the customer stood with the back to the booth's front",
            vec![],
        ),
    ];
    for (name, careless, message, fix) in cases {
        let file = write(tmp.path(), &format!("{name}.ply"), &careless);
        let normals_only = fix.is_empty();
        if !normals_only {
            let (code, err, _) = fit(&file, &tmp.path().join(format!("{name}-refused")), &[]);
            assert_eq!(code, Some(2), "{name}: {err}");
            assert!(err.contains(message), "{name}: {err}");
            // `info` says the same.
            let info = Command::new(env!("CARGO_BIN_EXE_scanbooth"))
                .arg("info")
                .arg(&file)
                .output()
                .unwrap();
            let text = String::from_utf8_lossy(&info.stdout);
            assert!(text.contains("as a booth scan: "), "{name}: {text}");
            assert!(
                text.lines()
                    .filter(|l| l.starts_with("as a booth scan"))
                    .any(|l| message.split("; ").next().is_some_and(|m| l.contains(m))),
                "{name}: {text}"
            );
        }
        let (code, err, fitted) = fit(&file, &tmp.path().join(name), &fix);
        assert_eq!(code, Some(0), "{name} {fix:?}: {err}");
        if normals_only {
            assert!(err.contains(message), "{name}: {err}");
        }
        let fitted = fitted.unwrap();
        let mean = residual(&fitted, "scan_to_model_mean");
        let inliers = residual(&fitted, "inlier_fraction");
        eprintln!(
            "{name} {fix:?}: scan → body {mean:.2} mm, {:.1} % inliers",
            100.0 * inliers
        );
        assert!(
            mean <= 1.25 * base_mean + 0.5,
            "{name}: {mean:.2} mm against {base_mean:.2} mm"
        );
        assert!(
            inliers >= base_inliers - 0.05,
            "{name}: {inliers:.3} against {base_inliers:.3}"
        );
        let fixed = fitted["input"]["intake"]["problems_fixed"]
            .as_array()
            .unwrap();
        assert_eq!(
            fixed.is_empty(),
            name == "turned",
            "{name}: what was fixed: {fixed:?}"
        );
    }
}
