//! The spec loader's front door, fuzzed: Table I's spec with one number replaced by a hostile value (zero,
//! negative, huge, tiny, past u64, fractional where a count belongs) is either refused before any cell runs,
//! naming the file and the field, or accepted, and then its smoke grid runs to the end, under an address-space
//! cap (RLIMIT_AS) so that an accepted number that would exhaust the machine fails the test instead. Seeded
//! (a fixed proptest seed), so a failure reproduces.

mod common;
use common::copy_dir;

use std::path::{Path, PathBuf};

use proptest::prelude::*;
use tag_bench::plan::{Plan, ReproduceOptions};
use tag_bench::reproduce::reproduce;

/// The cap on this test binary's address space: far above what a smoke grid needs, far below the machine.
const ADDRESS_SPACE_BYTES: u64 = 16 << 30;

const HOSTILE: &[&str] = &[
    "0",
    "-1",
    "0.5",
    "1e308",
    "-1e308",
    "4.9e-324",
    "1e12",
    "4611686018427387905",
    "18446744073709551616",
    "nan",
    "inf",
    "65537",
];

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn opts(root: &Path, out: &Path) -> ReproduceOptions {
    ReproduceOptions::new(root, out, &[1], "smoke")
}

/// The numbers of the spec outside comments: (byte range, the key they belong to: the last `key =` before
/// them on their line).
fn numbers(text: &str) -> Vec<(usize, usize, String)> {
    let mut out = Vec::new();
    let mut offset = 0;
    for line in text.split_inclusive('\n') {
        let code = line.split('#').next().unwrap();
        let b = code.as_bytes();
        let mut i = 0;
        while i < b.len() {
            let starts = b[i].is_ascii_digit()
                || (b[i] == b'-' && b.get(i + 1).is_some_and(u8::is_ascii_digit));
            let boundary = i == 0 || b" =[,{".contains(&b[i - 1]);
            if starts && boundary {
                let s = i;
                while i < b.len() && (b[i].is_ascii_alphanumeric() || b".+-_".contains(&b[i])) {
                    i += 1;
                }
                let before = &code[..s];
                let key = before
                    .rfind('=')
                    .map(|e| {
                        let k = before[..e].trim_end();
                        let start = k
                            .rfind(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
                            .map_or(0, |p| p + 1);
                        k[start..].to_string()
                    })
                    .unwrap_or_default();
                out.push((offset + s, offset + i, key));
            } else {
                i += 1;
            }
        }
        offset += line.len();
    }
    out
}

fn cap_address_space() {
    let lim = libc::rlimit {
        rlim_cur: ADDRESS_SPACE_BYTES,
        rlim_max: ADDRESS_SPACE_BYTES,
    };
    // SAFETY: setrlimit reads the struct we pass; it changes only this process's limit.
    assert_eq!(unsafe { libc::setrlimit(libc::RLIMIT_AS, &lim) }, 0);
}

proptest! {
    // A fixed seed: the same cases on every run, so that a failure reproduces; no regression file is written into
    // the source tree (a failing case is printed with its inputs).
    #![proptest_config(ProptestConfig {
        cases: 64,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x7a6),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn a_hostile_number_in_a_spec_is_refused_naming_its_field_or_runs(k in any::<usize>(), v in 0..HOSTILE.len()) {
        cap_address_space();
        let root = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("spec-prop-{k}-{v}"));
        let _ = std::fs::remove_dir_all(&root);
        copy_dir(&workspace().join("data"), &root.join("data"));
        let spec = root.join("data/experiments/table-1.toml");
        let text = std::fs::read_to_string(&spec).unwrap();
        let nums = numbers(&text);
        let (s, t, key) = nums[k % nums.len()].clone();
        let mutated = format!("{}{}{}", &text[..s], HOSTILE[v], &text[t..]);
        std::fs::write(&spec, &mutated).unwrap();
        let out = root.join("results");
        match Plan::load(&opts(&root, &out)) {
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(msg.contains("table-1.toml"), "`{key} = {}`: {msg}", HOSTILE[v]);
                prop_assert!(msg.contains(&key), "`{key} = {}` not named: {msg}", HOSTILE[v]);
            }
            Ok(_) => {
                // Accepted: the smoke grid runs to its end (every cell finished or failed by name; none lost).
                let rep = reproduce(&opts(&root, &out));
                prop_assert!(rep.is_ok(), "`{key} = {}` accepted, then: {}", HOSTILE[v], rep.unwrap_err());
            }
        }
        std::fs::remove_dir_all(&root).unwrap();
    }
}
