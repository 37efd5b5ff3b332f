//! `view`: a run in the browser, served by our own renderer.

use anyhow::{Context, Result};
use screwsplat_view::{Server, Viewer};
use std::net::{IpAddr, SocketAddr};
use std::path::PathBuf;
use std::sync::Arc;

/// Arguments of `view`.
#[derive(clap::Args)]
pub struct ViewArgs {
    /// Run folder of a fit.
    pub run: PathBuf,
    /// Port to listen on (0 picks a free one).
    #[arg(long, default_value_t = 8080)]
    pub port: u16,
    /// Address to listen on. The default serves this machine only; another
    /// address lets anyone who can reach it see the run.
    #[arg(long, default_value = "127.0.0.1")]
    pub host: IpAddr,
}

/// Runs `view` until interrupted.
pub fn view(a: &ViewArgs) -> Result<()> {
    let viewer =
        Viewer::open(&a.run).with_context(|| format!("cannot view {}", a.run.display()))?;
    let server = Server::bind(SocketAddr::new(a.host, a.port))?;
    if !a.host.is_loopback() {
        eprintln!(
            "warning: --host {} serves the run beyond this machine",
            a.host
        );
    }
    println!(
        "viewing {} ({} joint(s)) at {}  (Ctrl-C stops)",
        a.run.display(),
        viewer.report().joints.len(),
        server.url()?
    );
    Ok(server.serve(Arc::new(viewer))?)
}
