//! Grid expansion, stable cell ids, spec and paper-table validation.

use std::path::{Path, PathBuf};

use tag_agents::TrainConfig;
use tag_bench::Method;
use tag_bench::cell_config::{CellConfig, TeacherConfig};
use tag_bench::learner::LearnerConfig;
use tag_bench::method::TeacherKind;
use tag_bench::verdict::{Evidence, check_claim};
use tag_bench::{ExperimentSpec, GridOverrides, PaperTable, expand};
use tag_policy::{GpTeacherConfig, RewardShaping};

/// A learner's config as JSON, to read its fields by name.
fn json(l: &LearnerConfig) -> serde_json::Value {
    serde_json::to_value(l).unwrap()
}

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The error of loading spec text `t`, written as `<tmp>/<dir>/<name>` (the spec must be refused).
fn spec_error(dir: &str, name: &str, t: String) -> String {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(dir);
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, t).unwrap();
    ExperimentSpec::load(&p).unwrap_err().to_string()
}

fn config() -> CellConfig {
    CellConfig {
        algorithm: tag_bench::Method::parse("tag-sac").unwrap(),
        env: "sparse-reach".into(),
        size: 10,
        seed: 0,
        train: TrainConfig {
            epochs: 30,
            steps_per_epoch: 200,
            eval_episodes: 10,
            train_seed: 0,
            eval_seed: 1_000_000_000,
            shaping: Some(RewardShaping { c: 1.0 }),
            ..TrainConfig::default()
        },
        learner: Some(LearnerConfig::Sac(tag_agents::SacConfig {
            batch_size: 64,
            warmup_steps: 200,
            hidden: vec![64, 64],
            ..tag_agents::SacConfig::default()
        })),
        teacher: Some(TeacherConfig {
            kind: TeacherKind::Gp,
            demos: "data/demos/sparse-reach-L10.jsonl".into(),
            demos_sha256: "00".repeat(32),
            beta: 0.5,
            t_gp: 0.04,
            t_r: 80.0,
            delta: 0.1,
            t_eu: None,
            gp: Some(GpTeacherConfig::default()),
        }),
        demos: None,
        env_options: None,
    }
}

#[test]
fn cell_id_is_stable() {
    let c = config();
    // Literal: changing the canonical form or the hash changes every cell id, and every results directory
    // must then be rerun or migrated (`cargo xtask migrate-results`). (`tests/cell_ids.rs` pins the ids of
    // every committed grid.)
    assert_eq!(c.id().unwrap(), "f79359934060ef8c");
    assert_eq!(c.id().unwrap(), c.clone().id().unwrap());
    assert_eq!(c.id().unwrap().len(), 16);
    assert!(
        c.canonical_json()
            .unwrap()
            .starts_with("{\"algorithm\":\"tag-sac\",\"env\":")
    );
}

#[test]
fn cell_id_changes_with_every_field() {
    let base = config();
    let mut variants: Vec<CellConfig> = Vec::new();
    let mut v = |f: &dyn Fn(&mut CellConfig)| {
        let mut c = base.clone();
        f(&mut c);
        variants.push(c);
    };
    v(&|c| c.algorithm = tag_bench::Method::parse("sac").unwrap());
    v(&|c| c.env = "other".into());
    v(&|c| c.size = 20);
    v(&|c| {
        c.seed = 1;
        c.train.train_seed = 1;
    });
    v(&|c| c.train.epochs = 31);
    v(&|c| c.train.steps_per_epoch = 201);
    v(&|c| c.train.eval_episodes = 9);
    v(&|c| c.train.eval_seed += 1);
    v(&|c| c.train.max_eval_episode_steps += 1);
    v(&|c| c.train.shaping = Some(RewardShaping { c: 0.5 }));
    v(&|c| c.train.shaping = None);
    v(&|c| c.learner = None);
    fn sac(c: &mut CellConfig) -> &mut tag_agents::SacConfig {
        match c.learner.as_mut() {
            Some(LearnerConfig::Sac(s)) => s,
            other => panic!("the base config is SAC's: {other:?}"),
        }
    }
    v(&|c| sac(c).hidden = vec![64, 32]);
    v(&|c| sac(c).batch_size = 128);
    v(&|c| sac(c).tau = 0.01);
    v(&|c| c.teacher = None);
    v(&|c| c.teacher.as_mut().unwrap().kind = TeacherKind::Euclidean);
    v(&|c| c.teacher.as_mut().unwrap().demos = "x".into());
    v(&|c| c.teacher.as_mut().unwrap().demos_sha256 = "11".repeat(32));
    v(&|c| c.teacher.as_mut().unwrap().beta = 0.6);
    v(&|c| c.teacher.as_mut().unwrap().t_gp = 0.05);
    v(&|c| c.teacher.as_mut().unwrap().t_r = 81.0);
    v(&|c| c.teacher.as_mut().unwrap().delta = 0.2);
    v(&|c| c.teacher.as_mut().unwrap().t_eu = Some(0.1));
    v(&|c| c.teacher.as_mut().unwrap().gp = None);
    v(&|c| {
        c.teacher
            .as_mut()
            .unwrap()
            .gp
            .as_mut()
            .unwrap()
            .kernel
            .length_scale = 0.5;
    });
    v(&|c| {
        c.teacher
            .as_mut()
            .unwrap()
            .gp
            .as_mut()
            .unwrap()
            .fit
            .n_restarts = 3
    });
    v(&|c| c.env_options = Some(tag_envs::SparseReachOptions::default()));
    v(&|c| {
        c.env_options = Some(tag_envs::SparseReachOptions {
            observation: tag_envs::Observation::Arena,
            ..Default::default()
        })
    });
    v(&|c| {
        c.env_options = Some(tag_envs::SparseReachOptions {
            reach_radius: 0.5,
            ..Default::default()
        })
    });
    let mut ids: Vec<String> = variants.iter().map(|c| c.id().unwrap()).collect();
    ids.push(base.id().unwrap());
    let n = ids.len();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), n, "every field must change the id");
}

#[test]
fn a_non_finite_value_cannot_be_hashed() {
    let mut c = config();
    c.teacher.as_mut().unwrap().beta = f64::NAN;
    let e = c.id().unwrap_err().to_string();
    assert!(e.contains("beta") && e.contains("NaN"), "{e}");
    let mut c = config();
    c.train.shaping = Some(RewardShaping { c: f64::INFINITY });
    let e = c.id().unwrap_err().to_string();
    assert!(e.contains("shaping") && e.contains("inf"), "{e}");
    let mut c = config();
    c.teacher
        .as_mut()
        .unwrap()
        .gp
        .as_mut()
        .unwrap()
        .kernel
        .length_scale = f64::NAN;
    let e = c.id().unwrap_err().to_string();
    assert!(e.contains("length_scale"), "{e}");
}

#[test]
fn specs_expand_into_the_expected_cells() {
    let r = root();
    let t1 = ExperimentSpec::load_table(&r, 1).unwrap();
    let t2 = ExperimentSpec::load_table(&r, 2).unwrap();
    let t3 = ExperimentSpec::load_table(&r, 3).unwrap();
    let none = GridOverrides::default();
    // quick: every algorithm (Table I's 8 and TD3 ± TAG) × 5 sizes × 1 seed.
    assert_eq!(expand(&t1, "quick", &none, &r).unwrap().len(), 10 * 5);
    assert_eq!(expand(&t3, "quick", &none, &r).unwrap().len(), 4 * 5);
    // --seeds replaces the preset's seeds.
    let p = expand(
        &t1,
        "quick",
        &GridOverrides {
            seeds: Some(3),
            ..GridOverrides::default()
        },
        &r,
    )
    .unwrap();
    assert_eq!(p.len(), 10 * 5 * 3);
    // ci: 10 algorithms × 2 sizes × 3 seeds.
    let ci1 = expand(&t1, "ci", &none, &r).unwrap();
    assert_eq!(ci1.len(), 10 * 2 * 3);
    // Steps per epoch: 10 × the max episode length 2L.
    let c = ci1.iter().find(|c| c.config.size == 30).unwrap();
    assert_eq!(c.config.train.steps_per_epoch, 10 * 60);
    // Shared cells have the same id in every table, so they run once.
    let ids1: Vec<&str> = ci1
        .iter()
        .filter(|c| c.config.algorithm.id() == "sac" || c.config.algorithm.id() == "tag-sac")
        .map(|c| c.id.as_str())
        .collect();
    for t in [&t2, &t3] {
        let cells = expand(t, "ci", &none, &r).unwrap();
        for c in cells
            .iter()
            .filter(|c| c.config.algorithm.id() == "sac" || c.config.algorithm.id() == "tag-sac")
        {
            assert!(ids1.contains(&c.id.as_str()), "{} differs", c.label());
        }
    }
    // Value-based learners under TAG get shaping; the teacher alone has no learner and no budget.
    let ci3 = expand(&t3, "ci", &none, &r).unwrap();
    let tag = ci3
        .iter()
        .find(|c| c.config.algorithm.id() == "tag-sac")
        .unwrap();
    assert_eq!(tag.config.train.shaping, Some(RewardShaping { c: 1.0 }));
    let gp = ci3
        .iter()
        .find(|c| c.config.algorithm.id() == "gp")
        .unwrap();
    assert_eq!(
        (gp.config.train.epochs, gp.config.learner.is_none()),
        (0, true)
    );
    // The learner's config is resolved: defaults, the spec's network and fields, the cell's seed.
    let l = json(tag.config.learner.as_ref().unwrap());
    assert_eq!(l["batch_size"], serde_json::json!(64));
    assert_eq!(l["hidden"], serde_json::json!([64, 64]));
    assert_eq!(l["seed"], serde_json::json!(tag.config.seed));
    assert_eq!(
        l["tau"],
        serde_json::json!(tag_agents::SacConfig::default().tau)
    );
    let tae = ci3
        .iter()
        .find(|c| c.config.algorithm.id() == "tae-sac")
        .unwrap();
    assert_eq!(
        tae.config.teacher.as_ref().unwrap().kind,
        TeacherKind::Euclidean
    );
    assert_eq!(tae.config.teacher.as_ref().unwrap().t_eu, Some(0.1));
    // Every seed gets its own cell and id.
    let seeds: std::collections::BTreeSet<u64> = ci1.iter().map(|c| c.config.seed).collect();
    assert_eq!(seeds.len(), 3);
}

#[test]
fn bad_specs_are_errors_that_say_what_is_wrong() {
    let r = root();
    let text = std::fs::read_to_string(r.join("data/experiments/table-1.toml")).unwrap();
    let try_spec = |name: &str, t: String| spec_error("bad-specs", name, t);
    let e = try_spec("typo.toml", text.replace("t_gp = 0.04", "t_gpp = 0.04"));
    assert!(e.contains("t_gpp"), "{e}");
    let e = try_spec("alg.toml", text.replace("\"tag-sac\"]", "\"tag-foo\"]"));
    assert!(e.contains("tag-foo"), "{e}");
    let e = try_spec("beta.toml", text.replace("beta = 0.5", "beta = 1.5"));
    assert!(e.contains("beta"), "{e}");
    let e = try_spec(
        "preset.toml",
        text.replace("[presets.paper]", "[presets.papers]"),
    );
    assert!(e.contains("paper"), "{e}");
    let e = try_spec(
        "size.toml",
        text.replace("sizes = [10, 30]", "sizes = [10, 35]"),
    );
    assert!(e.contains("35"), "{e}");
    let spec = ExperimentSpec::load_table(&r, 1).unwrap();
    let e = expand(&spec, "fast", &GridOverrides::default(), &r)
        .unwrap_err()
        .to_string();
    assert!(e.contains("fast") && e.contains("quick"), "{e}");
}

#[test]
fn paper_tables_load_and_every_claim_holds_on_the_papers_own_numbers() {
    let r = root();
    for n in 1..=4 {
        let t = PaperTable::load_table(&r, n).unwrap();
        assert_eq!(t.table, n);
        assert!(!t.rows.is_empty() && !t.claims.is_empty());
        let v = |a: Method, l: &str| t.value(a, l).map(|(m, _)| m);
        for c in &t.claims {
            let o = check_claim(&t, c, &Evidence::Means(&v));
            assert!(
                o.held(),
                "table {n}: `{}` on the paper's numbers: {o:?}",
                c.text
            );
        }
    }
    // Spot checks of the transcription.
    let t1 = PaperTable::load_table(&r, 1).unwrap();
    let m = |id: &str| Method::parse(id).unwrap();
    assert_eq!(t1.value(m("tag-sac"), "SR-S50"), Some((87.38, 10.38)));
    assert_eq!(t1.value(m("ddpg"), "SR-S40"), Some((-26.09, 16.02)));
    let t3 = PaperTable::load_table(&r, 3).unwrap();
    assert_eq!(t3.value(m("gp"), "3"), Some((45.44, 49.86)));
    let t4 = PaperTable::load_table(&r, 4).unwrap();
    assert_eq!(
        t4.value(m("tag-sac"), "Delayed-HalfCheetah"),
        Some((9441.17, 456.89))
    );
}

#[test]
fn the_table_of_named_envs_expands_by_env_with_t_r_from_each_robots_demonstrations() {
    let r = root();
    let t4 = ExperimentSpec::load_table(&r, 4).unwrap();
    let none = GridOverrides::default();
    let quick = expand(&t4, "quick", &none, &r).unwrap();
    assert_eq!(quick.len(), t4.algorithms.len() * t4.envs.len());
    for c in &quick {
        let cfg = &c.config;
        // A named env has no size, and so keeps it out of the hash; its row is the env (the paper's key).
        assert_eq!(cfg.size, 0);
        assert!(!cfg.canonical_json().unwrap().contains("\"size\""));
        assert_eq!(cfg.row(), cfg.env);
        assert!(c.label().contains(&cfg.env), "{}", c.label());
        // Epochs of 5000 steps (Fig. 7): 5 × the 1000-step limit.
        assert_eq!(cfg.train.steps_per_epoch, 5000);
        let robot = tag_envs::locomotion::Locomotion::parse_delayed(&cfg.env).unwrap();
        let path = format!("data/demos/delayed-{}-v5.jsonl", robot.name());
        if let Some(t) = &cfg.teacher {
            // T_r = 0.8 r_max of this robot's demonstrations (Section V-A-2).
            let demos = tag_envs::Demonstrations::load(&r.join(&path)).unwrap();
            assert_eq!(t.demos, path);
            assert_eq!(t.t_r, 0.8 * demos.max_return().unwrap());
            assert_eq!((t.beta, t.t_gp), (0.5, 0.0025));
        }
        if cfg.algorithm.id() == "sacfd" {
            assert_eq!(cfg.demos.as_ref().unwrap().path, path);
        }
        let l = json(cfg.learner.as_ref().unwrap());
        assert_eq!(l["hidden"], serde_json::json!([256, 256]));
        assert_eq!(l["warmup_steps"], serde_json::json!(10000));
    }
    // The ci preset: every method on delayed Hopper only.
    let ci = expand(&t4, "ci", &none, &r).unwrap();
    assert_eq!(ci.len(), t4.algorithms.len());
    assert!(ci.iter().all(|c| c.config.env == "delayed-hopper"));
    // The env-family override is for sparse-reach tables and leaves this one alone.
    let fixed = GridOverrides {
        env: Some("sparse-reach-fixed".into()),
        ..GridOverrides::default()
    };
    let ids = |cells: &[tag_bench::Cell]| cells.iter().map(|c| c.id.clone()).collect::<Vec<_>>();
    assert_eq!(ids(&expand(&t4, "ci", &fixed, &r).unwrap()), ids(&ci));
}

#[test]
fn a_spec_of_named_envs_is_checked_before_any_cell_runs() {
    let r = root();
    let text = std::fs::read_to_string(r.join("data/experiments/table-4.toml")).unwrap();
    let try_spec = |name: &str, t: String| spec_error("bad-specs-4", name, t);
    let envs_line = text.lines().find(|l| l.starts_with("envs = ")).unwrap();
    let e = try_spec(
        "robot.toml",
        text.replace(envs_line, "envs = [\"delayed-ant\"]"),
    );
    assert!(
        e.contains("delayed-ant") && e.contains("delayed-hopper"),
        "{e}"
    );
    let e = try_spec(
        "both.toml",
        text.replace(
            envs_line,
            &format!("{envs_line}\nenv = \"sparse-reach\"\nsizes = [10]"),
        ),
    );
    assert!(e.contains("not both"), "{e}");
    let e = try_spec(
        "two-t-r.toml",
        text.replace("t_r_of_r_max = 0.8", "t_r_of_r_max = 0.8\nt_r = 80.0"),
    );
    assert!(e.contains("exactly one of tag.t_r"), "{e}");
    let e = try_spec(
        "demos.toml",
        text.replace("{env}-v5.jsonl", "hopper-v5.jsonl"),
    );
    assert!(e.contains("{env}"), "{e}");
    let e = try_spec(
        "preset-env.toml",
        text.replace(
            "envs = [\"delayed-hopper\"]\nlearners = { sac",
            "envs = [\"delayed-ant\"]\nlearners = { sac",
        ),
    );
    assert!(e.contains("presets.ci") && e.contains("delayed-ant"), "{e}");
}

#[test]
fn a_reading_changes_every_method_it_touches_alike_and_bad_readings_are_refused() {
    let r = root();
    let t1 = ExperimentSpec::load_table(&r, 1).unwrap();
    let today = expand(&t1, "ci", &GridOverrides::default(), &r).unwrap();
    let su = GridOverrides {
        reading: Some("spinning-up".into()),
        ..GridOverrides::default()
    };
    let read = expand(&t1, "ci", &su, &r).unwrap();
    assert_eq!(today.len(), read.len());
    for (a, b) in today.iter().zip(&read) {
        assert_eq!(a.config.algorithm, b.config.algorithm);
        // TD3 takes DDPG's fields, so the reading's DDPG schedule reaches it too (Spinning Up's TD3 has it).
        let touched = [
            "sac", "tag-sac", "ddpg", "tag-ddpg", "td3", "tag-td3", "ppo", "tag-ppo",
        ];
        if touched.contains(&a.config.algorithm.id().as_str()) {
            // A TAG variant and its baseline get the same learner config.
            assert_ne!(a.id, b.id, "{}", a.config.algorithm);
        } else {
            // VPG is Spinning Up's already: the reading leaves its cells (and their cached results) alone.
            assert_eq!(a.id, b.id, "{}", a.config.algorithm);
        }
    }
    let learner = |cells: &[tag_bench::Cell], alg: &str| {
        cells
            .iter()
            .find(|c| c.config.algorithm.id() == alg)
            .unwrap()
            .config
            .learner
            .as_ref()
            .map(json)
            .unwrap()
    };
    let (sac, tag_sac) = (learner(&read, "sac"), learner(&read, "tag-sac"));
    assert_eq!(sac, tag_sac);
    assert_eq!(sac["fixed_alpha"], 0.2);
    assert_eq!(sac["warmup_steps"], 10000);
    assert_eq!(sac["update_every"], 50);
    assert_eq!(learner(&read, "ppo")["target_kl"], 0.01);
    // Today's configs do not even name the new fields: the committed cells keep their ids.
    assert!(learner(&today, "sac").get("fixed_alpha").is_none());

    let e = expand(
        &t1,
        "ci",
        &GridOverrides {
            reading: Some("no-such-reading".into()),
            ..GridOverrides::default()
        },
        &r,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("spinning-up"), "{e}");
    let e = tag_bench::reading::Reading::load(&r, "../etc")
        .unwrap_err()
        .to_string();
    assert!(e.contains("lowercase"), "{e}");
    // A field its config does not have is refused at expansion, before any cell runs; an optional field the
    // default leaves out (`fixed_alpha`) is a field.
    let mut typo = t1.clone();
    let sac = typo.learners.get_mut("sac").unwrap();
    sac.insert("fixed_alpha".into(), toml::Value::Float(0.2));
    assert!(expand(&typo, "ci", &GridOverrides::default(), &r).is_ok());
    let sac = typo.learners.get_mut("sac").unwrap();
    sac.insert("batch_sise".into(), toml::Value::Integer(64));
    let e = expand(&typo, "ci", &GridOverrides::default(), &r)
        .unwrap_err()
        .to_string();
    assert!(e.contains("batch_sise") && e.contains("not a field"), "{e}");
}

/// A root whose `data/` is the repository's (linked) plus `data/readings/<name>.toml` = `text`, for a reading
/// that must be refused; removed when dropped.
struct RootWithReading(PathBuf);

impl RootWithReading {
    fn new(name: &str, text: &str) -> Self {
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("reading-{name}"));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("data/readings")).unwrap();
        for e in std::fs::read_dir(root().join("data")).unwrap().flatten() {
            if e.file_name() != "readings" {
                std::os::unix::fs::symlink(e.path(), dir.join("data").join(e.file_name())).unwrap();
            }
        }
        std::fs::write(dir.join(format!("data/readings/{name}.toml")), text).unwrap();
        Self(dir)
    }

    /// The error of loading the reading.
    fn load_error(&self, name: &str) -> String {
        tag_bench::reading::Reading::load(&self.0, name)
            .unwrap_err()
            .to_string()
    }
}

impl Drop for RootWithReading {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The `ci` grid of each table today and under `reading`, cell by cell: the reading must change exactly the
/// GP-teacher cells (their ids too), each as `check(today's teacher, the reading's)` says.
fn assert_reading_changes_gp_teachers_only(
    reading: &str,
    tables: &[u32],
    check: impl Fn(&GpTeacherConfig, &GpTeacherConfig),
) {
    let r = root();
    for &table in tables {
        let spec = ExperimentSpec::load_table(&r, table).unwrap();
        let today = expand(&spec, "ci", &GridOverrides::default(), &r).unwrap();
        let over = GridOverrides {
            reading: Some(reading.into()),
            ..GridOverrides::default()
        };
        let read = expand(&spec, "ci", &over, &r).unwrap();
        assert_eq!(today.len(), read.len());
        let mut touched = 0;
        for (a, b) in today.iter().zip(&read) {
            let gp = |c: &tag_bench::Cell| c.config.teacher.as_ref().and_then(|t| t.gp.clone());
            match (gp(a), gp(b)) {
                (Some(ga), Some(gb)) => {
                    check(&ga, &gb);
                    assert_ne!(a.id, b.id);
                    touched += 1;
                }
                (None, None) => assert_eq!(a.id, b.id, "{}", a.config.algorithm),
                _ => panic!(
                    "the reading changed whether {} has a GP teacher",
                    a.config.algorithm
                ),
            }
        }
        assert!(touched > 0, "table {table}: no GP-teacher cell");
    }
}

#[test]
fn the_local_gp_reading_changes_the_gp_teachers_only_and_a_bad_local_config_is_refused() {
    assert_reading_changes_gp_teachers_only("local-gp", &[1, 4], |ga, gb| {
        assert!(ga.local.is_none());
        assert_eq!(gb.local, Some(tag_gp::LocalConfig::default()));
        assert_eq!(
            &GpTeacherConfig {
                local: None,
                ..gb.clone()
            },
            ga
        );
    });
    // A local config a fit would refuse is refused when the reading loads.
    let e = RootWithReading::new(
        "bad-local",
        "description = \"x\"\n[local_gp]\nleaf_size = 16\noverlap = 8\n",
    )
    .load_error("bad-local");
    assert!(e.contains("local_gp") && e.contains("overlap"), "{e}");
}

#[test]
fn the_normalize_y_reading_changes_the_gp_teachers_only_and_refuses_a_local_teacher_with_it() {
    assert_reading_changes_gp_teachers_only("normalize-y", &[1, 3, 4], |ga, gb| {
        assert!(ga.sigma2.is_default());
        assert!(gb.sigma2.normalize_y && !gb.sigma2.noise_in_sigma2);
        assert_eq!(
            &GpTeacherConfig {
                sigma2: Default::default(),
                ..gb.clone()
            },
            ga
        );
    });
    // The local teacher keeps eq. 10's reading only: both in one reading are refused when it loads.
    let e = RootWithReading::new(
        "both",
        "description = \"x\"\n[local_gp]\nleaf_size = 128\noverlap = 32\n[sigma2]\nnormalize_y = true\n",
    )
    .load_error("both");
    assert!(e.contains("local_gp and sigma2"), "{e}");
}

#[test]
fn the_updates_per_epoch_reading_splits_the_on_policy_rollouts_only_and_a_bad_count_is_refused() {
    let r = root();
    let spec = ExperimentSpec::load_table(&r, 1).unwrap();
    let today = expand(&spec, "ci", &GridOverrides::default(), &r).unwrap();
    let over = GridOverrides {
        reading: Some("onpolicy-updates-10".into()),
        ..GridOverrides::default()
    };
    let read = expand(&spec, "ci", &over, &r).unwrap();
    assert_eq!(today.len(), read.len());
    let rollout = |c: &tag_bench::Cell| {
        c.config
            .learner
            .as_ref()
            .map(json)
            .and_then(|l| l.get("rollout_steps").cloned())
            .and_then(|v| v.as_u64())
    };
    let mut on_policy = 0;
    for (a, b) in today.iter().zip(&read) {
        match (rollout(a), rollout(b)) {
            (Some(ra), Some(rb)) => {
                // One update per epoch today; ten per epoch under the reading.
                assert_eq!(ra as usize, a.config.train.steps_per_epoch);
                assert_eq!(ra, 10 * rb, "{}", a.config.algorithm);
                assert_eq!(a.config.train, b.config.train);
                assert_ne!(a.id, b.id);
                on_policy += 1;
            }
            (None, None) => assert_eq!(a.id, b.id, "{}", a.config.algorithm),
            _ => panic!(
                "the reading changed whether {} is on-policy",
                a.config.algorithm
            ),
        }
    }
    // VPG, TAG-VPG, PPO, TAG-PPO at two sizes, three seeds.
    assert_eq!(on_policy, 4 * 2 * 3);

    // 0 is refused when the reading loads; a count that does not divide an epoch (7 divides no sparse-reach
    // epoch) when the grid expands.
    let e = RootWithReading::new("zero", "description = \"x\"\nupdates_per_epoch = 0\n")
        .load_error("zero");
    assert!(e.contains("at least 1 policy iteration"), "{e}");
    let seven = RootWithReading::new("seven", "description = \"x\"\nupdates_per_epoch = 7\n");
    let over = GridOverrides {
        reading: Some("seven".into()),
        ..GridOverrides::default()
    };
    let e = expand(&spec, "ci", &over, &seven.0)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("does not divide the epoch's 200 env steps"),
        "{e}"
    );
}

#[test]
fn a_readings_rows_set_the_demonstrations_t_gp_and_local_gp_of_their_row_only() {
    let text = "description = \"x\"\n[rows.delayed-hopper]\nrule = \"a test\"\ndemos = \"alt.jsonl\"\n\
                t_gp = 0.01\nlocal_gp = { leaf_size = 128, overlap = 32, fit_points = 1000, seed = 0 }\n";
    let read_root = RootWithReading::new("rows", text);
    std::fs::copy(
        root().join("data/demos/delayed-hopper-v5.jsonl"),
        read_root.0.join("alt.jsonl"),
    )
    .unwrap();
    let spec = ExperimentSpec::load_table(&root(), 4).unwrap();
    let today = expand(&spec, "quick", &GridOverrides::default(), &root()).unwrap();
    let over = GridOverrides {
        reading: Some("rows".into()),
        ..GridOverrides::default()
    };
    let read = expand(&spec, "quick", &over, &read_root.0).unwrap();
    assert_eq!(today.len(), read.len());
    let mut changed = Vec::new();
    for (a, b) in today.iter().zip(&read) {
        let uses_demos = a.config.teacher.is_some() || a.config.demos.is_some();
        if a.config.env != "delayed-hopper" || !uses_demos {
            assert_eq!(a.id, b.id, "{} {}", a.config.algorithm, a.config.env);
            continue;
        }
        assert_ne!(a.id, b.id, "{}", a.config.algorithm);
        changed.push(a.config.algorithm.id());
        if let Some(t) = &b.config.teacher {
            assert_eq!(t.demos, "alt.jsonl");
            assert_eq!(t.t_gp, 0.01);
            assert_eq!(
                t.gp.as_ref().and_then(|g| g.local),
                Some(tag_gp::LocalConfig::default())
            );
        }
        if let Some(d) = &b.config.demos {
            assert_eq!(d.path, "alt.jsonl");
        }
    }
    assert_eq!(changed, ["tag-sac", "sacfd", "gail-sac", "vail-sac"]);

    // Only Table IV's robots are rows; T_gp must be positive; the row's local GP is checked.
    for (name, body, needle) in [
        (
            "row-name",
            "[rows.sparse-reach]\nrule = \"r\"\n",
            "named env of Table IV",
        ),
        (
            "row-tgp",
            "[rows.delayed-hopper]\nrule = \"r\"\nt_gp = -1.0\n",
            "T_gp must be finite and > 0",
        ),
        (
            "row-local",
            "[rows.delayed-hopper]\nrule = \"r\"\nlocal_gp = { leaf_size = 16, overlap = 8 }\n",
            "rows.delayed-hopper.local_gp",
        ),
        ("row-rule", "[rows.delayed-hopper]\nt_gp = 0.01\n", "rule"),
    ] {
        let e =
            RootWithReading::new(name, &format!("description = \"x\"\n{body}")).load_error(name);
        assert!(e.contains(needle), "{name}: {e}");
    }
}

#[test]
fn algorithms_keep_part_of_a_grid_with_the_full_grids_ids() {
    let r = root();
    let spec = ExperimentSpec::load_table(&r, 4).unwrap();
    let full = expand(&spec, "quick", &GridOverrides::default(), &r).unwrap();
    let over = GridOverrides {
        algorithms: Some(
            ["tag-sac", "sac"]
                .map(|id| tag_bench::Method::parse(id).unwrap())
                .to_vec(),
        ),
        ..GridOverrides::default()
    };
    let part = expand(&spec, "quick", &over, &r).unwrap();
    assert_eq!(part.len(), 2 * 3);
    for c in &part {
        assert!(full.iter().any(|f| f.id == c.id));
        assert!(["sac", "tag-sac"].contains(&c.config.algorithm.id().as_str()));
    }
    let e = tag_bench::Method::parse("tag-sacc")
        .unwrap_err()
        .to_string();
    assert!(e.contains("tag-sacc"), "{e}");
    let over = GridOverrides {
        algorithms: Some(vec![tag_bench::Method::parse("ppo").unwrap()]),
        ..GridOverrides::default()
    };
    let e = expand(&spec, "quick", &over, &r).unwrap_err().to_string();
    assert!(e.contains("none of ppo"), "{e}");
}
