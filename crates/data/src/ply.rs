//! Point sets as PLY files: ground-truth surface samples travel this way
//! so that any point-cloud viewer can open them.
//!
//! The writer emits binary little-endian `float` x/y/z. The reader takes
//! ascii, binary little- and big-endian files with any scalar property
//! types and further elements (faces, ...), and keeps only the vertex
//! positions.

use crate::error::{DataError, read_file};
use glam::DVec3;
use std::path::Path;

/// Writes `points` as a binary little-endian PLY file.
pub fn write_ply(path: &Path, points: &[DVec3]) -> Result<(), DataError> {
    std::fs::write(path, encode_ply(points)).map_err(|e| DataError::io(path, e))
}

/// Encodes `points` as a binary little-endian PLY file with `float` x/y/z.
pub fn encode_ply(points: &[DVec3]) -> Vec<u8> {
    let header = format!(
        "ply\nformat binary_little_endian 1.0\nelement vertex {}\n\
         property float x\nproperty float y\nproperty float z\nend_header\n",
        points.len()
    );
    let mut out = Vec::with_capacity(header.len() + 12 * points.len());
    out.extend_from_slice(header.as_bytes());
    for p in points {
        for v in [p.x, p.y, p.z] {
            out.extend_from_slice(&(v as f32).to_le_bytes());
        }
    }
    out
}

/// Reads the vertex positions of a PLY file.
pub fn read_ply(path: &Path) -> Result<Vec<DVec3>, DataError> {
    let bytes = read_file(path, "expected a .ply point set")?;
    parse_ply(&bytes).map_err(|m| DataError::invalid(path, m))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Ascii,
    Little,
    Big,
}

#[derive(Debug, Clone, Copy)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl Scalar {
    fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "char" | "int8" => Self::I8,
            "uchar" | "uint8" => Self::U8,
            "short" | "int16" => Self::I16,
            "ushort" | "uint16" => Self::U16,
            "int" | "int32" => Self::I32,
            "uint" | "uint32" => Self::U32,
            "float" | "float32" => Self::F32,
            "double" | "float64" => Self::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    fn decode(self, b: &[u8], enc: Encoding) -> f64 {
        macro_rules! num {
            ($t:ty, $n:expr) => {{
                let a: [u8; $n] = b[..$n].try_into().expect("enough bytes");
                (if enc == Encoding::Big {
                    <$t>::from_be_bytes(a)
                } else {
                    <$t>::from_le_bytes(a)
                }) as f64
            }};
        }
        match self {
            Self::I8 => b[0] as i8 as f64,
            Self::U8 => b[0] as f64,
            Self::I16 => num!(i16, 2),
            Self::U16 => num!(u16, 2),
            Self::I32 => num!(i32, 4),
            Self::U32 => num!(u32, 4),
            Self::F32 => num!(f32, 4),
            Self::F64 => num!(f64, 8),
        }
    }
}

#[derive(Debug)]
enum Property {
    Scalar(String, Scalar),
    List(Scalar, Scalar),
}

#[derive(Debug)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
}

/// Parses the bytes of a PLY file into vertex positions.
pub fn parse_ply(bytes: &[u8]) -> Result<Vec<DVec3>, String> {
    const END: &[u8] = b"end_header";
    let end = bytes
        .windows(END.len())
        .position(|w| w == END)
        .ok_or("not a PLY file (no end_header)")?;
    let mut body = end + END.len();
    // The header line ends in "\n" or "\r\n".
    if bytes.get(body) == Some(&b'\r') {
        body += 1;
    }
    if bytes.get(body) == Some(&b'\n') {
        body += 1;
    }
    let header = std::str::from_utf8(&bytes[..end]).map_err(|_| "the PLY header is not text")?;
    let mut lines = header.lines();
    if lines.next().map(str::trim) != Some("ply") {
        return Err("not a PLY file (does not start with \"ply\")".into());
    }
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    for (n, line) in lines.enumerate() {
        let words: Vec<&str> = line.split_whitespace().collect();
        let bad = || format!("bad PLY header line {}: {line:?}", n + 2);
        match words.as_slice() {
            [] | ["comment", ..] | ["obj_info", ..] => {}
            ["format", f, _] => {
                encoding = Some(match *f {
                    "ascii" => Encoding::Ascii,
                    "binary_little_endian" => Encoding::Little,
                    "binary_big_endian" => Encoding::Big,
                    _ => return Err(format!("unknown PLY format {f:?}")),
                })
            }
            ["element", name, count] => elements.push(Element {
                name: name.to_string(),
                count: count.parse().map_err(|_| bad())?,
                properties: Vec::new(),
            }),
            ["property", "list", c, t, _] => {
                let e = elements.last_mut().ok_or_else(bad)?;
                let c = Scalar::parse(c).ok_or_else(bad)?;
                let t = Scalar::parse(t).ok_or_else(bad)?;
                e.properties.push(Property::List(c, t));
            }
            ["property", t, name] => {
                let e = elements.last_mut().ok_or_else(bad)?;
                let t = Scalar::parse(t).ok_or_else(bad)?;
                e.properties.push(Property::Scalar(name.to_string(), t));
            }
            _ => return Err(bad()),
        }
    }
    let encoding = encoding.ok_or("the PLY header has no format line")?;
    let vertex = elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or("the PLY file has no vertex element")?;
    let index_of = |axis: &str| {
        elements[vertex]
            .properties
            .iter()
            .position(|p| matches!(p, Property::Scalar(n, _) if n == axis))
            .ok_or_else(|| format!("the PLY vertex element has no {axis} property"))
    };
    let xyz = [index_of("x")?, index_of("y")?, index_of("z")?];
    let mut reader = Body {
        bytes: &bytes[body..],
        pos: 0,
        encoding,
        tokens: None,
    };
    let mut points = Vec::new();
    // Elements are stored in header order; those before the vertices must
    // be walked through to find where the vertices start.
    for (ei, e) in elements.iter().enumerate().take(vertex + 1) {
        if ei == vertex {
            points.reserve(e.count.min(1 << 24));
        }
        let mut row = vec![0.0; e.properties.len()];
        for r in 0..e.count {
            for (pi, p) in e.properties.iter().enumerate() {
                let what = || format!("element {} row {r}", e.name);
                match p {
                    Property::Scalar(_, t) => {
                        row[pi] = reader.scalar(*t).ok_or_else(|| trunc(what()))?
                    }
                    Property::List(c, t) => {
                        let len = reader.scalar(*c).ok_or_else(|| trunc(what()))?;
                        if !(0.0..=1e9).contains(&len) {
                            return Err(format!("bad list length {len} in {}", what()));
                        }
                        for _ in 0..len as usize {
                            reader.scalar(*t).ok_or_else(|| trunc(what()))?;
                        }
                    }
                }
            }
            if ei == vertex {
                points.push(DVec3::new(row[xyz[0]], row[xyz[1]], row[xyz[2]]));
            }
        }
    }
    Ok(points)
}

fn trunc(what: String) -> String {
    format!("the PLY data ends early (in {what})")
}

/// Walks the data after the header, binary or ascii.
struct Body<'a> {
    bytes: &'a [u8],
    pos: usize,
    encoding: Encoding,
    tokens: Option<std::str::SplitAsciiWhitespace<'a>>,
}

impl<'a> Body<'a> {
    fn scalar(&mut self, t: Scalar) -> Option<f64> {
        if self.encoding == Encoding::Ascii {
            if self.tokens.is_none() {
                let text = std::str::from_utf8(self.bytes).ok()?;
                self.tokens = Some(text.split_ascii_whitespace());
            }
            return self.tokens.as_mut()?.next()?.parse().ok();
        }
        let b = self.bytes.get(self.pos..self.pos + t.size())?;
        self.pos += t.size();
        Some(t.decode(b, self.encoding))
    }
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
            (b"hello", "end_header"),
            (b"plx\nformat ascii 1.0\nend_header\n", "does not start"),
            (
                b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n",
                "no y",
            ),
            (
                b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\n\
                  property float y\nproperty float z\nend_header\n\0\0\0\0",
                "ends early",
            ),
            (
                b"ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n",
                "header line",
            ),
        ];
        for (bytes, expect) in cases {
            let err = parse_ply(bytes).unwrap_err();
            assert!(err.contains(expect), "{err}");
        }
    }
}
