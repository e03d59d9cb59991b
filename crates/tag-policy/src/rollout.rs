//! The teacher alone as a policy: its mean action f(s) (eq. 14), clipped to the action box, for one episode.
//! Table III's "GP" column, the teacher examples and the T_gp guideline (Appendix C) all run it.

use tag_envs::{ActionBox, Env};

use crate::error::Result;
use crate::teacher::Teacher;

/// What one episode of the teacher alone did.
#[derive(Clone, Debug, PartialEq)]
pub struct TeacherEpisode {
    /// The undelayed return.
    pub ret: f64,
    /// The episode ended by termination (not by its time limit).
    pub terminated: bool,
    /// σ²(s) at every state where the teacher advised, in order.
    pub sigma2: Vec<f64>,
    /// States where the teacher gave no advice (the zero action was taken).
    pub unadvised: usize,
}

impl TeacherEpisode {
    /// Steps taken.
    pub fn steps(&self) -> usize {
        self.sigma2.len() + self.unadvised
    }
}

/// One episode from `env.reset(seed)` with f(s) as the action, clipped to the action box (the zero action
/// where the teacher gives none), for at most `max_steps` steps. `perturb` maps each observation to what the
/// teacher sees (the identity, or Appendix C's observation noise).
pub fn teacher_episode<T, E>(
    teacher: &mut T,
    env: &mut E,
    seed: Option<u64>,
    max_steps: usize,
    mut perturb: impl FnMut(&[f64]) -> Vec<f64>,
) -> Result<TeacherEpisode>
where
    T: Teacher + ?Sized,
    E: Env + ?Sized,
{
    let action_box = ActionBox::of(env.action_space())?;
    let mut action = vec![0.0; action_box.dim()];
    let mut obs = env.reset(seed)?;
    let mut out = TeacherEpisode {
        ret: 0.0,
        terminated: false,
        sigma2: Vec::new(),
        unadvised: 0,
    };
    for _ in 0..max_steps {
        match teacher.advise_into(&perturb(&obs), &mut action)? {
            Some(s2) => out.sigma2.push(s2),
            None => {
                action.iter_mut().for_each(|a| *a = 0.0);
                out.unadvised += 1;
            }
        }
        action_box.clip(&mut action);
        let step = env.step(&action)?;
        out.ret += step.dense_reward();
        if step.done() {
            out.terminated = step.terminated;
            break;
        }
        obs = step.obs;
    }
    Ok(out)
}
