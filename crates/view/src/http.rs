//! Just enough HTTP/1.1 for a page on the loopback address: one request
//! per connection, GET and HEAD, no bodies in.

use std::io::{BufRead, BufReader, Read, Write};

/// Longest request head (request line and headers) read, in bytes.
pub(crate) const MAX_HEAD: usize = 16 * 1024;

/// A parsed request line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Request {
    pub method: String,
    pub path: String,
    pub query: Vec<(String, String)>,
}

/// Why a request could not be parsed: the status to answer and a message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) struct Refusal {
    pub status: u16,
    pub message: String,
}

fn refuse(status: u16, message: impl Into<String>) -> Refusal {
    Refusal {
        status,
        message: message.into(),
    }
}

/// Reads one request head from `stream`.
pub(crate) fn read_request(stream: impl Read) -> Result<Request, Refusal> {
    let mut reader = BufReader::new(stream.take(MAX_HEAD as u64 + 1));
    let mut head_len = 0;
    let mut first = String::new();
    let mut line = String::new();
    loop {
        line.clear();
        let n = reader
            .read_line(&mut line)
            .map_err(|e| refuse(400, format!("cannot read the request: {e}")))?;
        head_len += n;
        if head_len > MAX_HEAD {
            return Err(refuse(431, format!("request head over {MAX_HEAD} bytes")));
        }
        if n == 0 {
            return Err(refuse(400, "the request ended before its blank line"));
        }
        if line == "\r\n" || line == "\n" {
            break;
        }
        if first.is_empty() {
            first = line.trim_end().to_string();
        }
    }
    parse_request_line(&first)
}

/// Parses `METHOD TARGET HTTP/1.x`.
pub(crate) fn parse_request_line(line: &str) -> Result<Request, Refusal> {
    let mut parts = line.split(' ');
    let (Some(method), Some(target), Some(version), None) =
        (parts.next(), parts.next(), parts.next(), parts.next())
    else {
        return Err(refuse(400, format!("malformed request line {line:?}")));
    };
    if !version.starts_with("HTTP/1.") {
        return Err(refuse(505, format!("unsupported protocol {version:?}")));
    }
    let (path, query) = target.split_once('?').unwrap_or((target, ""));
    if !path.starts_with('/') {
        return Err(refuse(
            400,
            format!("request target {target:?} is not a path"),
        ));
    }
    let mut pairs = Vec::new();
    for pair in query.split('&').filter(|p| !p.is_empty()) {
        let (k, v) = pair.split_once('=').unwrap_or((pair, ""));
        pairs.push((decode(k)?, decode(v)?));
    }
    Ok(Request {
        method: method.to_string(),
        path: decode(path)?,
        query: pairs,
    })
}

/// Percent-decoding of a query component (`+` is a space).
fn decode(s: &str) -> Result<String, Refusal> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'%' => {
                let hex = b
                    .get(i + 1..i + 3)
                    .and_then(|h| std::str::from_utf8(h).ok())
                    .and_then(|h| u8::from_str_radix(h, 16).ok())
                    .ok_or_else(|| refuse(400, format!("bad percent escape in {s:?}")))?;
                out.push(hex);
                i += 3;
            }
            b'+' => {
                out.push(b' ');
                i += 1;
            }
            c => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8(out).map_err(|_| refuse(400, format!("{s:?} is not UTF-8 once decoded")))
}

/// Reason phrase of the statuses this server answers.
fn reason(status: u16) -> &'static str {
    match status {
        200 => "OK",
        400 => "Bad Request",
        404 => "Not Found",
        405 => "Method Not Allowed",
        431 => "Request Header Fields Too Large",
        500 => "Internal Server Error",
        505 => "HTTP Version Not Supported",
        _ => "Unknown",
    }
}

/// Writes a whole response; the body is left out for HEAD.
pub(crate) fn respond(
    mut out: impl Write,
    status: u16,
    content_type: &str,
    extra_headers: &[(&str, String)],
    body: &[u8],
    head_only: bool,
) -> std::io::Result<()> {
    let mut head = format!(
        "HTTP/1.1 {status} {}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\n\
         Cache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\nConnection: close\r\n",
        reason(status),
        body.len()
    );
    for (k, v) in extra_headers {
        head.push_str(&format!("{k}: {v}\r\n"));
    }
    head.push_str("\r\n");
    out.write_all(head.as_bytes())?;
    if !head_only {
        out.write_all(body)?;
    }
    out.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_line_gives_its_path_and_decoded_query() {
        let r =
            parse_request_line("GET /frame.png?v=0.5,-1e-2&az=12&name=a%20b+c HTTP/1.1").unwrap();
        assert_eq!(r.method, "GET");
        assert_eq!(r.path, "/frame.png");
        assert_eq!(
            r.query,
            vec![
                ("v".into(), "0.5,-1e-2".into()),
                ("az".into(), "12".into()),
                ("name".into(), "a b c".into())
            ]
        );
    }

    #[test]
    fn malformed_requests_are_refused_with_a_status_and_a_reason() {
        for (line, status) in [
            ("GET /", 400),
            ("GET / HTTP/1.1 extra", 400),
            ("GET / HTTP/2", 505),
            ("GET frame HTTP/1.1", 400),
            ("GET /?v=%zz HTTP/1.1", 400),
            ("GET /?v=%ff HTTP/1.1", 400),
            ("GET /?v=% HTTP/1.1", 400),
        ] {
            let e = parse_request_line(line).unwrap_err();
            assert_eq!(e.status, status, "{line}: {e:?}");
            assert!(!e.message.is_empty());
        }
    }

    #[test]
    fn a_head_is_read_up_to_its_blank_line_and_no_further_than_the_limit() {
        let r = read_request(&b"GET /api/run HTTP/1.1\r\nHost: x\r\n\r\nrest"[..]).unwrap();
        assert_eq!(r.path, "/api/run");
        let e = read_request(&b"GET / HTTP/1.1\r\nHost: x\r\n"[..]).unwrap_err();
        assert_eq!(e.status, 400);
        let mut huge = b"GET / HTTP/1.1\r\n".to_vec();
        huge.extend(std::iter::repeat_n(b'a', MAX_HEAD + 10));
        assert_eq!(read_request(&huge[..]).unwrap_err().status, 431);
    }

    #[test]
    fn a_response_carries_its_length_and_no_body_for_head() {
        let mut out = Vec::new();
        respond(
            &mut out,
            200,
            "text/plain",
            &[("X-A", "1".into())],
            b"hello",
            false,
        )
        .unwrap();
        let s = String::from_utf8(out).unwrap();
        assert!(s.starts_with("HTTP/1.1 200 OK\r\n"));
        assert!(s.contains("Content-Length: 5\r\n") && s.contains("X-A: 1\r\n"));
        assert!(s.ends_with("\r\n\r\nhello"));
        let mut out = Vec::new();
        respond(&mut out, 404, "text/plain", &[], b"gone", true).unwrap();
        assert!(String::from_utf8(out).unwrap().ends_with("Content-Length: 4\r\nCache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\n"));
    }
}
