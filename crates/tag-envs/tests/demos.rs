//! Demonstrations: recording, the JSON Lines round trip, validation that names the bad line.

use tag_envs::{Demonstrations, Env, EnvError, SparseReachExpert, sparse_reach};

fn sample() -> Demonstrations {
    let mut env = sparse_reach(10).unwrap();
    Demonstrations::record(
        &mut env,
        &mut SparseReachExpert,
        50,
        1000,
        "2026-01-01",
        "test",
    )
    .unwrap()
}

#[test]
fn record_makes_exactly_n_pairs_of_whole_episodes_then_a_cut_one() {
    let d = sample();
    assert_eq!(d.len(), 50);
    assert_eq!((d.state_dim, d.action_dim), (4, 2));
    let last = d.episodes.len() - 1;
    for (i, ep) in d.episodes.iter().enumerate() {
        assert_eq!(ep.seed, Some(1000 + i as u64));
        assert_eq!(ep.states.len(), ep.actions.len());
        if i < last {
            assert!(ep.terminated && !ep.cut && ep.full_return.is_none());
            assert!(ep.recorded_return() > 90.0);
        }
    }
    let l = &d.episodes[last];
    if l.cut {
        assert!(l.full_return.unwrap() > l.recorded_return());
    }
    assert!(d.max_return().unwrap() > 90.0);
    assert_eq!(d.pairs().count(), 50);
    // Recording is deterministic.
    assert_eq!(d, sample());
}

#[test]
fn record_spread_takes_the_first_pairs_of_each_seeded_episode() {
    // L = 50: the scripted expert needs more than 5 steps from most starts, so each episode is cut at its 5th pair.
    let mut env = sparse_reach(50).unwrap();
    let d = Demonstrations::record_spread(&mut env, &mut SparseReachExpert, 40, 8, 7, "d", "t")
        .unwrap();
    assert_eq!(d.len(), 40);
    let mut reference = sparse_reach(50).unwrap();
    for (i, ep) in d.episodes.iter().enumerate() {
        assert!(ep.len() <= 5, "episode {i}: {} pairs", ep.len());
        assert_eq!(ep.seed, Some(7 + i as u64));
        // Each episode's pairs are its first steps, consecutive: the env replays them from its seed.
        let mut obs = reference.reset(ep.seed).unwrap();
        for (s, a) in ep.states.iter().zip(&ep.actions) {
            assert_eq!(&obs, s);
            obs = reference.step(a).unwrap().obs;
        }
        if ep.cut {
            assert_eq!(ep.len(), 5);
            assert!(ep.full_return.unwrap() > ep.recorded_return());
        }
    }
    assert!(d.episodes.len() >= 8);
    // One episode is `record`; more episodes than pairs, or none, are refused.
    let mut e = sparse_reach(10).unwrap();
    let one = Demonstrations::record_spread(
        &mut e,
        &mut SparseReachExpert,
        50,
        1,
        1000,
        "2026-01-01",
        "test",
    );
    assert_eq!(one.unwrap(), sample());
    for k in [0, 41] {
        let err =
            Demonstrations::record_spread(&mut env, &mut SparseReachExpert, 40, k, 7, "d", "t");
        assert!(
            err.unwrap_err()
                .to_string()
                .contains("1 <= episodes <= pairs")
        );
    }
}

#[test]
fn jsonl_round_trip_is_exact() {
    let d = sample();
    let text = d.to_jsonl().unwrap();
    assert_eq!(text.lines().count(), 1 + 50 + d.episodes.len());
    let back = Demonstrations::parse(&text, "mem").unwrap();
    assert_eq!(back, d);
    let dir = std::env::temp_dir().join(format!("tag-envs-demo-test-{}", std::process::id()));
    let path = dir.join("d.jsonl");
    d.save(&path).unwrap();
    assert_eq!(Demonstrations::load(&path).unwrap(), d);
    std::fs::remove_dir_all(&dir).unwrap();
}

fn corrupt(line: usize, f: impl Fn(&str) -> String) -> String {
    let text = sample().to_jsonl().unwrap();
    text.lines()
        .enumerate()
        .map(|(i, l)| if i + 1 == line { f(l) } else { l.to_string() })
        .collect::<Vec<_>>()
        .join("\n")
}

fn error_line(text: &str) -> (usize, String) {
    match Demonstrations::parse(text, "mem") {
        Err(EnvError::Demo { line, message, .. }) => (line, message),
        other => panic!("expected a demo error, got {other:?}"),
    }
}

#[test]
fn validation_names_the_bad_line() {
    // Line 3 is the second pair of episode 0.
    let (line, msg) = error_line(&corrupt(3, |l| {
        l.replacen("\"state\":[", "\"state\":[0.5,", 1)
    }));
    assert_eq!(line, 3);
    assert!(msg.contains("state_dim = 4"), "{msg}");
    let (line, msg) = error_line(&corrupt(4, |l| {
        l.replacen("\"action\":[", "\"action\":[NaN,", 1)
    }));
    assert_eq!(line, 4);
    assert!(msg.contains("not a valid record"), "{msg}");
    let (line, _) = error_line(&corrupt(5, |l| {
        l.replacen("\"action\":[", "\"action\":[null,", 1)
    }));
    assert_eq!(line, 5);
    let (line, msg) = error_line(&corrupt(2, |l| l.replacen("\"t\":0", "\"t\":3", 1)));
    assert_eq!(line, 2);
    assert!(msg.contains("t = 0 was expected"), "{msg}");
    let (line, msg) = error_line(&corrupt(1, |l| {
        l.replacen("\"state_dim\":4", "\"state_dim\":5", 1)
    }));
    assert_eq!(line, 2);
    assert!(msg.contains("state_dim = 5"), "{msg}");
    // A wrong return on an episode_end line.
    let text = sample().to_jsonl().unwrap();
    let end = text
        .lines()
        .position(|l| l.contains("episode_end"))
        .unwrap()
        + 1;
    let (line, msg) = error_line(&corrupt(end, |l| {
        l.replacen("\"return\":", "\"return\":1", 1)
    }));
    assert_eq!(line, end);
    assert!(msg.contains("sum of the episode's rewards"), "{msg}");
    // A truncated file.
    let cut: Vec<&str> = text.lines().take(3).collect();
    let (line, msg) = error_line(&cut.join("\n"));
    assert_eq!(line, 3);
    assert!(msg.contains("truncated"), "{msg}");
    // No header.
    let (line, _) = error_line(&text.lines().skip(1).collect::<Vec<_>>().join("\n"));
    assert_eq!(line, 1);
    let (line, _) = error_line("");
    assert_eq!(line, 0);
}

#[test]
fn committed_demos_load_and_match_a_fresh_recording() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/demos");
    for (family, l) in tag_envs::SparseReachFamily::ALL
        .into_iter()
        .flat_map(|f| tag_envs::sparse_reach::PAPER_SIZES.map(|l| (f, l)))
    {
        let path = dir.join(format!("{}-L{l}.jsonl", family.name()));
        let d = Demonstrations::load(&path).unwrap();
        assert_eq!(d.len(), 50, "{}", path.display());
        let mut env = family.make(l).unwrap();
        assert_eq!(d.provenance.env, env.id());
        let fresh = Demonstrations::record(
            &mut env,
            &mut SparseReachExpert,
            50,
            d.provenance.seed,
            &d.provenance.date,
            &d.provenance.command,
        )
        .unwrap();
        assert_eq!(
            fresh.episodes,
            d.episodes,
            "{} is stale: rerun `cargo xtask demos`",
            path.display()
        );
    }
}

#[test]
fn format_holds_mujoco_sized_demonstrations() {
    // 1000 pairs of 17-D states and 6-D actions (the later MuJoCo expert's shape), in 3 episodes.
    let mut episodes = Vec::new();
    for (e, len) in [400usize, 350, 250].into_iter().enumerate() {
        let states: Vec<Vec<f64>> = (0..len)
            .map(|t| {
                (0..17)
                    .map(|i| ((e * 1000 + t * 17 + i) as f64 * 0.013).sin() * 3.7)
                    .collect()
            })
            .collect();
        let actions: Vec<Vec<f64>> = (0..len)
            .map(|t| (0..6).map(|i| ((t * 6 + i) as f64 * 0.07).cos()).collect())
            .collect();
        let rewards: Vec<f64> = (0..len)
            .map(|t| 1.0 + (t as f64 * 0.1).sin() / 3.0)
            .collect();
        let cut = e == 2;
        episodes.push(tag_envs::DemoEpisode {
            seed: Some(e as u64),
            states,
            actions,
            rewards,
            terminated: e == 0,
            truncated: e == 1,
            cut,
            full_return: cut.then_some(3000.5),
        });
    }
    let d = Demonstrations {
        provenance: tag_envs::Provenance {
            env: "Walker2d-v5".into(),
            expert: "synthetic".into(),
            seed: 0,
            date: "2026-01-01".into(),
            command: "test".into(),
        },
        state_dim: 17,
        action_dim: 6,
        episodes,
    };
    assert_eq!(d.len(), 1000);
    let back = Demonstrations::parse(&d.to_jsonl().unwrap(), "mem").unwrap();
    assert_eq!(back, d);
    assert_eq!(back.max_return(), Some(3000.5));
    assert_eq!(back.states().len(), 1000);
    assert_eq!(back.states()[999].len(), 17);
}

#[test]
fn writing_inconsistent_demonstrations_is_an_error() {
    let mut d = sample();
    d.episodes[0].actions.pop();
    assert!(matches!(d.to_jsonl(), Err(EnvError::Config(_))));
    let mut d = sample();
    d.episodes[1].states[0].push(0.5);
    let e = d.to_jsonl().unwrap_err().to_string();
    assert!(e.contains("episode 1 pair 0"), "{e}");
    let mut d = sample();
    d.episodes[0].rewards[0] = f64::NAN;
    assert!(d.to_jsonl().is_err());
    assert!(matches!(
        Demonstrations::record(
            &mut sparse_reach(10).unwrap(),
            &mut SparseReachExpert,
            0,
            0,
            "d",
            "c"
        ),
        Err(EnvError::Config(_))
    ));
}
