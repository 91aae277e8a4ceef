use super::*;
use crate::Pca;
use crate::nlpca::init;

/// n samples of a smooth 2-parameter surface in `d` dimensions, with small seeded noise.
fn surface(n: usize, d: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let u = rng.random::<f64>() * 2.0 - 1.0;
            let v = rng.random::<f64>() * 2.0 - 1.0;
            (0..d)
                .map(|j| {
                    let j = j as f64;
                    (u * (1.0 + 0.3 * j)).sin() * 3.0
                        + 1.5 * v * (0.7 * j).cos()
                        + 0.3 * u * v
                        + 0.001 * (rng.random::<f64>() - 0.5)
                })
                .collect()
        })
        .collect()
}

/// Points along a circular arc of 150 degrees and radius 10 in a tilted plane of 6-D space.
fn arc(n: usize) -> Vec<[f64; 6]> {
    let e1 = [0.5, 0.5, 0.5, 0.5, 0.0, 0.0];
    let e2 = [0.5, -0.5, 0.0, 0.0, 0.5, -0.5];
    let half = 75f64.to_radians();
    (0..n)
        .map(|i| {
            let t = -half + 2.0 * half * i as f64 / (n - 1) as f64;
            let mut p = [0.0; 6];
            for j in 0..6 {
                p[j] = 10.0 * (t.cos() * e1[j] + t.sin() * e2[j]) + j as f64;
            }
            p
        })
        .collect()
}

fn max_error<R: AsRef<[f64]>>(data: &[R], f: impl Fn(&[f64]) -> Vec<f64>) -> f64 {
    data.iter()
        .map(|x| {
            let y = f(x.as_ref());
            x.as_ref()
                .iter()
                .zip(&y)
                .map(|(a, b)| (a - b) * (a - b))
                .sum::<f64>()
                .sqrt()
        })
        .fold(0.0, f64::max)
}

fn check_gradient(k: usize, h: usize) {
    let lay = Layout { d: 4, h, k };
    let data = surface(15, 4, 3);
    let mut batch = TiledObjective::new(
        lay,
        &data
            .iter()
            .map(|r| r.iter().map(|v| v * 0.2).collect())
            .collect::<Vec<_>>(),
        0.01,
    );
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let w: Vec<f64> = (0..lay.len()).map(|_| rng.random::<f64>() - 0.5).collect();
    let mut g = vec![0.0; w.len()];
    let f0 = batch.evaluate(&w, Some(&mut g));
    assert!((f0 - batch.evaluate(&w, None)).abs() == 0.0);
    let gmax = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let step = 1e-6;
    for i in 0..w.len() {
        let mut wp = w.clone();
        wp[i] += step;
        let fp = batch.evaluate(&wp, None);
        wp[i] -= 2.0 * step;
        let fm = batch.evaluate(&wp, None);
        let fd = (fp - fm) / (2.0 * step);
        assert!(
            (fd - g[i]).abs() < 1e-7 * gmax.max(1.0),
            "k = {k}, parameter {i}: analytic {} vs central difference {fd}",
            g[i]
        );
    }
}

#[test]
fn gradient_matches_central_differences() {
    check_gradient(1, 3);
    check_gradient(2, 5);
    check_gradient(3, 4);
}

#[test]
fn hierarchical_error_is_the_sum_of_subnet_errors() {
    // E_H = E_1 + E_12 + E_123 + 0.01 E_23, each computed here independently with decode().
    let data = surface(40, 4, 5);
    let mut cfg = NlpcaConfig::new(3);
    cfg.iterations = 30;
    let m = Nlpca::train(&data, &cfg).unwrap();
    let err = |mask: &[bool]| -> f64 {
        data.iter()
            .map(|x| {
                let mut c = m.encode(x).unwrap();
                for (c, keep) in c.iter_mut().zip(mask) {
                    if !keep {
                        *c = 0.0;
                    }
                }
                let y = m.decode(&c).unwrap();
                0.5 * x
                    .iter()
                    .zip(&y)
                    .zip(m.scale())
                    .map(|((a, b), s)| ((a - b) * s).powi(2))
                    .sum::<f64>()
            })
            .sum()
    };
    let e = [
        err(&[true, false, false]),
        err(&[true, true, false]),
        err(&[true, true, true]),
        err(&[false, true, true]),
    ];
    for (a, b) in e.iter().zip(&m.report.subnet_errors) {
        assert!(
            (a - b).abs() < 1e-9 * b.max(1e-3),
            "{e:?} vs {:?}",
            m.report.subnet_errors
        );
    }
    let eh = e[0] + e[1] + e[2] + TAIL_WEIGHT * e[3];
    assert!((eh - m.report.hierarchical_error).abs() < 1e-9 * eh);
    let p = m.to_params();
    let penalty = 0.001 * p.weights.iter().map(|w| w * w).sum::<f64>();
    assert!((penalty - m.report.weight_penalty).abs() < 1e-12);
}

#[test]
fn nlpca1_follows_an_arc_that_pca1_cannot() {
    let data = arc(120);
    let pca = Pca::fit(&data).unwrap();
    let pca_max = max_error(&data, |x| pca.reconstruct(x, 1).unwrap());
    let mut cfg = NlpcaConfig::fast(1);
    cfg.iterations = 1000;
    let m = Nlpca::train(&data, &cfg).unwrap();
    let nl_max = max_error(&data, |x| m.reconstruct(x).unwrap());
    assert!(
        nl_max < 0.25 * pca_max,
        "NLPCA-1 max error {nl_max} vs PCA-1 {pca_max}"
    );
}

#[test]
fn same_seed_same_bits_other_seed_other_model() {
    let data = surface(60, 5, 9);
    let mut cfg = NlpcaConfig::new(2);
    cfg.iterations = 60;
    let a = Nlpca::train(&data, &cfg).unwrap();
    let b = Nlpca::train(&data, &cfg).unwrap();
    assert_eq!(a.to_params(), b.to_params());
    assert_eq!(a.report, b.report);
    let parallel = Nlpca::train_all(
        &data,
        &[
            cfg.clone(),
            NlpcaConfig {
                seed: 1,
                ..cfg.clone()
            },
        ],
    );
    assert_eq!(parallel[0].as_ref().unwrap().to_params(), a.to_params());
    let c = parallel[1].as_ref().unwrap();
    assert_ne!(c.to_params().weights, a.to_params().weights);
    // The conjugate-gradient path is deterministic too.
    cfg.optimiser = Optimiser::ConjugateGradient;
    cfg.iterations = 20;
    let a = Nlpca::train(&data, &cfg).unwrap();
    let b = Nlpca::train(&data, &cfg).unwrap();
    assert_eq!(a.to_params(), b.to_params());
}

#[test]
fn hierarchy_keeps_the_first_component_of_smaller_models() {
    // 600 iterations: at 300, 3 of 10 weight seeds of the k = 2 model are still on the plateau
    // where component 2 explains nothing (with the old and the new evaluation code alike).
    let data = surface(150, 4, 21);
    let mut cfg = NlpcaConfig::new(1);
    cfg.iterations = 600;
    let m1 = Nlpca::train(&data, &cfg).unwrap();
    cfg.components = 2;
    let m2 = Nlpca::train(&data, &cfg).unwrap();
    let (e1_k1, e1_k2) = (m1.report.subnet_errors[0], m2.report.subnet_errors[0]);
    assert!(
        (e1_k2 - e1_k1).abs() < 0.25 * e1_k1,
        "E_1 of the k = 2 model {e1_k2} vs the k = 1 model {e1_k1}"
    );
    // Adding the second component explains more.
    assert!(
        m2.report.subnet_errors[1] < 0.5 * m2.report.subnet_errors[0],
        "{:?} {:?}",
        m1.report,
        m2.report
    );
}

#[test]
fn sign_convention_and_flip() {
    let data = surface(50, 4, 2);
    let mut cfg = NlpcaConfig::new(2);
    cfg.iterations = 50;
    let mut m = Nlpca::train(&data, &cfg).unwrap();
    for j in 0..2 {
        let jac = m.decoder_jacobian_at_zero(j);
        let largest = jac
            .iter()
            .copied()
            .max_by(|a, b| a.abs().total_cmp(&b.abs()))
            .unwrap();
        assert!(largest > 0.0);
    }
    let x = &data[7];
    let (c, y) = (m.encode(x).unwrap(), m.reconstruct(x).unwrap());
    m.flip_component(1);
    let (c2, y2) = (m.encode(x).unwrap(), m.reconstruct(x).unwrap());
    assert_eq!(c2[0], c[0]);
    assert_eq!(c2[1], -c[1]);
    assert_eq!(y, y2);
}

#[test]
fn params_round_trip_and_validation() {
    let data = surface(30, 3, 4);
    let mut cfg = NlpcaConfig::new(2);
    cfg.iterations = 20;
    let m = Nlpca::train(&data, &cfg).unwrap();
    let p = m.to_params();
    assert_eq!(p.layer_sizes, vec![3, 6, 2, 6, 3]);
    let back = Nlpca::from_params(&p).unwrap();
    for x in &data {
        assert_eq!(back.encode(x).unwrap(), m.encode(x).unwrap());
        assert_eq!(back.reconstruct(x).unwrap(), m.reconstruct(x).unwrap());
    }
    let mut bad = p.clone();
    bad.weights.pop();
    assert!(Nlpca::from_params(&bad).is_err());
    bad = p.clone();
    bad.layer_sizes = vec![3, 6, 2, 5, 3];
    assert!(Nlpca::from_params(&bad).is_err());
    assert!(m.decode(&[0.0]).is_err());
    assert!(m.encode(&[0.0, 1.0]).is_err());
    assert!(Nlpca::train(&data, &NlpcaConfig::new(0)).is_err());
    let flat = vec![vec![1.0, 1.0], vec![1.0, 1.0]];
    assert!(Nlpca::train(&flat, &NlpcaConfig::new(1)).is_err());
    let ragged = vec![vec![1.0, 1.0], vec![1.0]];
    let err = Nlpca::train(&ragged, &NlpcaConfig::new(1)).unwrap_err();
    assert!(err.to_string().contains("row 1"), "{err}");
}

#[test]
fn decoder_vjp_matches_central_differences() {
    check_decoder_vjp(None);
    check_decoder_vjp(Some(mixing(3)));
}

/// A seeded invertible d × d map with cross terms (upper triangular, diagonal 1..2).
fn mixing(d: usize) -> Vec<f64> {
    (0..d * d)
        .map(|i| {
            let (r, c) = (i / d, i % d);
            match r.cmp(&c) {
                std::cmp::Ordering::Equal => 1.0 + 0.3 * r as f64,
                std::cmp::Ordering::Less => ((i as f64) * 0.77).sin(),
                std::cmp::Ordering::Greater => 0.0,
            }
        })
        .collect()
}

/// The decoder's vector–Jacobian product against central differences, with the input map
/// `map` (None: Scholz's one factor).
fn check_decoder_vjp(map: Option<Vec<f64>>) {
    let data = surface(20, 3, 8);
    let mut cfg = NlpcaConfig::new(2);
    cfg.iterations = 20;
    cfg.input_map = map;
    let mut m = Nlpca::train(&data, &cfg).unwrap();
    let codes: Vec<Vec<f64>> = data.iter().map(|x| m.encode(x).unwrap()).collect();
    // L = Σ_n u_n · Φ_gen(c_n) for fixed u_n, so ∂L/∂y_n = u_n.
    let upstream: Vec<Vec<f64>> = (0..data.len())
        .map(|n| (0..3).map(|o| ((n * 3 + o) as f64 * 0.37).sin()).collect())
        .collect();
    let loss = |m: &Nlpca| -> f64 {
        codes
            .iter()
            .zip(&upstream)
            .map(|(c, u)| {
                m.decode(c)
                    .unwrap()
                    .iter()
                    .zip(u)
                    .map(|(y, u)| y * u)
                    .sum::<f64>()
            })
            .sum()
    };
    let g = m.decoder_vjp(&codes, &upstream).unwrap();
    let p0 = m.decoder_params().to_vec();
    let gmax = g.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for i in 0..p0.len() {
        let step = 1e-6;
        let mut p = p0.clone();
        p[i] += step;
        m.set_decoder_params(&p).unwrap();
        let lp = loss(&m);
        p[i] -= 2.0 * step;
        m.set_decoder_params(&p).unwrap();
        let lm = loss(&m);
        let fd = (lp - lm) / (2.0 * step);
        assert!(
            (fd - g[i]).abs() < 1e-6 * gmax,
            "param {i}: {} vs {fd}",
            g[i]
        );
    }
}

#[test]
fn fine_tuning_the_decoder_recovers_a_perturbed_decoder() {
    // Targets made by the model's own decoder, so a perfect fit exists; perturb the decoder
    // and let fine-tuning (without weight decay) find its way back.
    let data = surface(60, 3, 12);
    let mut cfg = NlpcaConfig::new(2);
    cfg.iterations = 40;
    let mut m = Nlpca::train(&data, &cfg).unwrap();
    let codes: Vec<Vec<f64>> = data.iter().map(|x| m.encode(x).unwrap()).collect();
    let targets = m.decode_batch(&codes).unwrap();
    let err = |m: &Nlpca| -> f64 {
        targets
            .iter()
            .zip(&codes)
            .map(|(x, c)| {
                let y = m.decode(c).unwrap();
                x.iter().zip(&y).map(|(a, b)| (a - b).powi(2)).sum::<f64>()
            })
            .sum()
    };
    let encoder_before = m.encode(&data[0]).unwrap();
    let perturbed: Vec<f64> = m
        .decoder_params()
        .iter()
        .enumerate()
        .map(|(i, p)| p + 0.05 * ((i as f64) * 1.3).sin())
        .collect();
    m.set_decoder_params(&perturbed).unwrap();
    let before = err(&m);
    let r = m.fine_tune_decoder(&targets, &codes, 0.0, 300).unwrap();
    let after = err(&m);
    assert!(r.iterations > 0);
    assert!(after < 1e-4 * before, "before {before}, after {after}");
    assert_eq!(
        m.encode(&data[0]).unwrap(),
        encoder_before,
        "the encoder is untouched"
    );
}

#[test]
fn a_component_network_encodes_and_decodes_as_its_component() {
    for map in [None, Some(mixing(3))] {
        let data = surface(40, 3, 5);
        let mut cfg = NlpcaConfig::new(3);
        cfg.iterations = 30;
        cfg.input_map = map;
        let m = Nlpca::train(&data, &cfg).unwrap();
        for j in 0..3 {
            let one = m.component(j);
            assert_eq!(
                (one.components(), one.dim(), one.hidden()),
                (1, 3, m.hidden())
            );
            for x in data.iter().step_by(7) {
                let c = m.encode(x).unwrap()[j];
                assert!((one.encode(x).unwrap()[0] - c).abs() < 1e-14);
                let mut full = vec![0.0; 3];
                full[j] = c;
                let (a, b) = (one.decode(&[c]).unwrap(), m.decode(&full).unwrap());
                for (a, b) in a.iter().zip(&b) {
                    assert!((a - b).abs() < 1e-12, "component {j}: {a} vs {b}");
                }
            }
            // It round-trips as a network of its own.
            let back = Nlpca::from_params(&one.to_params()).unwrap();
            assert_eq!(back.decode(&[0.3]).unwrap(), one.decode(&[0.3]).unwrap());
        }
    }
}

#[test]
fn a_widened_network_encodes_and_decodes_exactly_as_before() {
    let data = surface(30, 3, 2);
    let mut cfg = NlpcaConfig::new(2);
    cfg.iterations = 20;
    cfg.input_map = Some(mixing(3));
    let m = Nlpca::train(&data, &cfg).unwrap();
    let wide = m
        .widened(&[(vec![1.5, -0.5], 0.3), (vec![-2.0, 0.1], -0.7)])
        .unwrap();
    assert_eq!(wide.hidden(), m.hidden() + 2);
    for x in data.iter().step_by(5) {
        let c = m.encode(x).unwrap();
        assert_eq!(wide.encode(x).unwrap(), c);
        assert_eq!(wide.decode(&c).unwrap(), m.decode(&c).unwrap());
    }
    // The new units' decoder inputs are where they were put, and they are live: a decoder
    // fit moves their output weights.
    let codes: Vec<Vec<f64>> = data.iter().map(|x| m.encode(x).unwrap()).collect();
    let mut fitted = wide.clone();
    let shifted: Vec<Vec<f64>> = data
        .iter()
        .map(|x| x.iter().map(|v| v * 1.1).collect())
        .collect();
    fitted.fine_tune_decoder(&shifted, &codes, 0.0, 20).unwrap();
    let h = wide.hidden();
    let w4 = &fitted.decoder_params()[h * 2 + h..];
    assert!((0..3).any(|o| w4[o * h + h - 1] != 0.0));
    assert!(m.widened(&[(vec![1.0], 0.0)]).is_err());
}

#[test]
fn fine_tuning_a_sum_of_one_part_in_its_own_units_is_fine_tuning_its_decoder() {
    let data = surface(50, 3, 21);
    let mut cfg = NlpcaConfig::new(2);
    cfg.iterations = 25;
    cfg.input_map = Some(mixing(3));
    let m = Nlpca::train(&data, &cfg).unwrap();
    let codes: Vec<Vec<f64>> = data.iter().map(|x| m.encode(x).unwrap()).collect();
    let mut alone = m.clone();
    let a = alone.fine_tune_decoder(&data, &codes, 1e-4, 30).unwrap();
    let mut parts = [m.clone()];
    let b = Nlpca::fine_tune_sum(&mut parts, &[codes], &data, &[0.0; 3], &m, 1e-4, 30).unwrap();
    // The same objective to rounding (the sum's loop adds in another order), so the same
    // optimum along the same path.
    assert!(
        (a.value - b.value).abs() < 1e-9 * a.value,
        "{} vs {}",
        a.value,
        b.value
    );
    let gap = parts[0]
        .decoder_params()
        .iter()
        .zip(alone.decoder_params())
        .fold(0.0f64, |g, (x, y)| g.max((x - y).abs()));
    assert!(gap < 1e-6, "decoders differ by {gap}");
}

#[test]
fn fine_tuning_a_sum_recovers_an_additive_target_and_never_raises_its_objective() {
    // Targets that two one-component decoders plus an offset reproduce exactly; perturb both
    // decoders and fit them together back to it. Every iteration cap ends at or below the
    // start (L-BFGS keeps its best point), and a long fit almost reaches zero.
    let data = surface(60, 3, 14);
    let mut cfg = NlpcaConfig::new(2);
    cfg.iterations = 40;
    let m = Nlpca::train(&data, &cfg).unwrap();
    let codes: Vec<Vec<Vec<f64>>> = (0..2)
        .map(|j| data.iter().map(|x| vec![m.encode(x).unwrap()[j]]).collect())
        .collect();
    let offset = [0.5, -1.0, 2.0];
    let exact = [m.component(0), m.component(1)];
    let targets: Vec<Vec<f64>> = (0..data.len())
        .map(|n| {
            let (a, b) = (
                exact[0].decode(&codes[0][n]).unwrap(),
                exact[1].decode(&codes[1][n]).unwrap(),
            );
            (0..3).map(|i| a[i] + b[i] + offset[i]).collect()
        })
        .collect();
    let perturbed: Vec<Nlpca> = exact
        .iter()
        .map(|p| {
            let mut p = p.clone();
            let w: Vec<f64> = p
                .decoder_params()
                .iter()
                .enumerate()
                .map(|(i, v)| v + 0.05 * (i as f64 * 0.9).sin())
                .collect();
            p.set_decoder_params(&w).unwrap();
            p
        })
        .collect();
    let start = {
        let mut parts = perturbed.clone();
        Nlpca::fine_tune_sum(&mut parts, &codes, &targets, &offset, &m, 0.0, 0)
            .unwrap()
            .value
    };
    assert!(start > 0.0);
    let mut last = start;
    for cap in [1, 10, 400] {
        let mut parts = perturbed.clone();
        let r = Nlpca::fine_tune_sum(&mut parts, &codes, &targets, &offset, &m, 0.0, cap).unwrap();
        assert!(r.value <= start, "cap {cap}: {start} -> {}", r.value);
        // The encoders are untouched.
        assert_eq!(
            parts[0].encode(&data[0]).unwrap(),
            exact[0].encode(&data[0]).unwrap()
        );
        last = r.value;
    }
    assert!(last < 1e-4 * start, "{start} -> {last}");
    // Mismatched code sets are refused by name.
    let mut parts = perturbed.clone();
    let err =
        Nlpca::fine_tune_sum(&mut parts, &codes[..1], &targets, &offset, &m, 0.0, 5).unwrap_err();
    assert!(err.to_string().contains("code sets"), "{err}");
}

#[test]
fn both_optimisers_train() {
    // From the same start, both minimisers lower the objective far below its initial value,
    // and conjugate gradient (more evaluations per iteration) is not worse at equal iterations
    // by more than a few per cent on this small problem.
    let data = surface(100, 4, 31);
    let mut cfg = NlpcaConfig::fast(2);
    cfg.iterations = 0;
    let start = Nlpca::train(&data, &cfg).unwrap().report.objective;
    cfg.iterations = 200;
    let lbfgs = Nlpca::train(&data, &cfg).unwrap();
    cfg.optimiser = Optimiser::ConjugateGradient;
    let cg = Nlpca::train(&data, &cfg).unwrap();
    assert!(
        lbfgs.report.objective < 0.1 * start,
        "{start} -> {:?}",
        lbfgs.report
    );
    assert!(
        cg.report.objective < 0.1 * start,
        "{start} -> {:?}",
        cg.report
    );
    assert!(cg.report.evaluations > 5 * lbfgs.report.evaluations);
}

#[test]
fn vectorised_and_baseline_paths_agree_bitwise() {
    // `evaluate` takes the AVX2 + FMA path where the CPU has them; `evaluate_body` called here
    // is compiled for the baseline target (its `mul_add`s are libm calls). Same operations in
    // the same order, each fused multiply–add rounded once: same bits. 300 samples is 12 full
    // tiles and a partial one, so the padding mask is covered too.
    let lay = Layout { d: 5, h: 8, k: 3 };
    let data = surface(300, 5, 17);
    let scaled: Vec<Vec<f64>> = data
        .iter()
        .map(|r| r.iter().map(|v| v * 0.05).collect())
        .collect();
    let mut batch = TiledObjective::new(lay, &scaled, 0.001);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let w: Vec<f64> = (0..lay.len()).map(|_| rng.random::<f64>() - 0.5).collect();
    let (mut g1, mut g2) = (vec![0.0; w.len()], vec![0.0; w.len()]);
    let f1 = batch.evaluate(&w, Some(&mut g1));
    let f2 = batch.evaluate_body(&w, Some(&mut g2));
    assert_eq!(f1.to_bits(), f2.to_bits());
    assert!(g1.iter().zip(&g2).all(|(a, b)| a.to_bits() == b.to_bits()));
}

#[test]
#[cfg(target_arch = "x86_64")]
fn avx512_and_avx2_paths_agree_bitwise() {
    // Where the CPU has AVX-512F, `evaluate`, `forward` and `backward` take 8-lane code: the
    // same element-wise operations in the same order as the AVX2 path, so the same bits.
    let has = |f: bool| f && std::is_x86_feature_detected!("fma");
    if !has(std::is_x86_feature_detected!("avx512f")) || !has(std::is_x86_feature_detected!("avx2"))
    {
        return;
    }
    let lay = Layout { d: 6, h: 12, k: 5 };
    let data = surface(300, 6, 19);
    let scaled: Vec<Vec<f64>> = data
        .iter()
        .map(|r| r.iter().map(|v| v * 0.05).collect())
        .collect();
    let mut batch = TiledObjective::new(lay, &scaled, 0.001);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let w: Vec<f64> = (0..lay.len()).map(|_| rng.random::<f64>() - 0.5).collect();
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let (mut g1, mut g2, mut g3, mut g4) = (
        vec![0.0; w.len()],
        vec![0.0; w.len()],
        vec![0.0; w.len()],
        vec![0.0; w.len()],
    );
    // SAFETY: both instruction sets were checked above.
    let (f1, f2, f3, f4) = unsafe {
        let f1 = batch.evaluate_avx2_fma(&w, Some(&mut g1));
        let f2 = batch.evaluate_avx512(&w, Some(&mut g2));
        let f3 = batch.forward_avx2_fma(&w);
        batch.backward_avx2_fma(&w, &mut g3);
        let f4 = batch.forward_avx512(&w);
        batch.backward_avx512(&w, &mut g4);
        (f1, f2, f3, f4)
    };
    assert_eq!(f1.to_bits(), f2.to_bits());
    assert_eq!(f3.to_bits(), f4.to_bits());
    assert_eq!(bits(&g1), bits(&g2));
    assert_eq!(bits(&g3), bits(&g4));
}

#[test]
fn a_kept_forward_pass_gives_evaluates_gradient_under_later_weights() {
    // The bounded objective's one-pass evaluation: `forward` (errors, state kept), then
    // `backward` under sub-network weights set after it, must be `evaluate` under those
    // weights bit for bit, on both instruction-set paths; 300 samples cover a partial tile.
    let lay = Layout { d: 5, h: 8, k: 3 };
    let data = surface(300, 5, 17);
    let scaled: Vec<Vec<f64>> = data
        .iter()
        .map(|r| r.iter().map(|v| v * 0.05).collect())
        .collect();
    let mut batch = TiledObjective::new(lay, &scaled, 0.001);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let w: Vec<f64> = (0..lay.len()).map(|_| rng.random::<f64>() - 0.5).collect();
    let later = [1.7, 1.0, 2.5, 0.3];
    let mut want = vec![0.0; w.len()];
    batch.set_subnet_weights(&later);
    batch.evaluate(&w, Some(&mut want));
    let base = super::kernel::default_weights(lay);
    for body in [false, true] {
        batch.set_subnet_weights(&base);
        let f = if body {
            batch.forward_body(&w)
        } else {
            batch.forward(&w)
        };
        assert_eq!(f.to_bits(), batch.evaluate(&w, None).to_bits());
        batch.forward(&w);
        let errors = batch.errors.clone();
        batch.set_subnet_weights(&later);
        let mut got = vec![0.0; w.len()];
        if body {
            batch.backward_body(&w, &mut got);
        } else {
            batch.backward(&w, &mut got);
        }
        assert_eq!(errors, batch.errors, "the backward pass leaves the errors");
        assert!(
            want.iter()
                .zip(&got)
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
    }
}

#[test]
#[should_panic(expected = "needs a forward pass first")]
fn a_backward_pass_without_its_forward_pass_is_refused() {
    let lay = Layout { d: 3, h: 4, k: 1 };
    let scaled = vec![vec![0.1, 0.0, -0.1], vec![0.0, 0.1, 0.05]];
    let mut batch = TiledObjective::new(lay, &scaled, 0.001);
    let w = vec![0.1; lay.len()];
    let mut g = vec![0.0; w.len()];
    batch.forward(&w);
    batch.backward(&w, &mut g);
    batch.backward(&w, &mut g);
}

#[test]
fn default_reaches_conjugate_gradients_error() {
    // The default optimiser (long-memory L-BFGS with early stopping) must reach Scholz's
    // conjugate gradient's hierarchical error (within 0.2 %) on a small k = 3 problem, for two
    // seeds, with far fewer evaluations (here: at most 1000 iterations, about 1200
    // evaluations, against conjugate gradient's 300 iterations, about 6300 evaluations; the
    // full 3000-iteration comparison is the bench's).
    let data = surface(60, 4, 5);
    for seed in [0, 1] {
        let mut cfg = NlpcaConfig::new(3);
        cfg.seed = seed;
        cfg.iterations = 1000;
        let fast = Nlpca::train(&data, &cfg).unwrap();
        cfg.optimiser = Optimiser::ConjugateGradient;
        cfg.iterations = 300;
        let cg = Nlpca::train(&data, &cfg).unwrap();
        assert!(
            fast.report.hierarchical_error <= 1.002 * cg.report.hierarchical_error,
            "seed {seed}: default {:?} vs CG {:?}",
            fast.report,
            cg.report
        );
        assert!(fast.report.evaluations * 3 < cg.report.evaluations);
    }
}

#[test]
fn restarting_settings_are_validated_and_deterministic() {
    let data = surface(60, 4, 2);
    let mut cfg = NlpcaConfig::new(2);
    cfg.iterations = 300;
    cfg.optimiser = Optimiser::LbfgsRestarting {
        memory: 10,
        window: 40,
        stall_tolerance: 1e-3,
        restarts: 2,
        kick: 0.05,
    };
    let a = Nlpca::train(&data, &cfg).unwrap();
    let b = Nlpca::train(&data, &cfg).unwrap();
    assert_eq!(a.to_params(), b.to_params());
    assert_eq!(a.report, b.report);
    for bad in [
        Optimiser::LbfgsRestarting {
            memory: 0,
            window: 10,
            stall_tolerance: 1e-5,
            restarts: 0,
            kick: 0.0,
        },
        Optimiser::LbfgsRestarting {
            memory: 5,
            window: 10,
            stall_tolerance: f64::NAN,
            restarts: 0,
            kick: 0.0,
        },
        Optimiser::LbfgsRestarting {
            memory: 5,
            window: 10,
            stall_tolerance: 1e-5,
            restarts: 1,
            kick: -1.0,
        },
    ] {
        cfg.optimiser = bad;
        assert!(Nlpca::train(&data, &cfg).is_err(), "{bad:?} accepted");
    }
}

#[test]
fn column_weights_equal_pre_multiplied_columns() {
    // Weighting column j by w_j is the same as multiplying the data's column j by w_j and
    // training without weights: the scaled training data agree to rounding, so after a short
    // training (before rounding differences grow) the models agree to rounding too.
    let data = surface(80, 4, 6);
    let weights = [2.0, 0.5, 1.0, 3.0];
    let pre: Vec<Vec<f64>> = data
        .iter()
        .map(|r| r.iter().zip(&weights).map(|(x, w)| x * w).collect())
        .collect();
    let mut cfg = NlpcaConfig::new(2);
    cfg.iterations = 25;
    let plain = Nlpca::train(&pre, &cfg).unwrap();
    cfg.column_weights = Some(weights.to_vec());
    let weighted = Nlpca::train(&data, &cfg).unwrap();
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-12);
    assert!(
        rel(weighted.report.objective, plain.report.objective) < 1e-9,
        "{:?} vs {:?}",
        weighted.report,
        plain.report
    );
    // The weighted model's scale is the plain model's times the weights.
    for ((sw, sp), w) in weighted.scale().iter().zip(plain.scale()).zip(&weights) {
        assert!(rel(*sw, sp * w) < 1e-12, "{sw} vs {sp} · {w}");
    }
    for (x, xp) in data.iter().zip(&pre) {
        let (c, cp) = (weighted.encode(x).unwrap(), plain.encode(xp).unwrap());
        for (a, b) in c.iter().zip(&cp) {
            assert!((a - b).abs() < 1e-8, "components {c:?} vs {cp:?}");
        }
        // Reconstructions in original units: the plain model's divided by the weights.
        let (y, yp) = (
            weighted.reconstruct(x).unwrap(),
            plain.reconstruct(xp).unwrap(),
        );
        for ((a, b), w) in y.iter().zip(&yp).zip(&weights) {
            assert!(
                (a - b / w).abs() < 1e-8 * (1.0 + a.abs()),
                "{y:?} vs {yp:?}"
            );
        }
    }
    // The per-column scale survives the parameter round trip.
    let back = Nlpca::from_params(&weighted.to_params()).unwrap();
    assert_eq!(back.scale(), weighted.scale());
    for x in &data {
        assert_eq!(
            back.reconstruct(x).unwrap(),
            weighted.reconstruct(x).unwrap()
        );
    }
    // Bad weights are refused, naming the setting.
    for bad in [
        vec![1.0, 1.0, 1.0],
        vec![1.0, 0.0, 1.0, 1.0],
        vec![1.0, f64::NAN, 1.0, 1.0],
    ] {
        cfg.column_weights = Some(bad.clone());
        let err = Nlpca::train(&data, &cfg).unwrap_err();
        assert!(err.to_string().contains("column_weights"), "{bad:?}: {err}");
    }
}

/// The relative difference |a − b| / max(|a|, |b|, tiny).
fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-300)
}

#[test]
fn a_pca_start_reproduces_pca_before_training() {
    let data = surface(200, 5, 31);
    let pca = Pca::fit(&data).unwrap();
    for k in 1..=4 {
        let cfg = NlpcaConfig {
            iterations: 0,
            init: Init::Pca { reach: 1e-5 },
            ..NlpcaConfig::new(k)
        };
        let m = Nlpca::train(&data, &cfg).unwrap();
        for j in 1..=k {
            let worst = data
                .iter()
                .map(|x| {
                    let a = m.reconstruct_first(x, j).unwrap();
                    let b = pca.reconstruct(x, j).unwrap();
                    a.iter()
                        .zip(&b)
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f64::max)
                })
                .fold(0.0, f64::max);
            assert!(worst < 1e-9, "k = {k}, first {j}: {worst}");
        }
        // E_H of the start is PCA's E_H on the same terms.
        let own = m.hierarchy(&data).unwrap();
        let lin = m
            .hierarchy_of(&data, |x, kept| pca.reconstruct_subset(x, kept))
            .unwrap();
        assert!(rel(own.hierarchical_error, lin.hierarchical_error) < 1e-9);
        for (a, b) in own.subnet_errors.iter().zip(&lin.subnet_errors) {
            assert!(
                (a - b).abs() < 1e-9 * lin.subnet_errors[0],
                "{own:?} {lin:?}"
            );
        }
    }
}

#[test]
fn a_pca_start_trains_below_pcas_hierarchical_error() {
    // The default reach starts near PCA; training only lowers the objective from there.
    let data = surface(150, 4, 5);
    let pca = Pca::fit(&data).unwrap();
    let cfg = NlpcaConfig {
        iterations: 300,
        weight_decay: 1e-5,
        init: Init::PCA,
        ..NlpcaConfig::new(2)
    };
    let m = Nlpca::train(&data, &cfg).unwrap();
    assert!(m.report.objective <= m.report.start_objective);
    let lin = m
        .hierarchy_of(&data, |x, kept| pca.reconstruct_subset(x, kept))
        .unwrap();
    assert!(m.report.hierarchical_error < lin.hierarchical_error);
    // A start at PCA refuses a reach that is not positive.
    let bad = NlpcaConfig {
        init: Init::Pca { reach: 0.0 },
        ..cfg
    };
    assert!(Nlpca::train(&data, &bad).is_err());
}

#[test]
fn hierarchy_of_a_model_is_its_training_error() {
    let data = surface(80, 4, 8);
    for map in [None, Some(mixing(4))] {
        let mut cfg = NlpcaConfig::new(3);
        cfg.iterations = 80;
        cfg.input_map = map;
        let m = Nlpca::train(&data, &cfg).unwrap();
        let h = m.hierarchy(&data).unwrap();
        assert!(rel(h.hierarchical_error, m.report.hierarchical_error) < 1e-9);
        for (a, b) in h.subnet_errors.iter().zip(&m.report.subnet_errors) {
            assert!(rel(*a, *b) < 1e-8, "{h:?} {:?}", m.report);
        }
    }
}

#[test]
fn an_input_map_equals_pre_mapped_data() {
    // Training with the input map M is training on the rows M x without one: the scaled
    // training data agree to rounding, so after a short training the models agree to rounding
    // too, and the mapped model's reconstruction is M⁻¹ of the plain one's.
    let data = surface(80, 4, 6);
    let map = mixing(4);
    let apply = |x: &[f64]| input::mat_vec(&map, x);
    let pre: Vec<Vec<f64>> = data.iter().map(|x| apply(x)).collect();
    let mut cfg = NlpcaConfig::new(2);
    cfg.iterations = 25;
    let plain = Nlpca::train(&pre, &cfg).unwrap();
    cfg.input_map = Some(map.clone());
    let mapped = Nlpca::train(&data, &cfg).unwrap();
    assert!(
        rel(mapped.report.objective, plain.report.objective) < 1e-9,
        "{:?} vs {:?}",
        mapped.report,
        plain.report
    );
    assert_eq!(mapped.input_map(), Some(map.as_slice()));
    for (x, xp) in data.iter().zip(&pre) {
        let (c, cp) = (mapped.encode(x).unwrap(), plain.encode(xp).unwrap());
        for (a, b) in c.iter().zip(&cp) {
            assert!((a - b).abs() < 1e-8, "components {c:?} vs {cp:?}");
        }
        let y = apply(&mapped.reconstruct(x).unwrap());
        let yp = plain.reconstruct(xp).unwrap();
        for (a, b) in y.iter().zip(&yp) {
            assert!((a - b).abs() < 1e-8 * (1.0 + a.abs()), "{y:?} vs {yp:?}");
        }
    }
}

#[test]
fn an_input_map_survives_the_round_trip_and_folds_into_the_layers() {
    let data = surface(60, 3, 2);
    let cfg = NlpcaConfig {
        iterations: 40,
        input_map: Some(mixing(3)),
        ..NlpcaConfig::new(2)
    };
    let m = Nlpca::train(&data, &cfg).unwrap();
    let back = Nlpca::from_params(&m.to_params()).unwrap();
    let folded = m.without_input_map();
    assert!(folded.input_map().is_none());
    assert!(folded.to_params().input_map.is_none());
    for x in &data {
        assert_eq!(back.reconstruct(x).unwrap(), m.reconstruct(x).unwrap());
        for (a, b) in folded.encode(x).unwrap().iter().zip(m.encode(x).unwrap()) {
            assert!((a - b).abs() < 1e-12, "code {a} vs {b}");
        }
        let c = m.encode(x).unwrap();
        for (a, b) in folded.decode(&c).unwrap().iter().zip(m.decode(&c).unwrap()) {
            assert!((a - b).abs() < 1e-12 * (1.0 + b.abs()), "decode {a} vs {b}");
        }
    }
    // A model without a map is its own fold and has no input_map in its parameters.
    let plain = Nlpca::train(
        &data,
        &NlpcaConfig {
            input_map: None,
            ..cfg.clone()
        },
    )
    .unwrap();
    assert_eq!(plain.without_input_map(), plain);
    assert!(plain.to_params().input_map.is_none());
    // Bad maps are refused, naming the setting or the field.
    let mut bad = m.to_params();
    bad.input_map = Some(vec![1.0, 2.0, 3.0, 2.0, 4.0, 6.0, 0.0, 0.0, 1.0]);
    let e = Nlpca::from_params(&bad).unwrap_err();
    assert!(e.to_string().contains("input_map is singular"), "{e}");
    for (map, weights, word) in [
        (vec![1.0; 4], None, "input_map"),
        (mixing(3), Some(vec![1.0; 3]), "input_map"),
    ] {
        let c = NlpcaConfig {
            input_map: Some(map),
            column_weights: weights,
            ..cfg.clone()
        };
        let e = Nlpca::train(&data, &c).unwrap_err();
        assert!(e.to_string().contains(word), "{e}");
    }
}

#[test]
fn a_warm_start_keeps_the_smaller_model_and_never_raises_e_h() {
    let data = surface(150, 5, 13);
    let base = |k: usize, iterations: usize| NlpcaConfig {
        iterations,
        init: Init::PCA,
        ..NlpcaConfig::new(k)
    };
    let m2 = Nlpca::train(&data, &base(2, 200)).unwrap();
    let h2 = m2.hierarchy(&data).unwrap();
    // Before training: E_1 and E_12 are the k = 2 model's, and the new component only helps.
    let start = m2.grow(&data, &base(3, 0), Grow::All).unwrap();
    let h3 = start.hierarchy(&data).unwrap();
    for j in 0..2 {
        assert!(
            rel(h3.subnet_errors[j], h2.subnet_errors[j]) < 1e-12,
            "{h3:?} {h2:?}"
        );
    }
    assert!(h3.subnet_errors[2] < h2.subnet_errors[1], "{h3:?} {h2:?}");
    // Training from the warm start never ends above it.
    let all = m2.grow(&data, &base(3, 100), Grow::All).unwrap();
    assert!(all.report.objective <= all.report.start_objective);
    assert!(all.report.start_objective == start.report.start_objective);
    // NewOnly trains the new component alone: the smaller sub-networks stay exactly.
    let new = m2.grow(&data, &base(3, 100), Grow::NewOnly).unwrap();
    assert!(new.report.objective <= new.report.start_objective);
    let hn = new.hierarchy(&data).unwrap();
    for j in 0..2 {
        assert!(
            rel(hn.subnet_errors[j], h2.subnet_errors[j]) < 1e-12,
            "{hn:?} {h2:?}"
        );
    }
    // Same inputs, same bits; a wrong k or too few hidden units are refused.
    let again = m2.grow(&data, &base(3, 100), Grow::All).unwrap();
    assert_eq!(again.to_params(), all.to_params());
    assert!(m2.grow(&data, &base(4, 10), Grow::All).is_err());
    let narrow = NlpcaConfig {
        hidden: Some(m2.hidden()),
        ..base(3, 10)
    };
    assert!(m2.grow(&data, &narrow, Grow::All).is_err());
}

#[test]
fn the_rank_one_fit_recovers_a_rank_one_map() {
    let x = surface(40, 4, 3);
    let (q0, u0) = ([0.3, -0.2, 0.5, 0.1], [0.6, 0.0, -0.8, 0.0]);
    let r: Vec<Vec<f64>> = x
        .iter()
        .map(|x| {
            let c: f64 = q0.iter().zip(x).map(|(q, x)| q * x).sum();
            u0.iter().map(|u| u * c).collect()
        })
        .collect();
    let (q, u) = init::rank_one_fit(&x, &r).unwrap();
    for (row, res) in x.iter().zip(&r) {
        let c: f64 = q.iter().zip(row).map(|(q, x)| q * x).sum();
        for (u, r) in u.iter().zip(res) {
            assert!((u * c - r).abs() < 1e-9, "{u} {c} {r}");
        }
    }
}

/// Noisy points along a curved 1-D path through 4-D space, with a weaker second and third
/// direction: a small curve data set on which E_H and the full reconstruction disagree.
fn curve(n: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let t = rng.random::<f64>() * 2.0 - 1.0;
            let v = rng.random::<f64>() * 2.0 - 1.0;
            let w = rng.random::<f64>() * 2.0 - 1.0;
            vec![
                3.0 * t,
                3.0 * t * t + 0.4 * v,
                (2.0 * t).sin() + 0.3 * v * t + 0.1 * w,
                0.5 * v + 0.2 * w + 0.02 * (rng.random::<f64>() - 0.5),
            ]
        })
        .collect()
}

#[test]
fn pca_caps_hold_at_a_pca_start() {
    // The caps are PCA's nested errors (+ τ): a start at PCA meets every one to the tanh's
    // curvature, so the constrained problem starts feasible.
    let data = curve(120, 1);
    for k in 1..=3 {
        let cfg = NlpcaConfig {
            iterations: 0,
            init: Init::Pca { reach: 1e-5 },
            ..NlpcaConfig::new(k)
        };
        let m = Nlpca::train(&data, &cfg).unwrap();
        let scaled = m.input.rows(&data);
        let caps = constrained::pca_caps(&scaled, k, None).unwrap();
        let total: f64 = 0.5 * scaled.iter().map(|x| dot(x, x)).sum::<f64>();
        let tau = constrained::SLACK * total;
        let g = constrained::violations(&m.report.subnet_errors[..k], &caps);
        for (j, (g, c)) in g.iter().zip(&caps).enumerate() {
            assert!(*g <= 0.0, "k = {k}, E_1..{}: {g}", j + 1);
            // Equal to PCA's own error: the slack is all that separates them.
            let e = m.report.subnet_errors[j];
            assert!((e - (c - tau)).abs() <= 1e-7 * c, "{e} {c} {tau}");
        }
    }
}

#[test]
fn the_constrained_objective_has_the_gradient_of_its_value() {
    // Φ with active constraints and non-zero multipliers, against central differences.
    let data = curve(30, 2);
    let lay = Layout { d: 4, h: 6, k: 2 };
    let scaled: Vec<Vec<f64>> = data
        .iter()
        .map(|r| r.iter().map(|v| v * 0.03).collect())
        .collect();
    let mut inner = TiledObjective::new(lay, &scaled, 0.01);
    let caps = constrained::pca_caps(&scaled, 2, None).unwrap();
    let mut phi = constrained::Constrained::new(&mut inner, caps, 2.0);
    phi.lambda = vec![0.3, 0.0];
    phi.mu = 5.0;
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let w: Vec<f64> = (0..lay.len()).map(|_| rng.random::<f64>() - 0.5).collect();
    assert!(phi.excess(&w) > 0.0, "the test needs an active constraint");
    let mut g = vec![0.0; w.len()];
    let f0 = optim::Objective::value_and_gradient(&mut phi, &w, &mut g);
    assert_eq!(f0, optim::Objective::value(&mut phi, &w));
    let step = 1e-6;
    for i in 0..w.len() {
        let mut wp = w.clone();
        wp[i] += step;
        let fp = optim::Objective::value(&mut phi, &wp);
        wp[i] -= 2.0 * step;
        let fm = optim::Objective::value(&mut phi, &wp);
        let fd = (fp - fm) / (2.0 * step);
        assert!(
            (fd - g[i]).abs() <= 1e-5 * (1.0 + g[i].abs()),
            "weight {i}: {fd} vs {}",
            g[i]
        );
    }
}

/// ½ Σ ‖M ((x − mean) · scale)‖² over `data`: the total of the model's scaled units.
fn scaled_total(m: &Nlpca, data: &[Vec<f64>]) -> f64 {
    m.input.rows(data).iter().map(|x| 0.5 * dot(x, x)).sum()
}

/// The property of [`Bound::Pca`]: every nested error at most PCA's (to τ and FEASIBLE), and
/// E_H at most PCA's E_H.
fn assert_never_worse_than_pca(m: &Nlpca, data: &[Vec<f64>], what: &str) {
    let pca = Pca::fit(data).unwrap();
    let lin = m
        .hierarchy_of(data, |x, kept| pca.reconstruct_subset(x, kept))
        .unwrap();
    let own = m.hierarchy(data).unwrap();
    let what = format!(
        "{what}: {own:?} vs PCA {lin:?}, {:?}",
        m.report.bound_excess
    );
    assert!(
        m.report.bound_excess.unwrap() <= constrained::FEASIBLE,
        "{what}"
    );
    let tau = constrained::SLACK * scaled_total(m, data);
    for j in 0..m.components() {
        let cap = (lin.subnet_errors[j] + tau) * (1.0 + constrained::FEASIBLE);
        assert!(own.subnet_errors[j] <= cap, "E_1..{}: {what}", j + 1);
    }
    assert!(
        own.hierarchical_error <= lin.hierarchical_error * (1.0 + 1e-3),
        "{what}"
    );
}

#[test]
fn the_pca_bound_never_loses_to_pca_and_keeps_e_h_below_pcas() {
    // A property over seeded curve data sets and k, from PCA's start and grown k − 1 → k as
    // the chain does: the constrained optimum is no worse than PCA at any level of the
    // hierarchy, and its E_H is at most PCA's.
    for seed in 0..4u64 {
        let data = curve(150, 10 + seed);
        let cfg = |k: usize| NlpcaConfig {
            iterations: 1500,
            weight_decay: 1e-4,
            seed,
            init: Init::PCA,
            bound: Bound::Pca,
            ..NlpcaConfig::new(k)
        };
        let mut prev: Option<Nlpca> = None;
        for k in 1..=3 {
            let m = Nlpca::train(&data, &cfg(k)).unwrap();
            assert_never_worse_than_pca(&m, &data, &format!("seed {seed}, k = {k}, PCA start"));
            if let Some(p) = &prev {
                let g = p.grow(&data, &cfg(k), Grow::All).unwrap();
                assert_never_worse_than_pca(&g, &data, &format!("seed {seed}, k = {k}, grown"));
            }
            prev = Some(m);
        }
    }
}

#[test]
fn the_pca_bound_holds_under_an_input_map() {
    // The bounds are PCA's in the mapped units, so the property holds there too.
    let data = curve(150, 21);
    let cfg = |k: usize| NlpcaConfig {
        iterations: 1500,
        weight_decay: 1e-4,
        seed: 3,
        init: Init::PCA,
        bound: Bound::Pca,
        input_map: Some(mixing(data[0].len())),
        ..NlpcaConfig::new(k)
    };
    let one = Nlpca::train(&data, &cfg(1)).unwrap();
    let mapped: Vec<Vec<f64>> = one.input.rows(&data);
    let two = one.grow(&data, &cfg(2), Grow::All).unwrap();
    for (m, what) in [(&one, "k = 1"), (&two, "k = 2, grown")] {
        // PCA of the mapped rows is the linear model the bounds are taken from.
        let pca = Pca::fit(&mapped).unwrap();
        let lin = m
            .hierarchy_of(&data, |x, kept| {
                let z = pca.reconstruct_subset(&m.input.scaled(x), kept)?;
                Ok(m.input.unscaled(&z))
            })
            .unwrap();
        let own = m.hierarchy(&data).unwrap();
        assert!(
            m.report.bound_excess.unwrap() <= constrained::FEASIBLE,
            "{what}"
        );
        let tau = constrained::SLACK * scaled_total(m, &data);
        for j in 0..m.components() {
            let cap = (lin.subnet_errors[j] + tau) * (1.0 + constrained::FEASIBLE);
            assert!(own.subnet_errors[j] <= cap, "{what}: {own:?} vs {lin:?}");
        }
        assert!(
            own.hierarchical_error <= lin.hierarchical_error * (1.0 + 1e-3),
            "{what}"
        );
    }
}

#[test]
fn the_pca_bound_is_deterministic_and_off_by_default() {
    let data = curve(100, 7);
    let cfg = NlpcaConfig {
        iterations: 600,
        init: Init::PCA,
        bound: Bound::Pca,
        ..NlpcaConfig::new(2)
    };
    let a = Nlpca::train(&data, &cfg).unwrap();
    let b = Nlpca::train(&data, &cfg).unwrap();
    assert_eq!(a.to_params(), b.to_params());
    assert!(a.report.bound_excess.unwrap() <= constrained::FEASIBLE);
    let plain = Nlpca::train(&data, &NlpcaConfig::new(2)).unwrap();
    assert_eq!(NlpcaConfig::new(2).bound, Bound::None);
    assert!(plain.report.bound_excess.is_none());
}

#[test]
fn a_grown_model_is_capped_by_the_smaller_one_where_pca_is_exact() {
    // d = 4: PCA bounds levels 1..3; the grown k = 4 model's last level is held to the k = 3
    // model's full reconstruction, so a component more never reconstructs worse.
    let data = curve(120, 5);
    let cfg = |k: usize| NlpcaConfig {
        iterations: 600,
        weight_decay: 1e-4,
        init: Init::PCA,
        bound: Bound::Pca,
        ..NlpcaConfig::new(k)
    };
    let m3 = Nlpca::train(&data, &cfg(3)).unwrap();
    let m4 = m3.grow(&data, &cfg(4), Grow::All).unwrap();
    let e3 = m3.report.subnet_errors[2];
    let e4 = m4.report.subnet_errors[3];
    let tau = constrained::SLACK * scaled_total(&m3, &data);
    assert!(
        e4 <= (e3 + tau) * (1.0 + constrained::FEASIBLE),
        "{e4} vs {e3}"
    );
    assert!(m4.report.bound_excess.unwrap() <= constrained::FEASIBLE);
    // The caps: PCA's below d, the smaller model's at d (and the lower of both below d).
    let scaled = m3.input.rows(&data);
    let pca = constrained::pca_caps(&scaled, 4, None).unwrap();
    assert_eq!(pca.len(), 3);
    let grown = constrained::pca_caps(&scaled, 4, Some(e3)).unwrap();
    assert_eq!(grown.len(), 4);
    assert!((grown[3] - (e3 + tau)).abs() <= 1e-15 * grown[3]);
    let below = constrained::pca_caps(&scaled, 3, Some(0.0)).unwrap();
    assert!(below[2] < pca[2] && below[..2] == pca[..2]);
    // The warm start meets the cap: its new component, the best rank-one fit to the smaller
    // model's residual, lowers E_1..4 below the smaller model's E_1..3.
    let start = warm_start_errors(&m3, &data, &cfg(4));
    assert!(start[3] < e3, "start {} vs smaller {e3}", start[3]);
}

/// The sub-network errors at the weights where [`Nlpca::grow`] (`Grow::All`) starts from
/// `small` with `config`.
fn warm_start_errors(small: &Nlpca, data: &[Vec<f64>], config: &NlpcaConfig) -> Vec<f64> {
    let scaled = small.input.rows(data);
    let residual: Vec<Vec<f64>> = scaled
        .iter()
        .map(|x| {
            let y = decode_one(small.lay, &small.weights, &small.encode_scaled(x));
            x.iter().zip(&y).map(|(x, y)| x - y).collect()
        })
        .collect();
    let lay = Layout {
        d: small.lay.d,
        h: config.hidden_units(),
        k: config.components,
    };
    let start = init::Start {
        old: small.lay,
        old_w: &small.weights,
        reach: init::DEFAULT_REACH,
        keep_old: false,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let w = init::warm_weights(lay, &start, &scaled, &residual, &mut rng).unwrap();
    let mut objective = TiledObjective::new(lay, &scaled, config.weight_decay);
    objective.evaluate(&w, None);
    objective.errors.clone()
}

/// A bounded k-component model on `data`, from PCA's start (as the chain's k = 1).
fn bounded(data: &[Vec<f64>], k: usize, iterations: usize) -> (Nlpca, NlpcaConfig) {
    let cfg = NlpcaConfig {
        iterations,
        weight_decay: 1e-4,
        seed: 2,
        init: Init::PCA,
        bound: Bound::Pca,
        ..NlpcaConfig::new(k)
    };
    (Nlpca::train(data, &cfg).unwrap(), cfg)
}

#[test]
fn the_refinement_caps_are_the_own_terms_with_slack_and_at_most_pcas() {
    let refine = Refine {
        iterations: 1,
        slack: 0.1,
    };
    // Levels 1..2 bounded by PCA (the first is the tighter of the two caps), the tail not.
    let caps = refine_caps(&[10.0, 2.0, 50.0], &[10.5, 3.0], refine);
    assert_eq!(caps, vec![10.5, 2.0 * 1.1, 50.0 * 1.1]);
}

#[test]
fn a_refinement_lowers_the_full_reconstruction_and_keeps_every_term_within_its_slack() {
    let data = curve(150, 31);
    let refine = Refine {
        iterations: 600,
        slack: 0.02,
    };
    // k = 4 = d too: PCA bounds levels 1..3 only, the last is held by its own slack.
    for k in 2..=4 {
        let (m, cfg) = bounded(&data, k, 800);
        let r = m.refine(&data, &cfg, refine).unwrap();
        let (before, after) = (&m.report.subnet_errors, &r.report.subnet_errors);
        let what = format!("k = {k}: {before:?} -> {after:?}");
        // The full reconstruction falls (by a tenth at least on this curved data) ...
        assert!(after[k - 1] < 0.9 * before[k - 1], "{what}");
        // ... every other term of E_H stays within its slack (to the feasibility tolerance),
        for (s, (a, b)) in after.iter().zip(before).enumerate() {
            let cap = b * (1.0 + refine.slack) * (1.0 + constrained::FEASIBLE);
            assert!(s == k - 1 || *a <= cap, "term {s}: {what}");
        }
        assert!(
            r.report.hierarchical_error <= m.report.hierarchical_error * (1.0 + refine.slack),
            "{what}"
        );
        // ... never above PCA at any level it bounds (below d: at k = d PCA is exact), and
        // the report is the model's own error.
        if k < 4 {
            assert_never_worse_than_pca(&r, &data, &format!("refined {what}"));
        }
        let own = r.hierarchy(&data).unwrap();
        for (a, b) in own.subnet_errors.iter().zip(after) {
            assert!((a - b).abs() <= 1e-9 * b.abs().max(1e-12), "{what}");
        }
        assert!(r.report.iterations > m.report.iterations);
        // Deterministic.
        let again = m.refine(&data, &cfg, refine).unwrap();
        assert_eq!(again.to_params(), r.to_params());
    }
}

#[test]
fn a_refinement_leaves_one_component_and_zero_iterations_alone() {
    let data = curve(80, 32);
    let (m1, cfg1) = bounded(&data, 1, 300);
    let on = Refine {
        iterations: 200,
        slack: 0.02,
    };
    assert_eq!(m1.refine(&data, &cfg1, on).unwrap(), m1);
    let (m2, cfg2) = bounded(&data, 2, 300);
    let off = Refine {
        iterations: 0,
        slack: 0.02,
    };
    assert_eq!(m2.refine(&data, &cfg2, off).unwrap(), m2);
    let wrong: Vec<Vec<f64>> = data.iter().map(|r| r[..3].to_vec()).collect();
    let err = m2.refine(&wrong, &cfg2, on).unwrap_err().to_string();
    assert!(err.contains("refinement data"), "{err}");
}

/// The full reconstruction E_{1..k} after the refinement phase's rounds from `m` with the
/// penalty scaled by `scale` and μ starting at `mu`, and the largest violation at the end.
fn phase_with(m: &Nlpca, data: &[Vec<f64>], refine: Refine, scale: f64, mu: f64) -> (f64, f64) {
    let k = m.lay.k;
    let scaled = m.input.rows(data);
    let mut plain = TiledObjective::new(m.lay, &scaled, 0.0);
    plain.evaluate(&m.weights, None);
    let own = plain.errors.clone();
    let pca = constrained::pca_caps(&scaled, k, None).unwrap();
    let caps = refine_caps(&own, &pca, refine);
    let mut base = vec![0.0; own.len()];
    base[k - 1] = 1.0;
    let mut phi = constrained::Constrained::with_base(&mut plain, caps, scale, base);
    phi.mu = mu;
    let cfg = NlpcaConfig {
        iterations: refine.iterations,
        ..NlpcaConfig::new(k)
    };
    let mut w = m.weights.clone();
    let (_, excess) = rounds(phi, &mut w, &cfg, None);
    plain.evaluate(&w, None);
    (plain.errors[k - 1], excess)
}

#[test]
fn the_refinement_penalty_is_scaled_by_the_phases_own_objective() {
    let data = curve(150, 31);
    let refine = Refine {
        iterations: 300,
        slack: 0.02,
    };
    for k in 2..=4 {
        let (m, cfg) = bounded(&data, k, 800);
        let full = m.report.subnet_errors[k - 1];
        // The phase as `refine` runs it: S = its own objective at the start, μ = REFINE_MU0.
        let (own, excess) = phase_with(&m, &data, refine, full, constrained::REFINE_MU0);
        assert!(excess <= constrained::FEASIBLE, "k = {k}: {excess}");
        let r = m.refine(&data, &cfg, refine).unwrap();
        assert!(
            (r.report.subnet_errors[k - 1] - own).abs() <= 1e-12 * own,
            "k = {k}: {} vs {own}",
            r.report.subnet_errors[k - 1]
        );
        // It ends feasible and lowers the full reconstruction by a tenth at least.
        assert!(own < 0.9 * full, "k = {k}: {own} against {full}");
    }
}
