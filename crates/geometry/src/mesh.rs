//! Indexed triangle meshes and their files.
//!
//! PLY files are written binary little-endian: `element vertex` with
//! `float x, y, z` and `element face` with `property list uchar int
//! vertex_indices`, which every mesh viewer opens; other tools' PLY meshes
//! (ascii, big-endian, more properties, polygons) are read too. OBJ files hold `v` and `f` lines only. Both are
//! written atomically: the bytes go to a temporary file beside the target,
//! are synced, and the file is renamed over the target, so a reader (or a
//! crash) sees either the old file or the complete new one.

use crate::error::{GeometryError, Result};
use glam::DVec3;
use screwsplat_ply::{Element, Encoding, Header, Property, Reader, Scalar, Writer};
use std::path::Path;

/// An indexed triangle mesh.
///
/// Triangles wind counter-clockwise seen from the outside, so
/// [`Mesh::signed_volume`] of a closed mesh is positive.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions in scene units.
    pub vertices: Vec<[f32; 3]>,
    /// Vertex indices of each triangle.
    pub triangles: Vec<[u32; 3]>,
}

impl Mesh {
    /// A mesh from its parts, after [`Mesh::validate`].
    pub fn new(vertices: Vec<[f32; 3]>, triangles: Vec<[u32; 3]>) -> Result<Self> {
        let mesh = Self {
            vertices,
            triangles,
        };
        mesh.validate()?;
        Ok(mesh)
    }

    /// Checks that every vertex is finite and every index is in range.
    pub fn validate(&self) -> Result<()> {
        if let Some(index) = crate::point::first_non_finite(&self.vertices) {
            return Err(GeometryError::NonFinite {
                what: "mesh vertices",
                index,
            });
        }
        let n = self.vertices.len();
        for (triangle, t) in self.triangles.iter().enumerate() {
            if let Some(&vertex) = t.iter().find(|&&i| i as usize >= n) {
                return Err(GeometryError::BadIndex {
                    triangle,
                    vertex,
                    vertices: n,
                });
            }
        }
        Ok(())
    }

    /// Whether the mesh has no triangles.
    pub fn is_empty(&self) -> bool {
        self.triangles.is_empty()
    }

    /// Corner positions of triangle `t`, in f64; `None` when an index is
    /// out of range.
    pub fn triangle(&self, t: usize) -> Option<[DVec3; 3]> {
        let tri = self.triangles.get(t)?;
        let mut out = [DVec3::ZERO; 3];
        for (o, &i) in out.iter_mut().zip(tri) {
            *o = DVec3::from_array(self.vertices.get(i as usize)?.map(f64::from));
        }
        Some(out)
    }

    /// Area of triangle `t` (0 when it does not exist).
    pub fn triangle_area(&self, t: usize) -> f64 {
        self.triangle(t)
            .map_or(0.0, |[a, b, c]| 0.5 * (b - a).cross(c - a).length())
    }

    /// Total surface area, summed in f64.
    pub fn area(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| self.triangle_area(t))
            .sum()
    }

    /// Volume enclosed by a closed, outward-wound mesh (negative when wound
    /// inward); meaningless for open meshes.
    pub fn signed_volume(&self) -> f64 {
        (0..self.triangles.len())
            .filter_map(|t| self.triangle(t))
            .map(|[a, b, c]| a.dot(b.cross(c)) / 6.0)
            .sum()
    }

    /// Axis-aligned bounds `(min, max)` of the vertices; `None` without
    /// vertices.
    pub fn bounds(&self) -> Option<(DVec3, DVec3)> {
        crate::point::bounds_of(&self.vertices)
    }

    /// The mesh as a binary little-endian PLY file; refuses meshes whose
    /// indices would not fit PLY's signed 32-bit `int`.
    pub fn encode_ply(&self) -> Result<Vec<u8>> {
        self.validate()?;
        if self.vertices.len() > i32::MAX as usize {
            return Err(GeometryError::Parameter(format!(
                "{} vertices do not fit PLY's signed 32-bit indices",
                self.vertices.len()
            )));
        }
        let xyz = ["x", "y", "z"].map(|a| Property::scalar(Scalar::F32, a));
        let faces = Property::list(Scalar::U8, Scalar::I32, "vertex_indices");
        let mut header = Header::new(
            Encoding::BinaryLittleEndian,
            vec![
                Element::new("vertex", self.vertices.len(), xyz.to_vec()),
                Element::new("face", self.triangles.len(), vec![faces]),
            ],
        );
        header.comments.push("screwsplat-geometry mesh".into());
        let mut w = Writer::new(header);
        let fit = |e: screwsplat_ply::PlyError| GeometryError::Parameter(e.to_string());
        for v in &self.vertices {
            for &x in v {
                w.push(x as f64).map_err(fit)?;
            }
        }
        for t in &self.triangles {
            w.push_list(&t.map(f64::from)).map_err(fit)?;
        }
        w.finish().map_err(fit)
    }

    /// Parses a PLY mesh: a `vertex` element with `x, y, z` (further
    /// properties are ignored) and an optional `face` element with a
    /// `vertex_indices` (or `vertex_index`) list, in any encoding and
    /// scalar types. Polygons are split into triangle fans.
    pub fn decode_ply(bytes: &[u8]) -> std::result::Result<Mesh, String> {
        let mut reader = Reader::new(bytes).map_err(|e| e.to_string())?;
        let header = reader.header().clone();
        let vertex = header.element("vertex").ok_or("no vertex element")?;
        let axis = |a: &str| {
            vertex
                .property(a)
                .filter(|&k| vertex.properties[k].list.is_none())
                .ok_or_else(|| format!("the vertex element has no {a} property"))
        };
        let xyz = [axis("x")?, axis("y")?, axis("z")?];
        let mut vertices = Vec::with_capacity(vertex.count.min(bytes.len() / 3));
        reader
            .read("vertex", |row| {
                vertices.push(xyz.map(|k| row.get(k) as f32));
                Ok(())
            })
            .map_err(|e| e.to_string())?;
        let mut triangles = Vec::new();
        if let Some(face) = header.element("face") {
            let list = ["vertex_indices", "vertex_index"]
                .iter()
                .find_map(|n| face.property(n))
                .filter(|&k| face.properties[k].list.is_some())
                .ok_or("the face element has no vertex_indices list")?;
            reader
                .read("face", |row| {
                    let ids = row.list(list);
                    if ids.len() < 3 {
                        return Err(format!("a face of {} vertices", ids.len()));
                    }
                    let id = |i: f64| {
                        u32::try_from(i as i64).map_err(|_| format!("negative vertex index {i}"))
                    };
                    let first = id(ids[0])?;
                    for pair in ids[1..].windows(2) {
                        triangles.push([first, id(pair[0])?, id(pair[1])?]);
                    }
                    Ok(())
                })
                .map_err(|e| e.to_string())?;
        }
        reader.finish().map_err(|e| e.to_string())?;
        let mesh = Mesh {
            vertices,
            triangles,
        };
        mesh.validate().map_err(|e| e.to_string())?;
        Ok(mesh)
    }

    /// Writes the mesh as binary little-endian PLY, atomically.
    pub fn write_ply(&self, path: &Path) -> Result<()> {
        write_atomic(path, &self.encode_ply()?)
    }

    /// Reads a PLY mesh file ([`Mesh::decode_ply`]).
    pub fn read_ply(path: &Path) -> Result<Mesh> {
        let bytes = std::fs::read(path).map_err(|source| GeometryError::Io {
            path: path.to_path_buf(),
            action: "cannot read",
            source,
        })?;
        Mesh::decode_ply(&bytes).map_err(|message| GeometryError::Format {
            path: path.to_path_buf(),
            message,
        })
    }

    /// The mesh as Wavefront OBJ text (1-based indices).
    pub fn encode_obj(&self) -> String {
        use std::fmt::Write as _;
        let mut s = String::with_capacity(40 * self.vertices.len() + 30 * self.triangles.len());
        s.push_str("# screwsplat-geometry mesh\n");
        for [x, y, z] in &self.vertices {
            // `{}` on f32 prints the shortest text that reads back exactly.
            let _ = writeln!(s, "v {x} {y} {z}");
        }
        for [a, b, c] in &self.triangles {
            let _ = writeln!(s, "f {} {} {}", *a as u64 + 1, *b as u64 + 1, *c as u64 + 1);
        }
        s
    }

    /// The mesh as Wavefront OBJ text with texture coordinates: `uvs` holds
    /// three per triangle (its corners in order, OBJ's `v` up), and the
    /// faces use material `material` of the file `mtllib`.
    pub fn encode_obj_textured(
        &self,
        uvs: &[[f32; 2]],
        mtllib: &str,
        material: &str,
    ) -> Result<String> {
        use std::fmt::Write as _;
        if uvs.len() != 3 * self.triangles.len() {
            return Err(GeometryError::Parameter(format!(
                "{} texture coordinates for {} triangles (3 each)",
                uvs.len(),
                self.triangles.len()
            )));
        }
        let mut s = String::with_capacity(40 * self.vertices.len() + 70 * self.triangles.len());
        s.push_str("# screwsplat-geometry mesh\n");
        let _ = writeln!(s, "mtllib {mtllib}");
        for [x, y, z] in &self.vertices {
            let _ = writeln!(s, "v {x} {y} {z}");
        }
        for [u, v] in uvs {
            let _ = writeln!(s, "vt {u} {v}");
        }
        let _ = writeln!(s, "usemtl {material}");
        for (t, [a, b, c]) in self.triangles.iter().enumerate() {
            let (a, b, c) = (*a as u64 + 1, *b as u64 + 1, *c as u64 + 1);
            let k = 3 * t as u64;
            let _ = writeln!(s, "f {a}/{} {b}/{} {c}/{}", k + 1, k + 2, k + 3);
        }
        Ok(s)
    }

    /// Writes the mesh as Wavefront OBJ, atomically.
    pub fn write_obj(&self, path: &Path) -> Result<()> {
        self.validate()?;
        write_atomic(path, self.encode_obj().as_bytes())
    }
}

/// Writes `bytes` to `path` atomically and durably
/// ([`screwsplat_files::write_atomic`]).
pub(crate) fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    screwsplat_files::write_atomic(path, bytes).map_err(|e| GeometryError::Io {
        path: e.path,
        action: e.action,
        source: e.source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetrahedron() -> Mesh {
        Mesh::new(
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
            ],
            vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        )
        .unwrap()
    }

    #[test]
    fn tetrahedron_measures() {
        let m = tetrahedron();
        let expected_area = 1.5 + 0.5 * 3f64.sqrt();
        assert!((m.area() - expected_area).abs() < 1e-6);
        assert!((m.signed_volume() - 1.0 / 6.0).abs() < 1e-7);
        let (lo, hi) = m.bounds().unwrap();
        assert_eq!(lo, DVec3::ZERO);
        assert_eq!(hi, DVec3::ONE);
    }

    #[test]
    fn rejects_bad_meshes() {
        let err = Mesh::new(vec![[0.0; 3]], vec![[0, 0, 1]]).unwrap_err();
        assert!(matches!(
            err,
            GeometryError::BadIndex {
                triangle: 0,
                vertex: 1,
                vertices: 1
            }
        ));
        let err = Mesh::new(vec![[0.0, f32::NAN, 0.0]], vec![]).unwrap_err();
        assert!(matches!(err, GeometryError::NonFinite { index: 0, .. }));
    }

    #[test]
    fn ply_decoder_reports_damage() {
        let bytes = tetrahedron().encode_ply().unwrap();
        assert_eq!(Mesh::decode_ply(&bytes).unwrap(), tetrahedron());
        let cut = Mesh::decode_ply(&bytes[..bytes.len() - 5]).unwrap_err();
        assert!(cut.contains("face 3: the file ends early"), "{cut}");
        let mut extra = bytes.clone();
        extra.push(0);
        assert!(
            Mesh::decode_ply(&extra)
                .unwrap_err()
                .contains("follow the last PLY row")
        );
        assert!(
            Mesh::decode_ply(b"hello")
                .unwrap_err()
                .contains("not a PLY file")
        );
        let line = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n\
                    property float z\nelement face 1\nproperty list uchar int vertex_indices\n\
                    end_header\n0 0 0\n1 1 1\n2 0 1\n";
        assert!(
            Mesh::decode_ply(line.as_bytes())
                .unwrap_err()
                .contains("face 0: a face of 2 vertices")
        );
    }

    #[test]
    fn ply_meshes_of_other_tools_are_read() {
        // Ascii, double positions, normals, a quad and a uint index list.
        let text = "ply\nformat ascii 1.0\nelement vertex 4\nproperty double x\n\
                    property double y\nproperty double z\nproperty float nx\n\
                    element face 1\nproperty list uchar uint vertex_index\nend_header\n\
                    0 0 0 1\n1 0 0 1\n1 1 0 1\n0 1 0 1\n4 0 1 2 3\n";
        let m = Mesh::decode_ply(text.as_bytes()).unwrap();
        assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3]]);
        assert_eq!(m.vertices[2], [1.0, 1.0, 0.0]);
        assert!((m.area() - 1.0).abs() < 1e-12);
        // Big-endian, and no faces at all: a point set.
        let mut b = b"ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty float z\n\
                      property float y\nproperty float x\nend_header\n"
            .to_vec();
        for v in [3f32, 2.0, 1.0] {
            b.extend_from_slice(&v.to_be_bytes());
        }
        let m = Mesh::decode_ply(&b).unwrap();
        assert_eq!((m.vertices, m.triangles.len()), (vec![[1.0, 2.0, 3.0]], 0));
    }
}
