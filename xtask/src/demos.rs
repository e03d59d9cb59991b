//! `cargo xtask demos`: records the scripted sparse-reach expert's demonstrations into `data/demos/`.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use tag_envs::{Demonstrations, SparseReachExpert, SparseReachFamily};

/// Default base seed: episode `i` of every size is reset with `DEFAULT_SEED + i`. Far from the small seeds
/// that tests and evaluation use.
pub const DEFAULT_SEED: u64 = 1_000_000;

/// Records `pairs` pairs per size (spread over `episodes` episodes, `Demonstrations::record_spread`) into `<out>/<family>-L<size>.jsonl` (`sparse-reach` or `sparse-reach-fixed`),
/// or a MuJoCo expert's `pairs` on its delayed env (`delayed-<robot>`).
pub fn run(
    family: &str,
    sizes: &[u32],
    pairs: Option<usize>,
    seed: u64,
    episodes: usize,
    out: Option<PathBuf>,
) -> Result<()> {
    // The committed files' commands keep their old spelling: `--episodes` is named only when it is not 1.
    let episodes_arg = match episodes {
        1 => String::new(),
        k => format!(" --episodes {k}"),
    };
    if let Some(robot) = family.strip_prefix("delayed-") {
        return mujoco(
            robot,
            pairs.unwrap_or(1000),
            seed,
            episodes,
            &episodes_arg,
            out,
        );
    }
    let pairs = pairs.unwrap_or(50);
    let family = SparseReachFamily::parse(family)?;
    if sizes.is_empty() {
        bail!("no sizes given; pass e.g. --sizes 10,20,30,40,50");
    }
    let out = out.unwrap_or_else(|| crate::workspace_root().join("data/demos"));
    let date = utc_date();
    for &l in sizes {
        let mut env = family
            .make(l)
            .with_context(|| format!("{} L = {l}", family.name()))?;
        // The default family's command keeps its old spelling (the committed files' provenance).
        let env_arg = match family {
            SparseReachFamily::RandomTarget => String::new(),
            f => format!(" --env {}", f.name()),
        };
        let command = format!(
            "cargo xtask demos{env_arg} --sizes {l} --pairs {pairs} --seed {seed}{episodes_arg}"
        );
        let demos = Demonstrations::record_spread(
            &mut env,
            &mut SparseReachExpert,
            pairs,
            episodes,
            seed,
            &date,
            &command,
        )?;
        let path = out.join(format!("{}-L{l}.jsonl", family.name()));
        demos.save(&path)?;
        println!(
            "{}: {} pairs in {} episodes, best return {:.2}",
            path.display(),
            demos.len(),
            demos.episodes.len(),
            demos.max_return().unwrap_or(f64::NAN)
        );
    }
    Ok(())
}

/// `pairs` pairs of the committed expert of `robot` on its delayed env into `<out>/delayed-<robot>-v5.jsonl`.
#[cfg(feature = "mujoco")]
fn mujoco(
    robot: &str,
    pairs: usize,
    seed: u64,
    episodes: usize,
    episodes_arg: &str,
    out: Option<PathBuf>,
) -> Result<()> {
    use tag_bench::expert;
    let kind = expert::parse_env(robot)?;
    let root = crate::workspace_root();
    let weights = expert::expert_path(&root, kind);
    let name = expert::env_name(kind);
    let command = format!(
        "cargo xtask-mujoco demos --env delayed-{name} --pairs {pairs} --seed {seed}{episodes_arg}"
    );
    let demos = expert::record_demos(kind, &weights, pairs, episodes, seed, &utc_date(), &command)?;
    let path = match out {
        Some(dir) => dir.join(format!("delayed-{name}-v5.jsonl")),
        None => expert::demos_path(&root, kind),
    };
    demos.save(&path)?;
    let r_max = demos.max_return().unwrap_or(f64::NAN);
    println!(
        "{}: {} pairs in {} episodes, r_max {r_max:.1} (T_r = 0.8 r_max = {:.1})",
        path.display(),
        demos.len(),
        demos.episodes.len(),
        0.8 * r_max
    );
    Ok(())
}

#[cfg(not(feature = "mujoco"))]
fn mujoco(
    _robot: &str,
    _pairs: usize,
    _seed: u64,
    _episodes: usize,
    _episodes_arg: &str,
    _out: Option<PathBuf>,
) -> Result<()> {
    bail!(
        "this xtask was built without MuJoCo: run `cargo xtask setup`, then `cargo xtask-mujoco demos --env delayed-...`"
    )
}

/// Today's UTC date as `YYYY-MM-DD` (civil-from-days, proleptic Gregorian).
fn utc_date() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let z = (secs / 86_400) as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}")
}
