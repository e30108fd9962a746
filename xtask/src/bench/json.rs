//! Just enough JSON for `cortex-m.json`: a writer for string → string → string → integer
//! maps and a parser to check what was written (the xtask has no dependencies).

use std::collections::BTreeMap;

/// A parsed JSON value (numbers kept as f64; strings without escapes beyond `\"`/`\\`).
#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Object(Vec<(String, Value)>),
    Number(f64),
    String(String),
    Other,
}

impl Value {
    pub fn get(&self, key: &str) -> Option<&Value> {
        match self {
            Value::Object(v) => v.iter().find(|(k, _)| k == key).map(|(_, x)| x),
            _ => None,
        }
    }
}

pub fn parse(text: &str) -> Result<Value, String> {
    let b = text.as_bytes();
    let mut i = 0;
    let v = value(b, &mut i)?;
    skip_ws(b, &mut i);
    if i != b.len() {
        return Err(format!("trailing data at byte {i}"));
    }
    Ok(v)
}

fn skip_ws(b: &[u8], i: &mut usize) {
    while b.get(*i).is_some_and(|c| c.is_ascii_whitespace()) {
        *i += 1;
    }
}

fn value(b: &[u8], i: &mut usize) -> Result<Value, String> {
    skip_ws(b, i);
    match b.get(*i) {
        Some(b'{') => {
            *i += 1;
            let mut out = Vec::new();
            skip_ws(b, i);
            if b.get(*i) == Some(&b'}') {
                *i += 1;
                return Ok(Value::Object(out));
            }
            loop {
                skip_ws(b, i);
                let k = match string(b, i)? {
                    Value::String(k) => k,
                    _ => return Err(format!("expected a key at byte {i}", i = *i)),
                };
                skip_ws(b, i);
                if b.get(*i) != Some(&b':') {
                    return Err(format!("expected `:` at byte {i}", i = *i));
                }
                *i += 1;
                let v = value(b, i)?;
                out.push((k, v));
                skip_ws(b, i);
                match b.get(*i) {
                    Some(b',') => *i += 1,
                    Some(b'}') => {
                        *i += 1;
                        return Ok(Value::Object(out));
                    }
                    _ => return Err(format!("expected `,` or `}}` at byte {i}", i = *i)),
                }
            }
        }
        Some(b'"') => string(b, i),
        Some(c) if c.is_ascii_digit() || *c == b'-' => {
            let start = *i;
            while b
                .get(*i)
                .is_some_and(|c| c.is_ascii_digit() || b".eE+-".contains(c))
            {
                *i += 1;
            }
            let s = std::str::from_utf8(&b[start..*i]).map_err(|e| e.to_string())?;
            s.parse()
                .map(Value::Number)
                .map_err(|_| format!("bad number `{s}`"))
        }
        Some(_) => {
            for lit in ["true", "false", "null"] {
                if b[*i..].starts_with(lit.as_bytes()) {
                    *i += lit.len();
                    return Ok(Value::Other);
                }
            }
            Err(format!("unexpected byte at {i}", i = *i))
        }
        None => Err("unexpected end".into()),
    }
}

fn string(b: &[u8], i: &mut usize) -> Result<Value, String> {
    if b.get(*i) != Some(&b'"') {
        return Err(format!("expected a string at byte {i}", i = *i));
    }
    *i += 1;
    let mut s = Vec::new();
    loop {
        match b.get(*i) {
            Some(b'"') => {
                *i += 1;
                return String::from_utf8(s).map(Value::String).map_err(|e| e.to_string());
            }
            Some(b'\\') => {
                s.push(*b.get(*i + 1).ok_or("unterminated string")?);
                *i += 2;
            }
            Some(c) => {
                s.push(*c);
                *i += 1;
            }
            None => return Err("unterminated string".into()),
        }
    }
}

/// One function's fields (`instructions`, `stack_bytes`).
pub type Fields = BTreeMap<&'static str, u64>;
/// Machine → functions in report order.
pub type Report = Vec<(String, Vec<(String, Fields)>)>;

/// `{"a": {"f": {"instructions": 1, "stack_bytes": 2}}}`, keys in the given order.
pub fn write_report(machines: &Report) -> String {
    let mut s = String::from("{\n");
    for (mi, (machine, functions)) in machines.iter().enumerate() {
        s.push_str(&format!("  \"{machine}\": {{\n"));
        for (fi, (function, fields)) in functions.iter().enumerate() {
            let inner: Vec<String> = fields.iter().map(|(k, v)| format!("\"{k}\": {v}")).collect();
            let comma = if fi + 1 < functions.len() { "," } else { "" };
            s.push_str(&format!("    \"{function}\": {{{}}}{comma}\n", inner.join(", ")));
        }
        let comma = if mi + 1 < machines.len() { "," } else { "" };
        s.push_str(&format!("  }}{comma}\n"));
    }
    s.push_str("}\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        let mut f = BTreeMap::new();
        f.insert("instructions", 12u64);
        f.insert("stack_bytes", 40u64);
        let text = write_report(&vec![("cortex-m4f".into(), vec![("emk_step".into(), f)])]);
        let v = parse(&text).unwrap();
        let n = v
            .get("cortex-m4f")
            .and_then(|m| m.get("emk_step"))
            .and_then(|e| e.get("instructions"));
        assert_eq!(n, Some(&Value::Number(12.0)));
        assert!(parse("{\"a\": }").is_err());
        assert!(parse("{\"a\": 1} x").is_err());
    }
}
