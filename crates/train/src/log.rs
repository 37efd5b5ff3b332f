//! The log of training curves: one JSON [`LogRecord`] per line in
//! `train_log.jsonl`, appended as training goes, cut back to a checkpoint's
//! step on resume, and drawn by [`plot_curves`].
//!
//! Non-finite values (a diverged loss, an infinite PSNR) are written as JSON
//! `null` and read back as NaN.

use screwsplat_math::JointKind;
use screwsplat_viz::Canvas;
use screwsplat_viz::plot::{Series, line_plot, palette};
use serde::{Deserialize, Deserializer, Serialize};
use std::fs::{File, OpenOptions};
use std::io::{self, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// One point of the training curves, averaged over the steps since the
/// previous record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogRecord {
    /// Optimiser steps done.
    pub step: u64,
    /// Total image loss `(1 - lambda) L1 + lambda (1 - SSIM)`.
    #[serde(deserialize_with = "f32_or_nan")]
    pub loss: f32,
    /// L1 part of the loss.
    #[serde(deserialize_with = "f32_or_nan")]
    pub l1: f32,
    /// Mean SSIM of the renders (1 is a perfect match).
    #[serde(deserialize_with = "f32_or_nan")]
    pub ssim: f32,
    /// PSNR of the renders in dB.
    #[serde(deserialize_with = "f32_or_nan")]
    pub psnr: f32,
    /// Part-aware Gaussians in the model.
    pub gaussians: usize,
    /// Confidence `gamma_j` of every screw.
    #[serde(deserialize_with = "f32s_or_nan")]
    pub confidences: Vec<f32>,
    /// Kind of every screw.
    pub screw_kinds: Vec<JointKind>,
    /// Range (max - min over configurations) of every screw's joint value:
    /// radians for revolute screws, scene units for prismatic ones.
    #[serde(default, deserialize_with = "f32s_or_nan")]
    pub angle_ranges: Vec<f32>,
    /// Unit axis direction of every screw.
    #[serde(default)]
    pub axes: Vec<[f32; 3]>,
    /// Gaussians whose most probable part is each screw (the base not
    /// counted).
    #[serde(default)]
    pub part_gaussians: Vec<usize>,
    /// Wall-clock seconds of training so far, over all resumed runs.
    #[serde(deserialize_with = "f64_or_nan")]
    pub seconds: f64,
    /// Schedule phase the step belongs to.
    pub phase: String,
    /// Training speed over the steps since the previous record.
    #[serde(deserialize_with = "f32_or_nan")]
    pub steps_per_second: f32,
}

fn f32_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    Ok(Option::<f32>::deserialize(d)?.unwrap_or(f32::NAN))
}

fn f64_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

fn f32s_or_nan<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f32>, D::Error> {
    let v = Vec::<Option<f32>>::deserialize(d)?;
    Ok(v.into_iter().map(|x| x.unwrap_or(f32::NAN)).collect())
}

/// An open log that records are appended to.
#[derive(Debug)]
pub struct TrainLog {
    file: File,
    path: PathBuf,
}

impl TrainLog {
    /// Opens `path` for appending, creating it if needed, so that a resumed
    /// run continues the same file. A partial last line left by a killed run
    /// is removed first (or, if it is a whole record that only lacks its
    /// newline, completed), so that new records do not run into it.
    pub fn open(path: &Path) -> io::Result<Self> {
        let mut file = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(path)?;
        let len = file.metadata()?.len();
        if len > 0 {
            let mut last = [0u8];
            file.seek(SeekFrom::Start(len - 1))?;
            file.read_exact(&mut last)?;
            if last[0] != b'\n' {
                let mut bytes = Vec::new();
                file.seek(SeekFrom::Start(0))?;
                file.read_to_end(&mut bytes)?;
                let start = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
                if serde_json::from_slice::<LogRecord>(&bytes[start..]).is_ok() {
                    file.write_all(b"\n")?;
                } else {
                    file.set_len(start as u64)?;
                }
            }
        }
        Ok(Self {
            file,
            path: path.to_path_buf(),
        })
    }

    /// The file written to.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one record as one line, in a single write so that a killed
    /// run leaves at most one partial line. Not synced: losing the last
    /// records in a crash is harmless, a resume cuts back to the checkpoint.
    pub fn append(&mut self, record: &LogRecord) -> io::Result<()> {
        let mut line = serde_json::to_vec(record).map_err(io::Error::other)?;
        line.push(b'\n');
        self.file.write_all(&line)
    }

    /// Rewrites the log at `path` keeping only the records with
    /// `step <= step` (the lines themselves, unchanged), for a run resumed
    /// from a checkpoint at `step`. The rewrite is atomic (temporary file,
    /// sync, rename). A missing file is left missing. Returns the number of
    /// records kept; a malformed line other than a partial last one is an
    /// error and leaves the file untouched.
    pub fn truncate_after(path: &Path, step: u64) -> io::Result<usize> {
        let bytes = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(0),
            Err(e) => return Err(e),
        };
        let lines =
            parse_lines(&bytes).map_err(|e| io::Error::new(io::ErrorKind::InvalidData, e))?;
        let mut out = Vec::with_capacity(bytes.len());
        let mut kept = 0;
        for (rec, range) in lines {
            if rec.step <= step {
                out.extend_from_slice(&bytes[range]);
                out.push(b'\n');
                kept += 1;
            }
        }
        screwsplat_files::write_atomic(path, &out)
            .map_err(|e| io::Error::new(e.source.kind(), e))?;
        Ok(kept)
    }
}

/// Parses every non-blank line; returns each record with the byte range of
/// its line. An unterminated last line that does not parse is what a killed
/// run leaves and is dropped; any other bad line is an error naming it.
fn parse_lines(bytes: &[u8]) -> Result<Vec<(LogRecord, std::ops::Range<usize>)>, String> {
    let mut out = Vec::new();
    let mut start = 0;
    let mut line_no = 0;
    while start < bytes.len() {
        line_no += 1;
        let (end, terminated) = match bytes[start..].iter().position(|&b| b == b'\n') {
            Some(i) => (start + i, true),
            None => (bytes.len(), false),
        };
        let line = &bytes[start..end];
        if !line.iter().all(u8::is_ascii_whitespace) {
            match serde_json::from_slice::<LogRecord>(line) {
                Ok(rec) => out.push((rec, start..end)),
                Err(_) if !terminated => {}
                Err(e) => return Err(format!("line {line_no}: {e}")),
            }
        }
        start = end + 1;
    }
    Ok(out)
}

/// Reads a log written by [`TrainLog`]. A partial last line (a killed run)
/// is ignored; a malformed line anywhere else is reported with its line
/// number.
pub fn read_log(path: &Path) -> Result<Vec<LogRecord>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let lines = parse_lines(&bytes).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(lines.into_iter().map(|(r, _)| r).collect())
}

/// Width of the curves image.
const PLOT_W: u32 = 900;
/// Height of each of the three panels.
const PANEL_H: u32 = 240;
/// Height of the title strip.
const TITLE_H: u32 = 28;

/// `r3` or `p3`: the kind's first letter and the screw index.
fn screw_name(kind: Option<&JointKind>, j: usize) -> String {
    let k = match kind {
        Some(JointKind::Revolute) => 'r',
        Some(JointKind::Prismatic) => 'p',
        None => 's',
    };
    format!("{k}{j}")
}

/// The training curves as one image: a title, then three panels stacked
/// vertically: losses (log scale), PSNR, and each screw's confidence.
///
/// Screw pruning renumbers the screws, so the number of confidences can
/// drop during a run: series `j` covers only the records that have a screw
/// `j`, and its line breaks wherever the set of screws changed. Each series
/// is named after the kind its screw has in the last record holding it.
pub fn plot_curves(records: &[LogRecord]) -> image::RgbaImage {
    let mut canvas = Canvas::new(PLOT_W, TITLE_H + 3 * PANEL_H, [255, 255, 255, 255]);
    let title = match (records.first(), records.last()) {
        (Some(a), Some(b)) => format!(
            "training curves: steps {}-{}, {} gaussians, {:.0} s",
            a.step, b.step, b.gaussians, b.seconds
        ),
        _ => "training curves: no records".to_string(),
    };
    canvas.text(8, 6, &title, 2, [20, 20, 20, 255]);

    let x = |r: &LogRecord| r.step as f64;
    let series = |name: &str, i: usize, f: &dyn Fn(&LogRecord) -> f64| Series {
        name: name.into(),
        points: records.iter().map(|r| (x(r), f(r))).collect(),
        color: palette(i),
    };
    let losses = [
        series("loss", 0, &|r| r.loss as f64),
        series("l1", 1, &|r| r.l1 as f64),
        series("1-ssim", 2, &|r| 1.0 - r.ssim as f64),
    ];
    let psnr = [series("psnr", 0, &|r| r.psnr as f64)];

    let n_screws = records
        .iter()
        .map(|r| r.confidences.len())
        .max()
        .unwrap_or(0);
    let confidences: Vec<Series> = (0..n_screws)
        .map(|j| {
            let mut points = Vec::new();
            let mut prev: Option<usize> = None;
            let mut name = screw_name(None, j);
            for (i, r) in records.iter().enumerate() {
                let Some(&c) = r.confidences.get(j) else {
                    continue;
                };
                if let Some(p) = prev {
                    let q = &records[p];
                    let same_screws = p + 1 == i
                        && q.confidences.len() == r.confidences.len()
                        && q.screw_kinds == r.screw_kinds;
                    if !same_screws {
                        // A NaN point makes line_plot lift the pen.
                        points.push((x(r), f64::NAN));
                    }
                }
                points.push((x(r), c as f64));
                name = screw_name(r.screw_kinds.get(j), j);
                prev = Some(i);
            }
            Series {
                name,
                points,
                color: palette(j),
            }
        })
        .collect();

    let panels = [
        line_plot("loss (log scale)", &losses, PLOT_W, PANEL_H, true),
        line_plot("PSNR (dB)", &psnr, PLOT_W, PANEL_H, false),
        line_plot("screw confidence", &confidences, PLOT_W, PANEL_H, false),
    ];
    for (k, p) in panels.iter().enumerate() {
        canvas.blit(p, 0, (TITLE_H + k as u32 * PANEL_H) as i64);
    }
    canvas.image
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(step: u64, n_screws: usize) -> LogRecord {
        let t = step as f32 / 2000.0;
        LogRecord {
            step,
            loss: 0.3 * (-3.0 * t).exp() + 0.01,
            l1: 0.2 * (-3.0 * t).exp() + 0.005,
            ssim: 0.6 + 0.3 * t,
            psnr: 15.0 + 15.0 * t,
            gaussians: 10_000 + step as usize,
            confidences: (0..n_screws).map(|j| 0.9 - 0.2 * t * j as f32).collect(),
            screw_kinds: (0..n_screws)
                .map(|j| {
                    if j % 2 == 0 {
                        JointKind::Revolute
                    } else {
                        JointKind::Prismatic
                    }
                })
                .collect(),
            angle_ranges: vec![0.1; n_screws],
            axes: vec![[0.0, 0.0, 1.0]; n_screws],
            part_gaussians: vec![10; n_screws],
            seconds: step as f64 * 0.05,
            phase: if step < 1000 { "warmup" } else { "fine-tune" }.into(),
            steps_per_second: 20.0,
        }
    }

    fn write_log(path: &Path, records: &[LogRecord]) {
        let mut log = TrainLog::open(path).unwrap();
        for r in records {
            log.append(r).unwrap();
        }
    }

    #[test]
    fn read_log_round_trip_and_resume_appends() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("train_log.jsonl");
        let mut records: Vec<_> = (0..10).map(|i| record(i * 10, 3)).collect();
        write_log(&path, &records[..6]);
        // A second open, as a resumed run does, continues the same file.
        write_log(&path, &records[6..]);
        assert_eq!(read_log(&path).unwrap(), records);

        // Non-finite values come back as NaN.
        let mut bad = record(100, 2);
        bad.loss = f32::NAN;
        bad.psnr = f32::INFINITY;
        bad.confidences[1] = f32::NAN;
        write_log(&path, std::slice::from_ref(&bad));
        records.push(bad);
        let back = read_log(&path).unwrap();
        assert_eq!(back.len(), 11);
        let last = &back[10];
        assert!(last.loss.is_nan() && last.psnr.is_nan() && last.confidences[1].is_nan());
        assert_eq!(last.confidences[0], records[10].confidences[0]);
        assert_eq!(back[..10], records[..10]);
    }

    #[test]
    fn truncated_last_line_is_tolerated_and_repaired() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("train_log.jsonl");
        let records: Vec<_> = (0..5).map(|i| record(i, 1)).collect();
        write_log(&path, &records);
        let mut f = OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(br#"{"step": 5, "loss": 0.1"#).unwrap();
        drop(f);
        assert_eq!(read_log(&path).unwrap(), records);
        // Appending after the partial line must not corrupt the file.
        write_log(&path, &[record(5, 1)]);
        let back = read_log(&path).unwrap();
        assert_eq!(back.len(), 6);
        assert_eq!(back[5], record(5, 1));

        // A whole record that only lacks its newline is kept.
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, text.trim_end()).unwrap();
        assert_eq!(read_log(&path).unwrap().len(), 6);
        write_log(&path, &[record(6, 1)]);
        assert_eq!(read_log(&path).unwrap().len(), 7);
    }

    #[test]
    fn malformed_middle_line_is_reported() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("train_log.jsonl");
        write_log(&path, &[record(0, 1), record(1, 1)]);
        let mut text = std::fs::read_to_string(&path).unwrap();
        text.push_str("{\"step\": oops}\n\n");
        text.push_str(&serde_json::to_string(&record(2, 1)).unwrap());
        text.push('\n');
        std::fs::write(&path, &text).unwrap();
        let e = read_log(&path).unwrap_err();
        assert!(e.contains("line 3"), "{e}");
        let e = TrainLog::truncate_after(&path, 1).unwrap_err();
        assert!(e.to_string().contains("line 3"), "{e}");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), text);
        // A bad line at the end that was written whole is not a killed run.
        std::fs::write(&path, "{\"step\": 1}\n").unwrap();
        assert!(read_log(&path).unwrap_err().contains("line 1"));
        assert!(read_log(&dir.path().join("missing.jsonl")).is_err());
    }

    #[test]
    fn logs_without_screw_diagnostics_still_load() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("train_log.jsonl");
        let mut v = serde_json::to_value(record(10, 2)).unwrap();
        for key in ["angle_ranges", "axes", "part_gaussians"] {
            v.as_object_mut().unwrap().remove(key).unwrap();
        }
        std::fs::write(&path, format!("{v}\n")).unwrap();
        let back = read_log(&path).unwrap();
        assert_eq!(back.len(), 1);
        assert_eq!(back[0].confidences, record(10, 2).confidences);
        assert!(back[0].angle_ranges.is_empty() && back[0].axes.is_empty());
        assert!(back[0].part_gaussians.is_empty());
    }

    #[test]
    fn truncate_after_keeps_earlier_steps() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("train_log.jsonl");
        let records: Vec<_> = (0..20).map(|i| record(i * 5, 2)).collect();
        write_log(&path, &records);
        std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap()
            .write_all(b"{\"st")
            .unwrap();
        assert_eq!(TrainLog::truncate_after(&path, 42).unwrap(), 9);
        assert_eq!(read_log(&path).unwrap(), records[..9]);
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
        // Then training continues from step 45 in the same file.
        write_log(&path, &records[9..]);
        assert_eq!(read_log(&path).unwrap(), records);
        let missing = dir.path().join("none.jsonl");
        assert_eq!(TrainLog::truncate_after(&missing, 3).unwrap(), 0);
        assert!(!missing.exists());
    }

    fn count(img: &image::RgbaImage, rows: std::ops::Range<u32>, c: [u8; 4]) -> usize {
        rows.map(|y| {
            (0..img.width())
                .filter(|&x| img.get_pixel(x, y).0 == c)
                .count()
        })
        .sum()
    }

    #[test]
    fn curves_plot_with_pruned_screws() {
        // 4 screws for the first 100 records, then 1 after pruning.
        let records: Vec<_> = (0..200)
            .map(|i| record(i * 10, if i < 100 { 4 } else { 1 }))
            .collect();
        let img = plot_curves(&records);
        assert_eq!(img.dimensions(), (PLOT_W, TITLE_H + 3 * PANEL_H));
        let panel = |k: u32| TITLE_H + k * PANEL_H..TITLE_H + (k + 1) * PANEL_H;
        assert!(count(&img, 0..TITLE_H, [20, 20, 20, 255]) > 100, "title");
        assert!(count(&img, panel(0), palette(0)) > 200, "loss");
        assert!(count(&img, panel(0), palette(2)) > 200, "1-ssim");
        assert!(count(&img, panel(1), palette(0)) > 200, "psnr");
        for j in 0..4 {
            assert!(count(&img, panel(2), palette(j)) > 60, "screw {j}");
        }
        // Screw 0 runs over the whole run, screw 3 only over its first half.
        assert!(count(&img, panel(2), palette(0)) > count(&img, panel(2), palette(3)));

        let empty = plot_curves(&[]);
        assert_eq!(empty.dimensions(), img.dimensions());
        let mut odd = records[..3].to_vec();
        odd[1].screw_kinds.clear();
        odd[2].loss = f32::NAN;
        let _ = plot_curves(&odd);
    }
}
