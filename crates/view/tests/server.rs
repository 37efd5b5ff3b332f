//! The server answered over real sockets.

mod common;

use common::{OPEN, get, header, http, lid_viewer};
use screwsplat_view::Server;
use std::sync::Arc;

fn start() -> std::net::SocketAddr {
    let server = Server::bind("127.0.0.1:0".parse().unwrap()).unwrap();
    let addr = server.local_addr().unwrap();
    assert!(addr.ip().is_loopback() && addr.port() != 0);
    let viewer = Arc::new(lid_viewer());
    std::thread::spawn(move || server.serve(viewer));
    addr
}

#[test]
fn the_page_is_self_contained() {
    let addr = start();
    let (status, headers, body) = get(addr, "/");
    assert_eq!(status, 200);
    assert_eq!(
        header(&headers, "content-type"),
        Some("text/html; charset=utf-8")
    );
    let page = String::from_utf8(body).unwrap();
    assert!(page.contains("<input type=\"checkbox\" id=\"parts\">"));
    // Nothing is fetched from anywhere but this server: no absolute URLs
    // in src or href attributes, no imports.
    for needle in [
        "src=\"http",
        "href=\"http",
        "src='http",
        "@import",
        "//cdn",
        "https://",
    ] {
        assert!(!page.contains(needle), "the page refers to {needle}");
    }
}

#[test]
fn the_run_lists_its_joints_with_limits_and_configurations() {
    let addr = start();
    let (status, _, body) = get(addr, "/api/run");
    assert_eq!(status, 200);
    let run: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(run["configurations"], serde_json::json!(["closed", "open"]));
    let j = &run["joints"][0];
    assert_eq!(j["type"], "revolute");
    let limits: Vec<f64> = serde_json::from_value(j["limits"].clone()).unwrap();
    assert!(
        limits[0].abs() < 1e-6 && (limits[1] - OPEN).abs() < 1e-6,
        "{limits:?}"
    );
    assert_eq!(run["defaults"]["values"][0].as_f64().unwrap(), limits[0]);
    assert_eq!(run["joints"].as_array().unwrap().len(), 1);
}

#[test]
fn a_frame_is_the_renderers_image_at_the_asked_values() {
    let addr = start();
    let viewer = lid_viewer();
    for (query, open) in [("v=0&w=96&h=72", 0.0), ("v=0.8&w=96&h=72&parts=1", 0.8)] {
        let (status, headers, body) = get(addr, &format!("/frame.png?{query}"));
        assert_eq!(status, 200, "{}", String::from_utf8_lossy(&body));
        assert_eq!(header(&headers, "content-type"), Some("image/png"));
        let ms: f64 = header(&headers, "x-render-ms").unwrap().parse().unwrap();
        assert!(ms >= 0.0);
        let mut req = viewer.defaults().clone();
        req.values = vec![open];
        req.width = 96;
        req.height = 72;
        req.parts = query.contains("parts=1");
        let expected = image::load_from_memory(&viewer.frame(&req).unwrap().png).unwrap();
        let got = image::load_from_memory(&body).unwrap();
        assert_eq!(got.to_rgb8(), expected.to_rgb8(), "{query}");
    }
    // HEAD: the same head, no body.
    let (status, headers, body) = http(
        addr,
        "HEAD /frame.png?w=32&h=24 HTTP/1.1\r\nHost: x\r\n\r\n",
    );
    assert_eq!(status, 200);
    assert!(body.is_empty());
    assert!(
        header(&headers, "content-length")
            .unwrap()
            .parse::<usize>()
            .unwrap()
            > 0
    );
}

#[test]
fn bad_requests_get_a_status_and_a_message_saying_what_is_wrong() {
    let addr = start();
    for (path, status, says) in [
        ("/frame.png?v=0,1", 400, "1 recovered joint"),
        ("/frame.png?v=nan", 400, "not a finite number"),
        ("/frame.png?el=91", 400, "el="),
        ("/frame.png?d=0", 400, "above 0"),
        ("/frame.png?w=5", 400, "w="),
        ("/frame.png?w=100000", 400, "w="),
        ("/frame.png?parts=yes", 400, "0 or 1"),
        ("/frame.png?zoom=2", 400, "unknown frame parameter"),
        ("/frame.png?v=%zz", 400, "percent escape"),
        ("/secrets", 404, "/api/run"),
    ] {
        let (got, _, body) = get(addr, path);
        let body = String::from_utf8(body).unwrap();
        assert_eq!(got, status, "{path}: {body}");
        assert!(body.contains(says), "{path}: {body}");
    }
    let (got, headers, _) = http(addr, "POST / HTTP/1.1\r\nHost: x\r\n\r\n");
    assert_eq!(got, 405);
    assert_eq!(header(&headers, "allow"), Some("GET, HEAD"));
    let (got, _, _) = http(addr, "nonsense\r\n\r\n");
    assert_eq!(got, 400);
}
