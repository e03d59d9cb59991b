//! tag-gp against scikit-learn 1.9.1: numbers pasted by `tests/reference/sklearn_reference.py` into
//! `data/sklearn_reference.rs` (see the header of that file for the versions).

#[path = "data/sklearn_reference.rs"]
mod sklearn_reference_data;

use nalgebra::DMatrix;
use sklearn_reference_data as r;
use tag_gp::{ExactGp, FitOptions, GpParams, MultiOutputGp, Noise, OutputMode, StationaryKernel};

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
