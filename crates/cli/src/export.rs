//! `export` and `summary`: a fitted model as URDF, 3DGS PLY and pictures.

use crate::run_files::load_model_at;
use anyhow::{Context, Result, bail};
use screwsplat_data::read_dataset;
use screwsplat_export::{
    SummaryOptions, UrdfOptions, part_meshes, write_model_ply, write_part_plys, write_summary,
    write_urdf,
};
use screwsplat_run::{MeshOptions, RunPaths, Selection, read_report};
use std::path::{Path, PathBuf};

/// Arguments of `export`.
#[derive(clap::Args)]
pub struct ExportArgs {
    /// Run folder of a fit.
    pub run: PathBuf,
    /// Write a URDF with one link per recovered joint and part meshes into this folder.
    #[arg(long, required_unless_present_any = ["ply", "meshes"])]
    pub urdf: Option<PathBuf>,
    /// Write the Gaussians as a 3DGS PLY file.
    #[arg(long)]
    pub ply: Option<PathBuf>,
    /// Write meshes (TSDF of depth renders) of the whole object and of each
    /// part, as PLY and OBJ, into this folder.
    #[arg(long)]
    pub meshes: Option<PathBuf>,
    /// With --ply: one file per part beside it (`<stem>_part<p>.ply`).
    #[arg(long)]
    pub per_part: bool,
    /// Pose of the PLY and meshes: the model's angles in this training configuration
    /// (default: all joints at 0, the model's reference pose).
    #[arg(long)]
    pub config: Option<usize>,
    /// Depth resolution for the part meshes.
    #[arg(long, default_value_t = 320, value_parser = crate::args::side)]
    pub mesh_width: u32,
    /// Depth height for the part meshes.
    #[arg(long, default_value_t = 240, value_parser = crate::args::side)]
    pub mesh_height: u32,
    /// With --urdf: most triangles of each link's visual mesh (simplified
    /// by vertex clustering; collision shapes are convex hulls).
    #[arg(long, default_value_t = screwsplat_export::urdf::DEFAULT_MAX_TRIANGLES as u64,
          value_parser = clap::value_parser!(u64).range(4..=100_000_000))]
    pub max_triangles: u64,
    /// With --urdf: mass per cubic unit of the URDF's lengths for the
    /// inertials (500: kg per cubic metre where the units are metres).
    #[arg(long, default_value_t = screwsplat_export::urdf::DEFAULT_DENSITY, value_parser = positive_density)]
    pub density: f64,
}

fn positive_density(s: &str) -> std::result::Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("{s} is not a positive density")),
    }
}

/// Runs `export`.
pub fn export(a: &ExportArgs) -> Result<()> {
    let model = load_model_at(&a.run)?;
    let facts = read_report(&RunPaths::new(&a.run).report)?;
    if let Some(dir) = &a.urdf {
        let meshes = part_meshes(
            &model,
            &MeshOptions {
                width: a.mesh_width,
                height: a.mesh_height,
            },
        )?;
        let name = a
            .run
            .file_name()
            .map(|n| n.to_string_lossy().replace(['.', ' '], "_"))
            .filter(|n| !n.is_empty())
            .unwrap_or_else(|| "object".into());
        let out = write_urdf(
            dir,
            &model,
            &facts.joints,
            &meshes,
            &UrdfOptions {
                name,
                capture: facts.capture,
                max_triangles: a.max_triangles as usize,
                density: a.density,
                ..UrdfOptions::default()
            },
        )?;
        println!(
            "wrote {} ({} link(s), {} joint(s), {} mesh file(s))",
            out.urdf.display(),
            out.links,
            out.joints,
            out.meshes.len()
        );
        for n in &out.notes {
            println!("note: {n}");
        }
    }
    let values: Vec<f64> = match a.config {
        None => vec![0.0; model.screws.len()],
        Some(k) => {
            if k >= model.n_configs() {
                bail!(
                    "--config {k} does not exist: the model has {} configurations",
                    model.n_configs()
                );
            }
            (0..model.screws.len())
                .map(|j| model.angles.angle(k, j))
                .collect()
        }
    };
    if let Some(dir) = &a.meshes {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let meshes = screwsplat_run::mesh_parts(
            &model,
            &values,
            &MeshOptions {
                width: a.mesh_width,
                height: a.mesh_height,
            },
        )?;
        for m in &meshes {
            let mut mesh = m.mesh.clone();
            if let Some(c) = &facts.capture {
                for v in &mut mesh.vertices {
                    let p = screwsplat_math::glam::DVec3::from_array(v.map(f64::from));
                    *v = c.point_from(p).as_vec3().to_array();
                }
            }
            let stem = match m.selection {
                Selection::Whole => "whole".to_string(),
                Selection::Part(0) => "base".to_string(),
                Selection::Part(p) => format!("part{p}"),
            };
            let ply = dir.join(format!("{stem}.ply"));
            mesh.write_ply(&ply)
                .with_context(|| format!("cannot write {}", ply.display()))?;
            let obj = dir.join(format!("{stem}.obj"));
            mesh.write_obj(&obj)
                .with_context(|| format!("cannot write {}", obj.display()))?;
            println!(
                "wrote {} and {} ({} triangles)",
                ply.display(),
                obj.display(),
                m.mesh.triangles.len()
            );
        }
    }
    if let Some(ply) = &a.ply {
        if a.per_part {
            let dir = ply.parent().filter(|d| !d.as_os_str().is_empty());
            let dir = dir.map_or_else(|| PathBuf::from("."), Path::to_path_buf);
            let stem = ply
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "gaussians".into());
            for f in write_part_plys(&dir, &stem, &model, &values, facts.capture.as_ref())? {
                println!(
                    "wrote {} (part {}, {} Gaussians)",
                    f.path.display(),
                    f.part,
                    f.gaussians
                );
            }
        } else {
            let n = write_model_ply(
                ply,
                &model,
                &values,
                Selection::Whole,
                facts.capture.as_ref(),
            )?;
            println!("wrote {} ({n} Gaussians)", ply.display());
        }
    }
    Ok(())
}

/// Arguments of `summary`.
#[derive(clap::Args)]
pub struct SummaryArgs {
    /// Run folder of a fit.
    pub run: PathBuf,
    /// The fitted dataset, for the input images (default: the one report.json names).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// Output image (default RUN/summary.png).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Writes the summary sheet of a run.
pub fn write_run_summary(
    run: &Path,
    dataset: Option<&screwsplat_data::Dataset>,
    out: &Path,
) -> Result<()> {
    let model = load_model_at(run)?;
    let facts = read_report(&RunPaths::new(run).report)?;
    let title = format!(
        "{}: {} joint(s)",
        run.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default(),
        facts.joints.len()
    );
    write_summary(
        out,
        &model,
        &facts.joints,
        dataset,
        Some(run),
        &SummaryOptions {
            title,
            ..SummaryOptions::default()
        },
    )?;
    Ok(())
}

/// Runs `summary`.
pub fn summary(a: &SummaryArgs) -> Result<()> {
    let ds_path = match &a.dataset {
        Some(p) => Some(p.clone()),
        None => {
            let text = std::fs::read_to_string(RunPaths::new(&a.run).report).ok();
            text.and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
                .and_then(|v| v["dataset"].as_str().map(PathBuf::from))
                .filter(|p| p.is_dir())
        }
    };
    let ds = match &ds_path {
        Some(p) => Some(read_dataset(p)?),
        None => None,
    };
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| RunPaths::new(&a.run).summary);
    write_run_summary(&a.run, ds.as_ref(), &out)?;
    println!("wrote {}", out.display());
    Ok(())
}
