//! Replays the committed fuzz corpus (`fuzz/corpus/<target>/`: seeds and every input a fuzz run
//! kept) through each target's check; a failing input is a regression.

use std::path::Path;

#[test]
fn every_corpus_input_passes_its_check() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../corpus");
    for (name, check) in leg_fuzz_checks::TARGETS {
        let dir = root.join(name);
        let mut inputs: Vec<_> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .map(|e| e.expect("corpus entry").path())
            .collect();
        inputs.sort();
        assert!(!inputs.is_empty(), "{name}: the corpus is empty");
        for input in &inputs {
            let bytes = std::fs::read(input).expect("corpus file");
            let outcome = std::panic::catch_unwind(|| check(&bytes));
            assert!(
                outcome.is_ok(),
                "{name}: {} fails its check",
                input.display()
            );
        }
        println!("{name}: {} corpus inputs pass", inputs.len());
    }
}
