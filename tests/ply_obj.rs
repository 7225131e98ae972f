//! PLY and OBJ readers/writers: hand-written files in every encoding, exact
//! round trips, the bad inputs, and a seeded fuzz that must not panic.
mod common;
use common::SplitMix as Rng;
use glam::Vec3;
use scanbooth::ErrorClass;
use scanbooth::error::Classify;
use scanbooth::geom::{PointCloud, TriMesh};
use scanbooth::io::obj::{ObjErrorKind, encode_obj, parse_obj, read_obj, write_obj};
use scanbooth::io::ply::{
    PlyEncoding, PlyErrorKind, ReadOptions, encode_cloud_ply, encode_mesh_ply, parse_ply,
    parse_ply_with, read_ply, write_cloud_ply, write_mesh_ply,
};
use std::path::PathBuf;

/// A unique temporary folder, removed on drop.
struct TempDir(PathBuf);
impl TempDir {
    fn new(test: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("scanbooth-{}-{test}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
}
impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A `side`×`side` grid mesh with random jitter (exercises arbitrary floats).
fn grid_mesh(side: u32, seed: u64) -> TriMesh {
    let mut rng = Rng(seed);
    let mut positions = Vec::new();
    for r in 0..side {
        for c in 0..side {
            positions.push(Vec3::new(
                c as f32 * 0.01 + rng.f32() * 1e-3,
                r as f32 * 0.01,
                1.5 + rng.f32() * 0.1,
            ));
        }
    }
    let mut triangles = Vec::new();
    for r in 0..side - 1 {
        for c in 0..side - 1 {
            let i = r * side + c;
            triangles.push([i, i + 1, i + side]);
            triangles.push([i + 1, i + side + 1, i + side]);
        }
    }
    TriMesh::new(positions, triangles)
}

fn rich_cloud(n: usize, seed: u64) -> PointCloud {
    let mut rng = Rng(seed);
    PointCloud {
        positions: (0..n)
            .map(|_| Vec3::new(rng.f32(), rng.f32(), rng.f32()))
            .collect(),
        normals: Some(
            (0..n)
                .map(|_| Vec3::new(rng.f32(), rng.f32(), rng.f32()).normalize())
                .collect(),
        ),
        colors: Some((0..n).map(|i| [i as u8, (i * 7) as u8, 255]).collect()),
        camera_ids: Some((0..n).map(|i| (i % 6) as u16 + 1000).collect()),
    }
}

fn bits(v: &[Vec3]) -> Vec<[u32; 3]> {
    v.iter()
        .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
        .collect()
}

// ---------------------------------------------------------------- PLY read

#[test]
fn ply_ascii_cloud_with_attributes_and_unknown_properties() {
    let text = "ply\nformat ascii 1.0\ncomment hand written\n\
        element vertex 2\nproperty float x\nproperty float y\nproperty float z\n\
        property float nx\nproperty float ny\nproperty float nz\n\
        property uchar red\nproperty uchar green\nproperty uchar blue\n\
        property ushort camera_id\nproperty float confidence\n\
        property list uchar int extra_list\n\
        element edge 1\nproperty int vertex1\nproperty int vertex2\n\
        end_header\n\
        0.5 -1.25 2 0 0 1 10 20 30 3 0.9 2 7 8\n\
        1e-3 0 -0 1 0 0 255 0 1 65535 0.1 0\n\
        0 1\n";
    let d = parse_ply(text.as_bytes(), "cloud.ply").unwrap();
    assert_eq!(d.encoding, PlyEncoding::Ascii);
    assert_eq!(
        d.cloud.positions,
        vec![Vec3::new(0.5, -1.25, 2.0), Vec3::new(1e-3, 0.0, -0.0)]
    );
    assert_eq!(d.cloud.normals, Some(vec![Vec3::Z, Vec3::X]));
    assert_eq!(d.cloud.colors, Some(vec![[10, 20, 30], [255, 0, 1]]));
    assert_eq!(d.cloud.camera_ids, Some(vec![3, 65535]));
    assert!(d.triangles.is_empty());
}

/// Header plus payload for a quad and a triangle over four vertices, with
/// the given coordinate type and list types; `be` picks big endian.
fn binary_mesh(coord: &str, count: &str, index: &str, list_name: &str, be: bool) -> Vec<u8> {
    let fmt = if be {
        "binary_big_endian"
    } else {
        "binary_little_endian"
    };
    let mut out = format!(
        "ply\nformat {fmt} 1.0\nelement vertex 4\nproperty {coord} x\nproperty {coord} y\n\
         property {coord} z\nelement face 2\nproperty list {count} {index} {list_name}\n\
         property uchar flags\nend_header\n"
    )
    .into_bytes();
    let verts: [[f64; 3]; 4] = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [1.0, 1.0, 0.5],
        [0.0, 1.0, 0.25],
    ];
    for v in verts {
        for c in v {
            match (coord, be) {
                ("float", false) => out.extend((c as f32).to_le_bytes()),
                ("float", true) => out.extend((c as f32).to_be_bytes()),
                (_, false) => out.extend(c.to_le_bytes()),
                (_, true) => out.extend(c.to_be_bytes()),
            }
        }
    }
    for face in [&[0u32, 1, 2, 3][..], &[0, 2, 3][..]] {
        let n = face.len() as u32;
        let put = |out: &mut Vec<u8>, ty: &str, v: u32| match (ty, be) {
            ("uchar", _) => out.push(v as u8),
            (_, false) => out.extend(v.to_le_bytes()),
            (_, true) => out.extend(v.to_be_bytes()),
        };
        put(&mut out, count, n);
        for &i in face {
            put(&mut out, index, i);
        }
        out.push(0xAB); // flags, ignored
    }
    out
}

#[test]
fn ply_binary_le_and_be_float_and_double_all_count_types() {
    for be in [false, true] {
        for coord in ["float", "double"] {
            for (count, index) in [("uchar", "int"), ("int", "uint"), ("uint", "int")] {
                for name in ["vertex_indices", "vertex_index"] {
                    let bytes = binary_mesh(coord, count, index, name, be);
                    let what = format!("{be} {coord} {count} {index} {name}");
                    let d = parse_ply(&bytes, "m.ply").unwrap_or_else(|e| panic!("{what}: {e}"));
                    let enc = if be {
                        PlyEncoding::BinaryBigEndian
                    } else {
                        PlyEncoding::BinaryLittleEndian
                    };
                    assert_eq!(d.encoding, enc, "{what}");
                    assert_eq!(d.cloud.positions[2], Vec3::new(1.0, 1.0, 0.5), "{what}");
                    assert_eq!(d.cloud.positions[3], Vec3::new(0.0, 1.0, 0.25), "{what}");
                    assert_eq!(d.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 2, 3]], "{what}");
                    assert_eq!(d.polygons_triangulated, 1, "{what}");
                    assert_eq!(d.cloud.normals, None);
                }
            }
        }
    }
}

#[test]
fn ply_ascii_pentagon_is_fan_triangulated() {
    let text = "ply\nformat ascii 1.0\nelement vertex 5\nproperty double x\nproperty double y\n\
        property double z\nelement face 1\nproperty list uint uint vertex_index\nend_header\n\
        0 0 0\n1 0 0\n1 1 0\n0.5 2 0\n0 1 0\n5 0 1 2 3 4\n";
    let d = parse_ply(text.as_bytes(), "pent.ply").unwrap();
    assert_eq!(d.triangles, vec![[0, 1, 2], [0, 2, 3], [0, 3, 4]]);
    assert_eq!(d.polygons_triangulated, 1);
    assert_eq!(d.clone().into_mesh().triangles.len(), 3);
}

// ---------------------------------------------------------- PLY round trip

#[test]
fn ply_binary_mesh_round_trip_over_256_faces_is_bit_exact() {
    // 40×40 grid: 1600 vertices, 3042 faces (> 256: the ply-rs 0.1.3 bug
    // wrote count mod 256 as the list length).
    let mut mesh = grid_mesh(40, 5);
    mesh.colors = Some((0..1600).map(|i| [(i % 256) as u8, 3, 9]).collect());
    mesh.normals = Some(mesh.vertex_normals());
    assert!(mesh.triangles.len() > 256);
    let bytes = encode_mesh_ply(&mesh, PlyEncoding::BinaryLittleEndian).unwrap();
    let back = parse_ply(&bytes, "grid.ply").unwrap();
    assert_eq!(back.encoding, PlyEncoding::BinaryLittleEndian);
    assert_eq!(back.polygons_triangulated, 0);
    let back = back.into_mesh();
    assert_eq!(bits(&back.positions), bits(&mesh.positions));
    assert_eq!(
        bits(back.normals.as_ref().unwrap()),
        bits(mesh.normals.as_ref().unwrap())
    );
    assert_eq!(back.triangles, mesh.triangles);
    assert_eq!(back.colors, mesh.colors);
}

#[test]
fn ply_cloud_round_trips_are_exact_in_all_encodings() {
    let cloud = rich_cloud(300, 9);
    for enc in [
        PlyEncoding::Ascii,
        PlyEncoding::BinaryLittleEndian,
        PlyEncoding::BinaryBigEndian,
    ] {
        let bytes = encode_cloud_ply(&cloud, enc).unwrap();
        let back = parse_ply(&bytes, "cloud.ply").unwrap();
        assert_eq!(back.encoding, enc);
        assert_eq!(
            bits(&back.cloud.positions),
            bits(&cloud.positions),
            "{enc:?}"
        );
        assert_eq!(
            bits(back.cloud.normals.as_ref().unwrap()),
            bits(cloud.normals.as_ref().unwrap())
        );
        assert_eq!(back.cloud.colors, cloud.colors);
        assert_eq!(back.cloud.camera_ids, cloud.camera_ids);
        assert!(back.triangles.is_empty());
    }
}

#[test]
fn ply_ascii_mesh_round_trip_is_exact_and_files_work() {
    let dir = TempDir::new("ply_ascii_mesh_round_trip");
    let mesh = grid_mesh(12, 3);
    let path = dir.0.join("mesh.ply");
    write_mesh_ply(&path, &mesh, PlyEncoding::Ascii).unwrap();
    let back = read_ply(&path).unwrap();
    assert_eq!(back.encoding, PlyEncoding::Ascii);
    let back = back.into_mesh();
    assert_eq!(bits(&back.positions), bits(&mesh.positions));
    assert_eq!(back.triangles, mesh.triangles);

    let cpath = dir.0.join("cloud.ply");
    let cloud = PointCloud::from_positions(mesh.positions.clone());
    write_cloud_ply(&cpath, &cloud, PlyEncoding::BinaryLittleEndian).unwrap();
    assert_eq!(read_ply(&cpath).unwrap().cloud, cloud);

    let missing = dir.0.join("nope.ply");
    let e = read_ply(&missing).unwrap_err();
    assert!(matches!(e.kind(), PlyErrorKind::Io(_)));
    assert!(e.to_string().contains("nope.ply"), "{e}");
    assert_eq!(e.class(), ErrorClass::BadInput);
}

#[test]
fn ply_writer_refuses_inconsistent_input() {
    let mut mesh = grid_mesh(3, 1);
    mesh.triangles.push([0, 1, 99]);
    let e = encode_mesh_ply(&mesh, PlyEncoding::Ascii).unwrap_err();
    assert!(matches!(e.kind(), PlyErrorKind::Invalid(_)));
    assert!(e.to_string().contains("vertex 99"), "{e}");
}

// ---------------------------------------------------------- PLY bad input

#[test]
fn ply_empty_file_is_an_error() {
    let e = parse_ply(b"", "empty.ply").unwrap_err();
    assert!(matches!(e.kind(), PlyErrorKind::Empty));
    assert!(e.to_string().starts_with("empty.ply: empty file"), "{e}");
    assert_eq!(e.class(), ErrorClass::BadInput);
}

#[test]
fn ply_vertex_count_larger_than_data_is_an_error_naming_the_element() {
    let mesh = grid_mesh(4, 2);
    let bytes = encode_mesh_ply(&mesh, PlyEncoding::BinaryLittleEndian).unwrap();
    let mut bad = bytes.clone();
    let at = bytes
        .windows(17)
        .position(|w| w == b"element vertex 16")
        .unwrap();
    bad.splice(at..at + 17, b"element vertex 160".iter().copied());
    let e = parse_ply(&bad, "short.ply").unwrap_err();
    match e.kind() {
        PlyErrorKind::TooShort { element, count, .. } => {
            assert_eq!(element, "vertex");
            assert_eq!(*count, 160);
        }
        k => panic!("wrong kind {k:?}"),
    }
    assert!(
        e.to_string()
            .starts_with("short.ply: the header declares 160 `vertex`"),
        "{e}"
    );
}

#[test]
fn ply_absurd_header_count_fails_fast() {
    let text = "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000000\n\
        property float x\nproperty float y\nproperty float z\nend_header\n";
    let mut bytes = text.as_bytes().to_vec();
    bytes.resize(200, 0);
    // Refused from the header alone: 10^12 vertices would be 12 TB.
    let e = parse_ply(&bytes, "huge.ply").unwrap_err();
    assert!(
        matches!(
            e.kind(),
            PlyErrorKind::TooShort {
                count: 1_000_000_000_000,
                ..
            }
        ),
        "{e}"
    );
    // Same for an element we would skip, and for a property-less element.
    let text = "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n\
        property float z\nelement junk 99999999999\nend_header\n";
    let e = parse_ply(text.as_bytes(), "junk.ply").unwrap_err();
    assert!(
        matches!(e.kind(), PlyErrorKind::TooShort { element, .. } if element == "junk"),
        "{e}"
    );
}

#[test]
fn ply_truncated_inside_faces_is_an_error() {
    let mesh = grid_mesh(5, 4);
    let bytes = encode_mesh_ply(&mesh, PlyEncoding::BinaryLittleEndian).unwrap();
    // Cut half-way through the face list: the minimum-size check passes
    // (one count byte per face), the reader hits the end.
    let cut = &bytes[..bytes.len() - 100];
    let e = parse_ply(cut, "cut.ply").unwrap_err();
    match e.kind() {
        PlyErrorKind::Truncated { element, .. } | PlyErrorKind::TooShort { element, .. } => {
            assert_eq!(element, "face")
        }
        k => panic!("wrong kind {k:?}"),
    }
    assert!(e.to_string().starts_with("cut.ply: "), "{e}");
    // Every strict prefix of a binary file is an error.
    for len in (0..bytes.len()).step_by(7) {
        assert!(parse_ply(&bytes[..len], "p.ply").is_err(), "prefix {len}");
    }
}

#[test]
fn ply_face_index_out_of_range_names_face_and_index() {
    let mut text = String::from(
        "ply\nformat ascii 1.0\nelement vertex 40\nproperty float x\nproperty float y\n\
         property float z\nelement face 13\nproperty list uchar int vertex_indices\nend_header\n",
    );
    for i in 0..40 {
        text += &format!("{i} 0 0\n");
    }
    for _ in 0..12 {
        text += "3 0 1 2\n";
    }
    text += "3 0 99 2\n";
    let e = parse_ply(text.as_bytes(), "mesh.ply").unwrap_err();
    assert_eq!(
        e.to_string(),
        "mesh.ply: face 12 references vertex 99 but there are 40 vertices"
    );
    let neg = text.replace("3 0 99 2", "3 0 -1 2");
    let e = parse_ply(neg.as_bytes(), "mesh.ply").unwrap_err();
    assert!(matches!(
        e.kind(),
        PlyErrorKind::FaceIndex {
            face: 12,
            index: -1,
            ..
        }
    ));
    let short = text.replace("3 0 99 2", "2 0 1");
    let e = parse_ply(short.as_bytes(), "mesh.ply").unwrap_err();
    assert!(
        matches!(e.kind(), PlyErrorKind::FaceTooShort { face: 12, len: 2 }),
        "{e}"
    );
}

#[test]
fn ply_non_finite_coordinates_are_counted() {
    let cloud = PointCloud::from_positions(vec![
        Vec3::ZERO,
        Vec3::new(f32::NAN, 0.0, 0.0),
        Vec3::X,
        Vec3::new(0.0, 0.0, f32::NEG_INFINITY),
    ]);
    // The writer refuses them too, so build the file by hand.
    let mut bytes = b"ply\nformat binary_little_endian 1.0\nelement vertex 4\n\
        property float x\nproperty float y\nproperty float z\nend_header\n"
        .to_vec();
    for p in &cloud.positions {
        for c in p.to_array() {
            bytes.extend(c.to_le_bytes());
        }
    }
    let e = parse_ply(&bytes, "nan.ply").unwrap_err();
    assert!(matches!(
        e.kind(),
        PlyErrorKind::NonFinite { count: 2, first: 1 }
    ));
    assert_eq!(
        e.to_string(),
        "nan.ply: 2 vertices have NaN or infinite coordinates (first: vertex 1)"
    );
    let ok = parse_ply_with(
        &bytes,
        "nan.ply",
        &ReadOptions {
            allow_non_finite: true,
        },
    )
    .unwrap();
    assert_eq!(ok.cloud.len(), 4);
    assert!(ok.cloud.positions[1].x.is_nan());
    assert!(encode_cloud_ply(&cloud, PlyEncoding::Ascii).is_err());
}

#[test]
fn ply_header_problems_name_the_field() {
    let no_vertex = "ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n";
    let e = parse_ply(no_vertex.as_bytes(), "a.ply").unwrap_err();
    assert_eq!(
        e.to_string(),
        "a.ply: the header declares no `vertex` element"
    );

    let int_x = "ply\nformat ascii 1.0\nelement vertex 1\nproperty int x\nproperty float y\nproperty float z\nend_header\n1 2 3\n";
    let e = parse_ply(int_x.as_bytes(), "b.ply").unwrap_err();
    assert_eq!(
        e.to_string(),
        "b.ply: property `vertex.x` is declared as int, expected float or double"
    );

    let half_normals = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nend_header\n1 2 3 4\n";
    let e = parse_ply(half_normals.as_bytes(), "c.ply").unwrap_err();
    assert_eq!(
        e.to_string(),
        "c.ply: element `vertex` has no property `ny`"
    );

    let e = parse_ply(b"not a ply file\n", "d.ply").unwrap_err();
    assert!(matches!(e.kind(), PlyErrorKind::Header(_)), "{e}");
    assert!(e.to_string().starts_with("d.ply: bad header"), "{e}");

    let bad_number = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 two 3\n";
    let e = parse_ply(bad_number.as_bytes(), "e.ply").unwrap_err();
    assert!(
        matches!(e.kind(), PlyErrorKind::Payload { element, .. } if element == "vertex"),
        "{e}"
    );
}

// --------------------------------------------------------------------- OBJ

#[test]
fn obj_all_slash_forms_negative_indices_and_polygons() {
    let text = "# comment\nmtllib body.mtl\no body\n\
        v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0.5 2 0\n\
        vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n\
        vn 0 0 1\n\
        usemtl skin\ns 1\n\
        f 1 2 3\n\
        f 1/1 2/2 3/3 4/4\n\
        f 1//1 3//1 4//1\r\n\
        f 1/1/1 2/2/1 3/3/1 5/4/1 4/1/1   # a pentagon\n\
        f -5 -4 -3\n\
        f -5/-4/-1 -3/-2/-1 -2/-1/-1\n";
    let d = parse_obj(text, "forms.obj").unwrap();
    assert_eq!(d.positions.len(), 5);
    assert_eq!(d.texcoords.len(), 4);
    assert_eq!(d.normal_count, 1);
    assert_eq!(
        d.triangles,
        vec![
            [0, 1, 2],
            [0, 1, 2],
            [0, 2, 3],
            [0, 2, 3],
            [0, 1, 2],
            [0, 2, 4],
            [0, 4, 3],
            [0, 1, 2],
            [0, 2, 3],
        ]
    );
    assert_eq!(d.polygons_triangulated, 2);
    assert!(d.groups.is_empty());
}

#[test]
fn obj_groups_record_ranges_and_vertex_sets() {
    let text = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nv 2 1 0\n\
        f 1 2 3\n\
        g body\nf 1 2 3 4\n\
        g joint-head\nf 2 5 6\n\
        g body helper\nf 2 5 6 3\n\
        g empty\n\
        g body\nf 4 3 6\n";
    let d = parse_obj(text.as_bytes(), "groups.obj").unwrap();
    assert_eq!(d.triangles.len(), 1 + 2 + 1 + 2 + 1);
    let names: Vec<&str> = d.groups.iter().map(|g| g.name.as_str()).collect();
    assert_eq!(names, vec!["body", "joint-head", "helper", "empty"]);
    let body = d.group("body").unwrap();
    assert_eq!(body.triangle_ranges, vec![1..3, 4..7]);
    assert_eq!(body.triangle_count(), 5);
    assert_eq!(body.vertices, vec![0, 1, 2, 3, 4, 5]);
    let head = d.group("joint-head").unwrap();
    assert_eq!(head.triangle_ranges, vec![3..4]);
    assert_eq!(head.vertices, vec![1, 4, 5]);
    let helper = d.group("helper").unwrap();
    assert_eq!(helper.triangle_ranges, vec![4..6]);
    assert_eq!(helper.vertices, vec![1, 2, 4, 5]);
    let empty = d.group("empty").unwrap();
    assert!(empty.triangle_ranges.is_empty() && empty.vertices.is_empty());
}

#[test]
fn obj_bad_indices_name_file_line_and_problem() {
    let head = "v 0 0 0\nv 1 0 0\nv 1 1 0\n";
    let cases: [(&str, &str); 8] = [
        (
            "f 0 1 2",
            "base.obj:4: face index 0 is invalid (OBJ indices start at 1)",
        ),
        (
            "f 1 2 4",
            "base.obj:4: face index 4 refers to nothing: 3 defined before this line",
        ),
        (
            "f -4 1 2",
            "base.obj:4: face index -4 refers to nothing: 3 defined before this line",
        ),
        (
            "f 1/1 2/1 3/1",
            "base.obj:4: texture coordinate index 1 refers to nothing: 0 defined before this line",
        ),
        (
            "f 1//2 2 3",
            "base.obj:4: normal index 2 refers to nothing: 0 defined before this line",
        ),
        (
            "f 1 2",
            "base.obj:4: face has 2 vertices, expected at least 3",
        ),
        (
            "f 1 x 3",
            "base.obj:4: `f` expects vertex references like 1, 1/2, 1//3 or 1/2/3, found `x`",
        ),
        (
            "v 1 2",
            "base.obj:4: `v` expects three numbers x y z, found `end of line`",
        ),
    ];
    for (line, message) in cases {
        let e = parse_obj(format!("{head}{line}\n"), "base.obj").unwrap_err();
        assert_eq!(e.to_string(), message);
        assert_eq!(e.line, Some(4));
        assert_eq!(e.class(), ErrorClass::BadInput);
    }
    let e = parse_obj("v 0 nan 0\n", "n.obj").unwrap_err();
    assert!(matches!(e.kind, ObjErrorKind::NonFinite { statement: "v" }));
}

#[test]
fn obj_face_with_too_many_vertices_is_refused() {
    let mut text = String::from("v 0 0 0\nf");
    for _ in 0..65_537 {
        text.push_str(" 1");
    }
    let e = parse_obj(&text, "long.obj").unwrap_err();
    assert!(matches!(e.kind, ObjErrorKind::FaceTooLong));
    assert_eq!(
        e.to_string(),
        "long.obj:2: face has more than 65536 vertices"
    );
}

#[test]
fn obj_round_trip_is_exact() {
    let dir = TempDir::new("obj_round_trip");
    let mut mesh = grid_mesh(15, 8);
    let path = dir.0.join("m.obj");
    write_obj(&path, &mesh).unwrap();
    let back = read_obj(&path).unwrap();
    assert_eq!(bits(&back.positions), bits(&mesh.positions));
    assert_eq!(back.triangles, mesh.triangles);
    assert_eq!(back.normal_count, 0);

    mesh.normals = Some(mesh.vertex_normals());
    let text = encode_obj(&mesh);
    assert!(text.contains("//"));
    let back = parse_obj(&text, "n.obj").unwrap();
    assert_eq!(back.normal_count, mesh.positions.len());
    assert_eq!(back.to_mesh().triangles, mesh.triangles);

    let e = read_obj(&dir.0.join("missing.obj")).unwrap_err();
    assert!(e.to_string().contains("missing.obj"), "{e}");
}

// -------------------------------------------------------------------- fuzz

fn mutate(rng: &mut Rng, valid: &[u8]) -> Vec<u8> {
    let mut b = valid.to_vec();
    match rng.below(4) {
        0 => b.truncate(rng.below(valid.len() + 1)),
        1 => {
            for _ in 0..1 + rng.below(8) {
                let i = rng.below(b.len());
                b[i] ^= 1 << rng.below(8);
            }
        }
        2 => {
            for _ in 0..1 + rng.below(4) {
                let i = rng.below(b.len());
                b[i] = rng.next_u64() as u8;
            }
        }
        _ => {
            let i = rng.below(b.len());
            let extra: Vec<u8> = (0..rng.below(16)).map(|_| rng.next_u64() as u8).collect();
            b.splice(i..i, extra);
        }
    }
    b
}

#[test]
fn fuzz_parsers_never_panic() {
    let mut rng = Rng(2024);
    // Random bytes: never a valid file (a PLY must start with `ply`).
    for _ in 0..2000 {
        let len = rng.below(300);
        let bytes: Vec<u8> = (0..len).map(|_| rng.next_u64() as u8).collect();
        if !bytes.starts_with(b"ply") {
            assert!(parse_ply(&bytes, "fuzz.ply").is_err());
        }
        let _ = parse_obj(&bytes, "fuzz.obj");
    }
    // Mutations of valid files in every encoding.
    let mut mesh = grid_mesh(6, 1);
    mesh.colors = Some(vec![[1, 2, 3]; 36]);
    let mut valid: Vec<Vec<u8>> = [
        PlyEncoding::Ascii,
        PlyEncoding::BinaryLittleEndian,
        PlyEncoding::BinaryBigEndian,
    ]
    .into_iter()
    .map(|e| encode_mesh_ply(&mesh, e).unwrap())
    .collect();
    valid.push(encode_cloud_ply(&rich_cloud(20, 3), PlyEncoding::BinaryLittleEndian).unwrap());
    valid.push(binary_mesh("double", "int", "uint", "vertex_index", true));
    let obj = encode_obj(&mesh).into_bytes();
    for _ in 0..1500 {
        let base = &valid[rng.below(valid.len())];
        let bad = mutate(&mut rng, base);
        if let Ok(d) = parse_ply(&bad, "mut.ply") {
            // Whatever parses must be internally consistent.
            let n = d.cloud.len();
            assert!(d.triangles.iter().flatten().all(|&i| (i as usize) < n));
            d.cloud.validate().unwrap();
        }
        let bad = mutate(&mut rng, &obj);
        if let Ok(d) = parse_obj(&bad, "mut.obj") {
            let n = d.positions.len();
            assert!(d.triangles.iter().flatten().all(|&i| (i as usize) < n));
        }
    }
}

// ------------------------------------------------------------------ trimesh

/// Our PLY output opens in trimesh (an independent reader) with the right
/// counts and first vertex. Ignored by default because it needs Python with
/// trimesh and numpy; `.ci/run` runs it explicitly after
/// `pip install trimesh numpy`. Run explicitly without trimesh, it fails
/// (it must not pass without having checked anything).
#[test]
#[ignore = "needs python3 with trimesh and numpy"]
fn ply_opens_in_trimesh() {
    let probe = std::process::Command::new("python3")
        .args(["-c", "import trimesh, numpy"])
        .status();
    assert!(
        matches!(probe, Ok(s) if s.success()),
        "ply_opens_in_trimesh: python3 cannot import trimesh and numpy (pip install trimesh numpy)"
    );
    let dir = TempDir::new("ply_opens_in_trimesh");
    let mut mesh = grid_mesh(30, 12);
    mesh.normals = Some(mesh.vertex_normals());
    mesh.colors = Some((0..900).map(|i| [(i % 256) as u8, 100, 200]).collect());
    let cloud = rich_cloud(500, 4);
    let sidecar = |name: &str, vertices: usize, faces: usize, first: Vec3| {
        let json = serde_json::json!({
            "vertices": vertices,
            "faces": faces,
            "first_vertex": [first.x as f64, first.y as f64, first.z as f64],
        });
        std::fs::write(dir.0.join(format!("{name}.json")), json.to_string()).unwrap();
    };
    for (enc, tag) in [
        (PlyEncoding::Ascii, "ascii"),
        (PlyEncoding::BinaryLittleEndian, "binary"),
    ] {
        let name = format!("mesh_{tag}");
        write_mesh_ply(&dir.0.join(format!("{name}.ply")), &mesh, enc).unwrap();
        sidecar(
            &name,
            mesh.positions.len(),
            mesh.triangles.len(),
            mesh.positions[0],
        );
        let name = format!("cloud_{tag}");
        write_cloud_ply(&dir.0.join(format!("{name}.ply")), &cloud, enc).unwrap();
        sidecar(&name, cloud.len(), 0, cloud.positions[0]);
    }
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/python/check_ply_trimesh.py"
    );
    let out = std::process::Command::new("python3")
        .arg(script)
        .arg(&dir.0)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "trimesh check failed:\n{stdout}");
    assert!(stdout.contains("4/4 files match"), "{stdout}");
}
