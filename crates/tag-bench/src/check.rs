//! The CI regression of the table numbers: a run of the `ci` preset against `data/expected/ci.toml`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{BenchError, Result, read_toml};
use crate::paper::ClaimKind;
use crate::report::RunResults;

/// The band of one (algorithm, row) of a committed run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpectedCell {
    /// Algorithm id.
    pub algorithm: crate::method::Method,
    /// The row ([`crate::cell_config::CellConfig::row`]: `sparse-reach-10`, `delayed-hopper`).
    pub row: String,
    /// Seeds of the committed run.
    pub seeds: usize,
    /// Mean over seeds of the final return in the committed run.
    pub mean: f64,
    /// Sample std of the seeds' finals in the committed run.
    pub seed_std: f64,
    /// Lower edge of the band.
    pub lo: f64,
    /// Upper edge of the band.
    pub hi: f64,
}

/// A claim's outcome in the committed run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpectedClaim {
    /// The table.
    pub table: u32,
    /// The claim's text (as in `data/paper/table-N.toml`).
    pub text: String,
    /// Whether it held: the rule of the tables ([`crate::verdict::Evidence::Seeds`]), the bootstrap interval over
    /// seeds of each difference above 0.
    pub held: bool,
    /// Whether `--check` holds a later run to it: only a claim that held by more than the noise, i.e. still
    /// holds with every cell it involves moved to the unfavourable edge of its band (`a` at `lo`, the others
    /// at `hi`). A claim that held only inside the seed noise could flip on another machine's rounding
    /// without any regression; its cells are still held to their bands. `decreasing` claims are not enforced.
    #[serde(default)]
    pub enforced: bool,
}

/// `data/expected/ci.toml`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Expected {
    /// The preset (`ci`).
    pub preset: String,
    /// The commit of the committed run.
    pub git_commit: String,
    /// How the bands were set.
    pub rule: String,
    /// One per (algorithm, row).
    pub cells: Vec<ExpectedCell>,
    /// Every claim with a value in the committed run.
    pub claims: Vec<ExpectedClaim>,
    /// Bands that a change of numerics made stale on this file's kind of CPU, until a run there rewrites the file.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub stale: Vec<StaleBands>,
}

/// The bands of some algorithms, recorded before a change of their numerics (a deliberate one, committed with its
/// reason) that no machine of this file's kind of CPU has re-recorded yet: the other kind's file was rewritten,
/// and this one cannot be without such a machine. `--check` reports these cells, and the claims that involve
/// them, as not checked; every other band and claim is held as before. `--write-expected` on this kind of CPU
/// writes a file without any.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StaleBands {
    /// The algorithms whose cells changed.
    pub algorithms: Vec<crate::method::Method>,
    /// The commit that changed them.
    pub since: String,
    /// What changed.
    pub reason: String,
}

/// Whether this CPU runs gemm's AVX-512 kernels (AVX-512F), those `data/expected/<preset>.toml` was recorded with.
pub fn cpu_has_avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The committed bands of `preset` for this CPU. gemm's AVX-512 and AVX2 kernels round differently, and a
/// one-seed cell's run parts after a few thousand steps (`docs/design.md`, "Numerics and the CPU"), so each kind
/// has its own file: `data/expected/<preset>.toml` recorded on AVX-512, `data/expected/<preset>-avx2.toml` on
/// AVX2. On a CPU without AVX-512 the second, whether or not it exists yet (`--write-expected` writes it there).
pub fn default_expected(root: &std::path::Path, preset: &str) -> std::path::PathBuf {
    let suffix = if cpu_has_avx512() { "" } else { "-avx2" };
    root.join("data/expected")
        .join(format!("{preset}{suffix}.toml"))
}

/// `path` made absolute and resolved through symbolic links and `..` as far as it exists (a file not written
/// yet: its directory resolved, its name kept), so that two spellings of one file compare equal.
pub fn resolve_path(path: &Path) -> std::path::PathBuf {
    let abs = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir()
            .map(|d| d.join(path))
            .unwrap_or_else(|_| path.to_path_buf())
    };
    if let Ok(c) = std::fs::canonicalize(&abs) {
        return c;
    }
    match (abs.parent(), abs.file_name()) {
        (Some(dir), Some(name)) => resolve_path(dir).join(name),
        _ => abs,
    }
}

/// Where `--write-expected` may write, checked before any cell runs: `path` resolved ([`resolve_path`]), so that
/// no spelling of a file (`data/expected/../expected/ci-avx2.toml`, a symbolic link) slips past a rule. Judged
/// by the target's location and contents, not by which checkout this binary was built in:
/// - anywhere inside a results directory (this run's `out`, made or not, or a directory above the target that
///   holds `cells/` or the results lock): refused, a run's records and tables are not bands;
/// - in a `data/expected/` directory (this checkout's or another's): only the preset's own file of this CPU
///   ([`default_expected`]'s name), by a run with no `overrides` (another table set, seeds, epochs, env or
///   reading makes another grid, whose bands would replace the committed ones);
/// - elsewhere: a new file, or an existing one that reads as a bands file.
pub fn writable_expected(
    root: &Path,
    preset: &str,
    path: &Path,
    overrides: &[String],
    out: &Path,
) -> Result<std::path::PathBuf> {
    let target = resolve_path(path);
    let out = resolve_path(out);
    let own = default_expected(root, preset);
    let own_name = own.file_name().unwrap_or_default();
    let refuse = |why: String| BenchError::Invalid {
        file: target.display().to_string(),
        message: format!(
            "{why}; --write-expected writes only bands: the committed bands only by `reproduce-table --preset \
             {preset} --write-expected` with no other option (it writes data/expected/{}), any other run's to a \
             new file outside data/expected/ and outside results directories, named with --expected FILE",
            own_name.to_string_lossy()
        ),
    };
    if target.is_dir() {
        return Err(refuse("is a directory".into()));
    }
    if let Some(dir) = target
        .ancestors()
        .skip(1)
        .find(|d| *d == out || d.join("cells").is_dir() || d.join(crate::lock::LOCK_FILE).exists())
    {
        return Err(refuse(format!(
            "is inside the results directory {}",
            dir.display()
        )));
    }
    let in_expected = target
        .parent()
        .is_some_and(|d| d.ends_with("data/expected"));
    if !in_expected {
        if target.exists() && Expected::load(&target).is_err() {
            return Err(refuse(
                "exists and is not a bands file (it does not read as one); it is left as it is"
                    .into(),
            ));
        }
        return Ok(target);
    }
    if target.file_name() != Some(own_name) {
        return Err(refuse(format!(
            "is a committed bands file of data/expected/, not preset `{preset}`'s own on this CPU"
        )));
    }
    if !overrides.is_empty() {
        return Err(refuse(format!(
            "holds the bands of preset `{preset}` as committed, and {} makes this run another grid",
            overrides.join(" ")
        )));
    }
    Ok(target)
}

/// Band half-width: 2 sample stds of the seeds' finals, at least [`MIN_HALF_WIDTH`] return units.
pub const SEED_STDS: f64 = 2.0;
/// The least half-width: 2 return units (a seed spread of 0 would otherwise make any change a failure).
pub const MIN_HALF_WIDTH: f64 = 2.0;

impl Expected {
    /// Loads `path`.
    pub fn load(path: &Path) -> Result<Self> {
        read_toml(path)
    }

    /// Writes the file atomically (a full disk leaves the old file whole).
    pub fn write(&self, path: &Path) -> Result<()> {
        crate::error::write_atomic(path, self.to_toml()?.as_bytes())
    }

    /// The expected file of a run: bands mean ± max(2 · seed std, 2).
    pub fn from_run(r: &RunResults) -> Self {
        let mut cells: Vec<ExpectedCell> = Vec::new();
        let mut claims = Vec::new();
        for t in &r.tables {
            for ((alg, row), a) in &t.values {
                if cells.iter().any(|c| &c.algorithm == alg && &c.row == row) {
                    continue;
                }
                let h = (SEED_STDS * a.seed_std).max(MIN_HALF_WIDTH);
                cells.push(ExpectedCell {
                    algorithm: *alg,
                    row: row.clone(),
                    seeds: a.seeds,
                    mean: a.mean,
                    seed_std: a.seed_std,
                    lo: a.mean - h,
                    hi: a.mean + h,
                });
            }
            for c in &t.claims {
                if let crate::verdict::ClaimOutcome::NotAvailable(_) = c.ours {
                    continue;
                }
                let held = c.ours.held();
                claims.push(ExpectedClaim {
                    table: t.table,
                    text: c.claim.text.clone(),
                    held,
                    enforced: held && holds_beyond_bands(&c.claim, &t.values, &t.rows),
                });
            }
        }
        Self {
            preset: r.preset.clone(),
            git_commit: r.git_commit.clone(),
            rule: format!(
                "band = mean ± max({SEED_STDS} × sample std of the seeds' finals, {MIN_HALF_WIDTH})"
            ),
            cells,
            claims,
            stale: Vec::new(),
        }
    }

    /// Whether `m`'s bands are stale ([`StaleBands`]).
    fn is_stale(&self, m: crate::method::Method) -> bool {
        self.stale.iter().any(|s| s.algorithms.contains(&m))
    }

    /// One line per stale set of bands: what `--check` does not hold to this file.
    pub fn stale_notes(&self) -> Vec<String> {
        self.stale
            .iter()
            .map(|s| {
                let algs: Vec<String> = s.algorithms.iter().map(|m| m.to_string()).collect();
                format!(
                    "not checked: the bands of {} (stale since {}: {}); rerun `--write-expected` on a CPU of this \
                     file's kind to hold them again",
                    algs.join(", "),
                    s.since,
                    s.reason
                )
            })
            .collect()
    }

    /// The TOML text.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| BenchError::Invalid {
            file: "expected".into(),
            message: e.to_string(),
        })
    }
}

/// Whether `claim` holds with `a` at the lower edge of its band and every other algorithm at the upper edge
/// of its band (bands as in [`Expected::from_run`]). `rows` maps the claim's row labels (`SR-S10`) to the rows
/// of `values` (`sparse-reach-10`).
fn holds_beyond_bands(
    claim: &crate::paper::Claim,
    values: &[((crate::method::Method, String), crate::report::Aggregate)],
    rows: &std::collections::BTreeMap<String, String>,
) -> bool {
    let band = |alg: crate::method::Method, row: &str| {
        values
            .iter()
            .find(|((a, r), _)| *a == alg && r == row)
            .map(|(_, v)| {
                let h = (SEED_STDS * v.seed_std).max(MIN_HALF_WIDTH);
                (v.mean - h, v.mean + h)
            })
    };
    let labels = claim.row_labels();
    if labels.is_empty() {
        return false;
    }
    labels.iter().all(|label| {
        let Some(row) = rows.get(label).map(String::as_str) else {
            return false;
        };
        let Some((a_lo, _)) = band(claim.a, row) else {
            return false;
        };
        match claim.kind {
            ClaimKind::Greater => claim
                .b
                .and_then(|b| band(b, row))
                .is_some_and(|(_, b_hi)| a_lo > b_hi),
            ClaimKind::Best => values
                .iter()
                .filter(|((alg, r), _)| r == row && *alg != claim.a)
                .all(|((alg, _), _)| band(*alg, row).is_some_and(|(_, hi)| a_lo > hi)),
            ClaimKind::Decreasing => false,
        }
    })
}

/// Compares a run with the expected file; returns one line per cell outside its band, per cell missing, and
/// per enforced claim (one that held beyond the bands in the committed run) that does not hold now. Empty: the
/// check passed.
pub fn check(expected: &Expected, run: &RunResults) -> Vec<String> {
    let mut failures = Vec::new();
    if expected.preset != run.preset {
        failures.push(format!(
            "the expected file is for preset `{}`, the run is `{}`",
            expected.preset, run.preset
        ));
    }
    for e in expected
        .cells
        .iter()
        .filter(|e| !expected.is_stale(e.algorithm))
    {
        let ours = run.tables.iter().find_map(|t| {
            t.values
                .iter()
                .find(|((a, r), _)| a == &e.algorithm && r == &e.row)
                .map(|(_, v)| v)
        });
        match ours {
            None => failures.push(format!(
                "{} {}: no result in this run (expected {:.2} in [{:.2}, {:.2}])",
                e.algorithm, e.row, e.mean, e.lo, e.hi
            )),
            // A band is a statement about its seeds' mean: a run with a seed unfinished (or more seeds) is
            // another mean, whatever its value.
            Some(v) if v.seeds != e.seeds => failures.push(format!(
                "{} {}: {} seed(s) in this run, the band is over {} (finish the grid's cells, or check a run \
                 of the preset as committed)",
                e.algorithm, e.row, v.seeds, e.seeds
            )),
            Some(v) if v.mean < e.lo || v.mean > e.hi => failures.push(format!(
                "{} {}: final return {:.2} left its band [{:.2}, {:.2}] (committed run {:.2}, seed std {:.2})",
                e.algorithm, e.row, v.mean, e.lo, e.hi, e.mean, e.seed_std
            )),
            Some(_) => {}
        }
    }
    for c in expected.claims.iter().filter(|c| c.held && c.enforced) {
        let now = run
            .tables
            .iter()
            .filter(|t| t.table == c.table)
            .flat_map(|t| &t.claims)
            .find(|x| x.claim.text == c.text);
        let involves_stale = now.is_some_and(|x| match x.claim.kind {
            ClaimKind::Best => run
                .tables
                .iter()
                .filter(|t| t.table == c.table)
                .any(|t| t.values.iter().any(|((m, _), _)| expected.is_stale(*m))),
            _ => expected.is_stale(x.claim.a) || x.claim.b.is_some_and(|b| expected.is_stale(b)),
        });
        match now {
            _ if involves_stale => {}
            Some(x) if x.ours.held() => {}
            Some(x) => failures.push(format!(
                "Table {} claim `{}` held in the committed run and is {} now ({})",
                c.table,
                c.text,
                x.ours.word(),
                x.ours.detail()
            )),
            None => failures.push(format!(
                "Table {} claim `{}` is not in this run",
                c.table, c.text
            )),
        }
    }
    failures
}

#[cfg(test)]
mod tests {
    #[test]
    fn committed_bands_are_written_only_by_their_own_plain_preset() {
        use super::{default_expected, writable_expected};
        let root = std::env::temp_dir().join(format!("tag-bands-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(root.join("data/expected")).unwrap();
        let out = root.join("results/run");
        let own = default_expected(&root, "ci");
        let other = root.join(if own.ends_with("ci.toml") {
            "data/expected/ci-avx2.toml"
        } else {
            "data/expected/ci.toml"
        });
        // Another checkout's committed bands, judged by where they are, not by this binary's checkout.
        let second = root.join("second");
        std::fs::create_dir_all(second.join("data/expected")).unwrap();
        let second_own = second.join("data/expected").join(own.file_name().unwrap());
        for p in [&own, &other, &second_own] {
            std::fs::write(p, "committed").unwrap();
        }
        // A results directory (its cells/), and a file that is not bands.
        std::fs::create_dir_all(root.join("old-run/cells/abc")).unwrap();
        std::fs::write(root.join("old-run/cells/abc/records.jsonl"), "{}\n").unwrap();
        std::fs::create_dir_all(root.join("mine")).unwrap();
        std::fs::write(root.join("mine/notes.txt"), "not bands").unwrap();
        let none: &[String] = &[];
        let seeds = ["--seeds 1".to_string()];
        // Allowed: the preset's own file with no overrides (in any checkout); a new file elsewhere.
        assert_eq!(
            writable_expected(&root, "ci", &own, none, &out).unwrap(),
            std::fs::canonicalize(&own).unwrap()
        );
        assert!(writable_expected(&root, "ci", &second_own, none, &out).is_ok());
        let outside = root.join("mine/bands.toml");
        assert!(writable_expected(&root, "ci", &outside, &seeds, &out).is_ok());
        // Refused: overrides, another preset's or CPU's file, other spellings of the same files, another
        // checkout's bands with overrides, results directories (this run's, made or not, and another), and an
        // existing file that is not bands.
        let dotted = root
            .join("data/expected/../expected")
            .join(own.file_name().unwrap());
        let link = root.join("link.toml");
        std::os::unix::fs::symlink(&own, &link).unwrap();
        let records = root.join("old-run/cells/abc/records.jsonl");
        let in_out = out.join("bands.toml");
        let notes = root.join("mine/notes.txt");
        for (preset, p, over, needle) in [
            (
                "ci",
                &own,
                &seeds[..],
                "--seeds 1 makes this run another grid",
            ),
            ("ci", &dotted, &seeds[..], "another grid"),
            ("ci", &link, &seeds[..], "another grid"),
            ("ci", &second_own, &seeds[..], "another grid"),
            ("ci", &other, none, "not preset `ci`'s own"),
            ("quick", &own, none, "not preset `quick`'s own"),
            ("ci", &records, none, "inside the results directory"),
            ("ci", &in_out, none, "inside the results directory"),
            ("ci", &notes, &seeds[..], "is not a bands file"),
        ] {
            let msg = writable_expected(&root, preset, p, over, &out)
                .unwrap_err()
                .to_string();
            assert!(
                msg.contains(needle) && msg.contains("--write-expected"),
                "{msg}"
            );
        }
        for p in [&own, &other, &second_own] {
            assert_eq!(std::fs::read_to_string(p).unwrap(), "committed");
        }
        assert_eq!(std::fs::read_to_string(&records).unwrap(), "{}\n");
        std::fs::remove_dir_all(&root).unwrap();
    }

    use super::*;
    use crate::paper::{Claim, ClaimKind};
    use crate::report::Aggregate;

    fn agg(mean: f64, seed_std: f64) -> Aggregate {
        Aggregate {
            seeds: 3,
            mean,
            seed_std,
            pooled_std: 0.0,
            finals: vec![mean; 3],
            iqm: mean,
            mean_ci: None,
            wall_time_s: 0.0,
            guided_ratio: 0.0,
            confident_share: None,
        }
    }

    fn m(id: &str) -> crate::method::Method {
        crate::method::Method::parse(id).unwrap()
    }

    fn greater(a: &str, b: &str) -> Claim {
        Claim {
            text: format!("{a} > {b} at L = 10"),
            kind: ClaimKind::Greater,
            a: m(a),
            b: Some(m(b)),
            row: Some("SR-S10".into()),
            rows: vec![],
        }
    }

    #[test]
    fn a_claim_is_enforced_only_when_it_holds_beyond_the_bands() {
        let row = || "sparse-reach-10".to_string();
        let rows = [("SR-S10".to_string(), row())].into_iter().collect();
        let values = vec![
            ((m("tag-sac"), row()), agg(90.0, 3.0)), // band [84, 96]
            ((m("sac"), row()), agg(70.0, 5.0)),     // band [60, 80]
            ((m("ddpg"), row()), agg(85.0, 1.0)),    // band [83, 87]
        ];
        assert!(holds_beyond_bands(
            &greater("tag-sac", "sac"),
            &values,
            &rows
        ));
        // 90 > 85 holds, but inside the noise: 84 < 87.
        assert!(!holds_beyond_bands(
            &greater("tag-sac", "ddpg"),
            &values,
            &rows
        ));
        let best = Claim {
            kind: ClaimKind::Best,
            b: None,
            ..greater("tag-sac", "sac")
        };
        assert!(!holds_beyond_bands(&best, &values, &rows));
        let values = &values[..2];
        assert!(holds_beyond_bands(&best, values, &rows));
        // A missing algorithm, or a row the table does not have, is never enforced.
        assert!(!holds_beyond_bands(
            &greater("tag-sac", "vpg"),
            values,
            &rows
        ));
        let other_row = Claim {
            row: Some("Hopper".into()),
            ..greater("tag-sac", "sac")
        };
        assert!(!holds_beyond_bands(&other_row, values, &rows));
    }
}
