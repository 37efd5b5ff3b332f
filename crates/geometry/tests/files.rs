//! Mesh files: write, read back, and refuse what cannot be written.

use screwsplat_geometry::{GeometryError, Mesh};

fn octahedron() -> Mesh {
    Mesh::new(
        vec![
            [0.1, 0.0, 0.0],
            [-0.1, 0.0, 0.0],
            [0.0, 0.1, 0.0],
            [0.0, -0.1, 0.0],
            [0.0, 0.0, 0.1],
            [0.0, 0.0, -0.1234567],
        ],
        vec![
            [0, 2, 4],
            [2, 1, 4],
            [1, 3, 4],
            [3, 0, 4],
            [2, 0, 5],
            [1, 2, 5],
            [3, 1, 5],
            [0, 3, 5],
        ],
    )
    .unwrap()
}

#[test]
fn ply_round_trip_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mesh.ply");
    let mesh = octahedron();
    assert!(mesh.signed_volume() > 0.0);
    mesh.write_ply(&path).unwrap();
    assert_eq!(Mesh::read_ply(&path).unwrap(), mesh);
    // Overwriting replaces the file and leaves no temporary beside it.
    let smaller = Mesh::new(mesh.vertices.clone(), mesh.triangles[..3].to_vec()).unwrap();
    smaller.write_ply(&path).unwrap();
    assert_eq!(Mesh::read_ply(&path).unwrap(), smaller);
    let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(names.len(), 1);
    // An empty mesh is a valid file too.
    Mesh::default().write_ply(&path).unwrap();
    assert_eq!(Mesh::read_ply(&path).unwrap(), Mesh::default());
}

#[test]
fn obj_round_trip_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mesh.obj");
    let mesh = octahedron();
    mesh.write_obj(&path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    // A minimal reader: OBJ holds only `v` and `f` lines here.
    let mut back = Mesh::default();
    for line in text.lines() {
        let mut w = line.split_whitespace();
        match w.next() {
            Some("v") => {
                let v: Vec<f32> = w.map(|x| x.parse().unwrap()).collect();
                back.vertices.push([v[0], v[1], v[2]]);
            }
            Some("f") => {
                let f: Vec<u32> = w.map(|x| x.parse::<u32>().unwrap() - 1).collect();
                back.triangles.push([f[0], f[1], f[2]]);
            }
            Some("#") | None => {}
            Some(other) => panic!("unexpected OBJ line kind {other}"),
        }
    }
    assert_eq!(back, mesh);
}

#[test]
fn invalid_meshes_and_files_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.ply");
    let bad = Mesh {
        vertices: vec![[0.0; 3]],
        triangles: vec![[0, 0, 3]],
    };
    assert!(matches!(
        bad.write_ply(&path),
        Err(GeometryError::BadIndex { vertex: 3, .. })
    ));
    assert!(matches!(
        bad.write_obj(&path),
        Err(GeometryError::BadIndex { .. })
    ));
    // Nothing was left behind.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);

    assert!(matches!(
        Mesh::read_ply(&path),
        Err(GeometryError::Io { .. })
    ));
    std::fs::write(&path, b"ply\nformat ascii 1.0\nend_header\n").unwrap();
    let err = Mesh::read_ply(&path).unwrap_err();
    assert!(matches!(err, GeometryError::Format { .. }));
    assert!(err.to_string().contains("bad.ply"), "{err}");

    // A PLY whose face points past the vertices is refused on reading.
    let mut bytes = octahedron().encode_ply().unwrap();
    let n = bytes.len();
    bytes[n - 4..].copy_from_slice(&9i32.to_le_bytes());
    std::fs::write(&path, &bytes).unwrap();
    let err = Mesh::read_ply(&path).unwrap_err();
    assert!(err.to_string().contains("vertex 9"), "{err}");

    // A directory cannot be replaced by a file.
    assert!(matches!(
        octahedron().write_ply(dir.path()),
        Err(GeometryError::Io { .. })
    ));
}
