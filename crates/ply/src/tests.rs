use super::*;
use proptest::prelude::*;

const ENCODINGS: [Encoding; 3] = [
    Encoding::Ascii,
    Encoding::BinaryLittleEndian,
    Encoding::BinaryBigEndian,
];

/// Vertices with a position, a colour and a double; faces as index lists;
/// and an element without properties between them.
fn mixed_header(encoding: Encoding, vertices: usize, faces: usize) -> Header {
    let mut props: Vec<Property> = ["x", "y", "z"]
        .map(|a| Property::scalar(Scalar::F32, a))
        .to_vec();
    props.push(Property::scalar(Scalar::U8, "red"));
    props.push(Property::scalar(Scalar::F64, "w"));
    props.push(Property::scalar(Scalar::I16, "label"));
    Header::new(
        encoding,
        vec![
            Element::new("vertex", vertices, props),
            Element::new("marker", 7, Vec::new()),
            Element::new(
                "face",
                faces,
                vec![Property::list(Scalar::U8, Scalar::U32, "vertex_indices")],
            ),
        ],
    )
}

type Vertex = ([f32; 3], u8, f64, i16);

fn write_mixed(encoding: Encoding, vertices: &[Vertex], faces: &[Vec<u32>]) -> Vec<u8> {
    let mut w = Writer::new(mixed_header(encoding, vertices.len(), faces.len()));
    for (p, red, wt, label) in vertices {
        for v in p {
            w.push(*v as f64).unwrap();
        }
        w.push(*red as f64).unwrap();
        w.push(*wt).unwrap();
        w.push(*label as f64).unwrap();
    }
    for f in faces {
        let items: Vec<f64> = f.iter().map(|&i| i as f64).collect();
        w.push_list(&items).unwrap();
    }
    w.finish().unwrap()
}

fn read_mixed(bytes: &[u8]) -> Result<(Vec<Vertex>, Vec<Vec<u32>>)> {
    let mut r = Reader::new(bytes)?;
    let mut vertices = Vec::new();
    r.read("vertex", |row| {
        let p = [0, 1, 2].map(|k| row.get(k) as f32);
        vertices.push((p, row.get(3) as u8, row.get(4), row.get(5) as i16));
        Ok(())
    })?;
    let mut faces = Vec::new();
    r.read("face", |row| {
        faces.push(row.list(0).iter().map(|&i| i as u32).collect());
        Ok(())
    })?;
    r.finish()?;
    Ok((vertices, faces))
}

#[test]
fn header_text_is_the_usual_one_and_reads_back() {
    let mut h = mixed_header(Encoding::BinaryLittleEndian, 1, 0);
    h.comments.push("made by hand".into());
    let text = h.encode();
    assert_eq!(
        text,
        "ply\nformat binary_little_endian 1.0\ncomment made by hand\nelement vertex 1\n\
         property float x\nproperty float y\nproperty float z\nproperty uchar red\n\
         property double w\nproperty short label\nelement marker 7\nelement face 0\n\
         property list uchar uint vertex_indices\nend_header\n"
    );
    let mut bytes = text.clone().into_bytes();
    bytes.extend_from_slice(&[0; 23]);
    assert_eq!(Header::parse(&bytes).unwrap(), (h, text.len()));
}

#[test]
fn other_writers_headers_are_read() {
    // CRLF lines, obj_info, sized type names, blank lines.
    let text = "ply\r\nformat ascii 1.0\r\nobj_info from a scanner\r\n\r\nelement vertex 2\r\n\
                property float32 x\r\nproperty int8 c\r\nelement face 1\r\n\
                property list uint8 int32 vertex_index\r\nend_header\r\n\
                0.5 -3\r\n1e3 4\r\n3 0 1 1\r\n";
    let mut r = Reader::new(text.as_bytes()).unwrap();
    let h = r.header().clone();
    assert_eq!(h.encoding, Encoding::Ascii);
    assert_eq!(
        h.elements[0].properties[1],
        Property::scalar(Scalar::I8, "c")
    );
    let mut rows = Vec::new();
    r.read("vertex", |row| {
        rows.push((row.index, row.get(0), row.get(1)));
        Ok(())
    })
    .unwrap();
    assert_eq!(rows, vec![(0, 0.5, -3.0), (1, 1000.0, 4.0)]);
    let mut face = Vec::new();
    r.read("face", |row| {
        face = row.list(0).to_vec();
        Ok(())
    })
    .unwrap();
    assert_eq!(face, vec![0.0, 1.0, 1.0]);
    r.finish().unwrap();
}

#[test]
fn big_endian_bytes_are_decoded() {
    let mut b = b"ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty double x\n\
                  property ushort n\nproperty int i\nend_header\n"
        .to_vec();
    b.extend_from_slice(&(-2.5f64).to_be_bytes());
    b.extend_from_slice(&513u16.to_be_bytes());
    b.extend_from_slice(&(-7i32).to_be_bytes());
    let mut r = Reader::new(&b).unwrap();
    let mut got = None;
    r.read("vertex", |row| {
        got = Some([row.get(0), row.get(1), row.get(2)]);
        Ok(())
    })
    .unwrap();
    assert_eq!(got, Some([-2.5, 513.0, -7.0]));
}

#[test]
fn skipping_an_element_before_the_one_asked_for() {
    let v: Vec<Vertex> = vec![([1.0, 2.0, 3.0], 9, 0.25, -4)];
    let faces = vec![vec![0, 0, 0], vec![0, 0, 0, 0]];
    for enc in ENCODINGS {
        let bytes = write_mixed(enc, &v, &faces);
        let mut r = Reader::new(&bytes).unwrap();
        let mut n = 0;
        r.read("face", |row| {
            n += row.list(0).len();
            Ok(())
        })
        .unwrap();
        assert_eq!(n, 7, "{enc:?}");
        let again = r.read("vertex", |_| Ok(())).unwrap_err().to_string();
        assert!(again.contains("already read"), "{again}");
    }
}

fn message(bytes: &[u8]) -> String {
    read_mixed(bytes).unwrap_err().to_string()
}

#[test]
fn bad_files_say_what_and_where() {
    let good = write_mixed(
        Encoding::BinaryLittleEndian,
        &[([0.0; 3], 0, 0.0, 0); 3],
        &[vec![0, 1, 2]],
    );
    let cases: Vec<(Vec<u8>, &str)> = vec![
        (b"hello".to_vec(), "no header line"),
        (b"solid stl\n".to_vec(), "does not start with `ply`"),
        (b"ply\nformat ascii 1.0\n".to_vec(), "no end_header"),
        (
            b"ply\nelement vertex 0\nend_header\n".to_vec(),
            "no format line",
        ),
        (
            b"ply\nformat ascii 1.0\nproperty float x\nend_header\n".to_vec(),
            "line 3: property before any element",
        ),
        (
            b"ply\nformat ascii 1.0\nelement vertex 1\nproperty quad x\nend_header\n".to_vec(),
            "line 4: unknown type",
        ),
        (
            b"ply\nformat binary_middle_endian 1.0\nend_header\n".to_vec(),
            "unknown format",
        ),
        (
            b"ply\nformat ascii 1.0\nelement vertex many\nend_header\n".to_vec(),
            "bad element count",
        ),
        // A binary file cut short is refused by its header.
        (good[..good.len() - 20].to_vec(), "only 62 bytes follow"),
        // ... and one cut inside a list by its rows.
        (
            good[..good.len() - 5].to_vec(),
            "face 0: the file ends early",
        ),
        (
            [good.clone(), vec![0]].concat(),
            "1 bytes follow the last PLY row",
        ),
    ];
    for (bytes, expect) in cases {
        let e = message(&bytes);
        assert!(e.contains(expect), "{e:?} lacks {expect:?}");
    }
}

#[test]
fn bad_ascii_rows_say_where() {
    let head = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty uchar c\n\
                element face 1\nproperty list uchar int v\nend_header\n";
    let cases = [
        (
            "1 2\n3\n",
            "vertex 1: the file ends early (property c of 2 rows)",
        ),
        ("1 2\n3 x\n", "vertex 1: \"x\" is not a number"),
        ("1 2\n3 4.5\n", "vertex 1: \"4.5\" is not an integer"),
        (
            "1 2\n3 4\n-1\n",
            "face 0: \"-1\" is out of the range of uchar",
        ),
        ("1 2\n3 4\n2 0\n", "face 0: the file ends early (property v"),
        ("1 2\n3 4\n1 0 7\n", "follow the last PLY row"),
    ];
    for (body, expect) in cases {
        let bytes = format!("{head}{body}");
        let mut r = Reader::new(bytes.as_bytes()).unwrap();
        let e = r
            .read("vertex", |_| Ok(()))
            .and_then(|_| r.read("face", |_| Ok(())))
            .and_then(|_| r.finish())
            .unwrap_err()
            .to_string();
        assert!(e.contains(expect), "{e:?} lacks {expect:?}");
    }
    // A negative list length in a signed type.
    let bytes = b"ply\nformat binary_little_endian 1.0\nelement face 1\nproperty list char int v\nend_header\n\xfe";
    let mut r = Reader::new(bytes).unwrap();
    let e = r.read("face", |_| Ok(())).unwrap_err().to_string();
    assert!(e.contains("face 0: bad list length -2"), "{e}");
}

#[test]
fn errors_of_the_visitor_name_the_row() {
    let bytes = write_mixed(Encoding::Ascii, &[([0.0; 3], 0, 0.0, 0); 3], &[]);
    let mut r = Reader::new(&bytes).unwrap();
    let e = r
        .read("vertex", |row| {
            if row.index == 2 {
                Err("x is odd".into())
            } else {
                Ok(())
            }
        })
        .unwrap_err();
    assert_eq!(e.to_string(), "vertex 2: x is odd");
    let e = r.read("edge", |_| Ok(())).unwrap_err().to_string();
    assert!(e.contains("no edge element"), "{e}");
}

#[test]
fn a_lying_count_is_refused_before_any_row() {
    let bytes = b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000000\n\
                  property float x\nend_header\n\0\0\0\0";
    let e = Reader::new(bytes).unwrap_err().to_string();
    assert!(
        e.contains("4000000000000 vertex rows of at least 4 bytes"),
        "{e}"
    );
    let overflow = b"ply\nformat binary_little_endian 1.0\nelement vertex 18446744073709551615\n\
                     property double x\nend_header\n";
    assert!(Reader::new(overflow).is_err());
}

#[test]
fn the_writer_refuses_what_the_header_does_not_declare() {
    let mut w = Writer::new(mixed_header(Encoding::BinaryLittleEndian, 1, 1));
    let e = w.push_list(&[1.0]).unwrap_err().to_string();
    assert!(
        e.contains("vertex 0 property x: a scalar property given a list"),
        "{e}"
    );
    for v in [1.0, 2.0, 3.0] {
        w.push(v).unwrap();
    }
    let e = w.push(256.0).unwrap_err().to_string();
    assert!(
        e.contains("property red: 256 does not fit the integer type uchar"),
        "{e}"
    );
    w.push(255.0).unwrap();
    w.push(0.5).unwrap();
    assert!(w.push(1.5).unwrap_err().to_string().contains("short"));
    w.push(-1.0).unwrap();
    let e = w.push(1.0).unwrap_err().to_string();
    assert!(
        e.contains("face 0 property vertex_indices: a list property"),
        "{e}"
    );
    assert!(w.push_list(&[-1.0]).is_err());
    assert!(
        w.push_list(&vec![0.0; 256])
            .unwrap_err()
            .to_string()
            .contains("list length")
    );
    let short = Writer::new(mixed_header(Encoding::Ascii, 2, 0));
    let e = short.finish().unwrap_err().to_string();
    assert!(e.contains("0 of 2 vertex rows written"), "{e}");
    w.push_list(&[0.0, 0.0, 0.0]).unwrap();
    let e = w.push(0.0).unwrap_err().to_string();
    assert!(e.contains("more PLY values"), "{e}");
    assert!(w.finish().is_ok());
}

fn vertex() -> impl Strategy<Value = Vertex> {
    (
        prop::array::uniform3(prop::num::f32::NORMAL | prop::num::f32::ZERO),
        any::<u8>(),
        prop::num::f64::NORMAL | prop::num::f64::SUBNORMAL,
        any::<i16>(),
    )
}

proptest! {
    /// Every encoding gives back exactly what was written.
    #[test]
    fn rows_survive_every_encoding(
        vertices in prop::collection::vec(vertex(), 0..20),
        faces in prop::collection::vec(prop::collection::vec(any::<u32>(), 0..6), 0..6),
    ) {
        for enc in ENCODINGS {
            let bytes = write_mixed(enc, &vertices, &faces);
            let (v, f) = read_mixed(&bytes).unwrap();
            prop_assert_eq!(&v, &vertices);
            prop_assert_eq!(&f, &faces);
        }
    }

    /// Arbitrary bytes after a valid header never panic the reader.
    #[test]
    fn garbage_rows_never_panic(body in prop::collection::vec(any::<u8>(), 0..200), enc in 0usize..3) {
        let mut bytes = mixed_header(ENCODINGS[enc], 3, 2).encode().into_bytes();
        bytes.extend_from_slice(&body);
        let _ = read_mixed(&bytes);
    }
}
