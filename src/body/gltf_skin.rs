//! The body's skeleton and skin weights filled into the glTF writer's
//! plain skin description ([`GltfBone`], [`SkinnedMesh`] of `io::gltf`):
//! joint names, parents and bind-pose bone → world frames (m) from a
//! [`Skeleton`], per-vertex influences from [`SkinWeights`]. The writer
//! itself knows nothing of the body module.

use super::skeleton::Skeleton;
use super::weights::SkinWeights;
use crate::geom::TriMesh;
use crate::io::gltf::{GltfBone, GltfError, SkinnedMesh, invalid};

impl GltfBone {
    /// The joints of a skeleton at rest (names, parents and rest frames).
    pub fn from_skeleton(skeleton: &Skeleton) -> Vec<GltfBone> {
        skeleton
            .bones
            .iter()
            .map(|b| GltfBone {
                name: b.name.clone(),
                parent: b.parent,
                bone_to_world: b.bone_to_world,
            })
            .collect()
    }
}

impl SkinnedMesh {
    /// A skinned mesh from a mesh in the bind pose, its joints and skin
    /// weights (indexed like the mesh's vertices and like `bones`). Normals:
    /// the mesh's own, else [`TriMesh::vertex_normals`]. Errors: vertex or
    /// bone counts that differ from the weights'.
    pub fn new(
        mesh: &TriMesh,
        bones: Vec<GltfBone>,
        weights: &SkinWeights,
    ) -> Result<SkinnedMesh, GltfError> {
        if weights.vertex_count() != mesh.positions.len() {
            return Err(invalid(
                "weights",
                format!(
                    "expected one row per mesh vertex ({}), found {}",
                    mesh.positions.len(),
                    weights.vertex_count()
                ),
            ));
        }
        if weights.bone_count() != bones.len() {
            return Err(invalid(
                "bones",
                format!(
                    "the skin weights refer to {} bones, {} given",
                    weights.bone_count(),
                    bones.len()
                ),
            ));
        }
        let normals = match &mesh.normals {
            Some(n) => n.clone(),
            None => mesh.vertex_normals(),
        };
        let weights = (0..weights.vertex_count())
            .map(|i| {
                weights
                    .vertex(i)
                    .iter()
                    .map(|inf| (inf.bone, inf.weight))
                    .collect()
            })
            .collect();
        Ok(SkinnedMesh {
            positions: mesh.positions.clone(),
            normals,
            triangles: mesh.triangles.clone(),
            bones,
            weights,
        })
    }
}
