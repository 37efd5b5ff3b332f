//! A minimal reader and writer of NumPy `.npy` files: the official
//! ScrewSplat layout stores cameras, joint values and point clouds this way,
//! and nothing here may depend on Python.
//!
//! Reads format versions 1.0, 2.0 and 3.0 with little-endian numeric dtypes
//! in C order; everything is converted to `f64`. Writes version 1.0 `<f8` or
//! `<f4`.

use crate::error::{DataError, read_file};
use glam::DVec3;
use std::path::Path;

const MAGIC: &[u8; 6] = b"\x93NUMPY";

/// A dense array read from or written to a `.npy` file.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    /// Shape (empty for a scalar).
    pub shape: Vec<usize>,
    /// Elements in C (row-major) order.
    pub data: Vec<f64>,
}

/// Element type written by [`write_npy`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NpyWriteType {
    /// `<f4`, single precision.
    F4,
    /// `<f8`, double precision.
    F8,
}

impl NpyArray {
    /// An array of `shape` holding `data`; fails when the sizes disagree.
    pub fn new(shape: Vec<usize>, data: Vec<f64>) -> Result<Self, String> {
        let n = element_count(&shape)?;
        if n != data.len() {
            return Err(format!(
                "shape {} holds {n} elements but {} were given",
                shape_str(&shape),
                data.len()
            ));
        }
        Ok(Self { shape, data })
    }

    /// A row-major 3x3 matrix.
    pub fn matrix3(&self) -> Result<[[f64; 3]; 3], String> {
        self.expect_shape(&[3, 3])?;
        let d = &self.data;
        Ok([[d[0], d[1], d[2]], [d[3], d[4], d[5]], [d[6], d[7], d[8]]])
    }

    /// A row-major 4x4 matrix.
    pub fn matrix4(&self) -> Result<[[f64; 4]; 4], String> {
        self.expect_shape(&[4, 4])?;
        let mut m = [[0.0; 4]; 4];
        for (i, row) in m.iter_mut().enumerate() {
            row.copy_from_slice(&self.data[4 * i..4 * i + 4]);
        }
        Ok(m)
    }

    /// Rows of an `(N, 3)` array as points.
    pub fn points(&self) -> Result<Vec<DVec3>, String> {
        if self.shape.len() != 2 || self.shape[1] != 3 {
            return Err(format!(
                "expected an (N, 3) array of points, found shape {}",
                shape_str(&self.shape)
            ));
        }
        Ok(self
            .data
            .chunks_exact(3)
            .map(|c| DVec3::new(c[0], c[1], c[2]))
            .collect())
    }

    fn expect_shape(&self, shape: &[usize]) -> Result<(), String> {
        if self.shape != shape {
            return Err(format!(
                "expected shape {}, found {}",
                shape_str(shape),
                shape_str(&self.shape)
            ));
        }
        Ok(())
    }
}

/// Python's way of writing a shape tuple: `()`, `(3,)`, `(4, 4)`.
fn shape_str(shape: &[usize]) -> String {
    match shape {
        [] => "()".into(),
        [n] => format!("({n},)"),
        _ => {
            let parts: Vec<String> = shape.iter().map(|n| n.to_string()).collect();
            format!("({})", parts.join(", "))
        }
    }
}

fn element_count(shape: &[usize]) -> Result<usize, String> {
    shape.iter().try_fold(1usize, |a, &n| {
        a.checked_mul(n)
            .ok_or_else(|| format!("shape {} is too large", shape_str(shape)))
    })
}

/// Reads a `.npy` file.
pub fn read_npy(path: &Path) -> Result<NpyArray, DataError> {
    let bytes = read_file(path, "expected a .npy file")?;
    parse_npy(&bytes).map_err(|m| DataError::invalid(path, m))
}

/// Parses the bytes of a `.npy` file.
pub fn parse_npy(bytes: &[u8]) -> Result<NpyArray, String> {
    if bytes.len() < 10 || &bytes[..6] != MAGIC {
        return Err("not a .npy file (bad magic bytes)".into());
    }
    let (major, minor) = (bytes[6], bytes[7]);
    let (header_len, start) = match major {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10usize),
        2 | 3 => {
            if bytes.len() < 12 {
                return Err("truncated .npy header".into());
            }
            let n = u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]);
            (n as usize, 12)
        }
        _ => {
            return Err(format!(
                ".npy format version {major}.{minor} is not supported"
            ));
        }
    };
    let end = start
        .checked_add(header_len)
        .filter(|&e| e <= bytes.len())
        .ok_or("truncated .npy header")?;
    let header = std::str::from_utf8(&bytes[start..end])
        .map_err(|_| "the .npy header is not valid text".to_string())?;
    let dict = match header::parse(header)? {
        header::Value::Dict(d) => d,
        _ => return Err(format!("the .npy header {header:?} is not a dictionary")),
    };
    let get = |key: &str| {
        dict.iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v)
            .ok_or_else(|| format!("the .npy header has no '{key}'"))
    };
    let descr = match get("descr")? {
        header::Value::Str(s) => s.as_str(),
        _ => return Err("structured .npy dtypes are not supported".into()),
    };
    if let header::Value::Bool(true) = get("fortran_order")? {
        return Err("fortran_order arrays are not supported (save in C order)".into());
    }
    let shape = match get("shape")? {
        header::Value::Tuple(items) => items
            .iter()
            .map(|v| match v {
                header::Value::Int(n) if *n >= 0 => Ok(*n as usize),
                _ => Err(format!("bad shape entry {v:?} in the .npy header")),
            })
            .collect::<Result<Vec<_>, _>>()?,
        v => return Err(format!("bad shape {v:?} in the .npy header")),
    };
    let dtype = Dtype::parse(descr)?;
    let n = element_count(&shape)?;
    let payload = &bytes[end..];
    let need = n
        .checked_mul(dtype.size())
        .ok_or("the .npy array is too large")?;
    if payload.len() != need {
        return Err(format!(
            "the .npy data holds {} bytes but shape {} of {descr} needs {need}",
            payload.len(),
            shape_str(&shape)
        ));
    }
    let data = dtype.decode(payload);
    Ok(NpyArray { shape, data })
}

/// Writes `array` as a version 1.0 `.npy` file.
pub fn write_npy(path: &Path, array: &NpyArray, ty: NpyWriteType) -> Result<(), DataError> {
    let bytes = encode_npy(array, ty).map_err(|m| DataError::invalid(path, m))?;
    crate::error::write_file(path, &bytes)
}

/// Encodes `array` as the bytes of a version 1.0 `.npy` file.
pub fn encode_npy(array: &NpyArray, ty: NpyWriteType) -> Result<Vec<u8>, String> {
    if element_count(&array.shape)? != array.data.len() {
        return Err(format!(
            "shape {} does not match {} elements",
            shape_str(&array.shape),
            array.data.len()
        ));
    }
    let descr = match ty {
        NpyWriteType::F4 => "<f4",
        NpyWriteType::F8 => "<f8",
    };
    let mut header = format!(
        "{{'descr': '{descr}', 'fortran_order': False, 'shape': {}, }}",
        shape_str(&array.shape)
    );
    // NumPy pads so that the data starts on a 64-byte boundary.
    let unpadded = MAGIC.len() + 4 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let header_len = u16::try_from(header.len()).map_err(|_| "shape too long for .npy 1.0")?;
    let size = if ty == NpyWriteType::F4 { 4 } else { 8 };
    let mut out = Vec::with_capacity(10 + header.len() + size * array.data.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&[1, 0]);
    out.extend_from_slice(&header_len.to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for &v in &array.data {
        match ty {
            NpyWriteType::F4 => out.extend_from_slice(&(v as f32).to_le_bytes()),
            NpyWriteType::F8 => out.extend_from_slice(&v.to_le_bytes()),
        }
    }
    Ok(out)
}

/// Numeric dtypes the reader understands.
#[derive(Debug, Clone, Copy)]
enum Dtype {
    F4,
    F8,
    U1,
    I1,
    U2,
    I2,
    U4,
    I4,
    I8,
}

impl Dtype {
    fn parse(descr: &str) -> Result<Self, String> {
        // The byte order is one ASCII character; anything else (a
        // multi-byte character first) is no dtype.
        let Some(order) = descr.get(..1) else {
            return Err(format!("dtype '{descr}' is not supported"));
        };
        let code = &descr[1..];
        if code.starts_with('O') {
            return Err(format!(
                "dtype '{descr}' holds pickled Python objects, which are not supported"
            ));
        }
        let single_byte = matches!(code, "u1" | "i1" | "b1");
        match order {
            "<" => {}
            "|" | ">" | "=" if single_byte => {}
            ">" => {
                return Err(format!(
                    "big-endian dtype '{descr}' is not supported (save little-endian)"
                ));
            }
            _ => return Err(format!("dtype '{descr}' is not supported")),
        }
        Ok(match code {
            "f4" => Self::F4,
            "f8" => Self::F8,
            "u1" | "b1" => Self::U1,
            "i1" => Self::I1,
            "u2" => Self::U2,
            "i2" => Self::I2,
            "u4" => Self::U4,
            "i4" => Self::I4,
            "i8" => Self::I8,
            _ => {
                return Err(format!(
                    "dtype '{descr}' is not supported (expected <f4, <f8, <u2, <i4, <i8 or similar)"
                ));
            }
        })
    }

    fn size(self) -> usize {
        match self {
            Self::U1 | Self::I1 => 1,
            Self::U2 | Self::I2 => 2,
            Self::F4 | Self::U4 | Self::I4 => 4,
            Self::F8 | Self::I8 => 8,
        }
    }

    fn decode(self, b: &[u8]) -> Vec<f64> {
        fn conv<const N: usize>(b: &[u8], f: impl Fn([u8; N]) -> f64) -> Vec<f64> {
            b.chunks_exact(N)
                .map(|c| f(c.try_into().expect("chunk of N bytes")))
                .collect()
        }
        match self {
            Self::F4 => conv(b, |c| f32::from_le_bytes(c) as f64),
            Self::F8 => conv(b, f64::from_le_bytes),
            Self::U1 => conv(b, |c: [u8; 1]| c[0] as f64),
            Self::I1 => conv(b, |c| i8::from_le_bytes(c) as f64),
            Self::U2 => conv(b, |c| u16::from_le_bytes(c) as f64),
            Self::I2 => conv(b, |c| i16::from_le_bytes(c) as f64),
            Self::U4 => conv(b, |c| u32::from_le_bytes(c) as f64),
            Self::I4 => conv(b, |c| i32::from_le_bytes(c) as f64),
            Self::I8 => conv(b, |c| i64::from_le_bytes(c) as f64),
        }
    }
}

/// The subset of Python literals that `.npy` headers use.
mod header {
    /// A parsed literal.
    #[derive(Debug, Clone, PartialEq)]
    pub enum Value {
        Str(String),
        Bool(bool),
        Int(i64),
        Tuple(Vec<Value>),
        Dict(Vec<(String, Value)>),
        None,
    }

    pub fn parse(s: &str) -> Result<Value, String> {
        let mut p = Parser {
            s: s.as_bytes(),
            i: 0,
        };
        let v = p.value()?;
        p.ws();
        if p.i != p.s.len() {
            return Err(format!(
                "unexpected text after the .npy header dictionary in {s:?}"
            ));
        }
        Ok(v)
    }

    struct Parser<'a> {
        s: &'a [u8],
        i: usize,
    }

    impl Parser<'_> {
        fn ws(&mut self) {
            while self.i < self.s.len() && self.s[self.i].is_ascii_whitespace() {
                self.i += 1;
            }
        }

        fn peek(&mut self) -> Option<u8> {
            self.ws();
            self.s.get(self.i).copied()
        }

        fn err(&self, what: &str) -> String {
            format!(
                "cannot parse the .npy header at byte {}: {what} in {:?}",
                self.i,
                String::from_utf8_lossy(self.s)
            )
        }

        fn value(&mut self) -> Result<Value, String> {
            match self.peek() {
                Some(b'{') => self.dict(),
                Some(b'(') => self.seq(b')'),
                Some(b'[') => self.seq(b']'),
                Some(q @ (b'\'' | b'"')) => self.string(q).map(Value::Str),
                Some(c) if c == b'-' || c.is_ascii_digit() => self.int(),
                Some(c) if c.is_ascii_alphabetic() => self.word(),
                _ => Err(self.err("expected a value")),
            }
        }

        fn dict(&mut self) -> Result<Value, String> {
            self.i += 1;
            let mut items = Vec::new();
            loop {
                if self.peek() == Some(b'}') {
                    self.i += 1;
                    return Ok(Value::Dict(items));
                }
                let key = match self.peek() {
                    Some(q @ (b'\'' | b'"')) => self.string(q)?,
                    _ => return Err(self.err("expected a quoted key")),
                };
                if self.peek() != Some(b':') {
                    return Err(self.err("expected ':'"));
                }
                self.i += 1;
                let v = self.value()?;
                items.push((key, v));
                match self.peek() {
                    Some(b',') => self.i += 1,
                    Some(b'}') => {}
                    _ => return Err(self.err("expected ',' or '}'")),
                }
            }
        }

        fn seq(&mut self, close: u8) -> Result<Value, String> {
            self.i += 1;
            let mut items = Vec::new();
            loop {
                if self.peek() == Some(close) {
                    self.i += 1;
                    return Ok(Value::Tuple(items));
                }
                items.push(self.value()?);
                match self.peek() {
                    Some(b',') => self.i += 1,
                    Some(c) if c == close => {}
                    _ => return Err(self.err("expected ',' or the end of a tuple")),
                }
            }
        }

        fn string(&mut self, quote: u8) -> Result<String, String> {
            self.i += 1;
            let start = self.i;
            while self.i < self.s.len() && self.s[self.i] != quote {
                self.i += 1;
            }
            if self.i == self.s.len() {
                return Err(self.err("unterminated string"));
            }
            let out = String::from_utf8_lossy(&self.s[start..self.i]).into_owned();
            self.i += 1;
            Ok(out)
        }

        fn int(&mut self) -> Result<Value, String> {
            let start = self.i;
            if self.s[self.i] == b'-' {
                self.i += 1;
            }
            while self.i < self.s.len() && self.s[self.i].is_ascii_digit() {
                self.i += 1;
            }
            // Old NumPy wrote Python 2 longs such as `3L`.
            let text = std::str::from_utf8(&self.s[start..self.i]).unwrap_or("");
            if self.s.get(self.i) == Some(&b'L') {
                self.i += 1;
            }
            text.parse()
                .map(Value::Int)
                .map_err(|_| self.err("bad integer"))
        }

        fn word(&mut self) -> Result<Value, String> {
            let start = self.i;
            while self.i < self.s.len() && self.s[self.i].is_ascii_alphanumeric() {
                self.i += 1;
            }
            match &self.s[start..self.i] {
                b"True" => Ok(Value::Bool(true)),
                b"False" => Ok(Value::Bool(false)),
                b"None" => Ok(Value::None),
                _ => Err(self.err("unknown word")),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with_header(header: &str, payload: &[u8]) -> Vec<u8> {
        let mut b = MAGIC.to_vec();
        b.extend_from_slice(&[1, 0]);
        b.extend_from_slice(&(header.len() as u16).to_le_bytes());
        b.extend_from_slice(header.as_bytes());
        b.extend_from_slice(payload);
        b
    }

    #[test]
    fn round_trips_f8_and_f4() {
        let a = NpyArray::new(vec![2, 3], vec![1.0, -2.5, 3.25, 0.0, 1e-3, 7.0]).unwrap();
        let back = parse_npy(&encode_npy(&a, NpyWriteType::F8).unwrap()).unwrap();
        assert_eq!(back, a);
        let back = parse_npy(&encode_npy(&a, NpyWriteType::F4).unwrap()).unwrap();
        assert_eq!(back.shape, a.shape);
        for (x, y) in back.data.iter().zip(&a.data) {
            assert!((x - y).abs() < 1e-6);
        }
        // The data starts on a 64-byte boundary, as NumPy writes it.
        let bytes = encode_npy(&a, NpyWriteType::F8).unwrap();
        assert_eq!((bytes.len() - 48) % 64, 0);
    }

    #[test]
    fn scalar_and_one_dimensional_shapes() {
        for shape in [vec![], vec![1], vec![0, 3]] {
            let n = shape.iter().product();
            let a = NpyArray::new(shape, vec![0.5; n]).unwrap();
            assert_eq!(
                parse_npy(&encode_npy(&a, NpyWriteType::F8).unwrap()).unwrap(),
                a
            );
        }
    }

    #[test]
    fn reads_integer_dtypes_and_version_2() {
        let payload: Vec<u8> = [1u16, 65535].iter().flat_map(|v| v.to_le_bytes()).collect();
        let a = parse_npy(&with_header(
            "{'descr': '<u2', 'fortran_order': False, 'shape': (2,), }\n",
            &payload,
        ))
        .unwrap();
        assert_eq!(a.data, vec![1.0, 65535.0]);

        let header = "{'descr': '<i8', 'fortran_order': False, 'shape': (1,), }\n";
        let mut b = MAGIC.to_vec();
        b.extend_from_slice(&[2, 0]);
        b.extend_from_slice(&(header.len() as u32).to_le_bytes());
        b.extend_from_slice(header.as_bytes());
        b.extend_from_slice(&(-7i64).to_le_bytes());
        assert_eq!(parse_npy(&b).unwrap().data, vec![-7.0]);

        let payload = (-3i32).to_le_bytes();
        let a = parse_npy(&with_header(
            "{'descr': '<i4', 'fortran_order': False, 'shape': (1, 1), }",
            &payload,
        ))
        .unwrap();
        assert_eq!(a.shape, vec![1, 1]);
        assert_eq!(a.data, vec![-3.0]);
    }

    #[test]
    fn rejects_unsupported_layouts() {
        let cases = [
            (
                "{'descr': '<f8', 'fortran_order': True, 'shape': (1,), }",
                8,
                "fortran_order",
            ),
            (
                "{'descr': '>f8', 'fortran_order': False, 'shape': (1,), }",
                8,
                "big-endian",
            ),
            (
                "{'descr': '|O', 'fortran_order': False, 'shape': (), }",
                8,
                "pickled",
            ),
            (
                "{'descr': '<c16', 'fortran_order': False, 'shape': (1,), }",
                16,
                "not supported",
            ),
            (
                "{'descr': '\u{1ce}<f8', 'fortran_order': False, 'shape': (1,), }",
                8,
                "not supported",
            ),
            (
                "{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }",
                8,
                "needs 16",
            ),
            ("{'descr': '<f8', 'shape': (1,), }", 8, "fortran_order"),
        ];
        for (header, n, expect) in cases {
            let err = parse_npy(&with_header(header, &vec![0; n])).unwrap_err();
            assert!(err.contains(expect), "{header}: {err}");
        }
        assert!(
            parse_npy(b"not numpy at all")
                .unwrap_err()
                .contains("magic")
        );
        assert!(parse_npy(&MAGIC[..]).is_err());
        let err =
            parse_npy(&with_header("{'descr': '<f8', 'fortran_order': Fals", &[])).unwrap_err();
        assert!(err.contains("header"), "{err}");
    }

    #[test]
    fn shape_helpers_check_shapes() {
        let a = NpyArray::new(vec![3, 3], (0..9).map(f64::from).collect()).unwrap();
        assert_eq!(a.matrix3().unwrap()[1], [3.0, 4.0, 5.0]);
        assert!(a.matrix4().unwrap_err().contains("(4, 4)"));
        assert_eq!(a.points().unwrap().len(), 3);
        assert!(NpyArray::new(vec![2], vec![1.0]).is_err());
    }
}
