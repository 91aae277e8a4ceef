//! `jawkit rig serve`: the interactive viewer (paper §5, Fig. 14) on a local web page.
//!
//! The server binds 127.0.0.1 only (port 0: any free port) and answers, one request at a time,
//! from memory: the page and its scripts ([`assets`], with three.js vendored under
//! `assets/three/`, so nothing is fetched from the network), the rig as its export document
//! (`docs/rig-export.md`), the meshes, and three endpoints that run this crate's own code
//! ([`routes`]). HTTP is `tiny_http`'s; requests whose `Host` is not this address are refused,
//! so another site open in the same browser cannot reach the rig through a rebound name.
//!
//! Where the work is done, and why:
//! - **Sliders: in the page.** `rig.js` evaluates the export document (the decoders, exp, the
//!   bounds' loops) in the slider's input handler, so a step changes the mandible's matrix
//!   before the next animation frame with no round trip; the browser test compares that matrix
//!   with `jawkit rig pose`'s.
//! - **Drag IK: here** ([`crate::ik::solve_point`], Gauss–Newton through the decoder with
//!   projection onto the bounds, from the current pose). It is the tested solver of `rig ik`
//!   (median 0.03 ms on actor-a); a loopback request adds about a millisecond, well inside a
//!   frame, and the page keeps at most one request in flight, so a drag never queues.
//! - **Keyframes: here** ([`crate::cmd::animation`]): the same interpolation, projection and
//!   writers as `rig animate`, for playing (`.json`) and downloading (`.glb`, `.parquet`).

pub mod assets;
pub mod routes;

use std::io::Read;
use std::net::SocketAddr;

use anyhow::{Result, anyhow};
use tiny_http::{Header, Request, Response, Server};

use crate::model::RigModel;
use routes::{Reply, Viewer};

/// The largest request body read (bytes); a keyframe list is a few kB.
pub const MAX_BODY: u64 = 1 << 20;

/// A bound viewer server.
pub struct Serve {
    server: Server,
    addr: SocketAddr,
    viewer: Viewer,
}

impl Serve {
    /// Binds 127.0.0.1:`port` (0: any free port) for `model`'s viewer.
    pub fn bind(model: RigModel, port: u16) -> Result<Serve> {
        let server = Server::http(("127.0.0.1", port)).map_err(|e| {
            anyhow!("--port {port}: cannot listen on 127.0.0.1:{port} ({e}); give another port, or --port 0 for any free one")
        })?;
        let addr = server
            .server_addr()
            .to_ip()
            .ok_or_else(|| anyhow!("the server has no IP address"))?;
        Ok(Serve {
            server,
            addr,
            viewer: Viewer::new(model),
        })
    }

    /// The page's address, `http://127.0.0.1:PORT/`.
    pub fn url(&self) -> String {
        format!("http://{}/", self.addr)
    }

    /// Answers requests until the process ends.
    pub fn run(self) -> Result<()> {
        for mut rq in self.server.incoming_requests() {
            let reply = self.answer(&mut rq);
            // A client that went away is not the server's failure.
            let _ = rq.respond(response(reply));
        }
        Ok(())
    }

    /// The reply to one request: the `Host` check, the body, then [`routes::handle`].
    fn answer(&self, rq: &mut Request) -> Reply {
        if !host_ok(rq, self.addr.port()) {
            return Reply::error(
                403,
                "this viewer answers only requests to 127.0.0.1 or localhost",
            );
        }
        let body = match read_body(rq) {
            Ok(b) => b,
            Err(r) => return r,
        };
        let path = rq.url().split('?').next().unwrap_or("/");
        let reply = routes::handle(&self.viewer, rq.method().as_str(), path, &body);
        routes::revalidate(reply, header(rq, "If-None-Match").as_deref())
    }
}

/// The request's body, at most [`MAX_BODY`] bytes.
fn read_body(rq: &mut Request) -> std::result::Result<Vec<u8>, Reply> {
    let mut body = Vec::new();
    if rq
        .as_reader()
        .take(MAX_BODY + 1)
        .read_to_end(&mut body)
        .is_err()
    {
        return Err(Reply::error(400, "the request body could not be read"));
    }
    if body.len() as u64 > MAX_BODY {
        return Err(Reply::error(
            413,
            &format!("the request body is over {MAX_BODY} bytes"),
        ));
    }
    Ok(body)
}

/// The value of the request's header `name`, if it has one.
fn header(rq: &Request, name: &'static str) -> Option<String> {
    rq.headers()
        .iter()
        .find(|h| h.field.equiv(name))
        .map(|h| h.value.as_str().to_string())
}

/// Whether the request's `Host` is this server (127.0.0.1 or localhost at `port`).
fn host_ok(rq: &Request, port: u16) -> bool {
    let host = header(rq, "Host").map(|h| h.to_ascii_lowercase());
    host.is_some_and(|h| routes::host_allowed(&h, port))
}

/// A [`Reply`] as a tiny_http response.
fn response(r: Reply) -> Response<std::io::Cursor<Vec<u8>>> {
    let mut out = Response::from_data(r.body).with_status_code(r.status);
    // A tagged answer may be kept but is revalidated at every use (`no-cache`): another model
    // served on the same port has other tags, so a stale copy is never shown.
    let cache = if r.etag.is_some() {
        "no-cache"
    } else {
        "no-store"
    };
    let mut headers = vec![
        ("Content-Type", r.content_type.to_string()),
        ("Cache-Control", cache.to_string()),
        ("X-Content-Type-Options", "nosniff".to_string()),
    ];
    if let Some(tag) = r.etag {
        headers.push(("ETag", tag));
    }
    if let Some(name) = r.filename {
        headers.push((
            "Content-Disposition",
            format!("attachment; filename=\"{name}\""),
        ));
    }
    for (k, v) in headers {
        if let Ok(h) = Header::from_bytes(k.as_bytes(), v.as_bytes()) {
            out.add_header(h);
        }
    }
    out
}
