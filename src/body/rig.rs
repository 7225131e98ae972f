//! MakeHuman / MPFB2 rig files (`rig.<name>.json`): bones, parents, and how
//! each bone's head and tail joint is found on the mesh.
//!
//! The file is a JSON object `bone name → bone`, where a bone is
//! `{ head: joint, tail: joint, parent: "" | name, roll: radians, … }` and a
//! joint is one of
//! - `{ strategy: "CUBE", cube_name: "joint-…" }`: the mean of the vertices
//!   of that `joint-*` group of the full mesh;
//! - `{ strategy: "MEAN", vertex_indices: [i, …] }`: the mean of those
//!   full-mesh vertices;
//! - `{ strategy: "VERTEX", vertex_index: i }`: one full-mesh vertex;
//!
//! each with an informative `default_position` (Blender coordinates, Z up,
//! metres, of MakeHuman's *default* character, not of the raw base mesh).
//! Other keys (`use_connect`, `inherit_scale`, `rigify`, …) are ignored: the
//! two standard rigs have the same values for all bones (no connection, full
//! inheritance). See `docs/skeleton.md`.
//!
//! This module only parses and validates the hierarchy; positions come from a
//! mesh in [`crate::body::skeleton::Skeleton::from_rig`].

use super::skeleton_error::SkeletonError;
use glam::DVec3;
use serde::Deserialize;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// How a joint (a bone's head or tail) is located on the full mesh.
#[derive(Debug, Clone, PartialEq)]
pub enum JointRef {
    /// Mean of the vertices of the named group (a `joint-*` cube).
    Cube(String),
    /// Mean of these full-mesh vertices (non-empty).
    Mean(Vec<u32>),
    /// This full-mesh vertex.
    Vertex(u32),
}

/// One bone as the rig file defines it.
#[derive(Debug, Clone, PartialEq)]
pub struct BoneDef {
    /// Bone name (unique in the rig).
    pub name: String,
    /// Index of the parent in [`RigFile::bones`] (always smaller than this
    /// bone's index), `None` for the root.
    pub parent: Option<usize>,
    /// Where the head joint (the bone's origin, its pivot) is.
    pub head: JointRef,
    /// Where the tail joint is (the bone's +Y axis points head → tail).
    pub tail: JointRef,
    /// Roll about the bone axis (rad), Blender's convention (see
    /// [`crate::body::skeleton::blender_vec_roll_to_mat3`]).
    pub roll: f64,
    /// The file's `head.default_position` (Blender coordinates, Z up, m), for
    /// cross-checks only.
    pub head_default_blender: Option<DVec3>,
    /// The file's `tail.default_position` (Blender coordinates, Z up, m).
    pub tail_default_blender: Option<DVec3>,
}

/// A parsed rig file: bones in a topological order (parents before
/// children), exactly one root (index 0).
#[derive(Debug, Clone, PartialEq)]
pub struct RigFile {
    /// Where it came from (path or a name), used in error messages.
    pub source: String,
    /// The bones, parents before children; `bones[0]` is the root.
    pub bones: Vec<BoneDef>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawJoint {
    strategy: String,
    #[serde(default)]
    cube_name: Option<String>,
    #[serde(default)]
    vertex_indices: Option<Vec<u32>>,
    #[serde(default)]
    vertex_index: Option<u32>,
    #[serde(default)]
    default_position: Option<[f64; 3]>,
}

#[derive(Deserialize)]
struct RawBone {
    head: RawJoint,
    tail: RawJoint,
    parent: String,
    roll: f64,
}

impl RigFile {
    /// Reads and parses a rig file.
    pub fn load(path: &Path) -> Result<RigFile, SkeletonError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| SkeletonError::Io {
            file: file.clone(),
            source,
        })?;
        RigFile::parse(&text, &file)
    }

    /// Parses rig-file text. `source` names it in errors.
    ///
    /// Validates: every bone has a `head`, `tail`, `parent` and finite
    /// `roll`; every joint a known strategy with its field (`cube_name`,
    /// non-empty `vertex_indices`, `vertex_index`); every parent exists;
    /// exactly one root (`parent: ""`); no cycles. Bones are returned parents
    /// first; among bones whose parents are placed, file order (JSON object
    /// order as read, i.e. sorted by name) decides.
    pub fn parse(text: &str, source: &str) -> Result<RigFile, SkeletonError> {
        let de = &mut serde_json::Deserializer::from_str(text);
        let raw: BTreeMap<String, RawBone> =
            serde_path_to_error::deserialize(de).map_err(|e| SkeletonError::Json {
                file: source.to_string(),
                path: e.path().to_string(),
                message: e.inner().to_string(),
            })?;
        if raw.is_empty() {
            return Err(SkeletonError::BadField {
                file: source.to_string(),
                bone: String::new(),
                field: "(top level)".into(),
                reason: "the rig has no bones".into(),
            });
        }
        let names: Vec<&String> = raw.keys().collect();
        let file_index: HashMap<&str, usize> = names
            .iter()
            .enumerate()
            .map(|(i, n)| (n.as_str(), i))
            .collect();

        // Parent (file index) of every bone; exactly one root.
        let mut parent_file: Vec<Option<usize>> = Vec::with_capacity(raw.len());
        let mut roots = Vec::new();
        for (name, bone) in &raw {
            if bone.parent.is_empty() {
                roots.push(name.clone());
                parent_file.push(None);
            } else {
                match file_index.get(bone.parent.as_str()) {
                    Some(&p) => parent_file.push(Some(p)),
                    None => {
                        return Err(SkeletonError::UnknownParent {
                            file: source.to_string(),
                            bone: name.clone(),
                            parent: bone.parent.clone(),
                        });
                    }
                }
            }
        }
        if roots.len() != 1 {
            return Err(SkeletonError::Roots {
                file: source.to_string(),
                roots,
            });
        }

        // Topological order: repeated passes in file order placing every bone
        // whose parent is placed. A pass that places nothing means the rest
        // hang off a cycle.
        let n = raw.len();
        let mut new_index: Vec<Option<usize>> = vec![None; n];
        let mut order: Vec<usize> = Vec::with_capacity(n);
        while order.len() < n {
            let before = order.len();
            for i in 0..n {
                if new_index[i].is_some() {
                    continue;
                }
                let ready = match parent_file[i] {
                    None => true,
                    Some(p) => new_index[p].is_some(),
                };
                if ready {
                    new_index[i] = Some(order.len());
                    order.push(i);
                }
            }
            if order.len() == before {
                let bones = (0..n)
                    .filter(|&i| new_index[i].is_none())
                    .map(|i| names[i].clone())
                    .collect();
                return Err(SkeletonError::Cycle {
                    file: source.to_string(),
                    bones,
                });
            }
        }

        let raw_bones: Vec<(&String, &RawBone)> = raw.iter().collect();
        let mut bones = Vec::with_capacity(n);
        for &i in &order {
            let (name, bone) = raw_bones[i];
            if !bone.roll.is_finite() {
                return Err(SkeletonError::BadField {
                    file: source.to_string(),
                    bone: name.clone(),
                    field: "roll".into(),
                    reason: format!("expected a finite angle in radians, found {}", bone.roll),
                });
            }
            let parent = parent_file[i].and_then(|p| new_index[p]);
            bones.push(BoneDef {
                name: name.clone(),
                parent,
                head: joint_ref(&bone.head, source, name, "head")?,
                tail: joint_ref(&bone.tail, source, name, "tail")?,
                roll: bone.roll,
                head_default_blender: default_position(&bone.head),
                tail_default_blender: default_position(&bone.tail),
            });
        }
        Ok(RigFile {
            source: source.to_string(),
            bones,
        })
    }

    /// Index of the bone with this name in [`RigFile::bones`].
    pub fn bone_index(&self, name: &str) -> Option<usize> {
        self.bones.iter().position(|b| b.name == name)
    }
}

fn default_position(joint: &RawJoint) -> Option<DVec3> {
    joint
        .default_position
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .map(DVec3::from_array)
}

fn joint_ref(
    joint: &RawJoint,
    file: &str,
    bone: &str,
    which: &str,
) -> Result<JointRef, SkeletonError> {
    let bad = |field: &str, reason: String| SkeletonError::BadField {
        file: file.to_string(),
        bone: bone.to_string(),
        field: format!("{which}.{field}"),
        reason,
    };
    match joint.strategy.as_str() {
        "CUBE" => match &joint.cube_name {
            Some(name) if !name.is_empty() => Ok(JointRef::Cube(name.clone())),
            _ => Err(bad(
                "cube_name",
                "strategy CUBE needs a non-empty `cube_name`".into(),
            )),
        },
        "MEAN" => match &joint.vertex_indices {
            Some(v) if !v.is_empty() => Ok(JointRef::Mean(v.clone())),
            _ => Err(bad(
                "vertex_indices",
                "strategy MEAN needs a non-empty `vertex_indices` list".into(),
            )),
        },
        "VERTEX" => match joint.vertex_index {
            Some(v) => Ok(JointRef::Vertex(v)),
            None => Err(bad(
                "vertex_index",
                "strategy VERTEX needs a `vertex_index`".into(),
            )),
        },
        other => Err(bad(
            "strategy",
            format!("expected CUBE, MEAN or VERTEX, found `{other}`"),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bone(parent: &str, head: &str) -> String {
        format!(
            r#"{{"head": {head}, "tail": {{"strategy": "VERTEX", "vertex_index": 1}},
               "parent": "{parent}", "roll": 0.5, "use_connect": false}}"#
        )
    }
    const CUBE: &str =
        r#"{"strategy": "CUBE", "cube_name": "joint-a", "default_position": [1, 2, 3]}"#;

    #[test]
    fn parses_and_orders_parents_first() {
        // "a_child" sorts before "b_root": the order must still put the root first.
        let text = format!(
            r#"{{"a_child": {}, "b_root": {}, "c_grandchild": {}}}"#,
            bone("b_root", CUBE),
            bone("", r#"{"strategy": "MEAN", "vertex_indices": [3, 4]}"#),
            bone("a_child", CUBE)
        );
        let rig = RigFile::parse(&text, "t.json").unwrap();
        let names: Vec<&str> = rig.bones.iter().map(|b| b.name.as_str()).collect();
        assert_eq!(names, ["b_root", "a_child", "c_grandchild"]);
        assert_eq!(rig.bones[0].parent, None);
        assert_eq!(rig.bones[1].parent, Some(0));
        assert_eq!(rig.bones[2].parent, Some(1));
        assert_eq!(rig.bones[0].head, JointRef::Mean(vec![3, 4]));
        assert_eq!(rig.bones[1].head, JointRef::Cube("joint-a".into()));
        assert_eq!(rig.bones[1].tail, JointRef::Vertex(1));
        assert_eq!(rig.bones[1].roll, 0.5);
        assert_eq!(
            rig.bones[1].head_default_blender,
            Some(DVec3::new(1.0, 2.0, 3.0))
        );
        assert_eq!(rig.bone_index("c_grandchild"), Some(2));
    }

    #[test]
    fn unknown_parent_names_bone_and_parent() {
        let text = format!(
            r#"{{"r": {}, "x": {}}}"#,
            bone("", CUBE),
            bone("nosuch", CUBE)
        );
        let err = RigFile::parse(&text, "t.json").unwrap_err().to_string();
        assert!(err.contains("t.json") && err.contains("`x`"), "{err}");
        assert!(err.contains("`nosuch`"), "{err}");
    }

    #[test]
    fn several_roots_and_cycles_are_refused() {
        let text = format!(r#"{{"r": {}, "s": {}}}"#, bone("", CUBE), bone("", CUBE));
        let err = RigFile::parse(&text, "t.json").unwrap_err().to_string();
        assert!(
            err.contains("exactly one root") && err.contains("r, s"),
            "{err}"
        );

        let text = format!(
            r#"{{"r": {}, "x": {}, "y": {}}}"#,
            bone("", CUBE),
            bone("y", CUBE),
            bone("x", CUBE)
        );
        let err = RigFile::parse(&text, "t.json").unwrap_err().to_string();
        assert!(err.contains("cycle") && err.contains("x, y"), "{err}");
    }

    #[test]
    fn missing_joint_fields_name_bone_and_field() {
        let text = format!(r#"{{"r": {}}}"#, bone("", r#"{"strategy": "CUBE"}"#));
        let err = RigFile::parse(&text, "t.json").unwrap_err().to_string();
        assert!(
            err.contains("`r`") && err.contains("head.cube_name"),
            "{err}"
        );

        let text = format!(
            r#"{{"r": {}}}"#,
            bone("", r#"{"strategy": "MEAN", "vertex_indices": []}"#)
        );
        let err = RigFile::parse(&text, "t.json").unwrap_err().to_string();
        assert!(err.contains("head.vertex_indices"), "{err}");

        let text = format!(r#"{{"r": {}}}"#, bone("", r#"{"strategy": "SPLINE"}"#));
        let err = RigFile::parse(&text, "t.json").unwrap_err().to_string();
        assert!(
            err.contains("head.strategy") && err.contains("SPLINE"),
            "{err}"
        );

        let err = RigFile::parse(r#"{"r": {"head": 1}}"#, "t.json")
            .unwrap_err()
            .to_string();
        assert!(err.contains("t.json") && err.contains("r.head"), "{err}");
    }
}
