//! Text mutations of valid files: numbers replaced by bad ones, columns duplicated or dropped,
//! files cut short, YAML alias bombs and deep nesting, images with broken or absurd headers.

/// A number field found in a `key = value` (TOML) or `key: value` (YAML) line.
#[derive(Debug, Clone)]
pub struct Field {
    /// The key (the last path element).
    pub key: String,
    /// Byte range of the value's first number in the text.
    pub start: usize,
    /// End of that number.
    pub end: usize,
}

fn is_key_char(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_' || c == '-'
}

fn number_at(text: &str, from: usize) -> Option<(usize, usize)> {
    let rest = &text[from..];
    let skip = rest.len() - rest.trim_start_matches([' ', '[', '"']).len();
    let s = from + skip;
    let len = text[s..]
        .find(|c: char| !(c.is_ascii_digit() || matches!(c, '.' | '-' | '+' | 'e' | 'E')))
        .unwrap_or(text.len() - s);
    let tok = &text[s..s + len];
    (len > 0 && tok.parse::<f64>().is_ok()).then_some((s, s + len))
}

/// Every `key <sep> number` in the text (`sep` is `=` for TOML, `:` for YAML), inline tables and
/// arrays included (the array's first number).
pub fn number_fields(text: &str, sep: char) -> Vec<Field> {
    let mut out = Vec::new();
    let mut in_comment = false;
    for (i, c) in text.char_indices() {
        match c {
            '#' => in_comment = true,
            '\n' => in_comment = false,
            _ if c == sep && !in_comment => {
                let before = text[..i].trim_end();
                let key: String = before
                    .chars()
                    .rev()
                    .take_while(|c| is_key_char(*c))
                    .collect::<Vec<_>>()
                    .into_iter()
                    .rev()
                    .collect();
                // `%YAML:1.0` is a directive, not a field.
                if key.is_empty() || before.trim_start().starts_with('%') {
                    continue;
                }
                if let Some((start, end)) = number_at(text, i + 1) {
                    out.push(Field { key, start, end });
                }
            }
            _ => {}
        }
    }
    out
}

/// `text` with the field's number replaced by `value`.
pub fn replace(text: &str, f: &Field, value: &str) -> String {
    format!("{}{}{}", &text[..f.start], value, &text[f.end..])
}

/// A CSV as header names and rows of cells.
pub struct Csv {
    /// Column names.
    pub header: Vec<String>,
    /// Data rows.
    pub rows: Vec<Vec<String>>,
}

impl Csv {
    /// Splits a simple CSV (no quoting).
    pub fn parse(text: &str) -> Self {
        let mut lines = text.lines();
        let header = lines
            .next()
            .unwrap_or("")
            .split(',')
            .map(str::to_string)
            .collect();
        let rows = lines
            .filter(|l| !l.trim().is_empty())
            .map(|l| l.split(',').map(str::to_string).collect())
            .collect();
        Self { header, rows }
    }

    /// Joins header and rows back into text.
    pub fn text(header: &[String], rows: &[Vec<String>]) -> String {
        let mut s = header.join(",");
        s.push('\n');
        for r in rows {
            s.push_str(&r.join(","));
            s.push('\n');
        }
        s
    }

    /// The index of a column.
    pub fn col(&self, name: &str) -> usize {
        self.header.iter().position(|h| h == name).unwrap()
    }

    /// The CSV with row `row`'s cell in `col` replaced.
    pub fn with_cell(&self, row: usize, col: usize, value: &str) -> String {
        let mut rows = self.rows.clone();
        rows[row][col] = value.to_string();
        Self::text(&self.header, &rows)
    }

    /// The CSV with column `col` renamed to `name` (a duplicate column when `name` exists).
    pub fn with_header(&self, col: usize, name: &str) -> String {
        let mut h = self.header.clone();
        h[col] = name.to_string();
        Self::text(&h, &self.rows)
    }

    /// The CSV without column `col`.
    pub fn without_col(&self, col: usize) -> String {
        let mut h = self.header.clone();
        h.remove(col);
        let rows: Vec<Vec<String>> = self
            .rows
            .iter()
            .map(|r| {
                let mut r = r.clone();
                r.remove(col);
                r
            })
            .collect();
        Self::text(&h, &rows)
    }

    /// The CSV with an extra column `name` inserted at `col`, every row holding `value`.
    pub fn with_col(&self, col: usize, name: &str, value: &str) -> String {
        let mut h = self.header.clone();
        h.insert(col, name.to_string());
        let rows: Vec<Vec<String>> = self
            .rows
            .iter()
            .map(|r| {
                let mut r = r.clone();
                r.insert(col, value.to_string());
                r
            })
            .collect();
        Self::text(&h, &rows)
    }
}

/// A YAML "billion laughs": about 700 bytes whose aliases expand to ~10⁹ nodes.
pub fn yaml_alias_bomb() -> String {
    let mut s = String::from(
        "a: &a [\"lol\",\"lol\",\"lol\",\"lol\",\"lol\",\"lol\",\"lol\",\"lol\",\"lol\"]\n",
    );
    let names = ["b", "c", "d", "e", "f", "g", "h", "i"];
    let mut prev = "a";
    for n in names {
        s.push_str(&format!(
            "{n}: &{n} [*{prev},*{prev},*{prev},*{prev},*{prev},*{prev},*{prev},*{prev},*{prev}]\n"
        ));
        prev = n;
    }
    s
}

/// YAML nested `depth` flow sequences deep.
pub fn yaml_deep(depth: usize) -> String {
    format!(
        "camera_matrix: {}{}\n",
        "[".repeat(depth),
        "]".repeat(depth)
    )
}

/// XML nested `depth` elements deep.
pub fn xml_deep(depth: usize) -> String {
    format!(
        "<?xml version=\"1.0\"?>\n<robot name=\"r\">{}{}</robot>\n",
        "<a>".repeat(depth),
        "</a>".repeat(depth)
    )
}

fn crc32(bytes: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for &b in bytes {
        c ^= u32::from(b);
        for _ in 0..8 {
            c = if c & 1 != 0 {
                (c >> 1) ^ 0xEDB8_8320
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// A PNG whose header declares `w`×`h` RGB pixels, with one tiny (wrong) data chunk.
pub fn png_with_size(w: u32, h: u32) -> Vec<u8> {
    let mut out = vec![0x89, b'P', b'N', b'G', 0x0D, 0x0A, 0x1A, 0x0A];
    let mut chunk = |kind: &[u8], data: &[u8]| {
        out.extend_from_slice(&(data.len() as u32).to_be_bytes());
        let mut body = kind.to_vec();
        body.extend_from_slice(data);
        out.extend_from_slice(&body);
        out.extend_from_slice(&crc32(&body).to_be_bytes());
    };
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&w.to_be_bytes());
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);
    chunk(b"IHDR", &ihdr);
    // A stored (uncompressed) deflate block holding a few zero bytes.
    chunk(
        b"IDAT",
        &[
            0x78, 0x01, 0x01, 0x04, 0x00, 0xFB, 0xFF, 0, 0, 0, 0, 0, 4, 0, 1,
        ],
    );
    chunk(b"IEND", &[]);
    out
}

/// Deterministic bytes that are no known format.
pub fn garbage(n: usize, seed: u32) -> Vec<u8> {
    let mut x = seed.wrapping_mul(2_654_435_761).max(1);
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            (x & 0xFF) as u8
        })
        .collect()
}
