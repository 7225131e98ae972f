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
