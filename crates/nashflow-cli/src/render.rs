//! Errors rendered for people.

use nashflow::scenario::spec::Source;
use nashflow::scenario::{Diagnostic, ScenarioError};

/// Renders an error for people: formula errors as miette diagnostics that underline the
/// offending span in the scenario text (each with file, line and column), others as text;
/// several scenario errors one after the other.
pub fn render_error(error: &anyhow::Error) -> String {
    match error.downcast_ref::<ScenarioError>() {
        Some(e @ (ScenarioError::Formula { .. } | ScenarioError::Several(_))) => scenario(e),
        _ => format!("error: {error:#}"),
    }
}

fn scenario(error: &ScenarioError) -> String {
    match error {
        ScenarioError::Formula {
            origin,
            diagnostics,
        } => diagnostics
            .iter()
            .map(|d| formula(origin, d))
            .collect::<String>()
            .trim_end()
            .to_owned(),
        ScenarioError::Several(list) => list.iter().map(scenario).collect::<Vec<_>>().join("\n"),
        other => format!("error: {:#}", anyhow::Error::new(other.clone())),
    }
}

fn formula(origin: &Source, d: &Diagnostic) -> String {
    use miette::{
        GraphicalReportHandler, GraphicalTheme, LabeledSpan, MietteDiagnostic, NamedSource,
    };
    let handler = GraphicalReportHandler::new_themed(GraphicalTheme::unicode_nocolor());
    let (line, col) = nashflow::scenario::line_column(&origin.text, d.span.start);
    let diag = MietteDiagnostic::new(format!(
        "{}:{line}:{col}: `{}`: {}",
        origin.name, d.key, d.message
    ))
    .with_label(LabeledSpan::at(d.span.clone(), d.message.clone()));
    let report = miette::Report::new(diag).with_source_code(NamedSource::new(
        origin.name.clone(),
        origin.text.to_string(),
    ));
    let mut text = String::new();
    if handler.render_report(&mut text, report.as_ref()).is_err() {
        text = format!(
            "error: {}:{line}:{col}: `{}`: {}",
            origin.name, d.key, d.message
        );
    }
    text
}
