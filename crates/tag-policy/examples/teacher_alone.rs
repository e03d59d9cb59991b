//! The GP teacher alone as the policy on sparse-reach (Table III's "GP" column), for several kernel settings:
//! `cargo run --release -p tag-policy --example teacher_alone -- [SIZE]`. Prints the mean return of 50 test
//! episodes, the share of states with σ² < T_gp = 0.04, and the fitted hyperparameters.

mod support;

use tag_envs::Demonstrations;
use tag_gp::FitOptions;
use tag_policy::{GpTeacher, GpTeacherConfig, KernelConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let size: u32 = std::env::args().nth(1).map_or(Ok(10), |s| s.parse())?;
    let demos = Demonstrations::load(std::path::Path::new(&format!(
        "data/demos/sparse-reach-L{size}.jsonl"
    )))?;
    let mut configs: Vec<(String, GpTeacherConfig)> =
        vec![("default (ML-II fit)".into(), GpTeacherConfig::default())];
    for l in [0.5, 1.0, 2.0] {
        configs.push((
            format!("fixed l = {l}"),
            GpTeacherConfig {
                kernel: KernelConfig {
                    length_scale: l,
                    ..KernelConfig::default()
                },
                fit: FitOptions {
                    optimize: false,
                    ..FitOptions::default()
                },
                ..GpTeacherConfig::default()
            },
        ));
    }
    for (name, cfg) in configs {
        let mut teacher = GpTeacher::fit(&demos, &cfg)?;
        let r = support::run_alone(&mut teacher, &mut tag_envs::sparse_reach(size)?, 50, 0.04)?;
        let ls: Vec<Vec<f64>> = teacher
            .model()
            .gps()
            .iter()
            .map(|g| g.kernel().length_scales())
            .collect();
        println!(
            "L={size} {name:22} return {:7.2}  reached {:2}/50  sigma2<T_gp on {:5.1}% of states  l {ls:?}",
            r.mean_return,
            r.reached,
            100.0 * r.confident_share
        );
    }
    Ok(())
}
