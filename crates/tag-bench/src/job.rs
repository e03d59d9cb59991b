//! A cell turned, once, into the work it stands for: the GP teacher alone (Table III's GP column), or a learner
//! with an optional teacher (TAG's GP teacher or the Euclidean teacher of eq. 25). Every combination a config
//! cannot have (a teacher alone without a GP config, a TAG cell without a teacher, a plain learner with one, a
//! learner without its own demonstrations when it needs them) is refused here, before any env is built, so the
//! run itself has no branch for it.

use tag_policy::GpTeacherConfig;

use crate::cell_config::{CellConfig, DemoFile, TeacherConfig};
use crate::error::{BenchError, Result};
use crate::learner::{LearnerConfig, LearnerEntry};
use crate::method::{Method, TeacherKind};

/// Which teacher guides a learner, with what only that teacher needs.
#[derive(Clone, Copy, Debug)]
pub(crate) enum TeacherJob<'a> {
    /// The GP teacher of eqs. 13–14 (TAG).
    Gp(&'a GpTeacherConfig),
    /// The Euclidean teacher of eq. 25 (TAE), with its distance threshold T_eu in the demonstrations' units.
    Euclidean { t_eu: f64 },
}

/// A teacher of a cell: its settings (demonstrations, eq. 16's β, T_gp, T_r, eq. 15's δ) and its kind.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Teaching<'a> {
    pub(crate) config: &'a TeacherConfig,
    pub(crate) kind: TeacherJob<'a>,
}

/// What a cell runs.
#[derive(Clone, Copy)]
pub(crate) enum Job<'a> {
    /// The GP teacher's mean action as a deterministic policy, evaluated once.
    TeacherAlone {
        teacher: &'a TeacherConfig,
        gp: &'a GpTeacherConfig,
    },
    /// A learner trained, inside TAG or TAE when `teacher` is set.
    Learner {
        entry: &'static LearnerEntry,
        /// The learner's resolved config (the registry entry's builder reads it).
        config: &'a LearnerConfig,
        /// The learner's own demonstrations (SACfD, GAIL-SAC, VAIL-SAC), apart from any teacher's.
        own_demos: Option<&'a DemoFile>,
        teacher: Option<Teaching<'a>>,
    },
}

impl<'a> Job<'a> {
    /// The job of `cfg`; `label` names the cell in an error.
    pub(crate) fn of(cfg: &'a CellConfig, label: &str) -> Result<Self> {
        let bad = |message: String| BenchError::Invalid {
            file: label.to_string(),
            message,
        };
        let method = cfg.method();
        let gp = |t: &'a TeacherConfig| {
            t.gp.as_ref()
                .ok_or_else(|| bad("a GP teacher cell needs `teacher.gp`".into()))
        };
        let entry = match method {
            Method::TeacherOnly => {
                if cfg.learner.is_some() || cfg.demos.is_some() {
                    return Err(bad("the teacher alone trains no learner".into()));
                }
                let teacher = cfg
                    .teacher
                    .as_ref()
                    .ok_or_else(|| bad("the teacher alone needs a teacher config".into()))?;
                return Ok(Job::TeacherAlone {
                    teacher,
                    gp: gp(teacher)?,
                });
            }
            Method::Plain(l) | Method::Tag(l) | Method::Tae(l) => l.entry(),
        };
        let config = cfg
            .learner
            .as_ref()
            .ok_or_else(|| bad("a learner cell needs a learner config".into()))?;
        let own_demos = match (&cfg.demos, entry.uses_demos) {
            (Some(d), true) => Some(d),
            (None, false) => None,
            (_, needs) => {
                let what = if needs { "needs" } else { "takes no" };
                return Err(bad(format!(
                    "{} {what} demonstrations of its own",
                    entry.name
                )));
            }
        };
        let teacher = match (method.teacher(), &cfg.teacher) {
            (None, None) => None,
            (None, Some(_)) => return Err(bad(format!("{} alone has no teacher", entry.name))),
            (Some(_), None) => return Err(bad("a TAG or TAE cell needs a teacher config".into())),
            (Some(TeacherKind::Gp), Some(t)) => Some(Teaching {
                config: t,
                kind: TeacherJob::Gp(gp(t)?),
            }),
            (Some(TeacherKind::Euclidean), Some(t)) => Some(Teaching {
                config: t,
                kind: TeacherJob::Euclidean {
                    t_eu: t.t_eu.ok_or_else(|| bad("TAE needs t_eu".into()))?,
                },
            }),
        };
        Ok(Job::Learner {
            entry,
            config,
            own_demos,
            teacher,
        })
    }
}
