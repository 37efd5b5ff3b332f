//! A hand-built run for the viewer's tests: a box with a lid hinged along
//! its back edge, closed in the first configuration and open in the second.

#![allow(dead_code)]

use glam::DVec3;
use screwsplat_math::Screw;
use screwsplat_model::{JointAngles, Model, PartGaussians, ScrewPrimitive, Screws};
use screwsplat_run::RunReport;
use screwsplat_view::Viewer;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};

/// The lid's angle in the second configuration.
pub const OPEN: f64 = 1.1;

const SH_C0: f32 = 0.282_094_8;

fn sh(rgb: [f32; 3]) -> [f32; 3] {
    rgb.map(|c| (c - 0.5) / SH_C0)
}

/// The model and its report.
pub fn lid_run() -> (Model, RunReport) {
    let mut g = PartGaussians::empty(1, 2);
    let (scale, opacity) = ([-4.3f32; 3], 4.0);
    let q = [1.0, 0.0, 0.0, 0.0];
    for ix in 0..15 {
        for iy in 0..10 {
            for iz in 0..5 {
                let p = [
                    -0.14 + 0.02 * ix as f32,
                    -0.09 + 0.02 * iy as f32,
                    -0.1 + 0.02 * iz as f32,
                ];
                g.push(p, q, scale, opacity, &sh([0.3, 0.45, 0.7]), &[6.0, -6.0]);
            }
            let p = [-0.14 + 0.02 * ix as f32, -0.09 + 0.02 * iy as f32, 0.005];
            g.push(p, q, scale, opacity, &sh([0.85, 0.2, 0.15]), &[-6.0, 6.0]);
        }
    }
    let hinge = Screw::revolute(-DVec3::X, DVec3::new(0.0, 0.1, 0.0));
    let screws = Screws {
        items: vec![ScrewPrimitive::new(hinge, 0.95)],
    };
    let mut angles = JointAngles::new(2, &screws.kinds());
    angles.set_angle(1, 0, OPEN);
    let model = Model {
        gaussians: g,
        screws,
        angles,
        sh_degree: 0,
        min_confidence: screwsplat_model::ACTIVE_CONFIDENCE,
    };
    let mut report: RunReport = serde_json::from_value(serde_json::json!({
        "joints": [],
        "configurations": ["closed", "open"],
        "dataset": "hand-built lid"
    }))
    .unwrap();
    report.joints = screwsplat_run::joints(&model, model.min_confidence);
    assert_eq!(report.joints.len(), 1);
    (model, report)
}

/// A viewer of [`lid_run`].
pub fn lid_viewer() -> Viewer {
    let (model, report) = lid_run();
    Viewer::new(model, report).unwrap()
}

/// One HTTP exchange: the status, the headers (lower-case names) and the body.
pub fn http(addr: SocketAddr, request: &str) -> (u16, Vec<(String, String)>, Vec<u8>) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.write_all(request.as_bytes()).unwrap();
    let mut bytes = Vec::new();
    s.read_to_end(&mut bytes).unwrap();
    let split = bytes
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .expect("a response head");
    let head = String::from_utf8(bytes[..split].to_vec()).unwrap();
    let mut lines = head.split("\r\n");
    let status = lines
        .next()
        .unwrap()
        .split(' ')
        .nth(1)
        .unwrap()
        .parse()
        .unwrap();
    let headers = lines
        .filter_map(|l| l.split_once(": "))
        .map(|(k, v)| (k.to_ascii_lowercase(), v.to_string()))
        .collect();
    (status, headers, bytes[split + 4..].to_vec())
}

/// `GET path`.
pub fn get(addr: SocketAddr, path: &str) -> (u16, Vec<(String, String)>, Vec<u8>) {
    http(
        addr,
        &format!("GET {path} HTTP/1.1\r\nHost: localhost\r\n\r\n"),
    )
}

/// Header `name` of a response.
pub fn header<'a>(headers: &'a [(String, String)], name: &str) -> Option<&'a str> {
    headers
        .iter()
        .find(|(k, _)| k == name)
        .map(|(_, v)| v.as_str())
}
