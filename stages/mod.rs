//! The pipeline's stages, one file each. A stage file declares what the stage reads, which
//! parameters it takes and what it writes, and calls into the crates under `src/` for the work.
//! [`crate::pipeline`] wires them into a graph per actor.
//!
//! The pattern of a stage file (`bounds.rs` is the shortest example):
//! - a type `<Name>Stage` and a `static SPEC: StageSpec` declaring inputs, outputs and
//!   `params: Params::of::<NameParams>()` (or `Params::NONE`);
//! - `NameParams`: a serde struct (`deny_unknown_fields, default`) with `Default` and a
//!   `ParamSet` impl listing each field's range and doc; the engine checks a workflow's values
//!   against it at load time, and `run` reads them with `cx.params::<NameParams>()?`;
//! - `run` reads its inputs with the readers of `jawkit_tables::<table>`, calls the crates for
//!   the work, and writes its outputs with the writers of `jawkit_tables` (a table no other
//!   stage reads may be written in the stage file);
//! - no stage file names another stage (`super::` appears only in tests); a decision worth
//!   testing goes into a crate, with its test.

use std::sync::Arc;

use jawkit_engine::Stage;

pub mod bounds;
pub mod calibration;
pub mod capture;
pub mod compare;
pub mod evaluation;
pub mod import;
pub mod log;
pub mod nlpca;
pub mod pca;
pub mod reduction;
pub mod relative;
pub mod report;
pub mod simulate;
pub mod smoothing;
pub mod synchronisation;
pub mod tracking;
pub mod tracking_truth;

/// Every stage, in pipeline order.
pub fn all() -> Vec<Arc<dyn Stage>> {
    vec![
        Arc::new(simulate::SimulateStage),
        Arc::new(capture::CaptureStage),
        Arc::new(calibration::CalibrationStage),
        Arc::new(synchronisation::SynchronisationStage),
        Arc::new(tracking::TrackingStage),
        Arc::new(smoothing::SmoothingStage),
        Arc::new(tracking_truth::TrackingTruthStage),
        Arc::new(import::ImportStage),
        Arc::new(relative::RelativeStage),
        Arc::new(log::LogStage),
        Arc::new(pca::PcaStage),
        Arc::new(nlpca::NlpcaStage),
        Arc::new(reduction::ReductionStage),
        Arc::new(bounds::BoundsStage),
        Arc::new(evaluation::EvaluationStage),
        Arc::new(report::ReportStage),
        Arc::new(compare::CompareStage),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The defaults as JSON literals before the parameters were typed: the resolved parameters
    /// enter every key, so the typed defaults must give the same JSON values.
    const DEFAULTS_BEFORE: &[(&str, &str, &str)] = &[
        ("simulate", "preset", "\"actor-a\""),
        ("simulate", "frames", "833"),
        ("simulate", "seed", "1"),
        ("simulate", "size", "[640, 360]"),
        ("simulate", "subframe", "true"),
        ("simulate", "video", "\"frames\""),
        ("synchronisation", "chunk", "64"),
        ("synchronisation", "gamma", "2.2"),
        ("tracking", "mode", "\"fast\""),
        ("tracking", "backend", "\"auto\""),
        ("tracking", "lambda", "0.4"),
        ("tracking", "rounds", "1"),
        ("tracking", "refine", "true"),
        ("tracking", "backward", "true"),
        ("smoothing", "upper", "30"),
        ("smoothing", "lower", "2"),
        ("smoothing", "gap_upper", "\"linear\""),
        ("smoothing", "gap_lower", "\"hermite\""),
        ("smoothing", "velocity_frames", "3"),
        ("smoothing", "lower_relative", "false"),
        ("smoothing", "velocity_min_weight", "0.15"),
        ("smoothing", "min_curvature_upper", "0.4"),
        ("smoothing", "min_curvature_lower", "0.25"),
        ("smoothing", "lambda", "0.4"),
        ("smoothing", "bite_below_px", "200"),
        ("smoothing", "bite_snap_mm", "1.5"),
        ("nlpca", "max_k", "6"),
        ("nlpca", "seeds", "[1, 2, 3, 4, 5]"),
        ("nlpca", "other_k_seeds", "1"),
        ("nlpca", "nu_candidates", "[0.01, 0.001, 0.0001]"),
        ("nlpca", "holdout_every", "5"),
        ("nlpca", "iterations", "3000"),
        ("nlpca", "rotation_lever", "\"mesh\""),
        ("nlpca", "optimiser", "\"lbfgs\""),
        ("nlpca", "start", "\"chain\""),
        ("nlpca", "chain_nu", "0.0001"),
        ("nlpca", "bound", "\"pca\""),
        ("nlpca", "input_map", "\"moments\""),
        ("nlpca", "rig_start", "\"random\""),
        ("nlpca", "grow_last", "\"new\""),
        ("nlpca", "refine_iterations", "1000"),
        ("nlpca", "refine_slack", "0.02"),
        ("reduction", "part_iterations", "3000"),
        ("reduction", "refine_hidden", "24"),
        ("reduction", "refine_nu", "0.000001"),
        ("reduction", "refine_iterations", "2000"),
        ("reduction", "parts_fit_iterations", "1000"),
        ("reduction", "parts_fit_hidden", "12"),
        ("reduction", "parts_fit_nu", "0.0"),
        ("bounds", "alpha", "0.23"),
        ("evaluation", "synthesis_poses", "1000"),
        ("evaluation", "synthesis_seed", "1"),
        ("evaluation", "mode_steps", "41"),
    ];

    #[test]
    fn typed_defaults_are_the_json_of_before_and_pass_their_own_check() {
        let mut seen = Vec::new();
        for st in all() {
            let sp = st.spec();
            let declared = sp.declared_params();
            let obj: serde_json::Map<String, serde_json::Value> = declared
                .iter()
                .map(|p| (p.name.to_string(), p.default.clone()))
                .collect();
            sp.check_params(&serde_json::Value::Object(obj))
                .unwrap_or_else(|e| panic!("{}: {e:#}", sp.name));
            for p in declared {
                seen.push((sp.name, p.name, p.default));
            }
        }
        let want: Vec<(&str, &str, serde_json::Value)> = DEFAULTS_BEFORE
            .iter()
            .map(|(s, n, d)| (*s, *n, serde_json::from_str(d).unwrap()))
            .collect();
        assert_eq!(seen, want);
        // Same canonical text too (integers stay integers, floats floats).
        for ((_, _, a), (_, _, b)) in seen.iter().zip(&want) {
            assert_eq!(a.to_string(), b.to_string());
        }
    }

    #[test]
    fn the_issue_examples_are_refused_with_key_and_range() {
        let check = |stage: &str, key: &str, v: serde_json::Value| {
            let st = all().into_iter().find(|s| s.spec().name == stage).unwrap();
            let mut obj = serde_json::Map::new();
            obj.insert(key.to_string(), v);
            st.spec()
                .check_params(&serde_json::Value::Object(obj))
                .unwrap_err()
                .to_string()
        };
        let e = check("nlpca", "iterations", serde_json::json!(0));
        assert!(
            e.contains("params.nlpca.iterations = 0 is out of range: expected ≥ 1"),
            "{e}"
        );
        let e = check("synchronisation", "gamma", serde_json::json!(0));
        assert!(
            e.contains("params.synchronisation.gamma = 0 is out of range: expected > 0"),
            "{e}"
        );
        let e = check("nlpca", "rotation_lever", serde_json::json!("bone"));
        assert!(e.contains("`mesh` or > 0"), "{e}");
        let e = check("nlpca", "rotation_lever", serde_json::json!(-1));
        assert!(e.contains("out of range"), "{e}");
    }
}
