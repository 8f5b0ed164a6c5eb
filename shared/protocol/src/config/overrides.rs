//! `--set section.key=value`: edit the parsed TOML table before it becomes a typed `Config`, so the
//! override goes through exactly the same deserialisation and validation as the file itself.

use super::ConfigError;

/// Apply one `section.key=value` assignment to a TOML table. The value is read as a TOML value
/// (`2.0`, `true`, `[0.28, 0.44]`, `"cuda"`); a bare word that is not valid TOML is taken as a string,
/// so `--set model.variant=ID-SP` works without shell quoting.
pub fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), ConfigError> {
    let fail = |reason: &str| ConfigError::Override { assignment: assignment.to_string(), reason: reason.to_string() };
    let (path, raw) = assignment.split_once('=').ok_or_else(|| fail("expected section.key=value"))?;
    let path = path.trim();
    let keys: Vec<&str> = path.split('.').collect();
    if keys.iter().any(|k| k.is_empty()) {
        return Err(fail("the key must be a dotted path such as policy.beta"));
    }
    let value = parse_value(raw.trim());

    let (last, parents) = keys.split_last().expect("split gives at least one key");
    let mut node = table;
    for key in parents {
        let entry = node.entry(key.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()));
        node = entry.as_table_mut().ok_or_else(|| fail(&format!("`{key}` is a value, not a section")))?;
    }
    if node.get(*last).is_some_and(toml::Value::is_table) {
        return Err(fail(&format!("`{path}` is a section; set one of its keys instead")));
    }
    node.insert(last.to_string(), value);
    Ok(())
}

fn parse_value(raw: &str) -> toml::Value {
    match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").expect("the key we just wrote"),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}
