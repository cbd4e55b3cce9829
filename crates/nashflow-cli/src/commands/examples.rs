//! The shipped scenarios, embedded in the binary so `nashflow examples` works anywhere.

use crate::exit::Failure;
use crate::say::sayln;

/// (file name, contents) of every shipped scenario.
pub const EXAMPLES: &[(&str, &str)] = &[
    (
        "formula-quartic-n3.toml",
        include_str!("../../../../scenarios/formula-quartic-n3.toml"),
    ),
    (
        "paper-example1-state.toml",
        include_str!("../../../../scenarios/paper-example1-state.toml"),
    ),
    (
        "paper-example1-output.toml",
        include_str!("../../../../scenarios/paper-example1-output.toml"),
    ),
    (
        "paper-example2-state.toml",
        include_str!("../../../../scenarios/paper-example2-state.toml"),
    ),
    (
        "paper-example2-output.toml",
        include_str!("../../../../scenarios/paper-example2-output.toml"),
    ),
    (
        "ring-10-state.toml",
        include_str!("../../../../scenarios/ring-10-state.toml"),
    ),
];

/// The `description` of a scenario text, if it has one.
fn description(text: &str) -> String {
    toml::from_str::<toml::Table>(text)
        .ok()
        .and_then(|t| {
            t.get("scenario")?
                .get("description")?
                .as_str()
                .map(str::to_owned)
        })
        .unwrap_or_default()
}

/// Prints one line per shipped scenario.
pub fn print() -> Result<(), Failure> {
    sayln!("Shipped scenarios (in scenarios/ of the nashflow repository):")?;
    for (file, text) in EXAMPLES {
        sayln!("  scenarios/{file:<32} {}", description(text))?;
    }
    sayln!("Run one with: nashflow run scenarios/<file>")
}
