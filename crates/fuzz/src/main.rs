//! `screwsplat-fuzz`: runs a mutation campaign on every reader and prints
//! the reliability table (Markdown), saving each failing input.

use anyhow::{Result, bail};
use clap::Parser;
use screwsplat_fuzz::{run, targets};
use std::path::PathBuf;

/// Mutation fuzzing of every file reader.
#[derive(Parser)]
#[command(version)]
struct Args {
    /// Inputs per reader (the seeds count among them).
    #[arg(long, default_value_t = 10_000, value_parser = clap::value_parser!(u64).range(1..))]
    cases: u64,
    /// Seed of the mutations.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Only the readers whose name contains this.
    #[arg(long)]
    only: Option<String>,
    /// Folder where each failing input is saved.
    #[arg(long, default_value = "fuzz-failures")]
    save: PathBuf,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let mut chosen = targets::all()?;
    if let Some(only) = &args.only {
        chosen.retain(|t| t.name().contains(only.as_str()));
        if chosen.is_empty() {
            bail!("no reader's name contains {only:?}");
        }
    }
    println!(
        "| reader | seeds | inputs | accepted | refused | panics or bad values accepted | seconds |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|");
    let mut failed = 0;
    for target in &chosen {
        let tally = run(target.as_ref(), args.cases, args.seed);
        println!(
            "| {} | {} | {} | {} | {} | {} | {:.1} |",
            target.name(),
            target.seeds().len(),
            tally.cases,
            tally.accepted,
            tally.refused,
            tally.failures.len(),
            tally.seconds
        );
        for f in &tally.failures {
            std::fs::create_dir_all(&args.save)?;
            let name: String = target
                .name()
                .chars()
                .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
                .collect();
            let path = args.save.join(format!("{name}-{}.bin", f.case));
            std::fs::write(&path, &f.input)?;
            eprintln!(
                "{}: case {}: {} (input in {})",
                target.name(),
                f.case,
                f.message,
                path.display()
            );
        }
        failed += tally.failures.len();
    }
    if failed > 0 {
        bail!("{failed} inputs made a reader panic or accept a bad value");
    }
    Ok(())
}
