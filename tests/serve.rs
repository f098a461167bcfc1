//! End-to-end: `bodyshape serve` on a free loopback port answers the demo's photos
//! with the numbers `bodyshape estimate` gives, keeps and deletes results, and
//! refuses what it should (no token, a full queue, bad fields, huge pictures).

mod common;

use common::{bodyshape, scratch};
use serde_json::Value;
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::Path;
use std::process::{Child, Command, Stdio};

/// A `bodyshape serve` process, stopped when dropped.
struct Server {
    child: Child,
    addr: String,
}

impl Server {
    /// Starts `bodyshape serve --addr 127.0.0.1:0 ARGS` and reads where it listens.
    fn start(args: &[&str]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_bodyshape"))
            .args(["serve", "--addr", "127.0.0.1:0"])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("serve starts");
        let mut line = String::new();
        BufReader::new(child.stdout.take().expect("stdout")).read_line(&mut line).expect("a line");
        let addr = line.trim().strip_prefix("listening on http://").expect("listening line").to_string();
        Self { child, addr }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// An HTTP answer: status, headers (names lower-case) and body.
struct Answer {
    status: u16,
    headers: Vec<(String, String)>,
    body: Vec<u8>,
}

impl Answer {
    fn header(&self, name: &str) -> Option<&str> {
        self.headers.iter().find(|(n, _)| n == name).map(|(_, v)| v.as_str())
    }

    fn json(&self) -> Value {
        serde_json::from_slice(&self.body).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&self.body)))
    }
}

/// One HTTP/1.1 call (the connection closed after it).
fn call(addr: &str, method: &str, path: &str, token: Option<&str>, body: Option<(String, Vec<u8>)>) -> Answer {
    let mut stream = TcpStream::connect(addr).expect("connects");
    let mut head = format!("{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n");
    if let Some(t) = token {
        head.push_str(&format!("Authorization: Bearer {t}\r\n"));
    }
    let bytes = match body {
        Some((content_type, bytes)) => {
            head.push_str(&format!("Content-Type: {content_type}\r\nContent-Length: {}\r\n", bytes.len()));
            bytes
        }
        None => Vec::new(),
    };
    head.push_str("\r\n");
    stream.write_all(head.as_bytes()).expect("writes");
    // A refusal may come (and the connection close) before the body is all sent.
    let _ = stream.write_all(&bytes);
    let mut raw = Vec::new();
    if let Err(e) = stream.read_to_end(&mut raw) {
        assert!(!raw.is_empty(), "no answer: {e}");
    }
    let split = raw.windows(4).position(|w| w == b"\r\n\r\n").expect("a head");
    let text = String::from_utf8_lossy(&raw[..split]).into_owned();
    let mut lines = text.split("\r\n");
    let status = lines.next().and_then(|l| l.split(' ').nth(1)).and_then(|s| s.parse().ok()).expect("status");
    let headers: Vec<(String, String)> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(n, v)| (n.trim().to_ascii_lowercase(), v.trim().to_string()))
        .collect();
    let mut body = raw[split + 4..].to_vec();
    if headers.iter().any(|(n, v)| n == "transfer-encoding" && v.contains("chunked")) {
        body = dechunked(&body);
    }
    Answer { status, headers, body }
}

fn dechunked(mut raw: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    while let Some(end) = raw.windows(2).position(|w| w == b"\r\n") {
        let size = usize::from_str_radix(String::from_utf8_lossy(&raw[..end]).trim(), 16).expect("chunk size");
        if size == 0 {
            break;
        }
        out.extend_from_slice(&raw[end + 2..end + 2 + size]);
        raw = &raw[end + 4 + size..];
    }
    out
}

/// A multipart body of `(field, bytes)`.
fn multipart(fields: &[(&str, Vec<u8>)]) -> (String, Vec<u8>) {
    let boundary = "bodyshape-test-boundary-7f3a";
    let mut body = Vec::new();
    for (name, bytes) in fields {
        body.extend_from_slice(
            format!("--{boundary}\r\nContent-Disposition: form-data; name=\"{name}\"; filename=\"{name}\"\r\n\r\n")
                .as_bytes(),
        );
        body.extend_from_slice(bytes);
        body.extend_from_slice(b"\r\n");
    }
    body.extend_from_slice(format!("--{boundary}--\r\n").as_bytes());
    (format!("multipart/form-data; boundary={boundary}"), body)
}

fn read(dir: &Path, name: &str) -> Vec<u8> {
    std::fs::read(dir.join(name)).expect(name)
}

/// The demo's photos, plates and camera file as form fields.
fn demo_fields(demo: &Path) -> Vec<(&'static str, Vec<u8>)> {
    vec![
        ("front", read(demo, "photo_front.png")),
        ("front_bg", read(demo, "plate_front.png")),
        ("side", read(demo, "photo_side.png")),
        ("side_bg", read(demo, "plate_side.png")),
        ("cameras", read(demo, "cameras.json")),
    ]
}

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

#[test]
fn the_service_answers_the_demo_as_estimate_does_and_deletes_what_it_keeps() {
    let dir = scratch("serve-answers");
    let demo = dir.join("demo");
    assert!(bodyshape(&["demo", "--out", s(&demo)]).status.success());
    let out = dir.join("estimate");
    let cli = bodyshape(&[
        "estimate",
        "--front",
        s(&demo.join("photo_front.png")),
        "--front-bg",
        s(&demo.join("plate_front.png")),
        "--side",
        s(&demo.join("photo_side.png")),
        "--side-bg",
        s(&demo.join("plate_side.png")),
        "--cameras",
        s(&demo.join("cameras.json")),
        "--out",
        s(&out),
    ]);
    assert!(cli.status.success(), "{}", common::stderr(&cli));
    let expected: Value = serde_json::from_slice(&read(&out, "result.json")).expect("result.json");

    let server = Server::start(&["--workers", "1"]);
    let answer = call(&server.addr, "POST", "/v1/estimate", None, Some(multipart(&demo_fields(&demo))));
    assert_eq!(answer.status, 200, "{}", String::from_utf8_lossy(&answer.body));
    let doc = answer.json();
    let result = &doc["result"];
    for (key, value) in expected.as_object().expect("an object") {
        if key == "timing_s" {
            continue;
        }
        assert_eq!(&result[key], value, "{key}: the service and `bodyshape estimate` differ");
    }
    let id = doc["id"].as_str().expect("an id");
    assert_eq!(id.len(), 32, "128 bits in hex: {id}");

    let glb = call(&server.addr, "GET", &format!("/v1/results/{id}/mesh.glb"), None, None);
    assert_eq!((glb.status, glb.header("content-type")), (200, Some("model/gltf-binary")));
    assert_eq!(&glb.body[..4], b"glTF");
    assert_eq!(glb.body, read(&out, "mesh.glb"), "the kept mesh is the one estimate writes");
    let overlay = call(&server.addr, "GET", &format!("/v1/results/{id}/overlay_side.png"), None, None);
    assert_eq!((overlay.status, &overlay.body[1..4]), (200, &b"PNG"[..]));

    // The same estimate twice: no change, and the density both used.
    let fields = vec![("before_id", id.as_bytes().to_vec()), ("after_id", id.as_bytes().to_vec())];
    let change = call(&server.addr, "POST", "/v1/weight-change", None, Some(multipart(&fields)));
    assert_eq!(change.status, 200, "{}", String::from_utf8_lossy(&change.body));
    assert_eq!(change.json()["mass_change_kg"], 0.0);
    assert_eq!(change.json()["density_kg_per_l"], expected["density_kg_per_l"]);

    assert_eq!(call(&server.addr, "DELETE", &format!("/v1/results/{id}"), None, None).status, 204);
    let gone = call(&server.addr, "GET", &format!("/v1/results/{id}/mesh.glb"), None, None);
    assert_eq!((gone.status, gone.json()["error"]["reason"].as_str()), (404, Some("not_found")));

    let inline = call(&server.addr, "POST", "/v1/estimate?inline=true", None, Some(multipart(&demo_fields(&demo))));
    assert_eq!(inline.status, 200);
    let inline = inline.json();
    assert!(inline["id"].is_null(), "nothing kept inline");
    assert!(inline["files"]["mesh.obj"].as_str().is_some_and(|b| b.len() > 1000));

    let metrics = String::from_utf8(call(&server.addr, "GET", "/metrics", None, None).body).expect("text");
    for line in [
        "bodyshape_requests_total{route=\"/v1/estimate\",status=\"200\"} 2",
        "bodyshape_requests_total{route=\"/v1/results/{id}/{file}\",status=\"404\"} 1",
        "bodyshape_refusals_total{reason=\"not_found\"} 1",
        "bodyshape_queue_depth 0",
    ] {
        assert!(metrics.contains(line), "{line} missing from:\n{metrics}");
    }
    assert!(!metrics.contains(id), "no id in the metrics");
}

/// A PNG whose header says `w × h` (and no pixel data).
fn png_header_only(w: u32, h: u32) -> Vec<u8> {
    let mut ihdr = b"IHDR".to_vec();
    ihdr.extend(w.to_be_bytes());
    ihdr.extend(h.to_be_bytes());
    ihdr.extend([8, 0, 0, 0, 0]);
    let mut crc = flate2::Crc::new();
    crc.update(&ihdr);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend(13u32.to_be_bytes());
    png.extend(&ihdr);
    png.extend(crc.sum().to_be_bytes());
    // An empty image-data chunk and the end: a decoder reads the header up to here.
    for chunk in [&b"IDAT"[..], &b"IEND"[..]] {
        let mut crc = flate2::Crc::new();
        crc.update(chunk);
        png.extend(0u32.to_be_bytes());
        png.extend(chunk);
        png.extend(crc.sum().to_be_bytes());
    }
    png
}

#[test]
fn the_service_refuses_without_its_token_when_full_and_on_bad_fields() {
    let dir = scratch("serve-refuses");
    let demo = dir.join("demo");
    assert!(bodyshape(&["demo", "--out", s(&demo)]).status.success());
    let token_file = dir.join("token");
    std::fs::write(&token_file, "s3cret-token\n").expect("token");
    let server =
        Server::start(&["--workers", "1", "--queue", "0", "--result-ttl-s", "2", "--token-file", s(&token_file)]);
    let addr = server.addr.clone();
    let token = Some("s3cret-token");

    assert_eq!(call(&addr, "GET", "/healthz", None, None).status, 200, "health needs no token");
    let page = call(&addr, "GET", "/", None, None);
    assert_eq!(page.status, 200);
    assert!(page.header("content-security-policy").is_some_and(|c| c.contains("default-src 'self'")));
    assert!(String::from_utf8_lossy(&page.body).contains("<form"));
    let openapi: Value = call(&addr, "GET", "/openapi.json", None, None).json();
    assert!(openapi["paths"]["/v1/estimate"]["post"].is_object());

    let no_token = call(&addr, "POST", "/v1/estimate", None, Some(multipart(&demo_fields(&demo))));
    assert_eq!((no_token.status, no_token.json()["error"]["reason"].as_str()), (401, Some("unauthorized")));
    let wrong = call(&addr, "POST", "/v1/estimate", Some("s3cret-tokem"), Some(multipart(&demo_fields(&demo))));
    assert_eq!(wrong.status, 401);

    let refused = |fields: &[(&str, Vec<u8>)], status: u16, reason: &str, needle: &str| {
        let a = call(&addr, "POST", "/v1/estimate", token, Some(multipart(fields)));
        let e = a.json();
        assert_eq!((a.status, e["error"]["reason"].as_str()), (status, Some(reason)), "{e}");
        let message = e["error"]["message"].as_str().unwrap_or("");
        assert!(message.contains(needle), "'{needle}' missing from: {message}");
    };
    let photo = read(&demo, "photo_front.png");
    let truncated_jpeg = {
        let rgb = image::load_from_memory(&photo).expect("the demo photo").to_rgb8();
        let mut jpeg = Vec::new();
        rgb.write_to(&mut std::io::Cursor::new(&mut jpeg), image::ImageFormat::Jpeg).expect("encodes");
        jpeg.truncate(jpeg.len() / 2);
        jpeg
    };
    refused(&[], 400, "bad_request", "no pictures");
    refused(&[("front", photo.clone()), ("colour", b"red".to_vec())], 400, "bad_request", "colour");
    refused(&[("front", b"not a picture".to_vec())], 400, "bad_request", "front");
    refused(&[("front", png_header_only(60_000, 60_000))], 413, "too_large", "60000×60000");
    refused(&[("front", truncated_jpeg)], 422, "unusable", "front");
    refused(&[("front", photo.clone()), ("cameras", b"{\"views\": [".to_vec())], 400, "bad_request", "cameras");
    refused(&[("front", photo.clone()), ("height_m", b"NaN".to_vec())], 400, "bad_request", "height_m");
    refused(
        &[("front", photo.clone()), ("height_m", b"1.7".to_vec()), ("height_m", b"1.8".to_vec())],
        400,
        "bad_request",
        "twice",
    );
    refused(&[("side_bg", read(&demo, "plate_side.png"))], 400, "bad_request", "side");
    let unknown = call(&addr, "GET", &format!("/v1/results/{}/mesh.glb", "0".repeat(32)), token, None);
    assert_eq!((unknown.status, unknown.json()["error"]["reason"].as_str()), (404, Some("not_found")));

    // One worker, no queue: a second call while the first runs is refused at once.
    let first = {
        let addr = addr.clone();
        let fields = demo_fields(&demo);
        std::thread::spawn(move || call(&addr, "POST", "/v1/estimate", token, Some(multipart(&fields))))
    };
    let started = std::time::Instant::now();
    while call(&addr, "GET", "/healthz", None, None).json()["running"] != 1 {
        assert!(started.elapsed().as_secs() < 30, "the first call never ran");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let busy = call(&addr, "POST", "/v1/estimate", token, Some(multipart(&demo_fields(&demo))));
    assert_eq!((busy.status, busy.json()["error"]["reason"].as_str()), (429, Some("busy")));
    assert!(busy.header("retry-after").and_then(|s| s.parse::<u64>().ok()).is_some_and(|s| s >= 1));
    let first = first.join().expect("the first call");
    assert_eq!(first.status, 200, "{}", String::from_utf8_lossy(&first.body));
    let id = first.json()["id"].as_str().expect("id").to_string();
    let path = format!("/v1/results/{id}");
    assert_eq!(call(&addr, "GET", &path, token, None).status, 200);
    assert_eq!(call(&addr, "GET", &path, None, None).status, 401, "results need the token too");
    std::thread::sleep(std::time::Duration::from_millis(2500));
    assert_eq!(call(&addr, "GET", &path, token, None).status, 404, "expired and deleted");
}
