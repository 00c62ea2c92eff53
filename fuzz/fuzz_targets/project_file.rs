//! Any text as a project file (`.relight.json`, also the autosave's body):
//! parse, and what parses must round-trip and stay in range.
#![no_main]

use libfuzzer_sys::fuzz_target;
use relight::project::Project;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(p) = Project::parse(text) {
        assert!(p.edit.placement.scale > 0.0);
        let again = serde_json::to_string(&p).expect("a parsed project serialises");
        Project::parse(&again).expect("a written project parses");
    }
});
