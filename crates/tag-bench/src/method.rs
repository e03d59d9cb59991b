//! What a cell runs: a [`Method`] (a learner alone, inside TAG, inside the Euclidean-teacher mechanism, or the
//! teacher alone), over the learner registry ([`Learner`], `crate::learner`), and the [`TeacherKind`] it uses.

use serde::{Deserialize, Serialize};

use crate::error::{BenchError, Result};
use crate::learner::LearnerEntry;

/// A learner of the registry ([`crate::learner::LEARNERS`]), by its entry: a spec names it by id (`sac`,
/// `sacfd`, …). Compared and ordered by id.
#[derive(Clone, Copy)]
pub struct Learner(&'static LearnerEntry);

impl Learner {
    /// The learner of registry id `id`, if the registry has one.
    pub fn parse(id: &str) -> Option<Self> {
        crate::learner::entry(id).map(Learner)
    }

    /// The learner of registry id `id`, found at compile time: for the ids this crate names itself (a figure's
    /// rows); an id the registry lacks fails the build. Input goes through [`Learner::parse`].
    pub(crate) const fn of(id: &str) -> Self {
        let all = crate::learner::LEARNERS;
        let mut i = 0;
        while i < all.len() {
            if bytes_eq(all[i].id.as_bytes(), id.as_bytes()) {
                return Learner(&all[i]);
            }
            i += 1;
        }
        panic!("not a learner of the registry")
    }

    /// The id used in specs: `vpg`, `ppo`, `ddpg`, `sac`, `sacfd`, ….
    pub fn id(self) -> &'static str {
        self.0.id
    }

    /// As the paper prints it.
    pub fn name(self) -> &'static str {
        self.0.name
    }

    /// Its registry entry.
    pub fn entry(self) -> &'static LearnerEntry {
        self.0
    }
}

/// `a == b`, in a const fn.
const fn bytes_eq(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

impl PartialEq for Learner {
    fn eq(&self, other: &Self) -> bool {
        self.id() == other.id()
    }
}

impl Eq for Learner {}

impl PartialOrd for Learner {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Learner {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.id().cmp(other.id())
    }
}

impl std::hash::Hash for Learner {
    fn hash<H: std::hash::Hasher>(&self, h: &mut H) {
        self.id().hash(h);
    }
}

impl std::fmt::Debug for Learner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.id())
    }
}

/// What a cell runs: a learner of the registry alone (`sac`, `sacfd`), with TAG (`tag-sac`), with the
/// Euclidean teacher (TAE, `tae-sac`), or the GP teacher alone (`gp`). A learner added to the registry is at
/// once a method of each kind.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Method {
    /// The learner alone (`sac`; the learning-from-demonstration baselines `sacfd`, `gail-sac`, `vail-sac`).
    Plain(Learner),
    /// The learner inside TAG with the GP teacher (`tag-sac`).
    Tag(Learner),
    /// The learner inside the gated Euclidean-teacher mechanism of eq. 25 (`tae-sac`).
    Tae(Learner),
    /// The GP teacher alone, its mean action as the policy (`gp`, Table III).
    TeacherOnly,
}

impl Method {
    /// Parses an algorithm id: `gp`, a learner id, or `tag-` / `tae-` and a learner id.
    pub fn parse(s: &str) -> Result<Self> {
        if s == "gp" {
            return Ok(Method::TeacherOnly);
        }
        let unknown = || BenchError::UnknownAlgorithm {
            given: s.to_string(),
            learners: crate::learner::ids(),
        };
        let learner = |id: &str| Learner::parse(id).ok_or_else(unknown);
        // A learner id itself may hold a dash (`gail-sac`): try it whole first.
        if let Some(l) = Learner::parse(s) {
            return Ok(Method::Plain(l));
        }
        if let Some(l) = s.strip_prefix("tag-") {
            Ok(Method::Tag(learner(l)?))
        } else if let Some(l) = s.strip_prefix("tae-") {
            Ok(Method::Tae(learner(l)?))
        } else {
            Err(unknown())
        }
    }

    /// The algorithm id (the inverse of [`Method::parse`]).
    pub fn id(self) -> String {
        match self {
            Method::Plain(l) => l.id().to_string(),
            Method::Tag(l) => format!("tag-{}", l.id()),
            Method::Tae(l) => format!("tae-{}", l.id()),
            Method::TeacherOnly => "gp".into(),
        }
    }

    /// As the paper prints it.
    pub fn name(self) -> String {
        match self {
            Method::Plain(l) => l.name().to_string(),
            Method::Tag(l) => format!("TAG-{}", l.name()),
            Method::Tae(l) => format!("TAE-{}", l.name()),
            Method::TeacherOnly => "GP".into(),
        }
    }

    /// The learner trained, if any: its registry entry.
    pub fn trained(self) -> Option<&'static LearnerEntry> {
        match self {
            Method::Plain(l) | Method::Tag(l) | Method::Tae(l) => Some(l.entry()),
            Method::TeacherOnly => None,
        }
    }

    /// The teacher it uses, if any.
    pub fn teacher(self) -> Option<TeacherKind> {
        match self {
            Method::Tag(_) | Method::TeacherOnly => Some(TeacherKind::Gp),
            Method::Tae(_) => Some(TeacherKind::Euclidean),
            Method::Plain(_) => None,
        }
    }
}

/// A method is stored and serialised as its algorithm id (`tag-sac`), so that a cell's canonical JSON, and
/// with it every cell id, is what it was when the field was a string; reading an unknown id is an error
/// that lists the learners.
impl Serialize for Method {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(&self.id())
    }
}

impl<'de> Deserialize<'de> for Method {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let id = String::deserialize(d)?;
        Method::parse(&id).map_err(serde::de::Error::custom)
    }
}

impl std::fmt::Display for Method {
    /// The algorithm id.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.id())
    }
}

/// Which teacher a method uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TeacherKind {
    /// The GP teacher (eqs. 13–14).
    Gp,
    /// The Euclidean teacher (eq. 25).
    Euclidean,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every registry learner is a method alone, with TAG and with TAE, and the ids round-trip, dashes in a
    /// learner's id included.
    #[test]
    fn every_registry_learner_is_a_method_of_each_kind() {
        for e in crate::learner::LEARNERS {
            let l = Learner::parse(e.id).unwrap();
            for (id, m) in [
                (e.id.to_string(), Method::Plain(l)),
                (format!("tag-{}", e.id), Method::Tag(l)),
                (format!("tae-{}", e.id), Method::Tae(l)),
            ] {
                assert_eq!(Method::parse(&id).unwrap(), m, "{id}");
                assert_eq!(m.id(), id);
                assert_eq!(m.trained().map(|t| t.id), Some(e.id));
            }
        }
        assert_eq!(Method::parse("gp").unwrap(), Method::TeacherOnly);
        assert_eq!(Method::parse("vail-sac").unwrap().name(), "VAIL with SAC");
        assert_eq!(
            Method::parse("tag-gail-sac").unwrap().name(),
            "TAG-GAIL with SAC"
        );
        for bad in ["", "tag-", "tag-gp", "sacfd-x", "tae-tag-sac"] {
            let e = Method::parse(bad).unwrap_err().to_string();
            assert!(e.contains("vail-sac"), "{bad}: {e}");
        }
    }
}
