//! Point sets as PLY files: ground-truth surface samples travel this way
//! so that any point-cloud viewer can open them.
//!
//! The writer emits binary little-endian `float` x/y/z. The reader takes
//! ascii, binary little- and big-endian files with any scalar property
//! types and further elements (faces, ...), and keeps only the vertex
//! positions.

use crate::error::{DataError, read_file};
use glam::DVec3;
use screwsplat_ply::{Element, Encoding, Header, Property, Reader, Scalar, Writer};
use std::path::Path;

/// Writes `points` as a binary little-endian PLY file.
pub fn write_ply(path: &Path, points: &[DVec3]) -> Result<(), DataError> {
    crate::error::write_file(path, &encode_ply(points))
}

/// Encodes `points` as a binary little-endian PLY file with `float` x/y/z.
pub fn encode_ply(points: &[DVec3]) -> Vec<u8> {
    let xyz = ["x", "y", "z"].map(|a| Property::scalar(Scalar::F32, a));
    let header = Header::new(
        Encoding::BinaryLittleEndian,
        vec![Element::new("vertex", points.len(), xyz.to_vec())],
    );
    let mut w = Writer::new(header);
    for p in points {
        for v in [p.x, p.y, p.z] {
            w.push(v as f32 as f64).expect("a float takes any value");
        }
    }
    w.finish().expect("one row per point")
}

/// Reads the vertex positions of a PLY file.
pub fn read_ply(path: &Path) -> Result<Vec<DVec3>, DataError> {
    let bytes = read_file(path, "expected a .ply point set")?;
    parse_ply(&bytes).map_err(|m| DataError::invalid(path, m))
}

/// Parses the bytes of a PLY file into vertex positions.
pub fn parse_ply(bytes: &[u8]) -> Result<Vec<DVec3>, String> {
    let mut reader = Reader::new(bytes).map_err(|e| e.to_string())?;
    let vertex = reader
        .header()
        .element("vertex")
        .ok_or("the PLY file has no vertex element")?;
    let axis = |a: &str| {
        vertex
            .property(a)
            .filter(|&k| vertex.properties[k].list.is_none())
            .ok_or_else(|| format!("the PLY vertex element has no {a} property"))
    };
    let xyz = [axis("x")?, axis("y")?, axis("z")?];
    let mut points = Vec::with_capacity(vertex.count.min(bytes.len() / 3));
    reader
        .read("vertex", |row| {
            let p = DVec3::new(row.get(xyz[0]), row.get(xyz[1]), row.get(xyz[2]));
            if !p.is_finite() {
                return Err(format!("vertex {} is not finite ({p})", points.len()));
            }
            points.push(p);
            Ok(())
        })
        .map_err(|e| e.to_string())?;
    Ok(points)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn binary_round_trip() {
        let pts = vec![DVec3::new(0.1, -0.2, 0.3), DVec3::new(1.5, 2.0, -3.25)];
        let back = parse_ply(&encode_ply(&pts)).unwrap();
        assert_eq!(back.len(), 2);
        for (a, b) in back.iter().zip(&pts) {
            assert!((*a - *b).abs().max_element() < 1e-6);
        }
        assert!(parse_ply(&encode_ply(&[])).unwrap().is_empty());
    }

    #[test]
    fn ascii_with_doubles_and_faces() {
        let text = "ply\r\nformat ascii 1.0\r\ncomment made by hand\r\nelement vertex 2\r\n\
                    property double x\r\nproperty double y\r\nproperty double z\r\n\
                    property uchar red\r\nelement face 1\r\nproperty list uchar int vertex_indices\r\n\
                    end_header\r\n0.5 1 -2 255\r\n3 4 5 0\r\n3 0 1 1\r\n";
        let pts = parse_ply(text.as_bytes()).unwrap();
        assert_eq!(
            pts,
            vec![DVec3::new(0.5, 1.0, -2.0), DVec3::new(3.0, 4.0, 5.0)]
        );
    }

    #[test]
    fn binary_big_endian_after_another_element() {
        let mut b = b"ply\nformat binary_big_endian 1.0\nelement camera 1\nproperty list uchar float k\n\
                      element vertex 1\nproperty double z\nproperty double y\nproperty double x\nend_header\n"
            .to_vec();
        b.push(2);
        b.extend_from_slice(&1f32.to_be_bytes());
        b.extend_from_slice(&2f32.to_be_bytes());
        for v in [3.0f64, 2.0, 1.0] {
            b.extend_from_slice(&v.to_be_bytes());
        }
        assert_eq!(parse_ply(&b).unwrap(), vec![DVec3::new(1.0, 2.0, 3.0)]);
    }

    #[test]
    fn rejects_bad_files() {
        let cases: [(&[u8], &str); 5] = [
            (b"hello", "no header line"),
            (b"plx\nformat ascii 1.0\nend_header\n", "does not start"),
            (
                b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n",
                "no y",
            ),
            (
                b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\n\
                  property float y\nproperty float z\nend_header\n\0\0\0\0",
                "only 4 bytes follow",
            ),
            (
                b"ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n",
                "unknown type",
            ),
        ];
        for (bytes, expect) in cases {
            let err = parse_ply(bytes).unwrap_err();
            assert!(err.contains(expect), "{err}");
        }
    }
}
