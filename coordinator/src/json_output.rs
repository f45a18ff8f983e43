//! How commands print JSON: indented objects, with arrays of numbers, strings and booleans
//! kept on one line (cells, weight vectors), so output stays readable and diffable; and how
//! the reports' text forms write a value their JSON holds.

use serde::Serialize;
use serde_json::Value;
use std::fmt::Write;

/// `value` as indented JSON with scalar arrays on one line.
pub fn pretty(value: &Value) -> String {
    let mut out = String::new();
    write_value(&mut out, value, 0);
    out
}

/// `value` as its JSON report prints it, compact (a non-finite number is `null`): how the
/// text forms of the reports write a number, a vector or an object the JSON holds.
pub fn json_text<T: Serialize + ?Sized>(value: &T) -> String {
    serde_json::to_value(value).map_or_else(|_| "null".into(), |v| v.to_string())
}

/// `x` as the text forms read it from the JSON report: a non-finite number (`null` there) is
/// NaN.
pub fn finite_or_nan(x: f64) -> f64 {
    if x.is_finite() { x } else { f64::NAN }
}

fn is_scalar(v: &Value) -> bool {
    !matches!(v, Value::Array(_) | Value::Object(_))
}

fn indent(out: &mut String, level: usize) {
    for _ in 0..level {
        out.push_str("  ");
    }
}

fn write_value(out: &mut String, value: &Value, level: usize) {
    match value {
        Value::Object(map) if !map.is_empty() => {
            out.push_str("{\n");
            for (i, (k, v)) in map.iter().enumerate() {
                indent(out, level + 1);
                let _ = write!(out, "{}: ", Value::String(k.clone()));
                write_value(out, v, level + 1);
                out.push_str(if i + 1 < map.len() { ",\n" } else { "\n" });
            }
            indent(out, level);
            out.push('}');
        }
        Value::Array(items) if !items.is_empty() && !items.iter().all(is_scalar) => {
            out.push_str("[\n");
            for (i, v) in items.iter().enumerate() {
                indent(out, level + 1);
                write_value(out, v, level + 1);
                out.push_str(if i + 1 < items.len() { ",\n" } else { "\n" });
            }
            indent(out, level);
            out.push(']');
        }
        Value::Array(items) => {
            out.push('[');
            for (i, v) in items.iter().enumerate() {
                if i > 0 {
                    out.push_str(", ");
                }
                let _ = write!(out, "{v}");
            }
            out.push(']');
        }
        other => {
            let _ = write!(out, "{other}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn output_parses_back_to_the_same_value() {
        let v = json!({"a": [1, 2, 3], "b": {"c": [], "d": [{"e": 1.5}]}, "f": "x\"y", "g": {}});
        let text = pretty(&v);
        assert!(text.contains("\"a\": [1, 2, 3]"));
        let back: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(back, v);
    }
}
