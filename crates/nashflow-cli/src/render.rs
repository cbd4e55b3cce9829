//! Errors rendered for people.

/// Renders an error for people: formula errors as miette diagnostics that underline the
/// offending span in the scenario text (each with file, line and column), others as text.
pub fn render_error(error: &anyhow::Error) -> String {
    use miette::{
        GraphicalReportHandler, GraphicalTheme, LabeledSpan, MietteDiagnostic, NamedSource,
    };
    let Some(nashflow::scenario::ScenarioError::Formula {
        origin,
        diagnostics,
    }) = error.downcast_ref::<nashflow::scenario::ScenarioError>()
    else {
        return format!("error: {error:#}");
    };
    let handler = GraphicalReportHandler::new_themed(GraphicalTheme::unicode_nocolor());
    let mut out = String::new();
    for d in diagnostics {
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
        out.push_str(&text);
    }
    out.trim_end().to_owned()
}
