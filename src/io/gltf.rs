//! Skinned, animatable glTF 2.0 binary (GLB) of a body: one mesh, one skin,
//! a node hierarchy for the joints (docs/outputs.md has the layout).
//!
//! Frames and units: glTF's own convention is ours (metres, +Y up,
//! right-handed), so positions, normals and bone frames are written as they
//! are, in the world frame of the bind pose. Each joint node carries the
//! local transform `parent_bone_to_world⁻¹ · bone_to_world` (translation +
//! unit quaternion); root joints hang under an identity `armature` node,
//! the common root the skin names as its `skeleton`. The inverse bind
//! matrix of joint `j` is `bone_to_world_j⁻¹` (bind pose), so the file shows
//! the bind pose exactly when no animation moves the joints.
//!
//! Skin weights: glTF takes four influences per vertex (`JOINTS_0`,
//! `WEIGHTS_0`); the four heaviest are kept and renormalised to sum to 1,
//! and [`GlbReport::max_dropped_weight`] says how much weight the
//! truncation dropped at worst (MakeHuman's `cmu_mb` weights: see
//! docs/outputs.md).
//!
//! The writer takes a plain skin description ([`SkinnedMesh`]: positions,
//! normals, triangles, the joints as [`GltfBone`]s with names, parents and
//! bind-pose frames, and per-vertex influences) and knows nothing of the
//! body module, which fills it from its skeleton and skin weights
//! ([`GltfBone::from_skeleton`], [`SkinnedMesh::new`], both in
//! `body/gltf_skin.rs`).
//!
//! The JSON chunk is written with serde_json and the GLB container by hand
//! (12-byte header, JSON chunk padded with spaces, BIN chunk); the tests
//! parse the result back with the `gltf` crate and `tools/gltf-validate`
//! runs the Khronos validator on it.

use crate::error::{Classify, ErrorClass, classify_io};
use crate::geom::{RigidTransform, orthonormality_error};
use glam::{DQuat, Vec3};
use serde_json::{Value, json};
use std::path::Path;

/// Influences per vertex that glTF's `JOINTS_0` / `WEIGHTS_0` hold.
pub const MAX_INFLUENCES: usize = 4;

/// Largest orthonormality error (‖RᵀR − I‖, max entry) accepted in a bone
/// frame's rotation.
const MAX_ORTHONORMALITY_ERROR: f64 = 1e-6;

/// Errors of the glTF writer.
#[derive(Debug, thiserror::Error)]
pub enum GltfError {
    /// The skinned mesh given to the writer is inconsistent.
    #[error("skinned mesh for glTF: {field}: {reason}")]
    Invalid {
        /// The field at fault (`normals`, `weights[12]`, `bones[3].parent`…).
        field: String,
        /// What was expected there.
        reason: String,
    },
    /// Writing the file failed.
    #[error("writing glTF file {file}: {source}")]
    Io {
        /// The file.
        file: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

impl Classify for GltfError {
    fn class(&self) -> ErrorClass {
        match self {
            GltfError::Invalid { .. } => ErrorClass::BadInput,
            GltfError::Io { source, .. } => classify_io(source),
        }
    }
}

pub(crate) fn invalid(field: impl Into<String>, reason: impl Into<String>) -> GltfError {
    GltfError::Invalid {
        field: field.into(),
        reason: reason.into(),
    }
}

/// One joint of the skin.
#[derive(Debug, Clone, PartialEq)]
pub struct GltfBone {
    /// Bone name (the joint node's name).
    pub name: String,
    /// Parent bone (index into [`SkinnedMesh::bones`]), `None` for a root.
    pub parent: Option<usize>,
    /// Bone → world frame in the bind pose (m).
    pub bone_to_world: RigidTransform,
}

/// A mesh with a skeleton and skin weights, in its bind pose.
#[derive(Debug, Clone, PartialEq)]
pub struct SkinnedMesh {
    /// Vertex positions in the bind pose, world (m).
    pub positions: Vec<Vec3>,
    /// Unit vertex normals, world (one per position). Zero or non-finite
    /// normals (vertices on no triangle) are written as +Y and counted in
    /// [`GlbReport::normals_replaced`].
    pub normals: Vec<Vec3>,
    /// Triangles (vertex indices, counter-clockwise seen from outside).
    pub triangles: Vec<[u32; 3]>,
    /// The joints; a parent may come before or after its children, but the
    /// hierarchy must be a forest (no cycles).
    pub bones: Vec<GltfBone>,
    /// Per vertex: its influences as (bone index, weight ≥ 0), in any order;
    /// at least one positive weight per vertex. They need not sum to 1: the
    /// kept four are renormalised.
    pub weights: Vec<Vec<(u32, f64)>>,
}

impl SkinnedMesh {
    /// Checks counts, indices, finiteness, rigid bone frames and an acyclic
    /// hierarchy; the error names the field.
    pub fn validate(&self) -> Result<(), GltfError> {
        let n = self.positions.len();
        if n == 0 {
            return Err(invalid("positions", "expected at least one vertex"));
        }
        if n > u32::MAX as usize {
            return Err(invalid("positions", "more vertices than u32 indices reach"));
        }
        if let Some(i) = self.positions.iter().position(|p| !p.is_finite()) {
            return Err(invalid(
                format!("positions[{i}]"),
                "expected finite coordinates",
            ));
        }
        if self.normals.len() != n {
            return Err(invalid(
                "normals",
                format!(
                    "expected {n} (one per position), found {}",
                    self.normals.len()
                ),
            ));
        }
        if self.weights.len() != n {
            return Err(invalid(
                "weights",
                format!(
                    "expected {n} rows (one per position), found {}",
                    self.weights.len()
                ),
            ));
        }
        if self.triangles.is_empty() {
            return Err(invalid("triangles", "expected at least one triangle"));
        }
        for (t, tri) in self.triangles.iter().enumerate() {
            if let Some(&v) = tri.iter().find(|&&v| v as usize >= n) {
                return Err(invalid(
                    format!("triangles[{t}]"),
                    format!("vertex index {v} is not below the vertex count {n}"),
                ));
            }
        }
        let b = self.bones.len();
        if b == 0 {
            return Err(invalid("bones", "expected at least one joint"));
        }
        if b > u16::MAX as usize + 1 {
            return Err(invalid(
                "bones",
                format!("{b} joints do not fit glTF's 16-bit JOINTS_0"),
            ));
        }
        for (j, bone) in self.bones.iter().enumerate() {
            let t = &bone.bone_to_world;
            if !t.rotation.is_finite() || !t.translation.is_finite() {
                return Err(invalid(
                    format!("bones[{j}].bone_to_world"),
                    "expected finite entries",
                ));
            }
            let err = orthonormality_error(&t.rotation);
            if err > MAX_ORTHONORMALITY_ERROR || t.rotation.determinant() <= 0.0 {
                return Err(invalid(
                    format!("bones[{j}].bone_to_world"),
                    format!(
                        "expected a rotation (orthonormal, det +1), orthonormality error {err:.2e}"
                    ),
                ));
            }
            if let Some(p) = bone.parent
                && (p >= b || p == j)
            {
                return Err(invalid(
                    format!("bones[{j}].parent"),
                    format!("expected another bone's index below {b}, found {p}"),
                ));
            }
        }
        // Acyclic: walking up from any bone reaches a root within b steps.
        for j in 0..b {
            let mut at = j;
            let mut steps = 0;
            while let Some(p) = self.bones[at].parent {
                at = p;
                steps += 1;
                if steps > b {
                    return Err(invalid(
                        format!("bones[{j}].parent"),
                        "the parent chain loops (expected a tree)",
                    ));
                }
            }
        }
        for (i, row) in self.weights.iter().enumerate() {
            let mut positive = false;
            for &(bone, w) in row {
                if bone as usize >= b {
                    return Err(invalid(
                        format!("weights[{i}]"),
                        format!("bone index {bone} is not below the bone count {b}"),
                    ));
                }
                if !w.is_finite() || w < 0.0 {
                    return Err(invalid(
                        format!("weights[{i}]"),
                        format!("expected finite weights ≥ 0, found {w}"),
                    ));
                }
                positive |= w > 0.0;
            }
            if !positive {
                return Err(invalid(
                    format!("weights[{i}]"),
                    "expected at least one positive weight",
                ));
            }
        }
        Ok(())
    }
}

/// The four heaviest influences of every vertex, as written to the file.
#[derive(Debug, Clone, PartialEq)]
pub struct FourInfluences {
    /// Joint indices per vertex; unused slots are joint 0 with weight 0.
    pub joints: Vec<[u16; 4]>,
    /// Weights per vertex (f32), summing to 1 within f32 rounding.
    pub weights: Vec<[f32; 4]>,
    /// Largest weight, over vertices, of the influences dropped beyond the
    /// four heaviest (fraction of that vertex's total weight).
    pub max_dropped_weight: f64,
    /// Vertices that had more than four influences.
    pub truncated_vertices: usize,
}

/// Keeps the four heaviest influences of each vertex (ties: lower bone
/// index first; duplicate bones merged) and renormalises them to sum to 1.
/// Weights must be valid ([`SkinnedMesh::validate`]).
pub fn four_heaviest(weights: &[Vec<(u32, f64)>]) -> FourInfluences {
    let mut out = FourInfluences {
        joints: Vec::with_capacity(weights.len()),
        weights: Vec::with_capacity(weights.len()),
        max_dropped_weight: 0.0,
        truncated_vertices: 0,
    };
    let mut row: Vec<(u32, f64)> = Vec::new();
    for influences in weights {
        row.clear();
        for &(bone, w) in influences {
            if w <= 0.0 {
                continue;
            }
            match row.iter_mut().find(|(b, _)| *b == bone) {
                Some(entry) => entry.1 += w,
                None => row.push((bone, w)),
            }
        }
        row.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        let total: f64 = row.iter().map(|(_, w)| w).sum();
        let kept = row.len().min(MAX_INFLUENCES);
        if row.len() > MAX_INFLUENCES {
            out.truncated_vertices += 1;
            let dropped: f64 = row[MAX_INFLUENCES..].iter().map(|(_, w)| w).sum();
            if total > 0.0 {
                out.max_dropped_weight = out.max_dropped_weight.max(dropped / total);
            }
        }
        let kept_sum: f64 = row[..kept].iter().map(|(_, w)| w).sum();
        let mut joints = [0u16; 4];
        let mut ws = [0f32; 4];
        for (slot, &(bone, w)) in row[..kept].iter().enumerate() {
            joints[slot] = bone as u16;
            ws[slot] = if kept_sum > 0.0 {
                (w / kept_sum) as f32
            } else {
                0.0
            };
        }
        // The heaviest absorbs the f32 rounding so the stored sum is 1.
        if kept > 0 {
            let rest: f64 = ws[1..].iter().map(|&w| f64::from(w)).sum();
            ws[0] = (1.0 - rest) as f32;
        }
        out.joints.push(joints);
        out.weights.push(ws);
    }
    out
}

/// What writing a GLB did.
#[derive(Debug, Clone, PartialEq)]
pub struct GlbReport {
    /// Size of the file (bytes).
    pub bytes: usize,
    /// See [`FourInfluences::max_dropped_weight`].
    pub max_dropped_weight: f64,
    /// Vertices with more than four influences (truncated).
    pub truncated_vertices: usize,
    /// Zero or non-finite normals written as +Y.
    pub normals_replaced: usize,
    /// Whether `JOINTS_0` is unsigned byte (≤ 256 joints) rather than short.
    pub joints_u8: bool,
}

/// Encodes `mesh` as a GLB file (bytes) and says what the encoding did.
pub fn encode_skinned_glb(mesh: &SkinnedMesh) -> Result<(Vec<u8>, GlbReport), GltfError> {
    mesh.validate()?;
    let n = mesh.positions.len();
    let influences = four_heaviest(&mesh.weights);
    let joints_u8 = mesh.bones.len() <= 256;

    let mut bin = BinBuilder::default();
    // POSITION with exact min/max (validator checks them).
    let mut min = [f32::INFINITY; 3];
    let mut max = [f32::NEG_INFINITY; 3];
    for p in &mesh.positions {
        for (k, v) in p.to_array().into_iter().enumerate() {
            min[k] = min[k].min(v);
            max[k] = max[k].max(v);
        }
    }
    let pos_view = bin.push_f32s(mesh.positions.iter().flat_map(|p| p.to_array()));
    let mut normals_replaced = 0;
    let normal_view = bin.push_f32s(mesh.normals.iter().flat_map(|nrm| {
        let unit = nrm.normalize_or_zero();
        if unit == Vec3::ZERO || !unit.is_finite() {
            normals_replaced += 1;
            Vec3::Y.to_array()
        } else {
            unit.to_array()
        }
    }));
    let joints_view = if joints_u8 {
        bin.push_bytes(
            influences
                .joints
                .iter()
                .flat_map(|j| j.map(|v| v as u8))
                .collect::<Vec<u8>>(),
        )
    } else {
        bin.push_bytes(
            influences
                .joints
                .iter()
                .flat_map(|j| j.iter().flat_map(|v| v.to_le_bytes()))
                .collect::<Vec<u8>>(),
        )
    };
    let weights_view = bin.push_f32s(influences.weights.iter().flatten().copied());
    let index_view = bin.push_bytes(
        mesh.triangles
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect::<Vec<u8>>(),
    );
    let ibm_view = bin.push_f32s(mesh.bones.iter().flat_map(|b| {
        let mut m = b
            .bone_to_world
            .inverse()
            .to_mat4()
            .to_cols_array()
            .map(|v| v as f32);
        // Exact last row (0, 0, 0, 1): column-major indices 3, 7, 11, 15.
        m[3] = 0.0;
        m[7] = 0.0;
        m[11] = 0.0;
        m[15] = 1.0;
        m
    }));

    const ARRAY_BUFFER: u32 = 34962;
    const ELEMENT_ARRAY_BUFFER: u32 = 34963;
    const FLOAT: u32 = 5126;
    const UNSIGNED_BYTE: u32 = 5121;
    const UNSIGNED_SHORT: u32 = 5123;
    const UNSIGNED_INT: u32 = 5125;
    let view = |(offset, length): (usize, usize), target: Option<u32>| {
        let mut v = json!({"buffer": 0, "byteOffset": offset, "byteLength": length});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        v
    };
    let buffer_views = vec![
        view(pos_view, Some(ARRAY_BUFFER)),
        view(normal_view, Some(ARRAY_BUFFER)),
        view(joints_view, Some(ARRAY_BUFFER)),
        view(weights_view, Some(ARRAY_BUFFER)),
        view(index_view, Some(ELEMENT_ARRAY_BUFFER)),
        view(ibm_view, None),
    ];
    let accessors = vec![
        json!({"bufferView": 0, "componentType": FLOAT, "count": n, "type": "VEC3",
               "min": min.map(f64::from), "max": max.map(f64::from), "name": "POSITION"}),
        json!({"bufferView": 1, "componentType": FLOAT, "count": n, "type": "VEC3",
               "name": "NORMAL"}),
        json!({"bufferView": 2,
               "componentType": if joints_u8 { UNSIGNED_BYTE } else { UNSIGNED_SHORT },
               "count": n, "type": "VEC4", "name": "JOINTS_0"}),
        json!({"bufferView": 3, "componentType": FLOAT, "count": n, "type": "VEC4",
               "name": "WEIGHTS_0"}),
        json!({"bufferView": 4, "componentType": UNSIGNED_INT,
               "count": mesh.triangles.len() * 3, "type": "SCALAR", "name": "indices"}),
        json!({"bufferView": 5, "componentType": FLOAT, "count": mesh.bones.len(),
               "type": "MAT4", "name": "inverseBindMatrices"}),
    ];

    // Nodes: 0 = the skinned mesh, 1 = the armature (identity, common root
    // of the joints), 2 + j = joint j.
    const JOINT_BASE: usize = 2;
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); mesh.bones.len()];
    let mut roots = Vec::new();
    for (j, bone) in mesh.bones.iter().enumerate() {
        match bone.parent {
            Some(p) => children[p].push(JOINT_BASE + j),
            None => roots.push(JOINT_BASE + j),
        }
    }
    let mut nodes = vec![
        json!({"name": "body", "mesh": 0, "skin": 0}),
        json!({"name": "armature", "children": roots}),
    ];
    for (j, bone) in mesh.bones.iter().enumerate() {
        let local = match bone.parent {
            Some(p) => mesh.bones[p]
                .bone_to_world
                .inverse()
                .compose(&bone.bone_to_world),
            None => bone.bone_to_world,
        };
        let q = DQuat::from_mat3(&local.rotation).normalize();
        let mut node = json!({
            "name": bone.name,
            "translation": local.translation.to_array(),
            "rotation": [q.x, q.y, q.z, q.w],
        });
        if !children[j].is_empty() {
            node["children"] = json!(children[j]);
        }
        nodes.push(node);
    }
    let joints: Vec<usize> = (0..mesh.bones.len()).map(|j| JOINT_BASE + j).collect();
    let bin = bin.finish();
    let root = json!({
        "asset": {"version": "2.0", "generator": generator()},
        "scene": 0,
        "scenes": [{"name": "body", "nodes": [0, 1]}],
        "nodes": nodes,
        "meshes": [{"name": "body", "primitives": [{
            "attributes": {"POSITION": 0, "NORMAL": 1, "JOINTS_0": 2, "WEIGHTS_0": 3},
            "indices": 4,
            "mode": 4,
        }]}],
        "skins": [{"name": "armature", "inverseBindMatrices": 5, "joints": joints, "skeleton": 1}],
        "accessors": accessors,
        "bufferViews": buffer_views,
        "buffers": [{"byteLength": bin.len()}],
    });
    let bytes = glb_container(&root, &bin);
    let report = GlbReport {
        bytes: bytes.len(),
        max_dropped_weight: influences.max_dropped_weight,
        truncated_vertices: influences.truncated_vertices,
        normals_replaced,
        joints_u8,
    };
    Ok((bytes, report))
}

/// Encodes `mesh` as a GLB file (bytes); see [`encode_skinned_glb`].
pub fn to_glb_bytes(mesh: &SkinnedMesh) -> Result<Vec<u8>, GltfError> {
    encode_skinned_glb(mesh).map(|(bytes, _)| bytes)
}

/// Writes `mesh` as a GLB file at `path`, atomically (temporary file,
/// fsync, rename; [`crate::io::atomic::write_atomic`]).
pub fn write_skinned_glb(path: &Path, mesh: &SkinnedMesh) -> Result<GlbReport, GltfError> {
    let (bytes, report) = encode_skinned_glb(mesh)?;
    crate::io::atomic::write_atomic(path, &bytes).map_err(|source| GltfError::Io {
        file: path.display().to_string(),
        source,
    })?;
    Ok(report)
}

/// `asset.generator`: "scanbooth X.Y.Z" (the crate version).
pub fn generator() -> String {
    format!("scanbooth {}", env!("CARGO_PKG_VERSION"))
}

/// The binary chunk, built view by view, each view 4-byte aligned.
#[derive(Default)]
struct BinBuilder {
    bytes: Vec<u8>,
}

impl BinBuilder {
    /// Appends a view; returns (byte offset, byte length).
    fn push_bytes(&mut self, data: Vec<u8>) -> (usize, usize) {
        let offset = self.bytes.len();
        let length = data.len();
        self.bytes.extend_from_slice(&data);
        while !self.bytes.len().is_multiple_of(4) {
            self.bytes.push(0);
        }
        (offset, length)
    }

    fn push_f32s(&mut self, data: impl Iterator<Item = f32>) -> (usize, usize) {
        let bytes: Vec<u8> = data.flat_map(f32::to_le_bytes).collect();
        self.push_bytes(bytes)
    }

    fn finish(self) -> Vec<u8> {
        self.bytes
    }
}

/// GLB 2.0 container: header, JSON chunk (space padded), BIN chunk (zero
/// padded; `bin` is already 4-aligned).
fn glb_container(root: &Value, bin: &[u8]) -> Vec<u8> {
    let mut json_bytes = root.to_string().into_bytes();
    while !json_bytes.len().is_multiple_of(4) {
        json_bytes.push(b' ');
    }
    let total = 12 + 8 + json_bytes.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json_bytes);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(bin);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn four_heaviest_keeps_four_and_reports_the_dropped_weight() {
        let rows = vec![
            vec![(3, 0.1), (1, 0.4), (2, 0.2), (0, 0.15), (5, 0.15)],
            vec![(7, 2.0)],
        ];
        let f = four_heaviest(&rows);
        // Kept: 0.4, 0.2 and the 0.15 tie in bone order; dropped: bone 3's
        // 0.1 of the total 1.0.
        assert!((f.max_dropped_weight - 0.1).abs() < 1e-12);
        assert_eq!(f.truncated_vertices, 1);
        assert_eq!(f.joints[0], [1, 2, 0, 5]);
        let sum: f64 = f.weights[0].iter().map(|&w| f64::from(w)).sum();
        assert!((sum - 1.0).abs() < 1e-7, "sum {sum}");
        assert!((f64::from(f.weights[0][1]) - 0.2 / 0.9).abs() < 1e-6);
        assert_eq!(f.joints[1], [7, 0, 0, 0]);
        assert_eq!(f.weights[1], [1.0, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn a_parent_cycle_is_refused_with_the_bone_named() {
        let bone = |parent| GltfBone {
            name: "b".into(),
            parent,
            bone_to_world: RigidTransform::default(),
        };
        let mesh = SkinnedMesh {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
            normals: vec![Vec3::Z; 3],
            triangles: vec![[0, 1, 2]],
            bones: vec![bone(Some(1)), bone(Some(0))],
            weights: vec![vec![(0, 1.0)]; 3],
        };
        let err = to_glb_bytes(&mesh).unwrap_err().to_string();
        assert!(
            err.contains("bones[0].parent") && err.contains("loops"),
            "{err}"
        );
    }
}
