//! Bad input is an `Err` with a message that says what to fix, never a panic.

use nalgebra::DMatrix;
use tag_gp::{
    ExactGp, Family, FitOptions, GpError, GpParams, MultiOutputGp, Noise, OutputMode,
    StationaryKernel,
};

fn se() -> StationaryKernel {
    StationaryKernel::squared_exponential(1.0).unwrap()
}

#[test]
fn empty_data_is_an_error() {
    let r = GpParams::new(se()).fit(&DMatrix::zeros(0, 2), &DMatrix::zeros(0, 1));
    assert!(matches!(r, Err(GpError::EmptyData)), "{r:?}");
}

#[test]
fn mismatched_dimensions_are_errors() {
    let x = DMatrix::from_element(5, 2, 0.5);
    assert!(matches!(
        GpParams::new(se()).fit(&x, &DMatrix::zeros(4, 1)),
        Err(GpError::DimensionMismatch { .. })
    ));
    let ard = StationaryKernel::ard(Family::SquaredExponential, &[1.0, 1.0, 1.0]).unwrap();
    assert!(matches!(
        GpParams::new(ard).fit(&x, &DMatrix::zeros(5, 1)),
        Err(GpError::DimensionMismatch { .. })
    ));
    let x = DMatrix::from_fn(5, 2, |i, d| (i + d) as f64);
    let gp = GpParams::new(se())
        .fit(&x, &DMatrix::from_element(5, 1, 1.0))
        .unwrap();
    assert!(matches!(
        gp.predict(&[1.0]),
        Err(GpError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        gp.predict_batch(&DMatrix::zeros(3, 3)),
        Err(GpError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        MultiOutputGp::fit(
            &GpParams::new(se()),
            OutputMode::PerOutput,
            &x,
            &DMatrix::zeros(5, 0)
        ),
        Err(GpError::DimensionMismatch { .. })
    ));
}

#[test]
fn nan_and_inf_are_errors_that_name_the_place() {
    let mut x = DMatrix::from_fn(5, 2, |i, d| (i + d) as f64);
    x[(3, 1)] = f64::NAN;
    match GpParams::new(se()).fit(&x, &DMatrix::from_element(5, 1, 1.0)) {
        Err(GpError::NonFinite {
            what: "x",
            row: 3,
            col: 1,
        }) => {}
        other => panic!("{other:?}"),
    }
    let x = DMatrix::from_fn(5, 2, |i, d| (i + d) as f64);
    let mut y = DMatrix::from_element(5, 1, 1.0);
    y[(2, 0)] = f64::INFINITY;
    assert!(matches!(
        GpParams::new(se()).fit(&x, &y),
        Err(GpError::NonFinite {
            what: "y",
            row: 2,
            col: 0
        })
    ));
    let gp = GpParams::new(se())
        .fit(&x, &DMatrix::from_element(5, 1, 1.0))
        .unwrap();
    assert!(matches!(
        gp.predict(&[f64::NAN, 0.0]),
        Err(GpError::NonFinite { .. })
    ));
}

#[test]
fn impossible_hyperparameters_are_errors() {
    assert!(matches!(
        StationaryKernel::squared_exponential(0.0),
        Err(GpError::InvalidHyperparameter { .. })
    ));
    assert!(matches!(
        StationaryKernel::squared_exponential(f64::NAN),
        Err(GpError::InvalidHyperparameter { .. })
    ));
    assert!(matches!(
        StationaryKernel::matern(1.0, 1.0),
        Err(GpError::InvalidHyperparameter { .. })
    ));
    assert!(matches!(
        se().with_length_scale_bounds((2.0, 1.0)),
        Err(GpError::InvalidBounds { .. })
    ));
    assert!(matches!(
        se().with_length_scale_bounds((0.0, 1.0)),
        Err(GpError::InvalidBounds { .. })
    ));
    let x = DMatrix::from_fn(5, 1, |i, _| i as f64);
    let y = DMatrix::from_element(5, 1, 1.0);
    assert!(matches!(
        GpParams::new(se()).noise(Noise::Fixed(0.0)).fit(&x, &y),
        Err(GpError::InvalidHyperparameter { .. })
    ));
    assert!(matches!(
        GpParams::new(se()).noise(Noise::Fixed(-1.0)).fit(&x, &y),
        Err(GpError::InvalidHyperparameter { .. })
    ));
    assert!(matches!(
        GpParams::new(se())
            .noise(Noise::Fitted {
                init: 1e-3,
                bounds: (1.0, 1e-2)
            })
            .fit(&x, &y),
        Err(GpError::InvalidBounds { .. })
    ));
    let opts = FitOptions {
        max_iters: 0,
        ..FitOptions::default()
    };
    assert!(matches!(
        GpParams::new(se()).fit_options(opts).fit(&x, &y),
        Err(GpError::InvalidHyperparameter { .. })
    ));
}

#[test]
fn cholesky_failure_says_to_increase_the_noise() {
    // Identical inputs with a tiny fixed noise and a huge length-scale: K is rank one.
    let x = DMatrix::from_fn(50, 1, |i, _| (i % 2) as f64 * 1e-9);
    let y = DMatrix::from_fn(50, 1, |i, _| (i % 3) as f64);
    let k = StationaryKernel::squared_exponential(1e4).unwrap();
    let opts = FitOptions {
        optimize: false,
        ..FitOptions::default()
    };
    match GpParams::new(k)
        .noise(Noise::Fixed(1e-300))
        .fit_options(opts)
        .fit(&x, &y)
    {
        Err(e @ GpError::NotPositiveDefinite { .. }) => {
            assert!(e.to_string().contains("increase the noise"))
        }
        Ok(gp) => assert!(
            gp.jitter() > 0.0,
            "a factorisation that succeeded must have needed jitter"
        ),
        Err(e) => panic!("unexpected error {e}"),
    }
}

#[test]
fn malformed_model_files_are_errors() {
    assert!(matches!(
        ExactGp::<StationaryKernel>::from_json("{not json"),
        Err(GpError::Malformed(_))
    ));
    assert!(matches!(
        ExactGp::<StationaryKernel>::from_json(r#"{"format":"other"}"#),
        Err(GpError::Malformed(_))
    ));
    let r = ExactGp::<StationaryKernel>::load(std::path::Path::new("/nonexistent/model.json"));
    assert!(matches!(r, Err(GpError::Io { .. })));
}

/// What a fit could not afford is refused before any work: more points than an exact GP takes (with the
/// local GP named), more restarts or iterations than the limits.
#[test]
fn an_unaffordable_fit_is_refused_before_it_starts() {
    let n = tag_gp::MAX_EXACT_POINTS + 1;
    let x = DMatrix::from_fn(n, 1, |i, _| i as f64);
    let y = DMatrix::zeros(n, 1);
    let e = GpParams::new(se()).fit(&x, &y).unwrap_err();
    assert!(
        matches!(e, GpError::TooManyPoints { n: m, .. } if m == n),
        "{e}"
    );
    assert!(e.to_string().contains("local GP"), "{e}");
    let (x, y) = (DMatrix::zeros(3, 1), DMatrix::zeros(3, 1));
    for (opts, name) in [
        (
            FitOptions {
                n_restarts: tag_gp::MAX_N_RESTARTS + 1,
                ..FitOptions::default()
            },
            "n_restarts",
        ),
        (
            FitOptions {
                max_iters: tag_gp::MAX_ITERS + 1,
                ..FitOptions::default()
            },
            "max_iters",
        ),
        (
            FitOptions {
                tol_grad: f64::NAN,
                ..FitOptions::default()
            },
            "tol_grad",
        ),
    ] {
        let e = GpParams::new(se())
            .fit_options(opts)
            .fit(&x, &y)
            .unwrap_err();
        assert!(e.to_string().contains(name), "{e}");
    }
}
