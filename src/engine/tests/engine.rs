//! The engine's guarantees, on toy stages: keys, early cutoff, items, damage, determinism.

use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use anyhow::Result;
use jawkit_engine::*;
use jawkit_table::{TableBuilder, col_f64};

/// The parameters of `source`.
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
struct SourceParams {
    value: f64,
}
impl Default for SourceParams {
    fn default() -> Self {
        SourceParams { value: 1.0 }
    }
}
impl ParamSet for SourceParams {
    fn fields() -> Vec<Field> {
        vec![Field::new("value", Range::Any, "the number")]
    }
}

/// The parameters of `items`.
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
struct ItemsParams {
    n: usize,
}
impl Default for ItemsParams {
    fn default() -> Self {
        ItemsParams { n: 8 }
    }
}
impl ParamSet for ItemsParams {
    fn fields() -> Vec<Field> {
        vec![Field::new("n", Range::at_least(1.0), "how many items")]
    }
}

/// Writes `[x]` where x is the parameter `value`.
struct Source_;
static SOURCE: StageSpec = StageSpec {
    name: "source",
    version: 1,
    doc: "emits a number",
    inputs: &[],
    params: Params::of::<SourceParams>(),
    outputs: &[OutputSpec {
        name: "x",
        kind: OutputKind::Table,
        doc: "one number",
    }],
};
impl Stage for Source_ {
    fn spec(&self) -> &'static StageSpec {
        &SOURCE
    }
    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let v = cx.params::<SourceParams>()?.value;
        cx.write_table("x", &TableBuilder::new().f64("x", vec![v]).build()?)
    }
}

/// Writes `[round(x)]`: two inputs that round alike give the same bytes (early cutoff).
struct Round(Arc<AtomicUsize>);
static ROUND: StageSpec = StageSpec {
    name: "round",
    version: 1,
    doc: "rounds",
    inputs: &[InputSpec {
        name: "x",
        doc: "a number",
        optional: false,
    }],
    params: Params::NONE,
    outputs: &[OutputSpec {
        name: "y",
        kind: OutputKind::Table,
        doc: "rounded",
    }],
};
impl Stage for Round {
    fn spec(&self) -> &'static StageSpec {
        &ROUND
    }
    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        self.0.fetch_add(1, Ordering::SeqCst);
        let x = col_f64(&cx.read_table("x")?, "x")?[0];
        cx.write_table("y", &TableBuilder::new().f64("y", vec![x.round()]).build()?)
    }
}

/// Per-item stage: item i gives y * i; counts the items it computes.
struct Items(Arc<AtomicUsize>);
static ITEMS: StageSpec = StageSpec {
    name: "items",
    version: 1,
    doc: "per-item work",
    inputs: &[InputSpec {
        name: "y",
        doc: "a number",
        optional: false,
    }],
    params: Params::of::<ItemsParams>(),
    outputs: &[OutputSpec {
        name: "z",
        kind: OutputKind::Table,
        doc: "all items",
    }],
};
impl Stage for Items {
    fn spec(&self) -> &'static StageSpec {
        &ITEMS
    }
    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let n = cx.params::<ItemsParams>()?.n;
        let y = col_f64(&cx.read_table("y")?, "y")?[0];
        let yh = cx.input_hash("y")?;
        let items: Vec<Item> = (0..n)
            .map(|i| Item {
                id: format!("item {i}"),
                key: jawkit_engine::hash::KeyHasher::new("t")
                    .hash(&yh)
                    .str(&i.to_string())
                    .finish(),
            })
            .collect();
        let count = self.0.clone();
        let paths = cx.items(&items, |_, it| {
            count.fetch_add(1, Ordering::SeqCst);
            let i: f64 = it.id[5..].parse().unwrap();
            TableBuilder::new().f64("z", vec![y * i]).build()
        })?;
        let mut z = Vec::new();
        for p in paths {
            z.extend(col_f64(&jawkit_table::read_parquet(&p)?, "z")?);
        }
        cx.write_table("z", &TableBuilder::new().f64("z", z).build()?)
    }
}

struct Fixture {
    round_runs: Arc<AtomicUsize>,
    item_runs: Arc<AtomicUsize>,
}

fn graph(f: &Fixture, value: f64, n: usize) -> Graph {
    let mut g = Graph::new();
    let mut p = serde_json::Map::new();
    p.insert("value".into(), value.into());
    g.add(Node::new("a", Arc::new(Source_)).with_params(p))
        .unwrap();
    g.add(
        Node::new("a", Arc::new(Round(f.round_runs.clone())))
            .input("x", Binding::output("a/source", "x")),
    )
    .unwrap();
    let mut p = serde_json::Map::new();
    p.insert("n".into(), n.into());
    g.add(
        Node::new("a", Arc::new(Items(f.item_runs.clone())))
            .input("y", Binding::output("a/round", "y"))
            .with_params(p),
    )
    .unwrap();
    g
}

fn statuses(s: &[RunSummary]) -> Vec<(String, NodeStatus)> {
    s.iter()
        .map(|r| (r.stage.clone(), r.status.clone()))
        .collect()
}

fn fixture() -> Fixture {
    Fixture {
        round_runs: Arc::new(AtomicUsize::new(0)),
        item_runs: Arc::new(AtomicUsize::new(0)),
    }
}

#[test]
fn second_run_is_cached_and_parameter_change_reruns_dependents() {
    let dir = tempfile::tempdir().unwrap();
    let e = Engine::open(dir.path(), Reporter::silent(), lock::WhenBusy::Fail).unwrap();
    let f = fixture();
    let s = e.run(&graph(&f, 1.2, 4), &RunOptions::default()).unwrap();
    assert!(s.iter().all(|r| r.status == NodeStatus::Ran), "{s:?}");
    let s = e.run(&graph(&f, 1.2, 4), &RunOptions::default()).unwrap();
    assert!(s.iter().all(|r| r.status == NodeStatus::Cached), "{s:?}");
    // Changing the last stage's parameter reruns only it; its 4 old items are reused.
    let s = e.run(&graph(&f, 1.2, 6), &RunOptions::default()).unwrap();
    assert_eq!(
        statuses(&s),
        vec![
            ("source".into(), NodeStatus::Cached),
            ("round".into(), NodeStatus::Cached),
            ("items".into(), NodeStatus::Ran)
        ]
    );
    assert_eq!(s[2].items_ran, 6, "the parameter is part of the item key");
}

#[test]
fn same_output_cuts_the_rerun_off() {
    let dir = tempfile::tempdir().unwrap();
    let e = Engine::open(dir.path(), Reporter::silent(), lock::WhenBusy::Fail).unwrap();
    let f = fixture();
    e.run(&graph(&f, 1.2, 3), &RunOptions::default()).unwrap();
    // 1.3 rounds to the same 1.0: `round` reruns, `items` does not.
    let s = e.run(&graph(&f, 1.3, 3), &RunOptions::default()).unwrap();
    assert_eq!(
        statuses(&s),
        vec![
            ("source".into(), NodeStatus::Ran),
            ("round".into(), NodeStatus::Ran),
            ("items".into(), NodeStatus::Cached)
        ]
    );
    assert_eq!(f.round_runs.load(Ordering::SeqCst), 2);
    assert_eq!(f.item_runs.load(Ordering::SeqCst), 3);
}

#[test]
fn damaged_artefact_is_recomputed() {
    let dir = tempfile::tempdir().unwrap();
    let e = Engine::open(dir.path(), Reporter::silent(), lock::WhenBusy::Fail).unwrap();
    let f = fixture();
    e.run(&graph(&f, 2.0, 2), &RunOptions::default()).unwrap();
    let rec = e.store.latest("a/round").unwrap();
    let p = e.store.object_path(&rec.outputs["y"].hash);
    let mut bytes = std::fs::read(&p).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0xff;
    std::fs::write(&p, bytes).unwrap();
    let s = e.run(&graph(&f, 2.0, 2), &RunOptions::default()).unwrap();
    assert_eq!(s[1].status, NodeStatus::Ran, "{s:?}");
    assert_eq!(
        s[2].status,
        NodeStatus::Cached,
        "same bytes again: downstream stays cached"
    );
    assert!(e.store.verify_object(&rec.outputs["y"].hash));
}

#[test]
fn status_and_explain_name_the_changed_parameter() {
    let dir = tempfile::tempdir().unwrap();
    let e = Engine::open(dir.path(), Reporter::silent(), lock::WhenBusy::Fail).unwrap();
    let f = fixture();
    e.run(&graph(&f, 1.0, 2), &RunOptions::default()).unwrap();
    let st = status(&e.store, &graph(&f, 5.0, 2)).unwrap();
    match &st[0].state {
        Staleness::Stale(r) => assert!(r[0].contains("`value` changed: 1.0 → 5.0"), "{r:?}"),
        s => panic!("{s:?}"),
    }
    assert!(matches!(&st[1].state, Staleness::Stale(r) if r[0].contains("a/source")));
    let lines = explain(&e.store, &graph(&f, 5.0, 2), "a/source")
        .unwrap()
        .join("\n");
    assert!(
        lines.contains("stale") && lines.contains("value"),
        "{lines}"
    );
}

#[test]
fn unknown_parameter_is_named() {
    let f = fixture();
    let mut g = Graph::new();
    let mut p = serde_json::Map::new();
    p.insert("vaule".into(), 1.into());
    g.add(Node::new("a", Arc::new(Source_)).with_params(p))
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let e = Engine::open(dir.path(), Reporter::silent(), lock::WhenBusy::Fail).unwrap();
    let s = e.run(&g, &RunOptions::default()).unwrap();
    let err = s[0].error.clone().unwrap();
    assert!(
        err.contains("params.source.vaule") && err.contains("value"),
        "{err}"
    );
    let _ = f;
}

#[test]
fn failed_item_keeps_finished_items() {
    struct Flaky(Arc<AtomicUsize>, bool);
    static FLAKY: StageSpec = StageSpec {
        name: "flaky",
        version: 1,
        doc: "fails on item 3 the first time",
        inputs: &[],
        params: Params::NONE,
        outputs: &[OutputSpec {
            name: "z",
            kind: OutputKind::Table,
            doc: "",
        }],
    };
    impl Stage for Flaky {
        fn spec(&self) -> &'static StageSpec {
            &FLAKY
        }
        fn run(&self, cx: &mut Context<'_>) -> Result<()> {
            let items: Vec<Item> = (0..6)
                .map(|i| Item {
                    id: format!("{i}"),
                    key: Hash::of_bytes(&[i as u8]),
                })
                .collect();
            let fail = self.1;
            let c = self.0.clone();
            cx.items(&items, |_, it| {
                if fail && it.id == "3" {
                    anyhow::bail!("boom");
                }
                c.fetch_add(1, Ordering::SeqCst);
                TableBuilder::new()
                    .str("id", std::slice::from_ref(&it.id))
                    .build()
            })?;
            cx.write_table("z", &TableBuilder::new().f64("z", vec![0.0]).build()?)
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let e = Engine::open(dir.path(), Reporter::silent(), lock::WhenBusy::Fail).unwrap();
    let count = Arc::new(AtomicUsize::new(0));
    let mut g = Graph::new();
    g.add(Node::new("a", Arc::new(Flaky(count.clone(), true))))
        .unwrap();
    let s = e.run(&g, &RunOptions::default()).unwrap();
    assert_eq!(s[0].status, NodeStatus::Failed);
    assert!(s[0].error.as_ref().unwrap().contains("boom"));
    assert_eq!(count.load(Ordering::SeqCst), 5);
    let mut g = Graph::new();
    g.add(Node::new("a", Arc::new(Flaky(count.clone(), false))))
        .unwrap();
    let s = e.run(&g, &RunOptions::default()).unwrap();
    assert_eq!((s[0].items_ran, s[0].items_cached), (1, 5));
}

#[test]
fn two_stores_give_identical_artefacts_and_gc_keeps_latest() {
    let f = fixture();
    let mut hashes = Vec::new();
    for _ in 0..2 {
        let dir = tempfile::tempdir().unwrap();
        let e = Engine::open(dir.path(), Reporter::silent(), lock::WhenBusy::Fail).unwrap();
        e.run(&graph(&f, 3.7, 5), &RunOptions::default()).unwrap();
        hashes.push(e.store.latest("a/items").unwrap().outputs["z"].hash);
        e.run(&graph(&f, 9.0, 5), &RunOptions::default()).unwrap();
        let rep = e.store.gc().unwrap();
        assert!(rep.runs >= 2 && rep.objects >= 2, "{rep:?}");
        let s = e.run(&graph(&f, 9.0, 5), &RunOptions::default()).unwrap();
        assert!(s.iter().all(|r| r.status == NodeStatus::Cached));
    }
    assert_eq!(hashes[0], hashes[1]);
}

#[test]
fn second_process_lock_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let _a = Engine::open(dir.path(), Reporter::silent(), lock::WhenBusy::Fail).unwrap();
    // flock is per open file description, so a second open in this process contends too.
    let b = Engine::open(dir.path(), Reporter::silent(), lock::WhenBusy::Fail);
    let msg = format!("{:#}", b.err().unwrap());
    assert!(msg.contains("another jawkit process"), "{msg}");
}

/// `graph` with a code fingerprint: `round` has `round_code`, one component per (name,
/// contents) pair; the other nodes have `lib-shared` with contents `shared`.
fn coded_graph(f: &Fixture, value: f64, shared: &str, round_code: &[(&str, &str)]) -> Graph {
    let code = |c: &[(&str, &str)]| -> Vec<(String, Hash)> {
        c.iter()
            .map(|(n, s)| (n.to_string(), Hash::of_bytes(s.as_bytes())))
            .collect()
    };
    let mut g = Graph::new();
    for n in graph(f, value, 2).nodes() {
        let n = n.clone();
        g.add(if n.stage_name() == "round" {
            n.with_code(code(round_code))
        } else {
            n.with_code(code(&[("lib-shared", shared)]))
        })
        .unwrap();
    }
    g
}

fn reasons_of(store: &Store, g: &Graph, node: &str) -> Vec<String> {
    let st = status(store, g).unwrap();
    match &st.iter().find(|s| s.node == node).unwrap().state {
        Staleness::Stale(r) => r.clone(),
        Staleness::UpToDate => vec![],
    }
}

#[test]
fn changed_code_component_reruns_the_node_names_it_and_cuts_off() {
    let dir = tempfile::tempdir().unwrap();
    let e = Engine::open(dir.path(), Reporter::silent(), lock::WhenBusy::Fail).unwrap();
    let f = fixture();
    let v1 = [("round.rs", "a"), ("lib-maths", "1")];
    e.run(&coded_graph(&f, 1.2, "v1", &v1), &RunOptions::default())
        .unwrap();
    let rec = e.store.latest("a/round").unwrap();
    assert_eq!(
        rec.code["lib-maths"],
        Hash::of_bytes(b"1"),
        "stored in the record"
    );
    let s = e
        .run(&coded_graph(&f, 1.2, "v1", &v1), &RunOptions::default())
        .unwrap();
    assert!(s.iter().all(|r| r.status == NodeStatus::Cached), "{s:?}");

    let v2 = [("round.rs", "a"), ("lib-maths", "2")];
    let g = coded_graph(&f, 1.2, "v1", &v2);
    assert_eq!(
        reasons_of(&e.store, &g, "a/round"),
        ["code changed: lib-maths"]
    );
    assert!(reasons_of(&e.store, &g, "a/source").is_empty());
    let lines = explain(&e.store, &g, "a/round").unwrap().join("\n");
    assert!(lines.contains("  - code changed: lib-maths"), "{lines}");
    assert!(
        lines.contains("code: 2 components: lib-maths, round.rs"),
        "{lines}"
    );
    // The rerun writes the same bytes, so `items` after it stays cached (early cutoff).
    let s = e.run(&g, &RunOptions::default()).unwrap();
    assert_eq!(
        statuses(&s),
        vec![
            ("source".into(), NodeStatus::Cached),
            ("round".into(), NodeStatus::Ran),
            ("items".into(), NodeStatus::Cached)
        ]
    );
    assert_eq!(f.round_runs.load(Ordering::SeqCst), 2);
    assert_eq!(f.item_runs.load(Ordering::SeqCst), 2, "items never reran");
}

#[test]
fn added_and_removed_code_components_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let e = Engine::open(dir.path(), Reporter::silent(), lock::WhenBusy::Fail).unwrap();
    let f = fixture();
    let before = [("round.rs", "a"), ("lib-old", "1")];
    e.run(&coded_graph(&f, 1.2, "v1", &before), &RunOptions::default())
        .unwrap();
    let after = coded_graph(&f, 1.2, "v1", &[("round.rs", "a"), ("lib-new", "1")]);
    assert_eq!(
        reasons_of(&e.store, &after, "a/round"),
        [
            "code changed: lib-new (a new dependency)",
            "code changed: lib-old (no longer a dependency)"
        ]
    );
    // Without any fingerprint the key differs too: an empty fingerprint is not a wildcard.
    let bare = reasons_of(&e.store, &graph(&f, 1.2, 2), "a/round");
    assert_eq!(
        bare[..2],
        [
            "code changed: lib-old (no longer a dependency)",
            "code changed: round.rs (no longer a dependency)"
        ]
    );
}

#[test]
fn a_record_from_before_fingerprints_reads_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let e = Engine::open(dir.path(), Reporter::silent(), lock::WhenBusy::Fail).unwrap();
    let f = fixture();
    e.run(&graph(&f, 1.2, 2), &RunOptions::default()).unwrap();
    // Rewrite the latest record of `round` as an older jawkit wrote it: no `code` field.
    let rec = e.store.latest("a/round").unwrap();
    let path = dir
        .path()
        .join("runs")
        .join(format!("{}.json", rec.key.hex()));
    let mut json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    json.as_object_mut().unwrap().remove("code").unwrap();
    std::fs::write(&path, serde_json::to_vec(&json).unwrap()).unwrap();
    assert!(e.store.latest("a/round").unwrap().code.is_empty());
    let g = coded_graph(&f, 1.2, "v1", &[("round.rs", "a")]);
    // `source` is stale too (it has a fingerprint now), which comes second.
    let r = reasons_of(&e.store, &g, "a/round");
    assert_eq!(
        r[0],
        "code changed: the latest run predates code fingerprints"
    );
    assert!(r[1].starts_with("it reads from `a/source`"), "{r:?}");
}

#[test]
fn a_stale_upstream_does_not_hide_a_node_s_own_code_change() {
    let dir = tempfile::tempdir().unwrap();
    let e = Engine::open(dir.path(), Reporter::silent(), lock::WhenBusy::Fail).unwrap();
    let f = fixture();
    e.run(
        &coded_graph(&f, 1.2, "v1", &[("lib-maths", "1")]),
        &RunOptions::default(),
    )
    .unwrap();
    let g = coded_graph(&f, 1.2, "v2", &[("lib-maths", "2")]);
    assert_eq!(
        reasons_of(&e.store, &g, "a/source"),
        ["code changed: lib-shared"]
    );
    let r = reasons_of(&e.store, &g, "a/round");
    assert_eq!(r.len(), 2, "{r:?}");
    assert_eq!(r[0], "code changed: lib-maths");
    assert!(r[1].starts_with("it reads from `a/source`"), "{r:?}");
}

/// Items with named key parts: item i's part `value` is i, but round(x) for item 1 (x: the
/// input's number); item 2 also has the part `input`, the input's content hash.
struct Parts;
/// The parameters of `parts`.
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
struct PartsParams {
    scale: f64,
}
impl Default for PartsParams {
    fn default() -> Self {
        PartsParams { scale: 1.0 }
    }
}
impl ParamSet for PartsParams {
    fn fields() -> Vec<Field> {
        vec![Field::new(
            "scale",
            Range::Any,
            "a parameter every item depends on",
        )]
    }
}
static PARTS: StageSpec = StageSpec {
    name: "parts",
    version: 1,
    doc: "items with named key parts",
    inputs: &[InputSpec {
        name: "x",
        doc: "a number",
        optional: false,
    }],
    params: Params::of::<PartsParams>(),
    outputs: &[OutputSpec {
        name: "z",
        kind: OutputKind::Table,
        doc: "",
    }],
};
impl Stage for Parts {
    fn spec(&self) -> &'static StageSpec {
        &PARTS
    }
    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        let x = col_f64(&cx.read_table("x")?, "x")?[0];
        let xh = cx.input_hash("x")?;
        let mut z = Vec::new();
        for i in 0..4usize {
            let value = if i == 1 { x.round() as usize } else { i };
            let mut parts = vec![(
                "value".to_string(),
                Hash::of_bytes(value.to_string().as_bytes()),
            )];
            if i == 2 {
                parts.push(("input".into(), xh));
            }
            let mut h = jawkit_engine::hash::KeyHasher::new("parts");
            for (_, ph) in &parts {
                h.hash(ph);
            }
            let item = Item {
                id: format!("item {i}"),
                key: h.finish(),
            };
            let (b, _) = cx.item_with_parts(&item, &parts, || {
                TableBuilder::new().f64("z", vec![value as f64]).build()
            })?;
            z.extend(col_f64(&b, "z")?);
        }
        cx.write_table("z", &TableBuilder::new().f64("z", z).build()?)
    }
}

fn parts_graph(value: f64, scale: f64, code: &str) -> Graph {
    let mut g = Graph::new();
    let mut p = serde_json::Map::new();
    p.insert("value".into(), value.into());
    g.add(Node::new("a", Arc::new(Source_)).with_params(p))
        .unwrap();
    let mut p = serde_json::Map::new();
    p.insert("scale".into(), scale.into());
    let code = vec![("lib-parts".to_string(), Hash::of_bytes(code.as_bytes()))];
    g.add(
        Node::new("a", Arc::new(Parts))
            .input("x", Binding::output("a/source", "x"))
            .with_params(p)
            .with_code(code),
    )
    .unwrap();
    g
}

/// The (item, reason) pairs of the `parts` node's line of a run.
fn reruns(s: &[RunSummary]) -> Vec<(String, String)> {
    let line = s.iter().find(|r| r.stage == "parts").unwrap();
    line.reruns
        .iter()
        .map(|r| (r.item.clone(), r.reason.clone()))
        .collect()
}

#[test]
fn items_with_parts_say_which_part_made_them_rerun() {
    let dir = tempfile::tempdir().unwrap();
    let e = Engine::open(dir.path(), Reporter::silent(), lock::WhenBusy::Fail).unwrap();
    let run = |g: &Graph| e.run(g, &RunOptions::default()).unwrap();
    let s = run(&parts_graph(1.0, 1.0, "v1"));
    assert_eq!(reruns(&s).len(), 4);
    assert!(
        reruns(&s)
            .iter()
            .all(|(_, r)| r == "no earlier run of this node")
    );
    // The input changes but rounds alike: only item 2, which names it, reruns.
    let s = run(&parts_graph(1.2, 1.0, "v1"));
    assert_eq!(reruns(&s), [("item 2".into(), "`input` changed".into())]);
    // It rounds differently: item 1's own part changes too.
    let s = run(&parts_graph(2.0, 1.0, "v1"));
    assert_eq!(
        reruns(&s),
        [
            ("item 1".into(), "`value` changed".into()),
            ("item 2".into(), "`input` changed".into())
        ]
    );
    // A parameter every item reads: each reruns, naming the parameter.
    let s = run(&parts_graph(2.0, 3.0, "v1"));
    assert_eq!(reruns(&s).len(), 4);
    assert!(
        reruns(&s)[0].1.contains("parameter `scale` changed"),
        "{:?}",
        reruns(&s)
    );
    // The code: items are keyed by it too, so none computed by the old code is served.
    let g = parts_graph(2.0, 3.0, "v2");
    let s = run(&g);
    assert_eq!(reruns(&s).len(), 4);
    assert_eq!(reruns(&s)[3].1, "code changed: lib-parts");
    // explain lists them from the run record, grouped by reason; a cached rerun lists none.
    let lines = explain(&e.store, &g, "a/parts").unwrap().join("\n");
    assert!(lines.contains("items run in it: 4 of 4"), "{lines}");
    assert!(
        lines.contains("item 0 … item 3 (4): code changed: lib-parts"),
        "{lines}"
    );
    assert!(reruns(&run(&g)).is_empty());
}

#[test]
fn reasons_group_consecutive_items() {
    let r = |i: &str, why: &str| ItemRan {
        item: i.into(),
        reason: why.into(),
    };
    let lines = group_reasons(&[r("f1", "a"), r("f2", "a"), r("f3", "b"), r("f4", "a")]);
    assert_eq!(lines, ["f1 … f2 (2): a", "f3: b", "f4: a"]);
    assert!(group_reasons(&[]).is_empty());
}

/// Writes `[1]` and warns about its (absent) input.
struct Warns;
static WARNS: StageSpec = StageSpec {
    name: "warns",
    version: 1,
    doc: "warns",
    inputs: &[],
    params: Params::NONE,
    outputs: &[OutputSpec {
        name: "x",
        kind: OutputKind::Table,
        doc: "one number",
    }],
};
impl Stage for Warns {
    fn spec(&self) -> &'static StageSpec {
        &WARNS
    }
    fn run(&self, cx: &mut Context<'_>) -> Result<()> {
        cx.warn("input.txt: 2 of 9 rows are blank");
        cx.write_table("x", &TableBuilder::new().f64("x", vec![1.0]).build()?)
    }
}

#[test]
fn warnings_are_kept_in_the_run_record_and_given_again_when_cached() {
    let dir = tempfile::tempdir().unwrap();
    let e = Engine::open(dir.path(), Reporter::silent(), lock::WhenBusy::Fail).unwrap();
    let mut g = Graph::new();
    g.add(Node::new("a", Arc::new(Warns))).unwrap();
    let want = vec!["input.txt: 2 of 9 rows are blank".to_string()];
    for status in [NodeStatus::Ran, NodeStatus::Cached] {
        let s = e.run(&g, &RunOptions::default()).unwrap();
        assert_eq!(s[0].status, status);
        assert_eq!(s[0].warnings, want, "{status:?}");
    }
    assert_eq!(e.store.latest("a/warns").unwrap().warnings, want);
}
