//! The GP teacher alone as the policy on sparse-reach (Table III's "GP" column), for several kernel settings:
//! `cargo run --release -p tag-policy --example teacher_alone -- [SIZE]`. Prints the mean return of 50 test
//! episodes, the share of states with σ² < T_gp = 0.04, and the fitted hyperparameters.

use tag_envs::{Demonstrations, Env};
use tag_gp::FitOptions;
use tag_policy::{GpTeacher, GpTeacherConfig, KernelConfig, Teacher};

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
        let mut env = tag_envs::sparse_reach(size)?;
        let (mut total, mut confident, mut steps) = (0.0, 0usize, 0usize);
        let episodes = 50;
        for ep in 0..episodes {
            let mut obs = env.reset(Some(1_000_000_000 + ep))?;
            loop {
                let (a, s2) = teacher.advise(&obs)?.ok_or("no advice")?;
                confident += usize::from(s2 < 0.04);
                steps += 1;
                let st = env.step(&a)?;
                total += st.reward;
                if st.done() {
                    break;
                }
                obs = st.obs;
            }
        }
        let ls: Vec<Vec<f64>> = teacher
            .model()
            .gps()
            .iter()
            .map(|g| g.kernel().length_scales())
            .collect();
        println!(
            "L={size} {name:22} return {:7.2}  sigma2<T_gp on {:5.1}% of states  l {ls:?}",
            total / episodes as f64,
            100.0 * confident as f64 / steps as f64
        );
    }
    Ok(())
}
