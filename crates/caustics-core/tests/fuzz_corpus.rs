//! The cargo-fuzz targets' corpora (`fuzz/corpus/`, grown by the libFuzzer runs of
//! `fuzz/fuzz_targets/` on nightly and committed) replayed on the stable toolchain, as CI
//! runs them: every input of `scene_parse` through the scene parser and every input of
//! `gltf_load` through the glTF loader, each also with seeded byte mutations (flips,
//! truncations, spliced runs); no input may panic. The glTF loader turns a panic of the
//! glTF reader into an error, so an error saying the reader failed fails here too: the
//! fuzzed inputs must be refused by our checks, not by a caught panic.
//! `CAUSTICS_FUZZ_ITERATIONS` sets the mutations per input (default 16, under a second).

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};

use caustics_core::rng::Pcg32;
use caustics_core::scene;

fn corpus(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz/corpus")
        .join(target);
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("the corpus {} cannot be read: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    // A fuzzer running beside the test may remove inputs as it minimises: skip those.
    files
        .into_iter()
        .filter_map(|p| std::fs::read(&p).ok().map(|bytes| (p, bytes)))
        .collect()
}

fn iterations() -> usize {
    std::env::var("CAUSTICS_FUZZ_ITERATIONS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(16)
}

/// One byte-level mutation of `input`, spliced from `other` at times.
fn mutate(input: &[u8], other: &[u8], rng: &mut Pcg32) -> Vec<u8> {
    let pick = |rng: &mut Pcg32, n: usize| (rng.next_u32() as usize) % n.max(1);
    let mut bytes = input.to_vec();
    match pick(rng, 4) {
        0 if !bytes.is_empty() => {
            let i = pick(rng, bytes.len());
            bytes[i] ^= 1 << pick(rng, 8);
        }
        1 => bytes.truncate(pick(rng, bytes.len() + 1)),
        2 if !other.is_empty() => {
            let (a, n) = (pick(rng, other.len()), 1 + pick(rng, 64));
            let run = &other[a..(a + n).min(other.len())];
            let at = pick(rng, bytes.len() + 1);
            bytes.splice(at..at, run.iter().copied());
        }
        _ if bytes.len() > 1 => {
            let (a, b) = (pick(rng, bytes.len()), pick(rng, bytes.len()));
            bytes.swap(a, b);
        }
        _ => {}
    }
    bytes
}

/// Runs `check` over every corpus input and its mutations; returns how many ran.
fn replay(target: &str, seed: u64, check: impl Fn(&[u8]) -> Result<(), String>) -> usize {
    let inputs = corpus(target);
    assert!(
        inputs.len() >= 20,
        "the {target} corpus holds {} inputs: run its fuzz target (README, Fuzzing)",
        inputs.len()
    );
    let mut rng = Pcg32::new(seed, 11);
    let mut ran = 0;
    for (k, (path, bytes)) in inputs.iter().enumerate() {
        let other = &inputs[(k + 1) % inputs.len()].1;
        let mut input = bytes.clone();
        for i in 0..=iterations() {
            if i > 0 {
                input = mutate(&input, other, &mut rng);
            }
            match catch_unwind(AssertUnwindSafe(|| check(&input))) {
                Ok(Ok(())) => {}
                Ok(Err(why)) => panic!("{} (mutation {i}): {why}", path.display()),
                Err(_) => panic!(
                    "{target} panicked on {} (mutation {i}): {:?}",
                    path.display(),
                    String::from_utf8_lossy(&input)
                ),
            }
            ran += 1;
        }
    }
    ran
}

#[test]
fn the_scene_parsers_corpus_and_its_mutations_do_not_panic() {
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/scenes");
    let ran = replay("scene_parse", 0x5ce2e, |bytes| {
        if let Ok(text) = std::str::from_utf8(bytes)
            && let Err(e) = scene::parse(text, &base, "fuzz.toml")
        {
            assert!(!e.to_string().is_empty());
        }
        Ok(())
    });
    eprintln!("{ran} scene inputs, no panic");
}

#[test]
fn the_gltf_loaders_corpus_and_its_mutations_do_not_panic() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/scenes/assets/tools/fuzz.glb");
    let counts = std::cell::Cell::new((0usize, 0usize));
    let ran = replay("gltf_load", 0x91f, |bytes| {
        let (l, r) = counts.get();
        match scene::load_gltf_content_from_bytes(&path, bytes) {
            Ok(_) => counts.set((l + 1, r)),
            Err(e) => {
                let message = e.to_string();
                if message.contains("the glTF reader failed") {
                    return Err(format!("the glTF reader panicked, caught: {message}"));
                }
                counts.set((l, r + 1));
            }
        }
        Ok(())
    });
    let (loaded, refused) = counts.get();
    eprintln!("{ran} glTF inputs: {loaded} loaded, {refused} refused, no panic");
    assert!(
        loaded > 0 && refused > 0,
        "the corpus reaches both outcomes"
    );
}
