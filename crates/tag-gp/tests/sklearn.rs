//! tag-gp against scikit-learn 1.9.1: numbers pasted by `tests/reference/sklearn_reference.py` into
//! `data/sklearn_reference.rs` (see the header of that file for the versions).

#[path = "data/sklearn_reference.rs"]
mod sklearn_reference_data;

use nalgebra::DMatrix;
use sklearn_reference_data as r;
use tag_gp::{
    ExactGp, FitOptions, GpParams, MultiOutputGp, Noise, OutputMode, Sigma2Reading,
    StationaryKernel,
};

fn data() -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let x = DMatrix::from_row_slice(r::N, r::D, &r::X);
    let y = DMatrix::from_row_slice(r::N, 2, &r::Y);
    let q = DMatrix::from_row_slice(5, r::D, &r::XQ);
    (x, y, q)
}

fn fixed(kernel: StationaryKernel) -> GpParams {
    GpParams::new(kernel)
        .noise(Noise::Fixed(r::ALPHA))
        .fit_options(FitOptions {
            optimize: false,
            ..FitOptions::default()
        })
}

fn close(a: f64, b: f64, tol: f64, what: &str) {
    assert!(
        (a - b).abs() <= tol,
        "{what}: ours {a:.15e} vs scikit-learn {b:.15e} (|diff| {:.3e} > {tol:e})",
        (a - b).abs()
    );
}

fn check_fixed(gp: &ExactGp, q: &DMatrix<f64>, lml: f64, mean: &[f64], std: &[f64], name: &str) {
    close(
        gp.log_marginal_likelihood(),
        lml,
        1e-8,
        &format!("{name} LML"),
    );
    for j in 0..5 {
        let row: Vec<f64> = q.row(j).iter().copied().collect();
        let (m, v) = gp.predict(&row).unwrap();
        close(m[0], mean[j], 1e-8, &format!("{name} mean[{j}]"));
        close(v.sqrt(), std[j], 1e-8, &format!("{name} std[{j}]"));
    }
    let (bm, bv) = gp.predict_batch(q).unwrap();
    for j in 0..5 {
        close(
            bm[(j, 0)],
            mean[j],
            1e-8,
            &format!("{name} batch mean[{j}]"),
        );
        close(
            bv[j].sqrt(),
            std[j],
            1e-8,
            &format!("{name} batch std[{j}]"),
        );
    }
}

#[test]
fn fixed_kernels_match_sklearn_lml_mean_and_std() {
    let (x, y, q) = data();
    let y0 = y.columns(0, 1).into_owned();
    let cases = [
        (
            "RBF",
            StationaryKernel::squared_exponential(0.7).unwrap(),
            r::RBF_LML,
            r::RBF_MEAN,
            r::RBF_STD,
        ),
        (
            "M12",
            StationaryKernel::matern(0.5, 0.7).unwrap(),
            r::M12_LML,
            r::M12_MEAN,
            r::M12_STD,
        ),
        (
            "M32",
            StationaryKernel::matern(1.5, 0.7).unwrap(),
            r::M32_LML,
            r::M32_MEAN,
            r::M32_STD,
        ),
        (
            "M52",
            StationaryKernel::matern(2.5, 0.7).unwrap(),
            r::M52_LML,
            r::M52_MEAN,
            r::M52_STD,
        ),
    ];
    for (name, k, lml, mean, std) in cases {
        let gp = fixed(k).fit(&x, &y0).unwrap();
        check_fixed(&gp, &q, lml, &mean, &std, name);
    }
}

#[test]
fn shared_two_outputs_match_sklearn() {
    let (x, y, q) = data();
    let model = MultiOutputGp::fit(
        &fixed(StationaryKernel::squared_exponential(0.7).unwrap()),
        OutputMode::Shared,
        &x,
        &y,
    )
    .unwrap();
    close(
        model.gps()[0].log_marginal_likelihood(),
        r::SHARED_LML,
        1e-8,
        "shared LML",
    );
    for j in 0..5 {
        let s: Vec<f64> = q.row(j).iter().copied().collect();
        let adv = model.advise(&s).unwrap();
        for c in 0..2 {
            close(adv.mean[c], r::SHARED_MEAN[j * 2 + c], 1e-8, "shared mean");
            close(
                adv.variances[c].sqrt(),
                r::SHARED_STD[j * 2 + c],
                1e-8,
                "shared std",
            );
        }
        close(
            adv.sigma2.sqrt(),
            r::SHARED_STD[j * 2],
            1e-8,
            "shared sigma2",
        );
    }
}

#[test]
fn optimised_length_scales_match_sklearn() {
    let (x, y, _) = data();
    let y0 = y.columns(0, 1).into_owned();
    for (k, l_ref, lml_ref, name) in [
        (
            StationaryKernel::squared_exponential(1.0).unwrap(),
            r::OPT_RBF_LENGTH_SCALE,
            r::OPT_RBF_LML,
            "RBF",
        ),
        (
            StationaryKernel::matern(2.5, 1.0).unwrap(),
            r::OPT_M52_LENGTH_SCALE,
            r::OPT_M52_LML,
            "Matern 5/2",
        ),
    ] {
        let gp = GpParams::new(k)
            .noise(Noise::Fixed(r::ALPHA))
            .fit(&x, &y0)
            .unwrap();
        let l = gp.kernel().length_scales()[0];
        assert!(
            (l / l_ref - 1.0).abs() < 1e-3,
            "{name}: fitted l = {l}, scikit-learn {l_ref}"
        );
        close(
            gp.log_marginal_likelihood(),
            lml_ref,
            1e-6,
            &format!("{name} fitted LML"),
        );
    }
}

#[test]
fn fitted_noise_matches_sklearn_white_kernel() {
    let (x, y, q) = data();
    let y0 = y.columns(0, 1).into_owned();
    let gp = GpParams::new(StationaryKernel::squared_exponential(1.0).unwrap())
        .noise(Noise::Fitted {
            init: 1e-2,
            bounds: (1e-5, 1e5),
        })
        .fit(&x, &y0)
        .unwrap();
    let l = gp.kernel().length_scales()[0];
    assert!(
        (l / r::OPT_WHITE_LENGTH_SCALE - 1.0).abs() < 1e-3,
        "l = {l}"
    );
    assert!(
        (gp.noise() / r::OPT_WHITE_NOISE - 1.0).abs() < 1e-3,
        "noise = {}",
        gp.noise()
    );
    close(
        gp.log_marginal_likelihood(),
        r::OPT_WHITE_LML,
        1e-6,
        "white LML",
    );
    for j in 0..5 {
        let s: Vec<f64> = q.row(j).iter().copied().collect();
        let (m, v) = gp.predict(&s).unwrap();
        // Eq. 10 is the latent variance; scikit-learn's WhiteKernel std adds the noise.
        close(
            (v + gp.noise()).sqrt(),
            r::OPT_WHITE_STD[j],
            1e-5,
            "white std",
        );
        close(m[0], r::OPT_WHITE_MEAN[j], 1e-5, "white mean");
    }
}

/// The per-output teacher (eq. 13) under a σ² reading, at fixed hyperparameters, against scikit-learn's
/// `GaussianProcessRegressor(normalize_y=True)` fitted column by column.
fn reading_model(
    base: StationaryKernel,
    white: bool,
    mode: OutputMode,
) -> MultiOutputGp<StationaryKernel> {
    let (x, y, _) = data();
    let kernel = base.with_amplitude(r::AMP).unwrap();
    // scikit-learn's K_y: the WhiteKernel's noise plus alpha = 1e-10 (with a WhiteKernel), else alpha.
    let noise = if white { r::NOISE_W + 1e-10 } else { r::ALPHA };
    let params = fixed(kernel).noise(Noise::Fixed(noise));
    let reading = Sigma2Reading {
        normalize_y: true,
        noise_in_sigma2: white,
    };
    MultiOutputGp::fit_with(&params, mode, reading, &x, &y).unwrap()
}

/// A scikit-learn reference case: name, kernel, with a WhiteKernel, LML per output, means and stds (2 × 5).
type ReadingCase = (
    &'static str,
    StationaryKernel,
    bool,
    [f64; 2],
    [f64; 10],
    [f64; 10],
);

#[test]
fn normalize_y_with_an_amplitude_matches_sklearn_per_output() {
    let (_, _, q) = data();
    let cases: [ReadingCase; 4] = [
        (
            "C * RBF",
            StationaryKernel::squared_exponential(0.7).unwrap(),
            false,
            r::NRBF_LML,
            r::NRBF_MEAN,
            r::NRBF_STD,
        ),
        (
            "C * RBF + White",
            StationaryKernel::squared_exponential(0.7).unwrap(),
            true,
            r::NRBF_WHITE_LML,
            r::NRBF_WHITE_MEAN,
            r::NRBF_WHITE_STD,
        ),
        (
            "C * Matern 3/2",
            StationaryKernel::matern(1.5, 0.7).unwrap(),
            false,
            r::NM32_LML,
            r::NM32_MEAN,
            r::NM32_STD,
        ),
        (
            "C * Matern 3/2 + White",
            StationaryKernel::matern(1.5, 0.7).unwrap(),
            true,
            r::NM32_WHITE_LML,
            r::NM32_WHITE_MEAN,
            r::NM32_WHITE_STD,
        ),
    ];
    for (name, base, white, lml, mean, std) in cases {
        let model = reading_model(base, white, OutputMode::PerOutput);
        for (c, lml_c) in lml.iter().enumerate() {
            // The LML is the standardised targets' (scikit-learn's `log_marginal_likelihood_value_`).
            close(
                model.gps()[c].log_marginal_likelihood(),
                *lml_c,
                1e-6,
                &format!("{name} LML[{c}]"),
            );
        }
        let (bm, bs2) = model.advise_batch(&q).unwrap();
        for j in 0..5 {
            let s: Vec<f64> = q.row(j).iter().copied().collect();
            let advice = model.advise(&s).unwrap();
            for c in 0..2 {
                let what = format!("{name} output {c} state {j}");
                close(
                    advice.mean[c],
                    mean[c * 5 + j],
                    1e-6,
                    &format!("{what} mean"),
                );
                close(
                    advice.variances[c].sqrt(),
                    std[c * 5 + j],
                    1e-6,
                    &format!("{what} std"),
                );
                close(
                    bm[(j, c)],
                    mean[c * 5 + j],
                    1e-6,
                    &format!("{what} batch mean"),
                );
            }
            // Eq. 14 on the rescaled variances, single and batch alike.
            let max = advice.variances.iter().copied().fold(f64::MIN, f64::max);
            assert_eq!(advice.sigma2, max, "{name}: σ² is the max of the Var_i");
            close(bs2[j], max, 1e-12, &format!("{name} batch σ²[{j}]"));
        }
    }
}

#[test]
fn normalize_y_shared_hyperparameters_match_sklearn_2d_targets() {
    let (_, _, q) = data();
    let model = reading_model(
        StationaryKernel::matern(1.5, 0.7).unwrap(),
        false,
        OutputMode::Shared,
    );
    close(
        model.gps()[0].log_marginal_likelihood(),
        r::NSHARED_LML,
        1e-6,
        "shared LML",
    );
    for j in 0..5 {
        let s: Vec<f64> = q.row(j).iter().copied().collect();
        let advice = model.advise(&s).unwrap();
        for c in 0..2 {
            close(
                advice.mean[c],
                r::NSHARED_MEAN[j * 2 + c],
                1e-6,
                "shared mean",
            );
            // One factorisation, but a variance per output: the standardised one times std_c².
            close(
                advice.variances[c].sqrt(),
                r::NSHARED_STD[j * 2 + c],
                1e-6,
                "shared std",
            );
        }
    }
}

#[test]
fn fitted_amplitude_length_scale_and_noise_under_normalize_y_match_sklearn() {
    let (x, y, q) = data();
    let y0 = y.columns(0, 1).into_owned();
    let kernel = StationaryKernel::matern(1.5, 1.0)
        .unwrap()
        .with_amplitude(1.0)
        .unwrap();
    let params = GpParams::new(kernel).noise(Noise::Fitted {
        init: 1e-2,
        bounds: (1e-5, 1e5),
    });
    let reading = Sigma2Reading {
        normalize_y: true,
        noise_in_sigma2: true,
    };
    let model = MultiOutputGp::fit_with(&params, OutputMode::PerOutput, reading, &x, &y0).unwrap();
    let gp = &model.gps()[0];
    let rel = |a: f64, b: f64, what: &str| {
        assert!(
            (a / b - 1.0).abs() < 1e-3,
            "{what}: ours {a}, scikit-learn {b}"
        )
    };
    rel(gp.kernel().amplitude(), r::OPT_N_AMP, "amplitude");
    rel(
        gp.kernel().length_scales()[0],
        r::OPT_N_LENGTH_SCALE,
        "length-scale",
    );
    rel(gp.noise(), r::OPT_N_NOISE, "noise (on its lower bound)");
    close(
        gp.log_marginal_likelihood(),
        r::OPT_N_LML,
        1e-6,
        "fitted LML",
    );
    for j in 0..5 {
        let s: Vec<f64> = q.row(j).iter().copied().collect();
        let advice = model.advise(&s).unwrap();
        // Two optimisers stop at slightly different points: the predictions agree to 1e-5, not to round-off.
        close(advice.mean[0], r::OPT_N_MEAN[j], 1e-5, "fitted mean");
        close(advice.sigma2.sqrt(), r::OPT_N_STD[j], 1e-5, "fitted std");
    }
}

#[test]
fn a_reading_survives_save_and_load_and_the_default_file_is_unchanged() {
    let (x, y, q) = data();
    let model = reading_model(
        StationaryKernel::matern(1.5, 0.7).unwrap(),
        true,
        OutputMode::PerOutput,
    );
    let back = MultiOutputGp::<StationaryKernel>::from_json(&model.to_json().unwrap()).unwrap();
    assert_eq!(back.reading(), model.reading());
    let s: Vec<f64> = q.row(2).iter().copied().collect();
    assert_eq!(back.advise(&s).unwrap(), model.advise(&s).unwrap());
    // The paper's reading writes no reading fields, so files written before readings existed still load.
    let plain = MultiOutputGp::fit(
        &fixed(StationaryKernel::matern(1.5, 0.7).unwrap()),
        OutputMode::PerOutput,
        &x,
        &y,
    )
    .unwrap();
    let json = plain.to_json().unwrap();
    assert!(
        !json.contains("\"reading\"") && !json.contains("\"scale\""),
        "{json}"
    );
    // A wrong number of (mean, std) pairs is refused, not silently used.
    let shared = reading_model(
        StationaryKernel::matern(1.5, 0.7).unwrap(),
        false,
        OutputMode::Shared,
    );
    let gps = shared.gps().to_vec();
    let err = MultiOutputGp::from_gps(OutputMode::Shared, gps)
        .unwrap()
        .with_reading(shared.reading(), vec![(0.0, 1.0)])
        .unwrap_err();
    assert!(err.to_string().contains("standardised actions"), "{err}");
}
