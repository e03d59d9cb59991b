//! Analytic gradients against central finite differences (relative error < 1e-5).

use nalgebra::DMatrix;
use tag_gp::{Family, FitOptions, GpParams, Kernel, Noise, StationaryKernel};

fn data(n: usize, dim: usize) -> DMatrix<f64> {
    DMatrix::from_fn(n, dim, |i, d| {
        ((i * 7 + d * 3) as f64 * 0.37).sin() * (1.0 + d as f64 * 0.2)
    })
}

fn kernels(dim: usize) -> Vec<(String, StationaryKernel)> {
    let fams = [
        Family::SquaredExponential,
        Family::Matern12,
        Family::Matern32,
        Family::Matern52,
    ];
    let mut out = Vec::new();
    for f in fams {
        out.push((
            format!("{f:?} iso"),
            StationaryKernel::isotropic(f, 0.8).unwrap(),
        ));
        let ls: Vec<f64> = (0..dim).map(|d| 0.6 + 0.3 * d as f64).collect();
        out.push((format!("{f:?} ARD"), StationaryKernel::ard(f, &ls).unwrap()));
        out.push((
            format!("{f:?} iso+amp"),
            StationaryKernel::isotropic(f, 0.8)
                .unwrap()
                .with_amplitude(1.7)
                .unwrap(),
        ));
        out.push((
            format!("{f:?} ARD+amp"),
            StationaryKernel::ard(f, &ls)
                .unwrap()
                .with_amplitude(0.6)
                .unwrap(),
        ));
    }
    out
}

fn rel_err(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-6)
}

#[test]
fn kernel_gram_gradients_match_finite_differences() {
    let x = data(6, 3);
    for (name, k) in kernels(3) {
        let grads = k.gram_gradient(&x);
        let theta = k.theta();
        for p in 0..theta.len() {
            let h = 1e-5;
            let (mut kp, mut km) = (k.clone(), k.clone());
            let (mut tp, mut tm) = (theta.clone(), theta.clone());
            tp[p] += h;
            tm[p] -= h;
            kp.set_theta(&tp).unwrap();
            km.set_theta(&tm).unwrap();
            let fd = (kp.gram(&x) - km.gram(&x)) / (2.0 * h);
            for i in 0..6 {
                for j in 0..6 {
                    if i == j && matches!(k.family(), Family::Matern12) {
                        continue; // not differentiable at r = 0 in l; both are 0 there anyway.
                    }
                    let (a, b) = (grads[p][(i, j)], fd[(i, j)]);
                    assert!(
                        rel_err(a, b) < 1e-5,
                        "{name} θ[{p}] K[{i},{j}]: analytic {a:e} vs FD {b:e}"
                    );
                }
            }
        }
    }
}

#[test]
fn fast_gradient_contraction_equals_materialised_gradient() {
    let x = data(9, 3);
    let pts = tag_gp::Points::from_matrix(&x);
    let w = DMatrix::from_fn(9, 9, |i, j| ((i + j) as f64 * 0.3).cos());
    let wv: Vec<f64> = (0..81).map(|k| w[(k / 9, k % 9)]).collect();
    for (name, k) in kernels(3) {
        let fast = k.gram_gradient_dot(&pts, &wv);
        let full = k.gram_gradient(&x);
        for (p, g) in full.iter().enumerate() {
            let slow = g.component_mul(&w).sum();
            assert!(
                rel_err(fast[p], slow) < 1e-10,
                "{name} θ[{p}]: fused {} vs full {slow}",
                fast[p]
            );
        }
    }
}

#[test]
fn lml_gradient_matches_finite_differences() {
    let x = data(25, 3);
    let y = DMatrix::from_fn(25, 2, |i, c| ((i as f64) * 0.4 + c as f64).sin());
    let no_opt = FitOptions {
        optimize: false,
        ..FitOptions::default()
    };
    for (name, k) in kernels(3) {
        for noise in [
            Noise::Fixed(1e-2),
            Noise::Fitted {
                init: 3e-2,
                bounds: (1e-6, 1.0),
            },
        ] {
            let gp = GpParams::new(k.clone())
                .noise(noise)
                .fit_options(no_opt)
                .fit(&x, &y)
                .unwrap();
            let theta = gp.theta();
            let (lml, grad) = gp.log_marginal_likelihood_at(&theta).unwrap();
            assert!((lml - gp.log_marginal_likelihood()).abs() < 1e-10);
            for p in 0..theta.len() {
                let h = 1e-5;
                let (mut tp, mut tm) = (theta.clone(), theta.clone());
                tp[p] += h;
                tm[p] -= h;
                let fd = (gp.log_marginal_likelihood_at(&tp).unwrap().0
                    - gp.log_marginal_likelihood_at(&tm).unwrap().0)
                    / (2.0 * h);
                assert!(
                    rel_err(grad[p], fd) < 1e-5,
                    "{name} {noise:?} θ[{p}]: analytic {} vs FD {fd}",
                    grad[p]
                );
            }
        }
    }
}

#[test]
fn gradient_given_the_gram_matrix_equals_the_plain_contraction() {
    let x = data(12, 3);
    let pts = tag_gp::Points::from_matrix(&x);
    let w: Vec<f64> = (0..144)
        .map(|k| (((k / 12) + (k % 12)) as f64 * 0.21).sin())
        .collect();
    for (name, k) in kernels(3) {
        let g = k.gram(&x);
        let gv: Vec<f64> = (0..144).map(|i| g[(i / 12, i % 12)]).collect();
        let a = k.gram_gradient_dot(&pts, &w);
        let b = k.gram_gradient_dot_with_gram(&pts, &w, &gv);
        for (p, (x, y)) in a.iter().zip(&b).enumerate() {
            assert!(rel_err(*x, *y) < 1e-12, "{name} θ[{p}]: {x} vs {y}");
        }
    }
}
