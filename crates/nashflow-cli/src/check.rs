//! `nashflow check`: the assumption and gain report, as text or JSON.

use nashflow::check::{Report, Verdict};

/// The text form of a report.
pub fn render(name: &str, algorithm: &str, report: &Report) -> String {
    let mut out = format!("Check of {name} ({algorithm}-based law)\n");
    for item in &report.verdicts {
        let tag = match item.verdict {
            Verdict::Holds { .. } => "holds  ",
            Verdict::Fails { .. } => "FAILS  ",
            _ => "unknown",
        };
        let est = if item.estimated { " [estimated]" } else { "" };
        let margin = item
            .verdict
            .margin()
            .map_or(String::new(), |m| format!(" (margin {m:.4e})"));
        out.push_str(&format!(
            "  [{tag}] {}{margin}{est}\n            {}\n",
            item.id.title(),
            item.reason()
        ));
    }
    let unbalanced: Vec<String> = report
        .degrees
        .iter()
        .enumerate()
        .filter(|(_, d)| (d[0] - d[1]).abs() > 1e-12 * d[0].abs().max(d[1].abs()).max(1.0))
        .map(|(i, d)| format!("{} (in {}, out {})", i + 1, d[0], d[1]))
        .collect();
    if report.balanced {
        out.push_str("  weight-balanced digraph\n");
    } else {
        out.push_str(&format!(
            "  weight-unbalanced digraph (allowed by the paper): players {}\n",
            unbalanced.join(", ")
        ));
    }
    if let (Some(p), Some(m)) = (report.predicted_rate, report.measured_rate) {
        out.push_str(&format!(
            "  local rate: predicted {p:.6e}/s, measured in a run {m:.6e}/s ({:+.1} %)\n",
            100.0 * (m - p) / p
        ));
    }
    out
}
