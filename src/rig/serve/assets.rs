//! The page and its scripts, compiled into the binary so that `jawkit rig serve` needs no files
//! and no network: `page/` beside this module (the viewer's own HTML, CSS and JavaScript) and
//! three.js r185, vendored unmodified under `assets/three/` (MIT; its README says where it
//! came from and the files' SHA-256).

/// (URL path, content type, bytes) of every file served.
const FILES: &[(&str, &str, &[u8])] = &[
    (
        "/",
        "text/html; charset=utf-8",
        include_bytes!("page/index.html"),
    ),
    (
        "/viewer.css",
        "text/css; charset=utf-8",
        include_bytes!("page/viewer.css"),
    ),
    (
        "/viewer.js",
        "text/javascript; charset=utf-8",
        include_bytes!("page/viewer.js"),
    ),
    (
        "/rig.js",
        "text/javascript; charset=utf-8",
        include_bytes!("page/rig.js"),
    ),
    (
        "/three/three.module.min.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../../../assets/three/three.module.min.js"),
    ),
    (
        "/three/three.core.min.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../../../assets/three/three.core.min.js"),
    ),
    (
        "/three/OrbitControls.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../../../assets/three/OrbitControls.js"),
    ),
    (
        "/three/LICENSE",
        "text/plain; charset=utf-8",
        include_bytes!("../../../assets/three/LICENSE"),
    ),
    ("/favicon.ico", "image/x-icon", &[]),
];

/// The content type and bytes of the file at URL `path` (`/index.html` is `/`).
pub fn get(path: &str) -> Option<(&'static str, &'static [u8])> {
    let path = if path == "/index.html" { "/" } else { path };
    FILES
        .iter()
        .find(|(p, _, _)| *p == path)
        .map(|(_, kind, bytes)| (*kind, *bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_page_imports_only_files_that_are_served() {
        let text = |p: &str| String::from_utf8(get(p).unwrap().1.to_vec()).unwrap();
        let page = text("/") + &text("/viewer.js");
        // Every local file the page, its import map and its script name is here.
        for needle in [
            "/viewer.js",
            "/viewer.css",
            "/three/three.module.min.js",
            "/three/OrbitControls.js",
            "/rig.js",
        ] {
            assert!(page.contains(needle), "the page does not name {needle}");
            assert!(get(needle).is_some(), "{needle} is not served");
        }
        assert!(!page.contains("http://") && !page.contains("https://"));
        let module =
            String::from_utf8(get("/three/three.module.min.js").unwrap().1.to_vec()).unwrap();
        assert!(module.contains("from\"./three.core.min.js\""));
        assert!(
            get("/three/LICENSE")
                .unwrap()
                .1
                .starts_with(b"The MIT License")
        );
        assert!(get("/index.html").is_some() && get("/secret").is_none());
    }
}
