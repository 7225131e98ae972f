//! Skin weights: per body vertex, a sparse list of (bone, weight), from a
//! MakeHuman weight file (`weights.<rig>.json`).
//!
//! The file is `{ name, version, license, copyright, description, weights:
//! { bone: [[full_vertex_index, weight], …] } }`; vertex indices are
//! full-mesh indices (19158 for base.obj). We keep the body vertices only,
//! through an explicit full → body index map.
//!
//! Policy (see `docs/skeleton.md`):
//! - a bone of the weight file that the skeleton does not have is an error
//!   (rig and weights are a pair; a mismatch is a wrong file);
//! - skeleton bones without weights are allowed and counted;
//! - entries on non-body vertices are dropped and counted;
//! - zero weights are dropped and counted; negative or non-finite weights,
//!   vertex indices outside the map and duplicate (vertex, bone) pairs are
//!   errors naming the bone;
//! - each body vertex's weights are normalised to sum 1;
//! - a body vertex with no weight at all is bound to the root bone (index 0)
//!   with weight 1 and counted (`unweighted_vertices`); the standard files
//!   have none. (Binding to the nearest weighted neighbour would need the
//!   mesh here, and a vertex left without weight is a file defect that the
//!   count makes visible rather than hides.)

use super::skeleton::SkeletonError;
use serde::Deserialize;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// One influence: bone index (into the skeleton) and weight.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Influence {
    /// Bone index in [`crate::body::skeleton::Skeleton::bones`].
    pub bone: u32,
    /// Weight in (0, 1]; a vertex's weights sum to 1.
    pub weight: f64,
}

/// Skin weights of the body vertices (compressed rows: vertex `i`'s
/// influences are `influences[starts[i]..starts[i + 1]]`, heaviest first).
#[derive(Debug, Clone, PartialEq)]
pub struct SkinWeights {
    starts: Vec<usize>,
    influences: Vec<Influence>,
    bone_count: usize,
    /// Statistics of the load.
    pub stats: WeightStats,
}

/// What loading the weights did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WeightStats {
    /// Body vertices that had no weight and were bound to the root.
    pub unweighted_vertices: usize,
    /// Skeleton bones that no vertex is weighted to.
    pub bones_without_weights: usize,
    /// File entries on full-mesh vertices that are not body vertices.
    pub dropped_non_body_entries: usize,
    /// File entries with weight exactly 0.
    pub dropped_zero_entries: usize,
    /// Largest number of influences on one vertex.
    pub max_influences: usize,
    /// Largest |Σ w − 1| over vertices before normalisation (weighted ones).
    pub max_sum_deviation: f64,
}

#[derive(Deserialize)]
struct RawWeights {
    weights: BTreeMap<String, Vec<(u64, f64)>>,
}

impl SkinWeights {
    /// The full → body index map from the body's full-mesh vertex indices
    /// (e.g. the `body` group of base.obj): `map[full] = Some(body index)`,
    /// body indices numbered in the order given. Indices ≥ `full_count` are
    /// an error.
    pub fn full_to_body_map(
        full_count: usize,
        body_vertices: &[u32],
    ) -> Result<Vec<Option<u32>>, SkeletonError> {
        let mut map = vec![None; full_count];
        for (b, &f) in body_vertices.iter().enumerate() {
            let slot = map
                .get_mut(f as usize)
                .ok_or_else(|| SkeletonError::BadBodyMap {
                    reason: format!("body vertex {f} is not below the full count {full_count}"),
                })?;
            if slot.is_some() {
                return Err(SkeletonError::BadBodyMap {
                    reason: format!("full vertex {f} is listed twice"),
                });
            }
            *slot = Some(b as u32);
        }
        Ok(map)
    }

    /// Loads a weight file for the body vertices.
    ///
    /// `full_to_body[full_index]` is the body index of a full-mesh vertex or
    /// `None`; its `Some` values must be exactly `0..n` (n = body vertex
    /// count). `bone_names` are the skeleton's bones in index order.
    pub fn load(
        path: &Path,
        full_to_body: &[Option<u32>],
        bone_names: &[&str],
    ) -> Result<SkinWeights, SkeletonError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| SkeletonError::Io {
            file: file.clone(),
            source,
        })?;
        SkinWeights::parse(&text, &file, full_to_body, bone_names)
    }

    /// Parses weight-file text (see [`SkinWeights::load`]); `source` names it
    /// in errors.
    pub fn parse(
        text: &str,
        source: &str,
        full_to_body: &[Option<u32>],
        bone_names: &[&str],
    ) -> Result<SkinWeights, SkeletonError> {
        let de = &mut serde_json::Deserializer::from_str(text);
        let raw: RawWeights =
            serde_path_to_error::deserialize(de).map_err(|e| SkeletonError::Json {
                file: source.to_string(),
                path: e.path().to_string(),
                message: e.inner().to_string(),
            })?;
        let body_count = check_map(full_to_body)?;
        let bone_of: HashMap<&str, usize> = bone_names
            .iter()
            .enumerate()
            .map(|(i, n)| (*n, i))
            .collect();
        let mut lists: Vec<Vec<(u32, f64)>> = vec![Vec::new(); body_count];
        let mut stats = WeightStats::default();
        for (bone, entries) in &raw.weights {
            let b =
                *bone_of
                    .get(bone.as_str())
                    .ok_or_else(|| SkeletonError::UnknownWeightBone {
                        file: source.to_string(),
                        bone: bone.clone(),
                    })?;
            for &(full, w) in entries {
                let bad = |reason: String| SkeletonError::BadWeight {
                    file: source.to_string(),
                    bone: bone.clone(),
                    reason,
                };
                let slot = usize::try_from(full)
                    .ok()
                    .and_then(|f| full_to_body.get(f))
                    .ok_or_else(|| {
                        bad(format!(
                            "vertex {full} out of range (the full mesh has {})",
                            full_to_body.len()
                        ))
                    })?;
                let Some(v) = *slot else {
                    stats.dropped_non_body_entries += 1;
                    continue;
                };
                if !w.is_finite() || w < 0.0 {
                    return Err(bad(format!(
                        "vertex {full}: weight {w}, expected a finite weight ≥ 0"
                    )));
                }
                if w == 0.0 {
                    stats.dropped_zero_entries += 1;
                    continue;
                }
                let list = &mut lists[v as usize];
                if list.iter().any(|&(bb, _)| bb as usize == b) {
                    return Err(bad(format!("vertex {full} is listed twice")));
                }
                list.push((b as u32, w));
            }
        }
        SkinWeights::build(lists, bone_names.len(), stats, source)
    }

    /// Weights from per-vertex lists of (bone index, weight ≥ 0), normalised
    /// like a loaded file (empty lists are bound to bone 0). Errors on a bone
    /// index ≥ `bone_count` or a bad weight.
    pub fn from_lists(
        lists: Vec<Vec<(u32, f64)>>,
        bone_count: usize,
    ) -> Result<SkinWeights, SkeletonError> {
        let mut stats = WeightStats::default();
        let mut cleaned = Vec::with_capacity(lists.len());
        for (v, list) in lists.into_iter().enumerate() {
            let mut out = Vec::with_capacity(list.len());
            for (b, w) in list {
                if b as usize >= bone_count || !w.is_finite() || w < 0.0 {
                    return Err(SkeletonError::BadWeight {
                        file: "weights".into(),
                        bone: b.to_string(),
                        reason: format!(
                            "vertex {v}: bone {b} weight {w} (expected bone < {bone_count}, finite weight ≥ 0)"
                        ),
                    });
                }
                if w == 0.0 {
                    stats.dropped_zero_entries += 1;
                } else {
                    out.push((b, w));
                }
            }
            cleaned.push(out);
        }
        SkinWeights::build(cleaned, bone_count, stats, "weights")
    }

    fn build(
        lists: Vec<Vec<(u32, f64)>>,
        bone_count: usize,
        mut stats: WeightStats,
        source: &str,
    ) -> Result<SkinWeights, SkeletonError> {
        if bone_count == 0 {
            return Err(SkeletonError::BadWeight {
                file: source.to_string(),
                bone: String::new(),
                reason: "the skeleton has no bones".into(),
            });
        }
        let mut used = vec![false; bone_count];
        let mut starts = Vec::with_capacity(lists.len() + 1);
        let mut influences = Vec::new();
        starts.push(0);
        for mut list in lists {
            if list.is_empty() {
                stats.unweighted_vertices += 1;
                list.push((0, 1.0));
            }
            let sum: f64 = list.iter().map(|&(_, w)| w).sum();
            stats.max_sum_deviation = stats.max_sum_deviation.max((sum - 1.0).abs());
            list.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
            stats.max_influences = stats.max_influences.max(list.len());
            for (b, w) in list {
                used[b as usize] = true;
                influences.push(Influence {
                    bone: b,
                    weight: w / sum,
                });
            }
            starts.push(influences.len());
        }
        stats.bones_without_weights = used.iter().filter(|u| !**u).count();
        Ok(SkinWeights {
            starts,
            influences,
            bone_count,
            stats,
        })
    }

    /// Number of (body) vertices.
    pub fn vertex_count(&self) -> usize {
        self.starts.len() - 1
    }

    /// Number of bones the bone indices refer to.
    pub fn bone_count(&self) -> usize {
        self.bone_count
    }

    /// Influences of vertex `i`, heaviest first (panics if `i` is out of
    /// range, like slice indexing).
    pub fn vertex(&self, i: usize) -> &[Influence] {
        &self.influences[self.starts[i]..self.starts[i + 1]]
    }

    /// Weight of bone `bone` on vertex `i` (0 when it has none).
    pub fn weight(&self, i: usize, bone: usize) -> f64 {
        self.vertex(i)
            .iter()
            .find(|inf| inf.bone as usize == bone)
            .map_or(0.0, |inf| inf.weight)
    }
}

/// Checks that the `Some` values of the map are exactly `0..n`; returns n.
fn check_map(full_to_body: &[Option<u32>]) -> Result<usize, SkeletonError> {
    let n = full_to_body.iter().filter(|m| m.is_some()).count();
    let mut seen = vec![false; n];
    for (f, m) in full_to_body.iter().enumerate() {
        if let Some(b) = *m {
            match seen.get_mut(b as usize) {
                Some(s) if !*s => *s = true,
                Some(_) => {
                    return Err(SkeletonError::BadBodyMap {
                        reason: format!("body index {b} is used twice (again at full vertex {f})"),
                    });
                }
                None => {
                    return Err(SkeletonError::BadBodyMap {
                        reason: format!(
                            "full vertex {f} maps to body index {b}, but there are only {n} body vertices"
                        ),
                    });
                }
            }
        }
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    const FILE: &str = r#"{"name": "t", "version": 110, "weights": {
        "a": [[0, 0.5], [1, 2.0], [3, 1.0], [2, 0.0]],
        "b": [[0, 1.5]]
    }}"#;

    #[test]
    fn parse_restricts_normalises_and_counts() {
        // Full vertices 0, 1, 2 are body vertices 2, 0, 1; full 3 is not body.
        let map = vec![Some(2), Some(0), Some(1), None];
        let w = SkinWeights::parse(FILE, "w.json", &map, &["root", "a", "b"]).unwrap();
        assert_eq!(w.vertex_count(), 3);
        assert_eq!(
            w.vertex(2),
            [
                Influence {
                    bone: 2,
                    weight: 0.75
                },
                Influence {
                    bone: 1,
                    weight: 0.25
                }
            ]
        );
        assert_eq!(
            w.vertex(0),
            [Influence {
                bone: 1,
                weight: 1.0
            }]
        );
        // Full vertex 2 has only a zero weight: bound to the root.
        assert_eq!(
            w.vertex(1),
            [Influence {
                bone: 0,
                weight: 1.0
            }]
        );
        assert_eq!(w.weight(2, 1), 0.25);
        assert_eq!(w.weight(2, 0), 0.0);
        assert_eq!(w.stats.unweighted_vertices, 1);
        assert_eq!(w.stats.dropped_non_body_entries, 1);
        assert_eq!(w.stats.dropped_zero_entries, 1);
        assert_eq!(w.stats.max_influences, 2);
        assert_eq!(w.stats.bones_without_weights, 0);
        assert_eq!(w.stats.max_sum_deviation, 1.0);
    }

    #[test]
    fn bad_files_name_the_bone() {
        let map = vec![Some(0), Some(1), Some(2), None];
        let err = SkinWeights::parse(FILE, "w.json", &map, &["a"])
            .unwrap_err()
            .to_string();
        assert!(err.contains("w.json") && err.contains("weights.b"), "{err}");
        let err = SkinWeights::parse(FILE, "w.json", &map[..2], &["a", "b"])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("weights.a") && err.contains("vertex 3 out of range"),
            "{err}"
        );
        let neg = r#"{"weights": {"a": [[0, -1.0]]}}"#;
        let err = SkinWeights::parse(neg, "w.json", &map, &["a"])
            .unwrap_err()
            .to_string();
        assert!(err.contains("weight -1"), "{err}");
        let dup = r#"{"weights": {"a": [[0, 1.0], [0, 1.0]]}}"#;
        let err = SkinWeights::parse(dup, "w.json", &map, &["a"])
            .unwrap_err()
            .to_string();
        assert!(err.contains("listed twice"), "{err}");
        let err = SkinWeights::parse(r#"{"weights": {"a": [[0]]}}"#, "w.json", &map, &["a"])
            .unwrap_err()
            .to_string();
        assert!(err.contains("weights.a"), "{err}");
    }

    #[test]
    fn body_map_is_checked() {
        let map = SkinWeights::full_to_body_map(4, &[3, 1]).unwrap();
        assert_eq!(map, [None, Some(1), None, Some(0)]);
        assert!(SkinWeights::full_to_body_map(4, &[4]).is_err());
        assert!(SkinWeights::full_to_body_map(4, &[1, 1]).is_err());
        let err = SkinWeights::parse(FILE, "w.json", &[Some(0), Some(5)], &["a", "b"])
            .unwrap_err()
            .to_string();
        assert!(err.contains("body index 5"), "{err}");
    }

    #[test]
    fn from_lists_validates() {
        let w = SkinWeights::from_lists(vec![vec![(1, 3.0), (0, 1.0)]], 2).unwrap();
        assert_eq!(
            w.vertex(0)[0],
            Influence {
                bone: 1,
                weight: 0.75
            }
        );
        assert!(SkinWeights::from_lists(vec![vec![(2, 1.0)]], 2).is_err());
    }
}
