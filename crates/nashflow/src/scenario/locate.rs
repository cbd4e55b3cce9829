//! Where an error is in a scenario's text: the line of a dotted key (`algorithm.eps`,
//! `initial.x[3]`, entries 1-based as in messages), and the dotted key at a place (the
//! deepest key whose name or value holds it). Used to give an error a line and a key when
//! its message has only one of them.

use super::ScenarioError;
use toml::Spanned;
use toml::de::{DeTable, DeValue};

/// Where a [`ScenarioError`] points: its dotted key and 1-based line, when known.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Location {
    /// The dotted key, e.g. `game.cost.c[1]`.
    pub key: Option<String>,
    /// The 1-based line in the scenario text.
    pub line: Option<usize>,
}

impl ScenarioError {
    /// The key and line of the (first) error, looking `text` (the scenario text it was found
    /// in) up for what the error does not say itself: the line of a key, the key at a line.
    pub fn location(&self, text: Option<&str>) -> Location {
        match self {
            ScenarioError::Io { .. } => Location::default(),
            ScenarioError::Parse { message, .. } => {
                let at = parse_position(message);
                let key = match (text, at) {
                    (Some(text), Some((line, column))) => key_at(text, line, column),
                    _ => None,
                };
                Location {
                    key,
                    line: at.map(|(line, _)| line),
                }
            }
            ScenarioError::Invalid { key, .. } => Location {
                line: text.and_then(|t| key_line(t, key)),
                key: Some(key.clone()),
            },
            ScenarioError::Several(list) => list
                .first()
                .map_or_else(Location::default, |e| e.location(text)),
            ScenarioError::Formula {
                origin,
                diagnostics,
            } => diagnostics
                .first()
                .map_or_else(Location::default, |d| Location {
                    key: Some(d.key.clone()),
                    line: Some(super::line_column(&origin.text, d.span.start).0),
                }),
            ScenarioError::Override { argument, .. } => Location {
                key: argument.split_once('=').map(|(k, _)| k.trim().to_owned()),
                line: None,
            },
        }
    }
}

/// `(line, column)` of toml's "… at line L, column C".
fn parse_position(message: &str) -> Option<(usize, usize)> {
    let rest = &message[message.find("at line ")? + "at line ".len()..];
    let (line, rest) = rest.split_once(", column ")?;
    let column: String = rest.chars().take_while(char::is_ascii_digit).collect();
    Some((line.trim().parse().ok()?, column.parse().ok()?))
}

/// The 1-based line of `key` in `text`, or of its longest prefix that is there.
pub fn key_line(text: &str, key: &str) -> Option<usize> {
    let doc = DeTable::parse(text).ok()?;
    let mut found = None;
    let mut table = Some(doc.get_ref());
    for part in key.split('.') {
        let (name, indices) = split_indices(part)?;
        let (k, v) = table?.get_key_value(name)?;
        found = Some(k.span().start);
        let mut v = v;
        for i in indices {
            let DeValue::Array(items) = v.get_ref() else {
                break;
            };
            let Some(item) = i.checked_sub(1).and_then(|i| items.get(i)) else {
                break;
            };
            found = Some(item.span().start);
            v = item;
        }
        table = match v.get_ref() {
            DeValue::Table(t) => Some(t),
            _ => None,
        };
    }
    found.map(|offset| super::line_column(text, offset).0)
}

/// `"x[3][1]"` → `("x", [3, 1])`.
fn split_indices(part: &str) -> Option<(&str, Vec<usize>)> {
    let (name, rest) = part.split_once('[').map_or((part, ""), |(n, r)| (n, r));
    let indices = if rest.is_empty() {
        Vec::new()
    } else {
        rest.trim_end_matches(']')
            .split("][")
            .map(|i| i.parse().ok())
            .collect::<Option<Vec<usize>>>()?
    };
    Some((name, indices))
}

/// The dotted key at 1-based `line`, `column` of `text`: the deepest key whose name or value
/// spans that place.
pub fn key_at(text: &str, line: usize, column: usize) -> Option<String> {
    let offset = offset_of(text, line, column)?;
    let doc = DeTable::parse(text).ok()?;
    let mut path = String::new();
    descend_table(doc.get_ref(), offset, &mut path);
    (!path.is_empty()).then_some(path)
}

fn descend_table(table: &DeTable<'_>, offset: usize, path: &mut String) {
    for (k, v) in table {
        if k.span().contains(&offset) || v.span().contains(&offset) {
            if !path.is_empty() {
                path.push('.');
            }
            path.push_str(k.get_ref());
            descend_value(v, offset, path);
            return;
        }
    }
    // a header's table spans nothing: look inside every table for the place
    for (k, v) in table {
        if let DeValue::Table(inner) = v.get_ref() {
            let mut deeper = String::new();
            descend_table(inner, offset, &mut deeper);
            if !deeper.is_empty() {
                if !path.is_empty() {
                    path.push('.');
                }
                path.push_str(k.get_ref());
                path.push('.');
                path.push_str(&deeper);
                return;
            }
        }
    }
}

fn descend_value(value: &Spanned<DeValue<'_>>, offset: usize, path: &mut String) {
    match value.get_ref() {
        DeValue::Table(t) => descend_table(t, offset, path),
        DeValue::Array(items) => {
            if let Some((i, item)) = items
                .iter()
                .enumerate()
                .find(|(_, item)| item.span().contains(&offset))
            {
                path.push_str(&format!("[{}]", i + 1));
                descend_value(item, offset, path);
            }
        }
        _ => {}
    }
}

/// The byte offset of 1-based `line`, `column` (in characters) of `text`.
fn offset_of(text: &str, line: usize, column: usize) -> Option<usize> {
    let start: usize = text
        .split_inclusive('\n')
        .take(line.checked_sub(1)?)
        .map(str::len)
        .sum();
    let rest = text.get(start..)?;
    let within = rest
        .char_indices()
        .nth(column.checked_sub(1)?)
        .map_or(rest.len(), |(i, _)| i);
    Some(start + within)
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "[scenario]\nname = \"a\"\n\n[algorithm]\neps = 2\nalpha1 = \"big\"\n\n[initial]\nx = [[1.0], [2.0], [3.0]]\n";

    #[test]
    fn keys_have_lines() {
        assert_eq!(key_line(TEXT, "algorithm.eps"), Some(5));
        assert_eq!(key_line(TEXT, "initial.x[2]"), Some(9));
        assert_eq!(key_line(TEXT, "algorithm.beta"), None);
        assert_eq!(key_line(TEXT, "scenario"), Some(1));
    }

    #[test]
    fn places_have_keys() {
        assert_eq!(key_at(TEXT, 6, 10).as_deref(), Some("algorithm.alpha1"));
        assert_eq!(key_at(TEXT, 9, 13).as_deref(), Some("initial.x[2]"));
        assert_eq!(key_at(TEXT, 3, 1), None);
    }

    #[test]
    fn errors_locate_themselves() {
        let e = crate::Problem::from_toml(TEXT).unwrap_err();
        let at = e.location(Some(TEXT));
        assert_eq!(at.line, Some(6), "{e}");
        assert_eq!(at.key.as_deref(), Some("algorithm.alpha1"), "{e}");
    }
}
