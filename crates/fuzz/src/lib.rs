//! Mutation fuzzing of every file format screwsplat reads.
//!
//! Each [`Target`] holds seed files written by our own writers (so every
//! seed is valid) and a check that runs the real reader on an input. A
//! campaign ([`run`]) mutates the seeds, byte by byte for binary formats and
//! node by node for JSON, and counts what the reader did:
//!
//! - **accepted**: the reader returned a value and that value holds the
//!   invariants its users rely on (finite cameras, shapes that match, ...);
//! - **refused**: the reader returned an error;
//! - **failure**: the reader panicked, or accepted an input whose value
//!   breaks an invariant (bad input silently accepted).
//!
//! Stable Rust has no coverage-guided fuzzer, so the campaigns are seeded
//! random mutation; they run in the tests for a bounded number of cases
//! and for as long as wanted with the `screwsplat-fuzz` binary.

#![warn(missing_docs)]

pub mod targets;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::Instant;

/// What a reader did with one input.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Read, and the value holds the invariants.
    Accepted,
    /// Refused with an error.
    Refused,
    /// Read, but the value breaks an invariant: what is wrong.
    Broken(String),
}

/// How a target's inputs are best mutated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Syntax {
    /// Raw bytes.
    Binary,
    /// JSON text: most mutations edit the parsed tree, some the bytes.
    Json,
}

/// A reader under test.
pub trait Target {
    /// Short name, as in the reliability table.
    fn name(&self) -> &str;
    /// Valid inputs to start from.
    fn seeds(&self) -> &[Vec<u8>];
    /// How inputs are mutated.
    fn syntax(&self) -> Syntax;
    /// Runs the reader on `input`.
    fn check(&self, input: &[u8]) -> Outcome;
    /// Makes a mutated input well-formed where the format has a checksum
    /// that would otherwise refuse nearly every mutation before the parser
    /// sees it; called on about half the inputs.
    fn reseal(&self, _input: &mut Vec<u8>) {}
}

/// One input that made a reader fail.
#[derive(Debug, Clone)]
pub struct Failure {
    /// Index of the case in the campaign.
    pub case: u64,
    /// The panic message or the broken invariant.
    pub message: String,
    /// The input, to reproduce it.
    pub input: Vec<u8>,
}

/// The result of a campaign on one target.
#[derive(Debug, Clone, Default)]
pub struct Tally {
    /// Inputs run (the seeds first, then mutations).
    pub cases: u64,
    /// Inputs read whose value holds the invariants.
    pub accepted: u64,
    /// Inputs refused with an error.
    pub refused: u64,
    /// Panics and broken invariants.
    pub failures: Vec<Failure>,
    /// Wall-clock seconds.
    pub seconds: f64,
}

/// Runs `cases` inputs through `target`: every seed unchanged, then
/// mutations of randomly chosen seeds. The same `seed` gives the same
/// inputs.
pub fn run(target: &dyn Target, cases: u64, seed: u64) -> Tally {
    let start = Instant::now();
    let mut tally = Tally::default();
    let mut mutator = Mutator::new(seed);
    let seeds = target.seeds();
    for case in 0..cases {
        let input = match seeds.get(case as usize) {
            Some(s) => s.clone(),
            None => {
                let base = &seeds[mutator.below(seeds.len())];
                let mut input = match target.syntax() {
                    Syntax::Binary => mutator.bytes(base, seeds),
                    Syntax::Json => mutator.json(base),
                };
                if mutator.rng.random_bool(0.5) {
                    target.reseal(&mut input);
                }
                input
            }
        };
        tally.cases += 1;
        match catch_unwind(AssertUnwindSafe(|| target.check(&input))) {
            Ok(Outcome::Accepted) => tally.accepted += 1,
            Ok(Outcome::Refused) => tally.refused += 1,
            Ok(Outcome::Broken(message)) => tally.failures.push(Failure {
                case,
                message,
                input,
            }),
            Err(payload) => {
                let message = payload
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| payload.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "a panic without a message".into());
                tally.failures.push(Failure {
                    case,
                    message: format!("panic: {message}"),
                    input,
                });
            }
        }
    }
    tally.seconds = start.elapsed().as_secs_f64();
    tally
}

/// Seeded mutations of bytes and of JSON trees.
pub struct Mutator {
    rng: ChaCha8Rng,
    words: [Vec<u8>; 12],
    values: Vec<Value>,
}

/// Bytes that often sit at a parser's edge cases.
const SPECIAL_BYTES: &[u8] = b"\x00\xff\x7f\x80\n\r\t -+.e9\"\\{}[],:";

/// Little-endian words that are edge cases as integers or floats.
fn special_words() -> [Vec<u8>; 12] {
    [
        u32::MAX.to_le_bytes().to_vec(),
        0x8000_0000u32.to_le_bytes().to_vec(),
        0u32.to_le_bytes().to_vec(),
        f32::NAN.to_le_bytes().to_vec(),
        f32::INFINITY.to_le_bytes().to_vec(),
        (-0.0f32).to_le_bytes().to_vec(),
        u64::MAX.to_le_bytes().to_vec(),
        (1u64 << 40).to_le_bytes().to_vec(),
        f64::NAN.to_le_bytes().to_vec(),
        1e300f64.to_le_bytes().to_vec(),
        f64::MIN_POSITIVE.to_le_bytes().to_vec(),
        u16::MAX.to_be_bytes().to_vec(),
    ]
}

/// JSON values that often break a reader's assumptions.
fn special_values() -> Vec<Value> {
    serde_json::from_str(
        r#"[null, true, false, 0, -1, 1, 2, 0.5, -0.0, 1e308, -1e308, 5e-324, 1e30, 4294967296,
            9007199254740993, 18446744073709551615, -9223372036854775808, "", "a", "..", "/",
            "NaN", "inf", "0", [], {}, [0], [[1, 0], [0, 1]], {"": null},
            [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]], [1e308, 1e308, 1e308]]"#,
    )
    .map(|v: Value| v.as_array().cloned().unwrap_or_default())
    .unwrap_or_default()
}

impl Mutator {
    /// A mutator whose choices `seed` fixes.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            words: special_words(),
            values: special_values(),
        }
    }

    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            self.rng.random_range(0..n)
        }
    }

    /// One to four stacked byte edits of `input`; `pool` supplies pieces of
    /// other seeds to splice in.
    pub fn bytes(&mut self, input: &[u8], pool: &[Vec<u8>]) -> Vec<u8> {
        let mut out = input.to_vec();
        let edits = 1 + self.below(4);
        for _ in 0..edits {
            let len = out.len();
            let at = self.below(len + 1);
            match self.below(9) {
                0 if len > 0 => {
                    let i = self.below(len);
                    out[i] ^= 1 << self.below(8);
                }
                1 if len > 0 => {
                    let i = self.below(len);
                    out[i] = self.rng.random();
                }
                2 if len > 0 => {
                    let i = self.below(len);
                    out[i] = SPECIAL_BYTES[self.below(SPECIAL_BYTES.len())];
                }
                3 => {
                    let n = 1 + self.below(8);
                    let bytes: Vec<u8> = (0..n).map(|_| self.rng.random()).collect();
                    out.splice(at..at, bytes);
                }
                4 if len > 0 => {
                    let end = (at + 1 + self.below(16)).min(len);
                    out.drain(at.min(len - 1)..end);
                }
                5 if len > 0 => {
                    let start = self.below(len);
                    let end = (start + 1 + self.below(32)).min(len);
                    let piece = out[start..end].to_vec();
                    out.splice(at..at, piece);
                }
                6 => out.truncate(at),
                7 => {
                    let word = self.words[self.below(self.words.len())].clone();
                    let end = (at + word.len()).min(len);
                    out.splice(at..end, word);
                }
                _ if !pool.is_empty() => {
                    let other = &pool[self.below(pool.len())];
                    if !other.is_empty() {
                        let start = self.below(other.len());
                        let end = (start + 1 + self.below(64)).min(other.len());
                        let piece = other[start..end].to_vec();
                        let stop = (at + piece.len()).min(len);
                        out.splice(at..stop, piece);
                    }
                }
                _ => out.insert(at, b'0'),
            }
        }
        out
    }

    /// One to three edits of the JSON tree of `input` (a value replaced,
    /// removed, duplicated or scaled), or a byte edit one time in five.
    pub fn json(&mut self, input: &[u8]) -> Vec<u8> {
        let Ok(mut tree) = serde_json::from_slice::<Value>(input) else {
            return self.bytes(input, &[]);
        };
        if self.below(5) == 0 {
            return self.bytes(input, &[]);
        }
        for _ in 0..1 + self.below(3) {
            let mut paths = Vec::new();
            collect_paths(&tree, &mut Vec::new(), &mut paths);
            let path = paths[self.below(paths.len())].clone();
            let donor = {
                let other = &paths[self.below(paths.len())];
                node(&tree, other).cloned().unwrap_or(Value::Null)
            };
            let choice = self.below(6);
            let scale = [-1.0, 1e6, 1e-6, 0.0, 1.5][self.below(5)];
            if choice == 4 && !path.is_empty() {
                remove(&mut tree, &path);
                continue;
            }
            let Some(target) = node_mut(&mut tree, &path) else {
                continue;
            };
            match choice {
                0..=2 => {
                    let i = self.below(self.values.len());
                    *target = self.values[i].clone();
                }
                3 => *target = donor,
                _ => match target {
                    Value::Number(n) => {
                        let v = n.as_f64().unwrap_or(0.0) * scale;
                        *target =
                            serde_json::Number::from_f64(v).map_or(Value::Null, Value::Number);
                    }
                    Value::Array(items) if !items.is_empty() => {
                        let i = self.below(items.len());
                        let copy = items[i].clone();
                        items.insert(i, copy);
                    }
                    other => *other = Value::Null,
                },
            }
        }
        serde_json::to_vec_pretty(&tree).unwrap_or_default()
    }
}

/// One step into a JSON tree.
#[derive(Debug, Clone)]
enum Step {
    Key(String),
    Index(usize),
}

fn collect_paths(v: &Value, at: &mut Vec<Step>, out: &mut Vec<Vec<Step>>) {
    out.push(at.clone());
    match v {
        Value::Object(map) => {
            for (k, child) in map {
                at.push(Step::Key(k.clone()));
                collect_paths(child, at, out);
                at.pop();
            }
        }
        Value::Array(items) => {
            for (i, child) in items.iter().enumerate() {
                at.push(Step::Index(i));
                collect_paths(child, at, out);
                at.pop();
            }
        }
        _ => {}
    }
}

fn node<'a>(v: &'a Value, path: &[Step]) -> Option<&'a Value> {
    path.iter().try_fold(v, |v, step| match step {
        Step::Key(k) => v.get(k),
        Step::Index(i) => v.get(i),
    })
}

fn node_mut<'a>(v: &'a mut Value, path: &[Step]) -> Option<&'a mut Value> {
    path.iter().try_fold(v, |v, step| match step {
        Step::Key(k) => v.get_mut(k),
        Step::Index(i) => v.get_mut(i),
    })
}

fn remove(tree: &mut Value, path: &[Step]) {
    let Some((last, parent)) = path.split_last() else {
        return;
    };
    match (node_mut(tree, parent), last) {
        (Some(Value::Object(map)), Step::Key(k)) => {
            map.remove(k);
        }
        (Some(Value::Array(items)), Step::Index(i)) if *i < items.len() => {
            items.remove(*i);
        }
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_seed_gives_the_same_mutations() {
        let seed = br#"{"a": [1, 2, {"b": "c"}], "d": 0.5}"#.to_vec();
        let run = |s| {
            let mut m = Mutator::new(s);
            (0..50)
                .map(|_| (m.json(&seed), m.bytes(&seed, std::slice::from_ref(&seed))))
                .collect::<Vec<_>>()
        };
        assert_eq!(run(7), run(7));
        assert_ne!(run(7), run(8));
    }

    #[test]
    fn mutations_change_the_input() {
        let seed = br#"{"a": [1, 2, {"b": "c"}], "d": 0.5}"#.to_vec();
        let mut m = Mutator::new(1);
        let changed = (0..200).filter(|_| m.json(&seed) != seed).count();
        assert!(
            changed > 150,
            "{changed} of 200 JSON mutations changed the input"
        );
        let changed = (0..200)
            .filter(|_| m.bytes(&seed, std::slice::from_ref(&seed)) != seed)
            .count();
        assert!(
            changed > 150,
            "{changed} of 200 byte mutations changed the input"
        );
    }

    struct Fragile(Vec<Vec<u8>>);

    impl Target for Fragile {
        fn name(&self) -> &str {
            "fragile"
        }
        fn seeds(&self) -> &[Vec<u8>] {
            &self.0
        }
        fn syntax(&self) -> Syntax {
            Syntax::Binary
        }
        fn check(&self, input: &[u8]) -> Outcome {
            match input.first() {
                Some(b'{') => Outcome::Accepted,
                Some(0) => panic!("a zero byte"),
                Some(1) => Outcome::Broken("a one byte".into()),
                _ => Outcome::Refused,
            }
        }
    }

    #[test]
    fn a_campaign_counts_panics_and_broken_values() {
        let target = Fragile(vec![b"{}".to_vec(), vec![0], vec![1]]);
        let tally = run(&target, 3, 0);
        assert_eq!((tally.cases, tally.accepted, tally.refused), (3, 1, 0));
        assert_eq!(tally.failures.len(), 2);
        assert!(tally.failures[0].message.contains("a zero byte"));
        assert_eq!(tally.failures[1].message, "a one byte");
    }
}
