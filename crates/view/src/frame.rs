//! What the page shows: a run's model posed at joint values and rendered
//! from an orbiting camera.

use crate::{Result, ViewError};
use glam::DVec3;
use image::Rgb;
use screwsplat_math::{Camera, JointKind, paper_rig};
use screwsplat_model::Model;
use screwsplat_run::view::{BACKGROUND_LABEL, WHITE, part_colour};
use screwsplat_run::{Pose, RunReport, Selection, load_run, object_center, render_view};
use std::path::Path;
use std::time::Instant;

/// Smallest frame side in pixels.
pub const MIN_SIZE: u32 = 16;
/// Largest frame width in pixels.
pub const MAX_WIDTH: u32 = 1920;
/// Largest frame height in pixels.
pub const MAX_HEIGHT: u32 = 1440;
/// Largest camera distance from the orbit's centre, in scene units (the
/// paper's rig is 1 unit away).
pub const MAX_DISTANCE: f64 = 100.0;
/// Elevations are kept this far from the poles, where the orbit's up
/// direction would be undefined.
const POLE_MARGIN_DEG: f64 = 0.5;
/// The rig camera the page starts from (the one `render` uses by default).
const DEFAULT_RIG_CAMERA: usize = 3;
/// Share of the part colour in a parts-coloured frame.
const PART_TINT: f32 = 0.6;

/// A camera on a sphere around the orbit's centre, z up.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Orbit {
    /// Azimuth of the camera about +z from +x, degrees.
    pub azimuth_deg: f64,
    /// Elevation of the camera above the xy plane, degrees (-90 to 90).
    pub elevation_deg: f64,
    /// Distance from the orbit's centre, scene units.
    pub distance: f64,
}

impl Orbit {
    /// The orbit through `eye` around `target`.
    pub fn through(eye: DVec3, target: DVec3) -> Self {
        let d = eye - target;
        let distance = d.length();
        Self {
            azimuth_deg: d.y.atan2(d.x).to_degrees(),
            elevation_deg: (d.z / distance.max(f64::MIN_POSITIVE))
                .clamp(-1.0, 1.0)
                .asin()
                .to_degrees(),
            distance,
        }
    }

    /// The camera's position for an orbit around `target`.
    pub fn eye(&self, target: DVec3) -> DVec3 {
        let lim = 90.0 - POLE_MARGIN_DEG;
        let el = self.elevation_deg.clamp(-lim, lim).to_radians();
        let az = self.azimuth_deg.to_radians();
        target + self.distance * DVec3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin())
    }
}

/// One frame the page asks for.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRequest {
    /// One value per joint of the report, in its order (radians or scene
    /// units).
    pub values: Vec<f64>,
    /// Where the camera is.
    pub orbit: Orbit,
    /// Frame width in pixels.
    pub width: u32,
    /// Frame height in pixels.
    pub height: u32,
    /// Tint every pixel with the colour of its part (as `render_parts.png`
    /// colours them).
    pub parts: bool,
}

impl FrameRequest {
    /// Parses the query of `/frame.png` for a viewer of `joints` joints:
    /// `v` (comma-separated joint values, one per joint; empty or absent for
    /// none), `az` and `el` (degrees), `d` (distance), `w` and `h` (pixels)
    /// and `parts` (0 or 1). Every parameter but `v` may be left out and
    /// takes `defaults`' value; an unknown parameter, a value that is not a
    /// finite number, and one out of range are errors naming the parameter.
    pub fn from_query(pairs: &[(String, String)], joints: usize, defaults: &Self) -> Result<Self> {
        let mut req = defaults.clone();
        let mut got_values = false;
        for (key, value) in pairs {
            match key.as_str() {
                "v" => {
                    req.values = if value.is_empty() {
                        Vec::new()
                    } else {
                        value
                            .split(',')
                            .map(|s| number("v", s))
                            .collect::<Result<_>>()?
                    };
                    got_values = true;
                }
                "az" => req.orbit.azimuth_deg = number(key, value)?,
                "el" => req.orbit.elevation_deg = in_range(key, value, -90.0, 90.0)?,
                "d" => {
                    req.orbit.distance = in_range(key, value, 0.0, MAX_DISTANCE)?;
                    if req.orbit.distance <= 0.0 {
                        return Err(bad(key, value, "must be above 0"));
                    }
                }
                "w" => req.width = size(key, value, MAX_WIDTH)?,
                "h" => req.height = size(key, value, MAX_HEIGHT)?,
                "parts" => {
                    req.parts = match value.as_str() {
                        "0" | "false" => false,
                        "1" | "true" => true,
                        _ => return Err(bad(key, value, "must be 0 or 1")),
                    }
                }
                _ => {
                    return Err(ViewError::Request(format!(
                        "unknown frame parameter {key:?} (known: v, az, el, d, w, h, parts)"
                    )));
                }
            }
        }
        if got_values && req.values.len() != joints {
            return Err(ViewError::Request(format!(
                "v has {} value(s) but the run has {joints} recovered joint(s)",
                req.values.len()
            )));
        }
        Ok(req)
    }
}

fn bad(key: &str, value: &str, why: &str) -> ViewError {
    ViewError::Request(format!("frame parameter {key}={value:?} {why}"))
}

fn number(key: &str, value: &str) -> Result<f64> {
    match value.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(bad(key, value, "is not a finite number")),
    }
}

fn in_range(key: &str, value: &str, lo: f64, hi: f64) -> Result<f64> {
    let v = number(key, value)?;
    if !(lo..=hi).contains(&v) {
        return Err(bad(key, value, &format!("must lie in [{lo}, {hi}]")));
    }
    Ok(v)
}

fn size(key: &str, value: &str, max: u32) -> Result<u32> {
    match value.trim().parse::<u32>() {
        Ok(v) if (MIN_SIZE..=max).contains(&v) => Ok(v),
        _ => Err(bad(
            key,
            value,
            &format!("must be a whole number of pixels from {MIN_SIZE} to {max}"),
        )),
    }
}

/// A rendered frame.
#[derive(Debug, Clone)]
pub struct RenderedFrame {
    /// The frame as an 8-bit RGB PNG.
    pub png: Vec<u8>,
    /// Milliseconds spent posing and rendering (not encoding).
    pub render_ms: f64,
}

/// A run ready to be viewed.
pub struct Viewer {
    model: Model,
    report: RunReport,
    target: DVec3,
    defaults: FrameRequest,
}

impl Viewer {
    /// Loads the run in `run` (its model and report, checked to agree).
    pub fn open(run: &Path) -> Result<Self> {
        let (model, report) = load_run(run)?;
        Self::new(model, report)
    }

    /// A viewer of `model`, whose joints `report` describes. The page
    /// starts at the values of the first training configuration, seen
    /// from the rig camera `render` uses by default, at 320x240.
    pub fn new(model: Model, report: RunReport) -> Result<Self> {
        screwsplat_run::pose::check_model(&model)?;
        for (i, j) in report.joints.iter().enumerate() {
            if j.screw >= model.screws.len() {
                return Err(ViewError::Request(format!(
                    "joint {i} of the report names screw {}, which the model does not have",
                    j.screw
                )));
            }
        }
        let target = object_center(&model);
        let (width, height) = (320, 240);
        let eye = paper_rig(width, height)[DEFAULT_RIG_CAMERA].center();
        let defaults = FrameRequest {
            values: report
                .joints
                .iter()
                .map(|j| j.angles.first().copied().unwrap_or(0.0))
                .collect(),
            orbit: Orbit::through(eye, target),
            width,
            height,
            parts: false,
        };
        Ok(Self {
            model,
            report,
            target,
            defaults,
        })
    }

    /// The request the page starts from.
    pub fn defaults(&self) -> &FrameRequest {
        &self.defaults
    }

    /// The run's report.
    pub fn report(&self) -> &RunReport {
        &self.report
    }

    /// The point the camera orbits: the model's opacity-weighted centre.
    pub fn target(&self) -> DVec3 {
        self.target
    }

    /// The camera of a request: the paper rig's intrinsics at its size,
    /// on its orbit, looking at [`Viewer::target`] with z up.
    pub fn camera(&self, req: &FrameRequest) -> Camera {
        let intrinsics = paper_rig(req.width, req.height)[0].intrinsics;
        Camera::look_at(
            intrinsics,
            req.orbit.eye(self.target),
            self.target,
            DVec3::Z,
        )
    }

    /// One value per screw of the model: the first configuration's, with
    /// each reported joint's screw set from `values` (one per joint).
    pub fn screw_values(&self, values: &[f64]) -> Result<Vec<f64>> {
        if values.len() != self.report.joints.len() {
            return Err(ViewError::Request(format!(
                "{} joint value(s) given for {} joint(s)",
                values.len(),
                self.report.joints.len()
            )));
        }
        let mut out = Pose::Config(0).values(&self.model)?;
        for (j, v) in self.report.joints.iter().zip(values) {
            out[j.screw] = *v;
        }
        Ok(out)
    }

    /// Renders a request over white, as training renders.
    pub fn frame(&self, req: &FrameRequest) -> Result<RenderedFrame> {
        let start = Instant::now();
        let values = self.screw_values(&req.values)?;
        let view = render_view(
            &self.model,
            Pose::Values(&values),
            Selection::Whole,
            &self.camera(req),
            WHITE,
        )?;
        let mut img = view.rgb_image()?;
        if req.parts {
            for (px, &label) in img.pixels_mut().zip(&view.segmentation) {
                if label != BACKGROUND_LABEL {
                    *px = tint(*px, part_colour(label));
                }
            }
        }
        let render_ms = start.elapsed().as_secs_f64() * 1e3;
        let mut png = std::io::Cursor::new(Vec::new());
        img.write_to(&mut png, image::ImageFormat::Png)
            .map_err(|e| ViewError::Encode(e.to_string()))?;
        Ok(RenderedFrame {
            png: png.into_inner(),
            render_ms,
        })
    }

    /// The run as the page needs it: the joints (kind, axis, origin,
    /// limits, values per configuration, flags, part colour), in the scene
    /// frame and, for a capture, in the capture's frame and units; the
    /// configurations; and the starting request.
    pub fn run_json(&self) -> serde_json::Value {
        let r = &self.report;
        let joint = |i: usize, j: &screwsplat_run::JointReport| {
            let kind = match j.kind {
                JointKind::Revolute => "revolute",
                JointKind::Prismatic => "prismatic",
            };
            serde_json::json!({
                "index": i,
                "type": kind,
                "axis": j.axis,
                "origin": j.origin,
                "limits": j.limits,
                "values": j.angles,
                "confidence": j.confidence,
                "gaussians": j.gaussians,
                "weak": j.weak,
                "fold_cost": j.fold_cost,
                "colour": hex(part_colour((j.screw + 1) as u16)),
            })
        };
        let d = &self.defaults;
        serde_json::json!({
            "dataset": r.dataset,
            "configurations": r.configurations,
            "joints": r.joints.iter().enumerate().map(|(i, j)| joint(i, j)).collect::<Vec<_>>(),
            "capture_joints": r.capture_joints.iter().enumerate().map(|(i, j)| joint(i, j)).collect::<Vec<_>>(),
            "capture_scale": r.capture.map(|c| c.length_from(1.0)),
            "base_colour": hex(part_colour(0)),
            "gaussians": self.model.gaussians.len(),
            "defaults": {
                "values": d.values,
                "az": d.orbit.azimuth_deg,
                "el": d.orbit.elevation_deg,
                "d": d.orbit.distance,
                "w": d.width,
                "h": d.height,
            },
            "limits": { "max_distance": MAX_DISTANCE, "min_size": MIN_SIZE, "max_width": MAX_WIDTH, "max_height": MAX_HEIGHT },
        })
    }
}

fn hex(c: [u8; 3]) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

fn tint(px: Rgb<u8>, c: [u8; 3]) -> Rgb<u8> {
    Rgb(std::array::from_fn(|k| {
        ((1.0 - PART_TINT) * px.0[k] as f32 + PART_TINT * c[k] as f32).round() as u8
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn defaults() -> FrameRequest {
        FrameRequest {
            values: vec![0.1, 0.2],
            orbit: Orbit {
                azimuth_deg: 10.0,
                elevation_deg: 20.0,
                distance: 1.0,
            },
            width: 320,
            height: 240,
            parts: false,
        }
    }

    fn q(pairs: &[(&str, &str)]) -> Vec<(String, String)> {
        pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect()
    }

    #[test]
    fn an_empty_query_is_the_defaults_and_each_parameter_overrides_one_field() {
        let d = defaults();
        assert_eq!(FrameRequest::from_query(&[], 2, &d).unwrap(), d);
        let r = FrameRequest::from_query(
            &q(&[
                ("v", "-0.5,1e-1"),
                ("az", "-370"),
                ("el", "-90"),
                ("d", "2.5"),
                ("w", "16"),
                ("h", "1440"),
                ("parts", "1"),
            ]),
            2,
            &d,
        )
        .unwrap();
        assert_eq!(r.values, vec![-0.5, 0.1]);
        assert_eq!(
            (r.orbit.azimuth_deg, r.orbit.elevation_deg, r.orbit.distance),
            (-370.0, -90.0, 2.5)
        );
        assert_eq!((r.width, r.height, r.parts), (16, 1440, true));
        let none = FrameRequest::from_query(&q(&[("v", "")]), 0, &d).unwrap();
        assert!(none.values.is_empty());
    }

    #[test]
    fn a_bad_parameter_is_named_in_the_error() {
        let d = defaults();
        for (pairs, says) in [
            (vec![("v", "1")], "1 value(s) but the run has 2"),
            (vec![("v", "1,inf")], "v=\"inf\" is not a finite number"),
            (vec![("v", "1,,2")], "v=\"\""),
            (vec![("az", "NaN")], "az="),
            (vec![("el", "90.5")], "[-90, 90]"),
            (vec![("d", "-1")], "d="),
            (vec![("d", "0")], "above 0"),
            (vec![("d", "1000")], "d="),
            (vec![("w", "15")], "from 16 to 1920"),
            (vec![("h", "1441")], "from 16 to 1440"),
            (vec![("w", "2.5")], "whole number"),
            (vec![("parts", "2")], "0 or 1"),
            (vec![("frame", "1")], "unknown frame parameter \"frame\""),
        ] {
            let e = FrameRequest::from_query(&q(&pairs), 2, &d)
                .unwrap_err()
                .to_string();
            assert!(e.contains(says), "{pairs:?}: {e}");
        }
    }

    #[test]
    fn an_orbit_through_a_point_puts_the_camera_back_there() {
        let target = DVec3::new(0.1, -0.2, 0.05);
        for eye in [
            DVec3::new(1.0, 0.5, 0.7),
            DVec3::new(-0.3, -1.2, -0.4),
            DVec3::new(0.0, 2.0, 0.1),
        ] {
            let o = Orbit::through(eye, target);
            assert!((o.eye(target) - eye).length() < 1e-12, "{eye} {o:?}");
        }
        // At a pole the camera stays just off it, so that z stays a valid up.
        let top = Orbit {
            azimuth_deg: 0.0,
            elevation_deg: 90.0,
            distance: 1.0,
        }
        .eye(DVec3::ZERO);
        assert!(top.x > 1e-3 && top.z < 1.0);
    }
}
