//! The committed fixtures are what their generators produce: regenerating them
//! gives the same frames bit for bit (so they cannot drift from the code).

use scanbooth::calib::Rig;
use scanbooth::io::session::Session;
use scanbooth::synth::analytic::{Scene, render_depth};
use std::path::Path;

#[test]
fn tiny_session_frames_equal_their_generator() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let session = Session::open(&root.join("fixtures/sessions/tiny")).unwrap();
    let rig = Rig::load(&root.join("calib/booth6-160x120.json")).unwrap();
    assert_eq!(
        session.manifest().rig,
        rig,
        "the fixture's rig copy differs from calib/"
    );
    assert_eq!(session.shot_count(), 2);
    let scene = Scene::person_proxy();
    for camera in &rig.cameras {
        let expected = render_depth(camera, &scene).unwrap();
        // The proxy person fills a good part of every view.
        assert!(
            expected.valid_count() > 2000,
            "camera {} sees {} pixels",
            camera.id,
            expected.valid_count()
        );
        for shot in 0..2 {
            let frame = session.frame(shot, camera.id).unwrap();
            assert_eq!(frame, expected, "shot {shot} camera {}", camera.id);
        }
    }
}

#[test]
fn person_sessions_equal_their_generator() {
    use scanbooth::body::assets::Assets;
    use scanbooth::body::population::PopulationOptions;
    use scanbooth::synth::fixtures::{FIXTURE_POPULATION_SEED, PERSON_FIXTURES, write_person};
    use scanbooth::synth::people::PeopleGenerator;

    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let assets = Assets::locate().expect("MakeHuman assets: run fixtures/makehuman/fetch");
    let people = PeopleGenerator::new(
        &assets,
        PopulationOptions {
            seed: FIXTURE_POPULATION_SEED,
            ..Default::default()
        },
    )
    .unwrap();
    let tmp = tempfile::tempdir().unwrap();
    for (name, rig_file, index) in PERSON_FIXTURES {
        let committed = root.join("fixtures/sessions").join(name);
        let committed_session = Session::open(&committed).unwrap();
        let rig = Rig::load(&root.join(rig_file)).unwrap();
        let fresh = tmp.path().join(name);
        let manifest = write_person(&fresh, name, &rig, &people, index).unwrap();
        assert_eq!(
            manifest.rig,
            committed_session.manifest().rig,
            "{name}: rig"
        );
        assert_eq!(
            committed_session.unlisted_files(),
            0,
            "{name}: ground_truth/ is not a stray file"
        );
        for camera in &rig.cameras {
            let a = committed_session.frame(0, camera.id).unwrap();
            let b = Session::open(&fresh).unwrap().frame(0, camera.id).unwrap();
            assert_eq!(
                a, b,
                "{name}: camera {} differs from its generator",
                camera.id
            );
            assert!(
                a.valid_count() > 1000,
                "{name}: camera {} sees almost nothing",
                camera.id
            );
        }
        for file in ["body.ply", "rig.json", "body.json"] {
            let a = std::fs::read(committed.join("ground_truth").join(file)).unwrap();
            let b = std::fs::read(fresh.join("ground_truth").join(file)).unwrap();
            assert!(
                a == b,
                "{name}: ground_truth/{file} differs from its generator"
            );
        }
    }
}
