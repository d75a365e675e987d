//! Shapes from text: a JSON list of disks (`--shape-file`) and RSA3D's `Polydisk`
//! attribute string (`--polydisk`).

use super::{Disk, Shape, ShapeError, MAX_DISKS};
use crate::error::short_number;

/// The JSON form of one disk: exactly the keys r, x and y, so that a misspelt key is an
/// error rather than a silent default.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonDisk {
    x: f64,
    y: f64,
    r: f64,
}

/// The most `--shape-file` reads: a shape has at most [`MAX_DISKS`] disks, a few dozen bytes
/// each, so this leaves room for any layout and comments while a device or a huge file
/// (`--shape-file /dev/zero`) is refused at once instead of read into memory without end.
pub const MAX_SHAPE_FILE_BYTES: u64 = 16 << 20;

/// The text of the shape file `path`, at most [`MAX_SHAPE_FILE_BYTES`]; a file that cannot be
/// read, is larger or is not UTF-8 is bad input naming `--shape-file` and the file.
pub fn read_shape_file(path: &std::path::Path) -> crate::Result<String> {
    use std::io::Read as _;
    let refuse =
        |why: String| crate::Error::Input(format!("--shape-file {}: {why}", path.display()));
    let file = std::fs::File::open(path).map_err(|e| refuse(e.to_string()))?;
    let mut bytes = Vec::new();
    // one byte past the limit tells a file of exactly the limit from a larger one
    file.take(MAX_SHAPE_FILE_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| refuse(e.to_string()))?;
    if bytes.len() as u64 > MAX_SHAPE_FILE_BYTES {
        return Err(refuse(format!(
            "larger than {} MiB, the most a shape file may be (a shape has at most {MAX_DISKS} \
             disks)",
            MAX_SHAPE_FILE_BYTES >> 20
        )));
    }
    String::from_utf8(bytes).map_err(|_| refuse("not UTF-8 text".to_string()))
}

pub(super) fn from_json(text: &str, source: &str) -> Result<Shape, ShapeError> {
    let file_error = |line: usize, message: String| ShapeError::ShapeFile {
        file: source.to_string(),
        line,
        message,
    };
    let parsed: Vec<JsonDisk> = serde_json::from_str(text)
        .map_err(|error| file_error(error.line().max(1), json_message(&error)))?;
    if parsed.len() > MAX_DISKS {
        let lines = element_lines(text);
        let line = lines.get(MAX_DISKS).copied().unwrap_or(1);
        return Err(file_error(
            line,
            ShapeError::TooManyDisks {
                found: parsed.len(),
                max: MAX_DISKS,
            }
            .to_string(),
        ));
    }
    let disks: Vec<Disk> = parsed
        .iter()
        .map(|d| Disk {
            x: d.x,
            y: d.y,
            r: d.r,
        })
        .collect();
    Shape::new(disks).map_err(|error| {
        let line = match &error {
            ShapeError::BadRadius { disk, .. } | ShapeError::BadCoordinate { disk, .. } => {
                element_lines(text)
                    .get(disk.saturating_sub(1))
                    .copied()
                    .unwrap_or(1)
            }
            _ => 1,
        };
        file_error(line, message_of(&error))
    })
}

/// A shape error's message with its numbers short (error::short_number): a radius written out
/// in 300 digits is reported as 1e300, not in full.
fn message_of(error: &ShapeError) -> String {
    let numbers = match *error {
        ShapeError::BadRadius { value, .. } | ShapeError::BadCoordinate { value, .. } => {
            vec![value]
        }
        ShapeError::OutOfRange { radius, area } => vec![radius, area],
        _ => Vec::new(),
    };
    numbers.into_iter().fold(error.to_string(), |text, x| {
        text.replacen(&x.to_string(), &short_number(x), 1)
    })
}

/// A user's token, quoted for a message; a long one (a number written out in 300 digits) is
/// cut to its start and its length.
fn quoted(token: &str) -> String {
    let length = token.chars().count();
    if length <= 24 {
        return format!("\"{token}\"");
    }
    let start: String = token.chars().take(12).collect();
    format!("\"{start}...\" ({length} characters)")
}

/// serde_json's message without its " at line L column C" suffix (the line is reported
/// separately), with serde's "missing field `r`" said the way a JSON user would say it.
fn json_message(error: &serde_json::Error) -> String {
    let full = error.to_string();
    let suffix = format!(" at line {} column {}", error.line(), error.column());
    let message = full.strip_suffix(&suffix).unwrap_or(&full);
    if let Some(key) = message
        .strip_prefix("missing field `")
        .and_then(|rest| rest.strip_suffix('`'))
    {
        return format!("missing key \"{key}\"");
    }
    if let Some(rest) = message.strip_prefix("unknown field `") {
        if let Some((key, _)) = rest.split_once('`') {
            return format!(
                "unknown key \"{key}\" (a disk has exactly the keys \"r\", \"x\", \"y\")"
            );
        }
    }
    if message.starts_with("invalid type") && message.ends_with("expected a sequence") {
        return format!("{message} (a shape file is a JSON list of disks [{{\"r\":..,\"x\":..,\"y\":..}}, ...])");
    }
    message.to_string()
}

/// The line (from 1) on which each element of the top-level JSON array starts. Only called
/// on text that serde_json has accepted, so a simple scan of strings and nesting suffices.
fn element_lines(text: &str) -> Vec<usize> {
    let mut lines = Vec::new();
    let mut line = 1;
    let mut depth = 0usize;
    let mut in_string = false;
    let mut escaped = false;
    let mut expecting_element = false;
    for ch in text.chars() {
        if ch == '\n' {
            line += 1;
        }
        if in_string {
            if escaped {
                escaped = false;
            } else if ch == '\\' {
                escaped = true;
            } else if ch == '"' {
                in_string = false;
            }
            continue;
        }
        if ch.is_whitespace() {
            continue;
        }
        if depth == 1 && expecting_element && ch != ']' {
            lines.push(line);
            expecting_element = false;
        }
        match ch {
            '"' => in_string = true,
            '[' | '{' => {
                depth += 1;
                if depth == 1 {
                    expecting_element = true;
                }
            }
            ']' | '}' => depth = depth.saturating_sub(1),
            ',' if depth == 1 => expecting_element = true,
            _ => {}
        }
    }
    lines
}

pub(super) fn from_rsa3d(attributes: &str) -> Result<Shape, ShapeError> {
    let error = |message: String| ShapeError::Polydisk { message };
    let tokens: Vec<&str> = attributes.split_whitespace().collect();
    let usage = "the format is \"n xy|rt c1 c2 r ...\", e.g. \"2 xy -0.5 0 1 0.5 0 1\"";

    let Some(&count_token) = tokens.first() else {
        return Err(error(format!("empty attribute string; {usage}")));
    };
    let count: usize = match count_token.parse::<i64>() {
        Ok(n) if n <= 0 => {
            return Err(error(format!(
                "the number of disks must be at least 1 (got {n})"
            )))
        }
        Ok(n) => usize::try_from(n).unwrap_or(usize::MAX),
        Err(_) => {
            return Err(error(format!(
                "token 1 {}: expected the number of disks (a positive integer); {usage}",
                quoted(count_token)
            )))
        }
    };
    if count > MAX_DISKS {
        return Err(error(
            ShapeError::TooManyDisks {
                found: count,
                max: MAX_DISKS,
            }
            .to_string(),
        ));
    }

    let Some(&format) = tokens.get(1) else {
        return Err(error(format!(
            "missing the coordinate format (xy or rt) after '{count_token}'; {usage}"
        )));
    };
    let polar = match format {
        "xy" => false,
        "rt" => true,
        other => {
            return Err(error(format!(
                "token 2 {}: unknown coordinate format (expected xy or rt)",
                quoted(other)
            )))
        }
    };

    let numbers = &tokens[2..];
    let expected = 3 * count;
    if numbers.len() != expected && numbers.len() != expected + 1 {
        return Err(error(format!(
            "expected {expected} numbers after '{count_token} {format}' (3 per disk, \
             optionally followed by the area), found {}",
            numbers.len()
        )));
    }
    let mut values = Vec::with_capacity(numbers.len());
    for (index, token) in numbers.iter().enumerate() {
        let position = index + 3;
        match token.parse::<f64>() {
            Ok(value) if value.is_finite() => values.push(value),
            Ok(_) => {
                return Err(error(format!(
                    "token {position} {}: numbers must be finite",
                    quoted(token)
                )))
            }
            Err(_) => {
                return Err(error(format!(
                    "token {position} {} is not a number",
                    quoted(token)
                )))
            }
        }
    }

    // A trailing value is RSA3D's area (0 there means "estimate it"); polyrsa computes the
    // exact area, so it is ignored.
    let disks: Vec<Disk> = values
        .chunks_exact(3)
        .take(count)
        .filter_map(|v| match *v {
            [c1, c2, r] if polar => {
                let (sin, cos) = c2.sin_cos();
                Some(Disk {
                    x: c1 * cos,
                    y: c1 * sin,
                    r,
                })
            }
            [c1, c2, r] => Some(Disk { x: c1, y: c2, r }),
            _ => None,
        })
        .collect();
    Shape::new(disks).map_err(|e| error(message_of(&e)))
}
