//! Synthetic people: a shaped adult from the population, standing on the
//! booth floor, posed in the relaxed default pose by the *ground-truth* rig.
//!
//! Ground truth must not be trivially invertible by the model (DESIGN.md
//! §4.2): the model and the fitter use the 31-bone `cmu_mb` skeleton with
//! LBS, so the ground truth is posed with MakeHuman's 163-bone `default` rig
//! and dual-quaternion skinning.
//!
//! Frame: booth world (m, +Y up, floor at y = 0, the customer facing +Z,
//! towards tower 0). The shaped body is grounded before posing and the posed
//! skin is grounded again (lowest vertex at y = 0), so feet stay on the floor.

use crate::body::assets::{Assets, BodyError};
use crate::body::population::{
    Person, PopulationOptions, make_person, population_detail_modifiers,
};
use crate::body::pose::{PoseError, PoseParams, PoseVariation, Poser, Skinning};
use crate::body::shape::Shaper;
use crate::geom::TriMesh;
use glam::{DVec3, Vec3};
use serde::Serialize;

/// A generated body with everything needed to check a reconstruction.
#[derive(Debug, Clone)]
pub struct SyntheticPerson {
    /// Who (shape parameters, sex, age, stature).
    pub person: Person,
    /// The pose (degrees, see [`PoseParams`]).
    pub pose: PoseParams,
    /// The posed skin, template topology (13380 vertices), booth world (m).
    pub mesh: TriMesh,
    /// The same skin in the canonical (rest) pose, grounded (m).
    pub canonical: TriMesh,
    /// cmu_mb joints of the canonical body: `(bone, head, tail)` (m).
    pub joints_canonical: Vec<(String, DVec3, DVec3)>,
}

/// The parts of a [`SyntheticPerson`] written beside a scan as JSON.
#[derive(Debug, Serialize)]
pub struct TruthRecord<'a> {
    /// Format tag.
    pub format: &'static str,
    /// The person's shape parameters and statistics.
    pub person: &'a Person,
    /// The pose parameters (degrees).
    pub pose: &'a PoseParams,
    /// How the ground truth was posed.
    pub posed_with: &'static str,
    /// cmu_mb joints of the canonical body (m): bone, head, tail.
    pub joints_canonical: Vec<(String, [f64; 3], [f64; 3])>,
}

impl SyntheticPerson {
    /// The JSON record of this person (parameters, pose, joints).
    pub fn truth_record(&self) -> TruthRecord<'_> {
        TruthRecord {
            format: "scanbooth-synthetic-person-1",
            person: &self.person,
            pose: &self.pose,
            posed_with: "MakeHuman default rig (163 bones), dual-quaternion skinning",
            joints_canonical: self
                .joints_canonical
                .iter()
                .map(|(n, h, t)| (n.clone(), h.to_array(), t.to_array()))
                .collect(),
        }
    }
}

/// Makes synthetic people: owns the shaper and both rigs.
#[derive(Debug)]
pub struct PeopleGenerator {
    shaper: Shaper,
    truth_rig: Poser,
    model_rig: Poser,
    details: Vec<String>,
    /// Population options (seed, distributions).
    pub population: PopulationOptions,
    /// Pose variation of the relaxed default pose.
    pub variation: PoseVariation,
}

impl PeopleGenerator {
    /// Loads the template, targets and both rigs from `assets`.
    pub fn new(
        assets: &Assets,
        population: PopulationOptions,
    ) -> Result<PeopleGenerator, PoseError> {
        let shaper = Shaper::new(assets)?;
        let truth_rig = Poser::load(assets, shaper.template(), "default")?;
        let model_rig = Poser::load(assets, shaper.template(), "cmu_mb")?;
        let details = population_detail_modifiers(shaper.detail_names());
        Ok(PeopleGenerator {
            shaper,
            truth_rig,
            model_rig,
            details,
            population,
            variation: PoseVariation::default(),
        })
    }

    /// The shaper (template and targets).
    pub fn shaper(&self) -> &Shaper {
        &self.shaper
    }

    /// The ground-truth rig (MakeHuman's 163-bone `default`).
    pub fn truth_rig(&self) -> &Poser {
        &self.truth_rig
    }

    /// The model's rig (MakeHuman's 31-bone `cmu_mb`).
    pub fn model_rig(&self) -> &Poser {
        &self.model_rig
    }

    /// Person `index` of the population, in pose `pose` (`None`: the
    /// relaxed pose drawn from the population seed and the index,
    /// [`PeopleGenerator::population_pose_seed`]).
    pub fn person(
        &self,
        index: usize,
        pose: Option<PoseParams>,
    ) -> Result<SyntheticPerson, PoseError> {
        let person = make_person(&self.shaper, &self.population, index, &self.details)?;
        let pose = pose.unwrap_or_else(|| self.pose_from_seed(self.population_pose_seed(index)));
        self.pose_person(person, pose)
    }

    /// A relaxed pose drawn from `pose_seed` with [`PeopleGenerator::variation`]
    /// (degrees): the same person in another pose is
    /// `person(index, Some(pose_from_seed(s)))`.
    pub fn pose_from_seed(&self, pose_seed: u64) -> PoseParams {
        self.variation.sample(pose_seed)
    }

    /// The pose seed of person `index`'s default pose:
    /// population seed × 31 + index (wrapping).
    pub fn population_pose_seed(&self, index: usize) -> u64 {
        self.population
            .seed
            .wrapping_mul(31)
            .wrapping_add(index as u64)
    }

    /// Shapes, grounds and poses `person` (module docs).
    pub fn pose_person(
        &self,
        person: Person,
        pose: PoseParams,
    ) -> Result<SyntheticPerson, PoseError> {
        let full = self.shaper.shape(&person.shape)?;
        self.pose_shaped(person, full, pose)
    }

    /// Grounds and poses an already shaped full mesh (`full`, the template's
    /// full vertex order, rest pose, m) of `person`: the canonical body, its
    /// cmu_mb joints and the body posed by the ground-truth rig with DQS.
    pub fn pose_shaped(
        &self,
        person: Person,
        mut full: Vec<Vec3>,
        pose: PoseParams,
    ) -> Result<SyntheticPerson, PoseError> {
        let template = self.shaper.template();
        template.ground(&mut full)?;
        let canonical = template.body_mesh(&full)?;
        let skeleton = self.model_rig.skeleton(template, &full)?;
        let joints_canonical = skeleton
            .bones
            .iter()
            .map(|b| (b.name.clone(), b.head, b.tail))
            .collect();
        let posed = self
            .truth_rig
            .pose_body(template, &full, &pose, Skinning::Dqs)?;
        let mut mesh = posed.mesh;
        ground_mesh(&mut mesh)?;
        Ok(SyntheticPerson {
            person,
            pose,
            mesh,
            canonical,
            joints_canonical,
        })
    }
}

/// Translates a mesh vertically so its lowest vertex is at y = 0.
fn ground_mesh(mesh: &mut TriMesh) -> Result<(), BodyError> {
    let bounds = mesh
        .bounds()
        .ok_or_else(|| BodyError::invalid("cannot ground an empty mesh"))?;
    let dy = Vec3::new(0.0, -bounds.min.y, 0.0);
    for p in &mut mesh.positions {
        *p += dy;
    }
    Ok(())
}
