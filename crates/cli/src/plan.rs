//! `screwsplat plan`: a gripper trajectory that moves one recovered joint.

use crate::run_files::{render_rgb, write_file};
use anyhow::{Context, Result, bail};
use screwsplat_manip::{Panda, TrajectoryOptions, affordance, trajectory};
use screwsplat_math::glam::{DMat3, DVec3};
use screwsplat_math::{CaptureFrame, JointKind, Rigid, Screw, paper_rig};
use screwsplat_run::{JointReport, load_run};
use screwsplat_viz::Canvas;
use std::path::PathBuf;

/// Arguments of `plan`.
#[derive(clap::Args)]
pub struct PlanArgs {
    /// Run folder of a fit (model.ssm and report.json).
    pub run: PathBuf,
    /// Joint to move: its index in report.json.
    #[arg(long)]
    pub joint: usize,
    /// Start value, in report.json's units: radians, or for a slide the
    /// units of `capture_joints` for a capture's run (COLMAP) and of
    /// `joints` otherwise.
    #[arg(long, allow_hyphen_values = true)]
    pub from: f64,
    /// Goal value (same units).
    #[arg(long, allow_hyphen_values = true)]
    pub to: f64,
    /// Robot base in the planning frame, metres: `x,y,z[,yaw_degrees]`.
    /// The planning frame is the capture's for a capture's run (its axes and
    /// origin) and the scene's otherwise, scaled by --metres-per-unit.
    #[arg(long, default_value = "-0.6,0,-0.2,0", allow_hyphen_values = true)]
    pub base_pose: String,
    /// Metres per unit of that frame. Our synthetic scenes are in metres;
    /// a COLMAP capture's units are whatever its reconstruction chose, so
    /// give its scale (from a known length) for the robot to reach right.
    #[arg(long, default_value_t = 1.0)]
    pub metres_per_unit: f64,
    /// Waypoints, both ends included.
    #[arg(long, default_value_t = 20, value_parser = crate::args::count(2, 100_000))]
    pub waypoints: usize,
    /// Approach offset before the start, in joint units (default 0.1 rad or 0.03 m).
    #[arg(long)]
    pub approach: Option<f64>,
    /// Rig camera (0-47) for the picture of the path.
    #[arg(long, default_value_t = 3)]
    pub camera: usize,
    /// Output JSON file; the picture goes beside it as `<stem>.png`.
    #[arg(long)]
    pub out: PathBuf,
    /// Plan even where --from or --to lies outside the joint's recovered
    /// limits (the range seen in training, beyond which the model is a guess).
    #[arg(long)]
    pub allow_outside_limits: bool,
}

/// Parses `x,y,z[,yaw_degrees]` into a base pose.
pub fn parse_base_pose(s: &str) -> Result<Rigid> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--base-pose '{s}' is not x,y,z[,yaw_degrees]"))?;
    if !(3..=4).contains(&v.len()) || v.iter().any(|x| !x.is_finite()) {
        bail!("--base-pose '{s}' needs 3 or 4 finite numbers: x,y,z[,yaw_degrees]");
    }
    let yaw = v.get(3).copied().unwrap_or(0.0).to_radians();
    Ok(Rigid::new(
        DMat3::from_rotation_z(yaw),
        DVec3::new(v[0], v[1], v[2]),
    ))
}

/// The frame plans are made in: the capture's (for a capture's run) or the
/// scene's, in metres.
struct PlanFrame {
    capture: Option<CaptureFrame>,
    metres: f64,
}

impl PlanFrame {
    fn point(&self, scene: DVec3) -> DVec3 {
        self.metres * self.capture.map_or(scene, |c| c.point_from(scene))
    }

    fn scene_point(&self, p: DVec3) -> DVec3 {
        let p = p / self.metres;
        self.capture.map_or(p, |c| c.point_into(p))
    }

    /// A value in report units (capture units for a capture's slide) in
    /// the planning frame.
    fn value(&self, kind: JointKind, v: f64) -> f64 {
        match kind {
            JointKind::Revolute => v,
            JointKind::Prismatic => self.metres * v,
        }
    }

    /// A value in report units as the model's scene value.
    fn scene_value(&self, kind: JointKind, v: f64) -> f64 {
        match (kind, &self.capture) {
            (JointKind::Prismatic, Some(c)) => v / c.length_from(1.0),
            _ => v,
        }
    }

    fn screw(&self, scene: &Screw, joint: &JointReport) -> Screw {
        let axis = DVec3::from_array(joint.axis);
        let dir = self.capture.map_or(axis, |c| c.direction_from(axis));
        match scene.kind {
            JointKind::Revolute => {
                Screw::revolute(dir, self.point(DVec3::from_array(joint.origin)))
            }
            JointKind::Prismatic => Screw::prismatic(dir),
        }
    }
}

/// Runs `plan`.
pub fn plan(a: &PlanArgs) -> Result<()> {
    crate::run_files::check_out(&a.out)?;
    let (model, report) = load_run(&a.run)?;
    let Some(joint) = report.joints.get(a.joint) else {
        bail!(
            "joint {} does not exist: {} has {} recovered joint(s)",
            a.joint,
            screwsplat_run::RunPaths::new(&a.run).report.display(),
            report.joints.len()
        );
    };
    if !a.from.is_finite() || !a.to.is_finite() {
        bail!("--from and --to must be finite numbers");
    }
    let png_path = a.out.with_extension("png");
    if png_path == a.out {
        bail!(
            "--out {} is the JSON file and the picture would overwrite it: give a .json name",
            a.out.display()
        );
    }
    if !(a.metres_per_unit.is_finite() && a.metres_per_unit > 0.0) {
        bail!(
            "--metres-per-unit {} must be a positive number",
            a.metres_per_unit
        );
    }
    let frame = PlanFrame {
        capture: report.capture,
        metres: a.metres_per_unit,
    };
    let shown = match &report.capture {
        Some(c) => joint.in_capture(c),
        None => joint.clone(),
    };
    let [lo, hi] = shown.limits;
    for (flag, v) in [("--from", a.from), ("--to", a.to)] {
        if !(lo..=hi).contains(&v) && !a.allow_outside_limits {
            bail!(
                "{flag} {v} lies outside joint {}'s recovered limits [{lo:.4}, {hi:.4}]; \
                 pass --allow-outside-limits to plan there anyway",
                a.joint
            );
        }
    }
    let j = joint.screw;
    let screw = frame.screw(&model.screws.screw(j), joint);
    // The part's Gaussians, at the model's reference pose (all values 0).
    let points: Vec<DVec3> = (0..model.gaussians.len())
        .filter(|&i| model.dominant_part(i) == j + 1)
        .map(|i| frame.point(DVec3::from_array(model.gaussians.means[i].map(f64::from))))
        .collect();
    let (from, to) = (
        frame.value(joint.kind, a.from),
        frame.value(joint.kind, a.to),
    );
    let base = parse_base_pose(&a.base_pose)?;
    let robot = Panda::new(base);
    let aff = affordance(&points, &screw, base.translation)
        .with_context(|| format!("joint {}: no affordance point", a.joint))?;
    let opts = TrajectoryOptions {
        waypoints: a.waypoints,
        approach_offset: a.approach,
        ..TrajectoryOptions::default()
    };
    let traj = trajectory::plan(&robot, &screw, aff.point, from, to, &opts).with_context(|| {
        format!(
            "joint {} cannot be moved by the robot at {}",
            a.joint, a.base_pose
        )
    })?;
    let json = serde_json::json!({
        "joint": a.joint,
        "type": joint.kind,
        "from": a.from,
        "to": a.to,
        "frame": if report.capture.is_some() { "capture" } else { "scene" },
        "metres_per_unit": a.metres_per_unit,
        "affordance": aff.point.to_array(),
        "base_pose": base.to_rows(),
        "max_joint_step": traj.max_joint_step(),
        "waypoints": traj.waypoints,
    });
    let bytes = serde_json::to_vec_pretty(&json)?;
    write_file(&a.out, &bytes)?;

    // The path over a render at the start value.
    let rig = paper_rig(320, 240);
    let Some(cam) = rig.get(a.camera) else {
        bail!("--camera {} is not a rig camera (0-47)", a.camera);
    };
    let mut values = vec![0.0; model.screws.len()];
    values[j] = frame.scene_value(joint.kind, a.from);
    let rgb = render_rgb(&model, &values, cam)?;
    let (w, h) = (cam.intrinsics.width, cam.intrinsics.height);
    let mut canvas = Canvas::new(w, h, [255, 255, 255, 255]);
    for (p, px) in rgb.chunks_exact(3).enumerate() {
        let c = [
            (px[0].clamp(0.0, 1.0) * 255.0).round() as u8,
            (px[1].clamp(0.0, 1.0) * 255.0).round() as u8,
            (px[2].clamp(0.0, 1.0) * 255.0).round() as u8,
            255,
        ];
        canvas.blend((p as u32 % w) as i64, (p as u32 / w) as i64, c);
    }
    let pts: Vec<Option<(f64, f64)>> = traj
        .waypoints
        .iter()
        .map(|wp| {
            cam.project(frame.scene_point(DVec3::from_array(wp.tip)))
                .map(|(uv, _)| (uv.x, uv.y))
        })
        .collect();
    let colour = match screw.kind {
        JointKind::Revolute => [220, 30, 30, 255],
        JointKind::Prismatic => [30, 60, 220, 255],
    };
    for pair in pts.windows(2) {
        if let (Some(p), Some(q)) = (pair[0], pair[1]) {
            canvas.line(p.0, p.1, q.0, q.1, 2, colour);
        }
    }
    if let Some((x, y)) = cam
        .project(frame.scene_point(aff.point))
        .map(|(uv, _)| (uv.x, uv.y))
    {
        canvas.fill_rect(x as i64 - 3, y as i64 - 3, 7, 7, [20, 160, 40, 255]);
    }
    canvas.text(
        4,
        4,
        &format!("joint {} {} -> {}", a.joint, a.from, a.to),
        1,
        [0, 0, 0, 255],
    );
    let mut png = Vec::new();
    canvas
        .image
        .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .context("cannot encode the picture")?;
    write_file(&png_path, &png)?;
    println!(
        "planned {} waypoints for joint {} ({}) from {} to {}; largest robot joint step {:.3} rad",
        traj.waypoints.len(),
        a.joint,
        joint.kind,
        a.from,
        a.to,
        traj.max_joint_step()
    );
    println!(
        "affordance point [{:.4} {:.4} {:.4}]; wrote {} and {}",
        aff.point.x,
        aff.point.y,
        aff.point.z,
        a.out.display(),
        png_path.display()
    );
    Ok(())
}
