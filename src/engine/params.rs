//! Typed stage parameters: a stage declares a serde struct, the engine keeps its declarations
//! (name, default, doc, range) and refuses a wrong type or an out-of-range value before any
//! stage runs.
//!
//! A stage's parameter struct derives `Serialize`, `Deserialize` (with
//! `#[serde(deny_unknown_fields, default)]`) and `Default`, and implements [`ParamSet`], which
//! lists each field's doc and [`Range`] in declaration order. [`Params::of`] turns it into the
//! two function pointers that [`crate::StageSpec`] keeps, so the engine stays generic.

use anyhow::{Result, anyhow, bail};
use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value;

/// A stage's parameter struct.
pub trait ParamSet: Serialize + DeserializeOwned + Default {
    /// Every field, in the struct's declaration order (the serialised field order).
    fn fields() -> Vec<Field>;
}

/// One field of a parameter struct: its doc and valid range.
#[derive(Clone, Debug)]
pub struct Field {
    /// The field name (`params.<stage>.<name>`).
    pub name: &'static str,
    /// The valid values.
    pub range: Range,
    /// What it means, with units.
    pub doc: &'static str,
}

impl Field {
    /// A field.
    pub fn new(name: &'static str, range: Range, doc: &'static str) -> Self {
        Field { name, range, doc }
    }
}

/// The valid values of one parameter, checked on its JSON value after the type has been.
#[derive(Clone, Debug, PartialEq)]
pub enum Range {
    /// Any value of the type.
    Any,
    /// A number `lo ≤ x ≤ hi` (or `<` where the bound is open); infinite bounds are absent.
    Number {
        /// Lower bound.
        lo: f64,
        /// Whether `lo` itself is excluded.
        lo_open: bool,
        /// Upper bound.
        hi: f64,
    },
    /// One of these strings.
    OneOf(&'static [&'static str]),
    /// A list of at least `min_len` values, each in the inner range.
    List {
        /// Fewest elements.
        min_len: usize,
        /// The range of each element.
        each: Box<Range>,
    },
    /// Either range.
    Either(Box<Range>, Box<Range>),
}

impl Range {
    /// A number `≥ lo`.
    pub fn at_least(lo: f64) -> Range {
        Range::Number {
            lo,
            lo_open: false,
            hi: f64::INFINITY,
        }
    }

    /// A number in `[lo, hi]`.
    pub fn between(lo: f64, hi: f64) -> Range {
        Range::Number {
            lo,
            lo_open: false,
            hi,
        }
    }

    /// A finite number `> 0`.
    pub fn positive() -> Range {
        Range::Number {
            lo: 0.0,
            lo_open: true,
            hi: f64::INFINITY,
        }
    }

    /// A non-empty list whose elements are each in `each`.
    pub fn each(each: Range) -> Range {
        Range::List {
            min_len: 1,
            each: Box::new(each),
        }
    }

    /// This range or `other`.
    pub fn or(self, other: Range) -> Range {
        Range::Either(Box::new(self), Box::new(other))
    }

    /// Whether a JSON value (already of the right type) is in the range.
    pub fn admits(&self, v: &Value) -> bool {
        match self {
            Range::Any => true,
            Range::Number { lo, lo_open, hi } => v.as_f64().is_some_and(|x| {
                x.is_finite() && (if *lo_open { x > *lo } else { x >= *lo }) && x <= *hi
            }),
            Range::OneOf(names) => v.as_str().is_some_and(|s| names.contains(&s)),
            Range::List { min_len, each } => v
                .as_array()
                .is_some_and(|a| a.len() >= *min_len && a.iter().all(|x| each.admits(x))),
            Range::Either(a, b) => a.admits(v) || b.admits(v),
        }
    }

    /// The range in words, for the README and error messages (e.g. `≥ 1`, `0 < x ≤ 10`).
    pub fn text(&self) -> String {
        match self {
            Range::Any => "any".into(),
            Range::Number { lo, lo_open, hi } => {
                let lo_s = if *lo_open { "> " } else { "≥ " };
                match (lo.is_finite(), hi.is_finite()) {
                    (true, false) => format!("{lo_s}{lo}"),
                    (false, true) => format!("≤ {hi}"),
                    (true, true) => {
                        format!("{lo} {} x ≤ {hi}", if *lo_open { "<" } else { "≤" })
                    }
                    (false, false) => "a finite number".into(),
                }
            }
            Range::OneOf(names) => {
                let q: Vec<String> = names.iter().map(|n| format!("`{n}`")).collect();
                q.join(" or ")
            }
            Range::List { min_len, each } => {
                let n = if *min_len == 1 {
                    "a non-empty list".to_string()
                } else {
                    format!("a list of ≥ {min_len}")
                };
                match **each {
                    Range::Any => n,
                    _ => format!("{n}, each {}", each.text()),
                }
            }
            Range::Either(a, b) => format!("{} or {}", a.text(), b.text()),
        }
    }
}

/// A declared parameter, as the engine keeps it.
#[derive(Clone, Debug)]
pub struct ParamSpec {
    /// Name, set in workflow.yaml as `params.<stage>.<name>`.
    pub name: &'static str,
    /// The default, as the parameter struct's `Default` serialises it.
    pub default: Value,
    /// What it means, with units.
    pub doc: &'static str,
    /// The valid range in words.
    pub range: String,
}

/// What a [`crate::StageSpec`] keeps of a parameter struct: its declarations and its check.
#[derive(Clone, Copy)]
pub struct Params {
    /// The declared parameters, in declaration order.
    pub declared: fn() -> Vec<ParamSpec>,
    /// Checks resolved parameters (defaults merged with the user's values): the error names
    /// the key and its range, without the stage name.
    pub validate: fn(&Value) -> Result<()>,
}

impl std::fmt::Debug for Params {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let names: Vec<&str> = (self.declared)().iter().map(|p| p.name).collect();
        f.debug_struct("Params").field("declared", &names).finish()
    }
}

/// The parameter struct of a stage that takes none.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoParams {}

impl ParamSet for NoParams {
    fn fields() -> Vec<Field> {
        Vec::new()
    }
}

impl Params {
    /// The declarations and check of a parameter struct.
    pub const fn of<P: ParamSet>() -> Params {
        Params {
            declared: declared::<P>,
            validate: validate::<P>,
        }
    }

    /// No parameters.
    pub const NONE: Params = Params::of::<NoParams>();
}

/// The defaults of `P` as a JSON object.
fn defaults<P: ParamSet>() -> serde_json::Map<String, Value> {
    match serde_json::to_value(P::default()) {
        Ok(Value::Object(m)) => m,
        other => panic!("a parameter struct must serialise to a JSON object, not {other:?}"),
    }
}

/// The declarations of `P`. Panics when `P::fields` disagrees with the struct's fields: that is
/// a programming error, which the stage-declaration test catches.
fn declared<P: ParamSet>() -> Vec<ParamSpec> {
    let d = defaults::<P>();
    let fields = P::fields();
    let names: Vec<&str> = fields.iter().map(|f| f.name).collect();
    let keys: Vec<&str> = d.keys().map(String::as_str).collect();
    let mut sorted = names.clone();
    sorted.sort_unstable();
    assert_eq!(
        sorted,
        keys,
        "{}: fields() must list every field of the struct once",
        std::any::type_name::<P>()
    );
    fields
        .into_iter()
        .map(|f| ParamSpec {
            name: f.name,
            default: d[f.name].clone(),
            doc: f.doc,
            range: f.range.text(),
        })
        .collect()
}

/// Checks each given value alone (so that the error names its key), then the whole.
fn validate<P: ParamSet>(v: &Value) -> Result<()> {
    let given = v
        .as_object()
        .ok_or_else(|| anyhow!("parameters must be a map, not {v}"))?;
    let d = defaults::<P>();
    let fields = P::fields();
    for (k, val) in given {
        let Some(f) = fields.iter().find(|f| f.name == k) else {
            let known: Vec<&str> = fields.iter().map(|f| f.name).collect();
            bail!(
                "{k} is not a parameter (its parameters: {})",
                if known.is_empty() {
                    "none".to_string()
                } else {
                    known.join(", ")
                }
            );
        };
        let mut probe = d.clone();
        probe.insert(k.clone(), val.clone());
        if let Err(e) = serde_json::from_value::<P>(Value::Object(probe)) {
            bail!("{k} = {val}: {e}; expected {}", f.range.text());
        }
        if !f.range.admits(val) {
            bail!("{k} = {val} is out of range: expected {}", f.range.text());
        }
    }
    serde_json::from_value::<P>(v.clone()).map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

/// Deserialises resolved parameters into `P`.
pub fn parse<P: ParamSet>(v: &Value) -> Result<P> {
    serde_json::from_value(v.clone()).map_err(|e| anyhow!("{e}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;
    use serde_json::json;

    #[derive(Serialize, Deserialize)]
    #[serde(deny_unknown_fields, default)]
    struct Toy {
        n: u32,
        rate: f64,
        seeds: Vec<u64>,
        mode: String,
    }

    impl Default for Toy {
        fn default() -> Self {
            Toy {
                n: 3,
                rate: 0.5,
                seeds: vec![1, 2],
                mode: "fast".into(),
            }
        }
    }

    impl ParamSet for Toy {
        fn fields() -> Vec<Field> {
            vec![
                Field::new("n", Range::at_least(1.0), "count"),
                Field::new("rate", Range::positive(), "rate"),
                Field::new("seeds", Range::each(Range::Any), "seeds"),
                Field::new("mode", Range::OneOf(&["fast", "slow"]), "mode"),
            ]
        }
    }

    #[test]
    fn declares_defaults_in_order_with_ranges() {
        let d = (Params::of::<Toy>().declared)();
        let names: Vec<&str> = d.iter().map(|p| p.name).collect();
        assert_eq!(names, ["n", "rate", "seeds", "mode"]);
        assert_eq!(d[0].default, json!(3));
        assert_eq!(d[1].default, json!(0.5));
        assert_eq!(d[2].default, json!([1, 2]));
        assert_eq!(d[0].range, "≥ 1");
        assert_eq!(d[1].range, "> 0");
        assert_eq!(d[3].range, "`fast` or `slow`");
    }

    #[test]
    fn refuses_wrong_types_and_out_of_range_values_by_key() {
        let v = (Params::of::<Toy>().validate)(&json!({"n": 2, "mode": "slow"}));
        assert!(v.is_ok(), "{v:?}");
        for (bad, want) in [
            (json!({"n": 0}), "n = 0 is out of range: expected ≥ 1"),
            (json!({"n": "x"}), "n = \"x\": invalid type"),
            (
                json!({"rate": 0.0}),
                "rate = 0.0 is out of range: expected > 0",
            ),
            (json!({"seeds": []}), "seeds = [] is out of range"),
            (json!({"mode": "odd"}), "expected `fast` or `slow`"),
            (json!({"other": 1}), "other is not a parameter"),
        ] {
            let e = (Params::of::<Toy>().validate)(&bad)
                .unwrap_err()
                .to_string();
            assert!(e.contains(want), "{bad}: {e}");
        }
    }

    #[test]
    fn range_text_and_bounds() {
        let r = Range::between(1.0, 6.0);
        assert_eq!(r.text(), "1 ≤ x ≤ 6");
        assert!(r.admits(&json!(1)) && r.admits(&json!(6)) && !r.admits(&json!(7)));
        let e = Range::OneOf(&["mesh"]).or(Range::positive());
        assert!(e.admits(&json!("mesh")) && e.admits(&json!(2.5)) && !e.admits(&json!(-1)));
        assert!(!Range::positive().admits(&json!(f64::NAN)));
        assert_eq!(e.text(), "`mesh` or > 0");
    }
}
