//! The code fingerprint (README, "What a key tracks"): build.rs's text scans on their own, and
//! the table it generated for this build, stage by stage.

#[path = "../build/scan.rs"]
mod scan;

use std::collections::BTreeSet;

fn set(xs: &[&str]) -> BTreeSet<String> {
    xs.iter().map(|s| s.to_string()).collect()
}

#[test]
fn comments_are_blanked_and_literals_kept() {
    let src = "a // jawkit_x\n/* b /* nested */ jawkit_y */ c \"// kept\" 'x' '\\'' r#\"/* raw */\"# &'a d";
    let out = scan::strip_comments(src);
    assert_eq!(out.len(), src.len(), "offsets are kept");
    assert_eq!(out.lines().count(), 2);
    assert!(
        !out.contains("jawkit_x") && !out.contains("jawkit_y"),
        "{out}"
    );
    assert!(
        out.contains("\"// kept\"") && out.contains("r#\"/* raw */\"#"),
        "{out}"
    );
    assert!(out.ends_with("&'a d"), "{out}");
}

#[test]
fn stage_names_come_from_spec_literals_only() {
    let src = r#"
        static SPEC: StageSpec = StageSpec {
            inputs: &[InputSpec { name: "se3", doc: "", optional: false }],
            name: "nlpca",
            version: 3,
        };
        impl Stage for X { fn spec(&self) -> &'static StageSpec { &SPEC } }
    "#;
    assert_eq!(scan::stage_names(src), ["nlpca"]);
    assert!(scan::stage_names("fn f() -> &'static StageSpec { &A }").is_empty());
}

#[test]
fn workspace_crates_are_found_by_library_name() {
    let src = "use jawkit_learn::{Nlpca};\nlet x = jawkit_model::metric::f(); my_jawkit_z; (jawkit_tables::T)";
    assert_eq!(
        scan::crate_refs(src),
        set(&["jawkit_learn", "jawkit_model", "jawkit_tables"])
    );
}

#[test]
fn sibling_modules_are_found_in_every_path_shape() {
    let siblings = set(&[
        "bounds",
        "log",
        "nlpca",
        "pca",
        "reduction",
        "report",
        "capture",
    ]);
    let src = "use super::{nlpca::{a, b}, pca};\nuse super::reduction;\n\
               let x = log::read_se3(t); crate::stages::bounds::shapes();\n\
               jawkit_report::draw(); jawkit_capture::types::X; let capture = 1;";
    assert_eq!(
        scan::sibling_refs(src, &siblings),
        set(&["bounds", "log", "nlpca", "pca", "reduction"])
    );
}

#[test]
fn a_crate_module_of_a_stage_name_is_not_the_sibling() {
    let siblings = set(&["pca", "tracking", "tracking_truth", "bounds", "log"]);
    // The report reads the tables of other stages: `jawkit_tables::pca` is not `stages/pca.rs`.
    let src = "use jawkit_tables::{bounds, pca};\n\
               use jawkit_tables::tracking::{self, FrameRow};\n\
               use jawkit_tables::tracking_truth::{SummaryRow, self as truth};\n\
               let a = pca::read(x); tracking::read_frames(); bounds::read();\n\
               jawkit_tables::log::read_se3(t); bail!(\"use pca::X; instead\");";
    assert_eq!(
        scan::crate_imports(src, &siblings),
        set(&[
            "FrameRow",
            "SummaryRow",
            "bounds",
            "pca",
            "tracking",
            "truth"
        ])
    );
    assert!(scan::sibling_refs(src, &siblings).is_empty());
    // A sibling imported through `super` still counts, and so does a head the source does not
    // import from a crate.
    let src = "use super::tracking;\nuse jawkit_tables::pca;\nlet x = log::read(); pca::f();";
    assert_eq!(
        scan::sibling_refs(src, &siblings),
        set(&["log", "tracking"])
    );
}

#[test]
fn a_parent_module_names_its_children_only_in_use_declarations() {
    let src = "pub use common::Row;\npub fn all() -> Vec<X> { vec![simulate::Simulate] }\n";
    let uses = scan::use_declarations(src);
    let siblings = set(&["common", "simulate"]);
    assert_eq!(scan::sibling_refs(&uses, &siblings), set(&["common"]));
}

#[test]
fn root_modules_are_found_through_crate_paths() {
    let modules = set(&["pipeline", "workflow", "cli"]);
    let src = "use crate::workflow::Actor; crate::pipeline::build(); cli_x";
    assert_eq!(
        scan::crate_module_refs(src, &modules),
        set(&["pipeline", "workflow"])
    );
}

#[test]
fn include_macros_give_their_literal_paths() {
    let src = "static F: &[u8] = include_bytes!(\"fonts/a.ttf\");\n\
               const O: &str = include_str!( \"../../assets/jaw.obj\" );\n\
               include!(concat!(env!(\"OUT_DIR\"), \"/gen.rs\"));\nmy_include_str!(\"no\")";
    assert_eq!(
        scan::include_paths(src),
        ["fonts/a.ttf", "../../assets/jaw.obj"]
    );
}

#[test]
fn lock_file_keeps_external_packages_only() {
    let lock = "version = 4\n\n[[package]]\nname = \"anyhow\"\nversion = \"1.0.1\"\n\
                source = \"registry+https://github.com/rust-lang/crates.io-index\"\n\
                checksum = \"ab\"\n\n[[package]]\nname = \"jawkit-learn\"\nversion = \"0.1.0\"\n\
                dependencies = [\n \"rand\",\n]\n";
    let ext = scan::external_lock_entries(lock);
    assert!(
        ext.contains("name = \"anyhow\"") && ext.contains("checksum = \"ab\""),
        "{ext}"
    );
    assert!(!ext.contains("jawkit-learn"), "{ext}");
    // A new workspace crate leaves it alone; a new external version changes it.
    let more = format!("{lock}\n[[package]]\nname = \"jawkit-tables\"\nversion = \"0.1.0\"\n");
    assert_eq!(scan::external_lock_entries(&more), ext);
    assert_ne!(
        scan::external_lock_entries(&lock.replace("1.0.1", "1.0.2")),
        ext
    );
}

fn components(stage: &str) -> BTreeSet<String> {
    jawkit::fingerprint::of(stage)
        .into_iter()
        .map(|(c, _)| c)
        .collect()
}

#[test]
fn every_stage_has_a_fingerprint_of_its_own_file_and_the_toolchain() {
    for s in jawkit::stages::all() {
        let name = s.spec().name;
        let c = components(name);
        let always = [
            "src/lib.rs",
            "stages/mod.rs",
            "Cargo.lock",
            "Cargo.toml",
            "rustc",
        ];
        assert!(always.iter().all(|a| c.contains(*a)), "{name}: {c:?}");
        assert!(
            c.contains(&format!("stages/{name}.rs")),
            "{name} has its own file: {c:?}"
        );
        assert!(
            c.contains("jawkit-engine") && c.contains("jawkit-table"),
            "{name}: {c:?}"
        );
    }
    assert_eq!(
        jawkit::fingerprint::table().count(),
        jawkit::stages::all().len()
    );
}

#[test]
fn a_stage_fingerprint_follows_crate_dependencies_transitively() {
    let nlpca = components("nlpca");
    // Named in stages/nlpca.rs: learn and model; geometry only through model's Cargo.toml.
    for c in ["jawkit-learn", "jawkit-model", "jawkit-geometry"] {
        assert!(nlpca.contains(c), "{c}: {nlpca:?}");
    }
    let sim = components("simulate");
    assert!(
        sim.contains("jawkit-sim") && sim.contains("jawkit-actor"),
        "{sim:?}"
    );
    let capture = components("capture");
    for c in [
        "jawkit-learn",
        "jawkit-model",
        "jawkit-sim",
        "stages/nlpca.rs",
    ] {
        assert!(
            !capture.contains(c),
            "capture does not run {c}: {capture:?}"
        );
    }
    // The report reads the tracking stage's tables, not its code (the `tracking` it names is
    // `jawkit_tables::tracking`): a change to the tracker does not rerun it.
    let report = components("report");
    for c in ["stages/tracking.rs", "stages/pca.rs", "jawkit-track"] {
        assert!(!report.contains(c), "report does not run {c}: {report:?}");
    }
    assert!(report.contains("src/overlays.rs") && report.contains("jawkit-render"));
    // One component, one hash, whichever stage carries it.
    let learn = |s: &str| {
        jawkit::fingerprint::of(s)
            .into_iter()
            .find(|(c, _)| c == "jawkit-learn")
            .map(|(_, h)| h)
    };
    assert_eq!(learn("nlpca"), learn("pca"));
}
