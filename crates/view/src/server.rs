//! The HTTP server: accepts connections and answers each on its own
//! thread, so that the page's frame request never waits behind a slow
//! client.

use crate::frame::{FrameRequest, Viewer};
use crate::http::{read_request, respond};
use crate::{Result, ViewError};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::Arc;
use std::time::Duration;

/// The page, whole: its script and style are inline, so it needs no
/// network beyond this server.
const PAGE: &str = include_str!("page.html");

/// How long a connection may take to send its request or read its answer.
const IO_TIMEOUT: Duration = Duration::from_secs(30);

/// A bound viewer server.
pub struct Server {
    listener: TcpListener,
}

impl Server {
    /// Binds `addr` (port 0 picks a free port).
    pub fn bind(addr: SocketAddr) -> Result<Self> {
        let listener = TcpListener::bind(addr).map_err(|source| ViewError::Io {
            action: format!("cannot listen on {addr}"),
            source,
        })?;
        Ok(Self { listener })
    }

    /// The address bound, with the port actually chosen.
    pub fn local_addr(&self) -> Result<SocketAddr> {
        self.listener.local_addr().map_err(|source| ViewError::Io {
            action: "cannot read the bound address".into(),
            source,
        })
    }

    /// The page's address.
    pub fn url(&self) -> Result<String> {
        Ok(format!("http://{}/", self.local_addr()?))
    }

    /// Answers requests until the process ends.
    pub fn serve(self, viewer: Arc<Viewer>) -> Result<()> {
        for stream in self.listener.incoming() {
            // A connection that fails before it is accepted concerns only
            // that client.
            let Ok(stream) = stream else { continue };
            let viewer = Arc::clone(&viewer);
            std::thread::spawn(move || handle(stream, &viewer));
        }
        Ok(())
    }
}

fn handle(stream: TcpStream, viewer: &Viewer) {
    let _ = stream.set_read_timeout(Some(IO_TIMEOUT));
    let _ = stream.set_write_timeout(Some(IO_TIMEOUT));
    // A client that hangs up early needs no answer.
    let _ = answer(&stream, viewer);
}

fn answer(mut stream: &TcpStream, viewer: &Viewer) -> std::io::Result<()> {
    let text = "text/plain; charset=utf-8";
    let req = match read_request(stream) {
        Ok(r) => r,
        Err(e) => return respond(stream, e.status, text, &[], e.message.as_bytes(), false),
    };
    let head_only = req.method == "HEAD";
    if req.method != "GET" && !head_only {
        let msg = format!("method {} is not served; use GET", req.method);
        return respond(
            &mut stream,
            405,
            text,
            &[("Allow", "GET, HEAD".into())],
            msg.as_bytes(),
            false,
        );
    }
    match req.path.as_str() {
        "/" | "/index.html" => respond(
            stream,
            200,
            "text/html; charset=utf-8",
            &[],
            PAGE.as_bytes(),
            head_only,
        ),
        "/api/run" => {
            let body = serde_json::to_vec(&viewer.run_json()).unwrap_or_default();
            respond(stream, 200, "application/json", &[], &body, head_only)
        }
        "/frame.png" => {
            let joints = viewer.report().joints.len();
            let frame = FrameRequest::from_query(&req.query, joints, viewer.defaults())
                .and_then(|r| viewer.frame(&r));
            match frame {
                Ok(f) => respond(
                    stream,
                    200,
                    "image/png",
                    &[("X-Render-Ms", format!("{:.1}", f.render_ms))],
                    &f.png,
                    head_only,
                ),
                Err(e @ ViewError::Request(_)) => {
                    respond(stream, 400, text, &[], e.to_string().as_bytes(), head_only)
                }
                Err(e) => respond(stream, 500, text, &[], e.to_string().as_bytes(), head_only),
            }
        }
        other => {
            let msg = format!("no page at {other}; the viewer serves /, /api/run and /frame.png");
            respond(stream, 404, text, &[], msg.as_bytes(), head_only)
        }
    }
}
