//! Times one LML evaluation (with gradient) and a 10-iteration fit on the bench's n = 1000 data set.
//! `cargo run --release -p tag-gp --example fit_profile`
use nalgebra::DMatrix;
use std::time::Instant;
use tag_gp::{FitOptions, GpParams, Noise, StationaryKernel};

fn main() {
    let (n, dim, m) = (1000, 17, 6);
    let x = DMatrix::from_fn(n, dim, |i, d| {
        (0.1 * i as f64 * (d + 1) as f64 + 0.7 * d as f64).sin()
    });
    let y = DMatrix::from_fn(n, m, |i, c| {
        let s: f64 = (0..dim).map(|d| x[(i, d)]).sum();
        (s * (c + 1) as f64 / dim as f64).sin()
    });
    let p =
        GpParams::new(StationaryKernel::squared_exponential(1.0).unwrap()).noise(Noise::Fitted {
            init: 1e-2,
            bounds: (1e-5, 1e5),
        });
    let gp = p
        .clone()
        .fit_options(FitOptions {
            optimize: false,
            ..FitOptions::default()
        })
        .fit(&x, &y)
        .unwrap();
    let theta = gp.theta();
    {
        use faer::linalg::solvers::DenseSolveCore;
        use tag_gp::Kernel;
        let k = gp.kernel();
        let t = Instant::now();
        let g = k.gram(&x);
        println!(
            "gram (nalgebra out): {:.1} ms",
            t.elapsed().as_secs_f64() * 1e3
        );
        let mut fm = faer::Mat::from_fn(n, n, |i, j| g[(i, j)]);
        for i in 0..n {
            fm[(i, i)] += 1e-2;
        }
        let t = Instant::now();
        let llt = fm.llt(faer::Side::Lower).unwrap();
        println!("faer llt: {:.1} ms", t.elapsed().as_secs_f64() * 1e3);
        let t = Instant::now();
        let inv = llt.inverse();
        println!(
            "faer inverse: {:.1} ms {}",
            t.elapsed().as_secs_f64() * 1e3,
            inv[(0, 0)]
        );
    }
    let t = Instant::now();
    for _ in 0..5 {
        gp.log_marginal_likelihood_at(&theta).unwrap();
    }
    println!(
        "one LML+grad evaluation: {:.1} ms",
        t.elapsed().as_secs_f64() * 1e3 / 5.0
    );
    let t = Instant::now();
    let fitted = p
        .fit_options(FitOptions {
            max_iters: 10,
            ..FitOptions::default()
        })
        .fit(&x, &y)
        .unwrap();
    println!(
        "fit 10 iters: {:.1} ms, theta {:?}, lml {}, {:?}",
        t.elapsed().as_secs_f64() * 1e3,
        fitted.theta(),
        fitted.log_marginal_likelihood(),
        fitted.fit_report()
    );
}
