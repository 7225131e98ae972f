//! The synthetic population: realistic adult statures (ANSUR II), exact
//! height solving, determinism.

use scanbooth::body::assets::Assets;
use scanbooth::body::population::{
    ANSUR_FEMALE_STATURE, ANSUR_MALE_STATURE, PopulationOptions, Sex, generate_population,
};
use scanbooth::body::shape::Shaper;

fn shaper() -> Shaper {
    let assets = Assets::locate().expect("MakeHuman assets: run fixtures/makehuman/fetch");
    Shaper::new(&assets).unwrap()
}

#[test]
fn statures_match_ansur_and_heights_are_solved_exactly() {
    let shaper = shaper();
    let options = PopulationOptions {
        seed: 2026,
        ..Default::default()
    };
    let people = generate_population(&shaper, &options, 80).unwrap();
    let mut worst = 0.0f32;
    for p in &people {
        p.shape.macros.validate().unwrap();
        // The solved height macro reproduces the drawn stature, checked on an
        // independently shaped body.
        let shaped = shaper.shape(&p.shape).unwrap();
        let stature = shaper.template().stature(&shaped).unwrap();
        worst = worst.max((stature - p.target_stature).abs());
        assert!((stature - p.stature).abs() < 1e-4, "person {}", p.index);
    }
    eprintln!("worst stature miss {:.3} mm", worst * 1e3);
    assert!(worst < 1e-3, "worst stature miss {worst} m");

    for (sex, stats) in [
        (Sex::Female, ANSUR_FEMALE_STATURE),
        (Sex::Male, ANSUR_MALE_STATURE),
    ] {
        let s: Vec<f64> = people
            .iter()
            .filter(|p| p.sex == sex)
            .map(|p| f64::from(p.stature))
            .collect();
        let n = s.len() as f64;
        assert!(n >= 25.0, "{sex:?}: only {n} people");
        let mean = s.iter().sum::<f64>() / n;
        let sd = (s.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        eprintln!(
            "{sex:?}: n = {n}, stature {:.1} ± {:.1} mm (ANSUR II {:.1} ± {:.1} mm)",
            mean * 1e3,
            sd * 1e3,
            stats.mean * 1e3,
            stats.sd * 1e3
        );
        // Within 3 standard errors of the survey mean, SD within 35 %.
        let se = stats.sd / n.sqrt();
        assert!(
            (mean - stats.mean).abs() < 3.0 * se,
            "{sex:?}: mean stature {mean:.4} m vs ANSUR {:.4} m (n = {n})",
            stats.mean
        );
        assert!(
            (sd / stats.sd - 1.0).abs() < 0.35,
            "{sex:?}: stature SD {sd:.4} m vs ANSUR {:.4} m",
            stats.sd
        );
    }
}

#[test]
fn population_is_deterministic_and_prefix_stable() {
    let shaper = shaper();
    let options = PopulationOptions {
        seed: 5,
        ..Default::default()
    };
    let a = generate_population(&shaper, &options, 6).unwrap();
    let b = generate_population(&shaper, &options, 3).unwrap();
    assert_eq!(&a[..3], &b[..]);
    let c = generate_population(
        &shaper,
        &PopulationOptions {
            seed: 6,
            ..options.clone()
        },
        3,
    )
    .unwrap();
    assert_ne!(&a[..3], &c[..]);
}
