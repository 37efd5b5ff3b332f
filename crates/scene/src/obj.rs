//! Wavefront OBJ + MTL loading into a [`Mesh`].
//!
//! Supported: `v`, `vt`, `f` (`v`, `v/vt`, `v//vn`, `v/vt/vn`, negative
//! indices, polygons fan-triangulated), `usemtl` and `mtllib` (several
//! libraries, relative to the OBJ's folder). From MTL files: `newmtl`, `Kd`
//! and `map_Kd` (PNG or JPEG). Normals, groups, smoothing and every other
//! statement are ignored.
//!
//! PartNet-Mobility meshes sometimes name a material library that is not
//! there or a material no library defines; such faces get a grey material
//! ([`DEFAULT_DIFFUSE`]) instead of failing the load. A texture file that
//! is named but missing is an error, since the appearance would be wrong.

use crate::SceneError;
use crate::mesh::{Material, Mesh, Texture, Triangle};
use glam::{Vec2, Vec3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Diffuse colour of faces whose material is unknown.
pub const DEFAULT_DIFFUSE: [f32; 3] = [0.7, 0.7, 0.7];

/// Decoded textures by file, so that the many materials of an object that
/// share one image (typical of PartNet-Mobility) share one [`Arc<Texture>`].
#[derive(Debug, Default)]
pub struct TextureCache {
    textures: HashMap<PathBuf, Arc<Texture>>,
}

impl TextureCache {
    /// An empty cache.
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of distinct textures decoded so far.
    pub fn len(&self) -> usize {
        self.textures.len()
    }

    /// Whether no texture was decoded yet.
    pub fn is_empty(&self) -> bool {
        self.textures.is_empty()
    }

    /// The texture in `file`, decoded on first use. Errors are plain
    /// messages; the caller knows which MTL line asked for the file.
    fn get(&mut self, file: &Path) -> Result<Arc<Texture>, String> {
        let key = std::fs::canonicalize(file)
            .map_err(|e| format!("cannot read texture {}: {e}", file.display()))?;
        if let Some(t) = self.textures.get(&key) {
            return Ok(t.clone());
        }
        let bytes = std::fs::read(&key)
            .map_err(|e| format!("cannot read texture {}: {e}", file.display()))?;
        let img = image::load_from_memory(&bytes)
            .map_err(|e| format!("cannot decode texture {}: {e}", file.display()))?;
        if img.width() == 0 || img.height() == 0 {
            return Err(format!("texture {} is empty", file.display()));
        }
        // 8- and 16-bit images become value / max: still sRGB, as the
        // renderer expects. Alpha is dropped.
        let rgb = img.to_rgb32f();
        let texture = Arc::new(Texture {
            width: rgb.width(),
            height: rgb.height(),
            texels: rgb.pixels().map(|p| p.0).collect(),
        });
        self.textures.insert(key, texture.clone());
        Ok(texture)
    }
}

/// Loads an OBJ file and the materials and textures it refers to.
pub fn load_obj(path: &Path) -> Result<Mesh, SceneError> {
    load_obj_cached(path, &mut TextureCache::new())
}

/// Like [`load_obj`], but reuses and fills `cache`, so that loading many
/// OBJ files of one object decodes each texture once.
pub fn load_obj_cached(path: &Path, cache: &mut TextureCache) -> Result<Mesh, SceneError> {
    let text = read_text(path)?;
    let dir = path.parent().unwrap_or(Path::new(""));
    let err = |line: usize, message: String| SceneError::Parse {
        path: path.to_path_buf(),
        message: format!("line {line}: {message}"),
    };

    let mut positions: Vec<Vec3> = Vec::new();
    let mut uvs: Vec<Vec2> = Vec::new();
    let mut normals = 0usize;
    // Materials from every library named so far, by name.
    let mut library: HashMap<String, Material> = HashMap::new();
    // Index in `mesh.materials` of each material name used by a face.
    let mut used: HashMap<String, u32> = HashMap::new();
    let mut current: Option<String> = None;
    let mut mesh = Mesh::default();
    let mut corners: Vec<(usize, Option<usize>)> = Vec::new();

    for (line_no, line) in logical_lines(&text) {
        let line = line.as_str();
        let mut tokens = line.split_whitespace();
        let Some(keyword) = tokens.next() else {
            continue;
        };
        match keyword {
            "v" => {
                let v = parse_floats::<3>(&mut tokens)
                    .ok_or_else(|| err(line_no, "a vertex needs three finite numbers".into()))?;
                positions.push(Vec3::from(v));
            }
            "vt" => {
                let mut uv = [0.0f32; 2];
                for (i, slot) in uv.iter_mut().enumerate() {
                    match tokens.next().map(str::parse::<f32>) {
                        Some(Ok(x)) if x.is_finite() => *slot = x,
                        // `v` is optional in the format.
                        None if i == 1 => {}
                        _ => {
                            return Err(err(
                                line_no,
                                "a texture coordinate needs one or two finite numbers".into(),
                            ));
                        }
                    }
                }
                uvs.push(Vec2::from(uv));
            }
            // Counted only so that `v//vn` indices can be checked.
            "vn" => normals += 1,
            "f" => {
                corners.clear();
                for token in tokens {
                    let corner = parse_corner(token, positions.len(), uvs.len(), normals)
                        .map_err(|m| err(line_no, m))?;
                    corners.push(corner);
                }
                if corners.len() < 3 {
                    return Err(err(
                        line_no,
                        format!("a face needs at least 3 corners, found {}", corners.len()),
                    ));
                }
                let name = current.as_deref().unwrap_or("default");
                let material = match used.get(name) {
                    Some(&m) => m,
                    None => {
                        let m = mesh.materials.len() as u32;
                        mesh.materials.push(
                            library
                                .get(name)
                                .cloned()
                                .unwrap_or_else(|| Material::solid(name, DEFAULT_DIFFUSE)),
                        );
                        used.insert(name.to_string(), m);
                        m
                    }
                };
                let corner = |(v, vt): (usize, Option<usize>)| {
                    (positions[v], vt.map_or(Vec2::ZERO, |t| uvs[t]))
                };
                // Fan triangulation: exact for the convex polygons exporters write.
                let (p0, t0) = corner(corners[0]);
                for w in corners[1..].windows(2) {
                    let (p1, t1) = corner(w[0]);
                    let (p2, t2) = corner(w[1]);
                    mesh.triangles.push(Triangle {
                        p: [p0, p1, p2],
                        uv: [t0, t1, t2],
                        material,
                    });
                }
            }
            "usemtl" => {
                let name = rest_of_line(line, keyword);
                if name.is_empty() {
                    return Err(err(line_no, "usemtl without a material name".into()));
                }
                current = Some(name.to_string());
            }
            "mtllib" => {
                for file in library_files(dir, rest_of_line(line, keyword)) {
                    // A missing library is common in PartNet-Mobility and only
                    // costs colour: its materials fall back to grey.
                    if file.is_file() {
                        library.extend(load_mtl(&file, cache)?);
                    }
                }
            }
            _ => {}
        }
    }
    Ok(mesh)
}

/// Loads an MTL file: its materials by name.
fn load_mtl(
    path: &Path,
    cache: &mut TextureCache,
) -> Result<HashMap<String, Material>, SceneError> {
    let text = read_text(path)?;
    let dir = path.parent().unwrap_or(Path::new(""));
    let err = |line: usize, message: String| SceneError::Parse {
        path: path.to_path_buf(),
        message: format!("line {line}: {message}"),
    };
    let mut out = HashMap::new();
    let mut current: Option<Material> = None;
    for (line_no, line) in logical_lines(&text) {
        let line = line.as_str();
        let mut tokens = line.split_whitespace();
        let Some(keyword) = tokens.next() else {
            continue;
        };
        match keyword {
            "newmtl" => {
                let name = rest_of_line(line, keyword);
                if name.is_empty() {
                    return Err(err(line_no, "newmtl without a name".into()));
                }
                if let Some(m) = current.take() {
                    out.insert(m.name.clone(), m);
                }
                current = Some(Material::solid(name, DEFAULT_DIFFUSE));
            }
            "Kd" | "map_Kd" => {
                let Some(m) = current.as_mut() else {
                    return Err(err(line_no, format!("{keyword} before any newmtl")));
                };
                if keyword == "Kd" {
                    let kd = parse_floats::<3>(&mut tokens).ok_or_else(|| {
                        err(line_no, "Kd needs three finite numbers (r g b)".into())
                    })?;
                    m.diffuse = kd.map(|c| c.clamp(0.0, 1.0));
                } else {
                    let name = texture_file_name(rest_of_line(line, keyword));
                    if name.is_empty() {
                        return Err(err(line_no, "map_Kd without a file name".into()));
                    }
                    let file = dir.join(name.replace('\\', "/"));
                    m.texture = Some(cache.get(&file).map_err(|e| err(line_no, e))?);
                }
            }
            _ => {}
        }
    }
    if let Some(m) = current.take() {
        out.insert(m.name.clone(), m);
    }
    Ok(out)
}

/// Reads a text file; invalid UTF-8 (names in legacy encodings) is replaced
/// rather than rejected, since only ASCII keywords and numbers matter.
fn read_text(path: &Path) -> Result<String, SceneError> {
    let bytes = std::fs::read(path).map_err(|source| SceneError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(String::from_utf8_lossy(&bytes).into_owned())
}

/// Lines with comments removed and `\` continuations joined, each with the
/// 1-based number of its first physical line.
fn logical_lines(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut pending: Option<(usize, String)> = None;
    for (i, raw) in text.lines().enumerate() {
        let line = strip_comment(raw).trim_end();
        let (continued, body) = match line.strip_suffix('\\') {
            Some(body) => (true, body),
            None => (false, line),
        };
        let entry = pending.get_or_insert_with(|| (i + 1, String::new()));
        entry.1.push_str(body);
        entry.1.push(' ');
        if !continued && let Some(done) = pending.take() {
            out.push(done);
        }
    }
    out.extend(pending);
    out
}

/// `line` up to a `#` that starts it or follows whitespace. A `#` inside a
/// word is kept: PartNet-Mobility object names contain one.
fn strip_comment(line: &str) -> &str {
    let mut prev_space = true;
    for (i, c) in line.char_indices() {
        if c == '#' && prev_space {
            return &line[..i];
        }
        prev_space = c.is_whitespace();
    }
    line
}

/// The text after the keyword, trimmed: names may contain spaces.
fn rest_of_line<'a>(line: &'a str, keyword: &str) -> &'a str {
    line.trim_start().strip_prefix(keyword).unwrap_or("").trim()
}

/// `N` finite numbers from `tokens`; extra tokens (vertex colours, `w`) are
/// ignored.
fn parse_floats<'a, const N: usize>(
    tokens: &mut impl Iterator<Item = &'a str>,
) -> Option<[f32; N]> {
    let mut out = [0.0f32; N];
    for slot in &mut out {
        let x: f32 = tokens.next()?.parse().ok()?;
        if !x.is_finite() {
            return None;
        }
        *slot = x;
    }
    Some(out)
}

/// One face corner `v[/vt[/vn]]` as 0-based position and UV indices.
fn parse_corner(
    token: &str,
    positions: usize,
    uvs: usize,
    normals: usize,
) -> Result<(usize, Option<usize>), String> {
    let mut parts = token.split('/');
    let v = parts.next().unwrap_or("");
    let vt = parts.next().filter(|s| !s.is_empty());
    let vn = parts.next().filter(|s| !s.is_empty());
    if parts.next().is_some() {
        return Err(format!("face corner '{token}' has more than three indices"));
    }
    let v = resolve_index(v, positions, "vertex", token)?;
    let vt = vt
        .map(|s| resolve_index(s, uvs, "texture coordinate", token))
        .transpose()?;
    if let Some(s) = vn {
        resolve_index(s, normals, "normal", token)?;
    }
    Ok((v, vt))
}

/// A 1-based or negative (relative to the end) index into `count` items.
fn resolve_index(s: &str, count: usize, what: &str, token: &str) -> Result<usize, String> {
    let i: i64 = s
        .parse()
        .map_err(|_| format!("face corner '{token}': '{s}' is not an index"))?;
    let resolved = if i > 0 { i - 1 } else { count as i64 + i };
    if i == 0 || resolved < 0 || resolved >= count as i64 {
        return Err(format!(
            "face corner '{token}': {what} index {i} out of range ({count} defined so far)"
        ));
    }
    Ok(resolved as usize)
}

/// Files named by an `mtllib` statement. The whole text is one file when such
/// a file exists (names with spaces), otherwise a whitespace-separated list.
fn library_files(dir: &Path, rest: &str) -> Vec<PathBuf> {
    let whole = dir.join(rest.replace('\\', "/"));
    if rest.is_empty() {
        Vec::new()
    } else if whole.is_file() {
        vec![whole]
    } else {
        rest.split_whitespace()
            .map(|f| dir.join(f.replace('\\', "/")))
            .collect()
    }
}

/// The file name of a `map_Kd` statement, after its options (`-s 1 1 1`,
/// `-clamp on`, ...).
fn texture_file_name(rest: &str) -> String {
    let tokens: Vec<&str> = rest.split_whitespace().collect();
    let mut i = 0;
    while i < tokens.len() && tokens[i].starts_with('-') {
        let option = tokens[i];
        i += 1;
        match option {
            // Up to three numbers.
            "-o" | "-s" | "-t" => {
                let mut taken = 0;
                while taken < 3 && i < tokens.len() && tokens[i].parse::<f64>().is_ok() {
                    i += 1;
                    taken += 1;
                }
            }
            "-mm" => i += 2,
            _ => i += 1,
        }
    }
    tokens.get(i..).map(|t| t.join(" ")).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::fs;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        fs::write(&p, text).unwrap();
        p
    }

    fn checker(dir: &Path, name: &str) {
        let img = image::RgbImage::from_fn(2, 2, |x, y| {
            if (x + y) % 2 == 0 {
                image::Rgb([255, 0, 0])
            } else {
                image::Rgb([0, 0, 255])
            }
        });
        img.save(dir.join(name)).unwrap();
    }

    #[test]
    fn parses_quads_negative_indices_and_textures() {
        let dir = tempfile::tempdir().unwrap();
        fs::create_dir(dir.path().join("images")).unwrap();
        checker(&dir.path().join("images"), "tex.png");
        let objs = dir.path().join("objs");
        fs::create_dir(&objs).unwrap();
        write(
            &objs,
            "a.mtl",
            "newmtl red\nKd 1 0 0\n\nnewmtl textured\nKd 1 1 1\nmap_Kd -s 1 1 1 ../images/tex.png\n",
        );
        write(
            &objs,
            "b.mtl",
            "# second library\nnewmtl again\nKd 0.5 0.5 0.5\nmap_Kd ../images/tex.png\n",
        );
        let obj = write(
            &objs,
            "m.obj",
            "mtllib a.mtl b.mtl\r\no thing\ng part\ns 1\n\
             v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n\
             vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\n\
             usemtl red\nf 1 2 3 4\n\
             usemtl textured\nf -4/-4 -3/-3 -2/-2\n\
             usemtl again\nf 1/1/1 3/3/1 4/4/1\n\
             usemtl nowhere\nf 1//1 2//1 3//1\n",
        );
        let mesh = load_obj(&obj).unwrap();
        assert_eq!(mesh.triangles.len(), 5);
        // The quad is split into a fan 1-2-3, 1-3-4.
        assert_eq!(mesh.triangles[1].p[2], Vec3::new(0.0, 1.0, 0.0));
        assert!((mesh.area() - 2.5).abs() < 1e-6);
        let names: Vec<&str> = mesh.materials.iter().map(|m| m.name.as_str()).collect();
        assert_eq!(names, ["red", "textured", "again", "nowhere"]);
        assert_eq!(mesh.materials[0].diffuse, [1.0, 0.0, 0.0]);
        assert!(mesh.materials[0].texture.is_none());
        let tex = mesh.materials[1].texture.as_ref().unwrap();
        assert_eq!((tex.width, tex.height), (2, 2));
        assert_eq!(tex.texels[0], [1.0, 0.0, 0.0]);
        assert_eq!(tex.texels[1], [0.0, 0.0, 1.0]);
        // Both libraries name the same image: decoded once, shared.
        let other = mesh.materials[2].texture.as_ref().unwrap();
        assert!(Arc::ptr_eq(tex, other));
        assert_eq!(mesh.materials[2].diffuse, [0.5; 3]);
        assert_eq!(mesh.materials[3].diffuse, DEFAULT_DIFFUSE);
        // Negative indices resolve against the last vertex and UV.
        let t = mesh.triangles[2];
        assert_eq!(t.p[0], Vec3::ZERO);
        assert_eq!(t.uv[2], Vec2::new(1.0, 1.0));
        assert_eq!(mesh.triangles[4].uv, [Vec2::ZERO; 3]);
        assert_eq!(mesh.triangles[4].material, 3);
    }

    #[test]
    fn missing_library_and_no_usemtl_fall_back_to_grey() {
        let dir = tempfile::tempdir().unwrap();
        let obj = write(
            dir.path(),
            "m.obj",
            "mtllib gone.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nusemtl x\nf 3 2 1\n",
        );
        let mesh = load_obj(&obj).unwrap();
        assert_eq!(mesh.materials.len(), 2);
        assert!(mesh.materials.iter().all(|m| m.diffuse == DEFAULT_DIFFUSE));
    }

    #[test]
    fn bad_index_names_file_and_line() {
        let dir = tempfile::tempdir().unwrap();
        let obj = write(
            dir.path(),
            "bad.obj",
            "v 0 0 0\nv 1 0 0\nv 0 1 0\n# comment\nf 1 2 4\n",
        );
        let msg = load_obj(&obj).unwrap_err().to_string();
        assert!(msg.contains("bad.obj"), "{msg}");
        assert!(msg.contains("line 5"), "{msg}");
        assert!(msg.contains("index 4 out of range"), "{msg}");
        for (text, needle) in [
            ("v 0 0 0\nf 1 -2 1\n", "index -2"),
            ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "index 0"),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/1 2/1 3/1\n",
                "texture coordinate",
            ),
            ("v 0 0 0\nv 1 0 0\nf 1 2\n", "at least 3"),
            ("v 0 0 nan\n", "vertex"),
            ("v 0 0\n", "vertex"),
            ("v 0 0 0\nf 1 x 1\n", "not an index"),
        ] {
            let obj = write(dir.path(), "bad.obj", text);
            let msg = load_obj(&obj).unwrap_err().to_string();
            assert!(
                msg.contains(needle) && msg.contains("line"),
                "{text:?}: {msg}"
            );
        }
    }

    #[test]
    fn missing_texture_is_an_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        write(
            dir.path(),
            "m.mtl",
            "newmtl t\nKd 1 1 1\nmap_Kd images/absent.jpg\n",
        );
        let obj = write(
            dir.path(),
            "m.obj",
            "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl t\nf 1 2 3\n",
        );
        let msg = load_obj(&obj).unwrap_err().to_string();
        assert!(msg.contains("absent.jpg"), "{msg}");
        assert!(msg.contains("m.mtl") && msg.contains("line 3"), "{msg}");
        // Not an image at all.
        write(dir.path(), "m.mtl", "newmtl t\nmap_Kd junk.png\n");
        write(dir.path(), "junk.png", "not a png");
        let msg = load_obj(&obj).unwrap_err().to_string();
        assert!(msg.contains("junk.png") && msg.contains("decode"), "{msg}");
    }

    #[test]
    fn missing_obj_is_an_io_error() {
        let dir = tempfile::tempdir().unwrap();
        let err = load_obj(&dir.path().join("none.obj")).unwrap_err();
        assert!(matches!(err, SceneError::Io { .. }));
        assert!(err.to_string().contains("none.obj"));
    }

    #[test]
    fn map_kd_options_are_skipped() {
        assert_eq!(texture_file_name("-s 1 2 3 -clamp on a b.png"), "a b.png");
        assert_eq!(texture_file_name("-o 0.5 tex.jpg"), "tex.jpg");
        assert_eq!(texture_file_name("tex.jpg"), "tex.jpg");
        assert_eq!(texture_file_name("-bm"), "");
    }

    #[test]
    fn continuation_lines_are_joined() {
        let lines = logical_lines("v 1 \\\n 2 3\nf 1 2 3 # tail\no a#b\n");
        assert_eq!(lines.len(), 3);
        assert_eq!(lines[2].1.trim(), "o a#b");
        assert_eq!(lines[0].0, 1);
        assert_eq!(lines[1].0, 3);
        assert_eq!(lines[1].1.split_whitespace().count(), 4);
    }
}
