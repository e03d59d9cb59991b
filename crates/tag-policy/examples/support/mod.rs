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
        let mut obs = env.reset(Some(1_000_000_000 + ep))?;
        loop {
            let (a, s2) = teacher.advise(&obs)?.ok_or("the teacher gave no advice")?;
            confident += usize::from(s2 < t_gp);
            steps += 1;
            let st = env.step(&a)?;
            total += st.reward;
            if st.done() {
                reached += usize::from(st.terminated);
                break;
            }
            obs = st.obs;
        }
    }
    Ok(Alone {
        mean_return: total / episodes as f64,
        reached,
        confident_share: confident as f64 / steps.max(1) as f64,
    })
}
