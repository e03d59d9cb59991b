//! The training loop with a scripted agent and teacher: guided decisions, κ gate, eq. 24 shaping, records.

use tag_agents::{
    Agent, AgentError, EpochRecord, LearnerKind, Losses, Result, TrainConfig, TrainOptions,
    Transition, train,
};
use tag_envs::Env;
use tag_policy::{GuidedParams, GuidedPolicy, RewardShaping, Teacher};

/// A teacher that always advises 0.5 with full confidence.
struct Constant;
impl Teacher for Constant {
    fn state_dim(&self) -> usize {
        3
    }
    fn action_dim(&self) -> usize {
        1
    }
    fn advise_into(&mut self, _s: &[f64], a: &mut [f64]) -> tag_policy::Result<Option<f64>> {
        a[0] = 0.5;
        Ok(Some(0.0))
    }
}

/// Always acts −1.5; records what it observed.
struct Scripted {
    kind: LearnerKind,
    seen: Vec<Transition>,
    asked: usize,
    nan_after: Option<usize>,
}
impl Agent for Scripted {
    fn name(&self) -> &'static str {
        "scripted"
    }
    fn kind(&self) -> LearnerKind {
        self.kind
    }
    fn select_action(&mut self, _obs: &[f64]) -> Result<Vec<f64>> {
        self.asked += 1;
        Ok(vec![-1.5])
    }
    fn act_deterministic(&self, _obs: &[f64]) -> Result<Vec<f64>> {
        Ok(vec![0.0])
    }
    fn observe(&mut self, t: &Transition) -> Result<()> {
        self.seen.push(t.clone());
        Ok(())
    }
    fn update(&mut self) -> Result<Option<Losses>> {
        if self.nan_after.is_some_and(|n| self.seen.len() > n) {
            return Err(AgentError::NonFiniteLoss {
                learner: "scripted",
                loss: "critic",
                value: f64::NAN,
            });
        }
        Ok(Some(vec![("critic", self.seen.len() as f64)]))
    }
}

fn scripted(kind: LearnerKind) -> Scripted {
    Scripted {
        kind,
        seen: Vec::new(),
        asked: 0,
        nan_after: None,
    }
}

fn guide(t_r: f64) -> GuidedPolicy<Constant> {
    let params = GuidedParams {
        beta: 0.5,
        t_gp: 0.04,
        t_r,
        delta: vec![0.1],
    };
    GuidedPolicy::new(Constant, &params, vec![-2.0], vec![2.0], 7).unwrap()
}

fn cfg(epochs: usize) -> TrainConfig {
    TrainConfig {
        epochs,
        steps_per_epoch: 400,
        eval_episodes: 3,
        shaping: Some(RewardShaping { c: 10.0 }),
        ..TrainConfig::default()
    }
}

#[test]
fn guided_loop_shapes_value_based_rewards_and_gates_on_kappa() {
    let (mut env, mut test_env) = (tag_envs::pendulum().unwrap(), tag_envs::pendulum().unwrap());
    let mut agent = scripted(LearnerKind::ValueBased);
    // Pendulum returns are ≤ 0; T_r = −1e9 closes the gate once κ is known (after epoch 0).
    let mut g = guide(-1e9);
    let mut records: Vec<EpochRecord> = Vec::new();
    train(
        &mut agent,
        &mut env,
        TrainOptions::new(&mut test_env, &cfg(2), &mut records).guide(Some(&mut g)),
    )
    .unwrap();
    assert_eq!(records.len(), 2);
    let (r0, r1) = (&records[0], &records[1]);
    assert_eq!((r0.env_steps, r1.env_steps), (400, 800));
    // Epoch 0: κ = −∞ < T_r, β = 0.5 → about half the steps guided.
    assert!((r0.guided_ratio - 0.5).abs() < 0.08, "{}", r0.guided_ratio);
    assert_eq!(r1.guided_ratio, 0.0);
    assert_eq!(r0.eval_returns.len(), 3);
    assert_eq!(r0.train_returns.len(), 2); // 400 steps, time limit 200
    let guided: Vec<_> = agent.seen.iter().filter(|t| t.guided).collect();
    assert_eq!(guided.len() as f64, (r0.guided_ratio * 400.0).round());
    assert_eq!(agent.asked, 800 - guided.len());
    for t in &agent.seen {
        if t.guided {
            assert!((t.action[0] - 0.5).abs() <= 0.1 + 1e-12); // eq. 15 box
            assert!(t.reward >= 10.0 - 16.3); // shaped: r + c, r ≥ −16.27 on Pendulum
        } else {
            assert_eq!(t.action, vec![-1.5]);
            assert!(t.reward <= 0.0);
        }
        assert!(!t.terminated);
    }
    assert_eq!(agent.seen.iter().filter(|t| t.truncated).count(), 4);
    // Train returns are unshaped: at most 0 on Pendulum.
    assert!(r0.train_returns.iter().all(|&r| r <= 0.0));
    assert_eq!(r0.losses[0].0, "critic");
    assert!((r0.losses[0].1 - 200.5).abs() < 1e-9); // mean of 1..=400
}

#[test]
fn policy_based_learners_see_unshaped_rewards() {
    let (mut env, mut test_env) = (tag_envs::pendulum().unwrap(), tag_envs::pendulum().unwrap());
    let mut agent = scripted(LearnerKind::PolicyBased);
    let mut g = guide(f64::INFINITY);
    let mut records: Vec<EpochRecord> = Vec::new();
    train(
        &mut agent,
        &mut env,
        TrainOptions::new(&mut test_env, &cfg(1), &mut records).guide(Some(&mut g)),
    )
    .unwrap();
    assert!(records[0].guided_ratio > 0.4);
    assert!(agent.seen.iter().all(|t| t.reward <= 0.0));
}

#[test]
fn unguided_loop_and_errors_name_the_epoch() {
    let (mut env, mut test_env) = (tag_envs::pendulum().unwrap(), tag_envs::pendulum().unwrap());
    let mut agent = scripted(LearnerKind::ValueBased);
    agent.nan_after = Some(500);
    let mut records: Vec<EpochRecord> = Vec::new();
    let err = train(
        &mut agent,
        &mut env,
        TrainOptions::new(&mut test_env, &cfg(3), &mut records),
    )
    .err()
    .unwrap();
    assert_eq!(records.len(), 1);
    assert_eq!(records[0].guided_ratio, 0.0);
    assert!(agent.seen.iter().all(|t| t.reward <= 0.0 && !t.guided));
    let msg = err.to_string();
    assert!(
        msg.starts_with("epoch 1: scripted: the critic loss is NaN"),
        "{msg}"
    );
    // An env without a time limit is caught in evaluation.
    let mut bare = tag_envs::Pendulum::new().unwrap();
    let mut agent = scripted(LearnerKind::ValueBased);
    let c = TrainConfig {
        max_eval_episode_steps: 1000,
        ..cfg(1)
    };
    let err = train(
        &mut agent,
        &mut env,
        TrainOptions::new(&mut bare, &c, &mut records),
    )
    .err()
    .unwrap();
    assert!(err.to_string().contains("TimeLimit"), "{err}");
    assert!(env.observation_space().dim() == 3);
}
