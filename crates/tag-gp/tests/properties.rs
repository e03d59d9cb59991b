//! Properties of the GP: direct dense LML, the Matérn ½ closed form, variance at training points, fitting
//! improves the LML, determinism of restarts, batch = single, covariance diagonal = variance, round-trips.

use nalgebra::{DMatrix, DVector};
use tag_gp::{
    ExactGp, Family, FitOptions, GpParams, Kernel, MultiOutputGp, Noise, OutputMode,
    StationaryKernel,
};

fn data(n: usize, dim: usize) -> (DMatrix<f64>, DMatrix<f64>) {
    let x = DMatrix::from_fn(n, dim, |i, d| ((i * 5 + d * 11) as f64 * 0.29).sin() * 1.5);
    let y = DMatrix::from_fn(n, 2, |i, c| {
        (x[(i, 0)] * (1.0 + c as f64)).sin() + 0.1 * ((i * 13) as f64).cos()
    });
    (x, y)
}

const NO_OPT: FitOptions = FitOptions {
    optimize: false,
    max_iters: 1,
    n_restarts: 0,
    seed: 0,
    tol_grad: 1e-9,
};

#[test]
fn lml_equals_direct_dense_computation() {
    let (x, y) = data(15, 2);
    let noise = 0.05;
    for k in [
        StationaryKernel::squared_exponential(0.9).unwrap(),
        StationaryKernel::matern(1.5, 0.5).unwrap(),
        StationaryKernel::ard(Family::Matern52, &[0.4, 1.3])
            .unwrap()
            .with_amplitude(2.0)
            .unwrap(),
    ] {
        let gp = GpParams::new(k.clone())
            .noise(Noise::Fixed(noise))
            .fit_options(NO_OPT)
            .fit(&x, &y)
            .unwrap();
        // Direct: LU inverse and determinant, no Cholesky.
        let ky = k.gram(&x) + DMatrix::identity(15, 15) * noise;
        let inv = ky.clone().try_inverse().unwrap();
        let det = ky.determinant();
        let mut direct = 0.0;
        for c in 0..2 {
            let yc: DVector<f64> = y.column(c).into_owned();
            direct += -0.5 * (yc.transpose() * &inv * &yc)[0]
                - 0.5 * det.ln()
                - 7.5 * (2.0 * std::f64::consts::PI).ln();
        }
        let ours = gp.log_marginal_likelihood();
        assert!(
            (ours - direct).abs() < 1e-9 * direct.abs().max(1.0),
            "{k:?}: {ours} vs {direct}"
        );
    }
}

#[test]
fn matern_half_is_exp_minus_d_over_l() {
    let k = StationaryKernel::matern(0.5, 0.7).unwrap();
    for (a, b) in [
        ([0.0f64, 0.0], [0.3, 0.4]),
        ([1.0, -2.0], [1.0, -2.0]),
        ([2.0, 1.0], [-1.0, 5.0]),
    ] {
        let d: f64 = ((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1])).sqrt();
        assert!((k.eval(&a, &b) - (-d / 0.7).exp()).abs() < 1e-15);
    }
    let se = StationaryKernel::squared_exponential(0.7).unwrap();
    assert!((se.eval(&[0.0, 0.0], &[0.3, 0.4]) - (-0.25f64 / (2.0 * 0.49)).exp()).abs() < 1e-15);
    assert_eq!(
        se.eval(&[1.0, 2.0], &[1.0, 2.0]),
        1.0,
        "eq. 7 has unit amplitude: k(s, s) = 1"
    );
}

#[test]
fn variance_at_training_points_is_at_most_the_noise() {
    let (x, y) = data(30, 3);
    for noise in [1e-6, 1e-3, 0.1] {
        let gp = GpParams::new(StationaryKernel::squared_exponential(1.0).unwrap())
            .noise(Noise::Fixed(noise))
            .fit_options(NO_OPT)
            .fit(&x, &y)
            .unwrap();
        for i in 0..30 {
            let s: Vec<f64> = x.row(i).iter().copied().collect();
            let (_, v) = gp.predict(&s).unwrap();
            assert!(
                v <= noise + 1e-9,
                "noise {noise}: var at training point {i} = {v}"
            );
        }
    }
}

#[test]
fn fitting_never_lowers_the_lml_and_is_deterministic() {
    let (x, y) = data(40, 3);
    let k0 = StationaryKernel::ard(Family::SquaredExponential, &[3.0, 0.2, 1.0]).unwrap();
    let noise = Noise::Fitted {
        init: 0.3,
        bounds: (1e-6, 10.0),
    };
    let init = GpParams::new(k0.clone())
        .noise(noise)
        .fit_options(NO_OPT)
        .fit(&x, &y)
        .unwrap();
    let opts = FitOptions {
        n_restarts: 3,
        seed: 42,
        ..FitOptions::default()
    };
    let a = GpParams::new(k0.clone())
        .noise(noise)
        .fit_options(opts)
        .fit(&x, &y)
        .unwrap();
    let b = GpParams::new(k0.clone())
        .noise(noise)
        .fit_options(opts)
        .fit(&x, &y)
        .unwrap();
    assert!(
        a.log_marginal_likelihood() >= init.log_marginal_likelihood(),
        "{} < {}",
        a.log_marginal_likelihood(),
        init.log_marginal_likelihood()
    );
    assert!(
        a.log_marginal_likelihood() > init.log_marginal_likelihood() + 1.0,
        "the fit should improve a poor start"
    );
    assert_eq!(a.theta(), b.theta(), "same seed, same fit");
}

#[test]
fn batch_single_and_covariance_agree() {
    let (x, y) = data(50, 4);
    let gp = GpParams::new(StationaryKernel::matern(2.5, 1.2).unwrap())
        .noise(Noise::Fixed(1e-4))
        .fit_options(NO_OPT)
        .fit(&x, &y)
        .unwrap();
    let q = DMatrix::from_fn(7, 4, |i, d| ((i + 3 * d) as f64 * 0.77).cos());
    let (bm, bv) = gp.predict_batch(&q).unwrap();
    let cov = gp.predict_covariance(&q).unwrap();
    for i in 0..7 {
        let s: Vec<f64> = q.row(i).iter().copied().collect();
        let (m, v) = gp.predict(&s).unwrap();
        assert!((m[0] - bm[(i, 0)]).abs() < 1e-12 && (m[1] - bm[(i, 1)]).abs() < 1e-12);
        assert!((v - bv[i]).abs() < 1e-12, "{v} vs {}", bv[i]);
        assert!((cov[(i, i)] - v).abs() < 1e-12);
        for j in 0..7 {
            assert!((cov[(i, j)] - cov[(j, i)]).abs() < 1e-12);
        }
    }
}

#[test]
fn per_output_mode_fits_each_component_and_takes_the_max_variance() {
    let (x, y) = data(30, 2);
    let params = GpParams::new(StationaryKernel::squared_exponential(1.0).unwrap())
        .noise(Noise::Fixed(1e-3));
    let model = MultiOutputGp::fit(&params, OutputMode::PerOutput, &x, &y).unwrap();
    assert_eq!(model.gps().len(), 2);
    let l0 = model.gps()[0].kernel().length_scales()[0];
    let l1 = model.gps()[1].kernel().length_scales()[0];
    assert!(
        (l0 - l1).abs() > 1e-3,
        "components have their own hyperparameters: {l0} vs {l1}"
    );
    let s = [0.2, -0.4];
    let adv = model.advise(&s).unwrap();
    for c in 0..2 {
        let (m, v) = model.gps()[c].predict(&s).unwrap();
        assert_eq!(adv.mean[c], m[0]);
        assert_eq!(adv.variances[c], v);
    }
    assert_eq!(adv.sigma2, adv.variances[0].max(adv.variances[1]));
    let (bm, bs) = model
        .advise_batch(&DMatrix::from_row_slice(1, 2, &s))
        .unwrap();
    assert!((bm[(0, 0)] - adv.mean[0]).abs() < 1e-12 && (bs[0] - adv.sigma2).abs() < 1e-12);
}

#[test]
fn serialisation_round_trip_gives_identical_predictions() {
    let (x, y) = data(25, 3);
    let params = GpParams::new(
        StationaryKernel::ard(Family::Matern32, &[1.0, 0.5, 2.0])
            .unwrap()
            .with_amplitude(1.3)
            .unwrap(),
    )
    .noise(Noise::Fitted {
        init: 1e-2,
        bounds: (1e-6, 1.0),
    });
    for mode in [OutputMode::PerOutput, OutputMode::Shared] {
        let model = MultiOutputGp::fit(&params, mode, &x, &y).unwrap();
        let dir = std::env::temp_dir().join(format!(
            "tag-gp-roundtrip-{}-{mode:?}.json",
            std::process::id()
        ));
        model.save(&dir).unwrap();
        let back = MultiOutputGp::<StationaryKernel>::load(&dir).unwrap();
        std::fs::remove_file(&dir).ok();
        for i in 0..10 {
            let s = [
                (i as f64 * 0.3).sin(),
                (i as f64 * 0.7).cos(),
                i as f64 * 0.1,
            ];
            assert_eq!(
                model.advise(&s).unwrap(),
                back.advise(&s).unwrap(),
                "{mode:?} state {i}"
            );
        }
    }
    let gp = params.fit(&x, &y).unwrap();
    let back = ExactGp::<StationaryKernel>::from_json(&gp.to_json().unwrap()).unwrap();
    assert_eq!(
        gp.predict(&[0.1, 0.2, 0.3]).unwrap(),
        back.predict(&[0.1, 0.2, 0.3]).unwrap()
    );
    assert_eq!(gp.log_marginal_likelihood(), back.log_marginal_likelihood());
}

#[test]
fn fits_are_bit_identical_across_repeats_with_parallel_threads() {
    // Large enough that the parallel paths (Gram rows, W, the gradient, faer's kernels) split work.
    let (x, y) = data(400, 4);
    let params = GpParams::new(StationaryKernel::squared_exponential(1.0).unwrap())
        .noise(Noise::Fitted {
            init: 1e-2,
            bounds: (1e-6, 1.0),
        })
        .fit_options(FitOptions {
            n_restarts: 1,
            seed: 3,
            ..FitOptions::default()
        });
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let fits: Vec<_> = (0..4)
        .map(|_| pool.install(|| params.fit(&x, &y).unwrap()))
        .collect();
    let q = [0.1, -0.2, 0.3, 0.05];
    for f in &fits[1..] {
        assert_eq!(f.theta(), fits[0].theta());
        assert_eq!(
            f.log_marginal_likelihood().to_bits(),
            fits[0].log_marginal_likelihood().to_bits()
        );
        assert_eq!(f.predict(&q).unwrap(), fits[0].predict(&q).unwrap());
    }
}

/// `advise_gated` decides eq. 16's gate σ²(s) < T_gp as `advise_into` does on every state and threshold; where
/// the teacher is confident it gives `advise_into`'s advice bit for bit, elsewhere a lower bound ≥ T_gp of
/// σ²(s), and in the per-output mode it stops at the first component that settles the gate.
#[test]
fn gated_advice_decides_as_full_advice_and_stops_early() {
    let (x, y) = data(40, 3);
    let params = GpParams::new(StationaryKernel::squared_exponential(1.0).unwrap())
        .noise(Noise::Fixed(1e-3));
    let mut stopped_early = 0;
    for mode in [OutputMode::PerOutput, OutputMode::Shared] {
        let model = MultiOutputGp::fit(&params, mode, &x, &y).unwrap();
        let mut ws = tag_gp::TeacherWorkspace::default();
        let (mut mean, mut var) = (vec![0.0; 2], vec![0.0; 2]);
        let (mut gmean, mut gvar) = (vec![0.0; 2], vec![0.0; 2]);
        for i in 0..60 {
            // From near the training inputs to far from them.
            let r = i as f64 * 0.1;
            let s = [r * (i as f64).sin(), 0.3 - r, (i as f64 * 0.7).cos() * r];
            let full = model.advise_into(&s, &mut ws, &mut mean, &mut var).unwrap();
            for t_gp in [1e-4, 1e-3, 3e-3, 1e-2, 0.1, 0.5, 1.0, 2.0] {
                let v = model
                    .advise_gated(&s, t_gp, &mut ws, &mut gmean, &mut gvar)
                    .unwrap();
                assert_eq!(
                    v < t_gp,
                    full < t_gp,
                    "state {i}, T_gp {t_gp}: {v} vs {full}"
                );
                if full < t_gp {
                    assert_eq!(v.to_bits(), full.to_bits());
                    assert_eq!((&gmean, &gvar), (&mean, &var));
                } else {
                    assert!(v >= t_gp && v <= full, "{v} not in [{t_gp}, {full}]");
                    stopped_early += usize::from(v < full);
                }
            }
        }
    }
    assert!(
        stopped_early > 0,
        "no state settled before the last component"
    );
}
