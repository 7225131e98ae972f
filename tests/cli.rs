//! The binary's contract: commands, output, exit codes (0 ok, 1 runtime, 2 bad input/usage).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_scanbooth"))
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("binary runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("scanbooth-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn help_lists_only_working_commands() {
    let o = run(&["--help"]);
    assert_eq!(o.status.code(), Some(0));
    let text = stdout(&o);
    let commands: Vec<&str> = text
        .lines()
        .skip_while(|l| !l.starts_with("Commands:"))
        .skip(1)
        .take_while(|l| l.starts_with("  "))
        .filter_map(|l| l.split_whitespace().next())
        .collect();
    assert_eq!(
        commands,
        [
            "info",
            "capture",
            "merge",
            "replay",
            "fit",
            "session",
            "rig",
            "register",
            "calib",
            "synth",
            "eval",
            "model",
            "completions",
            "man",
            "help"
        ],
        "{text}"
    );
}

#[test]
fn bad_usage_exits_2() {
    let o = run(&["info"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("<PATH>"), "{}", stderr(&o));
    let o = run(&["frobnicate"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn info_on_the_default_rig() {
    let rig = root().join("calib/booth6.json");
    let o = run(&["info", rig.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    let text = stdout(&o);
    assert!(text.contains("6 cameras"), "{text}");
    assert!(text.contains("problems    none"), "{text}");

    let o = run(&["info", "--json", rig.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["kind"], "rig");
    assert_eq!(v["cameras"].as_array().unwrap().len(), 6);
    assert_eq!(v["cameras"][0]["resolution"][0], 640);
}

#[test]
fn calib_check_names_camera_and_field_and_exits_2() {
    let dir = temp_dir("calib-check");
    let text = std::fs::read_to_string(root().join("calib/booth6.json")).unwrap();
    let mut rig: serde_json::Value = serde_json::from_str(&text).unwrap();
    rig["cameras"][2]["fx"] = serde_json::json!(-1.0);
    let bad = dir.join("bad.json");
    std::fs::write(&bad, serde_json::to_string_pretty(&rig).unwrap()).unwrap();
    let o = run(&["calib", "check", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let out = stdout(&o);
    assert!(out.contains("NOT valid"), "{out}");
    assert!(out.contains("fx"), "{out}");
    assert!(
        out.contains(&format!("{}", rig["cameras"][2]["id"])),
        "{out}"
    );

    // A typo'd field is refused at parse time, naming the field.
    let typo = text.replacen("\"depth_scale\"", "\"depth_scal\"", 1);
    let bad = dir.join("typo.json");
    std::fs::write(&bad, typo).unwrap();
    let o = run(&["calib", "check", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("depth_scal"), "{}", stderr(&o));

    let good = root().join("calib/booth6-320x240.json");
    let o = run(&["calib", "check", good.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn info_on_a_missing_path_exits_2_and_names_it() {
    let o = run(&["info", "/nonexistent/scan.ply"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("/nonexistent/scan.ply"),
        "{}",
        stderr(&o)
    );
}

fn write_square_ply(path: &Path) {
    let text = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
                element face 1\nproperty list uchar int vertex_indices\nend_header\n\
                0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
    std::fs::write(path, text).unwrap();
}

#[test]
fn info_on_ply_obj_and_depth_png() {
    let dir = temp_dir("kinds");
    let ply = dir.join("square.ply");
    write_square_ply(&ply);
    let o = run(&["info", "--json", ply.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["kind"], "ply");
    assert_eq!(v["vertices"], 4);
    assert_eq!(v["triangles"], 2);
    assert_eq!(v["polygons_triangulated"], 1);

    let obj = dir.join("tri.obj");
    std::fs::write(&obj, "v 0 0 0\nv 1 0 0\nv 0 1 0\ng body\nf 1 2 3\n").unwrap();
    let o = run(&["info", "--json", obj.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["kind"], "obj");
    assert_eq!(v["groups"][0]["name"], "body");
    assert_eq!(v["groups"][0]["triangles"], 1);

    // A truncated PLY is bad input naming the file.
    let trunc = dir.join("trunc.ply");
    let mut bytes = std::fs::read(&ply).unwrap();
    bytes.truncate(bytes.len() - 12);
    std::fs::write(&trunc, bytes).unwrap();
    let o = run(&["info", trunc.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("trunc.ply"), "{}", stderr(&o));

    let png = root().join("../shared/realdata/person-depth.png");
    assert!(png.exists(), "shared real data missing: {}", png.display());
    let o = run(&["info", "--json", png.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["kind"], "depth_png");
    assert_eq!(v["width"], 640);
    assert_eq!(v["height"], 480);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn info_on_the_committed_session_fixture() {
    let session = root().join("fixtures/sessions/tiny");
    let o = run(&["info", "--json", session.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}{}", stdout(&o), stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["kind"], "session");
    assert_eq!(v["cameras"].as_array().unwrap().len(), 6);
    assert_eq!(v["shots"], 2);
    assert_eq!(v["complete_shots"], 2);
    assert_eq!(v["frames"], 12);
    assert_eq!(v["problems"].as_array().unwrap().len(), 0);
}

#[test]
fn info_on_a_session_with_a_missing_frame_lists_it_and_exits_2() {
    let src = root().join("fixtures/sessions/tiny");
    let dir = temp_dir("missing-frame");
    copy_dir(&src, &dir);
    let victim = dir.join("cam3/000001.depth.png");
    std::fs::remove_file(&victim).unwrap();
    let o = run(&["info", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", stdout(&o));
    assert!(
        stdout(&o).contains("cam3/000001.depth.png"),
        "{}",
        stdout(&o)
    );
    std::fs::remove_dir_all(dir).unwrap();
}

fn copy_dir(src: &Path, dst: &Path) {
    std::fs::create_dir_all(dst).unwrap();
    for e in std::fs::read_dir(src).unwrap() {
        let e = e.unwrap();
        let to = dst.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &to);
        } else {
            std::fs::copy(e.path(), &to).unwrap();
        }
    }
}

#[test]
fn synth_population_and_session_write_what_info_reads() {
    let dir = temp_dir("synth");
    let pop = dir.join("pop");
    let o = run(&[
        "synth",
        "population",
        "--count",
        "3",
        "--seed",
        "11",
        "--out",
        pop.to_str().unwrap(),
        "--json",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["count"], 3);
    for i in 0..3 {
        let mesh = pop.join(format!("body_{i:04}.ply"));
        let o = run(&["info", "--json", mesh.to_str().unwrap()]);
        let info: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(info["vertices"], 13380);
        let stature = v["statures_m"][i].as_f64().unwrap();
        let height =
            info["bounds"]["max"][1].as_f64().unwrap() - info["bounds"]["min"][1].as_f64().unwrap();
        // Posed (arms, head) bodies are at most as tall as their stature, and
        // the relaxed pose keeps them close to it.
        assert!(
            height <= stature + 0.01 && height > stature - 0.08,
            "body {i}: {height} vs {stature}"
        );
        let record: serde_json::Value =
            serde_json::from_slice(&std::fs::read(pop.join(format!("body_{i:04}.json"))).unwrap())
                .unwrap();
        assert_eq!(record["joints_canonical"].as_array().unwrap().len(), 31);
    }

    let session = dir.join("session");
    let rig = root().join("calib/booth6-160x120.json");
    let o = run(&[
        "synth",
        "session",
        "--rig",
        rig.to_str().unwrap(),
        "--seed",
        "4",
        "--shots",
        "2",
        "--out",
        session.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = run(&["info", "--json", session.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stdout(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["shots"], 2);
    assert_eq!(v["frames"], 12);
    assert_eq!(v["unlisted_files"], 0);
    assert!(session.join("ground_truth/body.ply").is_file());
    assert!(session.join("ground_truth/rig.json").is_file());

    // An existing non-empty output folder is refused (no data overwritten).
    let o = run(&[
        "synth",
        "session",
        "--rig",
        rig.to_str().unwrap(),
        "--out",
        session.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn calib_list_and_show_name_the_built_in_rigs() {
    let o = run(&["calib", "list", "--json"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let list: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let names: Vec<&str> = list
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "booth6",
            "booth6-320x240",
            "booth6-160x120",
            "ring6",
            "ring6-320x288",
            "ring6-160x144"
        ]
    );
    assert_eq!(list[0]["default"], true);
    assert_eq!(list[1]["default"], false);
    assert_eq!(
        (list[2]["width"].as_u64(), list[2]["height"].as_u64()),
        (Some(160), Some(120))
    );
    assert_eq!(list[3]["cameras"], 6);

    // By name: the camera table and the volume; --json is the rig file.
    let o = run(&["calib", "show", "booth6-160x120"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let text = stdout(&o);
    assert!(
        text.starts_with(
            "booth6-160x120: built-in rig `booth6-160x120`: booth6 at 160×120, 6 cameras"
        ),
        "{text}"
    );
    assert_eq!(text.matches("160×120").count(), 7, "{text}");
    assert!(text.contains("booth volume x "), "{text}");
    let o = run(&["calib", "show", "booth6", "--json"]);
    let shown = stdout(&o);
    let committed = std::fs::read_to_string(root().join("calib/booth6.json")).unwrap();
    assert_eq!(
        shown.trim_end(),
        committed.trim_end(),
        "the built-in booth6 is the committed file"
    );

    // By path: the file; a name that is neither is an error naming it.
    let file = root().join("fixtures/calib/two-cameras.json");
    let o = run(&["calib", "show", file.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("from the file"), "{}", stdout(&o));
    assert!(stdout(&o).contains(", 2 cameras"), "{}", stdout(&o));
    let o = run(&["calib", "show", "booth7"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("booth7"), "{}", stderr(&o));
}

#[test]
fn completions_for_bash_zsh_and_fish_name_every_command() {
    for shell in ["bash", "zsh", "fish"] {
        let o = run(&["completions", shell]);
        assert_eq!(o.status.code(), Some(0), "{shell}: {}", stderr(&o));
        let script = stdout(&o);
        for word in ["capture", "replay", "calib", "completions", "rig"] {
            assert!(script.contains(word), "{shell} script lacks {word}");
        }
        let opener = match shell {
            "bash" => "_scanbooth()",
            "zsh" => "#compdef scanbooth",
            _ => "complete -c scanbooth",
        };
        assert!(script.contains(opener), "{shell}: {:.300}", script);
    }
    let o = run(&["completions", "tcsh"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn man_prints_the_page_and_writes_one_per_command() {
    let o = run(&["man"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let page = stdout(&o);
    assert!(page.contains(".TH scanbooth 1"), "{page:.300}");
    assert!(page.contains("scanbooth\\-capture"), "{page:.3000}");
    let dir = temp_dir("man");
    let o = run(&["man", "--out", dir.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for name in [
        "scanbooth.1",
        "scanbooth-capture.1",
        "scanbooth-calib-list.1",
        "scanbooth-man.1",
    ] {
        let text =
            std::fs::read_to_string(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(text.starts_with(".ie \\n(.g .ds Aq"), "{name}: {text:.200}");
    }
    let capture = std::fs::read_to_string(dir.join("scanbooth-capture.1")).unwrap();
    assert!(capture.contains("\\-\\-rig"), "{capture:.2000}");
    assert!(
        capture.contains("booth6"),
        "the default rig is a name: {capture:.2000}"
    );
    assert!(!capture.contains("calib/booth6.json"));
    let o = run(&["man", "--out", dir.join("no-such").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).unwrap();
}
