//! The document tree of an intrinsics file, with the line each node starts on: a hand parser for the
//! YAML subset OpenCV, ROS and Manus write (block maps, block and flow sequences that may span lines,
//! OpenCV's `%YAML:1.0` header and `!!` tags) and for the flat XML of OpenCV FileStorage.

/// A parsed document: the shape shared by the YAML and XML readers.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum Node {
    Scalar(String, usize),
    Seq(Vec<Node>, usize),
    Map(Vec<(String, Node)>, usize),
}

impl Node {
    pub(super) fn line(&self) -> usize {
        match self {
            Node::Scalar(_, l) | Node::Seq(_, l) | Node::Map(_, l) => *l,
        }
    }

    pub(super) fn get(&self, key: &str) -> Option<&Node> {
        match self {
            Node::Map(entries, _) => entries.iter().find(|(k, _)| k == key).map(|(_, v)| v),
            _ => None,
        }
    }

    /// All numbers of a node: a scalar (possibly several whitespace-separated numbers, as in XML),
    /// a sequence (nested sequences flattened) or an OpenCV/ROS matrix map (its `data`).
    pub(super) fn numbers(&self, key: &str) -> Result<Vec<f64>, String> {
        match self {
            Node::Scalar(s, line) => s
                .split(|c: char| c.is_whitespace() || c == ',')
                .filter(|t| !t.is_empty())
                .map(|t| {
                    t.parse::<f64>()
                        .map_err(|_| format!("line {line}: key `{key}`: `{t}` is not a number"))
                })
                .collect(),
            Node::Seq(items, _) => {
                let mut out = Vec::new();
                for item in items {
                    out.extend(item.numbers(key)?);
                }
                Ok(out)
            }
            Node::Map(_, line) => {
                let data = self
                    .get("data")
                    .ok_or_else(|| format!("line {line}: key `{key}`: matrix without `data`"))?;
                let values = data.numbers(key)?;
                if let (Some(rows), Some(cols)) = (self.get("rows"), self.get("cols")) {
                    let (r, c) = (rows.numbers(key)?, cols.numbers(key)?);
                    let expected =
                        r.first().copied().unwrap_or(0.0) * c.first().copied().unwrap_or(0.0);
                    if (expected - values.len() as f64).abs() > 0.5 {
                        return Err(format!(
                            "line {}: key `{key}`: rows×cols = {expected} but data has {} values",
                            data.line(),
                            values.len()
                        ));
                    }
                }
                Ok(values)
            }
        }
    }

    pub(super) fn text(&self) -> Option<&str> {
        match self {
            Node::Scalar(s, _) => Some(s.as_str()),
            _ => None,
        }
    }
}

struct Line {
    indent: usize,
    text: String,
    number: usize,
}

/// Lines without comments, directives and document markers; flow sequences joined onto one line.
fn yaml_lines(text: &str) -> Result<Vec<Line>, String> {
    let mut out: Vec<Line> = Vec::new();
    let mut open_brackets = 0_i32;
    for (i, raw) in text.lines().enumerate() {
        let number = i + 1;
        let without_comment = strip_comment(raw);
        let trimmed = without_comment.trim_end();
        if open_brackets > 0 {
            if let Some(last) = out.last_mut() {
                last.text.push(' ');
                last.text.push_str(trimmed.trim_start());
            }
        } else {
            let content = trimmed.trim_start();
            if content.is_empty()
                || content.starts_with('%')
                || content == "---"
                || content == "..."
            {
                continue;
            }
            if raw.starts_with('\t') {
                return Err(format!(
                    "line {number}: tabs are not allowed for indentation"
                ));
            }
            out.push(Line {
                indent: trimmed.len() - content.len(),
                text: content.to_string(),
                number,
            });
        }
        for c in trimmed.chars() {
            match c {
                '[' | '{' => open_brackets += 1,
                ']' | '}' => open_brackets -= 1,
                _ => {}
            }
            if open_brackets > MAX_NESTING as i32 {
                return Err(format!(
                    "line {number}: brackets nested deeper than any intrinsics file (at most {MAX_NESTING})"
                ));
            }
        }
        if open_brackets < 0 {
            return Err(format!("line {number}: unbalanced `]`"));
        }
        if open_brackets > MAX_NESTING as i32
            || trimmed.len() - trimmed.trim_start().len() > MAX_INDENT
        {
            return Err(format!(
                "line {number}: nested deeper than any intrinsics file (at most {MAX_NESTING} brackets, {MAX_INDENT} columns of indentation)"
            ));
        }
    }
    if open_brackets > 0 {
        return Err("unterminated `[` at the end of the file".into());
    }
    Ok(out)
}

/// Deepest nesting of brackets or XML elements read: an intrinsics file needs three or four.
const MAX_NESTING: usize = 32;
/// Widest indentation read, columns.
const MAX_INDENT: usize = 256;

fn strip_comment(line: &str) -> &str {
    let mut in_quote = None;
    let mut prev_space = true;
    for (i, c) in line.char_indices() {
        match (c, in_quote) {
            ('"' | '\'', None) => in_quote = Some(c),
            (q, Some(open)) if q == open => in_quote = None,
            ('#', None) if prev_space => return &line[..i],
            _ => {}
        }
        prev_space = c.is_whitespace();
    }
    line
}

pub(super) fn parse_yaml(text: &str) -> Result<Node, String> {
    let lines = yaml_lines(text)?;
    let mut pos = 0;
    let root = if lines.is_empty() {
        Node::Map(Vec::new(), 1)
    } else {
        parse_block(&lines, &mut pos, lines[0].indent)?
    };
    if let Some(extra) = lines.get(pos) {
        return Err(format!(
            "line {}: unexpected content `{}`",
            extra.number, extra.text
        ));
    }
    Ok(root)
}

fn parse_block(lines: &[Line], pos: &mut usize, indent: usize) -> Result<Node, String> {
    let first_line = lines.get(*pos).map_or(0, |l| l.number);
    if lines.get(*pos).is_some_and(|l| is_seq_item(&l.text)) {
        let mut items = Vec::new();
        while let Some(line) = lines
            .get(*pos)
            .filter(|l| l.indent == indent && is_seq_item(&l.text))
        {
            let rest = line.text[1..].trim_start().to_string();
            let number = line.number;
            *pos += 1;
            if rest.is_empty() {
                let child_indent = lines.get(*pos).map_or(indent + 1, |l| l.indent);
                if child_indent <= indent {
                    return Err(format!("line {number}: empty sequence item"));
                }
                items.push(parse_block(lines, pos, child_indent)?);
            } else {
                items.push(parse_inline(&rest, number)?);
            }
        }
        return Ok(Node::Seq(items, first_line));
    }
    let mut entries = Vec::new();
    while let Some(line) = lines.get(*pos) {
        if line.indent < indent || (line.indent == indent && is_seq_item(&line.text)) {
            break;
        }
        if line.indent > indent {
            return Err(format!("line {}: unexpected indentation", line.number));
        }
        let (key, value) = split_key(&line.text)
            .ok_or_else(|| format!("line {}: expected `key: value`", line.number))?;
        let number = line.number;
        *pos += 1;
        let value = strip_tag(value);
        let node = if value.is_empty() {
            match lines.get(*pos) {
                Some(next) if next.indent > indent => parse_block(lines, pos, next.indent)?,
                Some(next) if next.indent == indent && is_seq_item(&next.text) => {
                    parse_block(lines, pos, indent)?
                }
                _ => Node::Scalar(String::new(), number),
            }
        } else {
            parse_inline(value, number)?
        };
        entries.push((key.to_string(), node));
    }
    Ok(Node::Map(entries, first_line))
}

fn is_seq_item(text: &str) -> bool {
    text == "-" || text.starts_with("- ")
}

fn split_key(text: &str) -> Option<(&str, &str)> {
    let (key, rest) = if let Some(quoted) = text.strip_prefix('"') {
        let end = quoted.find('"')?;
        (&quoted[..end], quoted[end + 1..].strip_prefix(':')?)
    } else {
        let i = text
            .find(": ")
            .or_else(|| text.ends_with(':').then(|| text.len() - 1))?;
        (text[..i].trim_end(), &text[i + 1..])
    };
    Some((key, rest.trim()))
}

/// Drops a leading `!!opencv-matrix` (or any `!tag`).
fn strip_tag(value: &str) -> &str {
    if value.starts_with('!') {
        value
            .find(char::is_whitespace)
            .map_or("", |i| value[i..].trim_start())
    } else {
        value
    }
}

/// A scalar, a flow sequence `[a, [b, c]]` or a flow map `{k: v, ...}` on one (joined) line.
fn parse_inline(text: &str, line: usize) -> Result<Node, String> {
    let text = strip_tag(text.trim());
    let inner = |open: char, close: char| {
        text.strip_prefix(open)
            .and_then(|t| t.strip_suffix(close))
            .ok_or_else(|| format!("line {line}: unterminated `{open}`"))
    };
    if text.starts_with('[') {
        let items = split_top_level(inner('[', ']')?);
        let nodes = items
            .iter()
            .map(|s| parse_inline(s, line))
            .collect::<Result<_, _>>()?;
        Ok(Node::Seq(nodes, line))
    } else if text.starts_with('{') {
        let mut entries = Vec::new();
        for item in split_top_level(inner('{', '}')?) {
            let (k, v) = item
                .split_once(':')
                .ok_or_else(|| format!("line {line}: expected `key: value` in `{{...}}`"))?;
            entries.push((k.trim().to_string(), parse_inline(v, line)?));
        }
        Ok(Node::Map(entries, line))
    } else {
        let unquoted = text.trim_matches(|c| c == '"' || c == '\'');
        Ok(Node::Scalar(unquoted.to_string(), line))
    }
}

fn split_top_level(text: &str) -> Vec<String> {
    let (mut out, mut depth, mut current) = (Vec::new(), 0_i32, String::new());
    for c in text.chars() {
        match c {
            '[' | '{' => depth += 1,
            ']' | '}' => depth -= 1,
            ',' if depth == 0 => {
                out.push(std::mem::take(&mut current));
                continue;
            }
            _ => {}
        }
        current.push(c);
    }
    out.push(current);
    out.into_iter()
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .collect()
}

/// An XML element being read: name, children, text, start line.
type OpenElement = (String, Vec<(String, Node)>, String, usize);

/// OpenCV FileStorage XML: nested elements become maps, leaf text becomes scalars.
pub(super) fn parse_xml(text: &str) -> Result<Node, String> {
    let line_at = |offset: usize| text[..offset].matches('\n').count() + 1;
    let mut stack: Vec<OpenElement> = vec![("".into(), Vec::new(), String::new(), 1)];
    let mut rest = 0;
    while let Some(open) = text[rest..].find('<').map(|i| i + rest) {
        if let Some(top) = stack.last_mut() {
            top.2.push_str(&text[rest..open]);
        }
        let (end_marker, skip) = if text[open..].starts_with("<!--") {
            ("-->", true)
        } else if text[open..].starts_with("<?") || text[open..].starts_with("<!") {
            (">", true)
        } else {
            (">", false)
        };
        let close = text[open..]
            .find(end_marker)
            .map(|i| i + open)
            .ok_or_else(|| format!("line {}: unterminated tag", line_at(open)))?;
        rest = close + end_marker.len();
        if skip {
            continue;
        }
        let tag = &text[open + 1..close];
        let line = line_at(open);
        if let Some(name) = tag.strip_prefix('/') {
            let (open_name, children, body, start) = stack
                .pop()
                .ok_or_else(|| format!("line {line}: stray `</{name}>`"))?;
            if open_name != name.trim() {
                return Err(format!(
                    "line {line}: `</{}>` closes `<{open_name}>`",
                    name.trim()
                ));
            }
            let node = if children.is_empty() {
                Node::Scalar(body.trim().to_string(), start)
            } else {
                Node::Map(children, start)
            };
            let parent = stack
                .last_mut()
                .ok_or_else(|| format!("line {line}: unbalanced `</{name}>`"))?;
            parent.1.push((open_name, node));
        } else {
            let self_closing = tag.ends_with('/');
            let name = tag
                .trim_end_matches('/')
                .split_whitespace()
                .next()
                .unwrap_or("")
                .to_string();
            if self_closing {
                if let Some(top) = stack.last_mut() {
                    top.1.push((name, Node::Scalar(String::new(), line)));
                }
            } else {
                if stack.len() > MAX_NESTING {
                    return Err(format!(
                        "line {line}: elements nested deeper than any intrinsics file (at most {MAX_NESTING})"
                    ));
                }
                stack.push((name, Vec::new(), String::new(), line));
            }
        }
    }
    let (_, mut children, _, _) = match stack.pop() {
        Some(root) if stack.is_empty() => root,
        _ => return Err("unclosed XML element at the end of the file".into()),
    };
    // Unwrap the document element (`<opencv_storage>`).
    match children.len() {
        1 => Ok(children.remove(0).1),
        _ => Err("expected one root element".into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaml_subset_parses_nested_blocks_flow_lists_and_comments() -> Result<(), String> {
        let doc = "%YAML:1.0\n---\na: 1 # comment\nm: !!opencv-matrix\n   rows: 1\n   cols: 3\n   data: [ 1., 2.,\n      3. ]\nl:\n  - 4\n  - [5, 6]\nq: \"x # y\"\n";
        let root = parse_yaml(doc)?;
        assert_eq!(root.get("a"), Some(&Node::Scalar("1".into(), 3)));
        assert_eq!(root.get("m").ok_or("m")?.numbers("m")?, vec![1.0, 2.0, 3.0]);
        assert_eq!(root.get("l").ok_or("l")?.numbers("l")?, vec![4.0, 5.0, 6.0]);
        assert_eq!(root.get("q").and_then(Node::text), Some("x # y"));
        assert!(parse_yaml("a: [1, 2\n").is_err());
        let bad = parse_yaml("a: 1\n    b: 2\n").err().ok_or("must fail")?;
        assert!(bad.contains("line 2"), "{bad}");
        Ok(())
    }
}
