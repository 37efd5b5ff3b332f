//! The PLY format, as point-cloud viewers, mesh tools and 3D Gaussian
//! Splatting tools write it: a text header naming typed elements
//! (`vertex`, `face`, ...) and their properties, then the rows in ascii or
//! binary of either byte order.
//!
//! This crate knows the format, not what a file means: [`Reader`] walks the
//! rows of the elements a caller asks for (skipping the others) and hands
//! each row's values over as `f64`, which holds every PLY scalar type
//! exactly; [`Writer`] takes rows in header order and refuses a value its
//! property's type cannot hold. What points, meshes and Gaussians make of
//! the rows lives with those types.
//!
//! Bad files are [`PlyError`]s that say what is wrong and where (header
//! line, element and row), never a panic: a header that declares more
//! binary data than the file holds is refused before any row is read, so a
//! lying count cannot make a reader reserve memory for it.

#![warn(missing_docs)]

use std::fmt::Write as _;

/// What is wrong with PLY bytes, or with rows given to a [`Writer`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct PlyError(pub String);

/// Shorthand for results of this crate.
pub type Result<T> = std::result::Result<T, PlyError>;

fn err<T>(message: impl Into<String>) -> Result<T> {
    Err(PlyError(message.into()))
}

/// How the rows after the header are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// Whitespace-separated numbers.
    Ascii,
    /// Packed little-endian values (what 3DGS tools write).
    BinaryLittleEndian,
    /// Packed big-endian values.
    BinaryBigEndian,
}

impl Encoding {
    /// The name on the header's `format` line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ascii => "ascii",
            Self::BinaryLittleEndian => "binary_little_endian",
            Self::BinaryBigEndian => "binary_big_endian",
        }
    }

    fn parse(s: &str) -> Option<Self> {
        [Self::Ascii, Self::BinaryLittleEndian, Self::BinaryBigEndian]
            .into_iter()
            .find(|e| e.name() == s)
    }
}

/// The scalar types of PLY.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scalar {
    /// `char` (`int8`).
    I8,
    /// `uchar` (`uint8`).
    U8,
    /// `short` (`int16`).
    I16,
    /// `ushort` (`uint16`).
    U16,
    /// `int` (`int32`).
    I32,
    /// `uint` (`uint32`).
    U32,
    /// `float` (`float32`).
    F32,
    /// `double` (`float64`).
    F64,
}

impl Scalar {
    /// Parses a type name, in either the original or the sized spelling.
    pub fn parse(s: &str) -> Option<Self> {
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

    /// The original type name, which every reader knows.
    pub fn name(self) -> &'static str {
        match self {
            Self::I8 => "char",
            Self::U8 => "uchar",
            Self::I16 => "short",
            Self::U16 => "ushort",
            Self::I32 => "int",
            Self::U32 => "uint",
            Self::F32 => "float",
            Self::F64 => "double",
        }
    }

    /// Bytes of one value in a binary file.
    pub fn size(self) -> usize {
        match self {
            Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    /// The smallest and largest values of an integer type; `None` for the
    /// floating-point types.
    pub fn integer_range(self) -> Option<(f64, f64)> {
        Some(match self {
            Self::I8 => (i8::MIN as f64, i8::MAX as f64),
            Self::U8 => (0.0, u8::MAX as f64),
            Self::I16 => (i16::MIN as f64, i16::MAX as f64),
            Self::U16 => (0.0, u16::MAX as f64),
            Self::I32 => (i32::MIN as f64, i32::MAX as f64),
            Self::U32 => (0.0, u32::MAX as f64),
            Self::F32 | Self::F64 => return None,
        })
    }

    /// Decodes one value from exactly [`Scalar::size`] bytes.
    fn decode(self, b: &[u8], big: bool) -> f64 {
        macro_rules! num {
            ($ty:ty) => {{
                let a: [u8; std::mem::size_of::<$ty>()] =
                    b.try_into().expect("sized by the caller");
                (if big {
                    <$ty>::from_be_bytes(a)
                } else {
                    <$ty>::from_le_bytes(a)
                }) as f64
            }};
        }
        match self {
            Self::I8 => num!(i8),
            Self::U8 => num!(u8),
            Self::I16 => num!(i16),
            Self::U16 => num!(u16),
            Self::I32 => num!(i32),
            Self::U32 => num!(u32),
            Self::F32 => num!(f32),
            Self::F64 => num!(f64),
        }
    }

    /// Appends `v`, which [`Scalar::check`] accepted, in this type.
    fn encode(self, v: f64, encoding: Encoding, out: &mut Vec<u8>) {
        macro_rules! num {
            ($ty:ty) => {{
                let x = v as $ty;
                match encoding {
                    Encoding::BinaryLittleEndian => out.extend_from_slice(&x.to_le_bytes()),
                    Encoding::BinaryBigEndian => out.extend_from_slice(&x.to_be_bytes()),
                    // `{}` prints the shortest text that reads back exactly.
                    Encoding::Ascii => {
                        let _ = write!(Text(out), "{x}");
                    }
                }
            }};
        }
        match self {
            Self::I8 => num!(i8),
            Self::U8 => num!(u8),
            Self::I16 => num!(i16),
            Self::U16 => num!(u16),
            Self::I32 => num!(i32),
            Self::U32 => num!(u32),
            Self::F32 => num!(f32),
            Self::F64 => num!(f64),
        }
    }

    /// Whether `v` can be stored in this type without change (floats take
    /// anything, rounded to `float` for [`Scalar::F32`]).
    fn check(self, v: f64) -> std::result::Result<(), String> {
        match self.integer_range() {
            None => Ok(()),
            Some((lo, hi)) if v.fract() == 0.0 && (lo..=hi).contains(&v) => Ok(()),
            Some((lo, hi)) => Err(format!(
                "{v} does not fit the integer type {} ({lo} to {hi})",
                self.name()
            )),
        }
    }
}

/// `fmt::Write` into a byte buffer, for ascii rows.
struct Text<'a>(&'a mut Vec<u8>);

impl std::fmt::Write for Text<'_> {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        self.0.extend_from_slice(s.as_bytes());
        Ok(())
    }
}

/// One property of an element: a scalar, or a list of scalars preceded by
/// its length.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Property {
    /// Its name (`x`, `f_dc_0`, `vertex_indices`, ...).
    pub name: String,
    /// The type of the list length, for a list property.
    pub list: Option<Scalar>,
    /// The type of the value, or of each list item.
    pub scalar: Scalar,
}

impl Property {
    /// A scalar property.
    pub fn scalar(scalar: Scalar, name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            list: None,
            scalar,
        }
    }

    /// A list property: a `count`-typed length, then that many `item`s.
    pub fn list(count: Scalar, item: Scalar, name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            list: Some(count),
            scalar: item,
        }
    }
}

/// One element of the header: `count` rows of the same properties.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Element {
    /// Its name (`vertex`, `face`, ...).
    pub name: String,
    /// Its number of rows.
    pub count: usize,
    /// Its properties, in row order.
    pub properties: Vec<Property>,
}

impl Element {
    /// An element with its properties.
    pub fn new(name: impl Into<String>, count: usize, properties: Vec<Property>) -> Self {
        Self {
            name: name.into(),
            count,
            properties,
        }
    }

    /// Position of the property called `name` in a row.
    pub fn property(&self, name: &str) -> Option<usize> {
        self.properties.iter().position(|p| p.name == name)
    }

    /// Bytes of one binary row at the least (a list counts its length only).
    fn min_row_bytes(&self) -> usize {
        self.properties
            .iter()
            .map(|p| p.list.unwrap_or(p.scalar).size())
            .sum()
    }
}

/// A PLY header: the encoding, comments and elements.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    /// How the rows are stored.
    pub encoding: Encoding,
    /// `comment` lines, without the keyword.
    pub comments: Vec<String>,
    /// The elements, in file order.
    pub elements: Vec<Element>,
}

impl Header {
    /// A header with no comments.
    pub fn new(encoding: Encoding, elements: Vec<Element>) -> Self {
        Self {
            encoding,
            comments: Vec::new(),
            elements,
        }
    }

    /// The element called `name`.
    pub fn element(&self, name: &str) -> Option<&Element> {
        self.elements.iter().find(|e| e.name == name)
    }

    /// The header's text, `end_header` line included.
    pub fn encode(&self) -> String {
        let mut s = format!("ply\nformat {} 1.0\n", self.encoding.name());
        for c in &self.comments {
            let _ = writeln!(s, "comment {c}");
        }
        for e in &self.elements {
            let _ = writeln!(s, "element {} {}", e.name, e.count);
            for p in &e.properties {
                match p.list {
                    None => {
                        let _ = writeln!(s, "property {} {}", p.scalar.name(), p.name);
                    }
                    Some(c) => {
                        let _ = writeln!(
                            s,
                            "property list {} {} {}",
                            c.name(),
                            p.scalar.name(),
                            p.name
                        );
                    }
                }
            }
        }
        s.push_str("end_header\n");
        s
    }

    /// Parses the header at the start of `bytes`; returns it and where the
    /// rows start.
    pub fn parse(bytes: &[u8]) -> Result<(Self, usize)> {
        let mut pos = 0;
        let mut encoding = None;
        let mut comments = Vec::new();
        let mut elements: Vec<Element> = Vec::new();
        let mut no = 0;
        loop {
            no += 1;
            let Some(len) = bytes[pos..].iter().position(|&b| b == b'\n') else {
                return if no == 1 {
                    err("not a PLY file (no header line)")
                } else {
                    err("the PLY header has no end_header line")
                };
            };
            let raw = &bytes[pos..pos + len];
            pos += len + 1;
            let raw = raw.strip_suffix(b"\r").unwrap_or(raw);
            let Ok(line) = std::str::from_utf8(raw) else {
                return err(format!("PLY header line {no} is not text"));
            };
            if no == 1 {
                if line.trim_end() != "ply" {
                    return err("not a PLY file (it does not start with `ply`)");
                }
                continue;
            }
            let words: Vec<&str> = line.split_whitespace().collect();
            let bad = |what: &str| PlyError(format!("PLY header line {no}: {what}: {line:?}"));
            match words.as_slice() {
                [] | ["obj_info", ..] => {}
                ["comment", ..] => comments.push(
                    line.trim_start()
                        .strip_prefix("comment")
                        .unwrap_or("")
                        .trim()
                        .to_string(),
                ),
                ["end_header"] => {
                    let encoding = encoding
                        .ok_or_else(|| PlyError("the PLY header has no format line".to_string()))?;
                    let header = Self {
                        encoding,
                        comments,
                        elements,
                    };
                    header.check_size(bytes.len() - pos)?;
                    return Ok((header, pos));
                }
                ["format", f, _] => {
                    encoding = Some(Encoding::parse(f).ok_or_else(|| bad("unknown format"))?)
                }
                ["element", name, count] => elements.push(Element::new(
                    *name,
                    count.parse().map_err(|_| bad("bad element count"))?,
                    Vec::new(),
                )),
                ["property", rest @ ..] => {
                    let el = elements
                        .last_mut()
                        .ok_or_else(|| bad("property before any element"))?;
                    let ty = |t: &str| Scalar::parse(t).ok_or_else(|| bad("unknown type"));
                    el.properties.push(match rest {
                        ["list", c, t, name] => Property::list(ty(c)?, ty(t)?, *name),
                        [t, name] => Property::scalar(ty(t)?, *name),
                        _ => return Err(bad("expected `property <type> <name>`")),
                    });
                }
                _ => return Err(bad("unknown header line")),
            }
        }
    }

    /// Refuses binary headers that declare more rows than `available`
    /// bytes can hold.
    fn check_size(&self, available: usize) -> Result<()> {
        if self.encoding == Encoding::Ascii {
            return Ok(());
        }
        let mut need = 0usize;
        for e in &self.elements {
            let row = e.min_row_bytes();
            need = row
                .checked_mul(e.count)
                .and_then(|b| b.checked_add(need))
                .unwrap_or(usize::MAX);
            if need > available {
                return err(format!(
                    "the PLY header declares {} {} rows of at least {row} bytes, \
                     but only {available} bytes follow the header",
                    e.count, e.name
                ));
            }
        }
        Ok(())
    }
}

/// Reads the rows of PLY bytes, element by element in file order.
#[derive(Debug)]
pub struct Reader<'a> {
    header: Header,
    bytes: &'a [u8],
    pos: usize,
    /// The first element not yet read or skipped.
    next: usize,
    values: Vec<f64>,
    lists: Vec<Vec<f64>>,
}

/// One row of an element, as [`Reader::read`] hands it over.
#[derive(Debug)]
pub struct Row<'r> {
    /// Its position among the element's rows.
    pub index: usize,
    values: &'r [f64],
    lists: &'r [Vec<f64>],
}

impl Row<'_> {
    /// The value of scalar property `property` (0 for a list property).
    pub fn get(&self, property: usize) -> f64 {
        self.values[property]
    }

    /// The items of list property `property` (empty for a scalar one).
    pub fn list(&self, property: usize) -> &[f64] {
        &self.lists[property]
    }
}

impl<'a> Reader<'a> {
    /// Parses the header of `bytes` (see [`Header::parse`]).
    pub fn new(bytes: &'a [u8]) -> Result<Self> {
        let (header, pos) = Header::parse(bytes)?;
        Ok(Self {
            header,
            bytes,
            pos,
            next: 0,
            values: Vec::new(),
            lists: Vec::new(),
        })
    }

    /// The file's header.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// Calls `visit` on every row of the element called `name`, after
    /// skipping the elements before it. An error `visit` returns is
    /// reported with the element's name and the row.
    pub fn read<F>(&mut self, name: &str, mut visit: F) -> Result<()>
    where
        F: FnMut(&Row<'_>) -> std::result::Result<(), String>,
    {
        let Some(target) = self.header.elements.iter().position(|e| e.name == name) else {
            return err(format!("the PLY file has no {name} element"));
        };
        if target < self.next {
            return err(format!("the PLY {name} element was already read"));
        }
        while self.next < target {
            self.walk(self.next, &mut |_| Ok(()))?;
            self.next += 1;
        }
        self.walk(target, &mut visit)?;
        self.next += 1;
        Ok(())
    }

    /// Reads what is left and checks that nothing follows the last row.
    pub fn finish(mut self) -> Result<()> {
        while self.next < self.header.elements.len() {
            self.walk(self.next, &mut |_| Ok(()))?;
            self.next += 1;
        }
        let rest = &self.bytes[self.pos..];
        let extra = match self.header.encoding {
            Encoding::Ascii => rest.iter().filter(|b| !b.is_ascii_whitespace()).count(),
            _ => rest.len(),
        };
        if extra > 0 {
            return err(format!(
                "{} bytes follow the last PLY row the header declares",
                rest.len()
            ));
        }
        Ok(())
    }

    fn walk(
        &mut self,
        element: usize,
        visit: &mut dyn FnMut(&Row<'_>) -> std::result::Result<(), String>,
    ) -> Result<()> {
        let el = &self.header.elements[element];
        let n_props = el.properties.len();
        if n_props == 0 {
            // Rows without properties take no bytes.
            return Ok(());
        }
        self.values.clear();
        self.values.resize(n_props, 0.0);
        self.lists.resize_with(n_props, Vec::new);
        let (bytes, encoding) = (self.bytes, self.header.encoding);
        let at = |row: usize, what: String| PlyError(format!("{} {row}: {what}", el.name));
        for row in 0..el.count {
            for (k, p) in el.properties.iter().enumerate() {
                let mut value = |t: Scalar| {
                    next_value(bytes, &mut self.pos, encoding, t).map_err(|what| {
                        at(
                            row,
                            format!("{what} (property {} of {} rows)", p.name, el.count),
                        )
                    })
                };
                match p.list {
                    None => self.values[k] = value(p.scalar)?,
                    Some(count) => {
                        let len = value(count)?;
                        if !(len >= 0.0 && len.fract() == 0.0) {
                            return Err(at(row, format!("bad list length {len} of {}", p.name)));
                        }
                        let items = &mut self.lists[k];
                        items.clear();
                        for _ in 0..len as usize {
                            items.push(value(p.scalar)?);
                        }
                    }
                }
            }
            visit(&Row {
                index: row,
                values: &self.values,
                lists: &self.lists,
            })
            .map_err(|what| at(row, what))?;
        }
        Ok(())
    }
}

/// The value at `*pos` in `bytes`, moving `*pos` past it.
fn next_value(
    bytes: &[u8],
    pos: &mut usize,
    encoding: Encoding,
    t: Scalar,
) -> std::result::Result<f64, String> {
    const ENDS: &str = "the file ends early";
    if encoding != Encoding::Ascii {
        let b = bytes.get(*pos..*pos + t.size()).ok_or(ENDS)?;
        *pos += t.size();
        return Ok(t.decode(b, encoding == Encoding::BinaryBigEndian));
    }
    let rest = &bytes[*pos..];
    let start = rest
        .iter()
        .position(|b| !b.is_ascii_whitespace())
        .ok_or(ENDS)?;
    let len = rest[start..]
        .iter()
        .position(|b| b.is_ascii_whitespace())
        .unwrap_or(rest.len() - start);
    *pos += start + len;
    let word = std::str::from_utf8(&rest[start..start + len]).unwrap_or("?");
    let v = word.parse::<f64>().ok().or_else(|| {
        // NaN spellings of C libraries that Rust's parser does not know.
        match word.to_ascii_lowercase().as_str() {
            "-nan" | "nan(ind)" | "-nan(ind)" => Some(f64::NAN),
            _ => None,
        }
    });
    let v = v.ok_or_else(|| format!("{word:?} is not a number"))?;
    if let Some((lo, hi)) = t.integer_range() {
        if v.fract() != 0.0 {
            return Err(format!("{word:?} is not an integer"));
        }
        if !(lo..=hi).contains(&v) {
            return Err(format!("{word:?} is out of the range of {}", t.name()));
        }
    }
    Ok(v)
}

/// Writes PLY rows in header order: every row of the first element, then
/// of the next, each row's properties in order.
#[derive(Debug)]
pub struct Writer {
    header: Header,
    out: Vec<u8>,
    element: usize,
    row: usize,
    property: usize,
}

impl Writer {
    /// A writer whose bytes start with `header`'s text.
    pub fn new(header: Header) -> Self {
        let text = header.encode();
        let data: usize = header
            .elements
            .iter()
            .map(|e| e.min_row_bytes().saturating_mul(e.count))
            .fold(0, usize::saturating_add);
        let mut out = Vec::with_capacity(text.len().saturating_add(data.min(1 << 30)));
        out.extend_from_slice(text.as_bytes());
        let mut w = Self {
            header,
            out,
            element: 0,
            row: 0,
            property: 0,
        };
        w.skip_empty();
        w
    }

    /// Writes the next property of the current row, a scalar.
    pub fn push(&mut self, value: f64) -> Result<()> {
        let p = self.current()?;
        if p.list.is_some() {
            return Err(self.misuse("a list property given a single value"));
        }
        let t = p.scalar;
        t.check(value).map_err(|m| self.misuse(&m))?;
        self.separate();
        t.encode(value, self.header.encoding, &mut self.out);
        self.advance();
        Ok(())
    }

    /// Writes the next property of the current row, a list.
    pub fn push_list(&mut self, items: &[f64]) -> Result<()> {
        let p = self.current()?;
        let Some(count) = p.list else {
            return Err(self.misuse("a scalar property given a list"));
        };
        let t = p.scalar;
        count
            .check(items.len() as f64)
            .map_err(|m| self.misuse(&format!("list length: {m}")))?;
        if let Some(bad) = items.iter().find_map(|&v| t.check(v).err()) {
            return Err(self.misuse(&bad));
        }
        let encoding = self.header.encoding;
        self.separate();
        count.encode(items.len() as f64, encoding, &mut self.out);
        for &v in items {
            if encoding == Encoding::Ascii {
                self.out.push(b' ');
            }
            t.encode(v, encoding, &mut self.out);
        }
        self.advance();
        Ok(())
    }

    /// The file's bytes, once every row the header declares is written.
    pub fn finish(self) -> Result<Vec<u8>> {
        if self.element < self.header.elements.len() {
            let e = &self.header.elements[self.element];
            return err(format!(
                "PLY rows missing: {} of {} {} rows written",
                self.row, e.count, e.name
            ));
        }
        Ok(self.out)
    }

    fn current(&self) -> Result<&Property> {
        let Some(e) = self.header.elements.get(self.element) else {
            return err("more PLY values than the header declares");
        };
        Ok(&e.properties[self.property])
    }

    fn misuse(&self, what: &str) -> PlyError {
        let e = &self.header.elements[self.element];
        PlyError(format!(
            "{} {} property {}: {what}",
            e.name, self.row, e.properties[self.property].name
        ))
    }

    fn separate(&mut self) {
        if self.header.encoding == Encoding::Ascii && self.property > 0 {
            self.out.push(b' ');
        }
    }

    fn advance(&mut self) {
        self.property += 1;
        if self.property < self.header.elements[self.element].properties.len() {
            return;
        }
        if self.header.encoding == Encoding::Ascii {
            self.out.push(b'\n');
        }
        self.property = 0;
        self.row += 1;
        if self.row == self.header.elements[self.element].count {
            self.element += 1;
            self.row = 0;
            self.skip_empty();
        }
    }

    /// Moves past elements that take no values.
    fn skip_empty(&mut self) {
        while let Some(e) = self.header.elements.get(self.element) {
            if e.count > 0 && !e.properties.is_empty() {
                break;
            }
            self.element += 1;
        }
    }
}

#[cfg(test)]
mod tests;
