//! Indexed triangle meshes and their files.
//!
//! PLY files are binary little-endian: `element vertex` with `float x, y, z`
//! and `element face` with `property list uchar int vertex_indices`, which
//! every mesh viewer opens. OBJ files hold `v` and `f` lines only. Both are
//! written atomically: the bytes go to a temporary file beside the target,
//! are synced, and the file is renamed over the target, so a reader (or a
//! crash) sees either the old file or the complete new one.

use crate::error::{GeometryError, Result};
use glam::DVec3;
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

    /// The mesh as a binary little-endian PLY file.
    pub fn encode_ply(&self) -> Vec<u8> {
        let header = format!(
            "ply\nformat binary_little_endian 1.0\ncomment screwsplat-geometry mesh\n\
             element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
             element face {}\nproperty list uchar int vertex_indices\nend_header\n",
            self.vertices.len(),
            self.triangles.len()
        );
        let mut out =
            Vec::with_capacity(header.len() + 12 * self.vertices.len() + 13 * self.triangles.len());
        out.extend_from_slice(header.as_bytes());
        for v in &self.vertices {
            for x in v {
                out.extend_from_slice(&x.to_le_bytes());
            }
        }
        for t in &self.triangles {
            out.push(3);
            for &i in t {
                // PLY's `int` is signed: [`Mesh::write_ply`] refuses meshes
                // whose indices would not fit.
                out.extend_from_slice(&i.to_le_bytes());
            }
        }
        out
    }

    /// Parses a PLY file in the layout [`Mesh::encode_ply`] writes.
    ///
    /// Accepts `vertex_indices` or `vertex_index` as the face list name and
    /// `int` or `uint` indices; anything else (ASCII, big-endian, further
    /// properties) is rejected with a message saying what was found.
    pub fn decode_ply(bytes: &[u8]) -> std::result::Result<Mesh, String> {
        let (header, body) = split_header(bytes)?;
        let mut lines = header.lines().map(str::trim).filter(|l| !l.is_empty());
        if lines.next() != Some("ply") {
            return Err("does not start with 'ply'".into());
        }
        let mut format = None;
        let mut n_vertices = None;
        let mut n_faces = None;
        let mut vertex_props = Vec::new();
        let mut face_list = None;
        let mut current = "";
        for line in lines {
            let words: Vec<&str> = line.split_whitespace().collect();
            match words.as_slice() {
                ["format", f, _] => format = Some(f.to_string()),
                ["comment", ..] | ["obj_info", ..] => {}
                ["element", "vertex", n] => {
                    n_vertices = Some(parse_count(n)?);
                    current = "vertex";
                }
                ["element", "face", n] => {
                    n_faces = Some(parse_count(n)?);
                    current = "face";
                }
                ["element", name, _] => return Err(format!("unexpected element '{name}'")),
                ["property", "list", count, index, name] if current == "face" => {
                    if face_list.is_some() {
                        return Err("more than one face property".into());
                    }
                    face_list = Some((count.to_string(), index.to_string(), name.to_string()));
                }
                ["property", ty, name] if current == "vertex" => {
                    vertex_props.push((ty.to_string(), name.to_string()));
                }
                ["end_header"] => break,
                _ => return Err(format!("unexpected header line '{line}'")),
            }
        }
        if format.as_deref() != Some("binary_little_endian") {
            return Err(format!(
                "format is {}, expected binary_little_endian",
                format.as_deref().unwrap_or("missing")
            ));
        }
        let expected_props = [("float", "x"), ("float", "y"), ("float", "z")];
        if vertex_props.len() != 3
            || vertex_props
                .iter()
                .zip(expected_props)
                .any(|((t, n), (et, en))| t != et || n != en)
        {
            return Err(format!(
                "vertex properties are {vertex_props:?}, expected float x, y, z"
            ));
        }
        let n_vertices = n_vertices.ok_or("no vertex element")?;
        let n_faces = n_faces.unwrap_or(0);
        let signed = match &face_list {
            None if n_faces == 0 => true,
            None => return Err("face element without a vertex index list".into()),
            Some((count, index, name)) => {
                if count != "uchar" && count != "uint8" {
                    return Err(format!("face list count type is {count}, expected uchar"));
                }
                if name != "vertex_indices" && name != "vertex_index" {
                    return Err(format!("face list is named '{name}'"));
                }
                match index.as_str() {
                    "int" | "int32" => true,
                    "uint" | "uint32" => false,
                    other => return Err(format!("face index type is {other}, expected int")),
                }
            }
        };

        let vertex_bytes = n_vertices.checked_mul(12).ok_or("vertex count overflows")?;
        if body.len() < vertex_bytes {
            return Err(format!(
                "file ends inside the vertices ({} bytes for {n_vertices} vertices)",
                body.len()
            ));
        }
        let (vbody, mut fbody) = body.split_at(vertex_bytes);
        let vertices: Vec<[f32; 3]> = vbody
            .chunks_exact(12)
            .map(|c| {
                let f = |k: usize| f32::from_le_bytes([c[k], c[k + 1], c[k + 2], c[k + 3]]);
                [f(0), f(4), f(8)]
            })
            .collect();
        let mut triangles = Vec::with_capacity(n_faces.min(body.len() / 13));
        for face in 0..n_faces {
            let Some((&count, rest)) = fbody.split_first() else {
                return Err(format!("file ends at face {face} of {n_faces}"));
            };
            if count != 3 {
                return Err(format!("face {face} has {count} vertices, expected 3"));
            }
            if rest.len() < 12 {
                return Err(format!("file ends inside face {face} of {n_faces}"));
            }
            let mut t = [0u32; 3];
            for (k, slot) in t.iter_mut().enumerate() {
                let b = [
                    rest[4 * k],
                    rest[4 * k + 1],
                    rest[4 * k + 2],
                    rest[4 * k + 3],
                ];
                *slot = if signed {
                    let i = i32::from_le_bytes(b);
                    u32::try_from(i).map_err(|_| format!("face {face} has negative index {i}"))?
                } else {
                    u32::from_le_bytes(b)
                };
            }
            triangles.push(t);
            fbody = &rest[12..];
        }
        if !fbody.is_empty() {
            return Err(format!("{} bytes after the last face", fbody.len()));
        }
        let mesh = Mesh {
            vertices,
            triangles,
        };
        mesh.validate().map_err(|e| e.to_string())?;
        Ok(mesh)
    }

    /// Writes the mesh as binary little-endian PLY, atomically.
    pub fn write_ply(&self, path: &Path) -> Result<()> {
        self.validate()?;
        if self.vertices.len() > i32::MAX as usize {
            return Err(GeometryError::Parameter(format!(
                "{} vertices do not fit PLY's signed 32-bit indices",
                self.vertices.len()
            )));
        }
        write_atomic(path, &self.encode_ply())
    }

    /// Reads a PLY file written by [`Mesh::write_ply`].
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

    /// Writes the mesh as Wavefront OBJ, atomically.
    pub fn write_obj(&self, path: &Path) -> Result<()> {
        self.validate()?;
        write_atomic(path, self.encode_obj().as_bytes())
    }
}

/// Splits a PLY file at the end of its header line.
fn split_header(bytes: &[u8]) -> std::result::Result<(&str, &[u8]), String> {
    const END: &[u8] = b"end_header";
    let at = bytes
        .windows(END.len())
        .position(|w| w == END)
        .ok_or("no end_header")?;
    let mut body = at + END.len();
    if bytes.get(body) == Some(&b'\r') {
        body += 1;
    }
    if bytes.get(body) != Some(&b'\n') {
        return Err("end_header is not followed by a newline".into());
    }
    let header = std::str::from_utf8(&bytes[..body]).map_err(|_| "header is not text")?;
    Ok((header, &bytes[body + 1..]))
}

fn parse_count(s: &str) -> std::result::Result<usize, String> {
    s.parse()
        .map_err(|_| format!("element count '{s}' is not a number"))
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
        let bytes = tetrahedron().encode_ply();
        assert_eq!(Mesh::decode_ply(&bytes).unwrap(), tetrahedron());
        let cut = Mesh::decode_ply(&bytes[..bytes.len() - 5]).unwrap_err();
        assert!(cut.contains("ends inside face 3"), "{cut}");
        let mut extra = bytes.clone();
        extra.push(0);
        assert!(
            Mesh::decode_ply(&extra)
                .unwrap_err()
                .contains("after the last face")
        );
        let ascii = String::from_utf8_lossy(&bytes).replace("binary_little_endian", "ascii");
        assert!(
            Mesh::decode_ply(ascii.as_bytes())
                .unwrap_err()
                .contains("expected binary_little_endian")
        );
        assert!(
            Mesh::decode_ply(b"hello")
                .unwrap_err()
                .contains("end_header")
        );
    }
}
