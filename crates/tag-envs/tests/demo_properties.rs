//! The demonstration parser's front door, fuzzed: a committed file with random edits (numbers replaced by
//! hostile values, lines deleted, duplicated or swapped, bytes changed, the text cut) either parses into
//! demonstrations that pass every check a teacher relies on, or is an `EnvError::Demo` naming the origin and a
//! line of the text. Never a panic, never another error. Seeded (a fixed
//! proptest seed), so a failure reproduces.

use proptest::prelude::*;
use tag_envs::demos::DEMO_MAX_ABS;
use tag_envs::{Demonstrations, EnvError};

const ORIGIN: &str = "fuzzed.jsonl";

fn committed() -> String {
    let p = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../data/demos/sparse-reach-L10.jsonl"
    );
    std::fs::read_to_string(p).unwrap()
}

/// Values a hostile or careless file holds where a number belongs.
const HOSTILE: &[&str] = &[
    "0",
    "-1",
    "1e308",
    "-1e308",
    "1e400",
    "4.9e-324",
    "1000001",
    "9007199254740993",
    "18446744073709551615",
    "18446744073709551616",
    "1e12",
    "NaN",
    "null",
    "true",
    "\"1\"",
    "[]",
    "{}",
    "[1,2,3,4,5,6,7,8,9]",
];

#[derive(Clone, Debug)]
enum Edit {
    /// The k-th number (mod their count) replaced by `HOSTILE[v]`.
    Number(usize, usize),
    DeleteLine(usize),
    DuplicateLine(usize),
    SwapLines(usize, usize),
    /// The byte at k (mod the length) replaced by an ASCII byte.
    Byte(usize, u8),
    /// The text cut at k (mod the length).
    Cut(usize),
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        4 => (any::<usize>(), 0..HOSTILE.len()).prop_map(|(k, v)| Edit::Number(k, v)),
        1 => any::<usize>().prop_map(Edit::DeleteLine),
        1 => any::<usize>().prop_map(Edit::DuplicateLine),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Edit::SwapLines(a, b)),
        2 => (any::<usize>(), 0x20u8..0x7f).prop_map(|(k, b)| Edit::Byte(k, b)),
        1 => any::<usize>().prop_map(Edit::Cut),
    ]
}

/// Byte ranges of the numbers in `text` (an optional minus, digits, then digits, `.`, `e`, `E`, `+`, `-`).
fn numbers(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let starts =
            b[i].is_ascii_digit() || (b[i] == b'-' && i + 1 < b.len() && b[i + 1].is_ascii_digit());
        if starts && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_')) {
            let s = i;
            i += 1;
            while i < b.len() && (b[i].is_ascii_digit() || b"eE.+-".contains(&b[i])) {
                i += 1;
            }
            out.push((s, i));
        } else {
            i += 1;
        }
    }
    out
}

fn apply(text: &str, e: &Edit) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let joined = |v: Vec<&str>| v.join("\n") + "\n";
    match *e {
        Edit::Number(k, v) => {
            let nums = numbers(text);
            let (s, t) = nums[k % nums.len()];
            format!("{}{}{}", &text[..s], HOSTILE[v], &text[t..])
        }
        Edit::DeleteLine(k) => {
            let mut v = lines;
            v.remove(k % v.len());
            joined(v)
        }
        Edit::DuplicateLine(k) => {
            let mut v = lines;
            let i = k % v.len();
            v.insert(i, v[i]);
            joined(v)
        }
        Edit::SwapLines(a, b) => {
            let mut v = lines;
            let n = v.len();
            v.swap(a % n, b % n);
            joined(v)
        }
        Edit::Byte(k, byte) => {
            let mut b = text.as_bytes().to_vec();
            let i = k % b.len();
            b[i] = byte;
            String::from_utf8_lossy(&b).into_owned()
        }
        Edit::Cut(k) => String::from_utf8_lossy(&text.as_bytes()[..k % text.len()]).into_owned(),
    }
}

proptest! {
    // A fixed seed: the same cases on every run, so that a failure reproduces; no regression file is written into
    // the source tree (a failing case is printed with its inputs).
    #![proptest_config(ProptestConfig {
        cases: 512,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x7a6),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn edited_demonstrations_parse_whole_or_fail_naming_a_line(edits in prop::collection::vec(edit(), 1..4)) {
        let mut text = committed();
        for e in &edits {
            text = apply(&text, e);
        }
        let n_lines = text.lines().count();
        match Demonstrations::parse(&text, ORIGIN) {
            Ok(d) => {
                // What a teacher relies on: every pair of the header's dimensions, every value finite and bounded.
                prop_assert!(!d.is_empty(), "accepted with no pairs");
                for (s, a) in d.pairs() {
                    prop_assert_eq!((s.len(), a.len()), (d.state_dim, d.action_dim));
                    prop_assert!(
                        s.iter().chain(a).all(|v| v.is_finite() && v.abs() <= DEMO_MAX_ABS),
                        "accepted a value outside ±{DEMO_MAX_ABS}"
                    );
                }
            }
            Err(EnvError::Demo { path, line, message }) => {
                prop_assert_eq!(path, ORIGIN);
                prop_assert!(line <= n_lines.max(1), "line {line} of {n_lines}: {message}");
                prop_assert!(!message.is_empty());
            }
            Err(other) => prop_assert!(false, "not a demonstrations error: {other}"),
        }
    }
}
