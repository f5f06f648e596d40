//! A bounded fuzz of the scene parser on the stable toolchain, as CI runs it: every scene
//! file under tests/scenes (good and bad) and the built-in scene is the corpus; seeded
//! mutations of each (byte flips, truncations, line drops and duplications, numbers swapped
//! for extreme, negative, non-finite or non-numeric values, tables and keys spliced from
//! other files) are parsed, and no input may panic: each is a scene or a `SceneError`.
//! `CAUSTICS_FUZZ_ITERATIONS` sets the mutations per corpus file (default 2000, about a
//! second); inputs that name files (meshes, glTF) resolve against tests/scenes, so the
//! loaders behind them are reached too. A panic prints the input that caused it.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

use caustics_core::rng::Pcg32;
use caustics_core::scene;

fn scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/scenes")
}

fn corpus() -> Vec<String> {
    let mut texts = vec![include_str!("../src/scene/default.toml").to_string()];
    for dir in [scenes_dir(), scenes_dir().join("bad")] {
        let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "toml"))
            .collect();
        files.sort();
        for f in files {
            texts.push(std::fs::read_to_string(&f).unwrap());
        }
    }
    texts
}

/// Values a number in a scene file is swapped for.
const EXTREMES: &[&str] = &[
    "0",
    "-1",
    "1e39",
    "-1e39",
    "nan",
    "inf",
    "-inf",
    "4294967295",
    "4294967296",
    "18446744073709551615",
    "1e-45",
    "\"x\"",
    "[]",
    "[1, 2]",
    "true",
    "{}",
    "0.0",
    "1e308",
];

/// One mutation of `text`, chosen by `rng`, using `other` for splices.
fn mutate(text: &str, other: &str, rng: &mut Pcg32) -> String {
    let pick = |rng: &mut Pcg32, n: usize| (rng.next_u32() as usize) % n.max(1);
    match pick(rng, 7) {
        // Flip a byte (kept valid UTF-8 by flipping within ASCII).
        0 => {
            let mut bytes = text.as_bytes().to_vec();
            if !bytes.is_empty() {
                let i = pick(rng, bytes.len());
                bytes[i] = (bytes[i] ^ (1 << pick(rng, 7))) & 0x7f;
            }
            String::from_utf8_lossy(&bytes).into_owned()
        }
        // Truncate.
        1 => {
            let mut cut = pick(rng, text.len() + 1);
            while !text.is_char_boundary(cut) {
                cut -= 1;
            }
            text[..cut].to_string()
        }
        // Drop or duplicate a line.
        2 | 3 => {
            let mut lines: Vec<&str> = text.lines().collect();
            if !lines.is_empty() {
                let i = pick(rng, lines.len());
                if pick(rng, 2) == 0 {
                    lines.remove(i);
                } else {
                    lines.insert(i, lines[i]);
                }
            }
            lines.join("\n")
        }
        // Swap a number for an extreme value.
        4 | 5 => {
            let spans: Vec<(usize, usize)> = number_spans(text);
            if spans.is_empty() {
                return text.to_string();
            }
            let (a, b) = spans[pick(rng, spans.len())];
            format!(
                "{}{}{}",
                &text[..a],
                EXTREMES[pick(rng, EXTREMES.len())],
                &text[b..]
            )
        }
        // Splice a line of another file in.
        _ => {
            let theirs: Vec<&str> = other.lines().collect();
            let mut lines: Vec<&str> = text.lines().collect();
            if !theirs.is_empty() {
                let line = theirs[pick(rng, theirs.len())];
                let at = pick(rng, lines.len() + 1);
                lines.insert(at, line);
            }
            lines.join("\n")
        }
    }
}

/// Byte ranges of the numbers in `text` (a digit run with its sign, point and exponent).
fn number_spans(text: &str) -> Vec<(usize, usize)> {
    let b = text.as_bytes();
    let mut spans = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if b[i].is_ascii_digit() {
            let mut start = i;
            if start > 0 && b[start - 1] == b'-' {
                start -= 1;
            }
            while i < b.len() && (b[i].is_ascii_digit() || b".eE+-".contains(&b[i])) {
                i += 1;
            }
            spans.push((start, i));
        } else {
            i += 1;
        }
    }
    spans
}

#[test]
fn no_mutated_scene_file_panics_the_parser() {
    let iterations: usize = std::env::var("CAUSTICS_FUZZ_ITERATIONS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2000);
    let corpus = corpus();
    assert!(corpus.len() >= 10, "{} corpus files", corpus.len());
    let base = scenes_dir();
    let mut rng = Pcg32::new(0x5eed, 7);
    let (mut scenes, mut errors) = (0usize, 0usize);
    for (k, text) in corpus.iter().enumerate() {
        let mut input = text.clone();
        for i in 0..iterations {
            // Mostly fresh mutations of the file, sometimes of the last mutant (deeper).
            if i % 4 == 0 {
                input = text.clone();
            }
            let other = &corpus[(k + 1 + i) % corpus.len()];
            input = mutate(&input, other, &mut rng);
            let parsed = catch_unwind(AssertUnwindSafe(|| {
                scene::parse(&input, &base, "fuzz.toml").map(|_| ())
            }));
            match parsed {
                Ok(Ok(())) => scenes += 1,
                Ok(Err(e)) => {
                    assert!(!e.to_string().is_empty());
                    errors += 1;
                }
                Err(_) => panic!("the parser panicked on this input:\n{input}"),
            }
        }
    }
    eprintln!(
        "{} inputs from {} corpus files: {scenes} scenes, {errors} errors, no panic",
        scenes + errors,
        corpus.len()
    );
    assert!(
        scenes > 0 && errors > 0,
        "the mutations reach both outcomes"
    );
}
