//! Shared by the teacher examples: the teacher alone as the policy (Table III's "GP" column).

use tag_envs::Env;
use tag_policy::Teacher;

/// What the teacher alone did over the test episodes.
pub struct Alone {
    /// Mean episode return.
    pub mean_return: f64,
    /// Episodes that ended by reaching the target (terminated).
    pub reached: usize,
    /// Share of visited states where σ² < `t_gp`.
    pub confident_share: f64,
}

/// Runs `teacher`'s advice f(s) as the policy for `episodes` test episodes (seeds 10⁹ + i).
pub fn run_alone(
    teacher: &mut impl Teacher,
    env: &mut impl Env,
    episodes: u64,
    t_gp: f64,
) -> Result<Alone, Box<dyn std::error::Error>> {
    let (mut total, mut confident, mut steps, mut reached) = (0.0, 0usize, 0usize, 0usize);
    for ep in 0..episodes {
        let run =
            tag_policy::teacher_episode(teacher, env, Some(1_000_000_000 + ep), 1_000_000, |o| {
                o.to_vec()
            })?;
        if run.unadvised > 0 {
            return Err("the teacher gave no advice".into());
        }
        total += run.ret;
        reached += usize::from(run.terminated);
        confident += run.sigma2.iter().filter(|&&s2| s2 < t_gp).count();
        steps += run.steps();
    }
    Ok(Alone {
        mean_return: total / episodes as f64,
        reached,
        confident_share: confident as f64 / steps.max(1) as f64,
    })
}
